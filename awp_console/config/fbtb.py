"""The thesis's Flexible Beam Test Bed machine file (``kind: fbtb``) as typed, frozen dataclasses.

``plant`` is the twin's truth (read only by ``sim/fbtb*.py``); ``controller`` holds the tunings and
the controller's own estimates; ``experiment`` the set-up of the thesis's Tables 1-2.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

from awp_console.config.schema import CheckError, bounded, dataclass
from awp_console.errors import InputError


@dataclass(frozen=True)
class Beam:
    """Six rigid sections joined by five torsional springs/dampers (thesis section 2.1)."""

    section_length_m: tuple[float, ...] = bounded(gt=0, max=10, unit="m")
    mass_4m_kg: tuple[float, ...] = bounded(gt=0, max=1e3, unit="kg")
    mass_2m_kg: tuple[float, ...] = bounded(gt=0, max=1e3, unit="kg")
    joint_stiffness_Nm_rad: float = bounded(gt=0, max=1e9, unit="N m/rad")
    joint_damping_Nms_rad: float = bounded(min=0, max=1e7, unit="N m s/rad")
    platform_mass_kg: float = bounded(min=0, max=1e4, unit="kg")
    platform_radius_4m_m: float = bounded(gt=0, max=20, unit="m")
    platform_radius_2m_m: float = bounded(gt=0, max=20, unit="m")
    platform_profile: Literal["code", "linear"] = "code"
    mass_update_s: float = bounded(gt=0, max=1.0, default=0.1, unit="s")

    def _check(self) -> None:
        n = len(self.section_length_m)
        if n < 2:
            raise CheckError("section_length_m", f"expected at least 2 sections, got {n}")
        for key in ("mass_4m_kg", "mass_2m_kg"):
            if len(getattr(self, key)) != n:
                raise CheckError(key, f"expected {n} items (one per section), got {len(getattr(self, key))}")
        m4, m2 = sum(self.mass_4m_kg), sum(self.mass_2m_kg)
        if abs(m4 - m2) > 1e-3 * m4:
            raise CheckError(
                "mass_2m_kg",
                f"total {m2:.4f} kg differs from mass_4m_kg total {m4:.4f} kg: "
                "mass shifting must conserve the beam's mass",
            )
        if not self.platform_radius_2m_m < self.platform_radius_4m_m:
            raise CheckError("platform_radius_2m_m", "must be smaller than platform_radius_4m_m")


@dataclass(frozen=True)
class Hydraulics:
    """Servo valve + rotary actuator, thesis eqs. 9-22 (constants converted from the code)."""

    flow_model: Literal["orifice", "linear"]
    Cv_m3_s_V_Pa05: float = bounded(gt=0, max=1e-3)
    Kq_m3_s_V: float = bounded(gt=0, max=1.0)
    Kc_m3_s_Pa: float = bounded(min=0, max=1e-6)
    supply_pressure_Pa: float = bounded(min=1e5, max=1e8, unit="Pa")
    bulk_modulus_Pa: float = bounded(min=1e7, max=1e10, unit="Pa")
    total_volume_m3: float = bounded(gt=0, max=1, unit="m^3")
    displacement_m3_rad: float = bounded(gt=0, max=0.01, unit="m^3/rad")
    leakage_m3_s_Pa: float = bounded(min=0, max=1e-6)
    motor_inertia_kg_m2: float = bounded(gt=0, max=1e3, unit="kg m^2")
    motor_damping_Nms_rad: float = bounded(min=0, max=1e6, unit="N m s/rad")
    motor_extra_damping_Nms_rad: float = bounded(min=0, max=1e6, unit="N m s/rad")
    coulomb_coefficient: float = bounded(min=0, max=1)  # eq. 12's Cf: the code's model only
    rk4_step_s: float = bounded(min=1e-7, max=1e-3, unit="s")
    torque_limit_Nm: float = bounded(gt=0, max=1e7, unit="N m")
    torque_deadband_Nm: float = bounded(min=0, max=1e6, unit="N m")
    coulomb_friction_Nm: float = bounded(min=0, max=1e6, default=8.0, unit="N m")  # consistent model: against motion
    # false: the equations, pressure as a state, motor = base shaft; true: the code's per-call model
    thesis_code_quirks: bool = False
    integrator: Literal["fast", "rk4"] = "fast"

    def _check(self) -> None:
        if not self.torque_deadband_Nm < self.torque_limit_Nm:
            raise CheckError("torque_deadband_Nm", "must be smaller than torque_limit_Nm")


@dataclass(frozen=True)
class FbtbPlant:
    beam: Beam
    hydraulics: Hydraulics
    step_s: float = bounded(min=1e-5, max=0.01, unit="s")

    def _check(self) -> None:
        n = self.step_s / self.hydraulics.rk4_step_s
        if abs(n - round(n)) > 1e-6 or round(n) < 1:
            raise CheckError("hydraulics.rk4_step_s", f"must divide step_s ({self.step_s} s) evenly")


# The actuator models (``plant.hydraulics.thesis_code_quirks``), as the experiments' --model names them
MODELS = ("thesis_code", "consistent")


@dataclass(frozen=True)
class Tuning:
    """One gain set of eq. 8 (thesis section 2.3): the same for both actuator models."""

    length_m: float = bounded(gt=0, max=20, unit="m")
    Kp_V_rad: float = bounded(min=0, max=1e4)
    Kd_V_s_rad: float = bounded(min=0, max=1e4)
    aux_V_m2_N: float = bounded(min=0, max=1e4)


@dataclass(frozen=True)
class NotchFit:
    """A tuning's robust notch filter, fitted to one actuator model."""

    notch_hz: tuple[float, ...] = bounded(gt=0, max=1000, increasing=True, length=2, unit="Hz")
    pole_ratio: float = bounded(gt=0, max=20)  # low-pass poles at pole_ratio * notch frequency


