"""CAN sub-commands: ``vehicle``, ``can-hub``, ``record``, ``replay``.

- ``awp-console can-hub [--port 29536]``: the socketcand-protocol server on 127.0.0.1, so two
  processes share a bus (``--link can --can-interface socketcand`` and ``vehicle``).
- ``awp-console vehicle [--interface socketcand --channel awp --port P] [--seconds S]``: the twin
  on a bus, paced to real time.
- ``awp-console record --seconds S --log FILE``: closed loop on the twin over a virtual bus through
  the scripted maneuver, every frame logged (.log candump, .asc, .blf, ...).
- ``awp-console replay FILE [--no-console] [--realtime]``: play a log into the console, or print
  decoded statistics.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine


def _bus_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--interface", default="socketcand", help="python-can interface (socketcand, virtual, socketcan, ...)"
    )
    p.add_argument("--channel", default="awp", help="python-can channel (socketcand: the bus name)")
    p.add_argument("--host", default=None, help="socketcand server address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=None, help="socketcand server port (default 29536)")
    p.add_argument("--bitrate", type=int, default=None, help="bit/s, for interfaces that set it")


def _bus_options(args: argparse.Namespace) -> dict:
    opts = {}
    if args.interface == "socketcand":
        if args.host is not None:
            opts["host"] = args.host
        if args.port is not None:
            opts["port"] = args.port
    return opts


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("vehicle", help="the twin as a vehicle node on a CAN bus (its own process)")
    p.add_argument("--machine", default="awp24", help="machine file name or path")
    _bus_args(p)
    p.add_argument("--seconds", type=float, default=None, help="stop after this much time (default: run)")
    p.add_argument("--step", type=float, default=0.002, help="node step, s (default 0.002)")
    p.set_defaults(func=run_vehicle)

    p = sub.add_parser("can-hub", help="socketcand-protocol server on 127.0.0.1 (a bus between processes)")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=29536, help="TCP port (default 29536; 0 picks one)")
    p.set_defaults(func=run_hub)

    p = sub.add_parser("record", help="closed loop on the twin over a virtual bus, every frame logged")
    p.add_argument("--machine", default="awp24", help="machine file name or path")
    p.add_argument("--seconds", type=float, required=True, help="maneuver length, s")
    p.add_argument("--log", required=True, help="output file: .log (candump), .asc, .blf, .csv, .trc")
    p.set_defaults(func=run_record)

    p = sub.add_parser("replay", help="play a CAN log into the console (or print its statistics)")
    p.add_argument("file", help="log file (.log, .asc, .blf, .csv, .trc)")
    p.add_argument("--machine", default="awp24", help="machine file name or path")
    p.add_argument("--no-console", action="store_true", help="decode and print statistics, no browser")
    p.add_argument("--realtime", action="store_true", help="with --no-console: pace to the log's time stamps")
    p.add_argument("--json", action="store_true", help="with --no-console: one JSON object")
    p.add_argument("--loop", action="store_true", help="console: start over at the end of the log")
    p.add_argument("--host", default="127.0.0.1", help="console address (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080, help="console port (0 picks a free one)")
    p.set_defaults(func=run_replay)


def run_vehicle(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine
    from awp_console.errors import InputError
    from awp_console.link.vehicle_node import VehicleNode

    if not 0 < args.step <= 0.1:
        raise InputError(f"--step {args.step}: expected a value in (0, 0.1] s")
    machine: AwpMachine = load_machine(args.machine)
    # its own process: command staleness on this process's monotonic clock
    node = VehicleNode(
        machine,
        interface=args.interface,
        channel=args.channel,
        bitrate=args.bitrate,
        clock="monotonic",
        **_bus_options(args),
    )
    print(f"awp-console vehicle: {machine.name} on {args.interface}:{args.channel}", flush=True)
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
    from awp_console.config import load_machine
    from awp_console.link.can_log import record

    out = record(load_machine(args.machine), args.seconds, args.log)
    print(f"awp-console record: {out['frames']} frames, {out['seconds']:.2f} s -> {out['path']}")
    for fault in out["faults"]:
        print(f"  loop fault: {fault}")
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
