"""Closed-loop Cartesian tracking with and without static deflection compensation (paper IV).

The basket follows the edges of the cuboid building of ``assets/scenes/building.yaml`` (up the
left corner, along the roof edge, down the right corner), then a last leg along the same face out
to the envelope at full extension (l3 = l3_max - 5 cm on the reach limit, from the machine's
limits). Each leg is a trapezoidal speed profile (``--speed-mps``, ``--accel-mps2``) that stops
at the corner, the way an operator follows an edge. The desired pose X_d(t) and its rate go to the
controller as a scripted Cartesian target; the controller uses only its sensors and its own
estimates (``controller.deflection``, ``controller.payload_kg``), with the shaper ``--shaper``.

Metrics, from the twin's true tip (with deflection and vibration) against X_d(t) at the same tick:
maximum and RMS distance over the whole path after a settling hold at the first corner, and the
largest true l3 reached.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from awp_console.errors import InputError
from awp_console.experiments.report import Column, Figure, Report, add_output_arguments, finish, positive
from awp_console.resources import asset_path

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

Point3 = tuple[float, float, float]  # m, frame O0

SCENE = asset_path("scenes", "building.yaml")
HOLD_START_S = 3.0  # at the first corner before the clock starts (the boom settles)
HOLD_END_S = 2.0
FULL_EXTENSION_MARGIN_M = 0.05
ACTUATOR_SHARE = 0.8  # a leg asks at most this share of any actuator's top speed  # the last leg ends this far inside l3_max and reach_max


@dataclass(frozen=True)
class Path3:
    """A polyline path in frame O0 followed with a trapezoidal speed profile per leg."""

    points: tuple[tuple[float, float, float], ...]
    speed_mps: float
    accel_mps2: float
    leg_speeds: tuple[float, ...] | None = None  # per leg (actuator speed caps); None: speed_mps

    def legs(self):
        """(start, unit direction, length, duration, accel time, cruise speed) per leg."""
        out = []
        a = self.accel_mps2
        for k, (p, q) in enumerate(zip(self.points, self.points[1:])):
            v = self.speed_mps if self.leg_speeds is None else self.leg_speeds[k]
            d = [qi - pi for pi, qi in zip(p, q)]
            L = math.sqrt(sum(x * x for x in d))
            if L < 1e-9:
                continue
            u = tuple(x / L for x in d)
            vp = min(v, math.sqrt(a * L))  # triangular profile on a short leg
            t_acc = vp / a
            t_total = 2 * t_acc + (L - vp * t_acc) / vp
            out.append((p, u, L, t_total, t_acc, vp))
        return out

    @property
    def duration_s(self) -> float:
        return sum(leg[3] for leg in self.legs())

    def at(self, t: float) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(position, velocity) at time t from the start of the path (held at the ends)."""
        a = self.accel_mps2
        for p, u, L, T, ta, vp in self.legs():
            if t <= T:
                if t < ta:
                    s, v = 0.5 * a * t * t, a * t
                elif t > T - ta:
                    r = T - t
                    s, v = L - 0.5 * a * r * r, a * r
                else:
                    s, v = 0.5 * a * ta * ta + vp * (t - ta), vp
                return tuple(pi + s * ui for pi, ui in zip(p, u)), tuple(v * ui for ui in u)
            t -= T
        return self.points[-1], (0.0, 0.0, 0.0)


def load_scene(path: Path = SCENE) -> dict:
    from awp_console.config import read_yaml

    raw = read_yaml(path)
    if not isinstance(raw, dict) or "edge_path" not in raw or "box" not in raw:
        raise InputError(f"{path}: expected a scene with 'box' and 'edge_path'")
    return raw


