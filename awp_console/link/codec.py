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

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple, cast

import can
import cantools
from cantools import j1939

from awp_console.config.can_map import CanMap, SignalRef, default_can_map, load_dbc
from awp_console.errors import ConfigError, LinkError
from awp_console.link.e2e import CRC_BYTE, CRC_SIGNAL, crc_ok, data_id, frame_crc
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
_pgn_from_frame_id = cast(Callable[[int], int], j1939.pgn_from_frame_id)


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


@dataclass(frozen=True, slots=True)
class _Msg:
    name: str
    db: Any  # the cantools message
    frame_id: int  # the 29-bit id we send it with (the mapping's source address)
    counter: str | None
    crc: str | None
    sigs: tuple[_Sig, ...]


def _sig(s: Any) -> _Sig:
    snap = abs(s.offset / s.scale - round(s.offset / s.scale)) < 1e-6
    return _Sig(s.name, s.scale, s.offset, s.minimum, s.maximum, j1939_ranges(s.length), snap, (1 << s.length) - 1)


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
            self._msgs[m.name] = _Msg(m.name, m, fid, counter, crc, tuple(_sig(s) for s in m.signals))
        self._by_key = {self._key(x.frame_id): x for x in self._msgs.values()}
        #: E2E-protected messages: name -> Data ID
        self.e2e = {x.name: data_id(x.frame_id) for x in self._msgs.values() if x.crc is not None}
        q = can_map.quantities if can_map is not None else {}
        self.q = q
        cmd = [q[f"demand.{a}"].message for a in AXES if f"demand.{a}" in q]
        #: the messages that carry the valve command, in AXES order of their first demand
        self.command_messages: tuple[str, ...] = tuple(dict.fromkeys(cmd))

    @staticmethod
    def _key(frame_id: int) -> tuple[int, int]:
        return _pgn_from_frame_id(frame_id & 0x1FFFFFFF), frame_id & 0xFF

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
        raw: dict[str, int] = {}
        for s in x.sigs:
            if s.name not in signals:
                raw[s.name] = s.max_raw
                continue
            v = signals[s.name]
            if v is ERROR or v is None or (isinstance(v, float) and math.isnan(v)):
                if s.ranges is None:
                    raise FrameError("out_of_range", f"cannot encode {name}.{s.name}: no J1939 range for {v!r}")
                raw[s.name] = s.ranges[0] if v is ERROR else s.ranges[1]
                continue
            if (s.lo is not None and v < s.lo - 1e-12) or (s.hi is not None and v > s.hi + 1e-12):
                raise FrameError("out_of_range", f"cannot encode {name}: {s.name} = {v:g} outside [{s.lo:g}, {s.hi:g}]")
            raw[s.name] = max(0, min(round((v - s.offset) / s.scale), s.max_raw))
        if x.counter is not None:
            raw[x.counter] = alive % ALIVE_MODULO
        if x.crc is not None:
            raw[x.crc] = 0
        try:
            data = bytearray(x.db.encode(raw, scaling=False, strict=False, padding=True))
        except (cantools.database.EncodeError, KeyError, ValueError) as e:
            raise FrameError("out_of_range", f"cannot encode {name}: {e}") from e
        if x.crc is not None:
            data[CRC_BYTE] = frame_crc(data_id(x.frame_id), data)
        return can.Message(arbitration_id=x.frame_id, is_extended_id=True, data=data)

    def decode(self, msg: can.Message) -> tuple[str, dict[str, float]]:
        """(message name, signals) of a received frame; raises FrameError naming what is wrong.
        A value sent as "not available" or "error" is NaN."""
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
        if x.crc is not None and not crc_ok(data_id(x.frame_id), msg.data):
            raise FrameError(
                "checksum",
                f"{x.name}: CRC 0x{msg.data[CRC_BYTE]:02X}, expected 0x{frame_crc(data_id(x.frame_id), msg.data):02X}",
            )
        try:
            raw = x.db.decode(bytes(msg.data), decode_choices=False, scaling=False)
        except cantools.database.DecodeError as e:
            raise FrameError("malformed", f"{x.name}: {e}") from e
        values: dict[str, float] = {}
        invalid: dict[str, str] = {}
        for s in x.sigs:
            r = raw[s.name]
            v = r * s.scale + s.offset
            if s.snap:
                v = round(v / s.scale) * s.scale
            if (s.lo is not None and v < s.lo - 1e-12) or (s.hi is not None and v > s.hi + 1e-12):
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

    def si(self, key: str, values: dict[str, float]) -> float:
        """Quantity ``key`` in SI from its message's decoded ``values`` (NaN: not available / error)."""
        ref = self._ref(key)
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
        sigs = {s.name: s for s in self._msgs[name].sigs}
        for key, v in quantities.items():
            ref = self.q.get(key)
            if ref is None or ref.message != name:
                continue
            if v is None or v is ERROR:
                out[ref.signal] = v
                continue
            u = (v - ref.offset) / ref.scale
            d = ref.direction
            if d is not None:
                out[d.signal] = d.extend if u > 0 else d.retract if u < 0 else d.block
                u = abs(u)
            s = sigs[ref.signal]
            lo, hi = s.lo if s.lo is not None else u, s.hi if s.hi is not None else u
            if key.startswith("demand.") or lo <= u <= hi:
                out[ref.signal] = min(max(u, lo), hi)  # a demand saturates, as the valve section would
            elif s.ranges is not None:
                out[ref.signal] = ERROR  # a measurement beyond its range: J1939's error indicator
            else:
                out[ref.signal] = u  # encode() names the value out of range
        return out

    def encode_quantities(self, name: str, quantities: dict[str, Any], alive: int, **signals: Any) -> can.Message:
        """Message ``name`` from SI quantities (plus raw ``signals`` by DBC name)."""
        return self.encode(name, {**self.signals_for(name, quantities), **signals}, alive)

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
        q: dict[str, Any] = dict(zip((f"demand.{a}" for a in AXES), d.as_tuple()))
        if self.has("demand.mode"):
            q["demand.mode"] = MODE_NEUTRAL if mode == MODE_FLOW and d.is_neutral() else mode
        return self.encode_quantities(name, q, alive)

    def encode_demands(self, d: ValveDemands, alive: int, mode: int = MODE_FLOW) -> can.Message:
        """The first command message (the only one of the J1939 mapping) carrying ``d``; a demand
        beyond the DBC range saturates (the valve section would saturate anyway)."""
        return self.encode_command(self.command_messages[0], d, alive, mode)

    def demands_of(self, latest: dict[str, dict[str, float]], t_s: float) -> ValveDemands | None:
        """The valve demands from the latest values of each command message (None: one missing;
        a NaN demand: not available or error)."""
        if any(n not in latest for n in self.command_messages):
            return None
        if (
            self.has("demand.mode")
            and latest[self.message_of("demand.mode")][self.q["demand.mode"].signal] == MODE_NEUTRAL
        ):
            return ValveDemands(t_s=t_s)
        return ValveDemands.from_tuple(
            [self.si(f"demand.{a}", latest[self.message_of(f"demand.{a}")]) for a in AXES], t_s
        )

    def demands(self, values: dict[str, float], t_s: float) -> ValveDemands:
        """The demands of a single-message command (the J1939 mapping's ValveCommand)."""
        d = self.demands_of(dict.fromkeys(self.command_messages, values), t_s)
        assert d is not None
        return d

    def encode_valve_status(self, axis: str, v: ValveStatus, alive: int, state: int) -> can.Message:
        k = f"status.{axis}."
        q = {
            k + "flow": v.flow_m3s,
            k + "pressure_a": max(v.p_a_Pa, 0.0),
            k + "pressure_b": max(v.p_b_Pa, 0.0),
            k + "fault": v.fault,
            k + "state": state,
        }
        return self.encode_quantities(self.message_of(k + "flow"), q, alive)

    def valve_status(self, values: dict[str, float], t_s: float, axis: str = "slew") -> ValveStatus:
        k = f"status.{axis}."
        fault = self.si(k + "fault", values)
        return ValveStatus(
            self.si(k + "flow", values),
            self.si(k + "pressure_a", values),
            self.si(k + "pressure_b", values),
            int(fault) if fault == fault else VALVE_FAULT_INVALID,
            t_s,
        )

    def encode_boom(
        self, theta1: float | None, l_ab: float | None, stroke: float | None, alive: int, fault: int = 0
    ) -> can.Message:
        """Boom node: slew encoder, lift laser, tele laser (None: not available)."""
        q = {"sensor.theta1": theta1, "sensor.l_ab": l_ab, "sensor.tele_stroke": stroke, "sensor.boom_fault": fault}
        return self.encode_quantities(self.message_of("sensor.theta1"), q, alive)

    def encode_basket(
        self, theta5: float | None, alive: int, fault: int = 0, load_kg: float | None = None
    ) -> can.Message:
        """Basket node: yaw encoder and (if fitted) the load cell, clamped at 0 kg (noise); no load
        cell: not available."""
        q = {
            "sensor.theta5": theta5,
            "sensor.basket_fault": fault,
            "sensor.load": max(load_kg, 0.0) if load_kg is not None else None,
        }
        return self.encode_quantities(self.message_of("sensor.theta5"), q, alive)

    def encode_accel(self, a: AccelSample, alive: int, fault: int = 0) -> can.Message:
        q = {"sensor.accel_x": a.ax_mps2, "sensor.accel_y": a.ay_mps2, "sensor.accel_z": a.az_mps2}
        q["sensor.accel_fault"] = fault
        return self.encode_quantities(self.message_of("sensor.accel_x"), q, alive)

    def accel(self, values: dict[str, float], t_s: float) -> AccelSample:
        return AccelSample(
            t_s, self.si("sensor.accel_x", values), self.si("sensor.accel_y", values), self.si("sensor.accel_z", values)
        )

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
        q = {"ecu.mode": mode, "ecu.alarms": alarm_bits & 0xFFFF, "ecu.rx_errors": min(rx_errors, 64255)}
        return self.encode_quantities(self.message_of("ecu.mode"), q, alive)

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
