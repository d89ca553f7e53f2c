"""The Cartesian mode's motion path of one controller tick, compiled: the stick rate limited to the
valves' flow and the joint limits' braking zones, X_d integrated, eq. 8 (inverse kinematics),
eq. 10's sag taken off theta2, eqs. 11-12 (Y_d and the lift cylinder's lever) and eq. 13 on the
four axes (feedforward + PI, anti-windup).

This is the compiled twin of the Python path (:meth:`Controller._cartesian` with
:class:`~awp_console.control.kinematics.Kinematics` and
:class:`~awp_console.control.axis.AxisController`): the same float operations in the same order,
so the same bits (tests/test_motion_kernel.py). It covers the common tick, the target inside the
reachable region; :func:`cartesian` returns ``FALLBACK`` (having changed nothing) when X_d has
to be held at the envelope, and the controller runs the Python path for that tick. ``hypot`` is
CPython's own two-argument algorithm (``math.hypot``'s, Python 3.11), which libm's differs from
in the last bit.

Layouts: ``P``, the constants (slots below, :func:`pack`); ``AX``, the four axes' state
(integral, saturated, q per axis, :data:`AXIS_STATE` slots each); ``O``, the outputs (X_d, the
rigid Theta_d, the four flows); the controller holds all three in one array (``P | AX | O``,
:func:`cartesian`), :func:`measure` reading its head.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, MutableSequence, Sequence
from typing import Any

from awp_console.control.shaper_kernel import output_stage

TWO_PI = 2.0 * math.pi
DBL_MIN = 2.2250738585072014e-308  # sys.float_info.min
RHO_MIN_M = 0.05  # kinematics._RHO_MIN_M: the slew rate's reach floor near the slew axis
OK = 0  # (shaper_kernel.output_stage's OK, its codes > 0)
FALLBACK = -1

L = 0  # L_O0O1, m
BOX = 1  # Kinematics._box: t1, t2, l3, t5 (lo, hi), z_lo, reach_hi (10 slots)
T5_MID = 11
GAMMA0 = 12
K1 = 13
K2 = 14
DT = 15
BRAKE = 16  # stop_ramp_s
CAPS = 17  # per axis (flow per unit +, -, allowed flow): 12 slots
RANGES = 29  # per joint (lo, hi): 8 slots
AXK = 37  # per axis AxisController's constants (dt, lim, kf, kp, ki, a_pos, a_neg, qmax): 32 slots
GAMMA_UPPER = 69  # 1: gamma in (pi, 2 pi) (Kinematics._gamma_upper)
T2_MID = 70
TIP_MASS = 71  # the deflection estimate (eq. 10 + root term): tip mass, rho, 3 EI, 8 EI, rho / 2,
RHO = 72  # root stiffness (0: none)
EI3 = 73
EI8 = 74
HALF_RHO = 75
ROOT_K = 76
SIZE = 77
G = 9.80665  # m/s^2, deflection.G
AXIS_STATE = 3  # integral, saturated (0/1), q
OUT_SIZE = 12
# the controller's one array for the compiled calls (cartesian): P | AX | O
AX0 = SIZE
OUT0 = AX0 + 4 * AXIS_STATE
BLOCK = OUT0 + OUT_SIZE


def pack(
    kin: Any,
    dt_s: float,
    brake_s: float,
    flow_caps: Iterable[Sequence[float]],
    joint_ranges: Iterable[Sequence[float]],
    axis_constants: Iterable[Sequence[float]],
    deflection: Any,
) -> list[float]:
    """``P`` from a :class:`Kinematics` and the controller's constants (its attributes)."""
    out = [float(kin.L), *map(float, kin._box), kin._t5_mid, kin._gamma0, kin._k1, kin._k2, dt_s, brake_s]
    out += [float(v) for cap in flow_caps for v in cap]
    out += [float(v) for r in joint_ranges for v in r]
    out += [float(v) for k in axis_constants for v in k]
    k = deflection.root_stiffness_Nm_rad
    out += [1.0 if kin._gamma_upper else 0.0, kin._t2_mid, deflection.tip_mass_kg, deflection.rho_kg_m]
    out += [3.0 * deflection.EI_Nm2, 8.0 * deflection.EI_Nm2, 0.5 * deflection.rho_kg_m, 0.0 if k is None else k]
    if len(out) != SIZE:
        raise ValueError(f"motion kernel constants: {len(out)} values, expected {SIZE}")
    return out


