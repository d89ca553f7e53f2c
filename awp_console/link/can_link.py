"""The CAN link: the ECU side of the machine's bus (any python-can interface).

``CanLink(machine, interface="virtual", channel="awp", bitrate=None, read_only=False, **bus_options)``
sends :class:`ValveDemands` as ``ValveCommand`` and builds :class:`SensorFrame` from ``BoomSensors``,
``BasketSensors``, ``TipAccel`` and ``ValveStatus*`` (``assets/can/awp.dbc``).

Time (``clock``): "monotonic" (the default on a real bus) makes ``time_s`` the process's
``time.monotonic()`` (since the link opened) and stamps every frame on reception with it, so
staleness is the age of the last valid frame on the receiver's own clock, however the loop is
paced; on a socketcand bus on this host the hub's wall-clock stamp also tells how long a frame sat
in a queue (after the ECU process was stopped, a backlog is old, not fresh). "link" (lockstep
rigs) makes ``time_s`` the sum of ``advance(dt)`` calls, the simulated time of the nodes it steps.
A reading's time is its reception time minus the sensor's nominal latency from the machine file,
the best an ECU can do without a time stamp in the frame; accelerometer samples that arrive
together are spread back at the accelerometer's rate. A signal made invalid by bad frames (E2E:
CRC, sequence counter, :mod:`awp_console.link.e2e`) has no valid time: its readings carry
``t_s = -inf`` and so are stale.

Faults: stale readings (older than ``stale_cycles`` cycles, base class) make the controller stop
(its own ramp) and this link raise a DTC with the reading's SPN, FMI 9 (abnormal update rate),
plus the ``stale`` bit in ``EcuStatus``; the controller's own active faults arrive through
:meth:`report_faults`. DM1 carries every active DTC, one frame each (see the DBC comment of DM1),
at once when the set changes and then every DM1 cycle. Bad frames are counted in :attr:`stats` and
ignored. ``read_only=True`` is monitor mode: listen, decode everything (also the demands another
ECU sends, the joystick and DM1), never transmit.

``lockstep=(node, ...)``: in-process nodes on a ``virtual`` bus
(:class:`awp_console.link.vehicle_node.VehicleNode`) stepped by ``advance`` right after link time
moves; receiving is then polled, deterministically.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, Protocol

import can

from awp_console.errors import InputError
from awp_console.link.base import MachineLink
from awp_console.link.can_bus import bus_config
from awp_console.link.can_node import CanEndpoint
from awp_console.link.codec import (
    ALARM_BITS,
    DM1,
    DM1_MAX_DTCS,
    FMI_ABNORMAL_UPDATE_RATE,
    MODE_FLOW,
    MODE_STOP,
    READING_KEYS,
    SPN,
    CanCodec,
    Dtc,
    Joystick,
    codec_for,
)
from awp_console.signals import AXES, AccelSample, Fault, Reading, SensorFrame, ValveDemands, ValveStatus

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine
    from awp_console.config.can_map import CanMap

ECU_MODE_OPEN_LOOP, ECU_MODE_STOP = 1, 3
CLOCKS = ("auto", "link", "monotonic")
NEVER = -math.inf  # the time of a reading that has no valid frame (none yet, or E2E invalid)
_LOCAL_HOSTS = ("127.0.0.1", "localhost", "::1")


class Stepped(Protocol):
    """An in-process node stepped in lockstep by :meth:`CanLink.advance` (a VehicleNode)."""

    def step(self, dt_s: float) -> None: ...


#: the latest accepted message of each name: (decoded signal values, arrival time s)
_Latest = dict[str, tuple[dict[str, float], float]]
_KIND_ALARMS = {
    "alive": "alive",
    "checksum": "checksum",
    "out_of_range": "out_of_range",
    "malformed": "malformed",
    "unknown": "malformed",
    "bus_errors": "bus_error",
    "reconnects": "recovered",
}


_NO_STATUS = ValveStatus(0.0, 0.0, 0.0, 0, NEVER)  # a valve section not heard from yet
_tuple_new = tuple.__new__  # a named tuple from one tuple, without its __new__'s keyword frame


class SensorAssembler:
    """Latest decoded messages -> :class:`SensorFrame` (shared by the CAN link and replay).

    Which message carries which reading is the codec's mapping. A reading sent as "not available"
    or "error" (NaN), or whose node flags a sensor fault, is invalid: it keeps its last valid value
    and gets no valid time (``t_s = -inf``), so it is stale at once."""

    def __init__(self, machine: AwpMachine, codec: CanCodec):
        s = machine.sensors
        self.codec = codec
        self._lat = {
            "theta1_rad": s.slew_encoder.latency_s,
            "l_ab_m": s.lift_laser.latency_s,
            "tele_stroke_m": s.tele_laser.latency_s,
            "theta5_rad": s.yaw_encoder.latency_s,
        }
        self._accel_lat = s.tip_accelerometer.latency_s
        self._accel_dt = 1.0 / s.tip_accelerometer.rate_hz
        self._valve_lat = s.valve_status.latency_s
        self._accel_raw: list[tuple[dict[str, float], float]] = []
        self.demands_seen: ValveDemands | None = None
        self.joystick: Joystick | None = None
        self.joystick_t_s = NEVER  # when the last valid joystick frame arrived
        self.joystick_frames = 0  # joystick frames accepted (valid or not)
        self.dtcs: tuple[Dtc, ...] = ()  # the last complete DM1 set seen
        self._dm1_parts: dict[int, Dtc] = {}
        self.ecu_status: dict[str, float] | None = None
        self._cmd: dict[str, dict[str, float]] = {}
        c = codec
        self._readings = {name: (key, c.message_of(key)) for name, key in READING_KEYS.items()}
        self._faults = {
            key: (f, c.message_of(f))
            for key, f in (
                ("sensor.theta1", "sensor.boom_fault"),
                ("sensor.l_ab", "sensor.boom_fault"),
                ("sensor.tele_stroke", "sensor.boom_fault"),
                ("sensor.theta5", "sensor.basket_fault"),
            )
            if c.has(f) and c.message_of(f) == c.message_of(key)
        }
        self._accel_msg = c.message_of("sensor.accel_x")
        self._status_msgs = {axis: c.message_of(f"status.{axis}.flow") for axis in AXES}
        self._joy_msg = c.message_of("joystick.axis1") if c.has("joystick.axis1") else None
        self._ecu_msg = c.message_of("ecu.mode")
        #: the messages on_message acts on (a reading's is read from the latest by frame())
        self.handled = frozenset(
            n for n in (self._accel_msg, *c.command_messages, self._joy_msg, DM1, self._ecu_msg) if n is not None
        )
        self._last_good = {name: sum(c.si_range(key)) / 2 for name, (key, _m) in self._readings.items()}
        self.required = tuple(dict.fromkeys(m for _k, m in self._readings.values()))
        #: frame()'s readings in SensorFrame order: (name, message, its read, its fault's read or
        #: None, latency); a read is (quantity, signal, scale, offset): si's, inline (signal None: si)
        self._plan = tuple(
            (
                name,
                msg,
                self._read(key),
                self._read(self._faults[key][0]) if key in self._faults else None,
                self._lat[name],
            )
            for name, (key, msg) in self._readings.items()
        )
        self._accel_reads = tuple(self._read(f"sensor.accel_{x}") for x in "xyz")
        self._status_plan = tuple(self._status_msgs.items())
        self._load_read = self._read("sensor.load")
        self._load_msg = c.message_of("sensor.load") if c.has("sensor.load") else None
        load = (self._load_msg,) if self._load_msg is not None else ()
        #: the messages frame() reads (their E2E validity)
        self.checked = tuple(dict.fromkeys((*self.required, *self._status_msgs.values(), *load)))

    def _read(self, key: str) -> tuple[str, str | None, float, float]:
        lin = self.codec.linear(key)
        return (key, None, 0.0, 0.0) if lin is None else (key, *lin)

    def on_message(self, name: str, values: dict[str, float], t_s: float) -> None:
        if name not in self.handled:
            return  # a reading's message: frame() reads it from the latest
        if name == self._accel_msg:
            self._accel_raw.append((values, t_s))
        elif name in self.codec.command_messages:
            self._cmd[name] = values
            self.demands_seen = self.codec.demands_of(self._cmd, t_s)
        elif name == self._joy_msg:
            self.joystick = self.codec.joystick(values)
            self.joystick_t_s = t_s if self.joystick.valid else NEVER
            self.joystick_frames += 1
        elif name == DM1:
            self._on_dm1(values)
        elif name == self._ecu_msg:
            self.ecu_status = values

    @property
    def dtc(self) -> Dtc | None:
        return self.dtcs[0] if self.dtcs else None

    def _on_dm1(self, values: dict[str, float]) -> None:
        dtc, count, index = CanCodec.dtc(values), int(values["DtcCount"]), int(values["DtcIndex"])
        if dtc is None or count == 0:
            self.dtcs, self._dm1_parts = (), {}
            return
        if index == 0:
            self._dm1_parts = {}
        self._dm1_parts[index] = dtc
        if len(self._dm1_parts) >= count and all(i in self._dm1_parts for i in range(count)):
            self.dtcs = tuple(self._dm1_parts[i] for i in range(count))

    def _accel(self) -> tuple[AccelSample, ...]:
        raw, self._accel_raw = self._accel_raw, []
        if not raw:
            return ()
        out = []
        si, lat, dt = self.codec.si, self._accel_lat, self._accel_dt
        (kx, sx, cx, ox), (ky, sy, cy, oy), (kz, sz, cz, oz) = self._accel_reads
        later: dict[float, int] = {}  # arrival time -> samples after this one with that time
        for v, t in reversed(raw):
            # samples drained in one batch share an arrival time; spread them back at the rate
            same_after = later[t] = later.get(t, -1) + 1
            ax = cx * v[sx] + ox if sx is not None else si(kx, v)  # codec.accel: si of each, inline
            ay = cy * v[sy] + oy if sy is not None else si(ky, v)
            az = cz * v[sz] + oz if sz is not None else si(kz, v)
            if ax == ax and ay == ay and az == az:  # a sample with a not-available or error axis is dropped
                out.append(_tuple_new(AccelSample, (t - lat - same_after * dt, ax, ay, az)))
        out.reverse()
        return tuple(out)

    def frame(self, latest: _Latest, now_s: float, valid: Callable[[str], bool] | None = None) -> SensorFrame | None:
        """The frame from the latest accepted messages; ``valid(name)`` False (E2E invalid)
        gives that message's readings no valid time (``t_s = -inf``)."""
        for m in self.required:
            if m not in latest:
                return None
        bad = () if valid is None else {m for m in self.checked if not valid(m)}
        si, last_good = self.codec.si, self._last_good
        r = []
        for name, msg, (key, sig, scale, offset), fault, lat in self._plan:
            values, t = latest[msg]
            v = scale * values[sig] + offset if sig is not None else si(key, values)
            good = v == v and msg not in bad
            if good and fault is not None:  # the node flags the sensor faulty
                fkey, fsig, fscale, foffset = fault
                good = (fscale * values[fsig] + foffset if fsig is not None else si(fkey, values)) != 1
            if good:
                last_good[name] = v
                r.append(_tuple_new(Reading, (v, t - lat)))
            else:
                r.append(_tuple_new(Reading, (last_good[name], NEVER)))
        valves = []
        status, valve_lat = self.codec.valve_status, self._valve_lat
        for axis, name in self._status_plan:
            e = latest.get(name)
            if e is None:
                valves.append(_NO_STATUS)
            else:
                st = status(e[0], e[1] - valve_lat if name not in bad else NEVER, axis)
                if st.flow_m3s != st.flow_m3s:  # not available / error: no valid time
                    st = ValveStatus(0.0, 0.0, 0.0, st.fault, NEVER)
                valves.append(st)
        load = None
        if self._load_msg is not None:
            lm = latest.get(self._load_msg)
            if lm is not None:
                key, sig, scale, offset = self._load_read
                kg = scale * lm[0][sig] + offset if sig is not None else si(key, lm[0])
                # the load cell's latency is plant knowledge, not in the ECU's sensor list: arrival time
                load = _tuple_new(Reading, (kg, lm[1])) if kg == kg and self._load_msg not in bad else None
        return SensorFrame(now_s, r[0], r[1], r[2], r[3], self._accel(), tuple(valves), load)


