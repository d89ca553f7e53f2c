"""Console benchmarks: update rate reaching clients, server CPU, input latency, hold-event spacing.

- console_update_hz: websocket message windows per second reaching one watcher client
  (a bare client speaking viser's protocol, :class:`awp_console.console.browser.Watcher`) while
  the boom slews (:class:`_Operator`; a frame that changes nothing visible sends no message, so
  a machine at rest reaches a watcher in a few windows a second, its plots and texts);
  console_update_hz_10_clients: the slowest of 10 watcher clients; console_display_hz (and
  _10_clients): display frames the server pushed per second over the same seconds;
- console_server_cpu_pct: CPU of this process (the server: machine loop, display, websocket)
  over ``CPU_SECONDS`` of real time with one real headless Chromium page connected, once the display
  serves it at the full 30 Hz (console_server_cpu_display_hz: the frames pushed in that window;
  a page still loading is served slower for its first ~10 s, which read 9.3 % instead of 13-15),
  the machine at rest; console_server_cpu_pct_moving: the same while the boom slews;
  console_server_cpu_machine_ref_ns and _end: the machine's own speed (bench/machine.py) just
  before and after that window, which moves the same code's figure by a third on this VM;
- console_input_latency_ms: median time from a ground-control jog button pressed in that
  Chromium page (the mouse-down dispatched) to the first changed valve demand at the server;
- console_jog_hold_interval_ms / _max_ms / console_jog_hold_late: median and longest interval
  between that button's hold heartbeats arriving at the server (the page script's worker beats
  every 50 ms), and how many were later than 150 ms (deadman: 500 ms);
- console_input_latency_knob_ms: the same for a plain mouse drag of a joystick knob (a pointer
  move on the canvas after the grab); None if none arrives in 30 s;
- console_input_latency_server_ms: from a page snapshot handed to the console (as the channel
  does) to the demand, the part the console owns;
- the keys suffixed ``_busy``: the Chromium figures again with one core busy elsewhere (a
  busy-loop subprocess), as on an ordinary loaded PC.
"""

from __future__ import annotations

import contextlib
import os
import statistics
import subprocess
import sys
import threading
import time

SECONDS = 6.0
#: the CPU windows (at rest, moving): in 6 s windows the same code read 9.1-9.8 % where 20 s
#: windows told two heads 1.4 points apart (three alternating pairs each, stop 29)
CPU_SECONDS = 20.0
LATE_S = 0.15


def _console():
    from awp_console.config import load_machine
    from awp_console.console.app import Console, ServeOptions
    from awp_console.link import open_link

    m = load_machine("awp24")
    c = Console(m, open_link("twin", m), ServeOptions(port=0), port=0)
    c.start()
    return c


@contextlib.contextmanager
def _holding(c, cid: int, name: str):
    """A browserless page ``cid`` connected and holding control (its snapshots go through
    ``c._on_page_message``, as the input channel hands them over); dropped afterwards."""
    with c.lock:
        c.arbiter.connect(cid, name)
        c.arbiter.request(cid)
    try:
        yield
    finally:
        with c.lock:
            c.page.drop(cid, time.monotonic())
            c.arbiter.disconnect(cid)
        c.quality.clear()


class _Operator:
    """A bench operator (no browser) holding control and slewing the boom at full speed (the
    left knob dragged sideways; 0.073 rad/s, the basket 20 mm a frame at 30 Hz), as page
    snapshots every 50 ms (the page's rate). Every display frame then has a change to send."""

    CID = -2

    def __init__(self, c):
        self.c = c
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="bench-operator", daemon=True)

    def __enter__(self):
        from awp_console.console.browser import wait_for

        c = self.c
        self._held = contextlib.ExitStack()
        self._held.enter_context(_holding(c, self.CID, "bench operator"))
        self._thread.start()
        wait_for(lambda: not c.loop.latest.demands.is_neutral(), 10)
        # the new holder's page had not reported yet: the display slowed (AdaptiveRate) and
        # climbs back by doublings every 2 s
        wait_for(lambda: c.rate.hz >= c.rate.max_hz, 30)
        return self

    def _run(self) -> None:
        seq, t0 = 0, time.monotonic()
        while not self._stop.is_set():
            seq += 1
            u = 0.2 if time.monotonic() - t0 < 0.3 else 0.3  # the grab (centred: engages), the drag
            self.c._on_page_message(self.CID, _snapshot(seq, {"left": [[0.2, 0.8], [u, 0.8]]}), time.monotonic())
            self._stop.wait(0.05)
        self.c._on_page_message(self.CID, _snapshot(seq + 1), time.monotonic())

    def __exit__(self, *exc) -> None:
        from awp_console.console.browser import wait_for

        self._stop.set()
        self._thread.join()
        c = self.c
        wait_for(lambda: c.loop.latest.demands.is_neutral(), 5)
        self._held.close()


