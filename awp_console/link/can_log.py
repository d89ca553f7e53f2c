"""Logging and replay with python-can's own writers and readers (.blf, .asc, candump .log, ...).

- :data:`WRITE_SUFFIXES` / :data:`READ_SUFFIXES`: what python-can writes and reads here (its writer
  and reader tables; ``.mf4`` only with asammdf installed; ``.gz`` for the stream formats).
- :class:`Recorder`: a listener writing every frame through ``can.Logger`` (the file suffix picks
  the writer). ``stop()`` is idempotent (``Notifier.stop()`` stops its listeners, and a second
  ``Logger.stop()`` crashes the BLF writer) and complete: the BLF header gets its object count,
  the last buffer is written, the SQLite writer's queue is drained before it stops (its thread
  otherwise ends after one more batch of 500 and drops the rest).
- ``record`` (``awp-console can record``) drives a controller, so it is an application, not part of
  the link: :mod:`awp_console.recording`.
- :func:`read_log`: every frame of a log; a file that is not a log of its kind (empty, garbage,
  no frame at all) is an InputError, a log cut short (a BLF whose header promises more, an ASC
  without its end line, a reader failing after the first frames) a warning naming how far it got.
- :class:`ReplayLink`: a read-only :class:`MachineLink` playing a log at link time (``advance``),
  for the console; :func:`log_statistics` decodes a whole log (``--no-console``).
"""

from __future__ import annotations

import logging
import os
import threading
from collections.abc import Callable, Generator, Iterable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import can
from can.io.logger import MESSAGE_WRITERS
from can.io.player import MESSAGE_READERS

from awp_console.errors import InputError
from awp_console.link.base import MachineLink
from awp_console.link.can_link import SensorAssembler
from awp_console.link.can_node import CanEndpoint
from awp_console.link.codec import CanCodec, codec_for
from awp_console.signals import SensorFrame, ValveDemands

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

log = logging.getLogger(__name__)


def _have_asammdf() -> bool:
    import importlib.util

    return importlib.util.find_spec("asammdf") is not None


_MF4 = {".mf4"} if _have_asammdf() else set()
_NO_GZIP = {".blf", ".db", ".mf4"}  # python-can compresses only its stream (text/byte) writers
_BASE_WRITE = sorted(s for s in MESSAGE_WRITERS if s != ".mf4" or _MF4)
_BASE_READ = sorted(s for s in MESSAGE_READERS if s != ".mf4" or _MF4)
#: file suffixes python-can writes here (``can.Logger``)
WRITE_SUFFIXES = tuple(_BASE_WRITE + [s + ".gz" for s in _BASE_WRITE if s not in _NO_GZIP])
#: file suffixes python-can reads here (``can.LogReader``; its ``.txt`` is write-only)
READ_SUFFIXES = tuple(_BASE_READ + [s + ".gz" for s in _BASE_READ if s not in _NO_GZIP])
SUFFIXES = READ_SUFFIXES  # the formats that round-trip (record, then replay)


def log_format(path: str | Path) -> str:
    """``.blf``, ``.asc.gz``, ...: the suffix that picks the writer/reader (lower case)."""
    sfx = [s.lower() for s in Path(path).suffixes]
    if sfx and sfx[-1] == ".gz":
        return "".join(sfx[-2:])
    return sfx[-1] if sfx else ""


def check_log_path(path: str | Path, *, must_exist: bool) -> Path:
    """A log to read (``must_exist``) or to write: suffix, file or folder checked; InputError."""
    p = Path(path)
    fmt = log_format(p)
    known = READ_SUFFIXES if must_exist else WRITE_SUFFIXES
    if fmt not in known:
        what = "read" if must_exist else "write"
        extra = "" if _MF4 or fmt != ".mf4" else " (.mf4 needs the asammdf package)"
        raise InputError(
            f"log file {p}: suffix {fmt or '(none)'} is not one python-can can {what}{extra}: {', '.join(known)}"
        )
    if must_exist and not p.is_file():
        raise InputError(f"log file {p}: no such file")
    if not must_exist:
        folder = p.parent
        if not folder.is_dir():
            raise InputError(f"log file {p}: folder {folder} does not exist")
        if not os.access(folder, os.W_OK):
            raise InputError(f"log file {p}: folder {folder} is not writable")
        if p.is_dir():
            raise InputError(f"log file {p}: is a folder")
    return p


class Recorder:
    """``Recorder(path)(msg)`` writes a frame; ``stop()`` closes the file once, completely."""

    def __init__(self, path: str | Path):
        self.path = check_log_path(path, must_exist=False)
        try:
            self._logger = can.Logger(str(self.path))
        except (OSError, ValueError, NotImplementedError) as e:
            raise InputError(f"log file {self.path}: cannot write: {e}") from None
        self.frames = 0
        self._stopped = False
        self._lock = threading.Lock()  # a Notifier thread writes while the main thread stops

    def __call__(self, msg: can.Message) -> None:
        with self._lock:
            if self._stopped:
                return
            self._logger.on_message_received(msg)
            self.frames += 1

    def stop(self) -> None:
        with self._lock:
            if self._stopped:
                return
            self._stopped = True
            logger = self._logger
            if isinstance(logger, can.SqliteWriter):
                _drain_sqlite(logger)
            logger.stop()


