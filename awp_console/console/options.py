"""What ``awp-console serve`` asks for, checked: the options record, the port, the machine link."""

from __future__ import annotations

import math
import socket
from dataclasses import dataclass

from awp_console.errors import InputError

DISPLAY_HZ = 30.0
DISPLAY_HZ_RANGE = (1.0, 60.0)


@dataclass(frozen=True)
class ServeOptions:
    machine: str = "awp24"
    link: str = "twin"
    can_interface: str = "socketcand"
    can_channel: str | None = None
    can_bus: tuple = ()  # more can.Bus keywords (bitrate, ...) as (key, value) pairs
    monitor: bool = False
    host: str = "127.0.0.1"
    port: int = 8080
    operator_pin: str | None = None
    allow_origins: tuple[str, ...] = ()
    display_hz: float = DISPLAY_HZ
    records_db: str | None = None  # the trainee records file (None: the per-user default)


def check_display_hz(hz: float) -> float:
    lo, hi = DISPLAY_HZ_RANGE
    if not isinstance(hz, (int, float)) or not math.isfinite(hz) or not lo <= hz <= hi:
        raise InputError(f"--display-hz {hz}: expected a rate in {lo:g}..{hi:g} Hz")
    return float(hz)


def check_port(host: str, port: int) -> int:
    """Bind-test (host, port); 0 picks a free port. Returns the port or raises InputError."""
    if not 0 <= port <= 65535:
        raise InputError(f"--port {port}: expected 0..65535")
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        try:
            s.bind((host, port))
        except OSError as e:
            raise InputError(
                f"cannot listen on {host}:{port}: {e.strerror} (is another console running? "
                f"try --port 0 for a free port)"
            ) from None
        return s.getsockname()[1]


def open_machine_link(opts: ServeOptions, machine):
    from awp_console.link import open_link

    if opts.monitor and opts.link != "can":
        raise InputError("--monitor watches a real machine: it needs --link can")
    if opts.link == "twin":
        return open_link("twin", machine)
    kw = {"interface": opts.can_interface, "read_only": opts.monitor, **dict(opts.can_bus)}
    if opts.can_channel is not None:
        kw["channel"] = opts.can_channel
    return open_link("can", machine, **kw)
