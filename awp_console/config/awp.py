"""The 24 m AWP machine file (``kind: awp``) as typed, frozen dataclasses.

Sections, following docs/design.md section 1:
- ``geometry``, ``hardware``, ``limits``, ``sensors``: facts from drawings and data sheets that
  both the plant and the controller may use;
- ``plant``: the twin's "true" physics (see :mod:`awp_console.config.awp_plant`); the controller
  never reads it;
- ``controller``: the ECU's estimates and tuning; the plant never reads it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

from awp_console.config.awp_plant import PlantParams
from awp_console.config.can_map import CanSection
from awp_console.config.schema import CheckError, bounded, dataclass


@dataclass(frozen=True)
class Range:
    """A closed interval [min, max] in the unit named by the key."""

    min: float
    max: float

    def _check(self) -> None:
        if not self.max > self.min:
            raise CheckError("max", f"expected max > min, got min={self.min}, max={self.max}")

    def clamp(self, v: float) -> float:
        return self.min if v < self.min else self.max if v > self.max else v

    def contains(self, v: float, tol: float = 0.0) -> bool:
        return self.min - tol <= v <= self.max + tol


@dataclass(frozen=True)
class DHRow:
    """One row of a Denavit-Hartenberg table (paper Table II, eq. 2)."""

    joint: str
    type: Literal["revolute", "prismatic"]
    a_m: float
    alpha_deg: float
    d_m: float = 0.0  # constant part of d (prismatic joints add the joint value)
    theta_deg: float = 0.0  # constant part of theta (revolute joints add the joint value)
    coupled_to: str | None = None  # joint not independent: value = coupling_gain * coupled_to
    coupling_gain: float = 1.0


@dataclass(frozen=True)
class LiftMount:
    """Lift-cylinder mount of eq. 11: A on the turntable, B on the boom, O1 the boom pivot."""

    L_AO1_m: float = bounded(gt=0, max=50, unit="m")
    L_BO1_m: float = bounded(gt=0, max=50, unit="m")
    angle_O0O1A_deg: float = bounded(min=0, max=360, unit="deg")
    angle_BO1O3_deg: float = bounded(min=-90, max=90, unit="deg")


@dataclass(frozen=True)
class Chassis:
    """Drawn dimensions of the carrier (scene and stability only)."""

    length_m: float = bounded(gt=0, max=100, unit="m")
    width_m: float = bounded(gt=0, max=20, unit="m")
    rear_track_m: Range  # extendable rear axle
    turntable_radius_m: float = bounded(gt=0, max=20, unit="m")


@dataclass(frozen=True)
class Geometry:
    base_height_m: float = bounded(min=0, max=50, unit="m")  # O0 above ground
    dh: tuple[DHRow, ...]
    lift_mount: LiftMount
    l3_retracted_m: float = bounded(gt=0, max=200, unit="m")  # l3 at zero telescope-cylinder stroke
    tele_ratio: float = bounded(gt=0, max=10)  # l3 travel per telescope-cylinder travel (linkage)
    chassis: Chassis

    def _check(self) -> None:
        names = [r.joint for r in self.dh]
        for need in ("theta1", "theta2", "l3", "theta5"):
            if need not in names:
                raise CheckError("dh", f"DH table needs a row for joint {need!r}, has {names}")
        for i, r in enumerate(self.dh):
            if r.coupled_to is not None and r.coupled_to not in names:
                raise CheckError(f"dh[{i}].coupled_to", f"unknown joint {r.coupled_to!r}")

    @property
    def L_O0O1_m(self) -> float:
        """Pivot offset from the slew axis: a_1 of Table II."""
        return self.dh[0].a_m


@dataclass(frozen=True)
class Cylinder:
    bore_m: float = bounded(gt=0, max=2, unit="m")
    rod_m: float = bounded(gt=0, max=2, unit="m")
    closed_length_m: float = bounded(min=0, max=50, unit="m")  # pin-to-pin (lift) or 0 (tele)
    stroke_m: float = bounded(gt=0, max=50, unit="m")

    def _check(self) -> None:
        if not self.rod_m < self.bore_m:
            raise CheckError("rod_m", f"rod {self.rod_m} m must be smaller than bore {self.bore_m} m")

    @property
    def area_piston_m2(self) -> float:
        return 3.141592653589793 / 4 * self.bore_m**2

    @property
    def area_annulus_m2(self) -> float:
        return 3.141592653589793 / 4 * (self.bore_m**2 - self.rod_m**2)


@dataclass(frozen=True)
class RotaryDrive:
    """Hydraulic motor and gear: flow per joint radian = displacement * gear ratio."""

    displacement_m3_rev: float = bounded(gt=0, max=0.01, unit="m^3/rev")  # 10 L/rev
    gear_ratio: float = bounded(gt=0, max=10000)

    @property
    def flow_per_rad_m3(self) -> float:
        return self.displacement_m3_rev / (2 * 3.141592653589793) * self.gear_ratio


@dataclass(frozen=True)
class ValveSection:
    max_flow_m3s: float = bounded(gt=0, max=0.05, unit="m^3/s")  # 3000 L/min


@dataclass(frozen=True)
class Valves:
    slew: ValveSection
    lift: ValveSection
    tele: ValveSection
    yaw: ValveSection
    # the data sheet's deadband, a share of the demand range (|demand| <= it: no flow); the
    # shaped flow demands carry what falls inside it (control/axis_shaper.py)
    deadband_frac: float = bounded(min=0, lt=0.5, default=0.0)


@dataclass(frozen=True)
class Hardware:
    lift_cylinder: Cylinder
    tele_cylinder: Cylinder
    slew_drive: RotaryDrive
    yaw_drive: RotaryDrive
    valves: Valves


@dataclass(frozen=True)
class JointLimits:
    theta1_deg: Range
    theta2_deg: Range
    l3_m: Range
    theta5_deg: Range


@dataclass(frozen=True)
class CartesianLimits:
    """Operator rates in closed-loop mode and the work envelope in frame O0."""

    v_xy_max_mps: float = bounded(gt=0, max=5, unit="m/s")
    v_z_max_mps: float = bounded(gt=0, max=5, unit="m/s")
    phi_rate_max_deg_s: float = bounded(gt=0, max=180, unit="deg/s")
    reach_max_m: float = bounded(gt=0, max=200, unit="m")  # radial distance of the tip from the slew axis
    z_min_m: float = bounded(
        min=-200, max=200, default=0.0, unit="m"
    )  # tip height in O0 (O0 is base_height_m above ground)


@dataclass(frozen=True)
class Limits:
    joints: JointLimits
    cartesian: CartesianLimits


@dataclass(frozen=True)
class Sensor:
    rate_hz: float = bounded(min=1, max=10000, unit="Hz")
    noise_std: float = bounded(min=0, max=100)  # in the sensor's unit (m, rad, m/s^2)
    quantization: float = bounded(min=0, max=10)  # LSB in the sensor's unit; 0 = none
    latency_s: float = bounded(min=0, max=1)


@dataclass(frozen=True)
class Accelerometer(Sensor):
    """The tip accelerometer: where it sits on the basket (basket frame: x along the basket's
    heading, y to its left, z up; from the tip point O5), m."""

    mount_offset_m: tuple[float, ...] = bounded(length=3, min=-3.0, max=3.0, default=(0.0, 0.0, 0.0), unit="m")


@dataclass(frozen=True)
class Sensors:
    lift_laser: Sensor  # lift-cylinder pin-to-pin length l_AB, m
    tele_laser: Sensor  # telescope-cylinder stroke, m
    slew_encoder: Sensor  # theta1, rad
    yaw_encoder: Sensor  # theta5, rad
    tip_accelerometer: Accelerometer  # 3 axes, m/s^2: specific force in the basket frame
    valve_status: Sensor  # actual flow and port pressures of each valve section


@dataclass(frozen=True)
class AxisGains:
    """Eq. 13 in velocity units: q = A_dir * (kf*ydot_d + kp*e + ki*int(e)).

    ``A_dir`` is the actuator's flow per unit of motion in the commanded direction (piston or
    annulus area for cylinders, displacement*gear for motors), so one gain set serves both
    directions and the flow gains differ by the area ratio, as the paper notes.
    """

    kf: float = bounded(min=0, max=10)
    kp_per_s: float = bounded(min=0, max=1000, unit="1/s")
    ki_per_s2: float = bounded(min=0, max=1e5, unit="1/s^2")
    integral_limit: float = bounded(min=0, max=100)  # anti-windup clamp on int(e), actuator units * s


@dataclass(frozen=True)
class AxisSet:
    slew: AxisGains
    lift: AxisGains
    tele: AxisGains
    yaw: AxisGains


@dataclass(frozen=True)
class DeflectionEstimate:
    """Controller estimates for eqs. 9-10 (uniform beam), plus the root compliance it omits."""

    EI_Nm2: float = bounded(gt=0, max=1e12, unit="N m^2")
    rho_kg_m: float = bounded(min=0, max=1e4, unit="kg/m")
    tip_mass_kg: float = bounded(min=0, max=1e4, unit="kg")  # basket, rotator and leveller, without payload
    root_stiffness_Nm_rad: float | None = bounded(gt=0, max=1e13, default=None, unit="N m/rad")  # None: eq. 10 only


Rows = (
    tuple[float, ...] | tuple[tuple[float, ...], ...] | tuple[tuple[tuple[float, ...], ...], ...]
)  # per l3; rows of them; blocks of rows


@dataclass(frozen=True)
class ShaperTable:
    """Calibration f_omega(l3, elevation, m_payload), f_zeta(...) of eq. 14, interpolated
    linearly along each axis it has (trilinear with all three; clamped at the table's edges).

    ``omega_rad_s`` and ``zeta`` nest outer to inner as payload, elevation, l3, each level only
    where the table has that axis: without ``payload_kg`` and ``elevation_deg`` (the paper's
    eq. 14) one value per ``l3_m``; with ``payload_kg: [p0, ...]`` (increasing, kg) one row per
    payload; with ``elevation_deg: [e0, ...]`` (increasing, deg, elevation = theta2 + 90 deg)
    one row per elevation; with both, one block of rows (one per elevation) per payload. A
    missing axis means the mode is taken as independent of it.
    """

    l3_m: tuple[float, ...] = bounded(increasing=True, gt=0, max=200, unit="m")
    omega_rad_s: Rows = bounded(gt=0, max=1000, unit="rad/s")
    zeta: Rows = bounded(min=0, lt=1)
    payload_kg: tuple[float, ...] | None = bounded(increasing=True, min=0, max=1e4, default=None, unit="kg")
    elevation_deg: tuple[float, ...] | None = bounded(increasing=True, min=-90, max=90, default=None, unit="deg")

    def _check(self) -> None:
        n = len(self.l3_m)
        if n < 2:
            raise CheckError("l3_m", f"expected at least 2 points, got {n}")
        for key in ("payload_kg", "elevation_deg"):
            axis = getattr(self, key)
            if axis is not None and len(axis) < 1:
                raise CheckError(key, "expected at least 1 value")
        levels = [(k, getattr(self, k)) for k in ("payload_kg", "elevation_deg") if getattr(self, k) is not None]
        shape = " of ".join(
            [
                f"{len(a)} {'blocks' if i == 0 and len(levels) == 2 else 'rows'} (one per {k})"
                for i, (k, a) in enumerate(levels)
            ]
            + [f"{n} numbers (one per l3_m)"]
        )
        for key, ok, want in (
            ("omega_rad_s", lambda v: v > 0.0, "> 0"),
            ("zeta", lambda v: 0.0 <= v < 1.0, "in [0, 1)"),
        ):
            _check_nested(
                key,
                getattr(self, key),
                [len(a) for _, a in levels] + [n],
                ok,
                want,
                shape,
                " and ".join(k for k, _ in levels),
            )

    @property
    def payload_axis(self) -> tuple[float, ...]:
        """The payloads of the rows, kg; (0.0,) for a table without a payload axis (one row,
        used at every load)."""
        return self.payload_kg if self.payload_kg is not None else (0.0,)

    @property
    def elevation_axis_deg(self) -> tuple[float, ...]:
        """The elevations of the rows, deg; (0.0,) for a table without an elevation axis (used
        at every elevation)."""
        return self.elevation_deg if self.elevation_deg is not None else (0.0,)

    def grid(self, key: str) -> tuple[tuple[tuple[float, ...], ...], ...]:
        """``omega_rad_s`` or ``zeta`` as [payload][elevation][l3] (missing axes of length 1)."""
        v: tuple[Any, ...] = getattr(self, key)  # nested as the axes present
        if self.elevation_deg is None:
            return tuple((r,) for r in v) if self.payload_kg is not None else ((v,),)
        if self.payload_kg is None:
            return (v,)
        return v

    def _horizontal(self, key: str) -> tuple[tuple[float, ...], ...]:
        e = self.elevation_axis_deg
        k = min(range(len(e)), key=lambda i: abs(e[i]))
        return tuple(block[k] for block in self.grid(key))

    @property
    def omega_rows(self) -> tuple[tuple[float, ...], ...]:
        """omega_rad_s as rows, one per :attr:`payload_axis` entry (with an elevation axis: the
        slice nearest the horizontal)."""
        return self._horizontal("omega_rad_s")

    @property
    def zeta_rows(self) -> tuple[tuple[float, ...], ...]:
        return self._horizontal("zeta")


def _check_nested(
    key: str,
    v: tuple[Any, ...],
    sizes: list[int],
    ok: Callable[[float], bool],
    want: str,
    shape: str,
    axes: str,
    where: str = "",
) -> None:
    """``v`` nested as ``sizes`` (outer first), every number passing ``ok``."""
    name = key + where
    if len(sizes) == 1:
        if any(isinstance(x, tuple) for x in v):
            raise CheckError(
                name,
                f"expected {sizes[0]} numbers (one per l3_m), got a list of rows "
                "(a table of rows, one per payload, needs payload_kg: [...]; "
                "one per elevation, elevation_deg: [...])",
            )
        if len(v) != sizes[0]:
            raise CheckError(name, f"expected {sizes[0]} items (one per l3_m), got {len(v)} (table of {shape})")
        for j, x in enumerate(v):
            if not ok(x):
                raise CheckError(name, f"value {x} (item {j}) out of range: expected {want}")
        return
    if not all(isinstance(x, tuple) for x in v):
        raise CheckError(name, f"with {axes}, expected {shape}, got a list of numbers")
    if len(v) != sizes[0]:
        raise CheckError(name, f"expected {shape}, got {len(v)} {'blocks' if len(sizes) == 3 else 'rows'}")
    for i, x in enumerate(v):
        _check_nested(key, x, sizes[1:], ok, want, shape, axes, f"{where}[{i}]")


@dataclass(frozen=True)
class ShaperCalibration:
    """Eq. 14 tables per shaped axis (each with or without a payload axis)."""

    lift: ShaperTable  # lift-plane mode, shapes the lift flow
    slew: ShaperTable  # lateral (slew-plane) mode, shapes the slew flow


@dataclass(frozen=True)
class FixedShaper:
    """The paper's conventional ZV: constant design frequency and damping."""

    omega_rad_s: float = bounded(gt=0, max=1000, unit="rad/s")
    zeta: float = bounded(min=0, lt=1)


@dataclass(frozen=True)
class Plausibility:
    """The ECU's sensor plausibility checks (awp_console/control/plausibility.py).

    Each actuator reading is checked against its actuator's top speed (valve max flow over the
    smallest area, or over displacement * gear), against the motion the valves' measured flow
    (or the demand) says, and each valve's measured flow against the demand through the valve's
    response. Tolerances of motion are given as travel at top speed (seconds), so one value
    serves metres and radians.
    """

    speed_margin: float = bounded(min=1.0, max=5.0, default=1.5)  # x top speed before a jump is a fault
    noise_sigmas: float = bounded(min=3.0, max=30.0, default=8.0)  # sensor noise allowance of a jump
    motion_window_s: float = bounded(gt=0.0, max=5.0, default=0.5, unit="s")  # motion vs flow window
    motion_tol_s: float = bounded(gt=0.0, max=2.0, default=0.1, unit="s")  # its tolerance, travel at top speed
    valve_lag_s: float = bounded(min=0.0, max=1.0, default=0.05, unit="s")  # valve response (data sheet)
    flow_tol_frac: float = bounded(gt=0.0, max=1.0, default=0.2)  # flow mismatch, share of max flow
    flow_window_s: float = bounded(gt=0.0, max=5.0, default=0.3, unit="s")  # mismatch held this long


@dataclass(frozen=True)
class Safety:
    deadman_timeout_s: float = bounded(gt=0, max=5)  # an operator command older than this is neutral
    stop_ramp_s: float = bounded(gt=0, max=5)  # flow ramp to zero on release/timeout
    stale_cycles: int = bounded(min=1, max=100)  # a message older than this many cycles is stale
    # load-sensing: alarm (motion stopped) when the basket load cell reads above this share of
    # the rated load for `overload_hold_s` (EN 280 asks for detection before 120 %)
    overload_factor: float = bounded(min=1.0, max=1.2, default=1.1)
    overload_hold_s: float = bounded(min=0.0, max=5.0, default=0.3)
    # chassis tilt sensor: alarm (motion stopped) beyond this inclination from level
    tilt_limit_deg: float = bounded(gt=0.0, max=30.0, default=5.0, unit="deg")
    # the paced loop: a tick starting later than this stops motion (re-armed by a neutral command)
    loop_overrun_s: float = bounded(gt=0.0, max=1.0, default=0.1, unit="s")
    plausibility: Plausibility = dataclasses.field(default_factory=Plausibility)


@dataclass(frozen=True)
class PayloadEstimateParams:
    """The boom's weight as the pressure-based payload estimate needs it (control/payload_estimate.py):
    its mass moment about the lift pivot along the boom, M0 + M1 l3 (kg m), and the empty
    basket's mass; from the section masses on the data sheet, or a tare with an empty basket."""

    boom_moment_kg_m: float = bounded(min=0, max=1e7, unit="kg m")  # M0
    boom_moment_per_l3_kg: float = bounded(min=0, max=1e6, unit="kg")  # M1
    basket_mass_kg: float = bounded(min=0, max=1e4, unit="kg")
    filter_s: float = bounded(gt=0, max=30, default=1.0)  # time constant of the estimate's low-pass


@dataclass(frozen=True)
class ControllerParams:
    rate_hz: float = bounded(min=10, max=2000, unit="Hz")
    axis: AxisSet
    deflection: DeflectionEstimate
    payload_kg: float = bounded(min=0, max=1e4, unit="kg")  # assumed load in the basket
    shaper: ShaperCalibration
    fixed_zv: FixedShaper
    safety: Safety
    shaper_calibration_file: str | None = None  # YAML written by `experiment calibrate`
    open_loop_deadband: float = bounded(min=0, lt=0.5, default=0.05)  # stick fraction
    # SDC payload from the basket load cell (low-passed) when the frame has a fresh reading;
    # `payload_kg` is then only the fallback
    payload_from_load_cell: bool = True
    load_filter_s: float = bounded(gt=0, max=30, default=1.0)  # time constant of that low-pass
    payload_estimate: PayloadEstimateParams | None = None  # None: no pressure-based estimate


@dataclass(frozen=True)
class AwpMachine:
    kind: Literal["awp"]
    name: str
    description: str
    geometry: Geometry
    hardware: Hardware
    limits: Limits
    sensors: Sensors
    plant: PlantParams
    controller: ControllerParams
    rated_payload_kg: float = bounded(gt=0, max=1e4, unit="kg")
    can: CanSection = dataclasses.field(default_factory=CanSection)  # the CAN mapping file it names
    source: str = ""  # path of the file it came from (set by the loader)

    def _check(self) -> None:
        """Cross-section rules: what the twin and the controller assume of each other."""
        j, g = self.limits.joints, self.geometry
        sp = self.plant.start_pose
        for key, value, lim in (
            ("theta1_deg", sp.theta1_deg, j.theta1_deg),
            ("theta2_deg", sp.theta2_deg, j.theta2_deg),
            ("l3_m", sp.l3_m, j.l3_m),
            ("theta5_deg", sp.theta5_deg, j.theta5_deg),
        ):
            if not lim.contains(value, 1e-9):
                raise CheckError(
                    f"plant.start_pose.{key}", f"value {value} outside limits.joints.{key} [{lim.min}, {lim.max}]"
                )
        l3_full = g.l3_retracted_m + g.tele_ratio * self.hardware.tele_cylinder.stroke_m
        if j.l3_m.min < g.l3_retracted_m - 1e-9 or j.l3_m.max > l3_full + 1e-9:
            raise CheckError(
                "limits.joints.l3_m",
                f"[{j.l3_m.min}, {j.l3_m.max}] m outside the boom's travel "
                f"[{g.l3_retracted_m}, {l3_full:g}] m (geometry.l3_retracted_m "
                "+ tele_ratio * tele_cylinder.stroke_m)",
            )
        boom = self.plant.boom
        n = len(boom.sections)
        if n > 1:  # the twin spreads the extension evenly over the joints between sections
            pitch = (j.l3_m.max - boom.sections[-1].length_m) / (n - 1)
            for i, sec in enumerate(boom.sections[:-1]):
                if sec.length_m - pitch < boom.min_overlap_m - 1e-9:
                    raise CheckError(
                        f"plant.boom.sections[{i + 1}]",
                        f"overlap {sec.length_m - pitch:.3f} m at full extension "
                        f"(l3 = {j.l3_m.max} m) is below min_overlap_m {boom.min_overlap_m} m: "
                        "sections too short for limits.joints.l3_m",
                    )
        step = self.plant.step_s
        rates = [
            (f"sensors.{name}.rate_hz", getattr(self.sensors, name).rate_hz)
            for name in ("lift_laser", "tele_laser", "slew_encoder", "yaw_encoder", "tip_accelerometer", "valve_status")
        ]
        rates += [
            ("plant.load_cell.rate_hz", self.plant.load_cell.rate_hz),
            ("controller.rate_hz", self.controller.rate_hz),
        ]
        for key, rate in rates:
            k = round(1.0 / (rate * step))
            if k < 1 or abs(k * rate * step - 1.0) > 1e-6:
                raise CheckError(
                    key,
                    f"rate {rate:g} Hz is not a whole fraction of the plant rate {1.0 / step:g} Hz (1 / plant.step_s)",
                )

    def _resolve(self, path: Path) -> AwpMachine:
        """Apply ``controller.shaper_calibration_file`` (relative to the machine file): its
        ``shaper:`` section (written by ``awp-console experiment calibrate``) replaces the
        inline table. The CAN mapping the ``can:`` section names is loaded and checked here, so a
        bad one fails at load time."""
        from awp_console.config.can_map import can_map_of

        can_map_of(dataclasses.replace(self, source=str(path)))
        cal = self.controller.shaper_calibration_file
        if cal is None:
            return self
        from awp_console.config import read_yaml
        from awp_console.config.schema import build

        cal_path = (path.parent / cal) if not Path(cal).is_absolute() else Path(cal)
        raw = read_yaml(cal_path)
        if not isinstance(raw, dict) or "shaper" not in raw:
            from awp_console.errors import ConfigError

            raise ConfigError(str(cal_path), "shaper", "missing key: expected a mapping with lift and slew tables")
        table = build(ShaperCalibration, raw["shaper"], file=str(cal_path), path="shaper")
        controller = dataclasses.replace(self.controller, shaper=table)
        return dataclasses.replace(self, controller=controller)


def stale_horizons_s(machine: AwpMachine) -> dict[str, float]:
    """Age (s) beyond which each actuator-space reading is stale: ``stale_cycles`` cycles of its
    sensor's rate plus its latency (docs/design.md section 5)."""
    n = machine.controller.safety.stale_cycles
    s = machine.sensors
    return {
        "theta1_rad": n / s.slew_encoder.rate_hz + s.slew_encoder.latency_s,
        "l_ab_m": n / s.lift_laser.rate_hz + s.lift_laser.latency_s,
        "tele_stroke_m": n / s.tele_laser.rate_hz + s.tele_laser.latency_s,
        "theta5_rad": n / s.yaw_encoder.rate_hz + s.yaw_encoder.latency_s,
    }
