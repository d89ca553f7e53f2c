"""CAN sub-commands: ``vehicle``, ``can-hub``, ``record``, ``replay`` (``monitor``: its own module).

- ``awp-console can-hub [--port 29536]``: the socketcand-protocol server on 127.0.0.1, so two
  processes share a bus (``--link can --can-interface socketcand`` and ``vehicle``).
- ``awp-console vehicle [bus options] [--host H --port P] [--seconds S]``: the twin on a bus,
  paced to real time.
- ``awp-console record --seconds S --log FILE``: closed loop on the twin over a virtual bus through
  the scripted maneuver, every frame logged in any format python-can writes; ``--source bus [bus
  options]`` logs a real bus instead. SIGTERM/SIGINT end it cleanly (the log complete, a summary
  line on stderr).
- ``awp-console replay FILE [--no-console] [--realtime]``: play a log into the console, or print
  decoded statistics.

Bus options are python-can's own (:mod:`awp_console.commands.can_args`): ``~/.canrc`` and the
``CAN_*`` environment fill what is not given. Bad arguments (a port, a log path or a log that is
no log) are refused while parsing: one line, exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

from awp_console.commands.can_args import (
    add_bus_options,
    bus_from_args,
    positive_seconds,
    readable_log,
    stop_on_signals,
    tcp_port,
    writable_log,
)


def _hub_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default=None, help="socketcand server address (default 127.0.0.1)")
    p.add_argument("--port", type=tcp_port, default=None, help="socketcand server port (default 29536)")


#: python-can's formats (awp_console.link.can_log has the tables; not imported to build the parser)
WRITE_FORMATS = ".asc, .blf, .csv, .db, .log (candump), .mf4 (with asammdf), .trc, .txt, and .gz of the text ones"
READ_FORMATS = ".asc, .blf, .csv, .db, .log (candump), .mf4 (with asammdf), .trc, and .gz of the text ones"


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("vehicle", help="the twin as a vehicle node on a CAN bus (its own process)")
    p.add_argument("--machine", default="awp24", help="machine file name or path")
    add_bus_options(p)
    _hub_options(p)
    p.add_argument("--seconds", type=positive_seconds, default=None, help="stop after this much time (default: run)")
    p.add_argument("--step", type=float, default=0.002, help="node step, s (default 0.002)")
    p.set_defaults(func=run_vehicle)

    p = sub.add_parser("can-hub", help="socketcand-protocol server on 127.0.0.1 (a bus between processes)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=tcp_port, default=29536, help="TCP port (default 29536; 0 picks one)")
    p.set_defaults(func=run_hub)

    p = sub.add_parser(
        "record",
        help="closed loop on the twin over a virtual bus (or a real bus: --source bus), every frame logged",
    )
    p.add_argument("--machine", default="awp24", help="machine file name or path")
    p.add_argument(
        "--source",
        choices=("twin", "bus"),
        default="twin",
        help="twin: the scripted maneuver on the twin (default); bus: every frame on the bus options' bus",
    )
    p.add_argument(
        "--seconds",
        type=positive_seconds,
        default=None,
        help="maneuver length, s (needed for the twin); on a bus: stop after (default: at SIGTERM/SIGINT)",
    )
    p.add_argument(
        "--log",
        required=True,
        type=writable_log,
        help=f"output file, the suffix picks python-can's writer: {WRITE_FORMATS}",
    )
    add_bus_options(p)
    p.set_defaults(func=run_record)

    p = sub.add_parser("replay", help="play a CAN log into the console (or print its statistics)")
    p.add_argument("file", type=readable_log, help=f"log file ({READ_FORMATS})")
    p.add_argument("--machine", default="awp24", help="machine file name or path")
    p.add_argument("--no-console", action="store_true", help="decode and print statistics, no browser")
    p.add_argument("--realtime", action="store_true", help="with --no-console: pace to the log's time stamps")
    p.add_argument("--json", action="store_true", help="with --no-console: one JSON object")
    p.add_argument("--loop", action="store_true", help="console: start over at the end of the log")
    p.add_argument("--host", default="127.0.0.1", help="console address (default 127.0.0.1)")
    p.add_argument("--port", type=tcp_port, default=8080, help="console port (0 picks a free one)")
    p.set_defaults(func=run_replay)


def run_vehicle(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine
    from awp_console.errors import InputError
    from awp_console.link.vehicle_node import VehicleNode

    if not 0 < args.step <= 0.1:
        raise InputError(f"--step {args.step}: expected a value in (0, 0.1] s")
    cfg = bus_from_args(args, host=args.host, port=args.port)
    if cfg["interface"] != "socketcand":
        cfg.pop("host", None), cfg.pop("port", None)
    machine: AwpMachine = load_machine(args.machine)
    # its own process: command staleness on this process's monotonic clock
    node = VehicleNode(machine, clock="monotonic", **cfg)
    print(f"awp-console vehicle: {machine.name} on {cfg['interface']}:{cfg['channel']}", flush=True)
    try:
        node.run(args.seconds, dt_s=args.step)
    except KeyboardInterrupt:
        pass
    finally:
        node.close()
        print(f"awp-console vehicle: stopped at t = {node.time_s:.2f} s, {json.dumps(node.stats)}", flush=True)
    return 0


def run_hub(args: argparse.Namespace) -> int:
    from awp_console.errors import InputError
    from awp_console.link.can_hub import CanHub

    try:
        hub = CanHub(args.host, args.port)
    except OSError as e:
        raise InputError(f"cannot listen on {args.host}:{args.port}: {e.strerror}") from None
    print(f"awp-console can-hub: socketcand protocol on {hub.host}:{hub.port}", flush=True)
    try:
        hub.serve_forever()
    except KeyboardInterrupt:
        pass
    print(f"awp-console can-hub: stopped, {hub.frames} frames forwarded", flush=True)
    return 0


def run_record(args: argparse.Namespace) -> int:
    from awp_console.commands.can_args import given_bus_options
    from awp_console.config import load_machine
    from awp_console.errors import InputError
    from awp_console.recording import record

    if args.source == "twin" and given_bus_options(args):
        raise InputError("bus options name the bus to log: they need --source bus (the twin runs on its own)")
    bus = bus_from_args(args) if args.source == "bus" else None
    machine = load_machine(args.machine)
    where = f"{bus['interface']}:{bus['channel']}" if bus else "the twin's virtual bus"
    with stop_on_signals() as stop:
        print(f"awp-console record: {where} -> {args.log}", file=sys.stderr, flush=True)
        out = record(machine, args.seconds, args.log, stop=stop, bus=bus)
    how = f", stopped by {stop.by}" if stop.by else ""
    sent = f" of {out['sent']} sent" if "sent" in out else ""
    print(
        f"awp-console record: {out['frames']} frames{sent}, {out['seconds']:.2f} s -> {out['path']}{how}",
        file=sys.stderr,
        flush=True,
    )
    for fault in out["faults"]:
        print(f"  loop fault: {fault}", file=sys.stderr)
    return 0


def run_replay(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine
    from awp_console.link.can_log import ReplayLink, log_statistics

    if args.no_console:
        st = log_statistics(args.file, realtime=args.realtime)
        if args.json:
            print(json.dumps(st, indent=2))
            return 0
        print(f"{args.file}: {st['frames']} frames over {st['seconds']:.3f} s")
        for name, n in sorted(st["messages"].items()):
            print(f"  {name:18s} {n:8d} frames {st['rates_hz'][name]:8.1f} Hz")
        print("  rejected: " + ", ".join(f"{k} {v}" for k, v in st["rejected"].items()))
        for key, (lo, hi) in sorted(st["ranges"].items()):
            if not key.endswith("AliveCounter"):
                print(f"  {key:36s} {lo:12.6g} .. {hi:12.6g}")
        return 0
    machine: AwpMachine = load_machine(args.machine)
    link = ReplayLink(machine, args.file, loop=args.loop)
    return _console(machine, link, args)


def _console(machine: AwpMachine, link, args: argparse.Namespace) -> int:
    import time

    from awp_console.console.app import Console, ServeOptions, check_port

    opts = ServeOptions(machine=args.machine, link="can", monitor=True, host=args.host, port=args.port)
    port = check_port(opts.host, opts.port)
    console = Console(machine, link, opts, port=port)
    console.start()
    print(f"awp-console replay: {args.file} on {console.url} (read-only)", flush=True)
    try:
        while not (link.finished and not args.loop):
            time.sleep(0.5)
        print("awp-console replay: end of log; Ctrl-C to stop", flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        console.stop()
        link.close()
    print(f"awp-console replay: {json.dumps(link.stats)}", file=sys.stderr)
    return 0
