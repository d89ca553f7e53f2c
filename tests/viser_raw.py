"""A raw websocket client that speaks viser 1.1.1's wire format (msgpack dicts with a ``type``),
for attack tests: it sends what a hostile or broken browser could send, nothing more."""

from __future__ import annotations

import asyncio
import threading

import msgspec

CAMERA = {
    "type": "ViewerCameraMessage",
    "wxyz": [1.0, 0.0, 0.0, 0.0],
    "position": [-9.0, -17.0, 9.0],
    "fov": 0.87,
    "near": 0.01,
    "far": 1000.0,
    "image_height": 400,
    "image_width": 640,
    "look_at": [7.0, 0.0, 3.0],
    "up_direction": [0.0, 0.0, 1.0],
}


class RawClient:
    """Run in its own thread with its own asyncio loop; ``send(dict)`` from the test thread."""

    def __init__(self, url: str, origin: str | None = None):
        import viser

        self.url = url.replace("http://", "ws://")
        self.origin = origin
        self.protocol = f"viser-v{viser.__version__}"
        self.received = 0
        self.error: BaseException | None = None
        self._loop = asyncio.new_event_loop()
        self._ws = None
        self._ready = threading.Event()
        self._thread = threading.Thread(target=self._loop.run_forever, daemon=True)
        self._thread.start()

    def connect(self, timeout_s: float = 10.0) -> RawClient:
        try:
            asyncio.run_coroutine_threadsafe(self._connect(), self._loop).result(timeout_s)
        except BaseException:
            self.close()  # a refused client leaves no loop thread behind
            raise
        return self

    async def _connect(self) -> None:
        import websockets

        kw = {"origin": self.origin} if self.origin is not None else {}
        self._ws = await websockets.connect(
            self.url, subprotocols=[self.protocol], max_size=None, compression=None, **kw
        )
        self._loop.create_task(self._read())
        # viser registers a client (runs the connect callbacks) on its first camera message
        await self._ws.send(msgspec.msgpack.encode(CAMERA))

    async def _read(self) -> None:
        try:
            async for _ in self._ws:
                self.received += 1
        except Exception as e:  # noqa: BLE001
            self.error = e

    def send(self, message: dict) -> None:
        self.send_raw(msgspec.msgpack.encode(message))

    def send_raw(self, raw) -> None:
        asyncio.run_coroutine_threadsafe(self._ws.send(raw), self._loop).result(5.0)

    # viser messages a browser sends
    def gui_update(self, uuid: str, **updates) -> None:
        self.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": updates})

    def click(self, uuid: str) -> None:
        self.gui_update(uuid, value=True)

    def hold(self, uuid: str, frequency: float = 20.0) -> None:
        self.send({"type": "GuiButtonHoldMessage", "uuid": uuid, "frequency": frequency})

    def close(self) -> None:
        if self._ws is not None:
            try:
                asyncio.run_coroutine_threadsafe(self._ws.close(), self._loop).result(5.0)
            except Exception:  # noqa: BLE001
                pass
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=3.0)


class Holder:
    """Keeps a jog button held from a raw client: hold messages at ``hz`` in a thread."""

    def __init__(self, client: RawClient, uuid: str, hz: float = 20.0):
        self.client, self.uuid, self.hz = client, uuid, hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> Holder:
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.client.hold(self.uuid)
            except Exception:  # noqa: BLE001 - the socket went away: the hold ends
                return
            self._stop.wait(1.0 / self.hz)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
