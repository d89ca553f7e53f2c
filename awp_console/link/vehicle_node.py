"""The vehicle node: the twin plant (:mod:`sim.awp`) on a CAN bus, as the real machine sits on its bus.

It consumes ``ValveCommand`` (valve block, address 0x80) and publishes the sensor and valve status
messages of ``assets/can/awp.dbc`` at their cycle times (the accelerometer sample by sample),
E2E-protected like every node of the bus. It drives the plant itself, stepped in
``plant.step_s`` substeps with the fractional remainder carried (as the twin link steps it), so the
twin on a bus and the twin in process are the same machine. ``sim/`` knows nothing of this module.

Valve-node safety, judged on the node's own clock (``clock``: "sim", the plant's time, when a CAN
link steps the node in lockstep; "monotonic", time.monotonic(), when it runs as its own process):
a command older than ``stale_cycles`` cycles, a command signal made invalid by bad frames (E2E:
CRC, sequence counter), or ``ValveMode`` neutral puts every section to neutral. After a stale or
invalid command the node stays in fail-safe until a valid command with every demand zero arrives
(re-arm): an ECU that comes back from a pause cannot restart motion with what it commanded before.
The valve status reports the section's measured flow (what it delivers, not the demand) with fault
bits 1 (stale) / 2 (invalid) and state 2 (fail-safe).

In process: ``VehicleNode(machine, interface="virtual", channel="awp")`` stepped in lockstep
(:func:`virtual_rig`). As its own process: ``awp-console vehicle`` runs :meth:`VehicleNode.run`
paced to real time. Fault injection for tests: :attr:`muted` message names are not published.
"""

from __future__ import annotations

import time
from typing import Any

from awp_console.link.can_bus import bus_config
from awp_console.link.can_node import CanEndpoint
from awp_console.link.codec import (
    BASKET_SENSORS,
    BOOM_SENSORS,
    STATE_FAILSAFE,
    STATE_FLOW,
    STATE_NEUTRAL,
    TIP_ACCEL,
    VALVE_COMMAND,
    VALVE_FAULT_INVALID,
    VALVE_FAULT_NONE,
    VALVE_FAULT_STALE,
    VALVE_STATUS,
    CanCodec,
)
from awp_console.link.signals import AXES, NEUTRAL, SensorFrame, ValveDemands, ValveStatus

CLOCKS = ("sim", "monotonic")


class VehicleNode:
    def __init__(
        self,
        machine: Any,
        *,
        interface: str = "virtual",
        channel: str = "awp",
        bitrate: int | None = None,
        initial: Any = None,
        payload_kg: float | None = None,
        seed: int | None = None,
        threaded: bool = False,
        clock: str = "sim",
        **bus_options: Any,
    ):
        from awp_console.sim.awp import AwpPlant

        if clock not in CLOCKS:
            raise ValueError(f"VehicleNode: clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
        self.machine = machine
        self.plant = AwpPlant(machine, initial=initial, payload_kg=payload_kg, seed=seed)
        self._pending_s = 0.0
        self.codec = CanCodec()
        t0 = time.monotonic()
        node_clock = (lambda: self.plant.t_s) if clock == "sim" else (lambda: time.monotonic() - t0)
        self.node = CanEndpoint(
            bus_config(interface, channel, bitrate, bus_options),
            node_clock,
            codec=self.codec,
            threaded=threaded,
            name="vehicle",
        )
        c = self.codec
        self.cmd_stale_s = machine.controller.safety.stale_cycles * c.cycle_s(VALVE_COMMAND)
        self._cycles = {name: c.cycle_s(name) for name in (BOOM_SENSORS, BASKET_SENSORS, *VALVE_STATUS.values())}
        self._due = dict.fromkeys(self._cycles, 0.0)
        self.muted: set[str] = set()
        self.demands: ValveDemands = NEUTRAL
        self.command_stale = False
        self.command_invalid = False
        self.failsafe = False  # latched by a stale/invalid command, cleared by a neutral one
        self.applied_steps = 0  # steps that applied a non-neutral demand
        self._ever_commanded = False
        self.frame: SensorFrame | None = None
        self.publish(self.plant.sensor_frame())  # a machine on the bus publishes before any ECU asks

    @property
    def time_s(self) -> float:
        """Plant (simulated) time, s."""
        return self.plant.t_s

    @property
    def stats(self) -> dict[str, int]:
        return self.node.counts

    def truth(self):
        return self.plant.truth()

    # -- one step -----------------------------------------------------------------------------
    def _valve_input(self) -> ValveDemands:
        t = self.time_s
        now = self.node.clock()
        self.command_invalid = not self.node.signal_valid(VALVE_COMMAND, now)
        cmd = self.node.latest.get(VALVE_COMMAND)
        if cmd is None:
            self.command_stale = self._ever_commanded
            return ValveDemands(t_s=t)
        values, t_rx = cmd
        self._ever_commanded = True
        self.command_stale = now - t_rx > self.cmd_stale_s + 1e-9
        if self.command_stale or self.command_invalid:
            self.failsafe = True
            return ValveDemands(t_s=t)
        d = CanCodec.demands(values, t)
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
        self.frame = f
        t, c, muted, send = self.time_s, self.codec, self.muted, self.node.send
        for a in f.accel:
            if TIP_ACCEL not in muted:
                send(TIP_ACCEL, lambda al, a=a: c.encode_accel(a, al))
        due = [name for name, t_due in self._due.items() if t + 1e-9 >= t_due]
        for name in due:
            self._due[name] = max(self._due[name] + self._cycles[name], t)
        if BOOM_SENSORS in due and BOOM_SENSORS not in muted:
            send(BOOM_SENSORS, lambda al: c.encode_boom(f.theta1_rad.value, f.l_ab_m.value, f.tele_stroke_m.value, al))
        if BASKET_SENSORS in due and BASKET_SENSORS not in muted:
            load = f.load_kg.value if f.load_kg is not None else None
            send(BASKET_SENSORS, lambda al: c.encode_basket(f.theta5_rad.value, al, load_kg=load))
        bits = (VALVE_FAULT_STALE if self.command_stale else VALVE_FAULT_NONE) | (
            VALVE_FAULT_INVALID if self.command_invalid else VALVE_FAULT_NONE
        )
        state = STATE_FAILSAFE if bits or self.failsafe else STATE_NEUTRAL if self.demands.is_neutral() else STATE_FLOW
        for axis, v in zip(AXES, f.valves):
            name = VALVE_STATUS[axis]
            if name in due and name not in muted:
                # the measured flow the section delivers, its own fault bits plus the node's
                v = ValveStatus(v.flow_m3s, v.p_a_Pa, v.p_b_Pa, v.fault | bits, v.t_s)
                send(name, lambda al, axis=axis, v=v: c.encode_valve_status(axis, v, al, state))

    # -- own process ----------------------------------------------------------------------------
    def run(self, seconds: float | None = None, dt_s: float = 0.002, stop: Any = None) -> None:
        """Step paced to real time (``dt_s`` per step) for ``seconds`` (None: until ``stop`` is set)."""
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

    def close(self) -> None:
        self.node.close()


def virtual_rig(machine: Any, channel: str = "awp", **plant_options: Any):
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