def _watch(c, n: int) -> tuple[list[float], float]:
    """(windows per second at each of ``n`` watchers, display frames pushed per second at the
    server over the same time), while the boom moves (:class:`_Operator`): a frame that changes
    nothing the page shows sends no message, so a machine at rest reaches a watcher in a few
    windows a second (its plots and texts)."""
    from awp_console.console.browser import Watcher, wait_for

    ws = [Watcher(c.url).start() for _ in range(n)]
    wait_for(lambda: all(w.windows > 0 for w in ws), 20)
    with _Operator(c):
        time.sleep(1.5)  # the initial scene backlog
        for w in ws:
            w.reset_counts()
        f0, t0 = c.frames, time.monotonic()
        time.sleep(SECONDS)
        pushed = (c.frames - f0) / (time.monotonic() - t0)
        rates = [w.rate_hz() for w in ws]
    for w in ws:
        w.stop()
    return rates, pushed


def _median(v: list[float]) -> float | None:
    return round(statistics.median(v), 1) if v else None


def _snapshot(seq: int, mouse: dict | None = None) -> dict:
    return {"seq": seq, "jog": [], "enable": False, "mouse": mouse or {}, "keys": [], "pad": None, "stall_ms": 1.0}


def _server_latency(c, n: int = 20) -> dict[str, float | None]:
    """A page snapshot (knob pushed) handed to the console as the channel does -> first changed
    demand: its median and largest of ``n``. Most of it is the wait for the next 100 Hz tick, so
    the inputs arrive at phases spread over a tick (the i-th 0.37 i tick periods, mod 1, later
    than a 0.2 s rhythm): 5 inputs 0.2 s apart all met the tick at one phase, and read 8-9 ms or
    a few ms as that phase fell."""
    from awp_console.console.browser import wait_for

    cid = -1
    out, seq = [], 0
    period = c.loop.dt_s
    with _holding(c, cid, "bench"):
        for i in range(n):
            seq += 1
            c._on_page_message(cid, _snapshot(seq, {"left": [[0.2, 0.8], [0.2, 0.8]]}), time.monotonic())
            time.sleep(0.2 + period * ((0.37 * i) % 1.0))
            seq += 1
            t0 = time.monotonic()
            c._on_page_message(cid, _snapshot(seq, {"left": [[0.2, 0.8], [0.2, 0.72]]}), t0)
            if wait_for(lambda: c.last_demand_change_s > t0, 2.0, poll_s=0.001):
                out.append(1000.0 * (c.last_demand_change_s - t0))
            seq += 1
            c._on_page_message(cid, _snapshot(seq), time.monotonic())
            wait_for(lambda: c.loop.latest.demands.is_neutral(), 5)
    return {
        "console_input_latency_server_ms": _median(out),
        "console_input_latency_server_ms_max": round(max(out), 2) if out else None,
    }


def _jog_latency(c, page, n: int = 5) -> dict[str, float | None]:
    """Press 'lift up' in the page n times: mouse-down -> first changed demand; hold intervals."""
    from awp_console.console.browser import button_xy, wait_for

    holds: list[float] = []
    orig = c.jog.hold

    def hold(*a):
        holds.append(time.monotonic())
        return orig(*a)

    c.jog.hold = hold
    lat, gaps = [], []
    try:
        for _ in range(n):
            wait_for(lambda: c.loop.latest.demands.is_neutral() and not c.jog.pressed(), 10)
            time.sleep(0.5)
            x, y = button_xy(page, "lift up", 60)
            page.mouse.move(x, y)
            holds.clear()
            before = c.last_demand_change_s
            t0 = time.monotonic()
            page.mouse.down()
            if wait_for(lambda: c.last_demand_change_s > max(before, t0), 10, poll_s=0.001):
                lat.append(1000.0 * (c.last_demand_change_s - t0))
            time.sleep(1.5)
            page.mouse.up()
            gaps += [1000.0 * (b - a) for a, b in zip(holds, holds[1:])]
    finally:
        c.jog.hold = orig
    return {
        "console_input_latency_ms": _median(lat),
        "console_jog_hold_interval_ms": _median(gaps),
        "console_jog_hold_interval_max_ms": round(max(gaps), 1) if gaps else None,
        "console_jog_hold_late": sum(g > 1000 * LATE_S for g in gaps) if gaps else None,
    }


def _knob_latency(c, page, n: int = 3) -> float | None:
    """Grab the left knob with a plain mouse drag, then move: pointer move -> changed demand."""
    from awp_console.console.browser import wait_for
    from awp_console.console.panels import KNOB_SPOTS

    r = page.evaluate("""() => { let best = null;
        for (const c of document.querySelectorAll('canvas')) { const r = c.getBoundingClientRect();
          if (best === null || r.width * r.height > best.width * best.height) best = r; }
        return [best.left, best.top, best.width, best.height]; }""")
    fx, fy = KNOB_SPOTS["left"]
    x, y = r[0] + (1 + fx) / 2 * r[2], r[1] + (1 + fy) / 2 * r[3]
    lat = []
    for _ in range(n):
        page.mouse.move(x, y)
        page.mouse.down()  # the grab: centred, engages
        wait_for(lambda: c.sticks["left"].active, 10)
        before = c.last_demand_change_s
        t_move = time.monotonic()
        page.mouse.move(x, y - 30)
        if wait_for(lambda: c.last_demand_change_s > max(before, t_move), 30, poll_s=0.002):
            lat.append(1000.0 * (c.last_demand_change_s - t_move))
        page.mouse.up()
        wait_for(lambda: c.loop.latest.demands.is_neutral(), 5)
    return _median(lat)


