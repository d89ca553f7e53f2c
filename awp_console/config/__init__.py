"""Machine files: YAML in ``assets/machines`` -> typed, frozen dataclasses.

``load_machine("awp24")`` or ``load_machine("path/to/file.yaml")``. The top-level ``kind`` key picks
the schema (``awp``: :class:`AwpMachine`; ``fbtb``: the thesis test bed).
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from typing import Any

import yaml

from awp_console.errors import ConfigError
from awp_console.config.schema import build

ASSETS_DIR = Path(__file__).resolve().parents[2] / "assets"
MACHINES_DIR = ASSETS_DIR / "machines"

# kind -> (module, class); imported lazily so one kind never imports another's code
_KINDS = {
    "awp": ("awp_console.config.awp", "AwpMachine"),
    "fbtb": ("awp_console.config.fbtb", "FbtbMachine"),
}


def machine_path(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    return MACHINES_DIR / f"{name_or_path}.yaml"


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads ``1e8`` and ``1.55e8`` as floats (YAML 1.1 needs ``1.55e+8``)."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?(?:[eE][-+]?[0-9]+)$""", re.X),
    list("-+0123456789"),
)


def read_yaml(path: Path) -> Any:
    """Parse a YAML file; any error becomes a ConfigError naming the file (and line)."""
    try:
        text = path.read_text()
    except OSError as e:
        raise ConfigError(str(path), "", f"cannot read file: {e.strerror}") from None
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark else ""
        raise ConfigError(str(path), "", f"invalid YAML: {where}{getattr(e, 'problem', e)}") from None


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
