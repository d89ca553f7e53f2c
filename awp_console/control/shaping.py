"""Input shapers: ZV, ZVD, EI and the paper's time-varying ZV (section III.E, eqs. 14-19).

Shapers are tiny pure functions in a table (Klipper ``shaper_defs`` style): each takes the mode's
natural frequency ``omega_rad_s`` and damping ratio ``zeta`` and returns ``(amplitudes, times_s)``
with the amplitudes summing to 1 and the first impulse at t = 0. :func:`residual_vibration` is the
Singer-Seering measure every shaper is checked against.

:class:`AxisShaper` runs one of them at the control rate on one flow demand (the controller makes
one for the lift flow, lift-plane mode, and one for the slew flow, lateral mode: eq. 19 lists only
the lift entry and drops the slew flow, docs/design.md section 3). Delays are read from a ring buffer of
past commands with linear interpolation between ticks, so a delay of 0.5731 s is 57.31 ticks,
not 57.

Eq. 14 extended: the paper schedules on l3 alone, "with the assumption that ... the effect from
payload is negligibly small". On the twin omega moves about 16 % between an empty and a rated
basket, so a :class:`ShaperTable` may carry a payload axis (f_omega(l3, m), f_zeta(l3, m),
bilinear); the controller passes its payload estimate (the basket load cell, low-passed).

Seed typo fixed here (eqs. 15-16): the paper writes K = exp(+zeta*pi/sqrt(1-zeta^2)), which with
A1 = 1/(1+K), A2 = K/(1+K) gives A1 < A2 and leaves residual vibration (7.8 % of the unshaped
at the paper's zeta = 0.026; the corrected ZV leaves 1e-16). Zero residual needs
A2/A1 = exp(-zeta*pi/sqrt(1-zeta^2)): the second impulse must be smaller, as the first impulse's
response has decayed for half a damped period when it arrives. So K carries a minus sign.
"""

from __future__ import annotations

import functools
import math
from bisect import bisect_right
from dataclasses import dataclass
from typing import Callable

from awp_console.config.awp import ShaperTable
from awp_console.errors import InputError

Impulses = tuple[tuple[float, ...], tuple[float, ...]]  # (amplitudes, times_s)

KINDS = ("none", "zv", "zvd", "ei", "tvzv")
_NAN = float("nan")


# -- the shapers: pure functions ----------------------------------------------------------------


# tvzv re-designs (eq. 14-18) when l3 or the payload estimate moved by at least this much
DESIGN_RESOLUTION_L3_M = 5e-4
DESIGN_RESOLUTION_KG = 0.25

def _check_mode(omega_rad_s: float, zeta: float, max_zeta: float = 0.99) -> None:
    if not (math.isfinite(omega_rad_s) and omega_rad_s > 0.0):
        raise InputError(f"omega {omega_rad_s!r} rad/s must be a finite number > 0")
    if not (0.0 <= zeta <= max_zeta):
        why = "an underdamped mode" if max_zeta >= 0.99 else "the range of the shaper's fit"
        raise InputError(f"zeta {zeta!r} must be in [0, {max_zeta}] ({why})")


def _zv_raw(omega_rad_s: float, zeta: float) -> tuple[float, float]:
    """(A1, dT2) of the ZV shaper, unchecked (the per-tick path of the time-varying ZV)."""
    s = math.sqrt(1.0 - zeta * zeta)
    k = math.exp(-zeta * math.pi / s)  # eqs. 15-16 with the sign typo fixed (see module doc)
    return 1.0 / (1.0 + k), math.pi / (omega_rad_s * s)  # A1 (eq. 15), dT2 (eq. 18)


def none(omega_rad_s: float = _NAN, zeta: float = _NAN) -> Impulses:
    """No shaping: one unit impulse at t = 0 (the arguments are ignored)."""
    return (1.0,), (0.0,)


def zv(omega_rad_s: float, zeta: float) -> Impulses:
    """Zero Vibration shaper (eqs. 15-18, K sign fixed): two impulses half a damped period apart."""
    _check_mode(omega_rad_s, zeta)
    a1, dt2 = _zv_raw(omega_rad_s, zeta)
    return (a1, 1.0 - a1), (0.0, dt2)


