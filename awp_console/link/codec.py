"""DBC codec: the mapped messages of the machine's DBC <-> the link's dataclasses, with cantools.

Pure translation and validation; no bus, no clock. Which message and signal carries each quantity
is data: the machine file's CAN mapping (:mod:`awp_console.config.can_map`; default
``assets/can/awp_j1939.yaml`` over ``assets/can/awp.dbc``). :meth:`CanCodec.encode` fills the E2E
counter and CRC of the messages the mapping gives them (:mod:`awp_console.link.e2e`).

Frames are matched by J1939 PGN and source address (cantools' ``j1939`` helpers; the priority is
ignored, as J1939 receivers do). A frame that is not one of the mapped (PGN, source) pairs, or a
standard 11-bit frame, is another node's traffic: :meth:`CanCodec.decode` raises
:class:`FrameError` of kind "other_node", which receivers count and never alarm on. The checks of
our own frames give the other kinds ("malformed", "checksum", "out_of_range").

J1939 ranges (the DBC comment): a raw value in a field's "not available" or "error" range decodes
as NaN (:meth:`CanCodec.decode_checked` says which); any other raw value outside the signal's
[min, max] is "out_of_range". On the sending side ``None`` (or NaN) sends "not available" and
:data:`ERROR` the error indicator; signals a message does not fill are sent as all ones.
The sequence counter is checked by the receiver (it needs history).
"""

from __future__ import annotations

import dataclasses
import math
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

import can
import cantools
from cantools import j1939

from awp_console.config.can_map import CanMap, SignalRef, default_can_map, load_dbc
from awp_console.errors import ConfigError, LinkError
from awp_console.link.e2e import CRC_BYTE, CRC_SIGNAL, TABLE, crc_lines, crc_ok, crc_seed, data_id, frame_crc
from awp_console.link.frames import extended_frame
from awp_console.resources import DBC_PATH  # noqa: F401  (re-exported)
from awp_console.signals import AXES, SPN_ACCEL, SPN_READING, AccelSample, ValveDemands, ValveStatus

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

# the J1939 mapping's message names (assets/can/awp_j1939.yaml); other mappings: codec.message_of()
VALVE_COMMAND = "ValveCommand"
VALVE_STATUS = {axis: f"ValveStatus{axis.capitalize()}" for axis in AXES}  # in AXES order
BOOM_SENSORS = "BoomSensors"
BASKET_SENSORS = "BasketSensors"
TIP_ACCEL = "TipAccel"
ECU_STATUS = "EcuStatus"
JOYSTICK = "BasketJoystick"
DM1 = "DM1"
ALIVE = "AliveCounter"
ALIVE_MODULO = 16
ERROR = "error"  # a signal value that sends the J1939 error indicator
_ABSENT = object()  # a signal encode() was not given

# ValveCommand.ValveMode
MODE_NEUTRAL, MODE_FLOW, MODE_STOP = 0, 1, 2
# ValveStatus*.Fault (bits)
VALVE_FAULT_NONE, VALVE_FAULT_STALE, VALVE_FAULT_INVALID = 0, 1, 2
# ValveStatus*.ValveState
STATE_NEUTRAL, STATE_FLOW, STATE_FAILSAFE = 0, 1, 2
# EcuStatus.AlarmBits
ALARM_BITS = {
    "stale": 1,
    "alive": 2,
    "checksum": 2,
    "out_of_range": 4,
    "malformed": 8,
    "bus_error": 16,
    "recovered": 32,
}

# J1939-73 DM1: manufacturer-specific SPNs (520192 + n) and failure mode identifiers
SPN = {**SPN_READING, "accel": SPN_ACCEL}  # the readings' SPNs, one table (signals.py)
FMI_DATA_ERRATIC = 2
FMI_ABNORMAL_UPDATE_RATE = 9
FMI_NETWORK_DATA_ERROR = 19
DM1_MAX_DTCS = 15  # DtcIndex is 4 bits

_FLASH_OFF = 3  # J1939 lamp flash: 11 = do not flash
_ID_MASK = 0x03FFFFFF  # a 29-bit id without its priority
#: the readings of a SensorFrame and their quantities
READING_KEYS = {
    "theta1_rad": "sensor.theta1",
    "l_ab_m": "sensor.l_ab",
    "tele_stroke_m": "sensor.tele_stroke",
    "theta5_rad": "sensor.theta5",
}


_tuple_new = tuple.__new__  # a named tuple from one tuple, without its __new__'s keyword frame

# the typed helpers' quantities, in the order they pass them (quantity_encoder)
_COMMAND_KEYS = (*(f"demand.{a}" for a in AXES), "demand.mode")
STATUS_KEYS = {
    a: tuple(f"status.{a}.{k}" for k in ("flow", "pressure_a", "pressure_b", "fault", "state")) for a in AXES
}
BOOM_KEYS = ("sensor.theta1", "sensor.l_ab", "sensor.tele_stroke", "sensor.boom_fault")
BASKET_KEYS = ("sensor.theta5", "sensor.basket_fault", "sensor.load")
ACCEL_KEYS = ("sensor.accel_x", "sensor.accel_y", "sensor.accel_z", "sensor.accel_fault")
_ECU_KEYS = ("ecu.mode", "ecu.alarms", "ecu.rx_errors")


class _FrameId(NamedTuple):
    """cantools.j1939.FrameId (cantools leaves its J1939 helpers unannotated)."""

    priority: int
    reserved: int
    data_page: int
    pdu_format: int
    pdu_specific: int
    source_address: int


# the J1939 id helpers with their signatures: a typed boundary, the calls themselves are unchanged
_frame_id_unpack = cast(Callable[[int], _FrameId], j1939.frame_id_unpack)
_frame_id_pack = cast(Callable[[int, int, int, int, int, int], int], j1939.frame_id_pack)


def j1939_ranges(length: int) -> tuple[int, int] | None:
    """(first error raw, first not-available raw) of an unsigned J1939 field of ``length`` bits."""
    if length >= 8:
        return 0xFE << (length - 8), 0xFF << (length - 8)
    if length >= 2:
        return (1 << length) - 2, (1 << length) - 1
    return None


class FrameError(LinkError):
    """A received frame that is not a valid message of our mapping. ``kind`` names the check."""

    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)


@dataclass(frozen=True, slots=True)
class Joystick:
    """Basket joystick: axes as fractions in [-1, 1] (slew, lift, tele, yaw order; in cartesian
    mode x, y, z, phi rate), deadman, e-stop, the mode it selects (None: keep the console's)."""

    sticks: tuple[float, float, float, float]
    enable: bool
    estop: bool
    mode: str | None = None
    valid: bool = True  # False: an axis or the deadman sent "not available" or "error"


@dataclass(frozen=True, slots=True)
class Dtc:
    """One J1939 diagnostic trouble code as carried by DM1."""

    spn: int
    fmi: int
    occurrences: int = 1
    red_stop: bool = True


