"""Console scenarios as pure logic with explicit time: free operation, edge following, vibration test.

- ``EdgeFollow``: the laser dot from the basket must follow the building's edge path
  (assets/scenes/building.yaml); the clock starts when the dot reaches the first point and stops
  at the last; the score is the maximum and RMS dot-to-edge error, the time, and the residual
  vibration (RMS tip acceleration over ``residual_window_s`` after the end).
- ``VibrationTest``: a scripted full-lift-flow move of ``move_s`` then a stop; the residual
  vibration after the stop is recorded per shaper so the operator can compare them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from awp_console.config import read_yaml
from awp_console.errors import ConfigError
from awp_console.resources import ASSETS_DIR

if TYPE_CHECKING:
    from awp_console.control.kinematics import Joints


def distance_to_polyline(p: np.ndarray, pts: np.ndarray) -> float:
    """Shortest distance from ``p`` to the polyline through ``pts`` (m, 3)."""
    a, b = pts[:-1], pts[1:]
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
    q = a + t[:, None] * ab
    return float(np.min(np.linalg.norm(p - q, axis=1)))


SCENARIOS = ("free", "edge", "vibration")
SCENES_DIR = ASSETS_DIR / "scenes"


@dataclass(frozen=True)
class Building:
    x_min: float
    x_max: float
    y_min: float
    y_max: float
    height_m: float
    edge_path: np.ndarray  # (m, 3) in O0
    arrive_tolerance_m: float
    residual_window_s: float

    @property
    def face_point(self) -> np.ndarray:
        return np.array([self.x_min, 0.0, 0.0])

    @property
    def face_normal(self) -> np.ndarray:
        return np.array([-1.0, 0.0, 0.0])


def load_building(path: str | Path = SCENES_DIR / "building.yaml") -> Building:
    path = Path(path)
    d = read_yaml(path)
    try:
        box = d["box"]
        pts = np.array(d["edge_path"], dtype=float)
        b = Building(
            float(box["x_min"]),
            float(box["x_max"]),
            float(box["y_min"]),
            float(box["y_max"]),
            float(box["height_m"]),
            pts,
            float(d["arrive_tolerance_m"]),
            float(d["residual_window_s"]),
        )
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(str(path), "", f"building scene: missing or bad entry ({e})") from None
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise ConfigError(str(path), "edge_path", f"expected at least 2 points [x, y, z], got shape {pts.shape}")
    if not (b.x_max > b.x_min and b.y_max > b.y_min and b.height_m > 0):
        raise ConfigError(str(path), "box", "expected x_max > x_min, y_max > y_min, height_m > 0")
    return b


def building_face(building: Building) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The building face (a point, the normal) as floats, for :func:`laser_ray` every tick."""
    return (tuple(map(float, building.face_point)), tuple(map(float, building.face_normal)))


def laser_ray(
    building: Building, face: tuple[tuple[float, ...], tuple[float, ...]], base_height_m: float, j: Joints, tip
) -> tuple[np.ndarray, np.ndarray] | None:
    """(origin, hit) of the basket's laser on the building face, or None. Every tick, so in
    floats (``console.geometry.laser_hit`` on arrays costs several times as much). ``face`` is
    :func:`building_face` of ``building``; ``tip`` the tip (O0, m) or None."""
    if tip is None:
        return None
    b = building
    phi = j.theta1 + j.theta5
    dx, dy = math.cos(phi), math.sin(phi)
    tx, ty, tz = (float(v) for v in tip[:3])
    ox, oy, oz = tx + 0.9 * dx, ty + 0.9 * dy, tz - 0.3
    (px, py, pz), (nx, ny, nz) = face
    denom = dx * nx + dy * ny
    if abs(denom) < 1e-9:
        return None
    t = ((px - ox) * nx + (py - oy) * ny + (pz - oz) * nz) / denom
    if t <= 0:
        return None
    hx, hy, hz = ox + t * dx, oy + t * dy, oz
    base = base_height_m
    if not (b.y_min <= hy <= b.y_max) or not (-base <= hz <= b.height_m - base):
        return None
    return np.array([ox, oy, oz]), np.array([hx, hy, hz])


