"""Kinematics of the AWP: the DH chain and its closed-form inverse (paper eqs. 1-8), the
joint <-> actuator transform (eqs. 11-12) and the velocity Jacobians for the feedforward (eq. 13).

Frame O0: slew axis at boom-pivot height, x forward at theta1 = 0, z up. theta2 is measured from
the vertical (Table II): pivot reach r = -l3 sin(theta2), height z0 = l3 cos(theta2).

Seed typos, and what this module does instead (tested in tests/test_kinematics.py):
- Text under eq. 2: "T_(1-3)x(4) is the position of O_(i-1)": it is the position of O_i in frame i-1.
- Text before eq. 3: "theta4 = theta2". With Table II's rows the chain's rotation is
  Rz(theta1) Rx(90) Rz(theta2 + theta4) Rx(-90) Rz(theta5), so the basket is level only for
  theta4 = -theta2 (eq. 7's first entry cos(theta5) needs it too). The machine file states the
  coupling (``coupled_to: theta2, coupling_gain: -1``); ``Kinematics`` checks the basket is level.
- Eq. 4 is not a rotation (third row zero, upper block a reflection). The target is
  T5^0 = [[Rz(phi), p], [0, 1]] with z5 up; eq. 6's first entry cos(theta1 - phi) agrees with it.
- Eq. 8: arctan loses the quadrant (boom below horizontal) and l3 = z0/cos(theta2) is singular for
  a horizontal boom. From eqs. 6-7: theta1 = atan2(y0, x0) (+ 2 pi k, nearest ``theta1_near``),
  r = x0 cos(theta1) + y0 sin(theta1) - L_O0O1, theta2 = atan2(-r, z0), l3 = hypot(r, z0),
  theta5 = phi - theta1. Eq. 6's third row also allows theta1 + pi with sin(theta2) > 0 (boom over
  the top); a machine whose theta2 limits reach past the vertical is rejected for that reason.

The hot path (``fk``, ``ik``, ``to_actuators``, ``actuator_rates``) uses plain floats and ``math``;
numpy only builds the 4x4 frames (``fk_dh``, ``fk_frames``). ``Joints``, ``Actuators`` and ``Pose`` are
named tuples (immutable, named fields, built about 3x faster than frozen dataclasses: the
controller tick builds a dozen of them).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from awp_console.config.awp import AwpMachine, DHRow
from awp_console.errors import ConfigError, UnreachableError

TWO_PI = 2.0 * math.pi
_TOL = 1e-9  # m or rad: limit checks accept values this far outside (round-off of round trips)
# joint_rates: below this horizontal reach from the slew axis the slew rate is computed with this
# reach instead (|theta1_dot| <= |v_tangential| / _RHO_MIN_M), so it stays finite at the axis.
_RHO_MIN_M = 0.05
# one DH row, resolved: (prismatic, independent joint, coupling gain, a_m, alpha rad, d_m, theta rad)
_Row = tuple[bool, str, float, float, float, float, float]


_new = tuple.__new__  # the hot paths build their named tuples without the Python-level __new__


class Joints(NamedTuple):
    """Joint space of Table I: rad, rad, m, rad."""

    theta1: float
    theta2: float
    l3: float
    theta5: float


class Actuators(NamedTuple):
    """Actuator space of Table I / eq. 12: slew angle, lift-cylinder length L_AB, l3, yaw angle."""

    theta1: float
    l_ab: float
    l3: float
    theta5: float


class Pose(NamedTuple):
    """Tip (origin of O5) in frame O0 and the basket yaw phi (angle of x5 from x0): m, rad."""

    x: float
    y: float
    z: float
    phi: float


def wrap_pi(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Eq. 2: homogeneous transform of frame i in frame i-1."""
    ct, st, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array(
        [[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]]
    )


def _deg(v: float) -> float:
    return math.degrees(v)


