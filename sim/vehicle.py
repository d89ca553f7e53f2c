"""The vehicle node: the twin plant on a CAN bus, as the real machine sits on its bus.

It consumes ``ValveCommand`` (valve block, address 0x80) and publishes the sensor and valve status
messages of ``assets/can/awp.dbc`` at their cycle times (the accelerometer sample by sample). The
plant is stepped exactly as :class:`awp_console.link.twin.TwinLink` steps it (it *is* a TwinLink
inside), so the twin on a bus and the twin in process are the same machine.

Valve-node safety: a command older than ``stale_cycles`` cycles (or ``ValveMode`` neutral) puts
every section to neutral; the valve status then reports fault 1 (stale) and state 2 (fail-safe).

In process: ``VehicleNode(machine, interface="virtual", channel="awp")`` and step it in lockstep
(``CanLink(..., lockstep=(node,))``). As its own process: ``awp-console vehicle`` runs
:meth:`VehicleNode.run` paced to real time. Fault injection for tests: :attr:`muted` message
names are not published.
"""

from __future__ import annotations

import time
from typing import Any

from awp_console.link.can_bus import bus_config
from awp_console.link.can_node import CanEndpoint
from awp_console.link.codec import (BASKET_SENSORS, BOOM_SENSORS, TIP_ACCEL, VALVE_COMMAND,
                                    VALVE_FAULT_NONE, VALVE_FAULT_STALE, VALVE_STATUS, CanCodec)
from awp_console.link.signals import AXES, NEUTRAL, SensorFrame, ValveDemands
from awp_console.link.twin import TwinLink

STATE_NEUTRAL, STATE_FLOW, STATE_FAILSAFE = 0, 1, 2


class VehicleNode:
    def __init__(self, machine: Any, *, interface: str = "virtual", channel: str = "awp",
                 bitrate: int | None = None, initial: Any = None, payload_kg: float | None = None,
                 seed: int | None = None, threaded: bool = False, **bus_options: Any):
        self.machine = machine
        self.twin = TwinLink(machine, initial=initial, payload_kg=payload_kg, seed=seed)
        self.codec = CanCodec()
        self.node = CanEndpoint(bus_config(interface, channel, bitrate, bus_options), lambda: self.twin.time_s,
                                codec=self.codec, threaded=threaded, name="vehicle")
        c = self.codec
        self._cmd_stale_s = machine.controller.safety.stale_cycles * c.cycle_s(VALVE_COMMAND)
        self._cycles = {name: c.cycle_s(name) for name in (BOOM_SENSORS, BASKET_SENSORS, *VALVE_STATUS.values())}
        self._due = dict.fromkeys(self._cycles, 0.0)
        self.muted: set[str] = set()
        self.demands: ValveDemands = NEUTRAL
        self.command_stale = False
        self._ever_commanded = False
        self.frame: SensorFrame | None = None
        self.publish(self.twin.read_sensors())  # a machine on the bus publishes before any ECU asks

    @property
    def time_s(self) -> float:
        return self.twin.time_s

    @property
    def stats(self) -> dict[str, int]:
        return self.node.counts

    def truth(self):
        return self.twin.truth()

    # -- one step -----------------------------------------------------------------------------
    def _valve_input(self) -> ValveDemands:
        t = self.time_s
        cmd = self.node.latest.get(VALVE_COMMAND)
        if cmd is None:
            self.command_stale = self._ever_commanded
            return ValveDemands(t_s=t)
        values, t_rx = cmd
        self._ever_commanded = True
        self.command_stale = t - t_rx > self._cmd_stale_s + 1e-9
        if self.command_stale:
            return ValveDemands(t_s=t)
        return CanCodec.demands(values, t)

    def step(self, dt_s: float) -> None:
        """Take in commands, step the plant ``dt_s``, publish what fell due."""
        self.node.poll()
        self.demands = self._valve_input()
        self.twin.send_demands(self.demands)
        self.twin.advance(dt_s)
        self.node.check()
        self.publish(self.twin.read_sensors())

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
            load = f.load_kg.value if getattr(f, "load_kg", None) is not None else None
            send(BASKET_SENSORS, lambda al: c.encode_basket(f.theta5_rad.value, al, load_kg=load))
        fault = VALVE_FAULT_STALE if self.command_stale else VALVE_FAULT_NONE
        state = STATE_FAILSAFE if self.command_stale else STATE_NEUTRAL if self.demands.is_neutral() else STATE_FLOW
        for axis, v in zip(AXES, f.valves):
            name = VALVE_STATUS[axis]
            if name in due and name not in muted:
                v = type(v)(v.flow_m3s, v.p_a_Pa, v.p_b_Pa, fault, v.t_s)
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
        self.twin.close()


__all__ = ["VehicleNode", "virtual_rig"]


def virtual_rig(machine: Any, channel: str = "awp", **plant_options: Any):
    """An ECU-side CanLink and a VehicleNode meeting on a ``virtual`` channel, in lockstep.

    The link is opened first so it hears the node's first frames (a machine publishes before any
    ECU asks); ``link.advance(dt)`` steps the node. Returns ``(link, node)``.
    """
    from awp_console.link.can_link import CanLink

    link = CanLink(machine, interface="virtual", channel=channel, rx="poll")
    node = VehicleNode(machine, interface="virtual", channel=channel, **plant_options)
    link.lockstep = (node,)
    return link, node
