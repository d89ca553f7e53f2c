"""Bus options shared by the CAN commands (serve, vehicle, record, replay, monitor).

They are python-can's own (:func:`can.cli.add_bus_arguments`, as ``can.logger`` and ``can.player``
take them): ``-i/--interface``, ``-c/--channel``, ``-b/--bitrate``, ``--fd``, ``--data-bitrate``,
``--timing``, ``--bus-kwargs KEY=VALUE ...``. What they leave open comes from python-can's
configuration (``~/.canrc``, ``CAN_INTERFACE``/``CAN_CHANNEL``/``CAN_BITRATE``/``CAN_CONFIG``), then
from the project's default, the local hub (socketcand, channel ``awp``). :func:`bus_from_args`
gives the resolved configuration (the keyword arguments of ``can.Bus``), as
:func:`can.cli.create_bus_from_namespace` reads the namespace; the links open the bus themselves
(they reopen it after a failure).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

#: the namespace keys of can.cli.add_bus_arguments, as create_bus_from_namespace reads them
BUS_KEYS = ("channel", "interface", "bitrate", "fd", "data_bitrate", "can_filters", "timing", "bus_kwargs")


def add_bus_options(p: argparse.ArgumentParser, *, serve_aliases: bool = False) -> None:
    """python-can's bus options; ``serve_aliases``: also serve's ``--can-interface``/``--can-channel``."""
    from can.cli import add_bus_arguments

    add_bus_arguments(p, group_title="CAN bus (python-can options; unset ones from ~/.canrc, CAN_*)")
    if serve_aliases:
        p.add_argument("--can-interface", dest="interface", default=argparse.SUPPRESS, help="same as --interface")
        p.add_argument("--can-channel", dest="channel", default=argparse.SUPPRESS, help="same as --channel")


def given_bus_options(args: argparse.Namespace) -> dict[str, Any]:
    """The bus options given on the command line (those not given are absent)."""
    out: dict[str, Any] = {}
    for key in BUS_KEYS:
        if key in args:
            value = getattr(args, key)
            if key == "bus_kwargs":
                out.update(value)
            else:
                out[key] = value
    return out


def bus_from_args(args: argparse.Namespace, **extra: Any) -> dict[str, Any]:
    """The bus configuration: the options given, ``extra`` (None ignored), python-can's own
    configuration, the defaults. Raises InputError on a bad value."""
    from awp_console.link.can_bus import resolve_bus_config

    return resolve_bus_config({**extra, **given_bus_options(args)})


class SignalStop(threading.Event):
    """Set by a signal; ``by`` names it (SIGTERM, SIGINT)."""

    by: str | None = None


@contextlib.contextmanager
def stop_on_signals() -> Iterator[SignalStop]:
    """An event set by SIGTERM or SIGINT while inside (the previous handlers restored after),
    so a command stops at a point of its own choosing and closes its files."""
    stop = SignalStop()

    def handler(signum: int, _frame: Any) -> None:
        stop.by = signal.Signals(signum).name
        stop.set()

    old = {sig: signal.signal(sig, handler) for sig in (signal.SIGTERM, signal.SIGINT)}
    try:
        yield stop
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


# -- argparse types: a bad value is refused while parsing (one line, exit 2) ----------------------
def _from_input_error(check):
    """An argparse ``type`` from ``check(text)`` raising InputError."""

    def convert(text: str):
        from awp_console.errors import InputError

        try:
            return check(text)
        except InputError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    convert.__name__ = check.__name__
    return convert


def tcp_port(text: str) -> int:
    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a TCP port number") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} outside the TCP ports 0 .. 65535")
    return port


def positive_seconds(text: str) -> float:
    import math

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (v > 0 and math.isfinite(v)):
        raise argparse.ArgumentTypeError(f"{text}: expected a positive number of seconds")
    return v


@_from_input_error
def writable_log(text: str) -> str:
    from awp_console.link.can_log import check_log_path

    check_log_path(text, must_exist=False)
    return text


@_from_input_error
def readable_log(text: str) -> str:
    from awp_console.link.can_log import probe_log

    probe_log(text)
    return text
