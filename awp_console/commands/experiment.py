"""``awp-console experiment NAME ...``: reproductions of the seeds' tests.

Each experiment module exposes ``add_arguments(parser)`` and ``run(args) -> int`` and prints a
readable table, or JSON with ``--json``. Registered here by name, imported lazily.
"""

from __future__ import annotations

import argparse
from awp_console.registry import import_if_present

# experiment name -> module (add new experiments here)
EXPERIMENTS = {
    "ringdown": "awp_console.experiments.ringdown",
    "modes": "awp_console.experiments.modes",
    "tracking": "awp_console.experiments.tracking",
    "calibrate": "awp_console.experiments.calibrate",
    "shaping": "awp_console.experiments.shaping",
    "fbtb-table1": "awp_console.experiments.fbtb_tables",
    "fbtb-table2": "awp_console.experiments.fbtb_tables",
    "fbtb-modes": "awp_console.experiments.fbtb_tables",
}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("experiment", help="run a reproduction of the seeds' experiments")
    exp_sub = p.add_subparsers(dest="experiment", required=True, parser_class=type(p))
    for name, module_name in EXPERIMENTS.items():
        module = import_if_present(module_name)
        if module is None:
            continue
        ep = exp_sub.add_parser(name, help=(module.__doc__ or "").strip().splitlines()[0] if module.__doc__ else None)
        module.add_arguments(ep, name) if _takes_name(module.add_arguments) else module.add_arguments(ep)
        ep.set_defaults(func=lambda args, m=module, n=name: m.run(args, n) if _takes_name(m.run) else m.run(args))


def _takes_name(fn) -> bool:
    import inspect

    return len(inspect.signature(fn).parameters) >= 2
