"""The page input script and its channel: a small script served with the page (``static/awp_input.js``)
and the WebSocket endpoint ``/awp-input`` on the console's own port that receives its snapshots.

viser 1.1.1 has no hook for either, so this module (and only this one) reaches into it:
the script goes to each browser as viser's ``RunJavascriptMessage`` (one per client, carrying a
fresh secret token that binds the channel to that viser client), and the endpoint is a route
in front of viser's websocket handler (``ServerConnection.server.handler`` of websockets). The
version is pinned: another viser refuses to import with a clear error.

Snapshots are parsed by :func:`awp_console.console.page_input.parse`; a bad one is refused and
logged and counts as silence (the deadman runs), never an exception in viser's loop.

The channel tells each page whether it holds control (``{"fast": true|false}``, once after its
hello and again with the answer to the first snapshot after a change): the holder's worker sends
every period, a watching page's only every idle period unless something is held on it or its
main thread stalls (``awp_input.js``; :data:`awp_console.console.page_input.IDLE_SEND_PERIOD_S`).
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import threading
import time
from collections.abc import Callable
from pathlib import Path
from urllib.parse import urlsplit

import viser
from viser import _messages

from awp_console.errors import InputError

VISER_VERSION = "1.1.1"
if viser.__version__ != VISER_VERSION:
    raise ImportError(
        f"awp_console.console.input_channel needs viser {VISER_VERSION} (it injects the page "
        f"input script through viser internals); installed: viser {viser.__version__}"
    )

PATH = "/awp-input"
SCRIPT = Path(__file__).with_name("static") / "awp_input.js"
HELLO_TIMEOUT_S = 5.0
log = logging.getLogger(__name__)


def script_source(config: dict) -> str:
    """The page script with its configuration filled in."""
    return SCRIPT.read_text(encoding="utf-8").replace("__AWP_CONFIG__", json.dumps(config))


def same_origin(origin: str | None, host: str | None) -> bool:
    """A browser's Origin names the page's own host:port (what the script sends)."""
    if origin is None or host is None:
        return False
    return urlsplit(origin).netloc.lower() == host.lower()


class InputChannel:
    """``on_message(client_id, obj, t_s)`` gets each decoded snapshot (viser's event loop);
    ``on_close(client_id, t_s)`` when a client's channel closes; ``on_error(client_id, text)``
    when a message is refused; ``holds(client_id)``: that client holds control (its page sends
    at the full rate; None: every page does)."""

    def __init__(
        self,
        server,
        config: dict,
        on_message: Callable,
        on_close: Callable,
        on_error: Callable,
        max_bytes: int,
        holds: Callable[[int], bool] | None = None,
    ):
        self.server, self.config = server, dict(config, path=PATH)
        self.on_message, self.on_close, self.on_error = on_message, on_close, on_error
        self.holds = holds
        self.max_bytes = max_bytes
        self._tokens: dict[str, int] = {}
        self._lock = threading.Lock()
        self.refused = 0

    # -- per viser client ----------------------------------------------------------------
    def attach(self, client) -> None:
        """Route the endpoint (once) and send this browser the script with its own token."""
        self._install_route(client.client_id)
        token = secrets.token_urlsafe(24)
        with self._lock:
            self._tokens[token] = client.client_id
        src = script_source(dict(self.config, token=token))
        client._websock_connection.queue_message(_messages.RunJavascriptMessage(source=src))

    def detach(self, client_id: int) -> None:
        with self._lock:
            for t in [t for t, c in self._tokens.items() if c == client_id]:
                del self._tokens[t]

    def _install_route(self, client_id: int) -> None:
        conn = self.server._websock_server._live_connections.get(client_id)
        if conn is None:
            raise RuntimeError(f"viser client {client_id} has no live websocket connection")
        ws_server = conn.server
        if getattr(ws_server.handler, "awp_input_route", False):
            return
        viser_handler = ws_server.handler

        async def route(connection) -> None:
            req = connection.request
            if req is not None and req.path.partition("?")[0] == PATH:
                await self._serve(connection)
            else:
                await viser_handler(connection)

        route.awp_input_route = True
        ws_server.handler = route

    # -- the endpoint --------------------------------------------------------------------
    async def _serve(self, connection) -> None:
        headers = connection.request.headers
        if not same_origin(headers.get("Origin"), headers.get("Host")):
            self._refuse(None, f"origin {headers.get('Origin')!r} is not this console ({headers.get('Host')!r})")
            await connection.close(1008, "origin")
            return
        try:
            hello = json.loads(await asyncio.wait_for(connection.recv(), HELLO_TIMEOUT_S))
            token = hello.get("hello") if isinstance(hello, dict) else None
        except (TimeoutError, ValueError, TypeError):
            token = None
        except Exception:  # noqa: BLE001 - closed before saying hello
            return
        with self._lock:
            cid = self._tokens.get(token) if isinstance(token, str) else None
        if cid is None:
            self._refuse(None, "unknown token")
            await connection.close(1008, "token")
            return
        told: bool | None = None  # what this page was told of its rate
        try:
            told = await self._tell_rate(connection, cid, told)
            async for raw in connection:
                now = time.monotonic()
                if not isinstance(raw, str) or len(raw) > self.max_bytes:
                    self._refuse(cid, f"message of {len(raw)} bytes (text up to {self.max_bytes})")
                    continue
                try:
                    obj = json.loads(raw)
                except ValueError as e:
                    self._refuse(cid, f"not JSON: {e}")
                    continue
                try:
                    self.on_message(cid, obj, now)
                except InputError as e:
                    self._refuse(cid, str(e))
                except Exception as e:  # noqa: BLE001 - a bug between input and command: stop, show
                    log.exception("page input from browser %s failed", cid)
                    self._refuse(cid, f"internal error {type(e).__name__}: {e}")
                told = await self._tell_rate(connection, cid, told)
        except Exception:  # noqa: BLE001 - the socket went away; the close below releases
            pass
        finally:
            self.on_close(cid, time.monotonic())

    async def _tell_rate(self, connection, cid: int, told: bool | None) -> bool:
        """Tell the page whether it sends at the full rate, if that changed; what it was told."""
        fast = True if self.holds is None else bool(self.holds(cid))
        if fast != told:
            await connection.send(json.dumps({"fast": fast}))
        return fast

    def _refuse(self, cid: int | None, text: str) -> None:
        self.refused += 1
        log.warning("page input refused (browser %s): %s", cid, text)
        try:
            self.on_error(cid, text)
        except Exception:  # noqa: BLE001
            log.exception("page input error handler failed")
