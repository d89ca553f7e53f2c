"""``awp-console export mcap|urdf``: a run for Foxglove / PlotJuggler, the machine for ROS tools.

awp-console export mcap RUN_LOG -o out.mcap              # a CAN log python-can reads
awp-console export mcap --twin-seconds S -o out.mcap     # a fresh closed-loop twin run
awp-console export urdf [--machine awp24] -o awp24.urdf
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
        "export",
        help="export a recorded run as MCAP or the machine as URDF",
        description="Export a recorded run as MCAP (one JSON channel per CAN message, for "
        "Foxglove Studio and PlotJuggler) or the machine's kinematic chain as "
        "URDF (theta4 = -theta2 as a mimic joint).",
    )
    what = p.add_subparsers(dest="format", required=True, parser_class=type(p), metavar="FORMAT")
    m = what.add_parser(
        "mcap",
        help="a CAN log or a twin run as MCAP",
        description=(
            "Decode a CAN log (.blf, .asc, .log, .csv, .trc) with the project's DBC, or record a fresh "
            "closed-loop twin run (--twin-seconds), into an MCAP file with one JSON channel per message."
        ),
    )
    m.add_argument("log", nargs="?", metavar="RUN_LOG", help="CAN log file to export")
    m.add_argument("--twin-seconds", type=float, metavar="S", help="instead: run the twin's maneuver for S s")
    m.add_argument("--machine", default="awp24", help="machine file name or path (with --twin-seconds)")
    m.add_argument("-o", "--output", required=True, metavar="OUT.mcap", help="MCAP file to write")
    m.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    m.set_defaults(func=run_mcap)
    u = what.add_parser(
        "urdf",
        help="the machine's kinematic chain as URDF",
        description=(
            "Write the AWP's DH chain (geometry.dh) as URDF with the joint limits of the machine file; "
            "the basket leveller theta4 = -theta2 is a mimic joint."
        ),
    )
    u.add_argument("--machine", default="awp24", help="machine file name or path (kind awp)")
    u.add_argument("-o", "--output", required=True, metavar="OUT.urdf", help="URDF file to write")
    u.set_defaults(func=run_urdf)


def _check_out(path: str, suffix: str) -> None:
    from awp_console.experiments.report import check_output_file

    check_output_file("-o", path)
    if not path.endswith(suffix):
        from awp_console.errors import InputError

        raise InputError(f"-o {path}: expected a file name ending {suffix}")


def run_mcap(args: argparse.Namespace) -> int:
    from awp_console.errors import InputError
    from awp_console.export.mcap_file import export_log, export_twin

    _check_out(args.output, ".mcap")
    if (args.log is None) == (args.twin_seconds is None):
        raise InputError("give either RUN_LOG or --twin-seconds S")
    if args.twin_seconds is not None:
        if not (math.isfinite(args.twin_seconds) and 0 < args.twin_seconds <= 3600):
            raise InputError(f"--twin-seconds {args.twin_seconds:g}: expected 0 < S <= 3600")
        from awp_console.config import load_machine

        out = export_twin(load_machine(args.machine), args.twin_seconds, args.output)
    else:
        from awp_console.link.can_log import check_log_path

        check_log_path(args.log, must_exist=True)
        out = export_log(args.log, args.output)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print(
            f"{out['path']}: {out['messages']} messages on {len(out['topics'])} topics, "
            f"{out['duration_s']:.2f} s ({out['skipped_frames']} frames skipped)"
        )
    return 0


def run_urdf(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine
    from awp_console.errors import InputError
    from awp_console.export.urdf import machine_urdf

    _check_out(args.output, ".urdf")
    machine: AwpMachine | FbtbMachine = load_machine(args.machine)
    if machine.kind != "awp":
        raise InputError(f"--machine {args.machine}: kind {machine.kind!r} has no DH chain (expected kind 'awp')")
    with open(args.output, "w") as f:
        f.write(machine_urdf(machine))
    print(args.output)
    return 0
