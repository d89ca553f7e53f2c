"""The machine-link base class: public calls here, small private hooks in each backend.

Modelled on python-can's ``BusABC``: the base owns validation, read-only enforcement, timeouts and
staleness; a backend overrides only ``_send``, ``_receive``, ``_advance`` and ``_close``.

Time is explicit. ``advance(dt_s)`` moves the link's clock: the twin link steps its plant, a CAN
link to a real machine just lets time pass (or waits, when paced). ``time_s`` is link time.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

from awp_console.config.awp import stale_horizons_s
from awp_console.errors import InputError, LinkError, LinkTimeout
from awp_console.signals import Fault, SensorFrame, ValveDemands

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

__all__ = ["MachineLink", "stale_horizons_s"]


class MachineLink(ABC):
    #: a read-only link (monitor mode, replay) never transmits
    read_only: bool = False

    def __init__(self, machine: AwpMachine, *, read_only: bool = False):
        self.machine = machine
        self.read_only = read_only or self.read_only
        self._last_frame: SensorFrame | None = None
        self._closed = False
        self.stale_cycles = machine.controller.safety.stale_cycles
        self._stale_after_s = stale_horizons_s(machine)
        sa = self._stale_after_s  # the four readings' horizons in SensorFrame's order (stale_signals)
        self._stale_h = (sa["theta1_rad"], sa["l_ab_m"], sa["tele_stroke_m"], sa["theta5_rad"])

    # -- public API -------------------------------------------------------------------------
    def send_demands(self, demands: ValveDemands) -> None:
        """Send flow demands to the valves. Raises LinkError on a read-only link."""
        if self.read_only:
            raise LinkError(f"{type(self).__name__} is read-only (monitor/replay): demands not sent")
        if self._closed:
            raise LinkError(f"{type(self).__name__} is closed")
        demands.check_finite()
        self._send(demands)

    def read_sensors(self, timeout_s: float | None = 0.0) -> SensorFrame:
        """The latest sensor frame. Raises LinkTimeout if none arrived within ``timeout_s``."""
        frame = self._receive(timeout_s)
        if frame is None:
            if self._last_frame is None:
                raise LinkTimeout(f"{type(self).__name__}: no sensor data within {timeout_s} s")
            frame = self._last_frame
        self._last_frame = frame
        return frame

    def stale_signals(self, frame: SensorFrame, now_s: float | None = None) -> list[str]:
        """Names of the readings in ``frame`` older than ``stale_cycles`` of their rate."""
        now = self.time_s if now_s is None else now_s
        h1, h2, h3, h4 = self._stale_h
        if (
            now - frame.theta1_rad[1] <= h1
            and now - frame.l_ab_m[1] <= h2
            and now - frame.tele_stroke_m[1] <= h3
            and now - frame.theta5_rad[1] <= h4
        ):  # none stale (every tick of a healthy link): no dict of the readings built
            return []
        return [name for name, r in frame.readings().items() if now - r.t_s > self._stale_after_s[name]]

    def report_faults(self, faults: tuple[Fault, ...]) -> None:
        """The controller's active faults after a tick (a CAN link broadcasts them as DM1)."""
        if not self.read_only and not self._closed:
            self._report_faults(faults)

    def advance(self, dt_s: float) -> None:
        """Move link time on by ``dt_s`` (the twin steps its plant)."""
        if dt_s < 0:
            raise ValueError(f"advance: dt_s must be >= 0, got {dt_s}")
        self._advance(dt_s)

    def inject_fault(self, name: str, **params: float) -> None:
        """Break something on purpose (training: the instructor's faults, sim/faults.py)."""
        self._inject(name, params)

    def clear_faults(self, name: str | None = None) -> None:
        """End injected fault ``name`` (None: all of them)."""
        self._clear(name)

    @property
    def injected_faults(self) -> tuple[str, ...]:
        """The injected faults now active."""
        return self._injected()

    @property
    @abstractmethod
    def time_s(self) -> float:
        """Link time, s."""

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._close()

    def __enter__(self) -> MachineLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- backend hooks ----------------------------------------------------------------------
    @abstractmethod
    def _send(self, demands: ValveDemands) -> None: ...

    @abstractmethod
    def _receive(self, timeout_s: float | None) -> SensorFrame | None: ...

    def _advance(self, dt_s: float) -> None:
        pass

    def _report_faults(self, faults: tuple[Fault, ...]) -> None:
        pass

    def _close(self) -> None:
        pass

    def _inject(self, name: str, params: dict[str, float]) -> None:
        raise InputError(f"fault {name}: the {type(self).__name__} cannot inject faults (use the twin or the CAN link)")

    def _clear(self, name: str | None) -> None:
        pass

    def _injected(self) -> tuple[str, ...]:
        return ()
