"""The CAN mapping of a machine: which DBC message and signal carries each quantity of the link.

A machine file's ``can:`` section names a mapping file (``mapping: awp_j1939.yaml``, looked up next
to the machine file, then among the shipped ``assets/can`` files); the mapping file's own ``can:``
section holds (docs/interfaces.md, "CAN mapping"):

- ``dbc``: the DBC file(s), relative to the mapping file;
- ``bitrate_bps`` and ``addresses`` (node name -> J1939 source address);
- ``messages``: per DBC message its sender (an ``addresses`` name) and the optional E2E signals
  (``counter``, ``crc``: :mod:`awp_console.link.e2e`);
- ``quantities``: per link quantity (:data:`REQUIRED`, :data:`OPTIONAL`) its message, signal and
  the scaling to SI (``SI = scale * DBC value + offset``); a valve demand may carry its direction
  in a state signal (ISO 11783-7 style: flow magnitude plus extend / retract / block).

Frames are matched by PGN and source address, so a message's DBC frame id gives its priority and
PGN and the mapping its sender. Every reference is checked against the DBC here: a bad one is one
line naming the file and the key.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

from awp_console.config.schema import CheckError, bounded, build, dataclass
from awp_console.errors import ConfigError
from awp_console.resources import asset_path

DEFAULT_MAPPING = "awp_j1939.yaml"

AXES = ("slew", "lift", "tele", "yaw")
#: quantities every mapping must carry
REQUIRED = (
    *(f"demand.{a}" for a in AXES),
    *(f"status.{a}.{k}" for a in AXES for k in ("flow", "pressure_a", "pressure_b", "fault", "state")),
    "sensor.theta1",
    "sensor.l_ab",
    "sensor.tele_stroke",
    "sensor.theta5",
    "sensor.accel_x",
    "sensor.accel_y",
    "sensor.accel_z",
    "ecu.mode",
    "ecu.alarms",
    "ecu.rx_errors",
)
#: quantities a mapping may carry
OPTIONAL = (
    "demand.mode",
    "sensor.boom_fault",
    "sensor.basket_fault",
    "sensor.accel_fault",
    "sensor.load",
    *(f"joystick.{k}" for k in ("axis1", "axis2", "axis3", "axis4", "enable", "estop", "mode")),
)
JOYSTICK_REQUIRED = ("joystick.axis1", "joystick.axis2", "joystick.axis3", "joystick.axis4", "joystick.enable")


@dataclass(frozen=True)
class Direction:
    """A demand's sign carried by a state signal (ISO 11783-7 auxiliary valve state)."""

    signal: str
    extend: int = bounded(min=0, max=255, default=1)
    retract: int = bounded(min=0, max=255, default=2)
    block: int = bounded(min=0, max=255, default=0)


@dataclass(frozen=True)
class SignalRef:
    """Where a quantity lives: ``SI = scale * value + offset`` (value: the DBC's physical value)."""

    message: str
    signal: str
    scale: float = 1.0
    offset: float = 0.0
    direction: Direction | None = None

    def _check(self) -> None:
        if self.scale == 0.0:
            raise CheckError("scale", "expected a non-zero scale")


@dataclass(frozen=True)
class MessageSpec:
    """A mapped message: its sender and its E2E signals (None: the message carries none)."""

    source: str
    counter: str | None = None
    crc: str | None = None


@dataclass(frozen=True)
class CanMap:
    dbc: tuple[str, ...]
    addresses: dict[str, int]
    messages: dict[str, MessageSpec]
    quantities: dict[str, SignalRef]
    bitrate_bps: int = bounded(min=10_000, max=1_000_000, default=250_000)
    description: str = ""
    #: install python-can ``can_filters`` for the mapped (PGN, source) pairs: the driver then keeps
    #: other nodes' frames out (they are not even counted); false lets them in, counted as other nodes
    filter_foreign: bool = False
    source: str = ""  # the mapping file (set by the loader)
    base_dir: str = ""  # the folder the DBC paths are relative to (set by the loader)

    def _check(self) -> None:
        if not self.dbc:
            raise CheckError("dbc", "expected at least one DBC file")
        for name, sa in self.addresses.items():
            if isinstance(sa, bool) or not isinstance(sa, int) or not 0 <= sa <= 253:
                raise CheckError(f"addresses.{name}", f"wrong value {sa!r}: expected a J1939 address 0..253")
        for name, m in self.messages.items():
            if m.source not in self.addresses:
                raise CheckError(
                    f"messages.{name}.source", f"unknown node {m.source!r}: expected one of {', '.join(self.addresses)}"
                )
        for key in REQUIRED:
            if key not in self.quantities:
                raise CheckError("quantities", f"missing quantity {key}")
        if any(k.startswith("joystick.") for k in self.quantities):
            for key in JOYSTICK_REQUIRED:
                if key not in self.quantities:
                    raise CheckError("quantities", f"missing quantity {key} (a joystick needs axis1..4 and enable)")
        for key, ref in self.quantities.items():
            if key not in REQUIRED and key not in OPTIONAL:
                raise CheckError(f"quantities.{key}", "unknown quantity; see docs/interfaces.md, CAN mapping")
            if ref.message not in self.messages:
                raise CheckError(f"quantities.{key}.message", f"message {ref.message!r} is not under messages")

    def dbc_paths(self) -> tuple[Path, ...]:
        return tuple(Path(self.base_dir) / p for p in self.dbc)

    def address(self, message: str) -> int:
        return self.addresses[self.messages[message].source]


