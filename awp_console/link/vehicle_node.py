"""The vehicle node: the twin plant (:mod:`sim.awp`) on a CAN bus, as the real machine sits on its bus.

It consumes the valve command (valve block, address 0x80) and publishes the sensor and valve status
messages at their cycle times (the accelerometer sample by sample), E2E-protected like every node
of the bus, in whichever CAN mapping the machine file names (``can: {mapping: ...}``: our J1939
``ValveCommand`` or ISO 11783-7 auxiliary valve commands, one per section). It drives the plant itself, stepped in
``plant.step_s`` substeps with the fractional remainder carried (as the twin link steps it), so the
twin on a bus and the twin in process are the same machine. ``sim/`` knows nothing of this module.

Valve-node safety, judged on the node's own clock (``clock``: "sim", the plant's time, when a CAN
link steps the node in lockstep; "monotonic", time.monotonic(), when it runs as its own process):
a command older than ``stale_cycles`` cycles, a command signal made invalid by bad frames (E2E:
CRC, sequence counter), a demand sent as "not available" or "error", or a neutral command puts
every section to neutral. After a stale or
invalid command the node stays in fail-safe until a valid command with every demand zero arrives
(re-arm): an ECU that comes back from a pause cannot restart motion with what it commanded before.
The valve status reports the section's measured flow (what it delivers, not the demand) with fault
bits 1 (stale) / 2 (invalid) and state 2 (fail-safe).

In process: ``VehicleNode(machine, interface="virtual", channel="awp")`` stepped in lockstep
(:func:`virtual_rig`); the hub-and-process rig is :mod:`awp_console.link.rig`. As its own process: ``awp-console vehicle`` runs :meth:`VehicleNode.run`
paced to real time. Fault injection for tests: :attr:`muted` message names are not published;
:attr:`not_available` quantities (``sensor.theta1``, ...) are sent as J1939 "not available".
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from awp_console import collector
from awp_console.link.can_bus import bus_config
from awp_console.link.can_node import CanEndpoint
from awp_console.link.codec import (
    ACCEL_KEYS,
    BASKET_KEYS,
    BOOM_KEYS,
    READING_KEYS,
    STATE_FAILSAFE,
    STATE_FLOW,
    STATE_NEUTRAL,
    STATUS_KEYS,
    VALVE_FAULT_INVALID,
    VALVE_FAULT_NONE,
    VALVE_FAULT_STALE,
    codec_for,
)
from awp_console.link.frame_batch import FrameBatch
from awp_console.signals import AXES, NEUTRAL, SensorFrame, ValveDemands

if TYPE_CHECKING:
    import threading

    from awp_console.config.awp import AwpMachine
    from awp_console.config.can_map import CanMap
    from awp_console.link.can_link import CanLink

    # the package name, as everywhere (mypy does not follow the package-dir mapping: Any to it)
    from awp_console.sim.awp import AwpPlant
    from awp_console.sim.plant_base import Truth

CLOCKS = ("sim", "monotonic")


class VehicleNode:
    def __init__(
        self,
        machine: AwpMachine,
        *,
        interface: str = "virtual",
        channel: str = "awp",
        bitrate: int | None = None,
        initial: Any = None,
        payload_kg: float | None = None,
        seed: int | None = None,
        threaded: bool = False,
        clock: str = "sim",
        can_map: CanMap | None = None,
        **bus_options: Any,
    ):
        from awp_console.sim import awp

        if clock not in CLOCKS:
            raise ValueError(f"VehicleNode: clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        self.machine = machine
        self.plant: AwpPlant = awp.AwpPlant(machine, initial=initial, payload_kg=payload_kg, seed=seed)
        self._pending_s = 0.0
        self.codec = c = codec_for(machine, can_map)
        if c.map is not None and c.map.filter_foreign:
            bus_options.setdefault("can_filters", c.can_filters())
        if bitrate is None and c.map is not None and interface not in ("virtual", "socketcand"):
            bitrate = c.map.bitrate_bps  # the mapping's bitrate for a real interface
        t0 = time.monotonic()
        node_clock = (lambda: self.plant.t_s) if clock == "sim" else (lambda: time.monotonic() - t0)
        self.node = CanEndpoint(
            bus_config(interface, channel, bitrate, bus_options),
            node_clock,
            codec=self.codec,
            threaded=threaded,
            name="vehicle",
        )
        self.boom_msg = c.message_of("sensor.theta1")
        self.basket_msg = c.message_of("sensor.theta5")
        self.accel_msg = c.message_of("sensor.accel_x")
        self.status_msgs = {axis: c.message_of(f"status.{axis}.flow") for axis in AXES}
        self.cmd_stale_s = machine.controller.safety.stale_cycles * max(c.cycle_s(n) for n in c.command_messages)
        self._cycles = {name: c.cycle_s(name) for name in (self.boom_msg, self.basket_msg, *self.status_msgs.values())}
        self._due = dict.fromkeys(self._cycles, 0.0)
        self.muted: set[str] = set()
        self.not_available: set[str] = set()
        self.demands: ValveDemands = NEUTRAL
        self.command_stale = False
        self.command_invalid = False
        self.failsafe = False  # latched by a stale/invalid command, cleared by a neutral one
        self.applied_steps = 0  # steps that applied a non-neutral demand
        self._ever_commanded = False
        self.frame: SensorFrame | None = None
        self._status_names = tuple(self.status_msgs[axis] for axis in AXES)
        #: publish's frames: accel, boom, basket, then the valve statuses in AXES order
        specs = [(self.accel_msg, ACCEL_KEYS), (self.boom_msg, BOOM_KEYS), (self.basket_msg, BASKET_KEYS)]
        specs += [(self.status_msgs[axis], STATUS_KEYS[axis]) for axis in AXES]
        self._batch = FrameBatch(c, specs)
        self.publish(self.plant.sensor_frame())  # a machine on the bus publishes before any ECU asks

    @property
    def time_s(self) -> float:
        """Plant (simulated) time, s."""
        t_s: float = self.plant.t_s  # mypy cannot follow sim/'s own awp_console.sim imports: typed here
        return t_s

    @property
    def stats(self) -> dict[str, int]:
        return self.node.counts

    def truth(self) -> Truth:
        truth: Truth = self.plant.truth()  # mypy cannot follow sim/'s own awp_console.sim imports: typed here
        return truth

    # -- one step -----------------------------------------------------------------------------
    def _valve_input(self) -> ValveDemands:
        t = self.time_s
        now = self.node.clock()
        names = self.codec.command_messages
        node = self.node
        latest = node.latest
        # no bad frame in any window: every command signal valid (else each asked, its window expired)
        self.command_invalid = not node.clean(names) and not all([node.signal_valid(n, now) for n in names])
        cmds: dict[str, dict[str, float]] = {}
        stale = False
        for n in names:
            c = latest.get(n)
            if c is not None:
                cmds[n] = c[0]
                stale = stale or now - c[1] > self.cmd_stale_s + 1e-9
        if len(cmds) < len(names):
            self.command_stale = self._ever_commanded
            if self._ever_commanded:
                self.failsafe = True
            return ValveDemands(t_s=t)
        self._ever_commanded = True
        self.command_stale = stale
        d = self.codec.demands_of(cmds, t)
        if d is None or not (d[0] == d[0] and d[1] == d[1] and d[2] == d[2] and d[3] == d[3]):
            self.command_invalid = True  # a demand sent as not available / error (NaN)
        if self.command_stale or self.command_invalid or d is None:
            self.failsafe = True
            return ValveDemands(t_s=t)
        if self.failsafe:
            if not d.is_neutral():
                return ValveDemands(t_s=t)  # re-arm only on a neutral command
            self.failsafe = False
        return d

    def step(self, dt_s: float) -> None:
        """Take in commands, step the plant ``dt_s``, publish what fell due."""
        self.node.poll()
        self.demands = d = self._valve_input()
        if not d.is_neutral():
            self.applied_steps += 1
        self.plant.set_demands(d)
        self._pending_s += dt_s
        n = int(self._pending_s / self.plant.dt + 1e-9)
        if n:
            self._pending_s -= n * self.plant.dt
            self.plant.run_steps(n)
        self.node.check()
        self.publish(self.plant.sensor_frame())

    def publish(self, f: SensorFrame) -> None:
        """The frames that fell due, built in one call (FrameBatch: it keeps their alive
        counters) and sent in one go."""
        self.frame = f
        t, muted = self.time_s, self.muted
        boom, basket, accel = self.boom_msg, self.basket_msg, self.accel_msg
        req: list[int] = []  # a spec (see __init__'s specs) a frame, its values in vals
        vals: list[Any] = []
        if f.accel and accel not in muted:
            for a in f.accel:
                req.append(0)
                vals += (a.ax_mps2, a.ay_mps2, a.az_mps2, 0)
        due = [name for name, t_due in self._due.items() if t + 1e-9 >= t_due]
        for name in due:
            self._due[name] = max(self._due[name] + self._cycles[name], t)
        na = self.not_available
        if boom in due and boom not in muted:
            req.append(1)
            vals += (f.theta1_rad.value, f.l_ab_m.value, f.tele_stroke_m.value, 0)
            if na:
                keys = (READING_KEYS["theta1_rad"], READING_KEYS["l_ab_m"], READING_KEYS["tele_stroke_m"])
                vals[-4:-1] = [None if k in na else v for k, v in zip(keys, vals[-4:-1])]
        if basket in due and basket not in muted:
            load = f.load_kg.value if f.load_kg is not None else None
            theta5 = None if "sensor.theta5" in na else f.theta5_rad.value
            req.append(2)  # the load clamped at 0 kg (noise), as encode_basket does
            vals += (theta5, 0, None if load is None else 0.0 if 0.0 > load else load)
        bits = (VALVE_FAULT_STALE if self.command_stale else VALVE_FAULT_NONE) | (
            VALVE_FAULT_INVALID if self.command_invalid else VALVE_FAULT_NONE
        )
        state = STATE_FAILSAFE if bits or self.failsafe else STATE_NEUTRAL if self.demands.is_neutral() else STATE_FLOW
        for spec, (name, v) in enumerate(zip(self._status_names, f.valves), 3):
            if name in due and name not in muted:
                # the measured flow the section delivers (pressures clamped at 0, as
                # encode_valve_status does), its own fault bits plus the node's
                p_a, p_b = v.p_a_Pa, v.p_b_Pa
                req.append(spec)
                vals += (v.flow_m3s, 0.0 if 0.0 > p_a else p_a, 0.0 if 0.0 > p_b else p_b, v.fault | bits, state)
        self.node.send_built(self._batch.encode(req, vals))

    # -- own process ----------------------------------------------------------------------------
    def run(self, seconds: float | None = None, dt_s: float = 0.002, stop: threading.Event | None = None) -> None:
        """Step paced to real time (``dt_s`` per step) for ``seconds`` (None: until ``stop`` is set)."""
        collector.hold()  # a full collector pass would stall the node's frames (collector.py)
        try:
            next_t = time.perf_counter()
            end = None if seconds is None else self.time_s + seconds
            while (end is None or self.time_s < end - 1e-9) and not (stop is not None and stop.is_set()):
                self.step(dt_s)
                next_t += dt_s
                delay = next_t - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
                elif delay < -0.25:
                    next_t = time.perf_counter()
        finally:
            collector.release()

    def close(self) -> None:
        self.node.close()


def virtual_rig(machine: AwpMachine, channel: str = "awp", **plant_options: Any) -> tuple[CanLink, VehicleNode]:
    """An ECU-side CanLink and a VehicleNode meeting on a ``virtual`` channel, in lockstep.

    The link is opened first so it hears the node's first frames (a machine publishes before any
    ECU asks); ``link.advance(dt)`` steps the node. Both run on simulated time. Returns
    ``(link, node)``.
    """
    from awp_console.link.can_link import CanLink

    link = CanLink(machine, interface="virtual", channel=channel, rx="poll", clock="link")
    node = VehicleNode(machine, interface="virtual", channel=channel, **plant_options)
    link.lockstep = (node,)
    return link, node


__all__ = ["VehicleNode", "virtual_rig", "CLOCKS"]