@dataclass(frozen=True)
class Scheduled:
    """Our gain-scheduled variant: notch frequencies and inertia tabulated against length."""

    length_m: tuple[float, ...] = bounded(gt=0, max=20, increasing=True, unit="m")
    notch1_hz: tuple[float, ...] = bounded(gt=0, max=1000, unit="Hz")
    notch2_hz: tuple[float, ...] = bounded(gt=0, max=1000, unit="Hz")
    inertia_kg_m2: tuple[float, ...] = bounded(gt=0, max=1e5, unit="kg m^2")
    pole_hz: tuple[float, ...] = bounded(gt=0, max=1e4, unit="Hz")  # low-pass pair of the first notch

    def _check(self) -> None:
        n = len(self.length_m)
        if n < 2:
            raise CheckError("length_m", f"expected at least 2 points, got {n}")
        for key in ("notch1_hz", "notch2_hz", "inertia_kg_m2", "pole_hz"):
            if len(getattr(self, key)) != n:
                raise CheckError(key, f"expected {n} items (one per length_m), got {len(getattr(self, key))}")


@dataclass(frozen=True)
class ModelFit:
    """The controller and experiment parameters fitted to one actuator model.

    ``notch_rule`` says where the notches were placed (``servo_held``: the modes of the beam on the
    code's torque-source servo, linearized as a spring/damper/inertia at the base;
    ``closed_loop``: the modes of the linearized closed loop with the pressure state);
    ``schedule_on`` the length the scheduled variant interpolates on (``nominal``: 2 + 2 * the
    extension fraction; ``inertia_equivalent``: the fixed length with the present layout's rigid
    inertia). ``pressure_signal`` is eq. 7's P_act: ``rigid_estimate`` (the code: J th''/Dm, the
    rigid beam's pressure) or ``measured`` (the load pressure across the actuator's ports, which
    carries the beam's elastic torque at the base); ``pressure_gain_V_Pa`` replaces the tunings'
    aux when > 0 (0: the thesis's aux of each tuning)."""

    notch_rule: Literal["servo_held", "closed_loop"]
    schedule_on: Literal["nominal", "inertia_equivalent"]
    tunings: dict[str, NotchFit]
    scheduled: Scheduled
    pressure_signal: Literal["rigid_estimate", "measured"] = "rigid_estimate"
    pressure_gain_V_Pa: float = bounded(min=0, default=0.0)


