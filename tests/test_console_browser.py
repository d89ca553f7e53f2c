"""The console in real headless Chromium (docs/design.md sections 6 and 7): every safety behaviour of
issue 4 item 6, driven through the browser, none of them xfail.

Input goes through the ground-control jog panel (hold-to-run GUI buttons: viser's ``on_hold``
stream is the heartbeat, ``on_click`` on release). On this machine class (2 cores, software WebGL)
canvas pointer moves reach the server 0.4-30 s late, GUI button holds every ~0.1-0.3 s; one
Shift+drag test checks only that a drag eventually reaches the stick at the server.

Everything is checked on the server side (viser's websocket lives in a web worker) with
``wait_for`` timeouts, never fixed sleeps as assertions. Two browser contexts: the operator and a
watcher. Screenshots go to tests/artifacts/ for a person to look at.
"""

import io
import math
import os
import time
from pathlib import Path

import pytest

from awp_console.console.browser import (CHROMIUM, VIEWPORT, chromium_browser, click_button, frozen,
                                         press_button, renderer_pids, wait_for)
from awp_console.console.panels import KNOB_SPOTS

pytestmark = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="Debian chromium not installed")
ART = Path(__file__).parent / "artifacts"
DEG = math.radians(1.0)


class Env:
    def __init__(self, c, browser):
        self.c, self.browser = c, browser
        self.op = self.open_page()  # the operator
        self.op_id = self.newest_client()
        self.watcher = None
        self.watcher_id = None
        self.losses = 0  # presses lost to a stalled hold stream (reported, not failed)

    def open_page(self):
        n = len(self.c.clients)
        page = self.browser.new_context(viewport=VIEWPORT).new_page()
        page.goto(self.c.url)
        assert wait_for(lambda: len(self.c.clients) > n, 40), "browser did not connect"
        return page

    def newest_client(self):
        return max(self.c.clients)

    # -- server-side views ----------------------------------------------------------------
    @property
    def st(self):
        return self.c.loop.latest.status

    def neutral(self):
        return self.c.loop.latest.demands.is_neutral()

    def take_control(self, page, cid):
        """Click 'take control' until the server grants it (the panel is built after connect)."""
        t_end = time.monotonic() + 60
        while self.c.arbiter.holder != cid and time.monotonic() < t_end:
            click_button(page, "take control")
            wait_for(lambda: self.c.arbiter.holder == cid, 3)
        assert self.c.arbiter.holder == cid

    def drive(self, page, label, pred, timeout_s=20.0):
        """Hold the jog button ``label`` until ``pred()`` holds, as an operator would: if the
        hold stream stalls past the deadman (a loaded 2-core machine can), the press is lost and
        the boom stops; release and press again. Returns with the button still held."""
        t_end = time.monotonic() + timeout_s
        press_button(page, label)
        while time.monotonic() < t_end:
            if wait_for(lambda: pred() or self.c.jog.lost(), min(1.0, max(0.0, t_end - time.monotonic()))):
                if pred():
                    return True
                self.losses += 1
                page.mouse.up()
                wait_for(lambda: not self.c.jog.pressed(), 5)
                press_button(page, label)
        return pred()

    def text(self, page):
        return page.evaluate("() => document.body.innerText")

    def settle(self):
        """Back to rest: nothing pressed, demands neutral, joints still."""
        for p in (self.op, self.watcher):
            if p is not None and not p.is_closed():
                p.mouse.up()
        assert wait_for(self.neutral, 10)
        assert wait_for(self.still, 10)

    def still(self, window_s=0.3):
        """No joint drifts more than sensor noise over ``window_s`` and the demands are neutral."""
        j0 = self.st.joints
        time.sleep(window_s)
        j1 = self.st.joints
        tol = (0.1 * DEG, 0.1 * DEG, 0.005, 0.1 * DEG)
        return all(abs(a - b) < t for a, b, t in zip(j0, j1, tol)) and self.neutral()


@pytest.fixture(scope="module")
def env():
    from awp_console.config import load_machine
    from awp_console.console.app import Console, ServeOptions
    from awp_console.link import open_link

    m = load_machine("awp24")
    # 2 Hz display: software WebGL on a 2-core machine keeps the page's timers (the hold stream)
    # at ~10 Hz only when the server sends few frames; the machine loop still runs at 100 Hz
    c = Console(m, open_link("twin", m), ServeOptions(port=0), port=0, display_hz=2.0)
    c.start()
    try:
        with chromium_browser() as (pw, browser):
            e = Env(c, browser)
            yield e
    finally:
        c.stop()


