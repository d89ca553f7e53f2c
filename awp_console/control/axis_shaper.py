"""One flow demand shaped at the control rate: :class:`AxisShaper`.

The controller makes one for the lift flow (lift-plane mode) and one for the slew flow (lateral
mode): eq. 19 lists only the lift entry and drops the slew flow (docs/design.md section 3).
Delays are read from a ring buffer of past commands with linear interpolation between ticks, so
a delay of 0.5731 s is 57.31 ticks, not 57.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

from awp_console.config.awp import ShaperTable
from awp_console.control import shaper_kernel as sk
from awp_console.control.shaper_jit import kernels
from awp_console.control.shaper_table import max_zv_delay, table_grid
from awp_console.control.shapers import KINDS, SHAPERS, check_mode, zvd
from awp_console.errors import InputError
from awp_console.jit import entry_point

_NAN = float("nan")
# (kind, amplitudes, delay fractions c_i, design last delay s, omega rad/s, zeta)
_Shape = tuple[str, tuple[float, ...], tuple[float, ...], float, float, float]

# tvzv re-designs (eq. 14-18) when l3, the payload estimate or the elevation moved by at least this
DESIGN_RESOLUTION_L3_M = sk.RES_L3
DESIGN_RESOLUTION_KG = sk.RES_KG
DESIGN_RESOLUTION_RAD = sk.RES_RAD  # 0.03 deg: omega moves < 0.02 %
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

    The tick's arithmetic is :mod:`awp_console.control.shaper_kernel` on this shaper's state
    (``_S``, its slots named there), history (``_buf``) and table (``_G``): compiled with numba
    (arrays), or Python on lists (:mod:`awp_console.control.shaper_jit`).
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
        self._table = table
        grid = table_grid(table) if table is not None else None
        if payload_kg is not None and not math.isfinite(payload_kg):
            raise InputError(f"shaper payload {payload_kg!r} kg must be finite")
        if not math.isfinite(elevation_rad):
            raise InputError(f"shaper elevation {elevation_rad!r} rad must be finite")
        if not (math.isfinite(deadband_m3s) and deadband_m3s >= 0.0):
            raise InputError(f"shaper deadband {deadband_m3s!r} m^3/s must be a finite number >= 0")
        k = self._kern = kernels()
        S: Any = [0.0] * sk.STATE_SIZE  # a list, or an array for the compiled tick
        S[sk.CELL : sk.CELL + sk.CELL_SIZE] = sk.new_cell()
        S[sk.RATE] = self.rate_hz
        S[sk.DT] = 1.0 / self.rate_hz
        S[sk.P] = float(payload_kg) if payload_kg is not None else (grid.ps[0] if grid is not None else _NAN)
        S[sk.E] = float(elevation_rad)
        S[sk.DB] = float(deadband_m3s)
        S[sk.DB_PULSE] = DEADBAND_PULSE_FACTOR * S[sk.DB]  # just outside the band: delivered
        S[sk.DB_SIGN] = 1.0  # the sign of the stop's tail being sent through the band
        S[sk.L3] = _NAN
        S[sk.DL3] = S[sk.DP] = S[sk.DE] = math.inf  # nothing designed yet
        S[sk.ZS] = 1.0  # sqrt(1 - zeta^2) of the current tvzv design (set with its zeta)
        G: Any = grid.packed if grid is not None else [0.0, 0.0, 0.0]
        buf: Any = [float(initial)] * 2
        self._S, self._G, self._buf = S, G, buf
        self._n_g = len(G)
        self._A: Any = None  # compiled: state | table | history in one array (shaper_kernel.step_packed)
        if k.compiled:
            self._pack(S, G, buf)
        self._fixed: tuple[float, float] | None = None
        if fixed is not None:
            self._fixed = self._check_fixed(fixed)
        self._ensure_capacity(self._longest_delay())
        self._pending: _Shape | None = None
        self._apply(self._shape(kind))
        S = self._S  # (a view into the packed array, once packed)
        S[sk.D] = S[sk.D_DESIGN]  # history is constant: start at the design delay
        S[sk.FLAT], S[sk.FLAT_V] = 1.0, float(initial)  # the whole history equals this
        self._bind()

    def _bind(self) -> None:
        """The fused tick for this state's types (compiled: its entry point, no type dispatch)."""
        k = self._kern
        if self._A is not None and k.step_packed is not None:
            self._step = entry_point(k.step_packed, self._A, self._n_g, 0.0, 0.0, 0.0, 0.0)
        else:
            self._step = entry_point(k.step, self._S, self._buf, self._G, 0.0, 0.0, 0.0, 0.0)

    def _pack(self, S: Any, G: Any, buf: Any) -> None:
        """State, table and history back to back in one float64 array, ``_S``, ``_G``, ``_buf``
        views into it: the compiled tick's one array argument (the controller's output stage
        passes ``_A`` too, read every tick: a history that grows is a new array)."""
        import numpy as np

        n_s, g_end = len(S), len(S) + len(G)
        A = np.empty(g_end + len(buf))
        A[:n_s], A[n_s:g_end], A[g_end:] = S, G, buf
        self._A, self._S, self._G, self._buf = A, A[:n_s], A[n_s:g_end], A[g_end:]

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
        old, m, k = self._buf, len(self._buf), int(self._S[sk.K])
        if n <= m:
            return
        oldest = float(old[(k + 1) % m])
        new: Any = [oldest] * n
        for j in range(m):  # newest first, same absolute tick indices
            new[(k - j) % n] = float(old[(k - j) % m])
        if self._A is not None:
            self._pack(self._S, self._G, new)
        else:
            self._buf = new
        if hasattr(self, "_step"):
            self._bind()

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
        S = self._S
        self._kind, amps, cs, S[sk.D_DESIGN], S[sk.OMEGA], S[sk.ZETA] = shape
        if len(amps) > sk.MAX_IMPULSES:
            raise InputError(f"{self._who()}{len(amps)} impulses: at most {sk.MAX_IMPULSES}")
        S[sk.N_IMP] = len(amps)
        for j, (a, c) in enumerate(zip(amps, cs)):
            S[sk.AMP + j], S[sk.C + j] = a, c
        S[sk.SCHED] = 1.0 if self._kind == "tvzv" else 0.0
        if S[sk.SCHED] and S[sk.L3] == S[sk.L3]:  # known l3: design now
            self._kern.design(S, self._G, float(S[sk.L3]))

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
        if self._S[sk.D] == 0.0:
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
        p = _NAN if payload_kg is None else float(payload_kg)
        th = _NAN if theta2_rad is None else float(theta2_rad)
        if self._pending is None:
            A = self._A
            if A is not None:
                out = self._step(A, self._n_g, u, float(l3), p, th)
            else:
                out = self._step(self._S, self._buf, self._G, u, float(l3), p, th)
            if out != out:
                raise self.no_l3(l3)
            return float(out)
        return self._step_switching(u, float(l3), p, th)

    def _step_switching(self, u: float, l3: float, p: float, th: float) -> float:
        """:func:`shaper_kernel.step` in its pieces, with a kind switch pending: it is applied at
        once on a constant history, else when the old delays have shrunk to zero."""
        k, S, buf = self._kern, self._S, self._buf
        flat = k.push(S, buf, u)
        if flat and self._pending is not None:  # constant history: switch at once
            shape, self._pending = self._pending, None
            self._apply(shape)
        if S[sk.SCHED] and not k.schedule(S, self._G, l3, p, th):
            raise self.no_l3(l3)
        pending = self._pending
        out = k.output(S, buf, u, flat, pending is not None)
        if pending is not None and S[sk.D] == 0.0:
            self._pending = None
            self._apply(pending)
        return float(k.deadband(S, out, u))

    def no_l3(self, l3: float) -> InputError:
        """The error of a "tvzv" tick that has never had a measured l3 (``l3``: this tick's)."""
        return InputError(f"{self._who()}tvzv needs a measured l3, got {l3!r}")

    def bypass(self, u: float) -> float:
        """E-stop: return ``u`` unshaped and fill the whole history with it (no jump on return)."""
        u = float(u)
        buf, S = self._buf, self._S
        buf[:] = [u] * len(buf)
        S[sk.K] += 1
        S[sk.DB_OWED] = 0.0
        S[sk.DB_LAST] = u
        if self._pending is not None:  # a constant history makes any switch bumpless
            shape, self._pending = self._pending, None
            self._apply(shape)
        S[sk.D] = S[sk.D_DESIGN]
        S[sk.FLAT], S[sk.FLAT_V] = 1.0, u
        return u

    # -- what the console shows -----------------------------------------------------------------
    @property
    def kind(self) -> str:
        """The kind being applied (a pending switch shows once the old delays reach zero)."""
        return self._kind

    @property
    def omega_n(self) -> float:
        """Design natural frequency, rad/s (nan for "none", and for "tvzv" before the first l3)."""
        return float(self._S[sk.OMEGA])

    @property
    def zeta(self) -> float:
        """Design damping ratio (nan for "none", and for "tvzv" before the first l3)."""
        return float(self._S[sk.ZETA])

    @property
    def payload_kg(self) -> float:
        """The basket load the "tvzv" design uses, kg (nan without a table)."""
        return float(self._S[sk.P])

    @property
    def elevation_rad(self) -> float:
        """The boom elevation the "tvzv" design uses, rad (theta2 + 90 deg)."""
        return float(self._S[sk.E])

    def shown(self) -> tuple[float, float, float]:
        """(:attr:`omega_n`, :attr:`zeta`, :attr:`delay_s`) in one call (the controller's status)."""
        v = self._S[sk.D : sk.ZETA + 1]  # D, D_DESIGN, OMEGA, ZETA: one slice, not three reads
        d, _, omega, zeta = v.tolist() if self._kern.compiled else v
        return omega, zeta, d

    @property
    def delay_s(self) -> float:
        """The last impulse's applied delay, s (dT2 of eq. 18 for ZV once settled)."""
        return float(self._S[sk.D])

    @property
    def design_delay_s(self) -> float:
        """The last impulse's design delay, s (what delay_s converges to)."""
        return float(self._S[sk.D_DESIGN])

    def _impulses(self, first: int) -> tuple[float, ...]:
        S = self._S
        return tuple(float(S[first + j]) for j in range(int(S[sk.N_IMP])))

    @property
    def amplitudes(self) -> tuple[float, ...]:
        return self._impulses(sk.AMP)

    @property
    def times_s(self) -> tuple[float, ...]:
        """The impulse times applied now (design times scaled to :attr:`delay_s`)."""
        d = float(self._S[sk.D])
        return tuple(c * d for c in self._impulses(sk.C))

    @property
    def mean_delay_s(self) -> float:
        """sum(A_i t_i): extra travel after a stop = this times the flow (docs/design.md section 7)."""
        d = float(self._S[sk.D])
        return sum(a * c * d for a, c in zip(self.amplitudes, self._impulses(sk.C)))

    @property
    def deadband_m3s(self) -> float:
        """The valve deadband the stop's tail is sent through, m^3/s (0: off)."""
        return float(self._S[sk.DB])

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