def _dl_mul(x: float, y: float) -> tuple[float, float]:
    """x * y as an unevaluated sum hi + lo (Dekker, Veltkamp splitting): CPython's dl_mul."""
    xx = x * 134217729.0
    xx = xx - (xx - x)
    yy = y * 134217729.0
    yy = yy - (yy - y)
    hi = x * y
    lo = (((xx * yy - hi) + xx * (y - yy)) + (x - xx) * yy) + (x - xx) * (y - yy)
    return hi, lo


def hypot(a: float, b: float) -> float:
    """math.hypot(a, b) as CPython 3.11 computes it (vector_norm: lossless scaling and squaring,
    a compensated sum, one differential correction)."""
    a = abs(a)
    b = abs(b)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if a != a or b != b:
        return math.nan
    mx = a if a > b else b
    if mx == 0.0:
        return mx
    if math.frexp(mx)[1] < -1023:  # 2**-e would overflow: scale by DBL_MIN first, as CPython does
        return DBL_MIN * _norm(a / DBL_MIN, b / DBL_MIN, mx / DBL_MIN)
    return _norm(a, b, mx)


def _norm(a: float, b: float, mx: float) -> float:
    """CPython's vector_norm of (a, b), finite, 0 <= a, b <= mx, mx > 0."""
    e = math.frexp(mx)[1]
    scale = math.ldexp(1.0, -e)
    csum = 1.0
    frac1 = 0.0
    frac2 = 0.0
    x = a * scale
    hi, lo = _dl_mul(x, x)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    x = b * scale
    hi, lo = _dl_mul(x, x)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2))
    hi, lo = _dl_mul(-h, h)
    s = csum + hi
    frac2 += (csum - s) + hi
    csum = s
    frac1 += lo
    x = csum - 1.0 + (frac1 + frac2)
    h += x / (2.0 * h)
    return h / scale


def ik(
    P: Sequence[float], x: float, y: float, z: float, phi: float, theta1_near: float
) -> tuple[bool, float, float, float, float]:
    """Kinematics.ik_clamped's reachable case (eq. 8 corrected): (inside, theta1, theta2, l3,
    theta5); ``inside`` False: the target needs the projection onto the envelope."""
    rho = hypot(x, y)
    t1 = math.atan2(y, x) if rho > 0.0 else theta1_near  # on the slew axis theta1 is free
    t1_lo, t1_hi, t2_lo, t2_hi = P[BOX], P[BOX + 1], P[BOX + 2], P[BOX + 3]
    l3_lo, l3_hi, t5_lo, t5_hi = P[BOX + 4], P[BOX + 5], P[BOX + 6], P[BOX + 7]
    z_lo, reach_hi = P[BOX + 8], P[BOX + 9]
    q = (theta1_near - t1) / TWO_PI
    t1 += TWO_PI * (0 if -0.5 < q < 0.5 else round(q))
    if t1 > t1_hi and t1 - TWO_PI >= t1_lo:
        t1 -= TWO_PI
    elif t1 < t1_lo and t1 + TWO_PI <= t1_hi:
        t1 += TWO_PI
    r = rho - P[L]
    t5 = phi - t1
    q = (t5 - P[T5_MID]) / TWO_PI
    t5 -= TWO_PI * (0 if -0.5 < q < 0.5 else round(q))
    t2 = math.atan2(-r, z)
    l3 = hypot(r, z)
    inside = (
        t1_lo <= t1 <= t1_hi
        and t2_lo <= t2 <= t2_hi
        and l3_lo <= l3 <= l3_hi
        and t5_lo <= t5 <= t5_hi
        and l3 * math.cos(t2) >= z_lo
        and abs(P[L] - l3 * math.sin(t2)) <= reach_hi
    )
    return inside, t1, t2, l3, t5


