"""Headless Chromium for tests and benchmarks (docs/design.md section 6), and a tiny watcher client.

Debian ``/usr/bin/chromium`` driven by the playwright PyPI package (never ``playwright install``);
a fresh user-data dir per launch. :class:`Watcher` is a bare websocket client that speaks viser's
wire format and only counts what arrives: cheap stand-ins for many watching browsers.
"""

from __future__ import annotations

import asyncio
import os
import shutil
import signal
import tempfile
import threading
import time
from contextlib import contextmanager

CHROMIUM = "/usr/bin/chromium"
ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--enable-unsafe-swiftshader",
]
VIEWPORT = {"width": 640, "height": 400}


@contextmanager
def chromium():
    """Yield a playwright browser context factory: ``new_page()`` opens a fresh page."""
    from playwright.sync_api import sync_playwright

    user_dir = tempfile.mkdtemp(prefix="awp-chromium-")
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            user_dir, executable_path=CHROMIUM, headless=True, args=ARGS, viewport=VIEWPORT
        )
        try:
            yield pw, ctx
        finally:
            ctx.close()
            shutil.rmtree(user_dir, ignore_errors=True)


@contextmanager
def chromium_browser():
    """Yield ``(pw, browser)``: one Chromium; ``new_context(viewport=VIEWPORT)`` gives each
    simulated operator its own browser context (cookies, storage, renderer process)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        try:
            yield pw, browser
        finally:
            browser.close()


def _ppid(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            return int(f.read().rsplit(b")", 1)[1].split()[1])
    except (OSError, ValueError, IndexError):
        return None


def renderer_pids(root: int | None = None) -> list[int]:
    """Chromium renderer processes descended from ``root`` (default: this process), via /proc."""
    root = os.getpid() if root is None else root
    out = []
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        pid = int(name)
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                cmd = f.read()
        except OSError:
            continue
        if b"--type=renderer" not in cmd:
            continue
        p, depth = pid, 0
        while p and p != 1 and depth < 8:
            p, depth = _ppid(p), depth + 1
            if p == root:
                out.append(pid)
                break
    return out


@contextmanager
def frozen(pids: list[int]):
    """SIGSTOP the given processes (a renderer hung by a stalled GPU driver, a frozen tab), then
    SIGCONT: the websocket stays open (the network service is in another process) while the
    page's timers and input stop."""
    stopped = []
    try:
        for pid in pids:
            try:
                os.kill(pid, signal.SIGSTOP)
                stopped.append(pid)
            except ProcessLookupError:
                pass
        yield stopped
    finally:
        for pid in stopped:
            try:
                os.kill(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass


def wait_for(pred, timeout_s: float = 20.0, poll_s: float = 0.05) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(poll_s)
    return bool(pred())


class Watcher:
    """Counts viser message windows and scene/plot updates reaching one websocket client."""

    def __init__(self, url: str):
        import viser

        self.url = url.replace("http://", "ws://")
        self.protocol = f"viser-v{viser.__version__}"
        self.windows = 0
        self.messages = 0
        self.first_s = None
        self.last_s = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=lambda: asyncio.run(self._run()), daemon=True)

    def start(self) -> Watcher:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=3.0)

    def reset_counts(self) -> None:
        self.windows = self.messages = 0
        self.first_s = self.last_s = None

    async def _run(self) -> None:
        import websockets

        async with websockets.connect(self.url, subprotocols=[self.protocol], max_size=None, compression=None) as ws:
            while not self._stop.is_set():
                try:
                    await asyncio.wait_for(ws.recv(), timeout=0.2)
                except TimeoutError:
                    continue
                now = time.monotonic()
                self.windows += 1
                self.first_s = self.first_s or now
                self.last_s = now
                self.messages += 1

    def rate_hz(self) -> float:
        if self.first_s is None or self.last_s is None or self.last_s <= self.first_s:
            return 0.0
        return (self.windows - 1) / (self.last_s - self.first_s)


_FIND_BUTTON = """(text) => {
  for (const b of document.querySelectorAll('button')) {
    if (b.textContent.trim() === text) {
      b.scrollIntoView({block: "center"});
      const s = b.getBoundingClientRect();
      if (s.width > 0) return [s.x + s.width / 2, s.y + s.height / 2]; }
  }
  return null;
}"""


def button_xy(page, text: str, timeout_s: float = 20.0) -> tuple[float, float]:
    """Centre of the viser GUI button labelled ``text`` (scrolled into view), page pixels."""
    xy = None
    t_end = time.monotonic() + timeout_s
    while xy is None and time.monotonic() < t_end:
        xy = page.evaluate(_FIND_BUTTON, text)
        if xy is None:
            time.sleep(0.1)
    if xy is None:
        raise AssertionError(f"no visible button labelled {text!r}")
    return xy[0], xy[1]


_COVER = """([text, x, y]) => {
  const e = document.elementFromPoint(x, y);
  if (e === null) return "nothing";
  const b = e.closest('button');
  if (b !== null && b.textContent.trim() === text) return null;
  return e.tagName + " '" + (e.textContent || "").trim().slice(0, 60) + "'";
}"""


def covering(page, text: str, timeout_s: float = 20.0) -> str | None:
    """What covers the centre of the button labelled ``text`` (``None``: the button is on top,
    a click there presses it)."""
    x, y = button_xy(page, text, timeout_s)
    return page.evaluate(_COVER, [text, x, y])


def press_button(page, text: str, timeout_s: float = 20.0) -> None:
    """Press and keep holding the button labelled ``text`` (its hold stream runs); release
    with ``page.mouse.up()``."""
    x, y = button_xy(page, text, timeout_s)
    page.mouse.move(x, y)
    page.mouse.down()


def click_button(page, text: str, timeout_s: float = 20.0) -> None:
    """Click a viser GUI button by its label with a real mouse click at its centre.

    Playwright's locator actionability checks take tens of seconds while software WebGL keeps the
    page busy; finding the button by script and clicking by coordinates takes milliseconds.
    """
    x, y = button_xy(page, text, timeout_s)
    page.mouse.click(x, y)
