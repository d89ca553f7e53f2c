"""A listen-only view of the machine on its bus: frames in, the decoded machine state out.

:class:`BusMonitor` takes frames (from a bus or a log, :meth:`BusMonitor.feed`) and gives
:meth:`BusMonitor.state`: frame counts (ours and other nodes'), message rates over the last
``window_s``, the ECU's alarms (``EcuStatus``), the active faults (DM1 and the valve sections'
fault bits), the joints (from the measured actuators, eq. 12 inverted) and the valve demands the
ECU sends. It owns no bus and has no way to transmit.

Every call into the project's codec lives in :class:`_Decoder` (one small place): when the
mapping changes, only it follows. A view above ``link/`` (it uses the controller's kinematics for
the joints; ``link/`` imports no ``control``).
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Any

import can

from awp_console.signals import AXES

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

STATE_KEYS = ("t_s", "frames", "other_node_frames", "rates_hz", "alarms", "faults", "joints", "demands")
JOINT_KEYS = ("theta1_deg", "theta2_deg", "l3_m", "theta5_deg")
DEMAND_KEYS = ("slew_m3s", "lift_m3s", "tele_m3s", "yaw_m3s")


class _Decoder:
    """The project's codec and sensor assembly, read-only (no bus): the monitor's one decoder."""

    def __init__(self, machine: AwpMachine):
        from awp_console.control.kinematics import Kinematics
        from awp_console.link.can_link import SensorAssembler
        from awp_console.link.can_node import CanEndpoint
        from awp_console.link.codec import ALARM_BITS, codec_for

        self._t = 0.0
        codec = codec_for(machine)  # the machine file's mapping
        self.codec = codec
        self.sensors = SensorAssembler(machine, codec)
        self.node = CanEndpoint(
            None, lambda: self._t, codec=codec, read_only=True, on_message=self.sensors.on_message, name="monitor"
        )
        self.kin = Kinematics(machine)
        self._alarm_bits = ALARM_BITS

    def ours(self, msg: can.Message) -> bool:
        """A frame of one of the messages the mapping knows (else another node's)."""
        return self.codec.name_of(msg) is not None

    def handle(self, msg: can.Message, t_s: float) -> str | None:
        """Check and decode one of our frames; its message name, or None if rejected."""
        self._t = t_s
        return self.node.handle(msg, t_s)

    def rejected(self) -> dict[str, int]:
        c = self.node.counts
        return {k: c[k] for k in ("malformed", "checksum", "out_of_range", "alive")}

    def joints(self, t_s: float) -> dict[str, float | None] | None:
        frame = self.sensors.frame(self.node.latest, t_s)
        if frame is None:
            return None
        try:
            theta2 = math.degrees(self.kin.theta2_from_l_ab(frame.l_ab_m.value))
        except ValueError:  # an impossible cylinder length on the bus: shown as unknown
            theta2 = None
        return {
            "theta1_deg": math.degrees(frame.theta1_rad.value),
            "theta2_deg": theta2,
            "l3_m": self.kin.l3_from_stroke(frame.tele_stroke_m.value),
            "theta5_deg": math.degrees(frame.theta5_rad.value),
        }

    def demands(self) -> dict[str, float] | None:
        d = self.sensors.demands_seen
        return None if d is None else dict(zip(DEMAND_KEYS, d.as_tuple()))

    def alarms(self) -> list[str]:
        status = self.sensors.ecu_status
        if status is None:
            return []
        bits = int(status["AlarmBits"])
        seen: set[int] = set()
        out = []
        for name, bit in self._alarm_bits.items():  # names sharing a bit: the first one
            if bits & bit and bit not in seen:
                seen.add(bit)
                out.append(name)
        return out

    def faults(self, t_s: float) -> list[dict[str, Any]]:
        from awp_console.link.codec import VALVE_STATUS

        out: list[dict[str, Any]] = [
            {"source": "DM1", "spn": d.spn, "fmi": d.fmi, "occurrences": d.occurrences, "red_stop": d.red_stop}
            for d in self.sensors.dtcs
        ]
        for axis in AXES:
            v = self.node.latest.get(VALVE_STATUS[axis])
            if v is not None and (fault := self.codec.valve_status(v[0], v[1], axis).fault):
                out.append({"source": f"valve {axis}", "fault_bits": int(fault)})
        return out


class BusMonitor:
    """Feed frames in (``feed``); ``state()`` is the decoded machine state as a JSON-able dict."""

    def __init__(self, machine: AwpMachine, *, window_s: float = 1.0):
        self._dec = _Decoder(machine)
        self.window_s = window_s
        self.frames = 0
        self.other_node_frames = 0
        self._t0: float | None = None
        self.t_s = 0.0
        self._seen: dict[str, deque[float]] = {}

    def feed(self, msg: can.Message, t_s: float | None = None) -> str | None:
        """One frame (``t_s``: its time, default its time stamp); its message name or None."""
        t = msg.timestamp if t_s is None else t_s
        if self._t0 is None:
            self._t0 = t
        self.t_s = max(self.t_s, t - self._t0)
        self.frames += 1
        if not self._dec.ours(msg):
            self.other_node_frames += 1
            return None
        name = self._dec.handle(msg, self.t_s)
        if name is not None:
            self._seen.setdefault(name, deque()).append(self.t_s)
        return name

    def rates_hz(self) -> dict[str, float]:
        """Frames per second of each message over the last ``window_s`` (to the latest frame):
        intervals over their span; one frame in the window: 1 / window; none: 0."""
        out = {}
        lo = self.t_s - self.window_s
        for name, times in sorted(self._seen.items()):
            while times and times[0] <= lo + 1e-9:
                times.popleft()
            n = len(times)
            if n > 1 and times[-1] > times[0]:
                out[name] = (n - 1) / (times[-1] - times[0])
            else:
                out[name] = n / self.window_s
        return out

    def state(self) -> dict[str, Any]:
        return {
            "t_s": self.t_s,
            "frames": self.frames,
            "other_node_frames": self.other_node_frames,
            "rates_hz": self.rates_hz(),
            "alarms": self._dec.alarms(),
            "faults": self._dec.faults(self.t_s),
            "joints": self._dec.joints(self.t_s),
            "demands": self._dec.demands(),
            "rejected": self._dec.rejected(),
        }