def _drain_sqlite(writer: can.SqliteWriter, timeout_s: float = 60.0) -> None:
    """Wait until the SQLite writer's thread has taken every queued frame (see module doc)."""
    import time

    t_end = time.monotonic() + timeout_s
    while not writer.buffer.empty() and time.monotonic() < t_end:
        time.sleep(0.01)


def _truncation(p: Path, reader: Any, frames: int) -> str | None:
    """Why a log read to its end without an error is still incomplete (None: it is complete)."""
    fmt = log_format(p)
    if fmt == ".blf":
        size = p.stat().st_size
        if reader.file_size != size:
            return f"the header gives {reader.file_size} bytes, the file has {size}"
        if reader.object_count != frames:
            return f"the header counts {reader.object_count} objects"
    elif fmt == ".asc":
        with open(p, "rb") as f:
            f.seek(max(0, p.stat().st_size - 200))
            tail = f.read().decode("latin-1").rstrip()
        if not tail.endswith("End TriggerBlock"):
            return "no 'End TriggerBlock' line at its end"
    elif fmt in (".log", ".csv", ".trc"):
        with open(p, "rb") as f:
            f.seek(max(0, p.stat().st_size - 1))
            if f.read() != b"\n":
                return "its last line is cut off"
    return None


def read_log(path: str | Path, on_truncated: Callable[[str], None] | None = None) -> Generator[can.Message, None, None]:
    """Every frame of a log. Not a log (empty, garbage, no frame): InputError. Cut short: a
    warning (``on_truncated(text)``, default: logged) naming the frames and time read."""
    p = check_log_path(path, must_exist=True)
    if p.stat().st_size == 0:
        raise InputError(f"log file {p}: empty file, not a {log_format(p)} log")
    warn = on_truncated or log.warning
    n = 0
    first = last = None
    try:
        reader = can.LogReader(str(p))
    except Exception as e:  # noqa: BLE001 - python-can's readers raise many kinds on a bad file
        raise InputError(f"log file {p}: not a {log_format(p)} log: {_why(e)}") from None
    try:
        it = iter(reader)
        while True:
            try:
                msg = next(it)
            except StopIteration:
                break
            except Exception as e:  # noqa: BLE001 - as above
                if n == 0:
                    raise InputError(f"log file {p}: not a {log_format(p)} log: {_why(e)}") from None
                warn(_cut_text(p, n, first, last, _why(e)))
                return
            n += 1
            first = msg.timestamp if first is None else first
            last = msg.timestamp
            yield msg
        if n == 0:
            raise InputError(f"log file {p}: no CAN frames in it (not a {log_format(p)} log?)")
        why = _truncation(p, reader, n)
        if why is not None:
            warn(_cut_text(p, n, first, last, why))
    finally:
        reader.stop()


def _why(e: BaseException) -> str:
    return f"{type(e).__name__}: {e}" if str(e) else type(e).__name__


def _cut_text(p: Path, n: int, first: float | None, last: float | None, why: str) -> str:
    span = (last - first) if first is not None and last is not None else 0.0
    return f"log file {p}: truncated ({why}); read {n} frames, {span:.3f} s of the log"


def probe_log(path: str | Path) -> Path:
    """A readable log with at least one frame (its first frame read), else InputError."""
    p = check_log_path(path, must_exist=True)
    it = read_log(p, on_truncated=lambda _text: None)
    try:
        next(it)
    finally:
        it.close()
    return p


# -- replay ---------------------------------------------------------------------------------------
class ReplayLink(MachineLink):
    """Read-only link playing a log: ``advance(dt)`` releases the frames of the next ``dt`` s."""

    read_only = True

    def __init__(self, machine: AwpMachine, path: str | Path, *, loop: bool = False):
        super().__init__(machine, read_only=True)
        self.path = check_log_path(path, must_exist=True)
        self.loop = loop
        self._t = 0.0
        codec = codec_for(machine)  # the machine file's mapping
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

    def _send(self, demands: ValveDemands) -> None:  # never reached: read_only
        raise AssertionError("ReplayLink never sends")


def log_statistics(path: str | Path, realtime: bool = False) -> dict[str, Any]:
    """Decode every frame of a log: counts per message, rejected frames, signal ranges."""
    codec = CanCodec()
    msgs: Iterable[can.Message] = read_log(path)
    if realtime:
        msgs = can.MessageSync(msgs, timestamps=True)
    node = CanEndpoint(None, lambda: 0.0, codec=codec, read_only=True, name="stats")
    per: dict[str, int] = {}
    ranges: dict[str, list[float]] = {}
    first = last = 0.0
    total = 0
    for msg in msgs:
        total += 1
        if total == 1:
            first = msg.timestamp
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
