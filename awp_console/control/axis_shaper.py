"""One flow demand shaped at the control rate: :class:`AxisShaper`.

The controller makes one for the lift flow (lift-plane mode) and one for the slew flow (lateral
mode): eq. 19 lists only the lift entry and drops the slew flow (docs/design.md section 3).
Delays are read from a ring buffer of past commands with linear interpolation between ticks, so
a delay of 0.5731 s is 57.31 ticks, not 57.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

from awp_console.config.awp import ShaperTable
from awp_console.control.shaper_table import HALF_PI, TableGrid, max_zv_delay
from awp_console.control.shapers import KINDS, SHAPERS, check_mode, zvd
from awp_console.errors import InputError

_NAN = float("nan")
_PI = math.pi
_floor = math.floor
# (kind, amplitudes, delay fractions c_i, design last delay s, omega rad/s, zeta)
_Shape = tuple[str, tuple[float, ...], tuple[float, ...], float, float, float]

# tvzv re-designs (eq. 14-18) when l3, the payload estimate or the elevation moved by at least this
DESIGN_RESOLUTION_L3_M = 5e-4
DESIGN_RESOLUTION_KG = 0.25
DESIGN_RESOLUTION_RAD = 5e-4  # 0.03 deg: omega moves < 0.02 %
DEADBAND_PULSE_FACTOR = 1.00005  # a deadband pulse is this much of the band: just outside it


class AxisShaper:
    """Shapes one flow demand at ``rate_hz``.

    - ``kind``: one of :data:`KINDS`; "zv", "zvd", "ei" use ``fixed`` = (omega_rad_s, zeta),
      "tvzv" designs a ZV every tick from the measured ``l3``, the elevation, the payload estimate
      and ``table`` (eqs. 14-18, eq. 14 extended to f(l3, elevation, m_payload) along the axes the
      table has).
    - Payload and elevation: ``step(u, l3, payload_kg, theta2_rad)``; None (or NaN) keeps the
      previous value, which starts at ``payload_kg=`` of the constructor or else the table's first
      row, and at ``elevation_rad=`` of the constructor (default 0: horizontal). The elevation
      is theta2 + 90 deg (theta2 as the lift sensor measures it).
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
    - ``deadband_m3s`` (the valve's deadband, > 0: on): the valve delivers no flow for a demand
      inside +-deadband, so a shaped stop's tail (the second impulse's end of the ramp) would be
      lost and the shaper's impulse balance with it (on the twin the lost tail alone left 10 % of
      the unshaped vibration at some poses). In a stop's tail (the unshaped command is zero) a
      demand inside the band is not sent as is: its volume is carried and sent as pulses at the
      band's edge (error feedback: the first tick in the band steps to the edge, later ones send
      a pulse once half a pulse is owed). Elsewhere the demand passes unchanged. No step is
      larger than the band and the tail keeps its sign; it ends within a few ticks.
    """

    def __init__(
        self,
        kind: str,
        rate_hz: float,
        *,
        table: ShaperTable | None = None,
        fixed: tuple[float, float] | None = None,
        initial: float = 0.0,
        name: str = "",
        payload_kg: float | None = None,
        elevation_rad: float = 0.0,
        deadband_m3s: float = 0.0,
    ):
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
        self._p = (
            float(payload_kg) if payload_kg is not None else (self._grid.ps[0] if self._grid is not None else _NAN)
        )
        if not math.isfinite(elevation_rad):
            raise InputError(f"shaper elevation {elevation_rad!r} rad must be finite")
        self._e = float(elevation_rad)
        if not (math.isfinite(deadband_m3s) and deadband_m3s >= 0.0):
            raise InputError(f"shaper deadband {deadband_m3s!r} m^3/s must be a finite number >= 0")
        self._db = float(deadband_m3s)
        self._db_pulse = DEADBAND_PULSE_FACTOR * self._db  # just outside the band: delivered
        self._db_owed = 0.0  # volume inside the band not yet sent, m^3 (flow units x s)
        self._db_last = 0.0  # the last demand sent
        self._db_sign = 1.0  # the sign of the stop's tail being sent through the band
        self._fixed: tuple[float, float] | None = None
        if fixed is not None:
            self._fixed = self._check_fixed(fixed)
        self._buf: list[float] = [float(initial)] * 2
        self._k = 0  # index of the newest sample (tick counter)
        self._ensure_capacity(self._longest_delay())
        self._pending: _Shape | None = None
        self._l3 = _NAN
        self._design_l3 = self._design_p = self._design_e = math.inf  # nothing designed yet
        self._zs = 1.0  # sqrt(1 - zeta^2) of the current tvzv design (set with its zeta)
        self._apply(self._shape(kind))
        self._d = self._D  # history is constant: start at the design delay
        self._flat: float | None = float(initial)  # the whole history equals this (None: not)

    # -- set-up (never in the tick) -------------------------------------------------------------
    def _check_fixed(self, fixed: Iterable[float]) -> tuple[float, float]:
        try:
            omega, zeta = (float(v) for v in fixed)
        except (TypeError, ValueError):
            raise InputError(f"{self._who()}fixed must be (omega_rad_s, zeta), got {fixed!r}") from None
        check_mode(omega, zeta)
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

    def _shape(self, kind: str) -> _Shape:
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

    def _apply(self, shape: _Shape) -> None:
        self._kind, self._amps, self._c, self._D, self._omega, self._zeta = shape
        self._scheduled = self._kind == "tvzv"
        if self._scheduled and self._l3 == self._l3:  # known l3: design now
            self._design(self._l3)

    def _design(self, l3: float) -> None:
        self._design_l3, self._design_p, self._design_e = l3, self._p, self._e
        assert self._grid is not None  # "tvzv" (the only kind designed here) needs the table
        omega, zeta = self._grid.at(l3, self._p, self._e)  # eq. 14, f(l3, m_payload, elevation)
        if zeta != self._zeta:  # A1 depends on zeta alone: zv_raw's operations, written out
            s = math.sqrt(1.0 - zeta * zeta)
            a1 = 1.0 / (1.0 + math.exp(-zeta * math.pi / s))
            self._amps = (a1, 1.0 - a1)  # sum exactly 1 (1 - a1 is exact for a1 in [0.5, 1])
            self._zs = s
        self._D, self._omega, self._zeta = math.pi / (omega * self._zs), omega, zeta  # eqs. 15-18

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
    def step(self, u: float, l3: float, payload_kg: float | None = None, theta2_rad: float | None = None) -> float:
        """One tick: push ``u``, return the shaped command. ``l3`` (m), ``payload_kg`` (kg) and
        ``theta2_rad`` (the measured boom angle; None or NaN: the previous value) schedule "tvzv"."""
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
            p = self._p
            if payload_kg is not None:
                x = float(payload_kg)
                if x == x:  # a NaN payload holds the previous one
                    self._p = p = x
            e = self._e
            if theta2_rad is not None:
                x = float(theta2_rad) + HALF_PI
                if x == x:  # a NaN angle holds the previous elevation
                    self._e = e = x
            x = float(l3)
            if x == x:  # a NaN l3 holds the previous length
                self._l3 = x
            else:
                x = self._l3
            if x == x:
                # re-design only when l3, the payload or the elevation moved by more than the resolution
                # (0.5 mm changes omega by < 0.01 %; it halves the tick's shaper cost in motion);
                # abs(a) >= r written as a >= r or a <= -r (the same test, NaN included)
                a = x - self._design_l3
                b = p - self._design_p
                c = e - self._design_e
                if (
                    a >= DESIGN_RESOLUTION_L3_M
                    or a <= -DESIGN_RESOLUTION_L3_M
                    or b >= DESIGN_RESOLUTION_KG
                    or b <= -DESIGN_RESOLUTION_KG
                    or c >= DESIGN_RESOLUTION_RAD
                    or c <= -DESIGN_RESOLUTION_RAD
                ):
                    # _design(x) written out
                    self._design_l3, self._design_p, self._design_e = x, p, e
                    omega, zeta = self._grid.at(x, p, e)  # type: ignore[union-attr]  # tvzv has its table
                    if zeta != self._zeta:  # A1 depends on zeta alone
                        zs = math.sqrt(1.0 - zeta * zeta)
                        a1 = 1.0 / (1.0 + math.exp(-zeta * _PI / zs))
                        self._amps = (a1, 1.0 - a1)
                        self._zs = zs
                    self._D, self._omega, self._zeta = _PI / (omega * self._zs), omega, zeta
            elif self._D == 0.0 and self._omega != self._omega:
                raise InputError(f"{self._who()}tvzv needs a measured l3, got {l3!r}")
        pending = self._pending
        target = 0.0 if pending is not None else self._D
        dt = self._dt
        d = target if flat is not None else self._d  # the history behind the newest sample is
        # constant: every read at a delay > 0 sees the same value, so the delay may jump (first move
        # after a switch)
        d = d + dt if target > d + dt else d - dt if target < d - dt else target
        self._d = d
        if d == 0.0:
            out = u
        else:
            amps = self._amps
            # u + sum_j A_j (u(t - tau_j) - u): equal to sum_j A_j u(t - tau_j) as the A_j sum to
            # 1 (c_0 = 0: the first impulse reads u itself), and exactly u for a constant history
            rate = self.rate_hz
            out = u
            cs = self._c
            for j in range(1, len(amps)):
                x = cs[j] * d * rate  # delay in ticks
                i = _floor(x)  # int(x) for x >= 0 (a delay), the cheaper call
                f = x - i
                if f > 0.999999999:  # float noise just below a whole tick
                    i += 1
                    f = 0.0
                v = buf[(k - i) % n]
                if f > 0.0:
                    v += f * (buf[(k - i - 1) % n] - v)
                out += amps[j] * (v - u)
        if pending is not None and d == 0.0:
            self._pending = None
            self._apply(pending)
        db = self._db
        if db > 0.0:
            if u != 0.0 or out > db or out < -db:  # _through_deadband's pass-through, written out
                self._db_owed = 0.0
                self._db_last = out
                return out
            return self._through_deadband(out, u)
        return out

    def _through_deadband(self, want: float, u: float) -> float:
        """The demand to send for ``want`` through the valve's deadband (see the class doc):
        only in a stop's tail (the unshaped command ``u`` is zero, the shaped one decays to zero
        with one sign), so the treatment never adds a reversal or a step larger than the band."""
        db = self._db
        prev = self._db_last
        if u != 0.0 or want > db or want < -db:
            self._db_owed = 0.0
            self._db_last = want
            return want
        edge = self._db_pulse
        if prev > edge or prev < -edge:  # entering the band: the tail's sign, first step to its edge
            self._db_sign = 1.0 if prev > 0.0 else -1.0
            self._db_owed = 0.0
            out = self._db_sign * self._db_pulse
        else:
            sign = self._db_sign
            owed = sign * (self._db_owed + want * self._dt)  # along the tail's sign
            out = sign * self._db_pulse if owed >= 0.5 * self._db_pulse * self._dt else 0.0
        self._db_owed += (want - out) * self._dt
        self._db_last = out
        return out

    def bypass(self, u: float) -> float:
        """E-stop: return ``u`` unshaped and fill the whole history with it (no jump on return)."""
        u = float(u)
        buf = self._buf
        buf[:] = [u] * len(buf)
        self._k += 1
        self._db_owed = 0.0
        self._db_last = u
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
    def elevation_rad(self) -> float:
        """The boom elevation the "tvzv" design uses, rad (theta2 + 90 deg)."""
        return self._e

    def shown(self) -> tuple[float, float, float]:
        """(:attr:`omega_n`, :attr:`zeta`, :attr:`delay_s`) in one call (the controller's status)."""
        return self._omega, self._zeta, self._d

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


__all__ = [
    "AxisShaper",
    "DEADBAND_PULSE_FACTOR",
    "DESIGN_RESOLUTION_KG",
    "DESIGN_RESOLUTION_L3_M",
    "DESIGN_RESOLUTION_RAD",
]
