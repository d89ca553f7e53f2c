"""The shaper's per-tick arithmetic as plain functions on flat float sequences: the table lookup
of eq. 14 (:func:`table_at`), the time-varying ZV design (eqs. 15-18, :func:`design`), one
tick of :class:`~awp_console.control.axis_shaper.AxisShaper` (:func:`step`, or its pieces for a
kind switch in progress) and the controller's output stage (the ramp of U, then both shapers:
:func:`output_stage`).

The same functions run compiled (numba, :mod:`awp_console.jit`: ``S`` and ``buf`` are float64
arrays) or as Python on lists (the fallback, ``AWP_CONTROL_JIT=0``): one source for both, the
same float operations in the same order, so both give the same bits (tests/test_shaper_kernel.py).
:func:`step_packed` and :func:`output_stage` take a shaper's arrays held back to back in one (a
compiled call's array argument costs about ten times a number's): compiled only.

Layouts (every value a float; indices stored as floats):
- ``G``, a table: ``[nx, np, ne, xs..., ps..., es..., omega..., zeta...]``; the grids are
  ``[payload][elevation][l3]`` flattened (:func:`pack_table`).
- ``S[o:o + CELL_SIZE]``, a table lookup's memory (the last cell per axis and its corner
  values, :func:`new_cell`).
- ``S``, a shaper's state: the slots below, then its lookup memory at ``CELL``.
"""

from __future__ import annotations

import math
from collections.abc import MutableSequence, Sequence

HALF_PI = 0.5 * math.pi
INF = math.inf
# DESIGN_RESOLUTION_*: tvzv re-designs when l3, the payload estimate or the elevation moved by
# at least this (0.5 mm changes omega by < 0.01 %)
RES_L3 = 5e-4
RES_KG = 0.25
RES_RAD = 5e-4

# -- a shaper's state S ---------------------------------------------------------------------------
K = 0  # index of the newest sample (tick counter)
# D .. ZETA are adjacent (AxisShaper.shown reads them as one slice)
D = 1  # applied last-impulse delay, s
D_DESIGN = 2  # design last-impulse delay, s
OMEGA = 3  # design omega, rad/s (nan: none yet)
ZETA = 4  # design zeta
ZS = 5  # sqrt(1 - zeta^2) of the current tvzv design
P = 6  # payload the design uses, kg
E = 7  # elevation the design uses, rad
L3 = 8  # last measured l3, m (nan: none yet)
DL3 = 9  # l3, payload, elevation of the last design
DP = 10
DE = 11
FLAT = 12  # 1: the whole history equals FLAT_V
FLAT_V = 13
SCHED = 14  # 1: tvzv (designed every tick from l3, payload, elevation)
RATE = 15  # Hz
DT = 16  # s
DB = 17  # the valve's deadband, m^3/s (0: off)
DB_PULSE = 18
DB_OWED = 19
DB_LAST = 20
DB_SIGN = 21
N_IMP = 22  # impulses
AMP = 23  # amplitudes A_j, MAX_IMPULSES slots
MAX_IMPULSES = 4
C = AMP + MAX_IMPULSES  # delay fractions c_j (t_j / last delay)
CELL = C + MAX_IMPULSES
# -- a lookup's memory, at S[o:] -------------------------------------------------------------------
# (lo, hi, index) per axis: the interior interval [lo, hi) of the last lookup; then the cell
# (i, j, k) whose 16 corner values follow (-1: none yet)
CELL_SIZE = 9 + 3 + 16
STATE_SIZE = CELL + CELL_SIZE


def new_cell() -> list[float]:
    """A lookup memory with nothing remembered."""
    return [INF, -INF, 0.0] * 3 + [-1.0, -1.0, -1.0] + [0.0] * 16


def pack_table(
    xs: Sequence[float],
    ps: Sequence[float],
    es: Sequence[float],
    w: Sequence[Sequence[Sequence[float]]],
    z: Sequence[Sequence[Sequence[float]]],
) -> list[float]:
    """``G`` of a table: its axes and its omega and zeta grids (``[payload][elevation][l3]``)."""
    flat = [float(v) for grid in (w, z) for block in grid for row in block for v in row]
    return [float(len(xs)), float(len(ps)), float(len(es)), *map(float, xs), *map(float, ps), *map(float, es), *flat]


