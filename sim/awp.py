"""The digital twin of the 24 m AWP: hydraulics -> rigid joints -> flexible boom -> sensors.

Public API (used by :class:`awp_console.link.twin.TwinLink`, the CAN vehicle node and scripts)::

    plant = AwpPlant(machine, initial=None, payload_kg=None, seed=None, jit=None)
    plant.set_demands(ValveDemands(...))   # flow demands, m^3/s, held until the next call
    plant.step(dt_s)                       # advance by dt_s in whole plant.step_s substeps
    plant.sensor_frame() -> SensorFrame    # what the ECU sees (accel samples since last call)
    plant.truth() -> Truth                 # ground truth, for experiments and the console only
    plant.truth_later() -> Truth           # the same, its fields computed when first read
    plant.set_payload(kg); plant.reset(joints=None, payload_kg=None)

Model (one fixed step ``plant.step_s``):
- valves: spool lag discretised exactly per step, deadband, saturation at max flow, pressure
  compensation (flow independent of load until the compensator loses its margin);
- actuators: flow-driven (the valves are flow-demand sections), piston/annulus areas by
  direction with a reversal inside a step split at the zero crossing, end stops;
- boom: one dominant mode per plane (lift, slew) with omega, zeta, participation, static
  deflection and root compliance read from :mod:`sim.modal_table` every ``modal_refresh_s``;
  the modal oscillator is integrated exactly (ZOH) per step, forced by the joint's rigid
  angular acceleration; its equilibrium is the static deflection under gravity;
- sensors: lasers on the cylinder lengths (they include the oil compression), encoders,
  tip accelerometer (second difference of the true tip position over its sample period).

Where the parts live: parameters and the state layout :mod:`sim.plant_layout`; the boom's
modes :mod:`sim.boom_modes`; port pressures :mod:`sim.port_pressures`; the hot step
:mod:`sim.plant_step` (compiled by :mod:`sim.plant_jit`, run on one array holding all of its
arrays, :mod:`sim.plant_arena`); the sensor glue :mod:`sim.plant_sensors`; set-up and outputs
:mod:`sim.plant_base`; the plain reference step :mod:`sim.reference_step`.

Conventions (docs/interfaces.md): theta2 from the vertical, r = -l3 sin(theta2), z = l3 cos(theta2);
the lift-plane deflection is along d(tip)/d(theta2), the slew-plane one along d(tip)/d(theta1).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import operator

import numpy as np

from awp_console.jit import entry_point
from awp_console.signals import AccelSample, Reading, SensorFrame, ValveStatus
from awp_console.sim import plant_layout as L
from awp_console.sim.noise_streams import NoiseStreams
from awp_console.sim.plant_arena import pack
from awp_console.sim.plant_base import PlantBase, PlantJoints, Truth
from awp_console.sim.plant_jit import kernels
from awp_console.sim.plant_layout import G, StateView

__all__ = ["AwpPlant", "G", "LazyTruth", "PlantJoints", "Truth"]

_new = tuple.__new__
_TRUTH_FIELDS = tuple(f.name for f in dataclasses.fields(Truth))
_TIP_FIELDS = ("tip", "tip_rigid")  # what LazyTruth computes alone (AwpPlant.tips_of)
_object_new = object.__new__
_FRAME_FIELDS = tuple(f.name for f in dataclasses.fields(SensorFrame))
if _FRAME_FIELDS != (
    "t_s", "theta1_rad", "l_ab_m", "tele_stroke_m", "theta5_rad", "accel", "valves", "load_kg", "tilt_deg"
):  # fmt: skip
    raise ImportError(f"sim.awp: SensorFrame's fields changed to {_FRAME_FIELDS}; update AwpPlant.sensor_frame")


class _FrameDraft(SensorFrame):
    """A :class:`SensorFrame` being filled in: its layout without the frozen ``__setattr__``, so
    that :meth:`AwpPlant.sensor_frame` sets the fields as plain slot stores (a third of the cost
    of calling each slot's descriptor), then makes it a SensorFrame (``__class__``: same layout)."""

    __slots__ = ()
    __setattr__ = object.__setattr__  # (both: only then does the type take object's C-level setattr)
    __delattr__ = object.__delattr__


# what the frame reads: what the ECU sees (sim.plant_step.poll), then what sim.plant_step.stage_frame
# staged after it (its places in the slice below: the time, the load cell's record, the accelerometer's window)
_FRAME = slice(L.VIS, L.FRAME_ACC + L.FRAME_ACC_CAP * L.ACC_OUT)
_T, _LOAD_SEQ, _FIRST, _DUE, _ACC = (
    i - L.VIS for i in (L.FRAME_T, L.FRAME_LOAD_SEQ, L.FRAME_FIRST, L.FRAME_DUE, L.FRAME_ACC)
)


class LazyTruth(Truth):
    """A :class:`Truth` whose fields are computed when the first of them is read, from a copy
    of the plant's state vector taken when it was made (:meth:`AwpPlant.truth_later`): the
    closed loop makes one every tick and most are never read. Equal, hashable, printable and
    picklable as its values (every one of those reads the fields)."""

    __slots__ = ("_src",)

    def __getattr__(self, name: str):
        try:
            src = object.__getattribute__(self, "_src")
        except AttributeError:
            raise AttributeError(name) from None
        if src is None or name not in _TRUTH_FIELDS:
            raise AttributeError(name)
        plant, state, t_s = src
        s = np.frombuffer(state).tolist() if plant.compiled else state
        if name in _TIP_FIELDS:
            # the console reads only the tips of most ticks (its telemetry the tip, each display
            # frame the rigid one too): those two alone, the other fields stay lazy (_truth_of's
            # tips are these)
            _, rigid, tip = plant.tips_of(s)
            object.__setattr__(self, "tip", tip)
            object.__setattr__(self, "tip_rigid", rigid)
            return tip if name == "tip" else rigid
        full = plant._truth_of(s, t_s)
        for f in _TRUTH_FIELDS:
            object.__setattr__(self, f, getattr(full, f))
        object.__setattr__(self, "_src", None)
        return getattr(full, name)


_set_src = LazyTruth._src.__set__  # type: ignore[attr-defined]  # (its slot: LazyTruth is frozen)


class AwpPlant(StateView, PlantBase):
    """The 24 m AWP twin. See the module docstring for the API and the model.

    ``jit``: True = the compiled step (needs numba), False = the same step as Python, None = the
    compiled one when numba is there (environment AWP_TWIN_JIT=0 says no)."""

    def __init__(
        self,
        machine,
        *,
        initial=None,
        payload_kg: float | None = None,
        seed: int | None = None,
        jit: bool | None = None,
    ):
        PlantBase.__init__(self, machine, initial=initial, payload_kg=payload_kg, seed=seed)
        self._k = kernels(jit)
        self.compiled = self._k.compiled
        self.S = np.zeros(L.STATE_LEN) if self.compiled else [0.0] * L.STATE_LEN
        self._grid = None
        self._buf_n = -1
        self._arena: np.ndarray | None = None  # compiled: the step's arrays in one (sim.plant_arena)
        self._initial = initial
        self.reset(initial, self._payload0)
        # compiled: the step's entry point for the arena, loaded (or compiled) now, not in the first run_steps
        self._run = entry_point(self._k.run, np.empty(0), 0, 0.0) if self.compiled else None

    # -- the state vector's set-up --------------------------------------------------------
    def _invalidate_modal(self) -> None:
        self._stale()  # P, TL, TS are replaced
        sl = self.slice
        grid = (sl.l3_0, sl.dl3, float(sl.n_l3), sl.th_0, sl.dth, float(sl.n_th))
        if grid != self._grid:
            self._grid = grid
            P = self.params.vector(grid)
            self.P = np.array(P) if self.compiled else P
        self.S[L.PAYLOAD] = self.payload_kg
        if self.compiled:
            self.TL, self.TS = np.array(sl.lift), np.array(sl.slew)
        else:
            self.TL, self.TS = sl.lift, sl.slew
        self.S[L.MODAL_L3] = self.S[L.MODAL_TH2] = float("nan")

    def _refresh(self) -> None:
        self._k.refresh(self.S, self.P, self.TL, self.TS)

    th2_hist = L._Vector(L.H2A, 2, float, True)
    th1_hist = L._Vector(L.H1A, 2, float, True)
    last_accel = L._Vector(L.LAST_ACCEL, 3, float, True)

    @property
    def acc_hist(self) -> list[tuple[float, float, float]]:
        h = [float(v) for v in self.S[L.ACC_HIST : L.ACC_HIST + 6]]
        return [tuple(h[0:3]), tuple(h[3:6])]

    @acc_hist.setter
    def acc_hist(self, v) -> None:
        self.S[L.ACC_HIST : L.ACC_HIST + 6] = [float(e) for tip in v for e in tip]

    @property
    def t_s(self) -> float:
        """Plant time, s: n * dt (S[N] holds the step count n exactly, so no int() is needed)."""
        return self._sv[L.N] * self.dt

    def set_demands(self, d) -> None:
        """PlantBase.set_demands, stored straight into the state vector."""
        S = self._sv
        S[L.U], S[L.U + 1], S[L.U + 2], S[L.U + 3] = self._valve_fractions(d)

    # -- outputs --------------------------------------------------------------------------
    def truth(self) -> Truth:
        """PlantBase.truth from one copy of the state vector (the same arithmetic)."""
        return self._truth_of(self.S[: L.CORE_LEN].tolist() if self.compiled else self.S, self.t_s)

    def truth_later(self) -> Truth:
        """:meth:`truth` of now, computed when one of its fields is first read (:class:`LazyTruth`)."""
        t = _object_new(LazyTruth)
        # a copy, the plant steps on (compiled: as bytes, one object, half an array copy's cost)
        _set_src(t, (self, self._core_copy(), self._sv[L.N] * self.dt))  # (t_s's arithmetic)
        return t

    def tips_of(self, s) -> tuple[float, tuple[float, float, float], tuple[float, float, float]]:
        """(l3, the rigid tip, the deflected tip) of the state vector ``s`` (a list): the rigid
        kinematics with the lift and slew modal deflections qL, qS added at the tip."""
        x0, th2, qL, qS = s[L.POS], s[L.TH2], s[L.QL], s[L.QS]
        l3 = self.l3_ret + self.tele_ratio * s[L.POS + 2]
        s2, c2 = math.sin(th2), math.cos(th2)
        s1, c1 = math.sin(x0), math.cos(x0)
        r = self.L01 - l3 * s2
        rigid = (r * c1, r * s1, l3 * c2)
        r = self.L01 - l3 * s2 - c2 * qL
        tip = (r * c1 - s1 * qS, r * s1 + c1 * qS, l3 * c2 - s2 * qL)
        return l3, rigid, tip

    def flow_of(self, s, i: int) -> float:
        """Axis ``i``'s delivered flow in state ``s``, m^3/s: none while it sits on an end stop
        and pushes into it."""
        yi, ci = s[L.Y + i], L.COMP + 2 * i
        stop = s[L.AT_STOP + i] != 0.0 and (yi > 0.0) == (s[L.POS + i] >= self.stops[i][1])
        return 0.0 if stop else yi * (s[ci] if yi > 0.0 else s[ci + 1]) * self.qmax[i]

    def _truth_of(self, s, t_s: float) -> Truth:
        """The :class:`Truth` of the plant's state vector ``s`` (a list) at time ``t_s``."""
        x0, x1, x2, x3 = s[L.POS : L.POS + 4]
        qL, qS = s[L.QL], s[L.QS]
        l3, rigid, tip = self.tips_of(s)
        j = PlantJoints(x0, s[L.TH2], l3, x3)
        flows = [self.flow_of(s, i) for i in range(4)]
        pr = s[L.PRESS : L.PRESS + 8]
        pay = s[L.PAYLOAD]
        return Truth(
            t_s,
            j,
            tip,
            rigid,
            x0 + x3,
            qL,
            qS,
            s[L.QSL],
            *s[L.MODE : L.MODE + 4],
            pay,
            pay > self.rated_kg + 1e-9,
            tuple(flows),
            ((pr[0], pr[1]), (pr[2], pr[3]), (pr[4], pr[5]), (pr[6], pr[7])),
            x1 + s[L.LEVER] * s[L.JL] * qL,
            x2,
            tuple(s[L.LAST_ACCEL : L.LAST_ACCEL + 3]),
            tuple(v != 0.0 for v in s[L.AT_STOP : L.AT_STOP + 4]),
        )

    def _make_sensors(self) -> None:
        super()._make_sensors()
        prm, sen = self.params, self.sensors
        chans = sen.noisy_channels()
        per_sample = [1 if ch.noise > 0.0 else 0 for ch in chans] + [0]
        per_sample[L.C_VALVE] += 8 if prm.pressure_noise[0] > 0.0 else 0
        if prm.every_load % prm.every[2]:
            raise ValueError("plant.load_cell: its rate must divide the lasers' rate")
        acc = self.s_acc
        self.noise = NoiseStreams(
            [ch.rng if ch.noise > 0.0 or i == L.C_VALVE else None for i, ch in enumerate(chans)]
            + [acc.rng if acc.noise > 0.0 else None],
            per_sample,
            self._k.noise_refill,
            [0] * len(chans) + [3],
        )
        # what the ECU sees before the first reading arrives (the channels' initial readings)
        S = self.S
        for i, ch in enumerate((sen.s_slew, sen.s_lift, sen.s_tele, sen.s_yaw, sen.s_load)):
            S[L.VIS + 2 * i], S[L.VIS + 2 * i + 1] = ch.latest
        for i in range(L.VIS_VALVE, L.VIS + L.VIS_LEN):
            S[i] = 0.0
        for i in range(6):
            S[L.VIS_SEQ + i] = -1.0
        S[L.RING_N] = 0.0
        S[L.YAW_HIST], S[L.YAW_HIST + 1] = acc.yaw_hist
        self._acc_q = np.zeros(L.ACC_Q_LEN) if self.compiled else [0.0] * L.ACC_Q_LEN  # (sim.plant_step.queue_accel)
        self._acc_q[L.ACC_LAT] = acc.latency
        self._views()
        self._acc_r = 0.0  # the accelerometer records handed out (a count: the queue's first to hand out)
        self._load_seq, self._load = None, None  # the load cell's last reading in a frame, its record
        self._every_accel, self._every_sample = prm.every[1], prm.every[2]
        self.noise.ensure(1)
        self._buffers(1)
        self._k.sample(S, self.P, self.noise.Z, self.noise.H, self.n)
        self.noise.used(1)
        self._k0 = self.n  # the step count the noise streams' account is kept to
        self._k.stage_frame(S, self._acc_q, self.t_s, 0, 0)
        self._stale()  # new noise streams and queue

    def _buffers(self, n: int) -> None:
        """The accelerometer's record buffer for the samples of n steps."""
        if n > self._buf_n:
            na = (n // self.params.every[1] + 1) * L.ACC_OUT
            self._EA = np.empty(na) if self.compiled else [0.0] * na
            self._buf_n = n
            self._stale()

    def _stale(self) -> None:
        """One of the step's arrays was replaced: the next run_steps prepares (and packs) first."""
        self._arena = None
        self._n_ok = 0

    # -- stepping -------------------------------------------------------------------------
    def run_steps(self, n: int) -> None:
        """``n`` plant steps (the hot loop, :func:`sim.plant_step.advance`: the sensors' noise,
        quantisation and latency included); the accelerometer's samples join its queue."""
        if n <= 0:
            return
        if n > self._n_ok:  # the buffers may run short (or an array was replaced)
            self._prepare(n)
        self._n_ok -= n
        if self._run is not None:
            self._run(self._arena, n, self._acc_r)
        else:  # the Python step, on the plant's lists (sim.plant_arena.run's calls)
            S, k = self.S, self._k
            na = k.advance(S, self.P, self.TL, self.TS, n, self._EA, self.noise.Z, self.noise.H)[0]
            now = S[L.N] * self.dt
            k.stage_frame(S, self._acc_q, now, *k.queue_accel(self._acc_q, self._EA, na, now, int(self._acc_r)))
        if self.faults.active:  # (the dict, not PlantFaults.__bool__: one call less per tick)
            self.faults.after_steps(self, n * self.dt)

    def _prepare(self, n: int) -> None:
        """Buffers for ``n`` steps and more: the noise streams' account and refill, the
        accelerometer's record buffer, the arena (compiled); ``_n_ok``, the steps they cover."""
        noise, k, k0 = self.noise, self.n, self._k0
        es, ea = self._every_sample, self._every_accel
        # the events in steps (k0, k] are k // e - k0 // e: the account by the step count, not per call
        noise.used(k // es - k0 // es, k // ea - k0 // ea)
        self._k0 = k
        noise.ensure(n // es + 1, n // ea + 1)
        n_ok = min((k // es + noise.budget + 1) * es, (k // ea + noise.budget_accel + 1) * ea) - 1 - k
        self._buffers(n_ok)
        if self.compiled and (self._arena is None or noise.Z.base is not self._arena):  # (Z: the noise grew it)
            self._pack()
        self._n_ok = n_ok

    def _pack(self) -> None:
        """The step's arrays into a new arena (:mod:`sim.plant_arena`), the plant's attributes its views."""
        noise = self.noise
        parts = (self.S, self.P, self.TL, self.TS, self._EA, noise.Z, noise.H, self._acc_q)
        self._arena, (self.S, self.P, self.TL, self.TS, self._EA, noise.Z, noise.H, self._acc_q) = pack(parts)
        self._views()

    def _views(self) -> None:
        """What the per-tick reads and writes take: ``_sv``, S (compiled, a memoryview of it: an
        element read or written at about half numpy's cost); ``_frame_values()``, S[_FRAME] as a
        list; ``_core_copy()``, a copy of S[:CORE_LEN] (compiled, as bytes); ``_qv``, the
        accelerometer's queue (compiled, a memoryview)."""
        if self.compiled:
            self._sv, self._qv = memoryview(self.S), memoryview(self._acc_q)
            self._frame_values, self._core_copy = self._sv[_FRAME].tolist, self._sv[: L.CORE_LEN].tobytes
        else:
            self._sv, self._qv = self.S, self._acc_q
            self._frame_values = functools.partial(operator.getitem, self.S, _FRAME)
            self._core_copy = functools.partial(operator.getitem, self.S, slice(0, L.CORE_LEN))

    def accel_due(self) -> tuple[AccelSample, ...]:
        """The accelerometer samples whose latency is over now, taken from the queue (what
        :meth:`sensor_frame` reports as ``accel``; a sample is reported once)."""
        return self._accel_due(self._frame_values())

    def _accel_due(self, v: list[float]) -> tuple[AccelSample, ...]:
        """:meth:`accel_due` from the frame's values ``v``: the queue's window the step staged, its
        records from there (or, when it staged none, from the queue)."""
        d = v[_DUE]
        if d == self._acc_r:  # handed out already (or none due)
            return ()
        self._acc_r = d
        r = v[_FIRST]  # (later than the count handed out when the queue dropped records)
        if d - r == 2:  # a 200 Hz accelerometer read at 100 Hz: written out, half the cost of the loop
            a = _ACC
            return (
                _new(AccelSample, (v[a], v[a + 1], v[a + 2], v[a + 3])),
                _new(AccelSample, (v[a + 4], v[a + 5], v[a + 6], v[a + 7])),
            )
        if d - r <= L.FRAME_ACC_CAP:
            rec = v[_ACC : _ACC + int(d - r) * L.ACC_OUT]
        else:
            o = L.ACC_RING + (int(r) % L.ACC_CAP) * L.ACC_OUT
            rec = self._qv[o : o + int(d - r) * L.ACC_OUT]
            if self.compiled:
                rec = rec.tolist()
        return tuple(
            [_new(AccelSample, (rec[i], rec[i + 1], rec[i + 2], rec[i + 3])) for i in range(0, len(rec), L.ACC_OUT)]
        )

    def reading_value(self, group: int) -> float:
        """The value the ECU sees now of reading ``group`` (0 slew encoder, 1 lift laser, 2 tele
        laser, 3 yaw encoder, 4 load cell): :meth:`sensor_frame`'s, without building the frame."""
        return float(self.S[L.VIS + 2 * group])

    def sensor_frame(self) -> SensorFrame:
        """What the ECU sees now: the readings the step's latency queues show
        (:func:`sim.plant_step.poll`), the accelerometer samples due since the last call."""
        v = self._frame_values()
        now, acc, ts = v[_T], self._accel_due(v), v[10]
        new = _new  # the named tuples made without their Python-level __new__ (every field given)
        f = _object_new(_FrameDraft)
        f.t_s = now
        f.theta1_rad = new(Reading, (v[0], v[1]))
        f.l_ab_m = new(Reading, (v[2], v[3]))
        f.tele_stroke_m = new(Reading, (v[4], v[5]))
        f.theta5_rad = new(Reading, (v[6], v[7]))
        f.accel = acc
        f.valves = (
            new(ValveStatus, (v[11], v[15], v[16], 0, ts)),
            new(ValveStatus, (v[12], v[17], v[18], 0, ts)),
            new(ValveStatus, (v[13], v[19], v[20], 0, ts)),
            new(ValveStatus, (v[14], v[21], v[22], 0, ts)),
        )
        if v[_LOAD_SEQ] != self._load_seq:  # a new load reading (10 Hz): the last one's Reading kept till then
            self._load_seq, self._load = v[_LOAD_SEQ], new(Reading, (v[8], v[9]))
        f.load_kg = self._load
        f.tilt_deg = new(Reading, (self.sensors.tilt_deg, now))  # the chassis tilt sensor
        f.__class__ = SensorFrame
        faults = self.faults
        return faults.frame(f) if faults.active else f  # what the instructor broke (sim/faults.py)