def measure(P: Sequence[float], l_ab: float, l3: float, payload_kg: float, sdc: bool) -> tuple[float, float]:
    """(theta2, sag) at the measured L_AB and l3: Kinematics.theta2_from_l_ab (the inverse of
    eq. 11 on the limits' branch) and deflection.sag_function's eq. 10 + root term (0 with SDC
    off). NaN theta2: no triangle has that L_AB; NaN sag: the payload is not >= 0 (the Python
    functions raise their errors)."""
    c = (P[K2] - l_ab * l_ab) / P[K1]
    if not -1.0 <= c <= 1.0:
        return math.nan, math.nan
    g = math.acos(c)
    if P[GAMMA_UPPER] != 0.0:
        g = TWO_PI - g
    t2 = P[GAMMA0] - g
    q = (t2 - P[T2_MID]) / TWO_PI
    t2 = t2 - TWO_PI * (0 if -0.5 < q < 0.5 else round(q))
    if not sdc:
        return t2, 0.0
    if not payload_kg >= 0.0:
        return t2, math.nan
    m = P[TIP_MASS] + payload_kg
    s = G * math.sin(t2)
    bend = (m * l3 * l3 / P[EI3] + P[RHO] * l3**3.0 / P[EI8]) * s  # eq. 10
    k = P[ROOT_K]
    if k == 0.0:
        return t2, bend
    return t2, bend + (m * l3 + P[HALF_RHO] * l3 * l3) * s / k


def joint_rates(
    P: Sequence[float], t1: float, t2: float, l3: float, xd: float, yd: float, zd: float, phid: float
) -> tuple[float, float, float, float]:
    """Kinematics.joint_rates: joint velocities for the tip velocity at joints (t1, t2, l3)."""
    c1, s1 = math.cos(t1), math.sin(t1)
    c2, s2 = math.cos(t2), math.sin(t2)
    vr = c1 * xd + s1 * yd
    rho = P[L] - l3 * s2
    if rho < RHO_MIN_M and rho > -RHO_MIN_M:
        rho = RHO_MIN_M if rho >= 0.0 else -RHO_MIN_M
    t1d = (c1 * yd - s1 * xd) / rho
    return t1d, (-c2 * vr - s2 * zd) / l3, c2 * zd - s2 * vr, phid - t1d


def lever(P: Sequence[float], t2: float) -> float:
    """dL_AB/dtheta2 (eq. 11 differentiated)."""
    g = P[GAMMA0] - t2
    k1 = P[K1]
    return -0.5 * k1 * math.sin(g) / math.sqrt(P[K2] - k1 * math.cos(g))


def axis_step(P: Sequence[float], AX: MutableSequence[float], i: int, y_d: float, ydot_d: float, y_a: float) -> float:
    """AxisController.step of axis ``i`` (eq. 13 with conditional integration)."""
    k = AXK + 8 * i
    dt, lim, kf, kp, ki = P[k], P[k + 1], P[k + 2], P[k + 3], P[k + 4]
    a_pos, a_neg, qmax = P[k + 5], P[k + 6], P[k + 7]
    s = AXIS_STATE * i
    e = y_d - y_a
    if not (AX[s + 1] != 0.0 and e * AX[s + 2] > 0.0):
        integral = AX[s] + e * dt
        AX[s] = lim if integral > lim else -lim if integral < -lim else integral
    v = kf * ydot_d + kp * e + ki * AX[s]
    q = v * (a_pos if v >= 0.0 else a_neg)
    if q > qmax:
        AX[s + 1] = 1.0
        q = qmax
    elif q < -qmax:
        AX[s + 1] = 1.0
        q = -qmax
    else:
        AX[s + 1] = 0.0
    AX[s + 2] = q
    return q