def _bisect_right(G: Sequence[float], o: int, n: int, x: float) -> int:
    """bisect.bisect_right on G[o:o + n] (an index into that slice)."""
    lo, hi = 0, n
    while lo < hi:
        mid = (lo + hi) // 2
        if x < G[o + mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


def _locate(G: Sequence[float], S: MutableSequence[float], c: int, a0: int, n: int, x: float) -> tuple[int, float]:
    """shaper_table.segment(axis, x), clamped at the ends, remembering an interior interval at
    S[c:c + 3] (the axis's values are G[a0:a0 + n])."""
    if x <= G[a0]:
        return 0, 0.0
    if x >= G[a0 + n - 1]:
        return n - 1, 0.0
    i = _bisect_right(G, a0, n, x) - 1
    lo = G[a0 + i]
    hi = G[a0 + i + 1]
    f = (x - lo) / (hi - lo)
    if i < n - 1 and lo <= x:
        S[c] = lo
        S[c + 1] = hi
        S[c + 2] = i
    return i, f


def table_at(
    G: Sequence[float], S: MutableSequence[float], o: int, l3: float, p: float, e: float
) -> tuple[float, float]:
    """(omega, zeta) at (l3, payload, elevation) (eq. 14 extended): the segment per axis, then
    the trilinear blend (shaper_table._bilerp's operations), a value inside the last lookup's
    interval without the search; ``S[o:]`` is the lookup's memory."""
    nx = int(G[0])
    np_ = int(G[1])
    ne = int(G[2])
    ox = 3
    op = ox + nx
    oe = op + np_
    lo = S[o]
    hi = S[o + 1]
    if lo <= l3 < hi:
        i = int(S[o + 2])
        f = (l3 - lo) / (hi - lo)
    else:
        i, f = _locate(G, S, o, ox, nx, l3)
    lo = S[o + 3]
    hi = S[o + 4]
    if lo <= p < hi:
        j = int(S[o + 5])
        g = (p - lo) / (hi - lo)
    else:
        j, g = _locate(G, S, o + 3, op, np_, p)
    lo = S[o + 6]
    hi = S[o + 7]
    if lo <= e < hi:
        k = int(S[o + 8])
        h = (e - lo) / (hi - lo)
    else:
        k, h = _locate(G, S, o + 6, oe, ne, e)
    q = o + 12  # the corners
    if i != S[o + 9] or j != S[o + 10] or k != S[o + 11]:
        # (block j, j + 1) x (row k, k + 1) x (column i, i + 1), omega then zeta; a neighbour
        # beyond an axis's end repeats the last point (its weight is 0 there)
        i1 = min(i + 1, nx - 1)
        j1 = min(j + 1, np_ - 1)
        k1 = min(k + 1, ne - 1)
        ow = oe + ne
        size = nx * np_ * ne
        m = q
        for field in (ow, ow + size):
            for jj, kk in ((j, k), (j, k1), (j1, k), (j1, k1)):
                row = field + (jj * ne + kk) * nx
                S[m] = G[row + i]
                S[m + 1] = G[row + i1]
                m += 2
        S[o + 9] = i
        S[o + 10] = j
        S[o + 11] = k
    a0, a1, b0, b1, c0, c1, d0, d1 = S[q], S[q + 1], S[q + 2], S[q + 3], S[q + 4], S[q + 5], S[q + 6], S[q + 7]
    p0, p1, q0, q1, r0, r1, s0, s1 = (
        S[q + 8],
        S[q + 9],
        S[q + 10],
        S[q + 11],
        S[q + 12],
        S[q + 13],
        S[q + 14],
        S[q + 15],
    )
    if f == 0.0:
        omega, zeta = a0, p0
    else:
        omega, zeta = a0 + f * (a1 - a0), p0 + f * (p1 - p0)
    if h != 0.0:
        if f == 0.0:
            w1, z1 = b0, q0
        else:
            w1, z1 = b0 + f * (b1 - b0), q0 + f * (q1 - q0)
        omega, zeta = omega + h * (w1 - omega), zeta + h * (z1 - zeta)
    if g != 0.0:  # between two payload blocks, same (elevation, l3) weights
        if f == 0.0:
            w1, z1 = c0, r0
        else:
            w1, z1 = c0 + f * (c1 - c0), r0 + f * (r1 - r0)
        if h != 0.0:
            if f == 0.0:
                w2, z2 = d0, s0
            else:
                w2, z2 = d0 + f * (d1 - d0), s0 + f * (s1 - s0)
            w1, z1 = w1 + h * (w2 - w1), z1 + h * (z2 - z1)
        omega += g * (w1 - omega)
        zeta += g * (z1 - zeta)
    return omega, zeta


def design(S: MutableSequence[float], G: Sequence[float], l3: float) -> None:
    """The time-varying ZV at ``l3`` and the state's payload and elevation (eqs. 14-18)."""
    p = S[P]
    e = S[E]
    S[DL3] = l3
    S[DP] = p
    S[DE] = e
    omega, zeta = table_at(G, S, CELL, l3, p, e)  # eq. 14, f(l3, m_payload, elevation)
    if zeta != S[ZETA]:  # A1 depends on zeta alone (shapers.zv_raw's operations)
        zs = math.sqrt(1.0 - zeta * zeta)
        a1 = 1.0 / (1.0 + math.exp(-zeta * math.pi / zs))
        S[AMP] = a1
        S[AMP + 1] = 1.0 - a1  # the sum is exactly 1 (1 - a1 is exact for a1 in [0.5, 1])
        S[ZS] = zs
    S[D_DESIGN] = math.pi / (omega * S[ZS])  # eqs. 15-18
    S[OMEGA] = omega
    S[ZETA] = zeta


def push(S: MutableSequence[float], buf: MutableSequence[float], u: float) -> bool:
    """Store the newest sample ``u``; True if the history before it was one constant."""
    k = int(S[K]) + 1
    S[K] = k
    buf[k % len(buf)] = u
    if S[FLAT] != 0.0:
        if u != S[FLAT_V]:
            S[FLAT] = 0.0
        return True
    return False


def schedule(S: MutableSequence[float], G: Sequence[float], l3: float, payload_kg: float, theta2_rad: float) -> bool:
    """tvzv: take the tick's l3, payload and boom angle (NaN: keep the previous one) and
    re-design when one moved by its resolution or more. False: no l3 ever measured."""
    x = payload_kg
    if x == x:  # a NaN payload holds the previous one
        S[P] = x
    x = theta2_rad + HALF_PI
    if x == x:  # a NaN angle holds the previous elevation
        S[E] = x
    x = l3
    if x == x:  # a NaN l3 holds the previous length
        S[L3] = x
    else:
        x = S[L3]
    if x == x:
        # abs(a) >= r written as a >= r or a <= -r (the same test, NaN included)
        a = x - S[DL3]
        b = S[P] - S[DP]
        c = S[E] - S[DE]
        if a >= RES_L3 or a <= -RES_L3 or b >= RES_KG or b <= -RES_KG or c >= RES_RAD or c <= -RES_RAD:
            design(S, G, x)
        return True
    return not (S[D_DESIGN] == 0.0 and S[OMEGA] != S[OMEGA])


def output(S: MutableSequence[float], buf: Sequence[float], u: float, flat: bool, pending: bool) -> float:
    """The applied delay one tick on (toward the design value, or toward 0 while a switch is
    ``pending``; ``flat``: the history behind the newest sample is one constant, so the delay may
    jump) and the shaped command: u + sum_j A_j (u(t - tau_j) - u), read with linear
    interpolation between ticks."""
    target = 0.0 if pending else S[D_DESIGN]
    dt = S[DT]
    d = target if flat else S[D]
    d = d + dt if target > d + dt else d - dt if target < d - dt else target
    S[D] = d
    if d == 0.0:
        return u
    n = len(buf)
    k = int(S[K])
    rate = S[RATE]
    out = u
    for j in range(1, int(S[N_IMP])):
        x = S[C + j] * d * rate  # delay in ticks
        i = math.floor(x)  # int(x) for x >= 0 (a delay)
        f = x - i
        if f > 0.999999999:  # float noise just below a whole tick
            i += 1
            f = 0.0
        v = buf[(k - i) % n]
        if f > 0.0:
            v += f * (buf[(k - i - 1) % n] - v)
        out += S[AMP + j] * (v - u)
    return out


def deadband(S: MutableSequence[float], want: float, u: float) -> float:
    """The demand to send for ``want`` through the valve's deadband (AxisShaper's class doc):
    only in a stop's tail (``u`` is zero, the shaped demand inside the band) a demand is carried
    and sent as pulses at the band's edge; elsewhere it passes unchanged."""
    db = S[DB]
    if db <= 0.0:
        return want
    if u != 0.0 or want > db or want < -db:
        S[DB_OWED] = 0.0
        S[DB_LAST] = want
        return want
    prev = S[DB_LAST]
    edge = S[DB_PULSE]
    dt = S[DT]
    if prev > edge or prev < -edge:  # entering the band: the tail's sign, first step to its edge
        S[DB_SIGN] = 1.0 if prev > 0.0 else -1.0
        S[DB_OWED] = 0.0
        out = S[DB_SIGN] * edge
    else:
        sign = S[DB_SIGN]
        owed = sign * (S[DB_OWED] + want * dt)  # along the tail's sign
        out = sign * edge if owed >= 0.5 * edge * dt else 0.0
    S[DB_OWED] += (want - out) * dt
    S[DB_LAST] = out
    return out


def step(
    S: MutableSequence[float],
    buf: MutableSequence[float],
    G: Sequence[float],
    u: float,
    l3: float,
    payload_kg: float,
    theta2_rad: float,
) -> float:
    """One tick with no kind switch pending: push ``u``, schedule (tvzv), shape, deadband.
    NaN: tvzv has never had an l3 (the caller raises)."""
    flat = push(S, buf, u)
    if S[SCHED] != 0.0 and not schedule(S, G, l3, payload_kg, theta2_rad):
        return math.nan
    return deadband(S, output(S, buf, u, flat, False), u)


def step_packed(
    A: MutableSequence[float], n_g: int, u: float, l3: float, payload_kg: float, theta2_rad: float
) -> float:
    """:func:`step` on a shaper held in one array ``A`` = state (``STATE_SIZE``) | table (``n_g``) |
    history: compiled only (a slice of an array is a view). One array argument instead of three:
    numba unboxes each array argument of a call at about 0.2 us, a number at 0.02 us."""
    g_end = STATE_SIZE + n_g
    return step(A[:STATE_SIZE], A[g_end:], A[STATE_SIZE:g_end], u, l3, payload_kg, theta2_rad)


# -- the controller's output stage ------------------------------------------------------------------
# The unshaped flow demand U rate-limited to full flow per stop ramp (bumpless mode switches, ramped
# stops), then the slew and lift flows through their shapers: Controller._output_python's
# operations. Here, beside step(), because numba's on-disk cache is invalidated by a change of the
# function's own file only (a caller elsewhere would keep running an old step). The controller uses
# it when no e-stop is latched and neither shaper has a kind switch pending; a command that is not
# finite returns its code before that shaper is touched, so the Python path raises its error.
# -- output_stage's codes and outputs --------------------------------------------------------
OK = 0
SLEW_NOT_FINITE = 1  # the slew command is NaN or infinite: the shaper's own check raises
SLEW_NO_L3 = 2  # tvzv without a measured l3 (after the slew shaper took the sample)
LIFT_NOT_FINITE = 3
LIFT_NO_L3 = 4
OUT_SIZE = 12  # U (4), the two shaped flows, (omega, zeta, delay) of slew and lift
STAGE_SIZE = 8 + OUT_SIZE  # the stage's block in the controller's array: R (4), U (4), O


def output_stage(
    C: MutableSequence[float],
    o: int,
    A1: MutableSequence[float],
    n1: int,
    A2: MutableSequence[float],
    n2: int,
    t0: float,
    t1: float,
    t2: float,
    t3: float,
    l3: float,
    payload_kg: float,
    theta2: float,
) -> int:
    """Ramp U toward the target (t0..t3), shape U's slew (S1) and lift (S2) flows; into O.
    R (the ramp's step per tick), U and O are ``C[o:o + STAGE_SIZE]``; each shaper is one array
    (:func:`step_packed`'s layout; ``n1``, ``n2``: their tables' sizes). Compiled only."""
    R, U, O = C[o : o + 4], C[o + 4 : o + 8], C[o + 8 : o + STAGE_SIZE]
    g1, g2 = STATE_SIZE + n1, STATE_SIZE + n2
    S1, b1, G1 = A1[:STATE_SIZE], A1[g1:], A1[STATE_SIZE:g1]
    S2, b2, G2 = A2[:STATE_SIZE], A2[g2:], A2[STATE_SIZE:g2]
    r = R[0]
    du = t0 - U[0]
    U[0] += r if du > r else -r if du < -r else du
    r = R[1]
    du = t1 - U[1]
    U[1] += r if du > r else -r if du < -r else du
    r = R[2]
    du = t2 - U[2]
    U[2] += r if du > r else -r if du < -r else du
    r = R[3]
    du = t3 - U[3]
    U[3] += r if du > r else -r if du < -r else du
    u = U[0]
    if u - u != 0.0:
        return SLEW_NOT_FINITE
    y0 = step(S1, b1, G1, u, l3, payload_kg, theta2)
    if y0 != y0:
        return SLEW_NO_L3
    u = U[1]
    if u - u != 0.0:
        return LIFT_NOT_FINITE
    y1 = step(S2, b2, G2, u, l3, payload_kg, theta2)
    if y1 != y1:
        return LIFT_NO_L3
    O[0], O[1], O[2], O[3] = U[0], U[1], U[2], U[3]
    O[4], O[5] = y0, y1
    O[6], O[7], O[8] = S1[OMEGA], S1[ZETA], S1[D]
    O[9], O[10], O[11] = S2[OMEGA], S2[ZETA], S2[D]
    return OK


__all__ = [
    "CELL_SIZE",
    "OUT_SIZE",
    "output_stage",
    "STAGE_SIZE",
    "STATE_SIZE",
    "deadband",
    "design",
    "new_cell",
    "output",
    "pack_table",
    "push",
    "schedule",
    "step",
    "step_packed",
    "table_at",
]
