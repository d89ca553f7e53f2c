"""``awp-console monitor [bus options] [--seconds S] [--json] [--log FILE]``: watch the machine.

Listens only: the bus is opened with ``receive_own_messages`` off and nothing is ever sent. Every
``--period`` s it shows the decoded machine state (:class:`awp_console.bus_monitor.BusMonitor`):
with ``--json`` one JSON object per line on stdout (JSON Lines: t_s, frames, other_node_frames,
rates_hz, alarms, faults, joints, demands, rejected), else a live table. ``--log FILE`` reads a
recorded log instead of a bus (periods of log time, as fast as it reads). Stops after
``--seconds``, at the end of the log, or on SIGTERM/SIGINT, with a last state.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

from awp_console.commands.can_args import (
    add_bus_options,
    bus_from_args,
    positive_seconds,
    readable_log,
    stop_on_signals,
)


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "monitor",
        help="watch the machine on a CAN bus (listen only) or in a log: decoded state, live or as JSON lines",
        description=__doc__.split("\n\n", 1)[1] if __doc__ else None,
    )
    p.add_argument("--machine", default="awp24", help="machine file name or path")
    add_bus_options(p)
    p.add_argument("--log", type=readable_log, default=None, metavar="FILE", help="read a recorded log, not a bus")
    p.add_argument("--seconds", type=positive_seconds, default=None, help="stop after this much time (default: run)")
    p.add_argument("--period", type=positive_seconds, default=1.0, help="seconds between two states (default 1)")
    p.add_argument("--json", action="store_true", help="one JSON object per line (JSON Lines) on stdout")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from awp_console.bus_monitor import BusMonitor
    from awp_console.config import load_machine

    monitor = BusMonitor(load_machine(args.machine))
    show = _json_lines if args.json else _Table()
    with stop_on_signals() as stop:
        if args.log is not None:
            print(f"awp-console monitor: reading {args.log}", file=sys.stderr, flush=True)
            _from_log(monitor, args, show, stop)
        else:
            _from_bus(monitor, args, show, stop)
    show(monitor.state(), final=True)
    print(
        f"awp-console monitor: {monitor.frames} frames ({monitor.other_node_frames} from other nodes), "
        f"{monitor.t_s:.2f} s" + (f", stopped by {stop.by}" if stop.by else ""),
        file=sys.stderr,
        flush=True,
    )
    return 0


def _from_log(monitor: Any, args: argparse.Namespace, show: Any, stop: Any) -> None:
    from awp_console.link.can_log import read_log

    next_t = args.period
    for msg in read_log(args.log):
        if stop.is_set():
            break
        monitor.feed(msg)
        if args.seconds is not None and monitor.t_s > args.seconds:
            break
        if monitor.t_s >= next_t:
            show(monitor.state())
            next_t += args.period


def _from_bus(monitor: Any, args: argparse.Namespace, show: Any, stop: Any) -> None:
    import can

    from awp_console.errors import LinkError
    from awp_console.link.can_bus import GuardedBus, full_bus_config, open_bus

    cfg = full_bus_config(bus_from_args(args))
    cfg["receive_own_messages"] = False  # listen only: nothing of ours to hear, nothing sent
    bus = GuardedBus(open_bus(cfg))  # a dead socketcand server raises instead of spinning
    print(f"awp-console monitor: listening on {cfg['interface']}:{cfg['channel']}", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    t_end = None if args.seconds is None else t0 + args.seconds
    next_show = t0 + args.period
    try:
        while not stop.is_set():
            now = time.monotonic()
            if t_end is not None and now >= t_end:
                break
            try:
                msg = bus.recv(timeout=max(0.0, min(next_show, t_end or next_show) - now))
            except can.CanError as e:
                raise LinkError(f"CAN bus {cfg['interface']}:{cfg['channel']} failed: {e}") from None
            if msg is not None:
                monitor.feed(msg, time.monotonic() - t0 if not msg.timestamp else None)
            if time.monotonic() >= next_show:
                show(monitor.state())
                next_show += args.period
    finally:
        bus.shutdown()


def _json_lines(state: dict[str, Any], final: bool = False) -> None:
    print(json.dumps(state), flush=True)


class _Table:
    """The state as a table (rich): redrawn in place on a terminal, printed at the end otherwise."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.live import Live

        self.console = Console()
        self.live = Live(console=self.console, auto_refresh=False) if self.console.is_terminal else None
        if self.live is not None:
            self.live.start()

    def __call__(self, state: dict[str, Any], final: bool = False) -> None:
        table = _table(state)
        if self.live is not None:
            self.live.update(table, refresh=True)
            if final:
                self.live.stop()
        elif final:
            self.console.print(table)


def _fmt(v: Any) -> str:
    return "-" if v is None else f"{v:.4g}" if isinstance(v, float) else str(v)


def _table(state: dict[str, Any]) -> Any:
    from rich.table import Table

    t = Table(title=f"t = {state['t_s']:.2f} s", show_header=True)
    t.add_column("quantity")
    t.add_column("value", justify="right")
    t.add_row("frames", f"{state['frames']} ({state['other_node_frames']} other nodes)")
    for name, hz in state["rates_hz"].items():
        t.add_row(f"rate {name}", f"{hz:.1f} Hz")
    for group in ("joints", "demands"):
        for key, v in (state[group] or {}).items():
            t.add_row(key, _fmt(v))
    t.add_row("alarms", ", ".join(state["alarms"]) or "none")
    faults = [", ".join(f"{k} {v}" for k, v in f.items()) for f in state["faults"]]
    t.add_row("faults", "; ".join(faults) or "none")
    rejected = ", ".join(f"{k} {v}" for k, v in state["rejected"].items() if v)
    t.add_row("rejected", rejected or "none")
    return t
