"""``awp-console shaper``: print the impulses of an input shaper.

    awp-console shaper --kind zv|zvd|ei --omega RAD_S --zeta Z [--vtol V] [--json]
    awp-console shaper --kind zv|zvd|ei|tvzv --l3 M [--payload-kg KG] [--machine awp24]
                       [--axis lift|slew] [--json]

With ``--l3`` omega and zeta come from the machine file's calibration table (eq. 14, the lift
plane's mode for ``--axis lift``, the lateral mode for ``--axis slew``), at the basket load
``--payload-kg`` (default: the controller's assumed ``payload_kg``; a table without a payload axis
gives the same mode at every load); "tvzv" is the ZV the time-varying shaper applies at that boom
length and load, so it needs ``--l3``.
"""

from __future__ import annotations

import argparse
import json

KINDS = ("zv", "zvd", "ei", "tvzv")
OMEGA_RANGE = (1e-3, 1e4)  # rad/s: a mode period from 0.6 ms to 100 min


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "shaper",
        help="print an input shaper's impulses (amplitudes, times) for a boom mode",
        description="Print the impulses (amplitudes and times) of a ZV, ZVD, EI or time-varying "
        "ZV input shaper, its delay, residual vibration and insensitivity band, for "
        "a mode given by --omega/--zeta or taken from the machine's calibration "
        "table at boom length --l3 (paper eqs. 14-19).",
    )
    p.add_argument("--kind", required=True, choices=KINDS, help="shaper type")
    p.add_argument("--omega", type=float, metavar="RAD_S", help="mode natural frequency, rad/s")
    p.add_argument("--zeta", type=float, metavar="Z", help="mode damping ratio, 0 <= Z < 1")
    p.add_argument("--l3", type=float, metavar="M", help="boom length: omega, zeta from the table")
    p.add_argument(
        "--payload-kg",
        type=float,
        metavar="KG",
        help="basket load, kg (with --l3; default: the controller's payload_kg)",
    )
    p.add_argument("--machine", default="awp24", help="machine file name or path (with --l3)")
    p.add_argument(
        "--axis",
        choices=("lift", "slew"),
        default="lift",
        help="which mode's table (with --l3): lift plane or lateral (slew)",
    )
    p.add_argument("--vtol", type=float, default=0.05, help="EI: vibration tolerance (fraction)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def _design(args: argparse.Namespace) -> tuple[float, float, dict]:
    """(omega, zeta, extra JSON keys) from --omega/--zeta or from --l3 and the machine's table."""
    from awp_console.errors import InputError

    given = [n for n in ("omega", "zeta") if getattr(args, n) is not None]
    if args.payload_kg is not None and args.l3 is None:
        raise InputError("--payload-kg needs --l3 M (the load selects the calibration table's row)")
    if args.l3 is not None:
        if given:
            raise InputError(f"give either --l3 or --omega/--zeta, not both (got --l3 and --{given[0]})")
        from awp_console.config import load_machine
        from awp_console.control.shaping import design_for_l3

        machine = load_machine(args.machine)
        calibration = getattr(getattr(machine, "controller", None), "shaper", None)
        if calibration is None:
            raise InputError(f"machine {machine.name!r} has no shaper calibration table")
        lim = machine.limits.joints.l3_m
        if not lim.contains(args.l3, 1e-9):  # also NaN
            raise InputError(f"--l3 {args.l3:g} m outside the boom's range {lim.min:g} .. {lim.max:g} m")
        kg = machine.controller.payload_kg if args.payload_kg is None else args.payload_kg
        if not 0.0 <= kg <= machine.rated_payload_kg:
            raise InputError(
                f"--payload-kg {kg:g} outside 0 .. {machine.rated_payload_kg:g} kg (the machine's rated payload)"
            )
        omega, zeta = design_for_l3(getattr(calibration, args.axis), args.l3, kg)
        return omega, zeta, {"l3_m": args.l3, "machine": machine.name, "axis": args.axis, "payload_kg": kg}
    if args.kind == "tvzv":
        raise InputError(
            "--kind tvzv is scheduled on the boom length: give --l3 M (for fixed omega and zeta use --kind zv)"
        )
    if len(given) < 2:
        missing = " and ".join(f"--{n}" for n in ("omega", "zeta") if n not in given)
        raise InputError(f"--kind {args.kind} needs {missing} (or --l3 M for the machine's table)")
    if not OMEGA_RANGE[0] <= args.omega <= OMEGA_RANGE[1]:  # also NaN
        raise InputError(f"--omega {args.omega:g} rad/s outside {OMEGA_RANGE[0]:g} .. {OMEGA_RANGE[1]:g} rad/s")
    return args.omega, args.zeta, {}


def run(args: argparse.Namespace) -> int:
    from awp_console.control.shaping import SHAPERS, insensitive_band, residual_vibration

    omega, zeta, extra = _design(args)
    kwargs = {"vtol": args.vtol} if args.kind == "ei" else {}
    amps, times = SHAPERS[args.kind].function(omega, zeta, **kwargs)
    band = insensitive_band(amps, times, omega, zeta, vmax=0.10)
    out = {
        "kind": args.kind,
        "omega_rad_s": omega,
        "zeta": zeta,
        "amplitudes": list(amps),
        "times_s": list(times),
        "delay_s": times[-1],
        "residual_vibration": residual_vibration(amps, times, omega, zeta),
        "band_v10pct_rad_s": list(band),
        **kwargs,
        **extra,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    where = (
        f"  (l3 = {args.l3:g} m, {extra['payload_kg']:g} kg, {extra['axis']} table of {extra['machine']})"
        if extra
        else ""
    )
    print(f"{args.kind}: omega {omega:.4g} rad/s, zeta {zeta:.4g}{where}")
    print(f"  {'impulse':>7s} {'amplitude':>10s} {'time_s':>9s}")
    for i, (a, t) in enumerate(zip(amps, times), 1):
        print(f"  {i:7d} {a:10.6f} {t:9.5f}")
    print(
        f"  delay {times[-1]:.4f} s, residual vibration at the design point "
        f"{100 * out['residual_vibration']:.3g} %, V <= 10 % for omega in "
        f"{band[0]:.3f}..{band[1]:.3f} rad/s"
    )
    return 0
