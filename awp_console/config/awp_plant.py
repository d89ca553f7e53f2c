"""The ``plant:`` section of an AWP machine file: the twin's "true" physics.

Only ``sim/`` reads these values; the controller has its own estimates (docs/design.md section 1).
"""

from __future__ import annotations

from awp_console.config.schema import CheckError, bounded, dataclass


@dataclass(frozen=True)
class BoomSection:
    """One telescope section (outer first); overlaps take the outer section's EI, masses add."""

    length_m: float = bounded(gt=0, max=100, unit="m")
    EI_lift_Nm2: float = bounded(gt=0, max=1e12, unit="N m^2")  # bending in the lift (vertical) plane
    EI_slew_Nm2: float = bounded(gt=0, max=1e12, unit="N m^2")  # bending in the slew (lateral) plane
    mass_per_length_kg_m: float = bounded(gt=0, max=1e4, unit="kg/m")


@dataclass(frozen=True)
class ModalDamping:
    """zeta(l3) = zeta_ref * (l3_ref / l3) ** exponent for the dominant mode of each plane."""

    zeta_ref: float = bounded(gt=0, lt=1)
    l3_ref_m: float = bounded(gt=0, max=200, unit="m")
    exponent: float = bounded(min=0, max=3)


@dataclass(frozen=True)
class Boom:
    sections: tuple[BoomSection, ...]
    min_overlap_m: float = bounded(gt=0, max=50, unit="m")
    basket_mass_kg: float = bounded(min=0, max=1e4, unit="kg")  # basket, rotator, leveller
    damping_lift: ModalDamping
    damping_slew: ModalDamping

    def _check(self) -> None:
        if len(self.sections) < 1:
            raise CheckError("sections", "expected at least one section")
        for i, s in enumerate(self.sections[1:], 1):  # an inner section must overlap the outer one
            if not s.length_m > self.min_overlap_m:
                raise CheckError(
                    f"sections[{i}].length_m",
                    f"{s.length_m} m too short: an inner section must "
                    f"be longer than min_overlap_m ({self.min_overlap_m} m)",
                )

    @property
    def retracted_m(self) -> float:
        """Boom length with every section retracted (the outer section's length)."""
        return self.sections[0].length_m

    @property
    def extended_m(self) -> float:
        """Boom length with every section out to the minimum overlap."""
        return sum(s.length_m for s in self.sections) - (len(self.sections) - 1) * self.min_overlap_m


@dataclass(frozen=True)
class RootCompliance:
    """Compliance at the boom root, in series with the beam (docs/design.md section 4.1)."""

    lift_structure_Nm_rad: float = bounded(gt=0, max=1e13, unit="N m/rad")  # turntable/chassis, lift plane
    slew_structure_Nm_rad: float = bounded(gt=0, max=1e13, unit="N m/rad")  # turntable, slew ring and gear
    oil_bulk_modulus_Pa: float = bounded(min=1e7, max=1e10, unit="Pa")
    lift_line_volume_m3: float = bounded(min=0, max=1, unit="m^3")  # hose + valve volume on each cylinder side
    slew_motor_volume_m3: float = bounded(min=0, max=1, unit="m^3")  # trapped oil per motor side


@dataclass(frozen=True)
class ValveDynamics:
    """Flow-demand valve: spool loop as 2nd-order lag, deadband, pressure compensation."""

    bandwidth_hz: float = bounded(gt=0, max=200)
    damping: float = bounded(gt=0, max=2)
    deadband_frac: float = bounded(min=0, lt=0.5)  # of max flow
    supply_pressure_Pa: float = bounded(min=1e5, max=1e8, unit="Pa")
    compensator_margin_Pa: float = bounded(min=0, max=1e7, unit="Pa")  # pressure drop the compensator needs

    def _check(self) -> None:
        if not self.compensator_margin_Pa < self.supply_pressure_Pa:
            raise CheckError(
                "compensator_margin_Pa",
                f"{self.compensator_margin_Pa} Pa must be below supply_pressure_Pa ({self.supply_pressure_Pa} Pa)",
            )


@dataclass(frozen=True)
class LoadCell:
    """Basket load-sensing cell (payload, kg), read by the ECU for the overload alarm."""

    rate_hz: float = bounded(min=0.1, max=1000, unit="Hz")
    noise_std: float = bounded(min=0, max=1e3, unit="kg")
    quantization: float = bounded(min=0, max=1e3, unit="kg")
    latency_s: float = bounded(min=0, max=1)


@dataclass(frozen=True)
class PressureSensor:
    """Port pressure sensors embedded in the valve sections (reported with valve status)."""

    noise_std: float = bounded(min=0, max=1e7, unit="Pa")
    quantization: float = bounded(min=0, max=1e7, unit="Pa")


@dataclass(frozen=True)
class StartPose:
    """The twin's default initial joints."""

    theta1_deg: float = bounded(min=-360, max=360, unit="deg")
    theta2_deg: float = bounded(min=-180, max=180, unit="deg")
    l3_m: float = bounded(gt=0, max=200, unit="m")
    theta5_deg: float = bounded(min=-360, max=360, unit="deg")


@dataclass(frozen=True)
class PlantParams:
    step_s: float = bounded(min=1e-5, max=0.01, unit="s")
    seed: int = bounded(min=0, max=2**63 - 1)
    boom: Boom
    root: RootCompliance
    valves: ValveDynamics
    load_cell: LoadCell
    pressure_sensor: PressureSensor
    start_pose: StartPose
    modal_refresh_s: float = bounded(gt=0, max=0.1, unit="s")

    def _check(self) -> None:
        if not self.modal_refresh_s >= self.step_s:
            raise CheckError("modal_refresh_s", f"{self.modal_refresh_s} s must be at least step_s ({self.step_s} s)")
