"""DBC codec: ``assets/can/awp.dbc`` <-> the link's dataclasses, with cantools (never by hand).

Pure translation and validation; no bus, no clock. :meth:`CanCodec.encode` fills the E2E CRC of
the messages that carry one (:mod:`awp_console.link.e2e`). :meth:`CanCodec.decode` checks a frame
against the DBC (known id, data length, CRC, every signal inside its [min, max]) and raises
:class:`FrameError` whose ``kind`` ("unknown", "malformed", "checksum", "out_of_range") is what the
receivers count. The sequence counter is checked by the receiver (it needs history).

Lookups go through ``get_message_by_frame_id`` (``db.decode_message`` ignores ``frame_id_mask``,
docs/design.md section 5). Signal resolutions in the DBC equal the sensor quantization in the machine
file, so a quantized reading crosses the bus unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import can
import cantools

from awp_console.errors import LinkError
from awp_console.link.e2e import CRC_BYTE, CRC_SIGNAL, crc_ok, data_id, frame_crc
from awp_console.link.signals import AXES, SPN_ACCEL, SPN_READING, AccelSample, ValveDemands, ValveStatus
from awp_console.resources import DBC_PATH  # noqa: F401  (re-exported)

VALVE_COMMAND = "ValveCommand"
VALVE_STATUS = {axis: f"ValveStatus{axis.capitalize()}" for axis in AXES}  # in AXES order
BOOM_SENSORS = "BoomSensors"
BASKET_SENSORS = "BasketSensors"
TIP_ACCEL = "TipAccel"
ECU_STATUS = "EcuStatus"
JOYSTICK = "BJM1"
DM1 = "DM1"
ALIVE = "AliveCounter"
ALIVE_MODULO = 16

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
SPN = {**SPN_READING, "accel": SPN_ACCEL}  # the readings' SPNs, one table (link/signals.py)
FMI_DATA_ERRATIC = 2
FMI_ABNORMAL_UPDATE_RATE = 9
FMI_NETWORK_DATA_ERROR = 19
DM1_MAX_DTCS = 15  # DtcIndex is 4 bits

_DEMAND_SIGNALS = ("SlewFlowDemand", "LiftFlowDemand", "TeleFlowDemand", "YawFlowDemand")
_FLASH_OFF = 0xFF  # J1939 lamp flash: 11 = do not flash, four lamps


class FrameError(LinkError):
    """A received frame that is not a valid message of our DBC. ``kind`` names the check."""

    def __init__(self, kind: str, message: str):
        self.kind = kind
        super().__init__(message)


@dataclass(frozen=True, slots=True)
class Joystick:
    """BJM1-like basket joystick: sticks as fractions in [-1, 1] (slew, lift, tele, yaw order)."""

    sticks: tuple[float, float, float, float]
    enable: bool
    estop: bool


@dataclass(frozen=True, slots=True)
class Dtc:
    """One J1939 diagnostic trouble code as carried by DM1."""

    spn: int
    fmi: int
    occurrences: int = 1
    red_stop: bool = True


class CanCodec:
    """The DBC and the conversions; one instance per link or node (cantools objects are cheap)."""

    def __init__(self, dbc_path: str | Path = DBC_PATH):
        try:
            self.db = cantools.database.load_file(str(dbc_path))
        except (OSError, cantools.database.UnsupportedDatabaseFormatError) as e:
            raise LinkError(f"cannot load DBC {dbc_path}: {e}") from e
        self._by_id = {m.frame_id: m for m in self.db.messages}
        # E2E-protected messages: name -> Data ID (the CRC must sit in the last byte)
        self.e2e = {m.name: data_id(m.frame_id) for m in self.db.messages if CRC_SIGNAL in [s.name for s in m.signals]}
        for name in self.e2e:
            sig = self.db.get_message_by_name(name).get_signal_by_name(CRC_SIGNAL)
            if (sig.start, sig.length) != (8 * CRC_BYTE, 8):
                raise LinkError(
                    f"DBC {dbc_path}: {name}.{CRC_SIGNAL} must be bits 56..63, is "
                    f"{sig.start}..{sig.start + sig.length - 1}"
                )
        self._limits = {m.name: [(s.name, s.minimum, s.maximum) for s in m.signals] for m in self.db.messages}
        lim = {s: (s, lo, hi) for s, lo, hi in self._limits[VALVE_COMMAND]}
        self._demand_limits = [lim[s] for s in _DEMAND_SIGNALS]

    # -- generic ------------------------------------------------------------------------------
    def message(self, name: str) -> Any:
        return self.db.get_message_by_name(name)

    def name_of(self, msg: can.Message) -> str | None:
        """The DBC name of a frame's id, or None (a standard id, or not ours)."""
        m = self._by_id.get(msg.arbitration_id) if msg.is_extended_id else None
        return m.name if m is not None else None

    def cycle_s(self, name: str) -> float:
        """GenMsgCycleTime of message ``name``, s."""
        return self.message(name).cycle_time / 1000.0

    def encode(self, name: str, signals: dict[str, float], alive: int = 0) -> can.Message:
        """A python-can frame for message ``name``; raises FrameError if a value is out of range."""
        m = self.message(name)
        values = dict(signals)
        values[ALIVE] = alive % ALIVE_MODULO
        did = self.e2e.get(name)
        if did is not None:
            values[CRC_SIGNAL] = 0
        try:
            data = bytearray(m.encode(values, strict=True, padding=False))
        except (cantools.database.EncodeError, KeyError, ValueError) as e:
            raise FrameError("out_of_range", f"cannot encode {name}: {e}") from e
        if did is not None:
            data[CRC_BYTE] = frame_crc(did, data)
        return can.Message(arbitration_id=m.frame_id, is_extended_id=m.is_extended_frame, data=data)

    def decode(self, msg: can.Message) -> tuple[str, dict[str, float]]:
        """(message name, signals) of a received frame; raises FrameError naming what is wrong."""
        if msg.is_error_frame or msg.is_remote_frame:
            raise FrameError(
                "malformed", f"{'error' if msg.is_error_frame else 'remote'} frame 0x{msg.arbitration_id:08X}"
            )
        m = self._by_id.get(msg.arbitration_id) if msg.is_extended_id else None
        if m is None:
            raise FrameError("unknown", f"frame id 0x{msg.arbitration_id:X} is not in the DBC")
        if len(msg.data) != m.length:
            raise FrameError("malformed", f"{m.name}: {len(msg.data)} data bytes, DBC says {m.length}")
        did = self.e2e.get(m.name)
        if did is not None and not crc_ok(did, msg.data):
            raise FrameError(
                "checksum", f"{m.name}: CRC 0x{msg.data[CRC_BYTE]:02X}, expected 0x{frame_crc(did, msg.data):02X}"
            )
        try:
            values = m.decode(bytes(msg.data), decode_choices=False, scaling=True)
        except cantools.database.DecodeError as e:
            raise FrameError("malformed", f"{m.name}: {e}") from e
        for sig, lo, hi in self._limits[m.name]:
            v = values[sig]
            if (lo is not None and v < lo - 1e-12) or (hi is not None and v > hi + 1e-12):
                raise FrameError("out_of_range", f"{m.name}.{sig} = {v:g} outside [{lo:g}, {hi:g}]")
        return m.name, values

    # -- typed messages -------------------------------------------------------------------------
    def encode_demands(self, d: ValveDemands, alive: int, mode: int = MODE_FLOW) -> can.Message:
        # a demand beyond the DBC range saturates (the valve section would saturate anyway)
        sig = {s: min(max(q, lo), hi) for (s, lo, hi), q in zip(self._demand_limits, d.as_tuple())}
        sig["ValveMode"] = MODE_NEUTRAL if mode == MODE_FLOW and d.is_neutral() else mode
        return self.encode(VALVE_COMMAND, sig, alive)

    @staticmethod
    def demands(values: dict[str, float], t_s: float) -> ValveDemands:
        if values["ValveMode"] == MODE_NEUTRAL:
            return ValveDemands(t_s=t_s)
        return ValveDemands.from_tuple([values[s] for s in _DEMAND_SIGNALS], t_s)

    def encode_valve_status(self, axis: str, v: ValveStatus, alive: int, state: int) -> can.Message:
        return self.encode(
            VALVE_STATUS[axis],
            {
                "Flow": v.flow_m3s,
                "PressureA": max(v.p_a_Pa, 0.0),
                "PressureB": max(v.p_b_Pa, 0.0),
                "Fault": v.fault,
                "ValveState": state,
            },
            alive,
        )

    @staticmethod
    def valve_status(values: dict[str, float], t_s: float) -> ValveStatus:
        return ValveStatus(values["Flow"], values["PressureA"], values["PressureB"], int(values["Fault"]), t_s)

    def encode_boom(self, theta1: float, l_ab: float, stroke: float, alive: int, fault: int = 0) -> can.Message:
        return self.encode(
            BOOM_SENSORS,
            {"Theta1": theta1, "LiftCylinderLength": l_ab, "TeleStroke": stroke, "SensorFault": fault},
            alive,
        )

    def encode_basket(self, theta5: float, alive: int, fault: int = 0, load_kg: float | None = None) -> can.Message:
        """Basket node: yaw encoder and (if fitted) the load cell, clamped at 0 kg (noise)."""
        return self.encode(
            BASKET_SENSORS,
            {
                "Theta5": theta5,
                "SensorFault": fault,
                "BasketLoad": max(load_kg, 0.0) if load_kg is not None else 0.0,
                "LoadValid": int(load_kg is not None),
            },
            alive,
        )

    def encode_accel(self, a: AccelSample, alive: int, fault: int = 0) -> can.Message:
        return self.encode(
            TIP_ACCEL, {"AccelX": a.ax_mps2, "AccelY": a.ay_mps2, "AccelZ": a.az_mps2, "SensorFault": fault}, alive
        )

    @staticmethod
    def accel(values: dict[str, float], t_s: float) -> AccelSample:
        return AccelSample(t_s, values["AccelX"], values["AccelY"], values["AccelZ"])

    def encode_joystick(self, j: Joystick, alive: int) -> can.Message:
        s = j.sticks
        return self.encode(
            JOYSTICK,
            {
                "Stick1X": s[0],
                "Stick1Y": s[1],
                "Stick2X": s[2],
                "Stick2Y": s[3],
                "Enable": int(j.enable),
                "EStop": int(j.estop),
            },
            alive,
        )

    @staticmethod
    def joystick(values: dict[str, float]) -> Joystick:
        sticks = (values["Stick1X"], values["Stick1Y"], values["Stick2X"], values["Stick2Y"])
        return Joystick(sticks, values["Enable"] == 1, values["EStop"] == 1)

    def encode_ecu_status(self, mode: int, alarm_bits: int, rx_errors: int, alive: int) -> can.Message:
        return self.encode(
            ECU_STATUS,
            {"EcuMode": mode, "AlarmBits": alarm_bits & 0xFFFF, "RxErrorCount": min(rx_errors, 0xFFFF)},
            alive,
        )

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
                "LampFlash": _FLASH_OFF,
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