@dataclass(frozen=True, slots=True)
class _Sig:
    name: str
    scale: float
    offset: float
    lo: float | None
    hi: float | None
    ranges: tuple[int, int] | None  # (error, not available) first raw values, None: no such range
    snap: bool  # offset is a whole number of steps: decoded values sit on the resolution grid
    max_raw: int
    lo_b: float  # lo - 1e-12 (-inf: no minimum): the range check's bounds, computed once
    hi_b: float  # hi + 1e-12 (inf: no maximum)


@dataclass(frozen=True, slots=True)
class _Layout:
    """The bits of a message whose signals are all little-endian unsigned integers (every message
    of our DBCs): the payload, read as one little-endian integer, holds signal ``i`` of ``sigs`` at
    ``shifts[i]``, ``masks[i]`` wide; ``pad`` are the bits cantools sets as padding. Encoding and
    decoding are then a few integer operations instead of cantools' bitstruct formats (the same
    bytes: checked against cantools when built, and by tests/test_can_fast_codec.py)."""

    length: int
    shifts: tuple[int, ...]
    masks: tuple[int, ...]
    pad: int

    def pack(self, raws: list[int]) -> bytearray:
        v = self.pad
        for r, sh in zip(raws, self.shifts):
            v |= r << sh
        return bytearray(v.to_bytes(self.length, "little"))

    def unpack(self, data: bytes | bytearray) -> list[int]:
        v = int.from_bytes(data, "little")
        return [(v >> sh) & m for sh, m in zip(self.shifts, self.masks)]


@dataclass(frozen=True, slots=True)
class _Msg:
    name: str
    db: Any  # the cantools message
    frame_id: int  # the 29-bit id we send it with (the mapping's source address)
    counter: str | None
    crc: str | None
    sigs: tuple[_Sig, ...]
    layout: _Layout | None = None  # None: cantools encodes and decodes it
    key: tuple[int, int] = (0, 0)  # (PGN, source address) it is matched by
    counter_index: int = -1  # index in sigs of the counter (-1: none)
    crc_index: int = -1  # index in sigs of the CRC (-1: none)
    did: int = 0  # E2E Data ID (meaningful with a CRC)
    enc: Callable[..., bytearray | None] | None = None  # _compile's (None: no layout)
    dec: Callable[..., dict[str, float] | None] | None = None
    encq: Callable[..., can.Message | None] | None = None  # _compile_quantities's (None: general path)


def _sig(s: Any) -> _Sig:
    snap = abs(s.offset / s.scale - round(s.offset / s.scale)) < 1e-6
    lo_b = s.minimum - 1e-12 if s.minimum is not None else -math.inf
    hi_b = s.maximum + 1e-12 if s.maximum is not None else math.inf
    return _Sig(
        s.name, s.scale, s.offset, s.minimum, s.maximum, j1939_ranges(s.length), snap, (1 << s.length) - 1, lo_b, hi_b
    )


def _layout(m: Any) -> _Layout | None:
    """The integer layout of cantools message ``m``, or None if it has signals it cannot describe
    (big-endian, signed, float, multiplexed, container) or does not reproduce cantools' bytes."""
    sigs = list(m.signals)
    if m.is_multiplexed() or m.is_container or not sigs:
        return None
    if any(s.byte_order != "little_endian" or s.is_signed or s.is_float for s in sigs):
        return None
    lay = _Layout(
        m.length,
        tuple(s.start for s in sigs),
        tuple((1 << s.length) - 1 for s in sigs),
        int.from_bytes(m.encode({s.name: 0 for s in sigs}, scaling=False, strict=False, padding=True), "little"),
    )
    # the same bytes as cantools for a few patterns, or cantools it stays
    for raws in (
        [0] * len(sigs),
        [mk for mk in lay.masks],
        [0x5555555555555555 & mk for mk in lay.masks],
        [0xAAAAAAAAAAAAAAAA & mk for mk in lay.masks],
        [(i * 0x9E3779B1) & mk for i, mk in enumerate(lay.masks, 1)],
    ):
        want = m.encode(dict(zip((s.name for s in sigs), raws)), scaling=False, strict=False, padding=True)
        got = m.decode(want, decode_choices=False, scaling=False)
        if bytes(lay.pack(raws)) != want or lay.unpack(want) != [got[s.name] for s in sigs]:
            return None
    return lay


def _physical(sig: _Sig) -> Callable[[int], float]:
    """Raw -> value as the general decode computes it (offset, then the resolution grid)."""
    scale, offset = sig.scale, sig.offset
    if sig.snap:
        return lambda r: round((r * scale + offset) / scale) * scale
    return lambda r: r * scale + offset


def _raw_bounds(sig: _Sig, mask: int) -> tuple[int, int]:
    """The raw values whose decoded value passes the range check: [first, last] (a value is
    monotonic in its raw value, so they are one interval; empty: first > last)."""
    f = _physical(sig)

    def first(ok: Callable[[int], bool]) -> int:  # the first raw in 0..mask+1 with ok (monotonic)
        a, b = 0, mask + 1
        while a < b:
            m = (a + b) // 2
            a, b = (a, m) if ok(m) else (m + 1, b)
        return a

    if sig.scale > 0:
        return first(lambda r: f(r) >= sig.lo_b), first(lambda r: f(r) > sig.hi_b) - 1
    return first(lambda r: f(r) <= sig.hi_b), first(lambda r: f(r) < sig.lo_b) - 1


_FIELD_FORMATS = {8: "B", 16: "H", 32: "I", 64: "Q"}


