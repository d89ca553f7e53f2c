"""Training exercises: YAML in ``assets/exercises`` -> typed, frozen dataclasses.

One file per exercise (``kind: exercise``), modelled on the practical part of MEWP operator
training (ISO 18878, ANSI/SAIA A92.24). Each names a ``task`` (what the attempt measures, see
:data:`TASK_METRICS`), guidance text, a time limit, a start pose the twin is reset to, and
objective pass/fail criteria: a metric of that task, a comparison, a threshold and its unit.
``load_exercise("targets")`` or ``load_exercise("path/to/file.yaml")``; a bad file is one
:class:`~awp_console.errors.ConfigError` naming the file and the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from awp_console.config import read_yaml
from awp_console.config.schema import CheckError, bounded, build, dataclass
from awp_console.config.shaper_kinds import SHAPER_KINDS
from awp_console.errors import ConfigError
from awp_console.resources import asset_path

EXERCISES_DIR = asset_path("exercises")

#: every task's metrics and their units (the criteria may only name these)
TASK_METRICS: dict[str, dict[str, str]] = {
    "familiarisation": {"directions_done": "count", "estop_tested": "count", "time_s": "s"},
    "targets": {"targets_reached": "count", "max_target_error_m": "m", "time_s": "s"},
    "edge": {"max_error_m": "m", "rms_error_m": "m", "time_s": "s", "residual_rms_mps2": "m/s^2"},
    "precision_stop": {"min_clearance_m": "m", "final_gap_m": "m", "overshoot_m": "m", "time_s": "s"},
    "smooth": {"lift_travel_deg": "deg", "residual_rms_mps2": "m/s^2", "residual_peak_mps2": "m/s^2", "time_s": "s"},
    "overload": {"alarm_seen": "count", "reaction_s": "s", "retries_during_alarm": "count", "lowered_m": "m"},
    "fault": {"stop_seen": "count", "estop_reaction_s": "s", "lowered_m": "m", "max_descent_mps": "m/s"},
    "cartesian": {"reach_gained_m": "m", "height_deviation_m": "m", "heading_drift_deg": "deg", "time_s": "s"},
}

#: the faults an exercise may inject (awp_console/sim/faults.py has their parameters)
FAULT_NAMES = (
    "lift_laser_failure",
    "lift_laser_drift",
    "valve_stuck",
    "valve_leak",
    "load_cell_failure",
    "overload",
    "wind_gust",
    "chassis_tilt",
    "can_loss",
)


@dataclass(frozen=True)
class Criterion:
    """Pass when ``metric`` ``op`` ``threshold`` (in ``unit``, which must be the metric's)."""

    metric: str
    op: Literal["<=", ">=", "<", ">"]
    threshold: float
    unit: str
    label: str = ""  # what the trainee reads ("every target within 0.15 m")

    def passes(self, value: float) -> bool:
        """True when ``value`` meets the criterion (NaN never does)."""
        if value != value:
            return False
        op = self.op
        return (
            value <= self.threshold
            if op == "<="
            else value >= self.threshold
            if op == ">="
            else value < self.threshold
            if op == "<"
            else value > self.threshold
        )


@dataclass(frozen=True)
class StartPose:
    """The pose the twin is reset to (joint values as in the machine file's plant.start_pose)."""

    theta1_deg: float = bounded(min=-350, max=350, unit="deg")
    theta2_deg: float = bounded(min=-180, max=0, unit="deg")
    l3_m: float = bounded(gt=0, max=100, unit="m")
    theta5_deg: float = bounded(min=-180, max=180, unit="deg")
    payload_kg: float | None = bounded(min=0, max=1e4, default=None, unit="kg")  # None: rated


@dataclass(frozen=True)
class Point:
    """A point in frame O0, m."""

    x_m: float = bounded(min=-100, max=100, unit="m")
    y_m: float = bounded(min=-100, max=100, unit="m")
    z_m: float = bounded(min=-100, max=100, unit="m")


@dataclass(frozen=True)
class Box:
    """An axis-aligned obstacle in frame O0, m."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    z_min: float
    z_max: float

    def _check(self) -> None:
        for a in ("x", "y", "z"):
            if not getattr(self, f"{a}_max") > getattr(self, f"{a}_min"):
                raise CheckError(f"{a}_max", f"expected {a}_max > {a}_min")


@dataclass(frozen=True)
class FaultEvent:
    """A fault the exercise injects ``at_s`` after the start, cleared ``clear_after_s`` later
    (None: held to the end)."""

    fault: str
    at_s: float = bounded(min=0, max=3600, unit="s")
    clear_after_s: float | None = bounded(gt=0, max=3600, default=None, unit="s")
    params: dict[str, float] = bounded(default={})

    def _check(self) -> None:
        if self.fault not in FAULT_NAMES:
            raise CheckError("fault", f"unknown fault {self.fault!r}: expected one of {', '.join(FAULT_NAMES)}")


@dataclass(frozen=True)
class Exercise:
    kind: Literal["exercise"]
    id: str
    title: str
    task: Literal["familiarisation", "targets", "edge", "precision_stop", "smooth", "overload", "fault", "cartesian"]
    guidance: str
    reference: str  # the clause of the training standard it follows
    time_limit_s: float = bounded(gt=0, max=3600, unit="s")
    start: StartPose
    criteria: tuple[Criterion, ...]
    mode: Literal["open_loop", "cartesian"] = "open_loop"
    shaper: str = "tvzv"
    targets: tuple[Point, ...] = ()
    tolerance_m: float = bounded(gt=0, max=10, default=0.15, unit="m")  # targets: arrival radius
    hold_s: float = bounded(min=0, max=60, default=1.0, unit="s")  # targets: held this long inside it
    obstacle: Box | None = None
    basket_half_m: float = bounded(min=0, max=5, default=0.6, unit="m")  # basket extent around the tip
    min_travel: float = bounded(gt=0, max=10, default=0.05)  # familiarisation: per direction, rad or m
    faults: tuple[FaultEvent, ...] = ()
    source: str = ""

    def _check(self) -> None:
        if self.shaper not in SHAPER_KINDS:
            raise CheckError("shaper", f"unknown shaper {self.shaper!r}: expected one of {', '.join(SHAPER_KINDS)}")
        metrics = TASK_METRICS[self.task]
        if not self.criteria:
            raise CheckError("criteria", "expected at least one criterion")
        for i, c in enumerate(self.criteria):
            if c.metric not in metrics:
                raise CheckError(
                    f"criteria[{i}].metric",
                    f"unknown metric {c.metric!r} for task {self.task!r}: expected one of {', '.join(metrics)}",
                )
            if c.unit != metrics[c.metric]:
                raise CheckError(
                    f"criteria[{i}].unit", f"unit {c.unit!r} is wrong: {c.metric} is in {metrics[c.metric]}"
                )
        if self.task == "targets" and len(self.targets) < 1:
            raise CheckError("targets", "task 'targets' needs at least one target point")
        if self.task == "precision_stop" and self.obstacle is None:
            raise CheckError("obstacle", "task 'precision_stop' needs an obstacle box")
        if self.task in ("overload", "fault") and not self.faults:
            raise CheckError("faults", f"task {self.task!r} needs a fault to inject")
        for i, f in enumerate(self.faults):
            if f.at_s >= self.time_limit_s:
                raise CheckError(f"faults[{i}].at_s", f"{f.at_s} s is not before time_limit_s {self.time_limit_s} s")

    def criteria_json(self) -> list[dict[str, object]]:
        return [
            {"metric": c.metric, "op": c.op, "threshold": c.threshold, "unit": c.unit, "label": c.label}
            for c in self.criteria
        ]


def exercise_ids() -> list[str]:
    """The shipped exercises' ids (file stems), in file order."""
    return sorted(p.stem for p in EXERCISES_DIR.glob("*.yaml"))


def exercise_path(id_or_path: str | Path) -> Path:
    p = Path(id_or_path)
    if p.suffix in (".yaml", ".yml") or len(p.parts) != 1:
        return p
    shipped = EXERCISES_DIR / f"{id_or_path}.yaml"
    if not shipped.is_file():
        raise ConfigError(
            str(id_or_path), "", f"no such exercise: expected a YAML path or one of {', '.join(exercise_ids())}"
        )
    return shipped


def load_exercise(id_or_path: str | Path) -> Exercise:
    """Load and validate one exercise by id (``targets``) or by path."""
    path = exercise_path(id_or_path)
    raw = read_yaml(path)
    file = str(path)
    if not isinstance(raw, dict):
        raise ConfigError(file, "", "expected a mapping at the top level")
    raw = dict(raw)
    raw.setdefault("source", file)
    ex = build(Exercise, raw, file=file)
    if path.parent == EXERCISES_DIR and ex.id != path.stem:
        raise ConfigError(file, "id", f"id {ex.id!r} must match the file name {path.stem!r}")
    return ex


def load_exercises() -> list[Exercise]:
    """Every shipped exercise."""
    return [load_exercise(i) for i in exercise_ids()]