@dataclass(frozen=True)
class CanSection:
    """A machine file's ``can:`` section: the mapping file it uses."""

    mapping: str = DEFAULT_MAPPING


def mapping_path(name: str, machine_dir: Path | None = None) -> Path:
    """A mapping file: as given if absolute, next to the machine file, else a shipped one."""
    p = Path(name)
    if p.is_absolute():
        return p
    if machine_dir is not None and (machine_dir / p).is_file():
        return machine_dir / p
    return asset_path("can", name)


def load_can_map(path: str | Path) -> CanMap:
    """Load and validate a mapping file, its DBC references included."""
    from awp_console.config import read_yaml

    path = Path(path)
    file = str(path)
    raw = read_yaml(path)
    if not isinstance(raw, dict) or "can" not in raw:
        raise ConfigError(file, "can", "missing key: expected a mapping file with a can: section")
    if not isinstance(raw["can"], dict):
        raise ConfigError(file, "can", f"wrong type {type(raw['can']).__name__}: expected a mapping")
    body = {**raw["can"], "source": file, "base_dir": str(path.parent)}
    cm = build(CanMap, body, file=file, path="can")
    check_against_dbc(cm)
    return cm


@functools.cache
def default_can_map() -> CanMap:
    return load_can_map(asset_path("can", DEFAULT_MAPPING))


def load_dbc(cm: CanMap) -> Any:
    """The cantools database of the mapping's DBC file(s); a ConfigError names a bad one."""
    import cantools

    db = cantools.database.Database()
    for i, p in enumerate(cm.dbc_paths()):
        try:
            db.add_dbc_file(str(p))
        except (OSError, cantools.database.UnsupportedDatabaseFormatError, ValueError) as e:
            raise ConfigError(cm.source, f"can.dbc[{i}]", f"cannot load DBC {p}: {e}") from None
    return db


def check_against_dbc(cm: CanMap, db: Any = None) -> None:
    """Every message and signal the mapping names exists in its DBC."""
    db = db if db is not None else load_dbc(cm)
    names = {m.name: m for m in db.messages}
    for name, spec in cm.messages.items():
        if name not in names:
            raise ConfigError(cm.source, f"can.messages.{name}", f"no message {name} in {', '.join(cm.dbc)}")
        sigs = {s.name for s in names[name].signals}
        for key in ("counter", "crc"):
            sig = getattr(spec, key)
            if sig is not None and sig not in sigs:
                raise ConfigError(cm.source, f"can.messages.{name}.{key}", f"no signal {sig} in message {name}")
        if not names[name].is_extended_frame:
            raise ConfigError(cm.source, f"can.messages.{name}", "not an extended (29-bit, J1939) frame")
    for key, ref in cm.quantities.items():
        sigs = {s.name for s in names[ref.message].signals}
        if ref.signal not in sigs:
            raise ConfigError(
                cm.source, f"can.quantities.{key}.signal", f"no signal {ref.signal} in message {ref.message}"
            )
        if ref.direction is not None and ref.direction.signal not in sigs:
            raise ConfigError(
                cm.source,
                f"can.quantities.{key}.direction.signal",
                f"no signal {ref.direction.signal} in message {ref.message}",
            )


@functools.cache
def _load_cached(path: str) -> CanMap:
    return load_can_map(path)


def can_map_of(machine: Any) -> CanMap:
    """The mapping a machine's ``can:`` section names (the default mapping if it has none)."""
    section = getattr(machine, "can", None)
    if section is None:
        return default_can_map()
    src = getattr(machine, "source", "")
    path = mapping_path(section.mapping, Path(src).parent if src else None)
    if not path.is_file():
        raise ConfigError(
            src or "<machine>",
            "can.mapping",
            f"no such mapping file {section.mapping!r} (looked next to the machine file and in {path.parent})",
        )
    return _load_cached(str(path))
