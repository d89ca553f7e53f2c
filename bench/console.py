"""Console benchmarks: update rate reaching clients, server CPU, input latency.

- console_update_hz: websocket message windows per second reaching one watcher client
  (a bare client speaking viser's protocol, :class:`awp_console.console.browser.Watcher`);
- console_server_cpu_pct: CPU of this process (the server: machine loop, display, websocket)
  over ``SECONDS`` of real time with one real headless Chromium page connected;
- console_input_latency_ms: median time from a ground-control jog button pressed in that
  Chromium page (the mouse-down dispatched) to the first changed valve demand at the server: the
  product's robust input path (hold-to-run GUI buttons);
- console_jog_hold_interval_ms: median interval between that button's hold events (heartbeats)
  arriving at the server, and console_jog_hold_interval_max_ms the longest (deadman: 500 ms);
- console_input_latency_knob_ms: the same for a Shift+drag of a joystick knob (a pointer move
  on the canvas); headless software-WebGL Chromium on 2 cores delivers pointer moves late, so
  this can be None if none arrives in 30 s;
- console_input_latency_server_ms: from a drag event handed to the console (as viser's
  callback does) to the demand, the part the console owns;
- console_update_hz_10_clients: the slowest of 10 watcher clients.
"""

from __future__ import annotations

import os
import statistics
import time

SECONDS = 6.0


def _console():
    from awp_console.config import load_machine
    from awp_console.console.app import Console, ServeOptions
    from awp_console.link import open_link

    m = load_machine("awp24")
    c = Console(m, open_link("twin", m), ServeOptions(port=0), port=0)
    c.start()
    return c


def _watch(c, n: int) -> list[float]:
    from awp_console.console.browser import Watcher, wait_for

    ws = [Watcher(c.url).start() for _ in range(n)]
    wait_for(lambda: len(c.clients) >= n, 20)
    time.sleep(1.5)  # the initial scene backlog
    for w in ws:
        w.reset_counts()
    time.sleep(SECONDS)
    rates = [w.rate_hz() for w in ws]
    for w in ws:
        w.stop()
    return rates


def _median(v: list[float]) -> float | None:
    return round(statistics.median(v), 1) if v else None


def _server_latency(c, n: int = 5) -> float | None:
    """A drag event handed to the console as viser hands it -> the first changed valve demand."""
    from awp_console.console.browser import wait_for

    cid = -1
    c.arbiter.connect(cid, "bench")
    c.arbiter.request(cid)
    s, out = c.sticks["left"], []
    for _ in range(n):
        with c.lock:
            s.drag("start", cid, (0.5, 0.5), time.monotonic(), trigger=True)
            c.arbiter.stick_event(cid, time.monotonic(), True, True)
        time.sleep(0.2)
        t0 = time.monotonic()
        with c.lock:
            s.drag("update", cid, (0.5, 0.42), t0, trigger=True)
            c.arbiter.stick_event(cid, t0, True)
        if wait_for(lambda: c.last_demand_change_s > t0, 2.0, poll_s=0.001):
            out.append(1000.0 * (c.last_demand_change_s - t0))
        with c.lock:
            s.drag("end", cid, (0.5, 0.42), time.monotonic())
            c.arbiter.stick_event(cid, time.monotonic(), False)
        wait_for(lambda: c.loop.latest.demands.is_neutral(), 5)
    c.arbiter.disconnect(cid)
    return _median(out)


def _jog_latency(c, page, n: int = 5) -> tuple[float | None, float | None, float | None]:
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
            x, y = button_xy(page, "lift up")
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
    return _median(lat), _median(gaps), (round(max(gaps), 1) if gaps else None)


def _browser_cpu_and_latency(c) -> dict[str, float | None]:
    from awp_console.console.browser import CHROMIUM, VIEWPORT, chromium, click_button, wait_for
    from awp_console.console.panels import KNOB_SPOTS

    if not os.path.exists(CHROMIUM):
        return {"console_server_cpu_pct": float("nan")}
    with chromium() as (pw, ctx):
        page = ctx.new_page()
        page.goto(c.url)
        wait_for(lambda: len(c.clients) >= 1, 40)
        time.sleep(2.0)
        t0, w0 = time.process_time(), time.monotonic()
        time.sleep(SECONDS)
        cpu = 100.0 * (time.process_time() - t0) / (time.monotonic() - w0)
        for _ in range(20):  # the access panel is built after connect: click until granted
            click_button(page, "take control")
            if wait_for(lambda: c.arbiter.holder is not None, 3):
                break
        jog, hold_ms, hold_max_ms = _jog_latency(c, page)
        fx, fy = KNOB_SPOTS["left"]
        x, y = (1 + fx) / 2 * VIEWPORT["width"], (1 + fy) / 2 * VIEWPORT["height"]
        lat = []
        for _ in range(3):
            page.keyboard.down("Shift")
            page.mouse.move(x, y)
            page.mouse.down()
            page.mouse.move(x, y - 4)  # start the drag (engages the trigger at centre)
            wait_for(lambda: c.sticks["left"].active, 10)
            before = c.last_demand_change_s
            t_move = time.monotonic()
            page.mouse.move(x, y - 30)
            if wait_for(lambda: c.last_demand_change_s > max(before, t_move), 30, poll_s=0.002):
                lat.append(1000.0 * (c.last_demand_change_s - t_move))
            page.mouse.up()
            page.keyboard.up("Shift")
            wait_for(lambda: c.loop.latest.demands.is_neutral(), 5)
        return {"console_server_cpu_pct": round(cpu, 1), "console_input_latency_ms": jog,
                "console_jog_hold_interval_ms": hold_ms, "console_jog_hold_interval_max_ms": hold_max_ms,
                "console_input_latency_knob_ms": _median(lat)}


def run() -> dict[str, float]:
    c = _console()
    try:
        one = _watch(c, 1)[0]
        ten = min(_watch(c, 10))
        lat_server = _server_latency(c)
        browser = _browser_cpu_and_latency(c)
    finally:
        c.stop()
    return {"console_update_hz": round(one, 1), **browser, "console_input_latency_server_ms": lat_server,
            "console_update_hz_10_clients": round(ten, 1)}


if __name__ == "__main__":
    print(run())
