"""The console's front door: the one place that reaches into viser's websocket server (1.1.1).

viser 1.1.1 starts ``websockets.asyncio.server.serve`` in ``viser/infra/_infra.py`` with no
``origins=``, decodes every incoming message in ``_infra._message_consumer`` and applies a GUI
update to its handle *before* any callback runs (and broadcasts it to the other browsers). Five
version-pinned patch points, installed once per process (:func:`install`) and refused on any
other viser version:

1. ``_infra.websockets`` is replaced, for viser's module only, by a view of the websockets package
   whose ``asyncio.server.serve`` adds a ``process_request`` gate (Origin check: HTTP 403 before
   any viser message; ``GET /awp/state``) and a handler router (``/awp/state/ws`` is the
   read-only state stream, never a viser client). Incoming messages are capped at
   :data:`MAX_MESSAGE_BYTES` (viser's 50 MB is for renders a browser uploads; this console
   uses none).
2. ``_infra._message_consumer``: each decoded message is checked by :mod:`.guard` first; a refused
   one (or one that does not decode) never reaches viser.
3. Each server's and each client's ``_handle_incoming_message`` is wrapped: an exception in any
   GUI callback is reported to the console (which stops motion) with its traceback instead of
   dying in a forgotten asyncio task.
4. viser's own error printers for scene (drag/click) callbacks, tasks and thread-pool callbacks
   (``print_awaited_callback_error``, ``print_task_error``, ``print_threadpool_errors`` as imported
   by its modules) also report to the console.
5. ``AsyncMessageBuffer._window_loop``, each connection's sender, takes a buffer's messages as
   they come, without viser's 1/60 s wait after every window (:mod:`.send_window`).

Sites are found by the local port of the connection; a connection to a port with no site yet
(the instant between viser binding and the console registering) is refused (503).
"""

from __future__ import annotations

import asyncio
import http
import logging
import threading
import traceback
from collections.abc import Callable

from awp_console.console import guard, page_boot, send_window, state_api
from awp_console.console.access import OriginPolicy
from awp_console.errors import AwpError

log = logging.getLogger("awp_console.console.web")

VISER_VERSION = "1.1.1"
MAX_MESSAGE_BYTES = 1 << 20

_sites: dict[int, Site] = {}
_install_lock = threading.Lock()
_installed = False


class _View:
    """A module seen through ``overrides`` (every other attribute is the module's own)."""

    def __init__(self, real, **overrides):
        self.__dict__["_real"] = real
        self.__dict__.update(overrides)

    def __getattr__(self, name):
        return getattr(self._real, name)


def install() -> None:
    """Install the patch points (idempotent). Raises AwpError on another viser version."""
    global _installed
    import viser
    from viser.infra import _infra

    with _install_lock:
        if _installed:
            return
        if (
            viser.__version__ != VISER_VERSION
            or not hasattr(_infra, "_message_consumer")
            or not hasattr(_infra.WebsockMessageHandler, "_handle_incoming_message")
        ):
            raise AwpError(
                f"the console's web guard is written for viser {VISER_VERSION}, found viser "
                f"{viser.__version__}: install viser=={VISER_VERSION}"
            )
        import websockets
        import websockets.asyncio.server

        server_mod = _View(websockets.asyncio.server, serve=_serve)
        _infra.websockets = _View(websockets, asyncio=_View(websockets.asyncio, server=server_mod))
        _infra._message_consumer = _consumer
        _hook_callback_errors()
        send_window.install()
        _installed = True


def _hook_callback_errors() -> None:
    """Patch point 4: viser isolates an exception in a scene (drag/click) callback, a task or a
    thread-pool callback and only prints it; report each to the console as well."""
    from viser import _gui_api, _gui_handles, _scene_api
    from viser import _viser as viser_main

    def exc_of(x):
        if isinstance(x, BaseException):
            return x
        try:
            return None if x.cancelled() else x.exception()
        except Exception:  # noqa: BLE001
            return None

    def wrap(original):
        def report(x) -> None:
            original(x)
            exc = exc_of(x)
            if isinstance(exc, Exception):
                _callback_failed(exc)

        return report

    for mod in (_scene_api, viser_main, _gui_api, _gui_handles):
        for name in ("print_awaited_callback_error", "print_task_error", "print_threadpool_errors"):
            if hasattr(mod, name):
                setattr(mod, name, wrap(getattr(mod, name)))


