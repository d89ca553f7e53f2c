"""``awp-console can record``: log a CAN bus to a file, or the closed loop on the twin.

- :func:`record`: the closed loop on the twin over a virtual bus through :data:`MANEUVER`, a tap
  on the same channel logging every frame of both nodes (time stamps are link time); or, with a
  bus configuration, every frame on that bus. Either stops early, cleanly, when ``stop`` is set.

An application (it drives a controller and a :class:`~awp_console.runtime.MachineLoop`), so it
lives above ``link/`` (which does not import ``control`` or ``runtime``); the file writing is
:class:`awp_console.link.can_log.Recorder`.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can

from awp_console.errors import InputError
from awp_console.link.can_log import Recorder

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine
    from awp_console.control.controller import Mode, OperatorCommand


@dataclass(frozen=True)
class Segment:
    """``seconds`` of one operator command (see :class:`OperatorCommand`)."""

    seconds: float
    mode: Mode
    sticks: tuple[float, float, float, float]
    enable: bool = True


#: the scripted maneuver of ``awp-console record``: out and up in Cartesian mode, slew, hold, stop
MANEUVER = (
    Segment(3.0, "cartesian", (0.6, 0.0, 0.5, 0.0)),
    Segment(2.0, "cartesian", (0.0, 0.8, 0.0, 0.3)),
    Segment(2.0, "cartesian", (0.0, 0.0, 0.0, 0.0)),
    Segment(2.0, "open_loop", (-0.5, 0.0, -0.3, -0.3)),
    Segment(1.0, "open_loop", (0.0, 0.0, 0.0, 0.0), enable=False),
)


def maneuver_commands(seconds: float) -> Iterator[tuple[float, OperatorCommand]]:
    """(duration, OperatorCommand) pairs covering ``seconds``, the maneuver repeated as needed."""
    from awp_console.control.controller import OperatorCommand  # lazy: a bus-only record needs no controller

    left = seconds
    for seg in itertools.cycle(MANEUVER):
        if left <= 1e-9:
            return
        d = min(seg.seconds, left)
        left -= d
        yield d, OperatorCommand(seg.mode, seg.sticks, enable=seg.enable)


def record(
    machine: AwpMachine,
    seconds: float | None,
    path: str | Path,
    channel: str = "awp-record",
    *,
    stop: threading.Event | None = None,
    bus: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Log every frame to ``path``, until ``seconds`` or ``stop`` is set (then cleanly).

    Without ``bus``: the closed loop (controller <-> vehicle node over a virtual bus) through the
    maneuver, ``seconds`` of link time as fast as it runs. With ``bus`` (``can.Bus`` keywords):
    every frame on that bus (listen only), ``seconds`` of wall time (None: until ``stop``).
    """
    stop = stop or threading.Event()
    if seconds is not None and (not seconds > 0 or not math.isfinite(seconds)):
        raise InputError(f"--seconds {seconds}: expected a positive number")
    if bus is None and seconds is None:
        raise InputError("--seconds: needed to record the twin's maneuver")
    rec = Recorder(path)
    try:
        if bus is not None:
            out = _record_bus(rec, bus, seconds, stop)
        else:
            assert seconds is not None  # checked above
            out = _record_twin(rec, machine, seconds, channel, stop)
    finally:
        rec.stop()
    out.update(frames=rec.frames, path=str(rec.path), stopped_early=stop.is_set())
    return out


def _record_twin(
    rec: Recorder, machine: AwpMachine, seconds: float, channel: str, stop: threading.Event
) -> dict[str, Any]:
    from awp_console.link.can_bus import bus_config
    from awp_console.link.vehicle_node import virtual_rig
    from awp_console.runtime import MachineLoop

    tap = can.Bus(**bus_config("virtual", channel, None, {}))  # hears both nodes
    link, node = virtual_rig(machine, channel)
    try:
        loop = MachineLoop(machine, link)

        def drain() -> None:
            while (msg := tap.recv(0.0)) is not None:
                rec(msg)

        for d, cmd in maneuver_commands(seconds):
            for _ in range(int(round(d / loop.dt_s))):
                if stop.is_set():
                    break
                loop.set_command(cmd)
                loop.step()
                drain()
        drain()
        return {
            "seconds": link.time_s,
            "sent": link.stats["tx"] + node.stats["tx"],
            "ecu": link.stats,
            "vehicle": node.stats,
            "faults": list(loop.loop_faults),
        }
    finally:
        tap.shutdown()
        link.close()
        node.close()


def _record_bus(rec: Recorder, cfg: dict[str, Any], seconds: float | None, stop: threading.Event) -> dict[str, Any]:
    import time

    from awp_console.link.can_bus import full_bus_config, open_bus

    bus = open_bus(full_bus_config(cfg))
    t0 = time.monotonic()
    notifier = can.Notifier(bus, [rec], timeout=0.1)
    try:
        stop.wait(seconds)
    finally:
        notifier.stop(timeout=1.0)
        bus.shutdown()
    return {"seconds": time.monotonic() - t0, "bus": f"{cfg.get('interface')}:{cfg.get('channel')}", "faults": []}
