"""Machine links: one interface (:class:`MachineLink`), backends looked up by name, imported lazily.

``open_link("twin", machine)`` never imports CAN code; ``open_link("can", machine, ...)`` never
imports the plant.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from awp_console.link.base import MachineLink
from awp_console.signals import AXES, AccelSample, Reading, SensorFrame, ValveDemands, ValveStatus

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

# name -> "module:Class"
BACKENDS = {
    "twin": "awp_console.link.twin:TwinLink",
    "can": "awp_console.link.can_link:CanLink",
}


def open_link(kind: str, machine: AwpMachine, **options: Any) -> MachineLink:
    """Create the link backend ``kind`` for ``machine`` (an :class:`AwpMachine`)."""
    try:
        target = BACKENDS[kind]
    except KeyError:
        raise ValueError(f"unknown link {kind!r}: expected one of {', '.join(BACKENDS)}") from None
    module, cls = target.split(":")
    backend: type[MachineLink] = getattr(importlib.import_module(module), cls)
    return backend(machine, **options)


__all__ = [
    "AXES",
    "AccelSample",
    "MachineLink",
    "Reading",
    "SensorFrame",
    "ValveDemands",
    "ValveStatus",
    "open_link",
    "BACKENDS",
]