def test_page_renders_the_model_and_plots_get_data(env):
    c = env.c
    assert wait_for(lambda: c.frames > 6 and len(c.ui.plot_accel.data[0]) > 100, 20)
    ART.mkdir(exist_ok=True)
    png = env.op.screenshot(path=str(ART / "console.png"))
    from matplotlib.image import imread

    img = imread(io.BytesIO(png))
    canvas = img[: int(img.shape[0] * 0.9), : int(img.shape[1] * 0.45), :3]
    assert canvas.std() > 0.05, "the 3D view looks blank"


def test_one_browser_holds_control_a_second_watches_read_only(env):
    c = env.c
    env.take_control(env.op, env.op_id)
    env.watcher = env.open_page()
    env.watcher_id = env.newest_client()
    holder = c.arbiter.holder_name()
    # the watcher sees who holds control, in its own page
    assert wait_for(lambda: f"control: {holder}" in env.text(env.watcher), 30), env.text(env.watcher)[:400]
    click_button(env.watcher, "take control")
    e0 = env.st.joints
    press_button(env.watcher, "lift up")  # a watcher's jog does nothing
    assert not wait_for(lambda: c.jog.pressed() or not env.neutral(), 2.0)
    env.watcher.mouse.up()
    assert c.arbiter.holder == env.op_id
    assert abs(env.st.joints.theta2 - e0.theta2) < 0.05 * DEG
    env.watcher.screenshot(path=str(ART / "console_watcher.png"))


def test_jog_lift_open_loop_moves_the_boom_and_release_stops_it(env):
    c = env.c
    env.settle()
    e0 = env.st.joints.theta2
    # lift flow demand positive (raise) and the elevation grows
    assert env.drive(env.op, "lift up", lambda: env.st.u[1] > 0 and env.st.joints.theta2 - e0 > 1.0 * DEG), \
        c.enable_state.reason
    env.op.mouse.up()
    t_up = time.monotonic()
    assert wait_for(env.neutral, 3)  # release: flows ramp to zero (ramp + shaper delay)
    assert time.monotonic() - t_up < 3
    assert wait_for(env.still, 5)
    # the other way round, and a second function: slew left turns theta1 positive
    t0 = env.st.joints.theta1
    assert env.drive(env.op, "slew left", lambda: env.st.joints.theta1 - t0 > 1.0 * DEG), c.enable_state.reason
    env.op.mouse.up()
    assert wait_for(env.neutral, 3)


def test_cartesian_jog_moves_the_tip(env):
    c = env.c
    env.settle()
    c.ui.mode.value = "cartesian"
    # the buttons are relabelled in the browser
    assert wait_for(lambda: "+z up" in env.text(env.op), 20)
    z0, x0 = env.st.tip.z, env.st.tip.x
    assert env.drive(env.op, "+z up", lambda: env.st.tip.z - z0 > 0.2), c.enable_state.reason
    env.op.mouse.up()
    assert wait_for(env.neutral, 3)
    assert abs(env.st.tip.x - x0) < 0.15  # straight up: x held by the closed loop
    c.ui.mode.value = "open_loop"
    assert wait_for(lambda: "lift up" in env.text(env.op), 20)


def test_estop_latches_and_only_the_holder_resets(env):
    c = env.c
    env.settle()
    click_button(env.op, "E-STOP")
    assert wait_for(lambda: env.st.estop_latched, 5)
    assert wait_for(lambda: "E-STOP LATCHED" in env.text(env.op), 20)  # the red banner
    e0 = env.st.joints.theta2
    press_button(env.op, "lift up")
    assert not wait_for(lambda: not env.neutral(), 1.5)  # latched: no motion while held
    env.op.mouse.up()
    assert "e-stop" in c.enable_state.reason and abs(env.st.joints.theta2 - e0) < 0.05 * DEG
    click_button(env.watcher, "reset e-stop / faults")  # a watcher cannot reset
    assert not wait_for(lambda: not env.st.estop_latched, 1.5)
    click_button(env.op, "reset e-stop / faults")
    assert wait_for(lambda: not env.st.estop_latched, 5)
    # after the reset a fresh press drives again
    assert env.drive(env.op, "lift up", lambda: not env.neutral()), c.enable_state.reason
    env.op.mouse.up()
    assert wait_for(env.neutral, 3)