class Kinematics:
    """Forward/inverse kinematics and actuator transform of one machine (an ``AwpMachine``)."""

    def __init__(self, machine: AwpMachine) -> None:
        self.machine = machine
        g, lim = machine.geometry, machine.limits
        self._file = getattr(machine, "source", "") or getattr(machine, "name", "machine")
        self._rows = self._dh_rows(g.dh)
        self.L = g.L_O0O1_m  # a1 of Table II
        # limits, radians and metres
        jl = lim.joints
        self.t1_min, self.t1_max = math.radians(jl.theta1_deg.min), math.radians(jl.theta1_deg.max)
        self.t2_min, self.t2_max = math.radians(jl.theta2_deg.min), math.radians(jl.theta2_deg.max)
        self.l3_min, self.l3_max = jl.l3_m.min, jl.l3_m.max
        self.t5_min, self.t5_max = math.radians(jl.theta5_deg.min), math.radians(jl.theta5_deg.max)
        self._t5_mid = 0.5 * (self.t5_min + self.t5_max)
        self._t2_mid = 0.5 * (self.t2_min + self.t2_max)
        self.z_min = lim.cartesian.z_min_m
        self.reach_max = lim.cartesian.reach_max_m
        if self.t2_max > _TOL:
            raise ConfigError(
                self._file,
                "limits.joints.theta2_deg.max",
                f"{jl.theta2_deg.max} deg is past the vertical: the closed-form inverse "
                "(eq. 8) keeps the forward branch only, so theta2 must stay <= 0",
            )
        # eq. 11: l_AB^2 = L_BO1^2 + L_AO1^2 - 2 L_AO1 L_BO1 cos(gamma), gamma = gamma0 - theta2
        m = g.lift_mount
        self._la, self._lb = m.L_AO1_m, m.L_BO1_m
        self._gamma0 = math.radians(90.0 + m.angle_O0O1A_deg - m.angle_BO1O3_deg)
        self._k2 = self._la**2 + self._lb**2
        self._k1 = 2.0 * self._la * self._lb
        cyl = machine.hardware.lift_cylinder
        self.l_ab_min, self.l_ab_max = cyl.closed_length_m, cyl.closed_length_m + cyl.stroke_m
        self._check_lift_branch()
        # theta2 range the cylinder stroke allows, intersected with the joint limits
        self._t2_stroke = tuple(
            sorted((self.theta2_from_l_ab(self.l_ab_min, clip=True), self.theta2_from_l_ab(self.l_ab_max, clip=True)))
        )
        self._t2_lo = max(self.t2_min, self._t2_stroke[0])
        self._t2_hi = min(self.t2_max, self._t2_stroke[1])
        # telescope linkage: l3 = l3_retracted + tele_ratio * stroke
        self._l3_0, self._tele_ratio = g.l3_retracted_m, g.tele_ratio
        self.closed_form = self._closed_form_matches()
        # within_limits' bounds, the tolerance applied once (the limits are set here only)
        self._box = (
            self.t1_min - _TOL,
            self.t1_max + _TOL,
            self._t2_lo - _TOL,
            self._t2_hi + _TOL,
            self.l3_min - _TOL,
            self.l3_max + _TOL,
            self.t5_min - _TOL,
            self.t5_max + _TOL,
            self.z_min - _TOL,
            self.reach_max + _TOL,
        )

    # ---- DH chain (eqs. 1-3), any table -------------------------------------------------------
    def _dh_rows(self, dh: tuple[DHRow, ...]) -> tuple[_Row, ...]:
        indep = {"theta1", "theta2", "l3", "theta5"}
        rows: list[_Row] = []
        for i, r in enumerate(dh):
            src = r.coupled_to if r.coupled_to is not None else r.joint
            gain = r.coupling_gain if r.coupled_to is not None else 1.0
            if src not in indep:
                raise ConfigError(
                    self._file,
                    f"geometry.dh[{i}]",
                    f"joint {r.joint!r} is neither one of {sorted(indep)} nor coupled to one",
                )
            rows.append(
                (r.type == "prismatic", src, gain, r.a_m, math.radians(r.alpha_deg), r.d_m, math.radians(r.theta_deg))
            )
        return tuple(rows)

    def fk_frames(self, j: Joints) -> list[np.ndarray]:
        """4x4 transforms of frames O0..On in O0 (eq. 1, T_i^0 = T_1^0 ... T_i^(i-1))."""
        t = np.eye(4)
        frames = [t]
        for prismatic, src, gain, a, alpha, d0, th0 in self._rows:
            q = gain * getattr(j, src)
            t = t @ (dh_matrix(th0, d0 + q, a, alpha) if prismatic else dh_matrix(th0 + q, d0, a, alpha))
            frames.append(t)
        return frames

    def fk_dh(self, j: Joints) -> Pose:
        """Tip pose from the generic DH product (eq. 3) of the machine file's table."""
        t = self.fk_frames(j)[-1]
        return Pose(float(t[0, 3]), float(t[1, 3]), float(t[2, 3]), math.atan2(t[1, 0], t[0, 0]))

    def _closed_form_matches(self) -> bool:
        """True if the closed form below equals the DH chain and the basket stays level."""
        for t1, t2, l3, t5 in ((0.3, -0.4, 9.0, 0.2), (-2.5, -1.9, 20.0, -1.0), (3.0, -1.2, 14.0, 0.7)):
            j = Joints(t1, t2, l3, t5)
            t = self.fk_frames(j)[-1]
            a, b = self._fk_closed(j), self.fk_dh(j)
            if (
                abs(t[2, 2] - 1.0) > 1e-9
                or max(abs(a.x - b.x), abs(a.y - b.y), abs(a.z - b.z), abs(wrap_pi(a.phi - b.phi))) > 1e-9
            ):
                return False
        return True

    def _need_closed_form(self) -> None:
        if not self.closed_form:
            raise ConfigError(
                self._file,
                "geometry.dh",
                "the closed-form inverse (eq. 8) needs Table II's structure (a1 = L_O0O1, "
                "pivot, prismatic l3, level basket with theta4 = -theta2); this table differs",
            )

    # ---- forward, closed form (hot path) -----------------------------------------------------
    def _fk_closed(self, j: Joints) -> Pose:
        # eqs. 6-7: rho = L_O0O1 - l3 sin(theta2) from the slew axis, z0 = l3 cos(theta2)
        t1, t2, l3, t5 = j.theta1, j.theta2, j.l3, j.theta5  # attributes: PlantJoints is duck-typed
        rho = self.L - l3 * math.sin(t2)
        return _new(Pose, (rho * math.cos(t1), rho * math.sin(t1), l3 * math.cos(t2), wrap_pi(t1 + t5)))

    def fk(self, j: Joints) -> Pose:
        """Tip pose; closed form when the table has Table II's structure, else the DH product."""
        return self._fk_closed(j) if self.closed_form else self.fk_dh(j)

    # ---- inverse (eq. 8 corrected) -------------------------------------------------------------
    def _theta1_branch(self, t1: float, near: float) -> float:
        t1 += TWO_PI * round((near - t1) / TWO_PI)
        if t1 > self.t1_max + _TOL and t1 - TWO_PI >= self.t1_min - _TOL:
            t1 -= TWO_PI
        elif t1 < self.t1_min - _TOL and t1 + TWO_PI <= self.t1_max + _TOL:
            t1 += TWO_PI
        return t1

    def _solve(self, x: float, y: float, z: float, phi: float, theta1_near: float) -> Joints:
        """Closed-form inverse without limit checks (forward branch, sin(theta2) <= 0)."""
        rho = math.hypot(x, y)
        t1 = math.atan2(y, x) if rho > 0.0 else theta1_near  # on the slew axis theta1 is free
        t1 = self._theta1_branch(t1, theta1_near)
        r = rho - self.L
        t5 = phi - t1
        t5 -= TWO_PI * round((t5 - self._t5_mid) / TWO_PI)
        return _new(Joints, (t1, math.atan2(-r, z), math.hypot(r, z), t5))

    def violations(self, j: Joints) -> list[str]:
        """Every joint, actuator-stroke and Cartesian-envelope limit ``j`` breaks (empty: none)."""
        out = []
        for name, v, lo, hi, unit in (
            ("theta1", j.theta1, self.t1_min, self.t1_max, "deg"),
            ("theta2", j.theta2, self.t2_min, self.t2_max, "deg"),
            ("l3", j.l3, self.l3_min, self.l3_max, "m"),
            ("theta5", j.theta5, self.t5_min, self.t5_max, "deg"),
        ):
            if not lo - _TOL <= v <= hi + _TOL:
                f = _deg if unit == "deg" else float
                key = f"{name}_deg" if unit == "deg" else f"{name}_m"
                out.append(f"{name} = {f(v):.3f} {unit} outside limits.joints.{key} [{f(lo):g}, {f(hi):g}]")
        # the stroke as the theta2 range it allows (same test as within_limits)
        t2_stroke_lo, t2_stroke_hi = self._t2_stroke
        if not t2_stroke_lo - _TOL <= j.theta2 <= t2_stroke_hi + _TOL:
            l_ab = self.l_ab(j.theta2)
            out.append(
                f"lift cylinder L_AB = {l_ab:.4f} m outside its stroke "
                f"[{self.l_ab_min:g}, {self.l_ab_max:g}] m (hardware.lift_cylinder)"
            )
        rho = self.L - j.l3 * math.sin(j.theta2)
        z = j.l3 * math.cos(j.theta2)
        if z < self.z_min - _TOL:
            out.append(f"tip height z = {z:.3f} m below limits.cartesian.z_min_m = {self.z_min:g} m")
        if abs(rho) > self.reach_max + _TOL:
            out.append(
                f"reach {abs(rho):.3f} m from the slew axis beyond limits.cartesian.reach_max_m = {self.reach_max:g} m"
            )
        return out

    def within_limits(self, j: Joints) -> bool:
        """Joint limits, lift-cylinder stroke and the Cartesian envelope all respected."""
        t2, l3 = j.theta2, j.l3
        t1_lo, t1_hi, t2_lo, t2_hi, l3_lo, l3_hi, t5_lo, t5_hi, z_lo, reach_hi = self._box
        if not (
            t1_lo <= j.theta1 <= t1_hi
            and t2_lo <= t2 <= t2_hi  # joint limits and lift stroke
            and l3_lo <= l3 <= l3_hi
            and t5_lo <= j.theta5 <= t5_hi
            and l3 * math.cos(t2) >= z_lo
            and abs(self.L - l3 * math.sin(t2)) <= reach_hi
        ):
            return False
        return True

    def ik(self, p: Pose, theta1_near: float = 0.0) -> Joints:
        """Joints that put the tip at ``p``; the theta1 branch nearest ``theta1_near`` in its limits.

        Raises UnreachableError naming every limit the target breaks.
        """
        self._need_closed_form()
        j = self._solve(p.x, p.y, p.z, p.phi, theta1_near)
        if not self.within_limits(j):
            bad = self.violations(j)
            raise UnreachableError(
                f"target x={p.x:.3f} m y={p.y:.3f} m z={p.z:.3f} m "
                f"phi={_deg(p.phi):.2f} deg is unreachable: " + "; ".join(bad)
            )
        return j

    def ik_clamped(self, p: Pose, theta1_near: float = 0.0) -> tuple[Joints, bool]:
        """Nearest reachable joints (the flag is True when ``p`` had to be moved).

        theta1 and theta5 are clamped to their limits; in the boom's vertical plane (r, z) the
        target is projected onto the reachable region (l3 and theta2 limits, lift stroke, z_min,
        reach_max): the nearest point of that region, not a per-joint clamp.
        """
        if not self.closed_form:
            self._need_closed_form()
        # _solve and within_limits written out (the controller's tick calls this every tick):
        # the same float operations, the limits with their tolerance from _box
        x, y, z = p.x, p.y, p.z
        rho = math.hypot(x, y)
        t1 = math.atan2(y, x) if rho > 0.0 else theta1_near  # on the slew axis theta1 is free
        t1_lo, t1_hi, t2_lo, t2_hi, l3_lo, l3_hi, t5_lo, t5_hi, z_lo, reach_hi = self._box
        # _theta1_branch (t1_lo/hi: limits +- _TOL). round(q) as (0 if -0.5 < q < 0.5 else round(q)):
        # the same value, without round()'s call in the common case (~0.4 us each on a slow
        # machine, three a tick); NaN and inf still reach round() and raise
        q = (theta1_near - t1) / TWO_PI
        t1 += TWO_PI * (0 if -0.5 < q < 0.5 else round(q))
        if t1 > t1_hi and t1 - TWO_PI >= t1_lo:
            t1 -= TWO_PI
        elif t1 < t1_lo and t1 + TWO_PI <= t1_hi:
            t1 += TWO_PI
        r = rho - self.L
        t5 = p.phi - t1
        q = (t5 - self._t5_mid) / TWO_PI
        t5 -= TWO_PI * (0 if -0.5 < q < 0.5 else round(q))
        t2 = math.atan2(-r, z)
        l3 = math.hypot(r, z)
        j = _new(Joints, (t1, t2, l3, t5))
        if (
            t1_lo <= t1 <= t1_hi
            and t2_lo <= t2 <= t2_hi  # joint limits and lift stroke
            and l3_lo <= l3 <= l3_hi
            and t5_lo <= t5 <= t5_hi
            and l3 * math.cos(t2) >= z_lo
            and abs(self.L - l3 * math.sin(t2)) <= reach_hi
        ):
            return j, False
        t1 = min(max(j.theta1, self.t1_min), self.t1_max)
        t5 = min(max(j.theta5, self.t5_min), self.t5_max)
        # the radial coordinate along theta1's (clamped) direction
        r = p.x * math.cos(t1) + p.y * math.sin(t1) - self.L
        r, z = self._project_rz(r, p.z)
        t2 = min(max(math.atan2(-r, z), self._t2_lo), self._t2_hi)
        l3 = min(max(math.hypot(r, z), self.l3_min), self.l3_max)
        return Joints(t1, t2, l3, t5), True

    def _feasible_rz(self, r: float, z: float, tol: float) -> bool:
        l3 = math.hypot(r, z)
        if l3 < self.l3_min - tol or l3 > self.l3_max + tol:
            return False
        t2 = math.atan2(-r, z)
        return (
            self._t2_lo - tol <= t2 <= self._t2_hi + tol
            and z >= self.z_min - tol
            and self.L + r <= self.reach_max + tol
        )

    def _project_rz(self, r: float, z: float) -> tuple[float, float]:
        """Nearest point of the reachable (r, z) region: the point itself if inside, else a
        foot on one boundary piece (arcs l3 = const, rays theta2 = const, lines z = z_min and
        reach = reach_max) or a corner where two pieces meet."""
        if self._feasible_rz(r, z, 0.0):
            return r, z
        radii = (self.l3_min, self.l3_max)
        dirs = [(-math.sin(t), math.cos(t)) for t in (self._t2_lo, self._t2_hi)]
        zmin, rmax = self.z_min, self.reach_max - self.L
        cand = [(r, zmin), (rmax, z), (rmax, zmin)]
        d = math.hypot(r, z)
        for R in radii:
            if d > 0.0:
                cand.append((r * R / d, z * R / d))
            for s in (1.0, -1.0):
                if R * R >= zmin * zmin:
                    cand.append((s * math.sqrt(R * R - zmin * zmin), zmin))
                if R * R >= rmax * rmax:
                    cand.append((rmax, s * math.sqrt(R * R - rmax * rmax)))
        for ur, uz in dirs:
            t = r * ur + z * uz
            cand.append((t * ur, t * uz))
            cand.extend((R * ur, R * uz) for R in radii)
            if abs(uz) > 1e-12:
                cand.append((zmin / uz * ur, zmin))
            if abs(ur) > 1e-12:
                cand.append((rmax, rmax / ur * uz))
        best, best_d = None, math.inf
        for cr, cz in cand:
            dd = (cr - r) ** 2 + (cz - z) ** 2
            if dd < best_d and self._feasible_rz(cr, cz, 1e-9):
                best, best_d = (cr, cz), dd
        if best is None:
            raise UnreachableError(f"{self._file}: the limits leave no reachable boom position")
        return best

    # ---- joint <-> actuator (eqs. 11-12) ---------------------------------------------------------
    def _check_lift_branch(self) -> None:
        """Eq. 11 must be monotonic over the theta2 limits (gamma stays on one side of 0/pi)."""
        sides = {math.sin(self._gamma0 - t) > 0.0 for t in np.linspace(self.t2_min, self.t2_max, 33)}
        if len(sides) != 1:
            raise ConfigError(
                self._file,
                "geometry.lift_mount",
                "the lift cylinder passes dead centre (angle BO1A = 0 or 180 deg) inside "
                "limits.joints.theta2_deg: L_AB(theta2) of eq. 11 is not invertible there",
            )
        self._gamma_upper = sides.pop() is False  # gamma in (pi, 2 pi) mod 2 pi

    def l_ab(self, theta2: float) -> float:
        """Eq. 11: lift-cylinder pin-to-pin length for boom angle theta2."""
        return math.sqrt(self._k2 - self._k1 * math.cos(self._gamma0 - theta2))

    def dl_ab_dtheta2(self, theta2: float) -> float:
        """d L_AB / d theta2 (eq. 11 differentiated): -L_AO1 L_BO1 sin(gamma) / L_AB."""
        g = self._gamma0 - theta2
        return -0.5 * self._k1 * math.sin(g) / math.sqrt(self._k2 - self._k1 * math.cos(g))

    def theta2_from_l_ab(self, l_ab: float, clip: bool = False) -> float:
        """Inverse of eq. 11 on the branch that holds the theta2 limits.

        Raises UnreachableError if no triangle A-O1-B has that length (``clip``: use the nearest).
        """
        c = (self._k2 - l_ab * l_ab) / self._k1
        if not -1.0 <= c <= 1.0:
            if not clip:
                raise UnreachableError(
                    f"lift cylinder L_AB = {l_ab:.4f} m is impossible for the mount geometry "
                    f"(|L_AO1 - L_BO1| .. L_AO1 + L_BO1 = {abs(self._la - self._lb):g} .. "
                    f"{self._la + self._lb:g} m); its stroke is [{self.l_ab_min:g}, {self.l_ab_max:g}] m"
                )
            c = min(max(c, -1.0), 1.0)
        g = math.acos(c)
        if self._gamma_upper:
            g = TWO_PI - g
        t2 = self._gamma0 - g
        q = (t2 - self._t2_mid) / TWO_PI
        return t2 - TWO_PI * (0 if -0.5 < q < 0.5 else round(q))  # round(q), see ik_clamped

    def to_actuators(self, j: Joints) -> Actuators:
        """Eq. 12: Y(Theta) = [theta1, L_AB(theta2), l3, theta5]."""
        l_ab = math.sqrt(self._k2 - self._k1 * math.cos(self._gamma0 - j.theta2))  # l_ab() written out
        return _new(Actuators, (j.theta1, l_ab, j.l3, j.theta5))

    def to_actuators_lever(self, j: Joints) -> tuple[Actuators, float]:
        """(:meth:`to_actuators`, :meth:`dl_ab_dtheta2` at ``j.theta2``): eq. 12 and the lift
        cylinder's lever, sharing eq. 11's square root (the same floats as the two calls)."""
        g = self._gamma0 - j.theta2
        k1 = self._k1
        l_ab = math.sqrt(self._k2 - k1 * math.cos(g))
        return _new(Actuators, (j.theta1, l_ab, j.l3, j.theta5)), -0.5 * k1 * math.sin(g) / l_ab

    def to_joints(self, a: Actuators) -> Joints:
        """Inverse of eq. 12 (measured actuators -> joints)."""
        return _new(Joints, (a.theta1, self.theta2_from_l_ab(a.l_ab), a.l3, a.theta5))

    def l3_from_stroke(self, s: float) -> float:
        """Boom length from the telescope-cylinder stroke (linkage ratio, geometry.tele_ratio)."""
        return self._l3_0 + self._tele_ratio * s

    def stroke_from_l3(self, l3: float) -> float:
        """Telescope-cylinder stroke for boom length l3."""
        return (l3 - self._l3_0) / self._tele_ratio

    # ---- velocities (Jacobians) ----------------------------------------------------------------
    def joint_rates(self, j: Joints, pose_rate: Pose | tuple[float, float, float, float]) -> Joints:
        """Joint velocities for the tip velocity ``pose_rate`` at joints ``j`` (closed-form J^-1).

        Differentiating eqs. 6-7: with rho = L_O0O1 - l3 sin(theta2) the reach from the slew axis,
        v_r = c1 xdot + s1 ydot = rho_dot and v_t = -s1 xdot + c1 ydot = rho theta1_dot;
        l3_dot = -s2 v_r + c2 zdot, theta2_dot = (-c2 v_r - s2 zdot) / l3, theta5_dot = phi_dot -
        theta1_dot. Near the slew axis (|rho| < _RHO_MIN_M) rho is replaced by +-_RHO_MIN_M, so the
        slew rate saturates instead of blowing up; outside it the result is exact. l3 >= the
        retracted length > 0, so the other rows are never singular.
        """
        # _rates written out (the controller's tick: every tick)
        t1, t2 = j.theta1, j.theta2
        c1, s1 = math.cos(t1), math.sin(t1)
        c2, s2 = math.cos(t2), math.sin(t2)
        xd, yd, zd = pose_rate[0], pose_rate[1], pose_rate[2]  # x, y, z (a Pose or a plain 4-tuple)
        vr = c1 * xd + s1 * yd
        l3 = j.l3
        rho = self.L - l3 * s2
        if rho < _RHO_MIN_M and rho > -_RHO_MIN_M:  # abs(rho) < _RHO_MIN_M
            rho = _RHO_MIN_M if rho >= 0.0 else -_RHO_MIN_M
        t1d = (c1 * yd - s1 * xd) / rho
        return _new(Joints, (t1d, (-c2 * vr - s2 * zd) / l3, c2 * zd - s2 * vr, pose_rate[3] - t1d))

    def joint_rates_lever(
        self, j: Joints, pose_rate: tuple[float, float, float, float]
    ) -> tuple[tuple[float, float, float, float], float]:
        """(:meth:`joint_rates`, :meth:`dl_ab_dtheta2` at ``j.theta2``) in one call: the same
        floats as the two calls (the controller's rate limit, every tick in motion); the joint
        rates as a plain 4-tuple (theta1, theta2, l3, theta5 order), not a :class:`Joints`."""
        t1, t2 = j[0], j[1]
        c1, s1 = math.cos(t1), math.sin(t1)
        c2, s2 = math.cos(t2), math.sin(t2)
        xd, yd, zd = pose_rate[0], pose_rate[1], pose_rate[2]
        vr = c1 * xd + s1 * yd
        l3 = j[2]
        rho = self.L - l3 * s2
        if rho < _RHO_MIN_M and rho > -_RHO_MIN_M:  # abs(rho) < _RHO_MIN_M
            rho = _RHO_MIN_M if rho >= 0.0 else -_RHO_MIN_M
        t1d = (c1 * yd - s1 * xd) / rho
        g = self._gamma0 - t2
        k1 = self._k1
        lever = -0.5 * k1 * math.sin(g) / math.sqrt(self._k2 - k1 * math.cos(g))
        return (t1d, (-c2 * vr - s2 * zd) / l3, c2 * zd - s2 * vr, pose_rate[3] - t1d), lever

    def _rates(self, j: Joints, pose_rate: Pose) -> tuple[float, float, float, float]:
        c1, s1 = math.cos(j.theta1), math.sin(j.theta1)
        c2, s2 = math.cos(j.theta2), math.sin(j.theta2)
        xd, yd, zd = pose_rate.x, pose_rate.y, pose_rate.z
        vr = c1 * xd + s1 * yd
        rho = self.L - j.l3 * s2
        if abs(rho) < _RHO_MIN_M:
            rho = _RHO_MIN_M if rho >= 0.0 else -_RHO_MIN_M
        t1d = (c1 * yd - s1 * xd) / rho
        return t1d, (-c2 * vr - s2 * zd) / j.l3, c2 * zd - s2 * vr, pose_rate.phi - t1d

    def actuator_rates(self, j: Joints, pose_rate: Pose) -> Actuators:
        """Actuator velocities [theta1_dot, L_AB_dot, l3_dot, theta5_dot] (eq. 13 feedforward)."""
        t1d, t2d, l3d, t5d = self._rates(j, pose_rate)
        g = self._gamma0 - j.theta2  # dl_ab_dtheta2 written out
        k1 = self._k1
        dl = -0.5 * k1 * math.sin(g) / math.sqrt(self._k2 - k1 * math.cos(g))
        return _new(Actuators, (t1d, dl * t2d, l3d, t5d))
