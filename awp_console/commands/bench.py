"""``awp-console bench [--json] [--only MODULE ...]``: run the benchmarks in ``bench/``.

Each module in :data:`BENCHES` exposes ``run() -> dict[str, float]``; the command merges the dicts
(one JSON object) and prints them, with the machine's own speed measured before and after them
(``machine_ref_loop_ns`` and ``_end``, :mod:`awp_console.bench.machine`). Figures, not pass/fail: targets are in the issues and README.
While the benchmarks run, anything they (or viser's server thread) print goes to stderr, so with
``--json`` stdout holds the one JSON object only.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Iterator
from typing import Any

from awp_console.registry import import_if_present

BENCHES = [
    "awp_console.bench.twin",
    "awp_console.bench.closed_loop",
    "awp_console.bench.classroom",
    "awp_console.bench.controller_tick",
    "awp_console.bench.console",
    "awp_console.bench.can",
    "awp_console.bench.fbtb",
    "awp_console.bench.experiments",
]


@contextlib.contextmanager
def output_to_stderr() -> Iterator[None]:
    """Send what is printed to stdout meanwhile (viser's banner and its server thread's "Server
    stopped", a benchmark's notes) to stderr: stdout stays the command's own output."""
    with contextlib.redirect_stdout(sys.stderr):
        yield


def short_name(module: str) -> str:
    return module.rsplit(".", 1)[1]


def add_parser(sub: argparse._SubParsersAction) -> None:
    names = ", ".join(short_name(b) for b in BENCHES)
    p = sub.add_parser(
        "bench",
        help="run the benchmarks and print their figures",
        description="Run the benchmarks (the machine's own speed at the start and the end, "
        "controller tick, twin real-time factor, console "
        "update rate and input latency in headless Chromium, CAN latency, the "
        f"thesis's Table 1) and print their figures. Modules: {names}.",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--only", nargs="+", metavar="MODULE", default=None, help=f"run only these bench modules (of {names})"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from awp_console.errors import InputError

    known = [short_name(b) for b in BENCHES]
    unknown = [m for m in args.only or () if m not in known]
    if unknown:
        raise InputError(
            f"--only {' '.join(unknown)}: unknown bench module; expected one or more of {', '.join(known)}"
        )
    machine = import_if_present("awp_console.bench.machine")
    ref = machine.reference_ns if machine is not None else None  # the machine's own speed (bench/machine.py)
    out = sys.stdout
    with output_to_stderr():
        results: dict[str, Any] = {"machine_ref_loop_ns": ref()} if ref else {}
        for name in BENCHES:
            short = short_name(name)
            if args.only and short not in args.only:
                continue
            module = import_if_present(name)
            if module is None:
                continue
            if not args.json:
                print(f"# {short} ...", flush=True)
            results.update(module.run())
        if ref:
            results["machine_ref_loop_ns_end"] = ref()  # did the machine's speed change meanwhile?
    if args.json:
        print(json.dumps(results, indent=2), file=out)
    else:
        for k, v in results.items():
            print(f"{k:40s} {v:12.3f}" if isinstance(v, float) else f"{k:40s} {v}", file=out)
    return 0
