"""Dominant modes over the boom's length range (paper Fig. 6): ring-downs at ten lengths per
plane, omega_n and zeta identified from the tip accelerometer, next to the twin's own values.

Reference condition: boom horizontal at the start of the maneuver (theta2 = -90 deg), rated
payload (227 kg), both as in docs/design.md section 4.1's parameter set. Targets (docs/design.md 4.1):
9.2 rad/s +-5 % and zeta 0.026 +-20 % at half extension (interpolated between the two nearest
lengths), full/retracted frequency ratio 0.35 +-0.05, damping falling with length.
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from awp_console.errors import InputError

N_LENGTHS = 10
TARGETS = {"omega_half_rad_s": (9.2, 0.05), "zeta_half": (0.026, 0.20), "ratio_full_retracted": (0.35, 0.05)}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--theta2-deg",
        type=float,
        default=-90.0,
        metavar="A",
        help="boom angle at the start of each ring-down, theta2 from the vertical, deg (default -90: horizontal)",
    )
    p.add_argument(
        "--payload-kg", type=float, default=None, metavar="KG", help="basket load, kg (default: the rated payload)"
    )
    p.add_argument("--seconds", type=float, default=20.0, help="record after each stop, s (default 20, at least 3)")
    p.add_argument("--machine", default="awp24", help="machine name or YAML path (default awp24)")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")


def summarize(points: list[dict], l3_half: float) -> dict:
    """Target checks per plane from the identified points."""
    out = {}
    for plane in ("lift", "slew"):
        pts = sorted((p for p in points if p["plane"] == plane), key=lambda p: p["l3_m"])
        l3 = np.array([p["l3_m"] for p in pts])
        w = np.array([p["omega_rad_s"] for p in pts])
        z = np.array([p["zeta"] for p in pts])
        w_half = float(np.exp(np.interp(math.log(l3_half), np.log(l3), np.log(w))))
        z_half = float(np.interp(l3_half, l3, z))
        ratio = float(w[-1] / w[0])
        falling = bool(np.all(np.diff(z) < 0))
        checks = {"omega_half_rad_s": w_half, "zeta_half": z_half, "ratio_full_retracted": ratio}
        ok = {
            k: abs(v - TARGETS[k][0])
            <= (TARGETS[k][1] if k == "ratio_full_retracted" else TARGETS[k][1] * TARGETS[k][0])
            for k, v in checks.items()
        }
        out[plane] = {
            **checks,
            "zeta_falling_with_length": falling,
            "meets_targets": bool(all(ok.values()) and falling),
            "checks": ok,
        }
    return out


def run(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine
    from awp_console.experiments.ringdown import ringdown

    machine = load_machine(args.machine)
    lim = machine.limits.joints.l3_m
    lengths = np.linspace(lim.min, lim.max, N_LENGTHS)
    th2_lim = machine.limits.joints.theta2_deg
    if not th2_lim.contains(args.theta2_deg, 1e-9):
        raise InputError(
            f"--theta2-deg {args.theta2_deg} deg outside the machine's range {th2_lim.min} .. {th2_lim.max} deg"
        )
    th2 = math.radians(args.theta2_deg)
    from awp_console.experiments.report import track

    points = []
    for plane, l3 in track([(p, l3) for p in ("lift", "slew") for l3 in lengths], "ring-downs"):
        r = ringdown(machine, l3=float(l3), theta2=th2, payload_kg=args.payload_kg, plane=plane, seconds=args.seconds)
        points.append(
            {
                "plane": plane,
                "l3_m": round(float(l3), 4),
                "omega_rad_s": r.omega_rad_s,
                "zeta": r.zeta,
                "model_omega_rad_s": r.model_omega_rad_s,
                "model_zeta": r.model_zeta,
            }
        )
    payload = machine.rated_payload_kg if args.payload_kg is None else args.payload_kg
    l3_half = 0.5 * (lim.min + lim.max)
    summary = summarize(points, l3_half)
    ref = {"theta2_deg": args.theta2_deg, "payload_kg": payload, "l3_half_m": l3_half}
    if args.json:
        print(
            json.dumps(
                {
                    "reference": ref,
                    "points": points,
                    "summary": summary,
                    "targets": {k: {"value": v[0], "tolerance": v[1]} for k, v in TARGETS.items()},
                },
                indent=2,
            )
        )
        return 0
    print(f"dominant modes, boom angle theta2 = {args.theta2_deg:g} deg at the start, payload {payload:g} kg")
    print(f"{'plane':6s} {'l3 m':>7s} {'omega':>8s} {'model':>8s} {'zeta':>8s} {'model':>8s}")
    for p in points:
        print(
            f"{p['plane']:6s} {p['l3_m']:7.2f} {p['omega_rad_s']:8.3f} {p['model_omega_rad_s']:8.3f} "
            f"{p['zeta']:8.4f} {p['model_zeta']:8.4f}"
        )
    for plane, s in summary.items():
        print(
            f"{plane}: omega(l3 = {l3_half:.2f} m) = {s['omega_half_rad_s']:.2f} rad/s (9.2 +-5 %), "
            f"zeta = {s['zeta_half']:.4f} (0.026 +-20 %), full/retracted = {s['ratio_full_retracted']:.3f} "
            f"(0.35 +-0.05), zeta falling: {s['zeta_falling_with_length']} -> "
            f"{'meets targets' if s['meets_targets'] else 'MISSES targets'}"
        )
    return 0