def zvd(omega_rad_s: float, zeta: float) -> Impulses:
    """Zero Vibration and Derivative shaper [1]: V and dV/domega vanish at the design point."""
    _check_mode(omega_rad_s, zeta)
    s = math.sqrt(1.0 - zeta * zeta)
    k = math.exp(-zeta * math.pi / s)
    n = (1.0 + k) ** 2
    half = math.pi / (omega_rad_s * s)
    a1, a2 = 1.0 / n, 2.0 * k / n
    return (a1, a2, 1.0 - a1 - a2), (0.0, half, 2.0 * half)


EI_MAX_ZETA = 0.4  # the range of the damped-EI fit below (Klipper's max_damping_ratio too)


def ei(omega_rad_s: float, zeta: float, vtol: float = 0.05) -> Impulses:
    """Extra-Insensitive shaper: V = vtol at the design point (a hump), V = 0 at two frequencies
    either side of it (about +-14 % for vtol = 0.05), so V <= vtol over a wide band.

    Undamped: A = ((1+vtol)/4, (1-vtol)/2, (1+vtol)/4), t = (0, T/2, T). With damping,
    Singhose's polynomial fits in zeta and vtol (as Klipper uses them) give the amplitudes and the
    middle time. Measured for vtol = 0.05, zeta <= 0.2: V at the design point within 2.5 % of vtol,
    the two side zeros below 5e-4 (at about 0.86 and 1.14 omega). For vtol far from 0.05 the fit
    drifts (vtol = 0.01: V at design 0.0089-0.0116).
    """
    _check_mode(omega_rad_s, zeta, EI_MAX_ZETA)
    if not (0.0 < vtol <= 0.2):
        raise InputError(f"vtol {vtol!r} must be in (0, 0.2] (a fraction of the unshaped vibration)")
    v, z = vtol, zeta
    period = 2.0 * math.pi / (omega_rad_s * math.sqrt(1.0 - z * z))
    a1 = (0.24968 + 0.24961 * v) + ((0.80008 + 1.23328 * v) + (0.49599 + 3.17316 * v) * z) * z
    a3 = (0.25149 + 0.21474 * v) + ((-0.83249 + 1.41498 * v) + (0.85181 - 4.90094 * v) * z) * z
    t2 = 0.4999 + ((0.46159 + 8.57843 * v) * v
                   + ((4.26169 - 108.644 * v) * v + (1.75601 + 336.989 * v) * v * z) * z) * z
    return (a1, 1.0 - a1 - a3, a3), (0.0, t2 * period, period)


@dataclass(frozen=True)
class ShaperDef:
    """One entry of :data:`SHAPERS`: what the console lists and the CLI accepts."""

    name: str
    function: Callable[..., Impulses]
    n_impulses: int
    description: str
    max_zeta: float = 0.99
    scheduled: bool = False  # parameters follow l3 every tick (eq. 14) instead of being fixed


SHAPERS: dict[str, ShaperDef] = {
    "none": ShaperDef("none", none, 1, "no shaping"),
    "zv": ShaperDef("zv", zv, 2, "ZV, fixed omega and zeta (the paper's conventional shaper)"),
    "zvd": ShaperDef("zvd", zvd, 3, "ZVD, fixed; robust, twice the ZV delay"),
    "ei": ShaperDef("ei", ei, 3, "extra-insensitive, fixed; V <= 5 % over the widest band",
                    max_zeta=EI_MAX_ZETA),
    "tvzv": ShaperDef("tvzv", zv, 2, "time-varying ZV: omega and zeta from l3 and the payload (eqs. 14-19)",
                      scheduled=True),
}


def residual_vibration(amplitudes, times_s, omega_rad_s: float, zeta: float) -> float:
    """Singer-Seering residual vibration V(omega, zeta) of an impulse sequence: the vibration
    amplitude left after the last impulse, as a fraction of the amplitude a single impulse of the
    same total size starts (1.0 = no reduction):
    V = exp(-zeta*omega*t_N) * |sum A_i exp(zeta*omega*t_i) exp(j*omega_d*t_i)| / sum A_i."""
    total = sum(amplitudes)
    if total == 0.0:
        raise InputError("residual vibration: the amplitudes sum to zero")
    wd = omega_rad_s * math.sqrt(1.0 - zeta * zeta)
    t_end = max(t for a, t in zip(amplitudes, times_s) if a != 0.0)  # trailing zeros change nothing
    c = s = 0.0
    for a, t in zip(amplitudes, times_s):
        e = a * math.exp(-zeta * omega_rad_s * (t_end - t))
        c += e * math.cos(wd * t)
        s += e * math.sin(wd * t)
    return math.hypot(c, s) / abs(total)