def writes_may_outlive(client) -> None:
    """This browser's own handles may be written after its connection closed, without viser's
    "Queued a ... on a closed connection" warning.

    The console writes a browser's page (its plots, role line, knobs) from the display thread,
    from input callbacks and while it builds the page at connect, and a browser can leave
    between any check and the write: a page closed while it loads got the warning from the page
    build, another browser's departure from the role refresh. Such a write goes to the closed
    connection's own buffer, which viser drops with the connection; the console forgets the
    browser's handles at disconnect (``Console._on_disconnect``), so nothing accumulates.
    viser's own scope for this (``sanctioned_dead_writes``) is held for the connection's life;
    every site's connect (:meth:`Site._on_connect`) takes it, before the console's own."""
    _sanction_dead_writes(client._websock_connection.get_message_buffer())


def _sanction_dead_writes(buf) -> None:
    """Enter viser's ``sanctioned_dead_writes`` scope of ``buf`` for good (under its lock)."""
    with buf.buffer_lock:
        buf._sanctioned_dead_writes += 1


def _callback_failed(exc: Exception) -> None:
    """A callback failed somewhere in viser: the console of the running event loop (else every
    console in this process) stops motion."""
    tb = "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))
    frames = traceback.extract_tb(exc.__traceback__)
    where = (
        f"callback {frames[-1].name}() ({frames[-1].filename.rsplit('/', 1)[-1]}:{frames[-1].lineno})"
        if frames
        else "a callback"
    )
    try:
        loop = asyncio.get_running_loop()
    except RuntimeError:
        loop = None
    sites = list(_sites.values())
    mine = [s for s in sites if loop is not None and s._ws._background_event_loop is loop]
    for site in mine or sites:
        site.on_fault(None, where, tb)


def _site_of(connection) -> Site | None:
    try:
        return _sites.get(connection.local_address[1])
    except (TypeError, IndexError, OSError):
        return None


def _serve(handler, host, port, *, process_request=None, **kw):
    import websockets.asyncio.server

    inner = process_request

    def gated(connection, request):
        site = _site_of(connection)
        if site is None:
            return connection.respond(http.HTTPStatus.SERVICE_UNAVAILABLE, "console starting\n")
        response = site.process_request(connection, request)
        if response is not None:
            return response
        response = inner(connection, request) if inner is not None else None
        return site.page_response(request, response) if response is not None else None

    async def routed(connection) -> None:
        site = _site_of(connection)
        route = site.ws_route(connection.request.path) if site is not None else None
        if route is not None:
            await route(connection)
        else:
            await handler(connection)

    kw["max_size"] = MAX_MESSAGE_BYTES
    return websockets.asyncio.server.serve(routed, host, port, process_request=gated, **kw)


async def _consumer(websocket, handle_message, message_class) -> None:
    """viser's message loop, with every message checked before viser sees it."""
    while True:
        raw = await websocket.recv()
        site = _site_of(websocket)
        if site is None:
            continue
        if not isinstance(raw, bytes):
            site.refuse(websocket, "message", "a text frame (viser speaks binary msgpack)")
            continue
        try:
            message = message_class.deserialize(raw)
        except Exception as e:  # noqa: BLE001 - any malformed message: refuse, keep the loop
            site.refuse(websocket, "message", f"undecodable ({type(e).__name__}: {str(e)[:80]})")
            continue
        element, reason = site.check(websocket, message)
        if reason is not None:
            site.refuse(websocket, element, reason)
            continue
        handle_message(message)


