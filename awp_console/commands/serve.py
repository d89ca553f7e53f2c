"""``awp-console serve``: the browser console (viser) on the twin or a CAN link.

Binds 127.0.0.1:8080 by default and prints the real URL; a taken port is a one-line error and
``--port 0`` picks a free one. On any other host the console is read-only unless
an operator PIN is set (``--operator-pin-file PATH`` or the ``AWP_OPERATOR_PIN`` environment
variable; ``--operator-pin`` on the command line still works but warns: it shows in the process
list). A browser page from another origin may not open the console's websocket (HTTP 403) unless
named with ``--allow-origin``. ``--monitor`` (CAN only) never sends to the machine.
``--machine fbtb`` serves the Flexible Beam Test Bed page instead of the 24 m AWP.
"""

from __future__ import annotations

import argparse
import os

from awp_console.commands.can_args import add_bus_options, bus_from_args

#: numpy is not imported yet when the command runs (heavy imports live inside ``run``): one
#: OpenBLAS/OpenMP thread, so idle BLAS spinners do not take a core from the browser and the
#: machine loop on a 2-core box (the console's arrays are tiny)
BLAS_THREADS = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("serve", help="serve the browser console (3D twin, joystick, live plots)")
    p.add_argument("--machine", default="awp24", help="machine file name or path (awp24, fbtb)")
    p.add_argument("--link", choices=("twin", "can"), default="twin", help="the simulated twin or a CAN bus")
    add_bus_options(p, serve_aliases=True)  # for --link can; --can-interface/--can-channel kept
    p.add_argument("--monitor", action="store_true", help="watch a real machine on CAN: never send")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        help="address to bind (default 127.0.0.1; elsewhere read-only unless --operator-pin)",
    )
    p.add_argument("--port", type=int, default=8080, help="TCP port (0 picks a free one)")
    p.add_argument(
        "--operator-pin-file",
        default=None,
        metavar="PATH",
        help="file holding the PIN a browser must enter to take control (or set AWP_OPERATOR_PIN)",
    )
    p.add_argument(
        "--operator-pin",
        default=None,
        help="deprecated: the PIN on the command line shows in the process list; use --operator-pin-file",
    )
    p.add_argument(
        "--allow-origin",
        action="append",
        default=[],
        metavar="ORIGIN",
        help="another page origin (http://host:port) allowed to open the console (repeatable)",
    )
    p.add_argument(
        "--display-hz",
        type=float,
        default=30.0,
        help="top rate of scene/plot updates to the browsers (1..60 Hz, default 30); the console "
        "lowers it while the operator's page cannot keep up",
    )
    p.add_argument(
        "--db",
        default=None,
        metavar="PATH",
        help="trainee records file (SQLite; default: the per-user records.sqlite)",
    )
    p.add_argument(
        "--classroom",
        default=None,
        metavar="N|NAMES",
        help="a twin per trainee: N trainees or comma-separated names, each on its own port from "
        "--port up; the instructor page on the next port",
    )
    p.add_argument(
        "--processes",
        default="auto",
        metavar="P|auto",
        help="--classroom only: run the stations in P processes, 1..N (the parent hosts the first "
        "slice and the instructor page; one Python process uses one core); auto (default): 1 up to "
        "10 stations, else one per 10 stations up to the core count",
    )
    p.add_argument(
        "--instructor-pin-file",
        default=None,
        metavar="PATH",
        help="file holding the instructor page's PIN (or set AWP_INSTRUCTOR_PIN); --classroom only",
    )
    p.set_defaults(func=run)


def limit_blas_threads() -> None:
    for k, v in BLAS_THREADS.items():
        os.environ.setdefault(k, v)


def run(args: argparse.Namespace) -> int:
    limit_blas_threads()  # before numpy is first imported (below)
    import logging
    import sys

    from awp_console.console.access import ARGV_PIN_WARNING, OriginPolicy, load_pin
    from awp_console.console.app import ServeOptions, run_console

    # refused input, PIN failures and input faults (with their tracebacks) go to stderr
    logging.basicConfig(level=logging.WARNING, format="awp-console serve: %(levelname)s %(name)s: %(message)s")
    if args.operator_pin:
        print(ARGV_PIN_WARNING, file=sys.stderr, flush=True)  # before any error about the PIN itself
    pin, _ = load_pin(args.operator_pin_file, args.operator_pin)
    OriginPolicy.for_console(args.host, 0, tuple(args.allow_origin))  # a bad --allow-origin: one line, now
    bus = bus_from_args(args) if args.link == "can" else {"interface": "socketcand", "channel": None}
    if args.db is not None:  # a bad records file: one line now, not after a trainee's first attempt
        from awp_console.training.records import Records

        Records(args.db).close()
    opts = ServeOptions(
        machine=args.machine,
        link=args.link,
        can_interface=str(bus.pop("interface")),
        can_channel=bus.pop("channel"),
        can_bus=tuple(bus.items()),
        monitor=args.monitor,
        host=args.host,
        port=args.port,
        operator_pin=pin,
        allow_origins=tuple(args.allow_origin),
        display_hz=args.display_hz,
        records_db=args.db,
    )
    if args.classroom is not None:
        from awp_console.console.classroom import parse_slots, run_classroom
        from awp_console.console.instructor import load_instructor_pin

        return run_classroom(
            opts, parse_slots(args.classroom), load_instructor_pin(args.instructor_pin_file), args.processes
        )
    from awp_console.errors import InputError

    if args.instructor_pin_file:
        raise InputError("--instructor-pin-file: the instructor page needs --classroom")
    if args.processes != "auto":
        raise InputError("--processes: the stations' processes need --classroom")
    return run_console(opts)