def insensitive_band(amplitudes, times_s, omega_rad_s: float, zeta: float,
                     vmax: float = 0.05) -> tuple[float, float]:
    """The frequency band (lo, hi) around omega_rad_s, in rad/s, in which V <= vmax: how far the
    real mode may be from the design before the shaper lets more than vmax through.
    (A scan in 0.1 % steps from 0.3 to 3 times omega; (nan, nan) if V > vmax at the design.)"""
    def ok(w: float) -> bool:
        return residual_vibration(amplitudes, times_s, w, zeta) <= vmax

    if not ok(omega_rad_s):
        return _NAN, _NAN
    lo = hi = omega_rad_s
    step = 0.001 * omega_rad_s
    while lo - step > 0.3 * omega_rad_s and ok(lo - step):
        lo -= step
    while hi + step < 3.0 * omega_rad_s and ok(hi + step):
        hi += step
    return lo, hi


class TableGrid:
    """A :class:`ShaperTable` as plain-float lists for the per-tick lookup of eq. 14:
    (omega, zeta) at (l3, payload), linear in l3 and in payload (bilinear on the 2-D table),
    clamped at the table's edges; exact at the table's own points. A table without a payload
    axis is one row, used at every payload."""

    __slots__ = ("xs", "ps", "w", "z")

    def __init__(self, table: ShaperTable):
        self.xs = [float(v) for v in table.l3_m]
        self.ps = [float(v) for v in table.payload_axis]
        self.w = [[float(v) for v in row] for row in table.omega_rows]
        self.z = [[float(v) for v in row] for row in table.zeta_rows]

    def at(self, l3: float, payload_kg: float) -> tuple[float, float]:
        i, f = _segment(self.xs, l3)
        j, g = _segment(self.ps, payload_kg)
        omega, zeta = _lerp(self.w[j], i, f), _lerp(self.z[j], i, f)
        if g != 0.0:  # between two payload rows, same l3 weights
            omega += g * (_lerp(self.w[j + 1], i, f) - omega)
            zeta += g * (_lerp(self.z[j + 1], i, f) - zeta)
        return omega, zeta


def _segment(xs: list[float], x: float) -> tuple[int, float]:
    """(i, f): x = xs[i] + f (xs[i+1] - xs[i]), clamped to the ends (f = 0 there: exact values)."""
    if x <= xs[0]:
        return 0, 0.0
    if x >= xs[-1]:
        return len(xs) - 1, 0.0
    i = bisect_right(xs, x) - 1
    return i, (x - xs[i]) / (xs[i + 1] - xs[i])


def _lerp(row: list[float], i: int, f: float) -> float:
    return row[i] if f == 0.0 else row[i] + f * (row[i + 1] - row[i])


@functools.lru_cache(maxsize=64)
def table_grid(table: ShaperTable) -> TableGrid:
    """The (cached) :class:`TableGrid` of a table (tables are frozen, so hashable)."""
    return TableGrid(table)


def design_for_l3(table: ShaperTable, l3: float, payload_kg: float | None = None) -> tuple[float, float]:
    """(f_omega(l3, m), f_zeta(l3, m)) of eq. 14, extended by the basket load m = ``payload_kg``:
    interpolation in the calibration table, linear in l3 and payload, clamped at its edges.
    ``payload_kg`` None: the table's first (for a table without a payload axis: only) row."""
    if not math.isfinite(l3):
        raise InputError(f"l3 {l3!r} m must be a finite number")
    grid = table_grid(table)
    if payload_kg is None:
        payload_kg = grid.ps[0]
    elif not math.isfinite(payload_kg):
        raise InputError(f"payload {payload_kg!r} kg must be a finite number")
    return grid.at(float(l3), float(payload_kg))


