"""Lightweight browser stand-ins for the classroom bench: one websocket per station, each
registering as a viser client (its first camera message, as a browser's page sends) and counting
the message windows that reach it, and reporting its stall over the console's input channel as
the page script does (a page that never reports counts as still loading and gets the slowest
display rate). Runs in its own process (browsers are not in the server's
process): ``python -m awp_console.bench.classroom_watch URL...`` prints "ready" once every
client is registered; a "reset" line on stdin zeroes the counts, a "report" line prints one JSON
line {url: windows per second since the reset} and exits.
"""

from __future__ import annotations

import asyncio
import json
import re
import sys
import time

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


class Count:
    def __init__(self):
        self.windows = 0
        self.since_s = time.monotonic()

    def reset(self) -> None:
        self.windows, self.since_s = 0, time.monotonic()

    def hz(self) -> float:
        return self.windows / max(time.monotonic() - self.since_s, 1e-9)


#: the console's page script carries its input-channel token in its config (input_channel.py)
TOKEN = re.compile(rb'"token": "([A-Za-z0-9_\-]+)"')
REPORT_PERIOD_S = 0.1  # the page script's report period (about that of SEND_PERIOD_S)


ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"


def window_bytes(raw: bytes) -> bytes:
    """A viser message window's msgpack bytes (viser 1.1.1 sends it zstd-compressed after a
    length header; an uncompressed one is returned as it is)."""
    i = raw.find(ZSTD_MAGIC)
    if i < 0 or i > 32:
        return raw
    import zstandard

    return zstandard.ZstdDecompressor().decompressobj().decompress(raw[i:])


async def report(url: str, token: str) -> None:
    """What the page script does for the display pace: report this client's main-thread stall
    (here: how late this event loop wakes for its report) over the console's input channel."""
    import websockets
    from websockets.typing import Origin

    from awp_console.console.input_channel import PATH

    ws_url = url.replace("http://", "ws://") + PATH
    async with websockets.connect(ws_url, origin=Origin(url), compression=None) as ws:
        await ws.send(json.dumps({"hello": token}))
        seq, due = 0, time.monotonic()
        while True:
            stall_ms = max(0.0, 1000 * (time.monotonic() - due))
            await ws.send(json.dumps({"seq": seq, "stall_ms": round(stall_ms, 1)}))
            seq += 1
            due += REPORT_PERIOD_S
            await asyncio.sleep(max(0.0, due - time.monotonic()))


async def watch(url: str, count: Count, ready: asyncio.Event) -> None:
    import msgspec
    import viser
    import websockets
    from websockets.typing import Subprotocol

    ws_url = url.replace("http://", "ws://")
    reporter = None
    async with websockets.connect(
        ws_url, subprotocols=[Subprotocol(f"viser-v{viser.__version__}")], max_size=None, compression=None
    ) as ws:
        await ws.send(msgspec.msgpack.encode(CAMERA))
        ready.set()
        async for raw in ws:
            count.windows += 1
            if reporter is None and isinstance(raw, bytes):
                m = TOKEN.search(window_bytes(raw))
                if m is not None:
                    reporter = asyncio.create_task(report(url, m.group(1).decode()))


async def main(urls: list[str]) -> None:
    counts = {u: Count() for u in urls}
    readies = [asyncio.Event() for _ in urls]
    tasks = [asyncio.create_task(watch(u, counts[u], r)) for u, r in zip(urls, readies)]
    await asyncio.wait_for(asyncio.gather(*(r.wait() for r in readies)), 60)
    print("ready", flush=True)
    loop = asyncio.get_running_loop()
    while True:
        line = (await loop.run_in_executor(None, sys.stdin.readline)).strip()
        if line == "reset":
            for c in counts.values():
                c.reset()
        elif line in ("report", ""):
            print(json.dumps({u: round(c.hz(), 2) for u, c in counts.items()}), flush=True)
            break
    for t in tasks:
        t.cancel()


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1:]))
