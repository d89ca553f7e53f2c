"""The page input channel ``/awp-input`` from outside, with a real websocket client: a foreign
Origin or a wrong token is refused, a valid snapshot drives, a bad one is refused, shown and
releases everything, closing the socket stops the machine; the viser pin refuses another version."""

import asyncio
import json
import subprocess
import sys

import pytest

from awp_console.console.browser import wait_for


class ViserClient:
    """A bare viser websocket client that reports a camera (viser counts a client as connected
    from its first camera message) and drains what the server sends."""

    def __init__(self, url):
        import threading

        self.url, self.stop_flag = url.replace("http://", "ws://"), threading.Event()
        self.thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)

    async def _run(self):
        import msgspec
        import viser
        import websockets

        cam = {
            "type": "ViewerCameraMessage",
            "wxyz": [1.0, 0.0, 0.0, 0.0],
            "position": [0.0, 0.0, 5.0],
            "fov": 1.0,
            "near": 0.01,
            "far": 100.0,
            "image_height": 400,
            "image_width": 640,
            "look_at": [0.0, 0.0, 0.0],
            "up_direction": [0.0, 0.0, 1.0],
        }
        async with websockets.connect(
            self.url, subprotocols=[f"viser-v{viser.__version__}"], max_size=None, compression=None
        ) as ws:
            await ws.send(msgspec.msgpack.encode(cam))
            while not self.stop_flag.is_set():
                try:
                    await asyncio.wait_for(ws.recv(), 0.2)
                except TimeoutError:
                    pass

    def start(self):
        self.thread.start()
        return self

    def stop(self):
        self.stop_flag.set()
        self.thread.join(timeout=3)


@pytest.fixture(scope="module")
def console():
    from awp_console.config import load_machine
    from awp_console.console.app import Console, ServeOptions
    from awp_console.link import open_link

    m = load_machine("awp24")
    c = Console(m, open_link("twin", m), ServeOptions(port=0), port=0)
    c.start()
    w = ViserClient(c.url).start()  # a viser client: the route is in place and it has a token
    try:
        assert wait_for(lambda: c.channel._tokens, 30)
        yield c
    finally:
        w.stop()
        c.stop()


def _token(c):
    return next(iter(c.channel._tokens))


async def _session(url, origin, hello, messages, gap_s=0.05, hold_s=0.0):
    import websockets

    async with websockets.connect(url, origin=origin) as ws:
        await ws.send(json.dumps(hello))
        for m in messages:
            await ws.send(m if isinstance(m, str) else json.dumps(m))
            await asyncio.sleep(gap_s)
        await asyncio.sleep(hold_s)
        try:
            await asyncio.wait_for(ws.recv(), 0.5)
        except TimeoutError:
            return None
        except websockets.exceptions.ConnectionClosed as e:
            return e.rcvd.code if e.rcvd is not None else None


def _url(c):
    return c.url.replace("http://", "ws://") + "/awp-input"


def _origin(c):
    return c.url


def snap(seq, **kw):
    base = {"seq": seq, "jog": [], "enable": False, "mouse": {}, "keys": [], "pad": None, "stall_ms": 5.0}
    base.update(kw)
    return base


def test_a_foreign_origin_is_refused(console):
    """The console's Origin gate answers the handshake with 403: no snapshot ever reaches the channel."""
    import websockets

    c = console
    with pytest.raises(websockets.exceptions.InvalidStatus) as e:
        asyncio.run(_session(_url(c), "http://evil.example", {"hello": _token(c)}, [snap(1, jog=["lift up"])]))
    assert e.value.response.status_code == 403
    assert not c.jog.pressed()


def test_a_wrong_token_is_refused(console):
    c = console
    n = c.channel.refused
    code = asyncio.run(_session(_url(c), _origin(c), {"hello": "guess"}, [snap(1, jog=["lift up"])]))
    assert code == 1008 and c.channel.refused > n


def test_valid_snapshots_drive_and_a_bad_one_is_refused_shown_and_stops(console):
    c = console
    cid = c.channel._tokens[_token(c)]
    with c.lock:
        assert c.arbiter.request(cid)[0]
    moving = []

    def watch(snap_):
        if not snap_.demands.is_neutral():
            moving.append(snap_.t_s)

    c.loop.add_listener(watch)
    msgs = [snap(k, jog=["lift up"]) for k in range(1, 30)] + [snap(30, jog=["lift up"], stall_ms="soon")]
    asyncio.run(_session(_url(c), _origin(c), {"hello": _token(c)}, msgs, hold_s=0.3))
    assert moving, c.enable_state.reason  # the valid ones drove the lift
    assert wait_for(lambda: c.loop.latest.demands.is_neutral(), 5)
    assert not c.jog.pressed()
    assert any("page input refused" in f and "stall_ms" in f for f in c.page_input_faults())
    assert wait_for(lambda: "page input refused" in c.ui.alarm.content, 10)  # the banner, every browser


def test_an_oversized_message_is_refused(console):
    c = console
    n = c.channel.refused
    asyncio.run(_session(_url(c), _origin(c), {"hello": _token(c)}, ["x" * 100_000]))
    assert c.channel.refused > n


def test_closing_the_channel_while_holding_stops(console):
    c = console
    cid = c.channel._tokens[_token(c)]
    with c.lock:
        c.arbiter.request(cid)
    seen = []
    c.loop.add_listener(lambda s: seen.append(s.command.enable))
    asyncio.run(_session(_url(c), _origin(c), {"hello": _token(c)}, [snap(k, jog=["lift down"]) for k in range(1, 10)]))
    assert any(seen)
    # the socket closed with the button held: released at once, not after the deadman
    assert wait_for(lambda: not c.jog.pressed() and not c.loop.latest.command.enable, 0.4, poll_s=0.005)


def test_another_viser_version_is_refused_with_a_clear_error():
    code = (
        "import viser; viser.__version__ = '9.9.9'\n"
        "try:\n    import awp_console.console.input_channel\n"
        "except ImportError as e:\n    print(e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120).stdout
    assert "needs viser 1.1.1" in out and "9.9.9" in out