def cartesian(
    M: MutableSequence[float],
    A1: MutableSequence[float],
    g1: int,
    A2: MutableSequence[float],
    g2: int,
    run_stage: bool,
    x0: float,
    x1: float,
    x2: float,
    x3: float,
    has_jd: bool,
    jd0: float,
    jd1: float,
    jd2: float,
    jd3: float,
    theta1_meas: float,
    r0: float,
    r1: float,
    r2: float,
    r3: float,
    moving: bool,
    sag: float,
    ya0: float,
    ya1: float,
    ya2: float,
    ya3: float,
    l3_meas: float,
    payload_kg: float,
    theta2_meas: float,
) -> int:
    """One Cartesian tick from X_d (x0..x3) at the operator's rate (r0..r3), the previous rigid
    Theta_d (``has_jd``: jd0..jd3), the measured theta1, sag and Y_a: X_d, Theta_d and the flows
    into ``O``; FALLBACK (``O`` and ``AX`` untouched) when the envelope clamps. ``M[:BLOCK]`` is
    P | AX | O, one array: numba unboxes each array argument of a call at about 0.2 us, a number
    at 0.02 us. Compiled only (a slice of an array is a view). With ``run_stage`` the
    controller's output stage (:func:`shaper_kernel.output_stage`: its block at ``M[BLOCK:]``, the
    shapers ``A1``, ``A2``, their tables' sizes ``g1``, ``g2``) then runs on the four flows at the measured l3, payload and theta2,
    in the same call (a call's own cost is about 0.3 us), and its code is returned."""
    P, AX, O = M[:SIZE], M[AX0:OUT0], M[OUT0:BLOCK]
    dt = P[DT]
    jr_known = False
    jr0 = jr1 = jr2 = jr3 = 0.0
    if moving:  # Controller._limit_rate at the rigid joints of the current X_d
        if has_jd:
            j0, j1, j2, j3 = jd0, jd1, jd2, jd3
        else:
            inside, j0, j1, j2, j3 = ik(P, x0, x1, x2, x3, theta1_meas)
            if not inside:
                return FALLBACK
        jr0, jr1, jr2, jr3 = joint_rates(P, j0, j1, j2, r0, r1, r2, r3)
        lv = lever(P, j1)
        scale = 1.0
        for i in range(4):  # flow needed / flow allowed, with the area of the direction of motion
            v = lv * jr1 if i == 1 else jr0 if i == 0 else jr2 if i == 2 else jr3
            c = CAPS + 3 * i
            r = (v * P[c] if v >= 0.0 else -v * P[c + 1]) / P[c + 2]
            if r * scale > 1.0:
                scale = 1.0 / r
        brake = scale * P[BRAKE]
        for i in range(4):  # braking zones: X_d stops within one stop ramp of a limit
            v = jr0 if i == 0 else jr1 if i == 1 else jr2 if i == 2 else jr3
            q = j0 if i == 0 else j1 if i == 1 else j2 if i == 2 else j3
            lo, hi = P[RANGES + 2 * i], P[RANGES + 2 * i + 1]
            if v > 0.0:
                travel, dist = v * brake, hi - q
            else:
                travel, dist = -v * brake, q - lo
            if travel > 1e-12 and dist < travel:
                f = (0.0 if dist < 0.0 else dist) / travel
                scale *= f
                brake *= f
        if scale < 1.0:
            r0, r1, r2, r3 = r0 * scale, r1 * scale, r2 * scale, r3 * scale
            jr0, jr1, jr2, jr3 = jr0 * scale, jr1 * scale, jr2 * scale, jr3 * scale
        jr_known = True
    n0, n1, n2, n3 = x0 + r0 * dt, x1 + r1 * dt, x2 + r2 * dt, x3 + r3 * dt
    inside, t1, t2, l3, t5 = ik(P, n0, n1, n2, n3, theta1_meas)  # Theta_d (eq. 8)
    if not inside:
        return FALLBACK
    O[0], O[1], O[2], O[3] = n0, n1, n2, n3
    O[4], O[5], O[6], O[7] = t1, t2, l3, t5
    if sag:  # Theta'_d = Theta_d - delta Theta (Fig. 2)
        t2 = t2 - sag
    g = P[GAMMA0] - t2  # Y_d (eqs. 11-12) and dL_AB/dtheta2 at Theta'_d
    k1 = P[K1]
    l_ab = math.sqrt(P[K2] - k1 * math.cos(g))
    lv = -0.5 * k1 * math.sin(g) / l_ab
    if not jr_known:
        jr0, jr1, jr2, jr3 = joint_rates(P, t1, t2, l3, r0, r1, r2, r3)
    O[8] = axis_step(P, AX, 0, t1, jr0, ya0)
    O[9] = axis_step(P, AX, 1, l_ab, lv * jr1, ya1)
    O[10] = axis_step(P, AX, 2, l3, jr2, ya2)
    O[11] = axis_step(P, AX, 3, t5, jr3, ya3)
    if not run_stage:
        return OK
    return output_stage(M, BLOCK, A1, g1, A2, g2, O[8], O[9], O[10], O[11], l3_meas, payload_kg, theta2_meas)


__all__ = [
    "AX0",
    "AXIS_STATE",
    "BLOCK",
    "FALLBACK",
    "OK",
    "OUT0",
    "OUT_SIZE",
    "SIZE",
    "axis_step",
    "cartesian",
    "hypot",
    "ik",
    "measure",
    "pack",
]
