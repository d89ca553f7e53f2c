"""``awp-console experiment NAME ...``: reproductions of the seeds' tests.

Each experiment module exposes ``add_arguments(parser)`` and ``run(args) -> int`` and prints a
readable table, or JSON with ``--json``. Registered here by name, imported lazily.
"""

from __future__ import annotations

import argparse
import inspect
from collections.abc import Callable
from typing import Any

from awp_console.registry import import_if_present

# experiment name -> (module, the one-sentence help shown by `awp-console experiment --help`)
EXPERIMENTS: dict[str, tuple[str, str]] = {
    "ringdown": (
        "awp_console.experiments.ringdown",
        "Ring-down test (paper Fig. 5): one abrupt move, the tip accelerometer recorded to a CSV "
        "file and the boom's omega_n and zeta identified from it.",
    ),
    "modes": (
        "awp_console.experiments.modes",
        "Dominant boom modes (lift and slew plane) identified by ring-downs across the boom length "
        "and checked against the paper's targets.",
    ),
    "tracking": (
        "awp_console.experiments.tracking",
        "Cartesian tracking of the building's edges with and without static deflection "
        "compensation (paper section IV).",
    ),
    "calibrate": (
        "awp_console.experiments.calibrate",
        "Shaper calibration: ring-downs over boom length (and payload) fitted into the eq. 14 "
        "tables (--write saves them as the machine's calibration file).",
    ),
    "shaping": (
        "awp_console.experiments.shaping",
        "Residual vibration after stops with each input shaper (none, ZV, time-varying ZV, ZVD, "
        "EI) over boom lengths, payloads and extending moves.",
    ),
    "fbtb-table1": (
        "awp_console.experiments.fbtb_tables",
        "Thesis Table 1 on the flexible beam test bed: a 20 -> 0 deg move at fixed 4 m, fixed "
        "2 m, 2 -> 4 m and 4 -> 2 m, for each controller tuning.",
    ),
    "fbtb-table2": (
        "awp_console.experiments.fbtb_tables",
        "Thesis Table 2 on the flexible beam test bed: the 2 -> 4 m translation at times from "
        "7 s down to 0.1 s, tuning 2m and the scheduled variant.",
    ),
    "fbtb-modes": (
        "awp_console.experiments.fbtb_tables",
        "Natural frequencies of the flexible beam test bed over its length, clamped and as "
        "each tuning's servo holds the base.",
    ),
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="run one of the seeds' experiments (tables, --json, reports)",
        description="Reproductions of the paper's section IV tests and the thesis's tables "
        "on the twins. Each prints a table (or one JSON document with --json); "
        "long runs show a progress bar on stderr.",
    )
    exp_sub = p.add_subparsers(dest="experiment", required=True, parser_class=type(p), metavar="NAME")
    for name, (module_name, text) in EXPERIMENTS.items():
        module = import_if_present(module_name)
        if module is None:
            continue
        ep = exp_sub.add_parser(name, help=text, description=text)
        if _takes_name(module.add_arguments):
            module.add_arguments(ep, name)
        else:
            module.add_arguments(ep)
        ep.set_defaults(func=_runner(module, name))


def _runner(module: Any, name: str) -> Callable[[argparse.Namespace], int]:
    def run(args: argparse.Namespace) -> int:
        from awp_console.experiments.report import check_outputs, set_progress

        set_progress(not getattr(args, "json", False))
        check_outputs(args)  # before a run of minutes: the report folder, matplotlib
        return int(module.run(args, name) if _takes_name(module.run) else module.run(args))

    return run


def _takes_name(fn: Callable[..., Any]) -> bool:
    return len(inspect.signature(fn).parameters) >= 2
