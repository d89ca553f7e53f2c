"""The CAN link: the ECU side of the machine's bus (any python-can interface).

``CanLink(machine, interface="virtual", channel="awp", bitrate=None, read_only=False, **bus_options)``
sends :class:`ValveDemands` as ``ValveCommand`` and builds :class:`SensorFrame` from ``BoomSensors``,
``BasketSensors``, ``TipAccel`` and ``ValveStatus*`` (``assets/can/awp.dbc``).

Time: link time is the sum of ``advance(dt)`` calls (the control loop paces it on a real bus).
A reading's time is its arrival time minus the sensor's nominal latency from the machine file,
the best an ECU can do without a time stamp in the frame; accelerometer samples that arrive
together are spread back at the accelerometer's rate.

Faults: stale readings (older than ``stale_cycles`` cycles, base class) make the controller stop
(its own ramp) and this link raise a DM1 with the reading's SPN, FMI 9 (abnormal update rate),
repeated at the DM1 cycle, plus the ``stale`` bit in ``EcuStatus``. Bad frames are counted in
:attr:`stats` and ignored. ``read_only=True`` is monitor mode: listen, decode everything (also the
demands another ECU sends, the joystick and DM1), never transmit.

``lockstep=(node, ...)``: in-process nodes on a ``virtual`` bus (:class:`sim.vehicle.VehicleNode`)
stepped by ``advance`` right after link time moves; receiving is then polled, deterministically.
"""

from __future__ import annotations

from typing import Any

from awp_console.link.base import MachineLink
from awp_console.link.can_bus import bus_config
from awp_console.link.can_node import CanEndpoint
from awp_console.link.codec import (ALARM_BITS, BASKET_SENSORS, BOOM_SENSORS, DM1, ECU_STATUS, FMI_ABNORMAL_UPDATE_RATE,
                                    JOYSTICK, MODE_FLOW, MODE_STOP, SPN, TIP_ACCEL, VALVE_COMMAND, VALVE_STATUS,
                                    CanCodec, Dtc, Joystick)
from awp_console.link.signals import AXES, AccelSample, Reading, SensorFrame, ValveDemands, ValveStatus

ECU_MODE_OPEN_LOOP, ECU_MODE_STOP = 1, 3
_KIND_ALARMS = {"alive": "alive", "out_of_range": "out_of_range", "malformed": "malformed",
                "unknown": "malformed", "bus_errors": "bus_error", "reconnects": "recovered"}


class SensorAssembler:
    """Latest decoded messages -> :class:`SensorFrame` (shared by the CAN link and replay)."""

    def __init__(self, machine: Any, codec: CanCodec):
        s = machine.sensors
        self.codec = codec
        self._lat = {"theta1_rad": s.slew_encoder.latency_s, "l_ab_m": s.lift_laser.latency_s,
                     "tele_stroke_m": s.tele_laser.latency_s, "theta5_rad": s.yaw_encoder.latency_s}
        self._accel_lat = s.tip_accelerometer.latency_s
        self._accel_dt = 1.0 / s.tip_accelerometer.rate_hz
        self._valve_lat = s.valve_status.latency_s
        self._accel_raw: list[tuple[dict[str, float], float]] = []
        self.demands_seen: ValveDemands | None = None
        self.joystick: Joystick | None = None
        self.dtc: Dtc | None = None
        self.ecu_status: dict[str, float] | None = None

    def on_message(self, name: str, values: dict[str, float], t_s: float) -> None:
        if name == TIP_ACCEL:
            self._accel_raw.append((values, t_s))
        elif name == VALVE_COMMAND:
            self.demands_seen = CanCodec.demands(values, t_s)
        elif name == JOYSTICK:
            self.joystick = CanCodec.joystick(values)
        elif name == DM1:
            self.dtc = CanCodec.dtc(values)
        elif name == ECU_STATUS:
            self.ecu_status = values

    def _accel(self) -> tuple[AccelSample, ...]:
        raw, self._accel_raw = self._accel_raw, []
        out = []
        n = len(raw)
        for i, (v, t) in enumerate(raw):
            # samples drained in one batch share an arrival time; spread them back at the rate
            same_after = sum(1 for _, t2 in raw[i + 1:] if t2 == t)
            out.append(CanCodec.accel(v, t - self._accel_lat - same_after * self._accel_dt))
        return tuple(out) if n else ()

    def frame(self, latest: dict[str, tuple[dict[str, float], float]], now_s: float) -> SensorFrame | None:
        boom, basket = latest.get(BOOM_SENSORS), latest.get(BASKET_SENSORS)
        if boom is None or basket is None:
            return None
        (b, tb), (k, tk) = boom, basket
        lat = self._lat
        valves = []
        for axis in AXES:
            v = latest.get(VALVE_STATUS[axis])
            valves.append(CanCodec.valve_status(v[0], v[1] - self._valve_lat) if v else ValveStatus(0.0, 0.0, 0.0, 0, -1.0))
        # the load cell's latency is plant knowledge, not in the ECU's sensor list: arrival time
        load = Reading(k["BasketLoad"], tk) if k["LoadValid"] == 1 else None
        return SensorFrame(
            now_s,
            Reading(b["Theta1"], tb - lat["theta1_rad"]),
            Reading(b["LiftCylinderLength"], tb - lat["l_ab_m"]),
            Reading(b["TeleStroke"], tb - lat["tele_stroke_m"]),
            Reading(k["Theta5"], tk - lat["theta5_rad"]),
            self._accel(),
            tuple(valves),
            load,
        )


