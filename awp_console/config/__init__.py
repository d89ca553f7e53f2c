"""Machine files: YAML in ``assets/machines`` -> typed, frozen dataclasses.

``load_machine("awp24")`` or ``load_machine("path/to/file.yaml")``. The top-level ``kind`` key picks
the schema (``awp``: :class:`AwpMachine`; ``fbtb``: the thesis test bed).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import Any

import yaml

from awp_console.config.schema import build
from awp_console.config.yaml_loader import MAX_FILE_BYTES, load_yaml
from awp_console.errors import ConfigError
from awp_console.resources import ASSETS_DIR, MACHINES_DIR  # noqa: F401  (re-exported)

# kind -> (module, class); imported lazily so one kind never imports another's code
_KINDS = {
    "awp": ("awp_console.config.awp", "AwpMachine"),
    "fbtb": ("awp_console.config.fbtb", "FbtbMachine"),
}


def machine_names() -> list[str]:
    """The machine files shipped with the package (``awp24``, ``fbtb``; not calibration files)."""
    return sorted(p.stem for p in MACHINES_DIR.glob("*.yaml") if not p.stem.endswith("_cal"))


def machine_path(name_or_path: str | Path) -> Path:
    """A shipped machine's file for a bare name (``awp24``), else the path as given."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or len(p.parts) != 1 or p.is_file():
        return p
    shipped = MACHINES_DIR / f"{name_or_path}.yaml"
    if not shipped.is_file():
        raise ConfigError(
            str(name_or_path),
            "",
            f"no such machine file or shipped machine: expected a YAML path or one of {', '.join(machine_names())}",
        )
    return shipped


def read_text(path: Path) -> str:
    """A config file's text: size-limited, UTF-8; every failure a ConfigError naming the file."""
    try:
        with open(path, "rb") as f:
            data = f.read(MAX_FILE_BYTES + 1)
    except IsADirectoryError:
        raise ConfigError(str(path), "", "cannot read file: is a folder") from None
    except OSError as e:
        raise ConfigError(str(path), "", f"cannot read file: {e.strerror}") from None
    if len(data) > MAX_FILE_BYTES:
        raise ConfigError(str(path), "", f"file larger than {MAX_FILE_BYTES // 1024} KiB: not a machine file")
    nul = data.find(b"\0")
    if nul >= 0:
        raise ConfigError(str(path), "", f"binary file (NUL byte at offset {nul}): expected YAML text")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        line = data[: e.start].count(b"\n") + 1
        raise ConfigError(
            str(path), "", f"not UTF-8 text: byte 0x{data[e.start]:02x} at line {line} (offset {e.start})"
        ) from None


def read_yaml(path: Path) -> Any:
    """Parse a YAML file; any error becomes a ConfigError naming the file (and line)."""
    text = read_text(path)
    try:
        return load_yaml(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise ConfigError(str(path), "", f"invalid YAML: {where}{getattr(e, 'problem', e)}") from None
    except RecursionError:  # below MAX_DEPTH only if the interpreter's stack is tiny
        raise ConfigError(str(path), "", "invalid YAML: nested too deeply") from None


def load_machine(name_or_path: str | Path = "awp24") -> Any:
    """Load and validate a machine file by name (``awp24``, ``fbtb``) or by path."""
    path = machine_path(name_or_path)
    raw = read_yaml(path)
    file = str(path)
    if not isinstance(raw, dict):
        raise ConfigError(file, "", "expected a mapping at the top level")
    kind = raw.get("kind")
    if kind not in _KINDS:
        raise ConfigError(file, "kind", f"wrong value {kind!r}: expected one of {', '.join(map(repr, _KINDS))}")
    module, cls_name = _KINDS[kind]
    cls = getattr(importlib.import_module(module), cls_name)
    raw = dict(raw)
    raw.setdefault("source", file)
    machine = build(cls, raw, file=file)
    hook = getattr(machine, "_resolve", None)
    return hook(path) if hook else machine