def full_extension_point(machine: AwpMachine, face_x: float, side_y: float) -> tuple[float, float, float]:
    """On the face plane x = face_x, toward ``side_y``'s side: reach = reach_max - margin and
    l3 = l3_max - margin (so the boom is fully extended inside the envelope)."""
    lim, m = machine.limits, FULL_EXTENSION_MARGIN_M
    reach = lim.cartesian.reach_max_m - m
    if reach <= abs(face_x):
        raise InputError(f"building face x = {face_x:g} m is beyond the reach limit {reach:g} m")
    y = math.copysign(math.sqrt(reach * reach - face_x * face_x), side_y)
    r = reach - machine.geometry.L_O0O1_m
    l3 = lim.joints.l3_m.max - m
    if l3 <= r:
        raise InputError("full extension does not reach the reach limit above the pivot")
    return (face_x, y, math.sqrt(l3 * l3 - r * r))


def _point3(p: Sequence[float], i: int) -> Point3:
    if len(p) != 3:
        raise InputError(f"scene edge_path[{i}]: expected [x, y, z] in m, got {list(p)!r}")
    x, y, z = (float(v) for v in p)
    return x, y, z


def build_path(machine: AwpMachine, scene: dict, speed_mps: float, accel_mps2: float) -> Path3:
    pts = [_point3(p, i) for i, p in enumerate(scene["edge_path"])]
    last = pts[-1]
    pts.append(full_extension_point(machine, last[0], last[1] if last[1] != 0 else -1.0))
    return Path3(tuple(pts), speed_mps, accel_mps2, leg_speeds(machine, pts, speed_mps))


def leg_speeds(
    machine: AwpMachine, pts: Sequence[Point3], speed_mps: float, share: float = ACTUATOR_SHARE
) -> tuple[float, ...]:
    """Per leg: ``speed_mps``, or less where an actuator would need more than ``share`` of its
    top speed (valve max flow over the smaller-speed area) anywhere along the leg."""
    from awp_console.control.kinematics import Kinematics, Pose

    kin = Kinematics(machine)
    hw, r = machine.hardware, machine.geometry.tele_ratio
    v = hw.valves
    top = (
        v.slew.max_flow_m3s / hw.slew_drive.flow_per_rad_m3,
        v.lift.max_flow_m3s / hw.lift_cylinder.area_piston_m2,
        r * v.tele.max_flow_m3s / hw.tele_cylinder.area_piston_m2,
    )
    out = []
    for p, q in zip(pts, pts[1:]):
        d = [qi - pi for pi, qi in zip(p, q)]
        L = math.sqrt(sum(x * x for x in d)) or 1.0
        u = Pose(d[0] / L, d[1] / L, d[2] / L, 0.0)
        need = 0.0
        for i in range(21):
            f = i / 20
            j = kin.ik(Pose(p[0] + f * d[0], p[1] + f * d[1], p[2] + f * d[2], 0.0))
            a = kin.actuator_rates(j, u)
            need = max(need, abs(a.theta1) / top[0], abs(a.l_ab) / top[1], abs(a.l3) / top[2])
        out.append(min(speed_mps, share / need) if need > 0 else speed_mps)
    return tuple(out)


@dataclass
class Track:
    t: list
    desired: list  # (x, y, z)
    true_tip: list
    estimated_tip: list
    l3: list
    clamped: int
    faults: tuple
    time_scale: float = 1.0  # the path's clock was slowed by this (control/path_timing.py)
    flag: str = ""  # "path time-scaled ...", or the controller's note on a target too fast