def max_zv_delay(table: ShaperTable, samples_per_segment: int = 64, payload_samples: int = 16) -> float:
    """The longest dT2 (eq. 18) the table can ask for, over the interpolated curve (surface, for
    a table with a payload axis: ``payload_samples`` steps per payload interval)."""
    grid = table_grid(table)
    xs, ps = grid.xs, grid.ps
    x_samples = [xs[i] + (xs[i + 1] - xs[i]) * k / samples_per_segment
                 for i in range(len(xs) - 1) for k in range(samples_per_segment + 1)]
    p_samples = [ps[j] + (ps[j + 1] - ps[j]) * k / payload_samples
                 for j in range(len(ps) - 1) for k in range(payload_samples + 1)] or ps
    return max(_zv_raw(*grid.at(x, p))[1] for x in x_samples for p in p_samples)


# -- the shaper on one axis, stepped at the control rate ----------------------------------------

class AxisShaper:
    """Shapes one flow demand at ``rate_hz``.

    - ``kind``: one of :data:`KINDS`; "zv", "zvd", "ei" use ``fixed`` = (omega_rad_s, zeta),
      "tvzv" designs a ZV every tick from the measured ``l3``, the payload estimate and ``table``
      (eqs. 14-18, eq. 14 extended to f(l3, m_payload) when the table has a payload axis).
    - Payload: ``step(u, l3, payload_kg)``; None (or NaN) keeps the previous value, which starts
      at ``payload_kg=`` of the constructor or else the table's first row.
    - History: a ring buffer sized once for the longest delay the table (over all its lengths
      and payloads) and ``fixed`` can ask for,
      filled with ``initial`` (never zeros), read with linear interpolation between ticks.
    - The applied last-impulse delay (:attr:`delay_s`) follows its design value at no more than
      one tick per tick: the read point t - delay never moves backwards (no replay of old
      commands) and never skips ahead by more than a tick (no dropped commands). At the boom's
      real telescoping speed dT2 changes by ~1e-4 tick per tick, so the limit never bites there;
      it bites on a jump of l3 (a sensor step) and on :meth:`set_kind`.
    - :meth:`set_kind` is bumpless: the old shaper's delays shrink to zero at one tick per tick,
      then the new one's grow from zero. While the whole history is one constant (since creation
      or the last :meth:`bypass`) the delay snaps to its design value: nothing can jump.
    - A stop (u -> 0 and stays) is exactly zero at every tick t >= t_stop + delay_s.
    - :meth:`bypass` (e-stop) outputs u unshaped and refills the history with u.
    """

    def __init__(self, kind: str, rate_hz: float, *, table: ShaperTable | None = None,
                 fixed: tuple[float, float] | None = None, initial: float = 0.0, name: str = "",
                 payload_kg: float | None = None):
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise InputError(f"shaper rate {rate_hz!r} Hz must be a finite number > 0")
        if not math.isfinite(initial):
            raise InputError(f"shaper initial command {initial!r} must be finite")
        self.name = name
        self.rate_hz = float(rate_hz)
        self._dt = 1.0 / self.rate_hz
        self._table = table
        self._grid = TableGrid(table) if table is not None else None
        if payload_kg is not None and not math.isfinite(payload_kg):
            raise InputError(f"shaper payload {payload_kg!r} kg must be finite")
        self._p = float(payload_kg) if payload_kg is not None else (
            self._grid.ps[0] if self._grid is not None else _NAN)
        self._fixed: tuple[float, float] | None = None
        if fixed is not None:
            self._fixed = self._check_fixed(fixed)
        self._buf: list[float] = [float(initial)] * 2
        self._k = 0  # index of the newest sample (tick counter)
        self._ensure_capacity(self._longest_delay())
        self._pending: tuple | None = None
        self._l3 = _NAN
        self._design_l3 = self._design_p = math.inf  # nothing designed yet
        self._apply(self._shape(kind))
        self._d = self._D  # history is constant: start at the design delay
        self._flat: float | None = float(initial)  # the whole history equals this (None: not)

    # -- set-up (never in the tick) -------------------------------------------------------------
    def _check_fixed(self, fixed) -> tuple[float, float]:
        try:
            omega, zeta = (float(v) for v in fixed)
        except (TypeError, ValueError):
            raise InputError(f"{self._who()}fixed must be (omega_rad_s, zeta), got {fixed!r}") from None
        _check_mode(omega, zeta)
        return omega, zeta

    def _who(self) -> str:
        return f"shaper {self.name}: " if self.name else "shaper: "

    def _longest_delay(self) -> float:
        d = max_zv_delay(self._table) if self._table is not None else 0.0
        if self._fixed is not None:
            d = max(d, zvd(*self._fixed)[1][-1])  # zvd and ei end one damped period after t = 0
        return d

    def _ensure_capacity(self, delay_s: float) -> None:
        n = int(math.ceil(delay_s * self.rate_hz * 1.01)) + 3  # the read needs sample i+1 too
        old, m, k = self._buf, len(self._buf), self._k
        if n <= m:
            return
        oldest = old[(k + 1) % m]
        new = [oldest] * n
        for j in range(m):  # newest first, same absolute tick indices
            new[(k - j) % n] = old[(k - j) % m]
        self._buf = new

    def _shape(self, kind: str):
        """(kind, amplitudes, delay fractions c_i, design last delay, omega, zeta) for ``kind``."""
        if kind not in SHAPERS:
            raise InputError(f"{self._who()}kind {kind!r} is not one of {', '.join(KINDS)}")
        if kind == "none":
            return kind, (1.0,), (0.0,), 0.0, _NAN, _NAN
        if kind == "tvzv":
            if self._table is None:
                raise InputError(f"{self._who()}kind 'tvzv' needs the calibration table (table=)")
            return kind, (_NAN, _NAN), (0.0, 1.0), 0.0, _NAN, _NAN  # designed in step()
        if self._fixed is None:
            raise InputError(f"{self._who()}kind {kind!r} needs fixed=(omega_rad_s, zeta)")
        amps, times = SHAPERS[kind].function(*self._fixed)
        last = times[-1]
        return kind, tuple(amps), tuple(t / last for t in times), last, *self._fixed

    def _apply(self, shape) -> None:
        self._kind, self._amps, self._c, self._D, self._omega, self._zeta = shape
        self._scheduled = self._kind == "tvzv"
        if self._scheduled and self._l3 == self._l3:  # known l3: design now
            self._design(self._l3)

    def _design(self, l3: float) -> None:
        self._design_l3, self._design_p = l3, self._p
        omega, zeta = self._grid.at(l3, self._p)  # eq. 14, f(l3, m_payload)
        a1, dt2 = _zv_raw(omega, zeta)  # eqs. 15-18
        self._amps = (a1, 1.0 - a1)  # sum exactly 1 (1 - a1 is exact for a1 in [0.5, 1])
        self._D, self._omega, self._zeta = dt2, omega, zeta

    def set_kind(self, kind: str, *, fixed: tuple[float, float] | None = None) -> None:
        """Switch shaper without a bump; the history is kept. ``fixed`` replaces (omega, zeta)."""
        old_fixed = self._fixed
        if fixed is not None:
            self._fixed = self._check_fixed(fixed)
        try:
            shape = self._shape(kind)
        except InputError:
            self._fixed = old_fixed  # a refused switch changes nothing
            raise
        self._ensure_capacity(self._longest_delay())
        if self._d == 0.0:
            self._pending = None
            self._apply(shape)
        else:
            self._pending = shape  # applied once the current delays have shrunk to zero

    # -- the tick -------------------------------------------------------------------------------
    def step(self, u: float, l3: float, payload_kg: float | None = None) -> float:
        """One tick: push ``u``, return the shaped command. ``l3`` (m) and ``payload_kg`` (kg;
        None or NaN: the previous value) schedule "tvzv"."""
        u = float(u)
        if u - u != 0.0:  # NaN or +-inf
            raise InputError(f"{self._who()}command {u!r} is not finite")
        buf = self._buf
        n = len(buf)
        k = self._k + 1
        self._k = k
        buf[k % n] = u
        flat = self._flat  # the history before this sample was constant (= flat)
        if flat is not None:
            if u != flat:
                self._flat = None
            if self._pending is not None:  # constant history: switch at once
                shape, self._pending = self._pending, None
                self._apply(shape)
        if self._scheduled:
            if payload_kg is not None:
                p = float(payload_kg)
                if p == p:  # a NaN payload holds the previous one
                    self._p = p
            l3 = float(l3)
            if l3 == l3:  # a NaN l3 holds the previous length
                self._l3 = l3
            if self._l3 == self._l3:
                # re-design only when l3 or the payload moved by more than the design resolution
                # (0.5 mm changes omega by < 0.01 %; it halves the tick's shaper cost in motion)
                if (abs(self._l3 - self._design_l3) >= DESIGN_RESOLUTION_L3_M
                        or abs(self._p - self._design_p) >= DESIGN_RESOLUTION_KG):
                    self._design(self._l3)
            elif self._D == 0.0 and self._omega != self._omega:
                raise InputError(f"{self._who()}tvzv needs a measured l3, got {l3!r}")
        target = 0.0 if self._pending is not None else self._D
        d, dt = self._d, self._dt
        if flat is not None:  # the history behind the newest sample is constant: every read at
            d = target  # a delay > 0 sees the same value, so the delay may jump (first move after a switch)
        d = d + dt if target > d + dt else d - dt if target < d - dt else target
        self._d = d
        if d == 0.0:
            out = u
        else:
            amps, cs = self._amps, self._c
            # u + sum_j A_j (u(t - tau_j) - u): equal to sum_j A_j u(t - tau_j) as the A_j sum to
            # 1 (c_0 = 0: the first impulse reads u itself), and exactly u for a constant history
            out = u
            rate = self.rate_hz
            for j in range(1, len(amps)):
                x = cs[j] * d * rate  # delay in ticks
                i = int(x)
                f = x - i
                if f > 0.999999999:  # float noise just below a whole tick
                    i += 1
                    f = 0.0
                v = buf[(k - i) % n]
                if f > 0.0:
                    v += f * (buf[(k - i - 1) % n] - v)
                out += amps[j] * (v - u)
        if self._pending is not None and d == 0.0:
            shape, self._pending = self._pending, None
            self._apply(shape)
        return out

    def bypass(self, u: float) -> float:
        """E-stop: return ``u`` unshaped and fill the whole history with it (no jump on return)."""
        u = float(u)
        buf = self._buf
        buf[:] = [u] * len(buf)
        self._k += 1
        if self._pending is not None:  # a constant history makes any switch bumpless
            shape, self._pending = self._pending, None
            self._apply(shape)
        self._d = self._D
        self._flat = u
        return u

    # -- what the console shows -----------------------------------------------------------------
    @property
    def kind(self) -> str:
        """The kind being applied (a pending switch shows once the old delays reach zero)."""
        return self._kind

    @property
    def omega_n(self) -> float:
        """Design natural frequency, rad/s (nan for "none", and for "tvzv" before the first l3)."""
        return self._omega

    @property
    def zeta(self) -> float:
        """Design damping ratio (nan for "none", and for "tvzv" before the first l3)."""
        return self._zeta

    @property
    def payload_kg(self) -> float:
        """The basket load the "tvzv" design uses, kg (nan without a table)."""
        return self._p

    @property
    def delay_s(self) -> float:
        """The last impulse's applied delay, s (dT2 of eq. 18 for ZV once settled)."""
        return self._d

    @property
    def design_delay_s(self) -> float:
        """The last impulse's design delay, s (what delay_s converges to)."""
        return self._D

    @property
    def amplitudes(self) -> tuple[float, ...]:
        return tuple(self._amps)

    @property
    def times_s(self) -> tuple[float, ...]:
        """The impulse times applied now (design times scaled to :attr:`delay_s`)."""
        return tuple(c * self._d for c in self._c)

    @property
    def mean_delay_s(self) -> float:
        """sum(A_i t_i): extra travel after a stop = this times the flow (docs/design.md section 7)."""
        return sum(a * c * self._d for a, c in zip(self._amps, self._c))

    @property
    def history_len(self) -> int:
        return len(self._buf)


__all__ = ["KINDS", "SHAPERS", "ShaperDef", "AxisShaper", "zv", "zvd", "ei", "none",
           "residual_vibration", "insensitive_band", "design_for_l3", "max_zv_delay", "EI_MAX_ZETA",
           "TableGrid", "table_grid"]