@dataclass(frozen=True)
class FbtbController:
    Dm_m3_rad: float = bounded(gt=0, max=0.01, unit="m^3/rad")
    supply_pressure_Pa: float = bounded(min=1e5, max=1e8, unit="Pa")
    Cv_m3_s_V_Pa05: float = bounded(gt=0, max=1e-3)
    feedforward_gain: float = bounded(min=0, max=100)
    inertia_mass_kg: float = bounded(gt=0, max=1e4, unit="kg")
    inertia_lengths_m: tuple[float, ...] = bounded(gt=0, max=20, increasing=True, unit="m")
    tunings: dict[str, Tuning]
    fits: dict[str, ModelFit]  # one per actuator model (MODELS)

    def _check(self) -> None:
        for need in ("2m", "4m"):
            if need not in self.tunings:
                raise CheckError("tunings", f"needs a tuning named {need!r}, has {sorted(self.tunings)}")
        for model in MODELS:
            if model not in self.fits:
                raise CheckError(
                    "fits", f"needs a fit named {model!r} (one per actuator model), has {sorted(self.fits)}"
                )
        for model, fit in self.fits.items():
            if model not in MODELS:
                raise CheckError(f"fits.{model}", f"unknown actuator model: expected one of {', '.join(MODELS)}")
            if sorted(fit.tunings) != sorted(self.tunings):
                raise CheckError(
                    f"fits.{model}.tunings",
                    f"expected one notch fit per tuning ({', '.join(sorted(self.tunings))}), "
                    f"has {', '.join(sorted(fit.tunings))}",
                )

    def fit(self, model: str) -> ModelFit:
        """The parameters fitted to actuator model ``model`` (``thesis_code`` or ``consistent``)."""
        try:
            return self.fits[model]
        except KeyError:
            raise InputError(f"fbtb: unknown actuator model {model!r}: expected one of {', '.join(MODELS)}") from None


@dataclass(frozen=True)
class Experiment:
    start_deg: float = bounded(min=-360, max=360, unit="deg")
    target_deg: float = bounded(min=-360, max=360, unit="deg")
    duration_s: float = bounded(gt=0, max=600, unit="s")
    profile: Literal["quintic", "cubic", "step"]
    move_time_s: float = bounded(min=0, max=600, unit="s")
    translation_time_s: float = bounded(gt=0, max=600, unit="s")
    table2_translation_times_s: tuple[float, ...] = bounded(gt=0, max=600, unit="s")
    band: float = bounded(gt=0, lt=1, default=0.05)

    def _check(self) -> None:
        if self.start_deg == self.target_deg:
            raise CheckError("target_deg", "must differ from start_deg")


@dataclass(frozen=True)
class FbtbMachine:
    kind: Literal["fbtb"]
    name: str
    description: str
    plant: FbtbPlant
    controller: FbtbController
    experiment: Experiment
    source: str = ""  # path of the file it came from (set by the loader)

    @property
    def model(self) -> str:
        """The twin's actuator model: ``thesis_code`` (the code as run) or ``consistent``."""
        return "thesis_code" if self.plant.hydraulics.thesis_code_quirks else "consistent"

    def with_model(self, model: str) -> FbtbMachine:
        """This machine with the twin's actuator model set to ``model`` (the controller then
        uses that model's fit: ``FbtbControl(..., model=machine.model)``)."""
        self.controller.fit(model)  # validates the name
        h = dataclasses.replace(self.plant.hydraulics, thesis_code_quirks=model == "thesis_code")
        return dataclasses.replace(self, plant=dataclasses.replace(self.plant, hydraulics=h))
