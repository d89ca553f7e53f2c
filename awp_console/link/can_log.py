"""Logging and replay with python-can's own writers and readers (.blf, .asc, candump .log, ...).

- :class:`Recorder`: a listener writing every frame through ``can.Logger`` (the file suffix picks
  the writer). ``stop()`` is idempotent: ``Notifier.stop()`` stops its listeners, and a second
  ``Logger.stop()`` crashes the BLF writer (docs/design.md section 5).
- :func:`record`: the closed loop on the twin over a virtual bus through :data:`MANEUVER`, a tap
  on the same channel logging every frame of both nodes (time stamps are link time).
- :class:`ReplayLink`: a read-only :class:`MachineLink` playing a log at link time (``advance``),
  for the console; :func:`log_statistics` decodes a whole log (``--no-console``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can

from awp_console.errors import InputError
from awp_console.link.base import MachineLink
from awp_console.link.can_link import SensorAssembler
from awp_console.link.can_node import CanEndpoint
from awp_console.link.codec import CanCodec
from awp_console.link.signals import SensorFrame

SUFFIXES = (".asc", ".blf", ".log", ".csv", ".trc")


def check_log_path(path: str | Path, *, must_exist: bool) -> Path:
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise InputError(f"log file {p}: suffix {p.suffix or '(none)'} is not one of {', '.join(SUFFIXES)}")
    if must_exist and not p.is_file():
        raise InputError(f"log file {p}: no such file")
    return p


class Recorder:
    """``Recorder(path)(msg)`` writes a frame; ``stop()`` closes the file once."""

    def __init__(self, path: str | Path):
        self.path = check_log_path(path, must_exist=False)
        self._logger = can.Logger(str(self.path))
        self.frames = 0
        self._stopped = False

    def __call__(self, msg: can.Message) -> None:
        self._logger.on_message_received(msg)
        self.frames += 1

    def stop(self) -> None:
        if not self._stopped:
            self._stopped = True
            self._logger.stop()


def read_log(path: str | Path) -> Iterator[can.Message]:
    p = check_log_path(path, must_exist=True)
    try:
        yield from can.LogReader(str(p))
    except (ValueError, OSError) as e:
        raise InputError(f"log file {p}: cannot read: {e}") from e


# -- record ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Segment:
    """``seconds`` of one operator command (see :class:`OperatorCommand`)."""

    seconds: float
    mode: str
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


def maneuver_commands(seconds: float) -> Iterator[tuple[float, Any]]:
    """(duration, OperatorCommand) pairs covering ``seconds``, the maneuver repeated as needed."""
    from awp_console.control.controller import OperatorCommand

    left = seconds
    for seg in itertools.cycle(MANEUVER):
        if left <= 1e-9:
            return
        d = min(seg.seconds, left)
        left -= d
        yield d, OperatorCommand(seg.mode, seg.sticks, enable=seg.enable)


def record(machine: Any, seconds: float, path: str | Path, channel: str = "awp-record") -> dict[str, Any]:
    """Run the closed loop (controller <-> vehicle node over a virtual bus) and log every frame."""
    from awp_console.link.can_bus import bus_config
    from awp_console.link.vehicle_node import virtual_rig
    from awp_console.runtime import MachineLoop

    if not seconds > 0 or not math.isfinite(seconds):
        raise InputError(f"--seconds {seconds}: expected a positive number")
    rec = Recorder(path)
    tap = can.Bus(**bus_config("virtual", channel, None, {}))  # hears both nodes
    link, node = virtual_rig(machine, channel)
    try:
        loop = MachineLoop(machine, link)

        def drain(_snap: Any) -> None:
            while (msg := tap.recv(0.0)) is not None:
                rec(msg)

        loop.add_listener(drain)
        for d, cmd in maneuver_commands(seconds):
            loop.run(d, cmd)
        drain(None)
        return {
            "frames": rec.frames,
            "seconds": link.time_s,
            "ecu": link.stats,
            "vehicle": node.stats,
            "faults": list(loop.loop_faults),
            "path": str(rec.path),
        }
    finally:
        rec.stop()
        tap.shutdown()
        link.close()
        node.close()


# -- replay ---------------------------------------------------------------------------------------
class ReplayLink(MachineLink):
    """Read-only link playing a log: ``advance(dt)`` releases the frames of the next ``dt`` s."""

    read_only = True

    def __init__(self, machine: Any, path: str | Path, *, loop: bool = False):
        super().__init__(machine, read_only=True)
        self.path = check_log_path(path, must_exist=True)
        self.loop = loop
        self._t = 0.0
        codec = CanCodec()
        self.sensors = SensorAssembler(machine, codec)
        self.node = CanEndpoint(
            None, lambda: self._t, codec=codec, read_only=True, on_message=self.sensors.on_message, name="replay"
        )
        self._open()

    def _open(self) -> None:
        self._it = iter(read_log(self.path))
        self._next = next(self._it, None)
        self._t0 = self._next.timestamp if self._next is not None else 0.0
        self._base = self._t  # link time at which this pass started
        self.node.reset_alive()

    @property
    def time_s(self) -> float:
        return self._t

    @property
    def finished(self) -> bool:
        return self._next is None

    @property
    def stats(self) -> dict[str, int]:
        return self.node.counts

    def _advance(self, dt_s: float) -> None:
        self._t += dt_s
        while self._next is not None and self._next.timestamp - self._t0 <= self._t - self._base + 1e-9:
            self.node.handle(self._next, self._base + self._next.timestamp - self._t0)
            self._next = next(self._it, None)
        if self._next is None and self.loop:
            self._open()

    def _receive(self, timeout_s: float | None) -> SensorFrame | None:
        return self.sensors.frame(self.node.latest, self._t)

    def _send(self, demands: Any) -> None:  # never reached: read_only
        raise AssertionError("ReplayLink never sends")


def log_statistics(path: str | Path, realtime: bool = False) -> dict[str, Any]:
    """Decode every frame of a log: counts per message, rejected frames, signal ranges."""
    codec = CanCodec()
    msgs: Iterator[can.Message] = read_log(path)
    if realtime:
        msgs = can.MessageSync(msgs, timestamps=True)
    node = CanEndpoint(None, lambda: 0.0, codec=codec, read_only=True, name="stats")
    per: dict[str, int] = {}
    ranges: dict[str, list[float]] = {}
    first = last = None
    total = 0
    for msg in msgs:
        total += 1
        first = msg.timestamp if first is None else first
        last = msg.timestamp
        name = node.handle(msg, msg.timestamp)
        if name is None:
            continue
        per[name] = per.get(name, 0) + 1
        for sig, v in node.latest[name][0].items():
            r = ranges.setdefault(f"{name}.{sig}", [v, v])
            r[0], r[1] = min(r[0], v), max(r[1], v)
    span = (last - first) if total else 0.0
    return {
        "frames": total,
        "seconds": span,
        "messages": per,
        "rates_hz": {k: (v - 1) / span if span > 0 else 0.0 for k, v in per.items()},
        "rejected": {k: node.counts[k] for k in ("unknown", "malformed", "out_of_range", "alive")},
        "ranges": ranges,
    }
