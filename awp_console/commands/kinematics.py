"""``awp-console kinematics --ik X Y Z PHI_DEG | --fk THETA1_DEG THETA2_DEG L3_M THETA5_DEG``.

Prints the joint values, the actuator coordinates (eq. 12) and the tip pose in frame O0 (slew axis
at pivot height); ``--json`` prints one object with keys "joints", "actuators", "tip".
"""

from __future__ import annotations

import argparse
import json
import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine
    from awp_console.config.fbtb import FbtbMachine


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "kinematics",
        help="inverse or forward kinematics of the boom, with actuator coordinates",
        description="Inverse (--ik: tip pose -> joints) or forward (--fk: joints -> tip pose) "
        "kinematics of the AWP's boom (paper eqs. 1-8), with the actuator "
        "coordinates of eq. 12 (lift-cylinder length, telescope stroke). The tip "
        "pose is in frame O0: the slew axis at boom-pivot height, x forward, z up.",
    )
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument(
        "--ik",
        nargs=4,
        type=float,
        metavar=("X_M", "Y_M", "Z_M", "PHI_DEG"),
        help="tip target in frame O0 (m, m, m, deg) -> joints",
    )
    g.add_argument(
        "--fk",
        nargs=4,
        type=float,
        metavar=("THETA1_DEG", "THETA2_DEG", "L3_M", "THETA5_DEG"),
        help="joints (theta2 from the vertical, negative = forward) -> tip",
    )
    p.add_argument(
        "--theta1-near-deg", type=float, default=0.0, help="--ik: pick the slew branch nearest this angle (default 0)"
    )
    p.add_argument("--machine", default="awp24", help="machine name or YAML path (default awp24)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def report(kin, j) -> dict:
    """The command's JSON object for joints ``j`` (must be within limits)."""
    a, t = kin.to_actuators(j), kin.fk(j)
    d = math.degrees
    return {
        "joints": {
            "theta1_deg": d(j.theta1),
            "theta2_deg": d(j.theta2),
            "l3_m": j.l3,
            "theta5_deg": d(j.theta5),
            "elevation_deg": d(j.theta2) + 90.0,
        },
        "actuators": {
            "theta1_deg": d(a.theta1),
            "l_ab_m": a.l_ab,
            "l3_m": a.l3,
            "theta5_deg": d(a.theta5),
            "tele_stroke_m": kin.stroke_from_l3(j.l3),
        },
        "tip": {
            "x_m": t.x,
            "y_m": t.y,
            "z_m": t.z,
            "phi_deg": d(t.phi),
            "height_above_ground_m": t.z + kin.machine.geometry.base_height_m,
        },
    }


def run(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine
    from awp_console.control.kinematics import Joints, Kinematics, Pose
    from awp_console.errors import InputError, UnreachableError

    values = args.ik if args.ik is not None else args.fk
    if not all(math.isfinite(v) for v in values + [args.theta1_near_deg]):
        raise InputError(f"expected finite numbers, got {' '.join(map(str, values))}")
    machine: AwpMachine | FbtbMachine = load_machine(args.machine)
    if machine.kind != "awp":
        raise InputError(
            f"--machine {args.machine}: kind {machine.kind!r} has no boom kinematics "
            "(expected a machine file of kind 'awp', e.g. awp24)"
        )
    kin = Kinematics(machine)
    r = math.radians
    if args.ik is not None:
        x, y, z, phi = args.ik
        j = kin.ik(Pose(x, y, z, r(phi)), theta1_near=r(args.theta1_near_deg))
    else:
        t1, t2, l3, t5 = args.fk
        j = Joints(r(t1), r(t2), l3, r(t5))
        bad = kin.violations(j)
        if bad:
            raise UnreachableError("joints outside the machine's limits: " + "; ".join(bad))
    out = report(kin, j)
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    for section, values in out.items():
        print(f"{section}:")
        for k, v in values.items():
            print(f"  {k:24s} {v:12.4f}")
    return 0
