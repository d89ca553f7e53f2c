"""Ring-down test (paper section IV, Fig. 5): an abrupt joystick move excites the boom; the tip
accelerometer is recorded and omega_n, zeta are identified from that record alone.

The maneuver, open loop through the valve demands: full flow on the plane's axis (lift or
slew) for ``--move-s`` seconds, then demand zero. The identification window starts
``SETTLE_S`` after the stop command (the valve spool has closed by then).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from awp_console.errors import InputError

if TYPE_CHECKING:
    from awp_console.signals import AccelSample

SETTLE_S = 0.4  # after the stop command: spool closed (6 Hz loop), rigid motion over
READ_S = 0.01  # the ECU's read period, s


@dataclass(frozen=True)
class RingdownResult:
    plane: str
    l3_m: float
    theta2_rad: float
    payload_kg: float
    t_s: np.ndarray
    accel: np.ndarray  # (n, 3) what the sensor reports: specific force, basket frame, m/s^2, noise included
    stop_s: float
    omega_rad_s: float
    zeta: float
    model_omega_rad_s: float
    model_zeta: float


def ringdown(
    machine,
    *,
    l3: float,
    theta2: float,
    payload_kg: float | None = None,
    plane: str = "lift",
    seconds: float = 20.0,
    move_s: float = 1.0,
    seed: int | None = None,
) -> RingdownResult:
    """Run the maneuver on a fresh twin and identify the dominant mode of ``plane``."""
    from awp_console.control.accel import tip_accel_world_array
    from awp_console.control.identify import dominant_component, fit_damped
    from awp_console.link.twin import TwinLink
    from awp_console.signals import ValveDemands
    from awp_console.sim.awp import PlantJoints

    if plane not in ("lift", "slew"):
        raise InputError(f"plane must be 'lift' or 'slew', got {plane!r}")
    if seconds < 3.0:
        raise InputError(f"--seconds must be >= 3 (got {seconds}) to see the decay")
    link = TwinLink(machine, initial=PlantJoints(0.0, theta2, l3, 0.0), payload_kg=payload_kg, seed=seed)
    v = machine.hardware.valves
    q = v.lift.max_flow_m3s if plane == "lift" else v.slew.max_flow_m3s
    # lift: raise (extending the cylinder); if the boom is near the top, lower instead
    if plane == "lift" and link.plant.pos[1] > link.plant.stops[1][1] - 0.1:
        q = -q
    move = ValveDemands(slew_m3s=q) if plane == "slew" else ValveDemands(lift_m3s=q)
    samples: list[AccelSample] = []
    theta5: list[float] = []
    n_move = round(move_s / READ_S)
    n_all = round((move_s + seconds) / READ_S)
    link.send_demands(move)
    for k in range(n_all):
        if k == n_move:
            link.send_demands(ValveDemands())
        link.advance(READ_S)
        frame = link.read_sensors()
        samples.extend(frame.accel)
        theta5.extend([frame.theta5_rad.value] * len(frame.accel))
    truth = link.truth()
    t = np.array([s.t_s for s in samples])
    acc = np.array([(s.ax_mps2, s.ay_mps2, s.az_mps2) for s in samples])
    w = t >= move_s + SETTLE_S
    # the tip's motion in the turntable frame (x along the boom, y lateral), gravity removed
    motion = tip_accel_world_array(acc[w], 0.0, np.asarray(theta5)[w])
    sig = dominant_component(motion[:, [0, 2]]) if plane == "lift" else motion[:, 1] - motion[:, 1].mean()
    fit = fit_damped(t[w], sig)
    mw, mz = (truth.omega_lift, truth.zeta_lift) if plane == "lift" else (truth.omega_slew, truth.zeta_slew)
    return RingdownResult(
        plane,
        truth.joints.l3,
        truth.joints.theta2,
        link.plant.payload_kg,
        t,
        acc,
        move_s,
        fit.omega_rad_s,
        fit.zeta,
        mw,
        mz,
    )


def write_csv(path: str, r: RingdownResult) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_s", "ax_mps2", "ay_mps2", "az_mps2"])
        for t, (ax, ay, az) in zip(r.t_s, r.accel):
            w.writerow([f"{t:.4f}", f"{ax:.5g}", f"{ay:.5g}", f"{az:.5g}"])


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--l3", type=float, required=True, metavar="M", help="boom length l3, m")
    p.add_argument(
        "--theta2-deg",
        type=float,
        default=-90.0,
        metavar="A",
        help="theta2 from the vertical, deg (default -90: boom horizontal)",
    )
    p.add_argument("--payload-kg", type=float, default=None, metavar="KG", help="basket load (default rated)")
    p.add_argument(
        "--plane",
        choices=("lift", "slew"),
        default="lift",
        help="the move and the mode identified: lift (boom up) or slew (lateral); default lift",
    )
    p.add_argument("--seconds", type=float, default=20.0, metavar="S", help="record after the stop, s")
    p.add_argument("--seed", type=int, default=None, help="sensor-noise seed (default: the machine file's plant.seed)")
    p.add_argument("--csv", required=True, metavar="FILE", help="write t_s, ax_mps2, ay_mps2, az_mps2")
    p.add_argument("--machine", default="awp24", help="machine name or YAML path (default awp24)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


def run(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine

    machine = load_machine(args.machine)
    lim = machine.limits.joints.l3_m
    if not lim.contains(args.l3, 1e-9):
        raise InputError(f"--l3 {args.l3} m outside {lim.min} .. {lim.max} m")
    th = machine.limits.joints.theta2_deg
    if not (math.isfinite(args.theta2_deg) and th.min <= args.theta2_deg <= th.max):
        raise InputError(
            f"--theta2-deg {args.theta2_deg:g} outside the boom's range {th.min:g} .. {th.max:g} deg "
            f"(elevation {th.min + 90:g} .. {th.max + 90:g} deg)"
        )
    r = ringdown(
        machine,
        l3=args.l3,
        theta2=math.radians(args.theta2_deg),
        payload_kg=args.payload_kg,
        plane=args.plane,
        seconds=args.seconds,
        seed=args.seed,
    )
    write_csv(args.csv, r)
    out = {
        "plane": r.plane,
        "l3_m": r.l3_m,
        "theta2_deg": math.degrees(r.theta2_rad),
        "payload_kg": r.payload_kg,
        "samples": len(r.t_s),
        "csv": args.csv,
        "omega_rad_s": r.omega_rad_s,
        "zeta": r.zeta,
        "model_omega_rad_s": r.model_omega_rad_s,
        "model_zeta": r.model_zeta,
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(
            f"ring-down, {r.plane} plane, l3 = {r.l3_m:.2f} m, theta2 = {out['theta2_deg']:.1f} deg, "
            f"payload {r.payload_kg:.0f} kg: {len(r.t_s)} samples -> {args.csv}"
        )
        print(f"{'':12s} {'omega rad/s':>12s} {'zeta':>8s}")
        print(f"{'identified':12s} {r.omega_rad_s:12.3f} {r.zeta:8.4f}")
        print(f"{'twin model':12s} {r.model_omega_rad_s:12.3f} {r.model_zeta:8.4f}")
    return 0