def run_case(
    machine: AwpMachine, path: Path3, sdc: bool, shaper: str, payload_kg: float | None = None, time_scaled: bool = True
) -> Track:
    """Follow ``path`` on a fresh twin. ``time_scaled``: slow the path's clock where it asks an
    actuator for more than it has (the path is kept, and flagged); False: as scripted (the
    controller flags each tick it cannot follow)."""
    from awp_console.control.controller import CartesianTarget, OperatorCommand
    from awp_console.control.kinematics import Kinematics, Pose
    from awp_console.control.path_timing import TopSpeeds, time_scale
    from awp_console.experiments.shaping import twin_loop

    kin = Kinematics(machine)

    def pose_rate(t: float) -> tuple[Pose, Pose]:
        p, v = path.at(t)
        return Pose(p[0], p[1], p[2], 0.0), Pose(v[0], v[1], v[2], 0.0)

    timed = time_scale(pose_rate, path.duration_s, kin, TopSpeeds.from_machine(machine))
    if not time_scaled:
        timed = dataclasses.replace(timed, scale=1.0, duration_s=path.duration_s)
    first = path.points[0]
    j0 = kin.ik(Pose(*first, 0.0))
    loop = twin_loop(machine, j0, machine.controller.payload_kg if payload_kg is None else payload_kg)
    ctrl = loop.controller
    ctrl.set_sdc(sdc)
    ctrl.set_shaper(shaper)
    tr = Track([], [], [], [], [], 0, (), timed.scale, timed.flag)
    dt = loop.dt_s
    hold = OperatorCommand(mode="cartesian", enable=True, target=CartesianTarget(Pose(*first, 0.0)))
    loop.run_for(HOLD_START_S, hold)
    t0 = loop.link.time_s
    n = int(round((timed.duration_s + HOLD_END_S) / dt))
    for _ in range(n):
        t = loop.link.time_s - t0
        pose, rate = timed.at(t)
        p = (pose.x, pose.y, pose.z)
        loop.set_command(OperatorCommand(mode="cartesian", enable=True, target=CartesianTarget(pose, rate, timed.flag)))
        s = loop.step()
        if s.status is None or s.truth is None:
            raise InputError(f"tracking: the control loop failed: {'; '.join(s.faults) or 'no status'}")
        if s.status.notes and not tr.flag:
            tr.flag = s.status.notes[0]
        tr.t.append(t)
        tr.desired.append(p)
        tr.true_tip.append(s.truth.tip)
        e = s.status.tip
        tr.estimated_tip.append((e.x, e.y, e.z))
        tr.l3.append(s.truth.joints.l3)
        tr.clamped += bool(s.status.clamped)
    tr.faults = tuple(loop.loop_faults)
    return tr


def errors(tr: Track):
    import numpy as np

    return np.linalg.norm(np.asarray(tr.true_tip) - np.asarray(tr.desired), axis=1)


