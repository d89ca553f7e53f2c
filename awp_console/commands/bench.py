"""``awp-console bench [--json] [--only KEY ...]``: run the benchmarks in ``bench/``.

Each module in :data:`BENCHES` exposes ``run() -> dict[str, float]``; the command merges the dicts
(one JSON object) and prints them. Figures, not pass/fail: targets are in the issues and README.
"""

from __future__ import annotations

import argparse
from awp_console.registry import import_if_present
import json
import sys

BENCHES = [
    "bench.twin",
    "bench.closed_loop",
    "bench.classroom",
    "bench.controller_tick",
    "bench.console",
    "bench.can",
    "bench.fbtb",
]


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="run the benchmarks and print their figures")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--only", nargs="+", metavar="MODULE", default=None,
                   help="run only these bench modules (e.g. controller_tick console)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    results: dict[str, float] = {}
    for name in BENCHES:
        short = name.split(".", 1)[1]
        if args.only and short not in args.only:
            continue
        module = import_if_present(name)
        if module is None:
            continue
        if not args.json:
            print(f"# {short} ...", file=sys.stderr, flush=True)
        results.update(module.run())
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        for k, v in results.items():
            print(f"{k:40s} {v:12.3f}" if isinstance(v, float) else f"{k:40s} {v}")
    return 0
