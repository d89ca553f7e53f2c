"""``awp-console watch URL``: a read-only client of a running console (local or remote).

Reads the console's state stream (``/awp/state/ws``, 20 Hz; it never takes control and sends
nothing) and prints one JSON object per line (``--json``) or a compact live line, for
``--seconds S`` (default: until Ctrl-C). A bad URL, a refused connection or a server that is not
an awp console is one clear line and exit code 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from urllib.parse import urlsplit, urlunsplit

from awp_console.errors import InputError

STATE_WS_PATH = "/awp/state/ws"
KIND = "awp-console-state"
OPEN_TIMEOUT_S = 5.0
SILENCE_S = 3.0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("watch", help="watch a running console read-only (one JSON object per line with --json)")
    p.add_argument("url", help="the console's URL, e.g. http://127.0.0.1:8080")
    p.add_argument("--seconds", type=float, default=None, help="stop after S seconds (default: until Ctrl-C)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.set_defaults(func=run)


def stream_url(url: str) -> str:
    """ws(s)://host:port/awp/state/ws from the console's http(s) URL."""
    if not isinstance(url, str) or "://" not in url:
        raise InputError(f"URL {url!r}: expected http://host:port (the address the console printed)")
    try:
        parts = urlsplit(url)
        parts.port  # noqa: B018 - raises on a bad port
    except ValueError as e:
        raise InputError(f"URL {url!r}: {e}") from None
    scheme = {"http": "ws", "https": "wss", "ws": "ws", "wss": "wss"}.get(parts.scheme)
    if scheme is None or not parts.hostname:
        raise InputError(f"URL {url!r}: expected http://host:port (the address the console printed)")
    return urlunsplit((scheme, parts.netloc, STATE_WS_PATH, "", ""))


def line(state: dict) -> str:
    """The compact live line."""
    j, tip, d = state.get("joints") or {}, state.get("tip") or {}, state.get("demands") or {}

    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    text = (
        f"t {f(state.get('t_s'), '8.2f')} s  {state.get('mode') or '-':9s} "
        f"{'ENABLED' if state.get('enabled') else 'stopped':7s}  holder {state.get('holder') or 'nobody'}  "
        f"th1 {f(j.get('theta1_deg'), '6.1f')} th2 {f(j.get('theta2_deg'), '6.1f')} deg  "
        f"l3 {f(j.get('l3_m'), '5.2f')} m  tip {f(tip.get('x_m'), '.2f')} {f(tip.get('y_m'), '.2f')} "
        f"{f(tip.get('z_m'), '.2f')} m  lift {f((d.get('lift_m3s') or 0.0) * 60000, '6.1f')} l/min  "
        f"{state.get('reason') or ''}"
    )
    extra = list(state.get("alarms") or []) + list(state.get("faults") or [])
    return text + ("  | " + "; ".join(extra) if extra else "")


def run(args: argparse.Namespace) -> int:
    if args.seconds is not None and not (math.isfinite(args.seconds) and args.seconds > 0):
        raise InputError(f"--seconds {args.seconds}: expected a positive number")
    import asyncio

    url = stream_url(args.url)
    return asyncio.run(_watch(args.url, url, args.seconds, args.json))


async def _watch(shown: str, url: str, seconds: float | None, as_json: bool) -> int:
    import asyncio

    import websockets

    t_end = None if seconds is None else time.monotonic() + seconds
    try:
        ws = await websockets.connect(url, open_timeout=OPEN_TIMEOUT_S, max_size=1 << 20, compression=None)
    except websockets.exceptions.InvalidStatus as e:
        status = e.response.status_code
        why = "not an awp console" if status == 404 else f"HTTP {status}"
        raise InputError(f"{shown}: {why} (no state stream at {STATE_WS_PATH})") from None
    except websockets.exceptions.InvalidHandshake as e:
        raise InputError(
            f"{shown}: not an awp console (no websocket state stream at {STATE_WS_PATH}: {type(e).__name__})"
        ) from None
    except (TimeoutError, OSError, websockets.exceptions.WebSocketException) as e:
        reason = getattr(e, "strerror", None) or type(e).__name__
        raise InputError(f"{shown}: cannot connect ({reason}); is the console running?") from None
    first = True
    async with ws:
        while t_end is None or time.monotonic() < t_end:
            wait = SILENCE_S if t_end is None else max(0.01, min(SILENCE_S, t_end - time.monotonic()))
            try:
                raw = await asyncio.wait_for(ws.recv(), timeout=wait)
            except TimeoutError:
                if t_end is not None and time.monotonic() >= t_end:
                    break
                raise InputError(f"{shown}: no state for {SILENCE_S:.0f} s") from None
            except websockets.exceptions.ConnectionClosed:
                raise InputError(f"{shown}: the console closed the connection") from None
            try:
                state = json.loads(raw)
            except (TypeError, ValueError):
                state = None
            if not isinstance(state, dict) or state.get("kind") != KIND:
                raise InputError(f"{shown}: not an awp console (unexpected data on {STATE_WS_PATH})")
            state.pop("kind", None)
            if as_json:
                sys.stdout.write(json.dumps(state, separators=(",", ":")) + "\n")
            else:
                sys.stdout.write(
                    ("" if first else "\r") + line(state)[:200].ljust(200)
                    if sys.stdout.isatty()
                    else line(state) + "\n"
                )
            sys.stdout.flush()
            first = False
    if not as_json and sys.stdout.isatty():
        sys.stdout.write("\n")
    return 0