def test_overload_stops_motion_and_shows_the_alarm(env):
    c = env.c
    env.settle()
    rated = c.m.rated_payload_kg
    assert c.ui.payload.max == pytest.approx(1.2 * rated)
    c.ui.payload.value = round(1.2 * rated)  # the slider's end: 120 % (trainable overload)
    assert wait_for(lambda: any("overload" in a for a in env.st.alarms), 5)
    assert wait_for(lambda: "ALARM: overload" in env.text(env.op), 20)
    press_button(env.op, "lift up")
    assert not wait_for(lambda: not env.neutral(), 1.5)  # the controller stops motion
    env.op.mouse.up()
    c.ui.payload.value = rated
    assert wait_for(lambda: not env.st.alarms, 5)
    assert wait_for(lambda: "ALARM" not in env.text(env.op), 20)


def test_frozen_renderer_loses_the_heartbeat_and_the_machine_stops(env):
    """Hold a jog button, then SIGSTOP the renderers: the websocket stays open but the hold
    stream stops, so the server disengages within the 0.5 s deadman (+ one hold period)."""
    c = env.c
    env.settle()
    assert env.drive(env.op, "lift up", lambda: c.enable_state.enabled and not env.neutral()), c.enable_state.reason
    pids = renderer_pids()
    assert pids, "no Chromium renderer processes found"
    with frozen(pids):
        t0 = time.monotonic()
        assert wait_for(lambda: not c.enable_state.enabled, 3, poll_s=0.005)
        dt = time.monotonic() - t0
        assert "heartbeat" in c.enable_state.reason
        assert wait_for(env.neutral, 3)  # flows ramped to zero
        assert env.op_id in c.clients and c.arbiter.holder == env.op_id  # the websocket stayed open
    assert dt < 1.0, f"disengaged {dt:.2f} s after the renderer froze"
    # the stream resumes (the button is still down): the press is lost, the boom stays stopped
    n0 = c.frames
    assert wait_for(lambda: c.frames > n0 and c.jog.lost(), 10)
    assert not wait_for(lambda: not env.neutral(), 1.0)
    env.op.mouse.up()
    assert wait_for(lambda: not c.jog.pressed(), 10)
    assert wait_for(lambda: c.enable_state.reason == "enable released", 5)


def test_closing_the_tab_stops_the_machine_and_frees_control(env):
    c = env.c
    env.settle()
    assert env.drive(env.op, "lift up", lambda: c.enable_state.enabled and not env.neutral()), c.enable_state.reason
    env.op.close()
    assert wait_for(lambda: c.arbiter.holder is None, 5)
    assert wait_for(env.neutral, 3)
    assert wait_for(lambda: "control: nobody" in env.text(env.watcher), 20)
    env.take_control(env.watcher, env.watcher_id)  # the watcher may take over now


def test_shift_drag_on_a_knob_reaches_the_stick(env):
    """The analog path for real browsers: only that a drag eventually arrives (no timing)."""
    c = env.c
    page = env.watcher  # holds control since the previous test
    assert c.arbiter.holder == env.watcher_id
    fx, fy = KNOB_SPOTS["left"]
    x, y = (1 + fx) / 2 * VIEWPORT["width"], (1 + fy) / 2 * VIEWPORT["height"]
    page.keyboard.down("Shift")
    page.mouse.move(x, y)
    page.mouse.down()
    try:
        t_end = time.monotonic() + 60
        k = 0
        while time.monotonic() < t_end and c.sticks["left"].value[1] <= 0.1:
            k += 1
            page.mouse.move(x + (k % 2), y - 30)
            time.sleep(0.1)
        assert c.sticks["left"].value[1] > 0.1  # pushed up: lift (open loop)
    finally:
        page.mouse.up()
        page.keyboard.up("Shift")
    assert wait_for(lambda: c.sticks["left"].value == (0.0, 0.0), 60)  # spring return
    assert wait_for(env.neutral, 5)
    print(f"jog presses lost to a stalled hold stream during the module: {env.losses}")
