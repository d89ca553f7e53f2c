"""A CAN log (or a fresh twin run) as an MCAP file: one JSON channel per DBC message.

Each message of ``assets/can/awp.dbc`` becomes the topic ``/can/<MessageName>`` with a JSON-schema
schema (its signals, numbers in the DBC's physical units) and JSON messages stamped with the
frame's time, so Foxglove Studio and PlotJuggler plot every signal by name. Frames the DBC does not
know, or that do not decode, are counted and skipped.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from awp_console.errors import InputError

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine


def _schema(message: Any) -> bytes:
    props: dict[str, Any] = {"t_s": {"type": "number", "description": "frame time stamp, s"}}
    for sig in message.signals:
        unit = f" [{sig.unit}]" if sig.unit else ""
        props[sig.name] = {"type": "number", "description": f"{sig.comment or sig.name}{unit}"}
    return json.dumps({"type": "object", "title": message.name, "properties": props}).encode()


def write_mcap(frames: Iterable[Any], out: str | Path) -> dict[str, Any]:
    """Decode ``frames`` (python-can Messages, in time order) with the project's DBC into ``out``."""
    from mcap.writer import Writer

    from awp_console.link.codec import CanCodec, FrameError

    codec = CanCodec()
    counts: dict[str, int] = {}
    skipped = 0
    channels: dict[str, int] = {}
    t_first = t_last = None
    with open(out, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="awp-console")
        for msg in frames:
            try:
                name, signals = codec.decode(msg)
            except FrameError:
                skipped += 1
                continue
            if name not in channels:
                schema_id = writer.register_schema(name=name, encoding="jsonschema", data=_schema(codec.message(name)))
                channels[name] = writer.register_channel(
                    topic=f"/can/{name}", message_encoding="json", schema_id=schema_id
                )
            t_ns = max(0, int(round(msg.timestamp * 1e9)))
            payload = {"t_s": msg.timestamp, **{k: (v if math.isfinite(v) else None) for k, v in signals.items()}}
            writer.add_message(
                channels[name],
                log_time=t_ns,
                publish_time=t_ns,
                data=json.dumps(payload).encode(),
                sequence=counts.get(name, 0),
            )
            counts[name] = counts.get(name, 0) + 1
            t_first = msg.timestamp if t_first is None else t_first
            t_last = msg.timestamp
        writer.finish()  # type: ignore[no-untyped-call]
    return {
        "path": str(out),
        "messages": sum(counts.values()),
        "skipped_frames": skipped,
        "topics": {f"/can/{k}": v for k, v in sorted(counts.items())},
        "duration_s": 0.0 if t_first is None else t_last - t_first,
    }


def _frames(log: str | Path) -> Iterator[Any]:
    """The log's frames; a file python-can cannot parse is one InputError naming it."""
    import struct
    import zlib

    from can.io.blf import BLFParseError

    from awp_console.link.can_log import read_log

    try:
        yield from read_log(log)
    except (BLFParseError, struct.error, zlib.error, EOFError, UnicodeDecodeError) as e:
        raise InputError(f"log file {log}: cannot read: {e or type(e).__name__}") from None


def export_log(log: str | Path, out: str | Path) -> dict[str, Any]:
    """A CAN log that python-can reads (.blf, .asc, .log, .csv, .trc) -> MCAP."""
    try:
        result = write_mcap(_frames(log), out)
    except InputError:
        Path(out).unlink(missing_ok=True)
        raise
    if result["messages"] == 0:
        Path(out).unlink(missing_ok=True)
        raise InputError(f"log file {log}: no frame of the DBC in it ({result['skipped_frames']} other frames)")
    return result


def export_twin(machine: AwpMachine, seconds: float, out: str | Path) -> dict[str, Any]:
    """The twin's closed loop over a virtual bus through the recorded maneuver -> MCAP."""
    from awp_console.recording import record

    with tempfile.TemporaryDirectory(prefix="awp-mcap-") as tmp:
        log = Path(tmp) / "run.log"
        record(machine, seconds, log)
        return export_log(log, out)