def _fields(lay: _Layout) -> tuple[str, list[str]] | None:
    """The payload as ``struct`` fields: (format, per signal the expression of its raw value on
    the unpacked names ``f{byte}``): a byte-aligned signal of 8, 16, 32 or 64 bits is a field of
    its own, one inside a single byte a part of that byte's field, the bytes no signal uses
    skipped; None for a layout with a signal across byte boundaries otherwise (the one-integer
    decoding stays). Unpacking a few small fields is cheaper than shifting one 64-bit integer."""
    kind: dict[int, int] = {}  # first byte -> field width in bits (8: one byte, maybe shared)
    raw: list[str] = []
    for sh, mk in zip(lay.shifts, lay.masks):
        width, byte = mk.bit_length(), sh // 8
        if sh % 8 == 0 and width in _FIELD_FORMATS and width > 8:
            if byte in kind or any(b in kind for b in range(byte, byte + width // 8)):
                return None
            kind[byte] = width
            raw.append(f"f{byte}")
        elif (sh + width - 1) // 8 == byte:
            if kind.get(byte, 8) != 8:
                return None
            kind[byte] = 8
            raw.append(f"f{byte}" if width == 8 else f"(f{byte} >> {sh % 8}) & {mk}" if sh % 8 else f"f{byte} & {mk}")
        else:
            return None
    fmt, byte = "<", 0
    while byte < lay.length:
        if byte not in kind:
            fmt, byte = fmt + "x", byte + 1
            continue
        n = kind[byte] // 8
        if any(b in kind for b in range(byte + 1, byte + n)) or byte + n > lay.length:
            return None
        fmt, byte = fmt + _FIELD_FORMATS[8 * n], byte + n
    return fmt, raw


def _decode_lines(i: int, sig: _Sig, sh: int, mk: int, raw: str | None = None) -> list[str]:
    """The generated decoder's lines for signal ``i``: its raw value checked against the raw
    bounds of its range (the same test as the value's, :func:`_raw_bounds`), then its value
    ``a{i}`` as the general path computes it; on the resolution grid, ``round((r * S + O) / S) * S``
    is ``(r + K) * S`` with K the offset in steps (checked on the bounds and a spread of raws)."""
    lo, hi = _raw_bounds(sig, mk)
    out = [f"    r{i} = {raw if raw is not None else f'(v >> {sh}) & {mk}'}"]
    if lo > 0 and hi < mk:
        out.append(f"    if not ({lo} <= r{i} <= {hi}): return None")
    elif lo > 0:
        out.append(f"    if r{i} < {lo}: return None")
    elif hi < mk:
        out.append(f"    if r{i} > {hi}: return None")
    scale, offset = sig.scale, sig.offset
    f = _physical(sig)
    k = round(offset / scale)
    probe = {0, 1, mk, max(lo, 0), min(max(hi, 0), mk), *range(0, mk + 1, max(1, mk // 997))}
    if not sig.snap:
        value = f"r{i} * {scale!r} + {offset!r}"
    elif any(repr((r + k) * scale) != repr(f(r)) for r in probe):
        value = f"round((r{i} * {scale!r} + {offset!r}) / {scale!r}) * {scale!r}"
    elif k == 0 and type(scale) is int and scale == 1:
        value = f"r{i}"
    else:
        value = f"(r{i} + {k}) * {scale!r}" if k else f"r{i} * {scale!r}"
    return [*out, f"    a{i} = {value}"]


def _compile(x: _Msg) -> tuple[Callable[..., bytearray | None], Callable[..., dict[str, float] | None]]:
    """The encoder and decoder of message ``x`` (it has a layout) as straight-line Python, its
    constants bound once: ``enc(signals, alive)`` gives the payload (CRC byte 0) and ``dec(data)``
    the values of a received payload, computed as :meth:`CanCodec.encode` /
    :meth:`CanCodec.decode_checked` compute them, the length and CRC checked first. Either
    returns None for a frame that needs the general path: a value not a plain in-range number
    (None, NaN, :data:`ERROR`, out of range: its not-available/error or the exception), a counter
    or CRC given by the caller, a received payload of another length, a wrong CRC, a received
    value outside its range (the general path then names what is wrong)."""
    lay = x.layout
    assert lay is not None
    ns: dict[str, Any] = {"A": _ABSENT, "NUM": (int, float), "from_bytes": int.from_bytes, "T": TABLE}
    ns["C"] = crc_seed(x.did)
    enc = ["def enc(signals, alive):", "    get = signals.get"]
    dec = ["def dec(data):", f"    if len(data) != {lay.length}: return None"]
    if x.crc is not None:
        dec += crc_lines("c") + ["    if c ^ 0xFF != data[7]: return None"]
    fields = _fields(lay)
    if fields is None:
        dec.append('    v = from_bytes(data, "little")')
    else:  # the fields that hold a signal, unpacked by name
        fmt, raws = fields
        ns["unpack"] = struct.Struct(fmt).unpack
        names = sorted({int(n) for r in raws for n in re.findall(r"f(\d+)", r)})
        dec.append(f"    {', '.join(f'f{b}' for b in names)}{',' if len(names) == 1 else ''} = unpack(data)")
    terms = [f"{lay.pad}"]
    for i, (sig, sh, mk) in enumerate(zip(x.sigs, lay.shifts, lay.masks)):
        ns.update({f"S{i}": sig.scale, f"O{i}": sig.offset, f"L{i}": sig.lo_b, f"H{i}": sig.hi_b})
        n = repr(sig.name)
        if i == x.crc_index:
            enc.append(f"    if {n} in signals: return None")
        elif i == x.counter_index:
            enc += [f"    if {n} in signals: return None", f"    r{i} = alive % {ALIVE_MODULO}"]
            terms.append(f"(r{i} << {sh})")
        else:
            enc += [
                f"    v = get({n}, A)",
                "    if v is A:",
                f"        r{i} = {sig.max_raw}",
                "    else:",
                f"        if not isinstance(v, NUM) or not (L{i} <= v <= H{i}):",
                "            return None",
                f"        r{i} = round((v - O{i}) / S{i})",
                f"        if r{i} < 0:",
                f"            r{i} = 0",
                f"        elif r{i} > {sig.max_raw}:",
                f"            r{i} = {sig.max_raw}",
            ]
            terms.append(f"(r{i} << {sh})")
        dec += _decode_lines(i, sig, sh, mk, None if fields is None else fields[1][i])
    enc.append(f'    return bytearray(({" | ".join(terms)}).to_bytes({lay.length}, "little"))')
    dec.append("    return {" + ", ".join(f"{s.name!r}: a{i}" for i, s in enumerate(x.sigs)) + "}")
    exec("\n".join(enc) + "\n\n" + "\n".join(dec), ns)  # noqa: S102 - generated from the DBC's numbers only
    return ns["enc"], ns["dec"]


def _quantity_lines(i: int, ref: SignalRef, sig: _Sig, demand: bool, fail: str) -> list[str]:
    """The generated quantity encoder's lines for a given value ``v`` of signal ``i``: raw ``r{i}``
    as :meth:`CanCodec.signals_for` then :meth:`CanCodec.encode` compute it, or ``fail`` (the
    general path: None, :data:`ERROR`, not a number, NaN, a measurement beyond its range). Steps
    that cannot change the result are left out: the quantity's scale 1 and offset 0, the range
    check of encode() after the measurement's own, the clamp to the raw field when the ends of
    the range already round into it."""
    out = ["if type(v) is not float and (v is None or v is ERROR or not isinstance(v, NUM)):", f"    {fail}"]
    if ref.scale == 1 and ref.offset == 0:
        out.append("u = v")  # (v - 0) / 1 is v (an int's value as a float's, exactly, in range)
    else:
        out.append(f"u = (v - {ref.offset!r}) / {ref.scale!r}")
    lo = repr(sig.lo) if sig.lo is not None else "u"
    hi = repr(sig.hi) if sig.hi is not None else "u"
    bounded = sig.lo is not None and sig.hi is not None and sig.lo <= sig.hi
    if demand and bounded:  # saturates as min(max(u, lo), hi) does (NaN stays NaN: the general path)
        out += [f"if u < {lo}:", f"    u = {lo}", f"elif u > {hi}:", f"    u = {hi}", "elif u != u:", f"    {fail}"]
    elif demand:
        out.append(f"u = min(max(u, {lo}), {hi})")
    else:  # a measurement beyond its range: the general path (error indicator)
        out += [f"if not ({lo} <= u <= {hi}):", f"    {fail}"]
    if not bounded:  # else implied (lo_b <= lo <= u <= hi <= hi_b) or NaN, handled above
        out += [f"if not ({sig.lo_b!r} <= u <= {sig.hi_b!r}):", f"    {fail}"]
    out.append(f"r{i} = round((u - {sig.offset!r}) / {sig.scale!r})")

    def raw(u: float) -> int:
        return round((u - sig.offset) / sig.scale)

    if not (bounded and sig.scale > 0 and 0 <= raw(sig.lo) and raw(sig.hi) <= sig.max_raw):  # type: ignore[arg-type]
        out += [f"if r{i} < 0:", f"    r{i} = 0", f"elif r{i} > {sig.max_raw}:", f"    r{i} = {sig.max_raw}"]
    return out


def _compile_quantities(
    x: _Msg,
    plan: dict[str, tuple[SignalRef, _Sig | None, bool]],
    keys: tuple[str, ...] | None = None,
    slow: Callable[..., can.Message] | None = None,
) -> Callable[..., can.Message | None] | None:
    """:meth:`CanCodec.signals_for` then :meth:`CanCodec.encode` of message ``x`` in one
    straight-line function (the same arithmetic), the CRC filled and the frame built, for plain
    in-range numbers; it returns None (the general path) otherwise. ``keys`` None:
    ``encq(quantities, alive)`` reads a dict; else ``encq(alive, *values)`` takes the quantities
    ``keys`` in that order (a key the message does not carry is ignored, as signals_for ignores it;
    :data:`_ABSENT`: not given) and hands anything else (_ABSENT too) to ``slow(alive, *values)``.
    Not compiled (None) for a mapping with a direction signal or two quantities on one signal."""
    lay = x.layout
    if lay is None or any(ref.direction is not None or sig is None for ref, sig, _d in plan.values()):
        return None
    by_sig: dict[str, tuple[str, SignalRef, bool]] = {}
    for key, (ref, _sig, demand) in plan.items():
        if ref.signal in by_sig or ref.signal in (x.counter, x.crc):
            return None
        by_sig[ref.signal] = (key, ref, demand)
    ns: dict[str, Any] = {"A": _ABSENT, "NUM": (int, float), "ERROR": ERROR, "T": TABLE, "C": crc_seed(x.did)}
    ns["frame"] = extended_frame
    if keys is None:
        code = ["def encq(quantities, alive):", "    get = quantities.get"]
        arg = {k: f"get({k!r}, A)" for k in plan}
        fail = "return None"
    else:
        args = "".join(f", q{j}" for j in range(len(keys)))
        code = [f"def encq(alive{args}):"]
        arg = {k: f"q{j}" for j, k in enumerate(keys) if k in plan}
        fail, ns["slow"] = f"return slow(alive{args})", slow
    terms = [f"{lay.pad}"]
    for i, (sig, sh) in enumerate(zip(x.sigs, lay.shifts)):
        if i == x.crc_index:
            continue
        if i == x.counter_index:
            code.append(f"    r{i} = alive % {ALIVE_MODULO}")
            terms.append(f"(r{i} << {sh})")
            continue
        q = by_sig.get(sig.name)
        if q is None or q[0] not in arg:
            terms.append(f"({sig.max_raw} << {sh})")  # signals_for gives it no value: all ones
            continue
        key, ref, demand = q
        if keys is None:
            code += [f"    v = {arg[key]}", "    if v is A:", f"        r{i} = {sig.max_raw}", "    else:"]
            code += [f"        {line}" for line in _quantity_lines(i, ref, sig, demand, fail)]
        else:  # not given (_ABSENT) is not a number: slow() then leaves it out
            code += [f"    v = {arg[key]}"] + [f"    {line}" for line in _quantity_lines(i, ref, sig, demand, fail)]
        terms.append(f"(r{i} << {sh})")
    code.append(f'    data = bytearray(({" | ".join(terms)}).to_bytes({lay.length}, "little"))')
    if x.crc is not None:
        code += crc_lines("c") + [f"    data[{CRC_BYTE}] = c ^ 0xFF"]
    code.append(f"    return frame({x.frame_id}, data)")
    exec("\n".join(code), ns)  # noqa: S102 - generated from the DBC's and the mapping's numbers only
    fn: Callable[..., can.Message | None] = ns["encq"]
    return fn


def _pgn_key(frame_id: int) -> tuple[int, int]:
    """(PGN, source address) of a 29-bit id, as cantools.j1939.pgn_from_frame_id computes the PGN
    (reserved, data page, PDU format, and PDU specific only for PDU2 formats >= 240)."""
    pf = (frame_id >> 16) & 0xFF
    pgn = ((frame_id >> 8) & 0x3FF00) | ((frame_id >> 8) & 0xFF if pf >= 240 else 0)
    return pgn, frame_id & 0xFF


class CanCodec:
    """The mapping, its DBC and the conversions; one instance per link or node.

    ``CanCodec()``: the default mapping. ``CanCodec(can_map=m)``: mapping ``m``. ``CanCodec(dbc)``
    with a DBC path and no mapping: every message of that DBC, sent under its own id, counter and
    CRC where it has ``AliveCounter`` / ``Crc`` signals (the typed helpers need a mapping)."""

    def __init__(self, dbc_path: str | Path | None = None, *, can_map: CanMap | None = None):
        if can_map is None and dbc_path is None:
            can_map = default_can_map()
        self.map = can_map
        if can_map is not None:
            try:
                self.db = load_dbc(can_map)
            except ConfigError as e:
                raise LinkError(str(e)) from e
        else:
            try:
                self.db = cantools.database.load_file(str(dbc_path))
            except (OSError, cantools.database.UnsupportedDatabaseFormatError, ValueError) as e:
                raise LinkError(f"cannot load DBC {dbc_path}: {e}") from e
        self._msgs: dict[str, _Msg] = {}
        for m in self.db.messages:
            sig_names = {s.name for s in m.signals}
            if can_map is not None:
                spec = can_map.messages.get(m.name)
                if spec is None:
                    continue  # in the DBC, not mapped: another node's message
                u = _frame_id_unpack(m.frame_id & 0x1FFFFFFF)
                fid = _frame_id_pack(
                    u.priority, u.reserved, u.data_page, u.pdu_format, u.pdu_specific, can_map.address(m.name)
                )
                counter, crc = spec.counter, spec.crc
            elif m.is_extended_frame:
                fid = m.frame_id
                counter = ALIVE if ALIVE in sig_names else None
                crc = CRC_SIGNAL if CRC_SIGNAL in sig_names else None
            else:
                continue
            if crc is not None:
                sig = m.get_signal_by_name(crc)
                if (sig.start, sig.length) != (8 * CRC_BYTE, 8) or m.length != 8:
                    raise LinkError(
                        f"DBC {m.name}.{crc} must be bits 56..63 of an 8-byte frame, is "
                        f"{sig.start}..{sig.start + sig.length - 1}"
                    )
            sigs = tuple(_sig(s) for s in m.signals)
            names = [s.name for s in sigs]
            self._msgs[m.name] = _Msg(
                m.name,
                m,
                fid,
                counter,
                crc,
                sigs,
                _layout(m),
                self._key(fid),
                names.index(counter) if counter in names else -1,
                names.index(crc) if crc in names else -1,
                data_id(fid),
            )
        for x in self._msgs.values():
            if x.layout is not None:
                enc, dec = _compile(x)
                self._msgs[x.name] = dataclasses.replace(x, enc=enc, dec=dec)
        self._by_key = {x.key: x for x in self._msgs.values()}
        #: E2E-protected messages: name -> Data ID
        self.e2e = {x.name: data_id(x.frame_id) for x in self._msgs.values() if x.crc is not None}
        q = can_map.quantities if can_map is not None else {}
        self.q = q
        cmd = [q[f"demand.{a}"].message for a in AXES if f"demand.{a}" in q]
        #: the messages that carry the valve command, in AXES order of their first demand
        self.command_messages: tuple[str, ...] = tuple(dict.fromkeys(cmd))
        # signals_for's look-ups, once: message -> {quantity: (its ref, its signal, a demand)}
        self._plans: dict[str, dict[str, tuple[SignalRef, _Sig | None, bool]]] = {n: {} for n in self._msgs}
        for key, ref in q.items():
            if ref.message in self._msgs:
                sig = next((s for s in self._msgs[ref.message].sigs if s.name == ref.signal), None)
                self._plans[ref.message][key] = (ref, sig, key.startswith("demand."))
        for x in list(self._msgs.values()):
            if x.layout is not None:
                self._msgs[x.name] = dataclasses.replace(x, encq=_compile_quantities(x, self._plans[x.name]))
        self._by_key = {x.key: x for x in self._msgs.values()}
        #: the ids we send each message with: decode's fast path (any other id: matched by PGN)
        self._by_id = {x.frame_id: x for x in self._msgs.values() if x.dec is not None}
        self._encoders: dict[tuple[str, tuple[str, ...]], Callable[..., can.Message]] = {}
        self._typed: dict[str, Callable[..., can.Message]] = {}  # _typed_encoder's, by helper
        self._commands: dict[str, Callable[..., can.Message]] = {}  # encode_command's, by message
        #: si's look-ups, once: quantity -> (signal, scale, offset) of those without a direction
        self._linear = {k: (r.signal, r.scale, r.offset) for k, r in q.items() if r.direction is None}
        lin = self._linear
        #: valve_status's si look-ups: per axis the (signal, scale, offset) of flow, pressures, fault
        self._status_linear = {
            a: tuple(lin[k] for k in keys[:4]) for a, keys in STATUS_KEYS.items() if all(k in lin for k in keys[:4])
        }
        demand = [f"demand.{a}" for a in AXES]
        self._demand_keys = tuple((k, q[k].message) for k in demand) if all(k in q for k in demand) else None
        self._mode = (q["demand.mode"].message, q["demand.mode"].signal) if "demand.mode" in q else None
        #: demands_of's si look-ups: per axis (message, signal, scale, offset), None: a direction
        self._demand_reads = (
            tuple((m, *lin[k]) for k, m in self._demand_keys)
            if self._demand_keys is not None and all(k in lin for k, _m in self._demand_keys)
            else None
        )

    @staticmethod
    def _key(frame_id: int) -> tuple[int, int]:
        return _pgn_key(frame_id & 0x1FFFFFFF)

    # -- generic ------------------------------------------------------------------------------
    @property
    def messages(self) -> tuple[str, ...]:
        """The mapped messages (every one this codec sends or accepts)."""
        return tuple(self._msgs)

    def message(self, name: str) -> Any:
        """The cantools message ``name`` (its ``frame_id`` is the one we send it with)."""
        x = self._msgs.get(name)
        if x is None:
            raise LinkError(f"message {name} is not in the CAN mapping ({', '.join(self._msgs)})")
        return _Sent(x.db, x.frame_id)

    def message_of(self, key: str) -> str:
        """The message that carries quantity ``key`` (e.g. ``sensor.theta1``)."""
        return self._ref(key).message

    def has(self, key: str) -> bool:
        return key in self.q

    def counter(self, name: str) -> str | None:
        """The sequence counter signal of message ``name`` (None: it carries none)."""
        x = self._msgs.get(name)
        return x.counter if x else None

    def name_of(self, msg: can.Message) -> str | None:
        """The mapped message of a frame (by PGN and source address), or None (not ours)."""
        if not msg.is_extended_id:
            return None
        x = self._by_key.get(self._key(msg.arbitration_id))
        return x.name if x is not None else None

    def decoders(self) -> dict[int, tuple[str, Callable[[bytes | bytearray], dict[str, float] | None]]]:
        """frame id -> (message, its generated decoder) for the ids we send each message with:
        ``dec(data)`` is :meth:`decode`'s values of an extended data frame under that id, or None
        where :meth:`decode_checked` has to decide (and name what is wrong)."""
        return {fid: (x.name, x.dec) for fid, x in self._by_id.items() if x.dec is not None}

    def cycle_s(self, name: str) -> float:
        """GenMsgCycleTime of message ``name``, s."""
        return (self._msgs[name].db.cycle_time or 0) / 1000.0

    def can_filters(self) -> list[dict[str, Any]]:
        """python-can ``can_filters`` passing exactly the mapped (PGN, source) pairs, any priority."""
        return [{"can_id": x.frame_id & _ID_MASK, "can_mask": _ID_MASK, "extended": True} for x in self._msgs.values()]

    def encode(self, name: str, signals: dict[str, Any], alive: int = 0) -> can.Message:
        """A python-can frame for message ``name`` from physical values (None/NaN: not available,
        :data:`ERROR`: error indicator; absent: all ones); raises FrameError if a value is out of range."""
        x = self._msgs.get(name)
        if x is None:
            raise FrameError("out_of_range", f"cannot encode {name}: not in the CAN mapping")
        if x.enc is not None:
            data = x.enc(signals, alive)
            if data is not None:
                if x.crc is not None:
                    data[CRC_BYTE] = frame_crc(x.did, data)
                return can.Message(arbitration_id=x.frame_id, is_extended_id=True, data=data)
        raws: list[int] = []
        get = signals.get
        for s in x.sigs:
            v = get(s.name, _ABSENT)
            if v is _ABSENT:
                raws.append(s.max_raw)
                continue
            if v is ERROR or v is None or (isinstance(v, float) and v != v):
                if s.ranges is None:
                    raise FrameError("out_of_range", f"cannot encode {name}.{s.name}: no J1939 range for {v!r}")
                raws.append(s.ranges[0] if v is ERROR else s.ranges[1])
                continue
            if v < s.lo_b or v > s.hi_b:
                raise FrameError("out_of_range", f"cannot encode {name}: {s.name} = {v:g} outside [{s.lo:g}, {s.hi:g}]")
            r = round((v - s.offset) / s.scale)
            raws.append(0 if r < 0 else r if r < s.max_raw else s.max_raw)
        if x.counter_index >= 0:
            raws[x.counter_index] = alive % ALIVE_MODULO
        if x.crc_index >= 0:
            raws[x.crc_index] = 0
        if x.layout is not None:
            data = x.layout.pack(raws)
        else:
            raw = {s.name: r for s, r in zip(x.sigs, raws)}
            try:
                data = bytearray(x.db.encode(raw, scaling=False, strict=False, padding=True))
            except (cantools.database.EncodeError, KeyError, ValueError) as e:
                raise FrameError("out_of_range", f"cannot encode {name}: {e}") from e
        if x.crc is not None:
            data[CRC_BYTE] = frame_crc(x.did, data)
        return can.Message(arbitration_id=x.frame_id, is_extended_id=True, data=data)

    def decode(self, msg: can.Message) -> tuple[str, dict[str, float]]:
        """(message name, signals) of a received frame; raises FrameError naming what is wrong.
        A value sent as "not available" or "error" is NaN."""
        x = self._by_id.get(msg.arbitration_id)
        if x is not None and msg.is_extended_id and not msg.is_error_frame and not msg.is_remote_frame:
            values = x.dec(msg.data)  # type: ignore[misc]  # _by_id holds messages with a decoder
            if values is not None:
                return x.name, values
        name, values, _invalid = self.decode_checked(msg)
        return name, values

    def decode_checked(self, msg: can.Message) -> tuple[str, dict[str, float], dict[str, str]]:
        """Like :meth:`decode`, plus {signal: "not_available" | "error"} of the NaN values."""
        if msg.is_error_frame or msg.is_remote_frame:
            raise FrameError(
                "malformed", f"{'error' if msg.is_error_frame else 'remote'} frame 0x{msg.arbitration_id:08X}"
            )
        if not msg.is_extended_id:
            raise FrameError("other_node", f"11-bit frame 0x{msg.arbitration_id:03X}: not J1939")
        pgn, sa = key = self._key(msg.arbitration_id)
        x = self._by_key.get(key)
        if x is None:
            raise FrameError("other_node", f"PGN 0x{pgn:04X} from source 0x{sa:02X} is not in the CAN mapping")
        if len(msg.data) != x.db.length:
            raise FrameError("malformed", f"{x.name}: {len(msg.data)} data bytes, DBC says {x.db.length}")
        if x.crc is not None and not crc_ok(x.did, msg.data):
            raise FrameError(
                "checksum",
                f"{x.name}: CRC 0x{msg.data[CRC_BYTE]:02X}, expected 0x{frame_crc(x.did, msg.data):02X}",
            )
        if x.dec is not None:
            fast = x.dec(msg.data)
            if fast is not None:
                return x.name, fast, {}
        if x.layout is not None:
            raws = x.layout.unpack(msg.data)
        else:
            try:
                raw = x.db.decode(bytes(msg.data), decode_choices=False, scaling=False)
            except cantools.database.DecodeError as e:
                raise FrameError("malformed", f"{x.name}: {e}") from e
            raws = [raw[s.name] for s in x.sigs]
        values: dict[str, float] = {}
        invalid: dict[str, str] = {}
        for s, r in zip(x.sigs, raws):
            scale = s.scale
            v = r * scale + s.offset
            if s.snap:
                v = round(v / scale) * scale
            if v < s.lo_b or v > s.hi_b:
                if s.ranges is not None and r >= s.ranges[0]:
                    invalid[s.name] = "not_available" if r >= s.ranges[1] else "error"
                    v = math.nan
                else:
                    raise FrameError("out_of_range", f"{x.name}.{s.name} = {v:g} outside [{s.lo:g}, {s.hi:g}]")
            values[s.name] = v
        return x.name, values, invalid

    # -- quantities -----------------------------------------------------------------------------
    def _ref(self, key: str) -> SignalRef:
        ref = self.q.get(key)
        if ref is None:
            raise LinkError(f"the CAN mapping carries no {key}")
        return ref

    def linear(self, key: str) -> tuple[str, float, float] | None:
        """(signal, scale, offset) of quantity ``key`` when :meth:`si` is ``scale * values[signal]
        + offset`` (no direction signal); None otherwise (or not mapped)."""
        return self._linear.get(key)

    def si(self, key: str, values: dict[str, float]) -> float:
        """Quantity ``key`` in SI from its message's decoded ``values`` (NaN: not available / error)."""
        lin = self._linear.get(key)
        if lin is not None:
            return lin[1] * values[lin[0]] + lin[2]
        ref = self.q.get(key)
        if ref is None:
            raise LinkError(f"the CAN mapping carries no {key}")
        v = values[ref.signal]
        d = ref.direction
        if d is not None:
            state = values[d.signal]
            sign = 1.0 if state == d.extend else -1.0 if state == d.retract else 0.0 if state == d.block else math.nan
            v = abs(v) * sign if v == v else v
            if v == 0.0:
                return 0.0
        return ref.scale * v + ref.offset

    def signals_for(self, name: str, quantities: dict[str, Any]) -> dict[str, Any]:
        """Signal values of message ``name`` from SI quantities (those it carries; None: not
        available; :data:`ERROR`: error). Beyond the signal's range a demand saturates and a
        measurement is sent as the error indicator (the receiver then treats it as stale)."""
        out: dict[str, Any] = {}
        plan = self._plans[name]
        for key, v in quantities.items():
            p = plan.get(key)
            if p is None:
                continue
            ref, s, demand = p
            if v is None or v is ERROR:
                out[ref.signal] = v
                continue
            u = (v - ref.offset) / ref.scale
            d = ref.direction
            if d is not None:
                out[d.signal] = d.extend if u > 0 else d.retract if u < 0 else d.block
                u = abs(u)
            if s is None:
                raise KeyError(ref.signal)
            lo, hi = s.lo if s.lo is not None else u, s.hi if s.hi is not None else u
            if demand or lo <= u <= hi:
                out[ref.signal] = min(max(u, lo), hi)  # a demand saturates, as the valve section would
            elif s.ranges is not None:
                out[ref.signal] = ERROR  # a measurement beyond its range: J1939's error indicator
            else:
                out[ref.signal] = u  # encode() names the value out of range
        return out

    def encode_quantities(self, name: str, quantities: dict[str, Any], alive: int, **signals: Any) -> can.Message:
        """Message ``name`` from SI quantities (plus raw ``signals`` by DBC name)."""
        x = self._msgs.get(name)
        if x is not None and x.encq is not None and not signals:
            msg = x.encq(quantities, alive)
            if msg is not None:
                return msg
        return self.encode(name, {**self.signals_for(name, quantities), **signals}, alive)

    def quantity_encoder(self, name: str, keys: tuple[str, ...]) -> Callable[..., can.Message]:
        """``f(alive, *values)``: :meth:`encode_quantities` of message ``name`` with the quantities
        ``keys`` (in that order), one generated function for plain in-range numbers; anything
        else (and a mapping it does not compile for) takes the general path. Built once per
        (message, keys): the typed helpers' per-frame path."""
        f = self._encoders.get((name, keys))
        if f is not None:
            return f

        def general(alive: int, *values: Any) -> can.Message:
            return self.encode_quantities(name, {k: v for k, v in zip(keys, values) if v is not _ABSENT}, alive)

        x = self._msgs.get(name)
        fast = _compile_quantities(x, self._plans[name], keys, general) if x is not None else None
        f = cast(Callable[..., can.Message], fast) if fast is not None else general
        self._encoders[(name, keys)] = f
        return f

    def kernel_rows(self, name: str, keys: tuple[str, ...]) -> tuple[int, int, int | None, int, list[Any]] | None:
        """What :mod:`awp_console.link.frame_kernel` needs to encode :meth:`quantity_encoder`'s
        frames of message ``name`` with quantities ``keys``: (frame id, payload length, CRC seed
        or None, padding, per signal (kind, bit position, largest raw, value index, (quantity
        offset, scale, minimum, maximum, signal offset, scale, demand))); None where the
        generated encoder is not compiled for it (a direction signal, two quantities on one
        signal) or a quantity's signal has no finite range or a raw value beyond 2**53."""
        x = self._msgs.get(name)
        plan = self._plans.get(name, {})
        if x is None or x.layout is None or x.encq is None or x.layout.length > 8:
            return None
        by_sig: dict[str, tuple[int, SignalRef, bool]] = {}
        for j, key in enumerate(keys):
            p = plan.get(key)
            if p is not None:
                by_sig[p[0].signal] = (j, p[0], p[2])
        rows: list[Any] = []
        for i, (sig, sh) in enumerate(zip(x.sigs, x.layout.shifts)):
            nothing = (0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
            if i == x.crc_index:
                rows.append((2, sh, 0, 0, nothing))
            elif i == x.counter_index:
                rows.append((1, sh, sig.max_raw, 0, nothing))
            elif sig.name not in by_sig:
                rows.append((0, sh, sig.max_raw, 0, nothing))
            else:
                j, ref, demand = by_sig[sig.name]
                if sig.lo is None or sig.hi is None or not sig.lo <= sig.hi or sig.max_raw >= 1 << 53 or not ref.scale:
                    return None
                floats = (ref.offset, ref.scale, sig.lo, sig.hi, sig.offset, sig.scale, float(demand))
                rows.append((3, sh, sig.max_raw, j, tuple(float(f) for f in floats)))
        seed = crc_seed(x.did) if x.crc is not None else None
        return x.frame_id, x.layout.length, seed, x.layout.pad, rows

    def _typed_encoder(self, tag: str, keys: tuple[str, ...]) -> Callable[..., can.Message]:
        """The :meth:`quantity_encoder` of a typed helper (``tag``), its message the one carrying ``keys[0]``."""
        f = self._typed.get(tag)
        if f is None:
            f = self._typed[tag] = self.quantity_encoder(self.message_of(keys[0]), keys)
        return f

    def si_range(self, key: str) -> tuple[float, float]:
        """The SI range quantity ``key`` can carry."""
        ref = self._ref(key)
        s = next(s for s in self._msgs[ref.message].sigs if s.name == ref.signal)
        lo, hi = s.lo if s.lo is not None else 0.0, s.hi if s.hi is not None else 0.0
        if ref.direction is not None:
            lo = -hi
        a, b = ref.scale * lo + ref.offset, ref.scale * hi + ref.offset
        return (min(a, b), max(a, b))

    # -- typed messages -------------------------------------------------------------------------
    def encode_command(self, name: str, d: ValveDemands, alive: int, mode: int = MODE_FLOW) -> can.Message:
        """Command message ``name`` (one of :attr:`command_messages`) carrying ``d``."""
        f = self._commands.get(name)
        if f is None:
            f = self._commands[name] = self.quantity_encoder(name, _COMMAND_KEYS)
        s, li, te, y = d[0], d[1], d[2], d[3]  # d.is_neutral(), inline
        if mode == MODE_FLOW and s == 0.0 and li == 0.0 and te == 0.0 and y == 0.0:
            mode = MODE_NEUTRAL
        return f(alive, s, li, te, y, mode)

    def encode_demands(self, d: ValveDemands, alive: int, mode: int = MODE_FLOW) -> can.Message:
        """The first command message (the only one of the J1939 mapping) carrying ``d``; a demand
        beyond the DBC range saturates (the valve section would saturate anyway)."""
        return self.encode_command(self.command_messages[0], d, alive, mode)

    def demands_of(self, latest: dict[str, dict[str, float]], t_s: float) -> ValveDemands | None:
        """The valve demands from the latest values of each command message (None: one missing;
        a NaN demand: not available or error)."""
        for n in self.command_messages:
            if n not in latest:
                return None
        keys = self._demand_keys
        if keys is None:
            raise LinkError("the CAN mapping carries no valve demands")
        mode = self._mode
        if mode is not None and latest[mode[0]][mode[1]] == MODE_NEUTRAL:
            return ValveDemands(t_s=t_s)
        reads = self._demand_reads
        if reads is not None:  # si of each, inline
            (m0, s0, a0, b0), (m1, s1, a1, b1), (m2, s2, a2, b2), (m3, s3, a3, b3) = reads
            q = [a0 * latest[m0][s0] + b0, a1 * latest[m1][s1] + b1, a2 * latest[m2][s2] + b2, a3 * latest[m3][s3] + b3]
            return ValveDemands.from_tuple(q, t_s)
        return ValveDemands.from_tuple([self.si(key, latest[m]) for key, m in keys], t_s)

    def demands(self, values: dict[str, float], t_s: float) -> ValveDemands:
        """The demands of a single-message command (the J1939 mapping's ValveCommand)."""
        d = self.demands_of(dict.fromkeys(self.command_messages, values), t_s)
        assert d is not None
        return d

    def encode_valve_status(self, axis: str, v: ValveStatus, alive: int, state: int) -> can.Message:
        p_a, p_b = v.p_a_Pa, v.p_b_Pa  # clamped at 0 as max(p, 0.0) clamps (NaN stays NaN)
        return self._typed_encoder(axis, STATUS_KEYS[axis])(
            alive, v.flow_m3s, 0.0 if 0.0 > p_a else p_a, 0.0 if 0.0 > p_b else p_b, v.fault, state
        )

    def valve_status(self, values: dict[str, float], t_s: float, axis: str = "slew") -> ValveStatus:
        lin = self._status_linear.get(axis)
        if lin is None:
            flow, p_a, p_b, fault_key, _state = STATUS_KEYS[axis]
            si = self.si
            q = (si(flow, values), si(p_a, values), si(p_b, values), si(fault_key, values))
        else:  # si of each, inline
            (s0, a0, b0), (s1, a1, b1), (s2, a2, b2), (s3, a3, b3) = lin
            q = (a0 * values[s0] + b0, a1 * values[s1] + b1, a2 * values[s2] + b2, a3 * values[s3] + b3)
        fault = q[3]
        fault_code = int(fault) if fault == fault else VALVE_FAULT_INVALID
        return _tuple_new(ValveStatus, (q[0], q[1], q[2], fault_code, t_s))

    def encode_boom(
        self, theta1: float | None, l_ab: float | None, stroke: float | None, alive: int, fault: int = 0
    ) -> can.Message:
        """Boom node: slew encoder, lift laser, tele laser (None: not available)."""
        return self._typed_encoder("boom", BOOM_KEYS)(alive, theta1, l_ab, stroke, fault)

    def encode_basket(
        self, theta5: float | None, alive: int, fault: int = 0, load_kg: float | None = None
    ) -> can.Message:
        """Basket node: yaw encoder and (if fitted) the load cell, clamped at 0 kg (noise); no load
        cell: not available."""
        load = None if load_kg is None else 0.0 if 0.0 > load_kg else load_kg  # max(load_kg, 0.0)
        return self._typed_encoder("basket", BASKET_KEYS)(alive, theta5, fault, load)

    def encode_accel(self, a: AccelSample, alive: int, fault: int = 0) -> can.Message:
        return self._typed_encoder("accel", ACCEL_KEYS)(alive, a.ax_mps2, a.ay_mps2, a.az_mps2, fault)

    def accel(self, values: dict[str, float], t_s: float) -> AccelSample:
        si = self.si
        a = (t_s, si("sensor.accel_x", values), si("sensor.accel_y", values), si("sensor.accel_z", values))
        return _tuple_new(AccelSample, a)

    def encode_joystick(self, j: Joystick, alive: int) -> can.Message:
        s = j.sticks
        q: dict[str, Any] = {f"joystick.axis{i + 1}": s[i] for i in range(4)}
        q["joystick.enable"] = int(j.enable)
        q["joystick.estop"] = int(j.estop)
        q["joystick.mode"] = None if j.mode is None else int(j.mode == "cartesian")
        return self.encode_quantities(self.message_of("joystick.axis1"), q, alive)

    def joystick(self, values: dict[str, float]) -> Joystick:
        """The joystick of a decoded joystick message; a NaN axis or deadman makes it invalid (no enable)."""
        sticks = tuple(self.si(f"joystick.axis{i + 1}", values) for i in range(4))
        enable = self.si("joystick.enable", values)
        estop = self.si("joystick.estop", values) if self.has("joystick.estop") else 0.0
        mode = self.si("joystick.mode", values) if self.has("joystick.mode") else math.nan
        valid = all(v == v for v in (*sticks, enable))
        return Joystick(
            tuple(v if v == v else 0.0 for v in sticks),  # type: ignore[arg-type]
            valid and enable == 1,
            estop == 1,
            None if mode != mode else "cartesian" if mode == 1 else "open_loop",
            valid,
        )

    def encode_ecu_status(self, mode: int, alarm_bits: int, rx_errors: int, alive: int) -> can.Message:
        return self._typed_encoder("ecu", _ECU_KEYS)(alive, mode, alarm_bits & 0xFFFF, min(rx_errors, 64255))

    def encode_dm1(
        self,
        dtc: Dtc | None,
        alive: int,
        index: int = 0,
        count: int | None = None,
        red: bool | None = None,
        amber: bool | None = None,
    ) -> can.Message:
        """One DM1 frame: DTC ``index`` of ``count`` active ones (None: no DTC, SPN 0, FMI 0, lamps
        off, as J1939-73 prescribes). The lamps are the whole set's (``red``/``amber``; default:
        this DTC's). Several DTCs: one frame each, see the DBC comment of DM1."""
        spn, fmi, oc = (dtc.spn, dtc.fmi, min(dtc.occurrences, 126)) if dtc else (0, 0, 0)
        red = (dtc is not None and dtc.red_stop) if red is None else red
        amber = (dtc is not None and not dtc.red_stop) if amber is None else amber
        n = (1 if dtc else 0) if count is None else count
        return self.encode(
            DM1,
            {
                "ProtectLamp": 0,
                "AmberWarningLamp": int(amber),
                "RedStopLamp": int(red),
                "MalfunctionLamp": 0,
                "FlashProtectLamp": _FLASH_OFF,
                "FlashAmberWarningLamp": _FLASH_OFF,
                "FlashRedStopLamp": _FLASH_OFF,
                "FlashMalfunctionLamp": _FLASH_OFF,
                "SpnLow": spn & 0xFFFF,
                "Fmi": fmi,
                "SpnHigh": spn >> 16,
                "OccurrenceCount": oc,
                "SpnConversion": 0,
                "DtcIndex": index,
                "DtcCount": n,
            },
            alive,
        )

    @staticmethod
    def dtc(values: dict[str, float]) -> Dtc | None:
        spn = int(values["SpnHigh"]) << 16 | int(values["SpnLow"])
        if spn == 0:
            return None
        return Dtc(spn, int(values["Fmi"]), int(values["OccurrenceCount"]), values["RedStopLamp"] == 1)


class _Sent:
    """A cantools message as this codec sends it: its ``frame_id`` carries the mapping's source."""

    def __init__(self, m: Any, frame_id: int):
        self._m = m
        self.frame_id = frame_id

    def __getattr__(self, key: str) -> Any:
        return getattr(self._m, key)


def codec_for(
    machine: AwpMachine | None = None, can_map: CanMap | None = None, dbc: str | Path | None = None
) -> CanCodec:
    """The codec of ``can_map`` (default: the machine file's mapping); ``dbc`` replaces its DBC file(s)."""
    import dataclasses

    from awp_console.config.can_map import can_map_of, check_against_dbc

    cm = can_map if can_map is not None else can_map_of(machine) if machine is not None else default_can_map()
    if dbc:
        cm = dataclasses.replace(cm, dbc=(str(Path(dbc).resolve()),), base_dir="")
        check_against_dbc(cm)
    return CanCodec(can_map=cm)