def case_dict(sdc: bool, tr: Track) -> dict:
    import numpy as np

    e = errors(tr)
    i = int(np.argmax(tr.l3))
    return {
        "sdc": sdc,
        "max_error_m": float(e.max()),
        "rms_error_m": float(np.sqrt(np.mean(e * e))),
        "max_l3_m": float(max(tr.l3)),
        "error_at_max_l3_m": float(e[i]),
        "clamped_ticks": tr.clamped,
        "faults": list(tr.faults),
        "time_scale": tr.time_scale,
        "path_flag": tr.flag,
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--machine", default="awp24", help="machine name or YAML path (default awp24)")
    p.add_argument("--speed-mps", type=float, default=0.4, help="path speed, m/s (default 0.4)")
    p.add_argument(
        "--accel-mps2",
        type=float,
        default=0.1,
        help="path acceleration at the corners, m/s^2 (default 0.1: gentle for people in the basket; 0.2 gave 0.053 m max error, 0.1 gives 0.036 m)",
    )
    p.add_argument(
        "--shaper",
        default="tvzv",
        choices=("none", "zv", "tvzv", "zvd", "ei"),
        help="controller shaper during tracking (default tvzv)",
    )
    p.add_argument("--sdc", choices=("both", "on", "off"), default="both", help="cases to run (default both)")
    p.add_argument("--scene", default=str(SCENE), help="building scene YAML (default assets/scenes/building.yaml)")
    p.add_argument("--legs", type=int, default=None, help="follow only the first N legs (quick runs)")
    add_output_arguments(p)


def _one(job):
    machine, path, sdc, shaper = job
    return run_case(machine, path, sdc, shaper)


def run(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine
    from awp_console.experiments.pool import pool_map

    machine = load_machine(args.machine)
    lim = machine.limits.cartesian
    positive("--speed-mps", args.speed_mps)
    positive("--accel-mps2", args.accel_mps2)
    if args.speed_mps > min(lim.v_xy_max_mps, lim.v_z_max_mps):
        raise InputError(
            f"--speed-mps {args.speed_mps:g} above the Cartesian limit {min(lim.v_xy_max_mps, lim.v_z_max_mps):g} m/s"
        )
    path = build_path(machine, load_scene(Path(args.scene)), args.speed_mps, args.accel_mps2)
    speeds = path.leg_speeds or ()  # build_path always sets them
    if args.legs is not None:
        if args.legs < 1:
            raise InputError(f"--legs {args.legs} must be >= 1")
        path = Path3(path.points[: args.legs + 1], path.speed_mps, path.accel_mps2, speeds[: args.legs])
        speeds = speeds[: args.legs]
    sdcs = {"both": (False, True), "on": (True,), "off": (False,)}[args.sdc]
    tracks = pool_map(_one, [(machine, path, s, args.shaper) for s in sdcs], machine)
    cases = [case_dict(s, tr) for s, tr in zip(sdcs, tracks)]
    summary = {
        "shaper": args.shaper,
        "speed_mps": args.speed_mps,
        "leg_speeds_mps": list(speeds),
        "path_points": [list(p) for p in path.points],
    }
    on = [c for c in cases if c["sdc"]]
    off = [c for c in cases if not c["sdc"]]
    if off:
        summary["without_sdc_in_0p4_0p8"] = 0.4 <= off[0]["max_error_m"] <= 0.8
    if on:
        summary["with_sdc_below_0p1"] = on[0]["max_error_m"] < 0.1
        summary["with_sdc_below_0p05"] = on[0]["max_error_m"] < 0.05
    cols = [
        Column("sdc", "SDC"),
        Column("max_error_m", "max err m", ".4f"),
        Column("rms_error_m", "rms err m", ".4f"),
        Column("max_l3_m", "max l3 m", ".2f"),
        Column("error_at_max_l3_m", "err@max l3", ".4f"),
        Column("clamped_ticks", "clamped"),
    ]
    rep = Report(
        "tracking",
        "Cartesian tracking of the building's edges, with and without deflection compensation",
        cases,
        cols,
        summary=summary,
        figures=_figures(sdcs, tracks),
        notes=[
            f"Path: the building's edges then a leg to full extension, {args.speed_mps:g} m/s, "
            f"stopping at each corner; shaper {args.shaper}. Error = |true tip - X_d(t)| each tick."
        ],
    )
    return finish(args, rep)


def _figures(sdcs, tracks) -> list[Figure]:
    def face(fig):
        ax = fig.subplots()
        d = tracks[0].desired
        ax.plot([p[1] for p in d], [p[2] for p in d], "k-", lw=2, label="desired path")
        for sdc, tr in zip(sdcs, tracks):
            ax.plot(
                [p[1] for p in tr.true_tip],
                [p[2] for p in tr.true_tip],
                lw=1,
                label=f"true tip, SDC {'on' if sdc else 'off'}",
            )
        ax.set_xlabel("y (m)")
        ax.set_ylabel("z above the boom pivot (m)")
        ax.invert_xaxis()  # seen from the machine
        ax.set_aspect("equal")
        ax.legend(fontsize=8)

    def err(fig):
        ax, ax2 = fig.subplots(2, 1, sharex=True)
        for sdc, tr in zip(sdcs, tracks):
            ax.plot(tr.t, errors(tr), lw=1, label=f"SDC {'on' if sdc else 'off'}")
        ax.axhline(0.1, color="0.5", ls="--", lw=0.8)
        ax.set_ylabel("|true tip - X_d| (m)")
        ax.legend(fontsize=8)
        ax2.plot(tracks[0].t, tracks[0].l3, lw=1)
        ax2.set_ylabel("l3 (m)")
        ax2.set_xlabel("time (s)")

    return [
        Figure("path", "The path on the building face (y-z), desired and true tip", face, size=(9, 5.5)),
        Figure("error", "Tracking error and boom length against time", err),
    ]