def _settled(c, cid: int, hold_s: float = 3.0, timeout_s: float = 90.0) -> None:
    """Wait until the page ``cid`` reports its main thread (its snapshots arrive) and the display
    has served it at the full rate for ``hold_s``. Before its first report the full rate can
    show for a moment: the page then stalls as it finishes loading, the display halves its rate
    down to 2-4 Hz and climbs back over 6-8 s, inside the CPU window (seen in 3 of 6 runs)."""
    from awp_console.console.browser import wait_for

    def full_and_reporting() -> bool:
        t, _ = c._page_stall.get(cid, (-float("inf"), 0.0))
        return c.rate.hz >= c.rate.max_hz and t >= time.monotonic() - 1.0

    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        wait_for(full_and_reporting, max(0.1, deadline - time.monotonic()))
        since = time.monotonic()
        while full_and_reporting() and time.monotonic() - since < hold_s:
            time.sleep(0.1)
        if time.monotonic() - since >= hold_s:
            return


def _browser(c, suffix: str = "") -> dict[str, float | None]:
    from awp_console.console.browser import CHROMIUM, chromium, click_button, wait_for

    from . import machine  # (bench/machine.py, awp_console.bench.machine in a wheel)

    if not os.path.exists(CHROMIUM):
        return {"console_server_cpu_pct" + suffix: float("nan")}
    with chromium() as (pw, ctx):
        page = ctx.new_page()
        n0 = len(c.clients)
        page.goto(c.url)
        wait_for(lambda: len(c.clients) > n0, 60)
        cid = max(c.clients)
        # a loading page slows the display (AdaptiveRate), which then climbs back by doublings
        # every 2 s: measure at the full rate only, the rate the page is served at for good, once
        # the page draws (a page that holds no control sends no snapshots: waiting for its
        # channel to be live ran out its 60 s every time)
        page.wait_for_selector("canvas", state="attached", timeout=60_000)
        _settled(c, cid)
        time.sleep(5.0)
        ref = machine.reference_ns()  # the machine's speed just before the window
        time.sleep(1.0)
        t0, w0, f0 = time.process_time(), time.monotonic(), c.frames
        time.sleep(CPU_SECONDS)
        wall = time.monotonic() - w0
        cpu = 100.0 * (time.process_time() - t0) / wall
        cpu_hz = (c.frames - f0) / wall
        ref_end = machine.reference_ns()
        with _Operator(c):  # the same with the boom slewing: every frame sends the moved parts
            time.sleep(1.0)
            t0, w0 = time.process_time(), time.monotonic()
            time.sleep(CPU_SECONDS)
            cpu_moving = 100.0 * (time.process_time() - t0) / (time.monotonic() - w0)
        for _ in range(20):  # the access panel is built after connect: click until granted
            click_button(page, "take control", 60)
            if wait_for(lambda: c.arbiter.holder == cid, 3):
                break
        wait_for(lambda: c.page.live(cid, time.monotonic()), 30)
        out = {
            "console_server_cpu_pct": round(cpu, 1),
            "console_server_cpu_display_hz": round(cpu_hz, 2),
            "console_server_cpu_machine_ref_ns": round(ref, 1),
            "console_server_cpu_machine_ref_ns_end": round(ref_end, 1),
            "console_server_cpu_pct_moving": round(cpu_moving, 1),
            **_jog_latency(c, page),
            "console_input_latency_knob_ms": _knob_latency(c, page),
        }
        with c.lock:
            c.arbiter.release(cid)
        page.close()
        wait_for(lambda: cid not in c.clients, 20)
    return {k + suffix: v for k, v in out.items()}


def run() -> dict[str, float | None]:
    c = _console()
    try:
        rates, pushed = _watch(c, 1)
        one = rates[0]
        rates, pushed_10 = _watch(c, 10)
        ten = min(rates)
        lat_server = _server_latency(c)
        browser = _browser(c)
        busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
        try:
            one_busy = _watch(c, 1)[0][0]
            browser_busy = _browser(c, "_busy")
        finally:
            busy.kill()
            busy.wait()
    finally:
        c.stop()
    return {
        "console_update_hz": round(one, 1),
        "console_display_hz": round(pushed, 2),
        "console_display_hz_10_clients": round(pushed_10, 2),
        **browser,
        **lat_server,
        "console_update_hz_10_clients": round(ten, 1),
        "console_update_hz_busy": round(one_busy, 1),
        **browser_busy,
    }


if __name__ == "__main__":
    print(run())