class CanLink(MachineLink):
    def __init__(self, machine: Any, *, interface: str = "virtual", channel: str = "awp",
                 bitrate: int | None = None, read_only: bool = False, lockstep: tuple[Any, ...] = (),
                 rx: str = "auto", dbc: str | None = None, raw_listeners: tuple = (), **bus_options: Any):
        super().__init__(machine, read_only=read_only)
        if rx not in ("auto", "poll", "thread"):
            raise ValueError(f"CanLink: rx must be 'auto', 'poll' or 'thread', got {rx!r}")
        self._t = 0.0
        self.lockstep = tuple(lockstep)
        threaded = rx == "thread" or (rx == "auto" and not self.lockstep)
        codec = CanCodec(dbc) if dbc else CanCodec()
        self.sensors = SensorAssembler(machine, codec)
        self.node = CanEndpoint(bus_config(interface, channel, bitrate, bus_options), lambda: self._t,
                                codec=codec, threaded=threaded, read_only=self.read_only,
                                on_message=self.sensors.on_message, raw_listeners=tuple(raw_listeners),
                                name="ecu")
        self.codec = codec
        self._status_every = codec.cycle_s(ECU_STATUS)
        self._dm1_every = codec.cycle_s(DM1)
        self._next_status = 0.0
        self._next_dm1 = 0.0
        self.active_dtc: Dtc | None = None
        self._dtc_count: dict[int, int] = {}

    @property
    def time_s(self) -> float:
        return self._t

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
    def demands_seen(self) -> ValveDemands | None:
        """The last ValveCommand seen on the bus (another ECU's, in monitor mode)."""
        return self.sensors.demands_seen

    @property
    def dtc_seen(self) -> Dtc | None:
        return self.sensors.dtc

    # -- hooks ------------------------------------------------------------------------------------
    def _receive(self, timeout_s: float | None) -> SensorFrame | None:
        self.node.poll(timeout_s or 0.0)
        return self.sensors.frame(self.node.latest, self._t)

    def _send(self, demands: ValveDemands) -> None:
        frame = self._last_frame
        stale = self.stale_signals(frame, self._t) if frame is not None else []
        self._update_dtc(stale)
        mode = MODE_STOP if self.active_dtc else MODE_FLOW
        self.node.send(VALVE_COMMAND, lambda a: self.codec.encode_demands(demands, a, mode))
        self._housekeeping(stale)

    def _update_dtc(self, stale: list[str]) -> None:
        if stale:
            spn = SPN[stale[0]]
            if self.active_dtc is None or self.active_dtc.spn != spn:
                self._dtc_count[spn] = self._dtc_count.get(spn, 0) + 1
                self.active_dtc = Dtc(spn, FMI_ABNORMAL_UPDATE_RATE, self._dtc_count[spn])
                self.node.report(f"stale sensor {', '.join(stale)}: controlled stop, DM1 SPN {spn} FMI 9")
                self._next_dm1 = self._t  # send at once
        elif self.active_dtc is not None:
            self.node.report(f"sensors fresh again: DM1 SPN {self.active_dtc.spn} cleared")
            self.active_dtc = None
            self._next_dm1 = self._t

    def _housekeeping(self, stale: list[str]) -> None:
        t = self._t
        if t + 1e-9 >= self._next_status:
            self._next_status = t + self._status_every
            c = self.node.counts
            bits = ALARM_BITS["stale"] if stale else 0
            for key, alarm in _KIND_ALARMS.items():
                if c[key]:
                    bits |= ALARM_BITS[alarm]
            errors = c["unknown"] + c["malformed"] + c["out_of_range"] + c["alive"]
            mode = ECU_MODE_STOP if self.active_dtc else ECU_MODE_OPEN_LOOP
            self.node.send(ECU_STATUS, lambda a: self.codec.encode_ecu_status(mode, bits, errors, a))
        if t + 1e-9 >= self._next_dm1:
            self._next_dm1 = t + self._dm1_every
            dtc = self.active_dtc
            self.node.send(DM1, lambda a: self.codec.encode_dm1(dtc, a))

    def _advance(self, dt_s: float) -> None:
        self._t += dt_s
        for node in self.lockstep:
            node.step(dt_s)
        self.node.check()

    def _close(self) -> None:
        self.node.close()