class Site:
    """One console's gate: Origin policy, message checks, callback guard, state endpoints.

    ``state()`` -> dict (read-only state), ``on_refused(client_id, element, reason)`` and
    ``on_fault(client_id, where, traceback_text)`` are the console's hooks."""

    def __init__(
        self,
        server,
        policy: OriginPolicy,
        state: Callable[[], dict],
        on_refused: Callable[[int | None, str, str], None],
        on_fault: Callable[[int | None, str, str], None],
        display_hz: float = page_boot.DISPLAY_HZ,
    ):
        """``display_hz``: the console's display rate, which caps a software renderer's frames
        (:func:`page_boot.frame_cap_hz`)."""
        install()
        self.server, self.policy, self.state = server, policy, state
        self.on_refused, self.on_fault = on_refused, on_fault
        self.port = server.get_port()
        self._boot_tag = page_boot.boot_tag(max_hz=page_boot.frame_cap_hz(display_hz))
        self.refused = 0  # messages refused (tests)
        self.denied = 0  # handshakes refused (tests)
        self._ws = server._websock_server
        self._ws._handle_incoming_message = self._guarded(self._ws._handle_incoming_message)
        server.on_client_connect(self._on_connect)
        _sites[self.port] = self

    @property
    def event_loop(self):
        """viser's event loop (its own thread): the console's web traffic, input included."""
        return self._ws._background_event_loop

    def close(self) -> None:
        """The console is stopping (its server stops next): a callback of a browser that is
        still connecting writes to a closed server, dropped with it, without viser's warning."""
        if _sites.get(self.port) is self:
            del _sites[self.port]
        _sanction_dead_writes(self._ws.get_message_buffer())  # the broadcast buffer

    async def _on_connect(self, client) -> None:
        conn = client._websock_connection
        conn._handle_incoming_message = self._guarded(conn._handle_incoming_message)
        writes_may_outlive(client)  # the page may close while the console builds it, or any time after

    # -- handshake and HTTP -------------------------------------------------------------
    def process_request(self, connection, request):
        path = request.path.partition("?")[0]
        upgrade = request.headers.get("Upgrade", "").lower() == "websocket"
        if not upgrade and path != state_api.STATE_PATH:
            return None  # viser's static files
        origin = request.headers.get("Origin")
        ok, why = self.policy.check(origin)
        if not ok:
            self.denied += 1
            log.warning("refused %s %s from %s: %s", "websocket" if upgrade else "GET", path, _peer(connection), why)
            return connection.respond(http.HTTPStatus.FORBIDDEN, f"awp-console: {why}\n")
        if upgrade:
            return None
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        body = state_api.encode(self.state())
        return Response(
            http.HTTPStatus.OK,
            "OK",
            Headers(
                {"Content-Type": "application/json", "Content-Length": str(len(body)), "Cache-Control": "no-store"}
            ),
            body,
        )

    def page_response(self, request, response):
        """viser's static file response; its page gets the boot script (:mod:`page_boot`)."""
        path = request.path.partition("?")[0]
        if path in ("/", "/index.html"):
            return page_boot.rewrite_response(response, self._boot_tag)
        return response

    def ws_route(self, path: str):
        return self._stream if path.partition("?")[0] == state_api.STATE_WS_PATH else None

    async def _stream(self, connection) -> None:
        """The read-only state at :data:`state_api.STREAM_HZ`; whatever the client sends is ignored."""
        import websockets

        period = 1.0 / state_api.STREAM_HZ
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        reader = asyncio.ensure_future(_drain(connection))
        try:
            while not reader.done():
                await connection.send(state_api.encode(self.state()).decode("utf-8"))
                next_t += period
                await asyncio.sleep(max(0.0, next_t - loop.time()))
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            reader.cancel()

    # -- messages -------------------------------------------------------------------------
    def client_id(self, websocket) -> int | None:
        for cid, conn in list(self._ws._live_connections.items()):
            if conn is websocket:
                return cid
        return None

    def address(self, client_id: int) -> str:
        conn = self._ws._live_connections.get(client_id)
        return "unknown" if conn is None else _peer(conn)

    def _handle(self, client_id: int | None, uuid: str):
        h = self.server.gui._gui_input_handle_from_uuid.get(uuid)
        if h is None and client_id is not None:
            client = self.server.get_clients().get(client_id)
            if client is not None:
                h = client.gui._gui_input_handle_from_uuid.get(uuid)
        return h

    def check(self, websocket, message) -> tuple[str, str | None]:
        """(element name, refusal reason or None)."""
        from viser import _messages

        if isinstance(message, _messages.GuiUpdateMessage):
            handle = self._handle(self.client_id(websocket), message.uuid) if isinstance(message.uuid, str) else None
            if handle is None:
                return "GUI", guard.check_values(message)
            return guard.element_name(handle), guard.check_gui_update(handle, message.updates)
        name = getattr(message, "name", None)
        element = name if isinstance(name, str) and len(name) < 80 else type(message).__name__
        return element, guard.check_values(message)

    def refuse(self, websocket, element: str, reason: str) -> None:
        self.refused += 1
        self.on_refused(self.client_id(websocket), element, reason)

    def _guarded(self, dispatch):
        async def run(client_id, message) -> None:
            try:
                await dispatch(client_id, message)
            except Exception:  # noqa: BLE001 - any callback failure: the console stops motion
                self.on_fault(client_id, self._describe(client_id, message), traceback.format_exc())

        return run

    def _describe(self, client_id, message) -> str:
        uuid = getattr(message, "uuid", None)
        handle = self._handle(client_id, uuid) if isinstance(uuid, str) else None
        if handle is not None:
            return f"GUI element {guard.element_name(handle)!r}"
        name = getattr(message, "name", None)
        return f"{type(message).__name__}" + (f" on {name!r}" if isinstance(name, str) else "")


async def _drain(connection) -> None:
    """Read (and drop) whatever a state client sends; returns when the connection closes."""
    import websockets

    try:
        async for _ in connection:
            pass
    except websockets.exceptions.ConnectionClosed:
        pass


def _peer(connection) -> str:
    try:
        addr = connection.remote_address
        return str(addr[0])
    except (TypeError, IndexError, OSError, AttributeError):
        return "unknown"