@dataclass
class EdgeScore:
    max_error_m: float
    rms_error_m: float
    time_s: float
    residual_rms_mps2: float


@dataclass
class EdgeFollow:
    building: Building
    state: str = "to start"  # "to start" -> "running" -> "settling" -> "done"
    t_start: float = math.nan
    t_end: float = math.nan
    errors: list[float] = field(default_factory=list)
    residual: list[float] = field(default_factory=list)
    score: EdgeScore | None = None

    def update(self, t_s: float, dot: np.ndarray | None, accel_mag: float) -> float | None:
        """Feed one tick; returns the dot-to-edge error (m) or None without a dot."""
        b = self.building
        err = None if dot is None else distance_to_polyline(dot, b.edge_path)
        if self.state == "to start":
            if dot is not None and np.linalg.norm(dot - b.edge_path[0]) <= b.arrive_tolerance_m:
                self.state, self.t_start = "running", t_s
        elif self.state == "running":
            if err is not None:
                self.errors.append(err)
            if dot is not None and np.linalg.norm(dot - b.edge_path[-1]) <= b.arrive_tolerance_m:
                self.state, self.t_end = "settling", t_s
        elif self.state == "settling":
            self.residual.append(accel_mag)
            if t_s - self.t_end >= b.residual_window_s:
                e = np.array(self.errors) if self.errors else np.zeros(1)
                r = np.array(self.residual)
                self.score = EdgeScore(
                    float(e.max()),
                    float(np.sqrt(np.mean(e**2))),
                    float(self.t_end - self.t_start),
                    float(np.sqrt(np.mean(r**2))),
                )
                self.state = "done"
        return err

    def describe(self) -> str:
        if self.score is not None:
            s = self.score
            return (
                f"**edge score**: max {s.max_error_m:.3f} m, RMS {s.rms_error_m:.3f} m, "
                f"time {s.time_s:.1f} s, residual vibration {s.residual_rms_mps2:.3f} m/s^2 RMS"
            )
        return {
            "to start": "drive the laser dot to the green start point (closed-loop mode)",
            "running": f"follow the edge to the red end point ({len(self.errors)} samples)",
            "settling": "at the end: hold still, measuring residual vibration",
        }[self.state]


@dataclass
class VibrationTest:
    """Scripted lift move then stop; residual vibration of |a| after the stop."""

    shaper: str
    move_s: float = 2.0
    settle_s: float = 6.0
    t0: float = math.nan
    samples: list[float] = field(default_factory=list)
    result: dict[str, float] | None = None

    def sticks(self, t_s: float) -> tuple[float, float, float, float]:
        if math.isnan(self.t0):
            self.t0 = t_s
        return (0.0, 1.0, 0.0, 0.0) if t_s - self.t0 < self.move_s else (0.0, 0.0, 0.0, 0.0)

    def update(self, t_s: float, accel_mag: float) -> bool:
        """Feed one tick after :meth:`sticks`; True once finished."""
        dt = t_s - self.t0
        if dt >= self.move_s + 0.5:  # after the stop (the shaper's delay is < 0.5 s here)
            self.samples.append(accel_mag)
        if dt >= self.move_s + self.settle_s and self.result is None:
            r = np.array(self.samples) if self.samples else np.zeros(1)
            self.result = {"peak_mps2": float(np.max(np.abs(r))), "rms_mps2": float(np.sqrt(np.mean(r**2)))}
        return self.result is not None


def results_table(results: list[tuple[str, dict[str, float]]]) -> str:
    if not results:
        return "run the test with different shapers to compare them"
    rows = "\n".join(f"| {k} | {r['peak_mps2']:.3f} | {r['rms_mps2']:.3f} |" for k, r in results[-6:])
    return "| shaper | residual peak m/s^2 | RMS m/s^2 |\n|---|---|---|\n" + rows