class CanLink(MachineLink):
    def __init__(
        self,
        machine: AwpMachine,
        *,
        interface: str = "virtual",
        channel: str = "awp",
        bitrate: int | None = None,
        read_only: bool = False,
        lockstep: tuple[Stepped, ...] = (),
        rx: str = "auto",
        dbc: str | None = None,
        can_map: CanMap | None = None,
        raw_listeners: tuple[Callable[[can.Message], None], ...] = (),
        clock: str = "auto",
        **bus_options: Any,
    ):
        super().__init__(machine, read_only=read_only)
        if rx not in ("auto", "poll", "thread"):
            raise ValueError(f"CanLink: rx must be 'auto', 'poll' or 'thread', got {rx!r}")
        if clock not in CLOCKS:
            raise ValueError(f"CanLink: clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        self._t = 0.0
        self.lockstep = tuple(lockstep)
        self.clock = ("link" if self.lockstep else "monotonic") if clock == "auto" else clock
        self._t0 = time.monotonic()
        threaded = rx == "thread" or (rx == "auto" and not self.lockstep)
        codec = codec_for(machine, can_map, dbc)
        self.sensors = SensorAssembler(machine, codec)
        if codec.map is not None and codec.map.filter_foreign:
            bus_options.setdefault("can_filters", codec.can_filters())
        if bitrate is None and codec.map is not None and interface not in ("virtual", "socketcand"):
            bitrate = codec.map.bitrate_bps  # the mapping's bitrate for a real interface
        cfg = bus_config(interface, channel, bitrate, bus_options)
        wall = self.clock == "monotonic" and interface == "socketcand" and cfg.get("host") in _LOCAL_HOSTS
        now = (lambda: self._t) if self.clock == "link" else (lambda: time.monotonic() - self._t0)
        self._now = now
        self.node = CanEndpoint(
            cfg,
            now,
            codec=codec,
            threaded=threaded,
            read_only=self.read_only,
            on_message=self.sensors.on_message,
            notify=self.sensors.handled,
            raw_listeners=tuple(raw_listeners),
            name="ecu",
            wall_stamps=wall,
        )
        self.codec = codec
        self._status_msg = codec.message_of("ecu.mode")
        self._status_every = codec.cycle_s(self._status_msg)
        self._dm1_every = codec.cycle_s(DM1)
        self._next_status = 0.0
        self._next_dm1 = 0.0
        self.stale_dtcs: tuple[Dtc, ...] = ()  # this link's own: stale readings
        self.controller_faults: tuple[Fault, ...] = ()  # the latest report_faults
        self.dm1_set: tuple[Dtc, ...] = ()  # what DM1 broadcasts
        self._dm1_from: tuple[Dtc, ...] | None = None  # the stale DTCs the set was last made with
        self._dtc_count: dict[tuple[int, int], int] = {}
        self._valid = self.node.signal_valid

    @property
    def time_s(self) -> float:
        return self._t if self.clock == "link" else time.monotonic() - self._t0

    @property
    def active_dtc(self) -> Dtc | None:
        """The first active DTC of this link's own (a stale reading), or None."""
        return self.stale_dtcs[0] if self.stale_dtcs else None

    @property
    def stats(self) -> dict[str, int]:
        """Frame and fault counters (rx, tx, unknown, malformed, out_of_range, alive, bus_errors, ...)."""
        return self.node.counts

    @property
    def events(self) -> list[tuple[float, str]]:
        """Reported faults, (link time, text), oldest first."""
        return list(self.node.events)

    @property
    def joystick(self) -> Joystick | None:
        return self.sensors.joystick

    @property
    def joystick_t_s(self) -> float:
        """Link time of the last valid joystick frame (-inf: none)."""
        return self.sensors.joystick_t_s

    @property
    def demands_seen(self) -> ValveDemands | None:
        """The last ValveCommand seen on the bus (another ECU's, in monitor mode)."""
        return self.sensors.demands_seen

    @property
    def dtc_seen(self) -> Dtc | None:
        return self.sensors.dtc

    @property
    def dtcs_seen(self) -> tuple[Dtc, ...]:
        """The last complete DM1 set seen on the bus (another ECU's, in monitor mode)."""
        return self.sensors.dtcs

    # -- injected faults (the instructor's) ------------------------------------------------------
    def _inject(self, name: str, params: dict[str, float]) -> None:
        """``can_loss``: the link drops every frame both ways until cleared (the vehicle node and
        this ECU each see the other fall silent); the plant's faults belong to the twin."""
        if name != "can_loss":
            raise InputError(f"fault {name}: the CAN link injects only can_loss (the others need the twin)")
        if params:
            raise InputError(f"fault can_loss: takes no parameters, got {', '.join(params)}")
        self.node.cut = True

    def _clear(self, name: str | None) -> None:
        if name in (None, "can_loss"):
            self.node.cut = False

    def _injected(self) -> tuple[str, ...]:
        return ("can_loss",) if self.node.cut else ()

    # -- hooks ------------------------------------------------------------------------------------
    def _receive(self, timeout_s: float | None) -> SensorFrame | None:
        self.node.poll(timeout_s or 0.0)
        now = self.time_s
        node = self.node
        if node.clean(self.sensors.checked):  # no bad frame in any window: every signal valid
            return self.sensors.frame(node.latest, now)
        return self.sensors.frame(node.latest, now, lambda name: self._valid(name, now))

    def _send(self, demands: ValveDemands) -> None:
        frame = self._last_frame
        now = self.time_s
        stale = self.stale_signals(frame, now) if frame is not None else []
        self._update_stale(stale, now)
        mode = MODE_STOP if self.dm1_set and any(d.red_stop for d in self.dm1_set) else MODE_FLOW
        node, encode = self.node, self.codec.encode_command
        node.send_built([encode(name, demands, node.next_alive(name), mode) for name in self.codec.command_messages])
        out: list[can.Message] = []
        self._housekeeping(stale, now, out)  # after the commands: EcuStatus counts what their sending did
        if out:
            node.send_built(out)

    def _report_faults(self, faults: tuple[Fault, ...]) -> None:
        faults = tuple(faults)
        if faults == self.controller_faults and self._dm1_from is self.stale_dtcs and len(self.dm1_set) < DM1_MAX_DTCS:
            return  # the same DTCs as the set was made of (every tick, mostly none): the same set
        self.controller_faults = faults
        self._update_dm1_set(self.time_s)

    def _update_stale(self, stale: list[str], now: float) -> None:
        before = self.stale_dtcs
        if not stale and not before:
            return  # nothing stale, as before (every tick, mostly)
        spns = [SPN[name] for name in stale]
        if [d.spn for d in before] == spns:
            return
        self.stale_dtcs = tuple(
            self._dtc(spn, FMI_ABNORMAL_UPDATE_RATE)
            if spn not in [d.spn for d in before]
            else next(d for d in before if d.spn == spn)
            for spn in spns
        )
        if stale and not before:
            self.node.report(
                f"stale sensor {', '.join(stale)}: controlled stop, DM1 SPN {', '.join(str(s) for s in spns)} FMI 9"
            )
        elif stale:
            self.node.report(f"stale sensors now {', '.join(stale)}: DM1 SPN {', '.join(str(s) for s in spns)}")
        else:
            self.node.report(f"sensors fresh again: DM1 SPN {', '.join(str(d.spn) for d in before)} cleared")
        self._update_dm1_set(now)

    def _dtc(self, spn: int, fmi: int, red: bool = True) -> Dtc:
        key = (spn, fmi)
        self._dtc_count[key] = self._dtc_count.get(key, 0) + 1
        return Dtc(spn, fmi, self._dtc_count[key], red)

    def _update_dm1_set(self, now: float) -> None:
        """The DM1 set: this link's DTCs, then the controller's (one per SPN/FMI, at most 15)."""
        self._dm1_from = self.stale_dtcs
        out = list(self.stale_dtcs)
        keys = {(d.spn, d.fmi) for d in out}
        old = {(d.spn, d.fmi): d for d in self.dm1_set}
        for f in self.controller_faults:
            key = (int(f.spn), int(f.fmi))
            if key in keys:
                continue
            keys.add(key)
            out.append(old[key] if key in old else self._dtc(*key))
        out = out[:DM1_MAX_DTCS]
        if [(d.spn, d.fmi) for d in out] != [(d.spn, d.fmi) for d in self.dm1_set]:
            self.dm1_set = tuple(out)
            self._next_dm1 = now  # a change goes out at once

    def _housekeeping(self, stale: list[str], now: float, out: list[can.Message]) -> None:
        """EcuStatus and DM1 onto ``out`` when they fall due (built with their alive counters)."""
        t = now
        alive = self.node.next_alive
        if t + 1e-9 >= self._next_status:
            self._next_status = t + self._status_every
            c = self.node.counts
            bits = ALARM_BITS["stale"] if stale else 0
            for key, alarm in _KIND_ALARMS.items():
                if c[key]:
                    bits |= ALARM_BITS[alarm]
            errors = c["unknown"] + c["malformed"] + c["checksum"] + c["out_of_range"] + c["alive"]
            mode = ECU_MODE_STOP if self.dm1_set else ECU_MODE_OPEN_LOOP
            out.append(self.codec.encode_ecu_status(mode, bits, errors, alive(self._status_msg)))
        if t + 1e-9 >= self._next_dm1:
            self._next_dm1 = t + self._dm1_every
            dtcs = self.dm1_set
            if not dtcs:
                out.append(self.codec.encode_dm1(None, alive(DM1)))
                return
            red, amber = any(d.red_stop for d in dtcs), any(not d.red_stop for d in dtcs)
            out += [self.codec.encode_dm1(d, alive(DM1), i, len(dtcs), red, amber) for i, d in enumerate(dtcs)]

    def _advance(self, dt_s: float) -> None:
        if self.clock == "link":
            self._t += dt_s
        for node in self.lockstep:
            node.step(dt_s)
        self.node.check()

    def _close(self) -> None:
        self.node.close()
