"""The twin link: the :mod:`sim.awp` plant in process, no encoding (docs/design.md section 1).

``advance(dt)`` steps the plant in ``plant.step_s`` substeps (a fractional remainder is carried
to the next call, so time never drifts); ``read_sensors()`` returns what the ECU would see.
``truth()`` is for experiments and the console's truth overlay, never for the controller.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from awp_console.link.base import MachineLink
from awp_console.signals import SensorFrame, ValveDemands

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

    # the package name, as everywhere (mypy does not follow the package-dir mapping: Any to it)
    from awp_console.sim.awp import AwpPlant
    from awp_console.sim.plant_base import Truth


class TwinLink(MachineLink):
    """MachineLink to the in-process digital twin of an AWP machine."""

    def __init__(
        self,
        machine: AwpMachine,
        *,
        initial: Any = None,
        payload_kg: float | None = None,
        seed: int | None = None,
        read_only: bool = False,
    ):
        super().__init__(machine, read_only=read_only)
        from awp_console.sim import awp  # the plant is imported only when a twin link is opened

        self.plant: AwpPlant = awp.AwpPlant(machine, initial=initial, payload_kg=payload_kg, seed=seed)
        self._pending_s = 0.0

    @property
    def time_s(self) -> float:
        t_s: float = self.plant.t_s  # mypy cannot follow sim/'s own awp_console.sim imports: typed here
        return t_s

    def _send(self, demands: ValveDemands) -> None:
        self.plant.set_demands(demands)

    def _advance(self, dt_s: float) -> None:
        step = self.plant.dt
        self._pending_s += dt_s
        n = int(self._pending_s / step + 1e-9)
        if n:
            self._pending_s -= n * step
            self.plant.run_steps(n)

    def _receive(self, timeout_s: float | None) -> SensorFrame | None:
        frame: SensorFrame = self.plant.sensor_frame()  # typed here: the plant is Any to mypy
        return frame

    # -- twin only --------------------------------------------------------------------------
    def truth(self) -> Truth:
        """Ground truth (:class:`sim.awp.Truth`): true tip, deflection, modal state; computed
        when first read (the loop asks every tick, its readers are fewer)."""
        truth: Truth = self.plant.truth_later()  # mypy cannot follow sim/'s own awp_console.sim imports: typed here
        return truth

    def set_payload(self, kg: float) -> None:
        """Change the basket load, kg (0 .. 120 % of rated)."""
        self.plant.set_payload(kg)

    def _inject(self, name: str, params: dict[str, float]) -> None:
        self.plant.faults.inject(self.plant, name, params)

    def _clear(self, name: str | None) -> None:
        self.plant.faults.clear(self.plant, name)

    def _injected(self) -> tuple[str, ...]:
        # mypy cannot follow sim/'s own awp_console.sim imports: typed here
        names: tuple[str, ...] = self.plant.faults.names
        return names

    def reset(self, joints: Any = None, payload_kg: float | None = None) -> None:
        """Restart the twin at rest at ``joints`` (None: the start pose), time 0."""
        self.plant.reset(joints, payload_kg)
        self._pending_s = 0.0
        self._last_frame = None
