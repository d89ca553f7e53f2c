"""The console in real headless Chromium at its real display rate (30 Hz) with one core busy
elsewhere (a busy-loop subprocess for the whole module): every safety behaviour driven through the
browser, none of them xfail.

Input goes through the page input script (a Web Worker beats every 50 ms over ``/awp-input``):
ground-control jog buttons, a plain mouse drag on a knob, the keyboard and a gamepad injected
by overriding ``navigator.getGamepads``. Everything is checked on the server side with
``wait_for`` timeouts or a per-tick recorder on the machine loop, never fixed sleeps as
assertions. Two browser contexts: the operator and a watcher. Screenshots go to tests/artifacts/.
"""

import io
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from awp_console.console.browser import (
    CHROMIUM,
    VIEWPORT,
    chromium_browser,
    click_button,
    covering,
    frozen,
    press_button,
    renderer_pids,
    wait_for,
)
from awp_console.console.panels import KNOB_SPOTS

pytestmark = [
    pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="Debian chromium not installed"),
]
ART = Path(__file__).parent / "artifacts"
DEG = math.radians(1.0)

#: a gamepad the test controls: ``window.__pad`` = {axes, buttons} or null; ``__padFrozen``
#: stops its timestamp (a pad that hangs without a disconnect event)
FAKE_GAMEPAD = """
window.__pad = null; window.__padFrozen = false; window.__padTs = 0;
navigator.getGamepads = () => {
  const p = window.__pad;
  if (p === null) return [null, null, null, null];
  if (!window.__padFrozen) window.__padTs = performance.now();
  const buttons = [];
  for (let i = 0; i < 17; i++) {
    const v = p.buttons[i] || 0;
    buttons.push({pressed: v > 0.5, touched: v > 0, value: v});
  }
  return [{id: "test pad (STANDARD GAMEPAD)", index: 0, connected: true, mapping: "standard",
           axes: p.axes.slice(), buttons: buttons, timestamp: window.__padTs}, null, null, null];
};
window.__setPad = (axes, buttons) => {
  const fresh = window.__pad === null;
  window.__pad = {axes: axes, buttons: buttons};
  if (fresh) window.dispatchEvent(new Event("gamepadconnected"));
};
window.__dropPad = () => { window.__pad = null; window.dispatchEvent(new Event("gamepaddisconnected")); };
"""


class Recorder:
    """Per-tick record on the loop thread: (t_s, command enable, lift demand, l_AB, reason)."""

    def __init__(self, c):
        self.c, self.rows, self.on = c, [], False
        c.loop.add_listener(self._tick)

    def _tick(self, snap) -> None:
        if self.on and snap.status is not None:
            self.rows.append(
                (
                    time.monotonic(),
                    snap.command.enable,
                    snap.demands.lift_m3s,
                    snap.status.actuators.l_ab,
                    self.c.enable_state.reason,
                )
            )

    def start(self) -> None:
        self.rows, self.on = [], True

    def stop(self) -> list:
        self.on = False
        return self.rows


class Env:
    def __init__(self, c, browser):
        self.c, self.browser = c, browser
        self.op = self.open_page(gamepad=True)  # the operator
        self.op_id = self.newest_client()
        self.watcher = None
        self.watcher_id = None
        self.rec = Recorder(c)

    def open_page(self, gamepad=False):
        n = len(self.c.clients)
        ctx = self.browser.new_context(viewport=VIEWPORT)
        if gamepad:
            ctx.add_init_script(FAKE_GAMEPAD)
        page = ctx.new_page()
        page.goto(self.c.url)
        assert wait_for(lambda: len(self.c.clients) > n, 60), "browser did not connect"
        return page

    def newest_client(self):
        return max(self.c.clients)

    # -- server-side views ----------------------------------------------------------------
    @property
    def st(self):
        return self.c.loop.latest.status

    def neutral(self):
        return self.c.loop.latest.demands.is_neutral()

    def true_theta2(self):
        """The twin's true boom angle: "no motion" is judged on it, not on the angle sensor,
        whose noise alone moves the reading by up to 0.065 deg in 1.5 s at rest."""
        return self.c.loop.latest.truth.joints.theta2

    def take_control(self, page, cid):
        """Click 'take control' until the server grants it (the panel is built after connect)."""
        t_end = time.monotonic() + 90
        while self.c.arbiter.holder != cid and time.monotonic() < t_end:
            click_button(page, "take control", timeout_s=60)
            wait_for(lambda: self.c.arbiter.holder == cid, 3)
        assert self.c.arbiter.holder == cid
        assert wait_for(lambda: self.c.page.live(cid, time.monotonic()), 60), "the page input channel is silent"

    def drive(self, page, label, pred, timeout_s=90.0):
        """Hold the jog button ``label`` until ``pred()``; returns with the button still held."""
        press_button(page, label, timeout_s=60)
        return wait_for(pred, timeout_s)

    def text(self, page):
        return page.evaluate("() => document.body.innerText")

    def settle(self):
        """Back to rest: nothing pressed, demands neutral, joints still."""
        for p in (self.op, self.watcher):
            if p is not None and not p.is_closed():
                p.mouse.up()
        assert wait_for(self.neutral, 10)
        assert wait_for(lambda: not self.c.jog.pressed(), 30)
        assert wait_for(self.still, 10)

    def still(self, window_s=0.3):
        """No joint drifts more than sensor noise over ``window_s`` and the demands are neutral."""
        j0 = self.st.joints
        time.sleep(window_s)
        j1 = self.st.joints
        tol = (0.1 * DEG, 0.1 * DEG, 0.005, 0.1 * DEG)
        return all(abs(a - b) < t for a, b, t in zip(j0, j1, tol)) and self.neutral()

    def knob_xy(self, page, name):
        """Page pixels of a knob's rest position (the HUD sits on the 3D canvas)."""
        r = page.evaluate("""() => { let best = null;
            for (const c of document.querySelectorAll('canvas')) { const r = c.getBoundingClientRect();
              if (best === null || r.width * r.height > best.width * best.height) best = r; }
            return [best.left, best.top, best.width, best.height]; }""")
        fx, fy = KNOB_SPOTS[name]
        return r[0] + (1 + fx) / 2 * r[2], r[1] + (1 + fy) / 2 * r[3]


@pytest.fixture(scope="module")
def env():
    from awp_console.config import load_machine
    from awp_console.console.app import Console, ServeOptions
    from awp_console.link import open_link

    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])  # one core busy elsewhere
    m = load_machine("awp24")
    c = Console(m, open_link("twin", m), ServeOptions(port=0), port=0)  # the real display rate
    assert c.display_hz == 30.0
    c.start()
    try:
        with chromium_browser() as (pw, browser):
            yield Env(c, browser)
    finally:
        c.stop()
        busy.kill()
        busy.wait()


def test_page_renders_the_model_and_plots_get_data(env):
    c = env.c
    assert wait_for(lambda: c.frames > 6 and len(c.ui.plot_accel.data[0]) > 100, 30)
    ART.mkdir(exist_ok=True)
    png = env.op.screenshot(path=str(ART / "console.png"), timeout=120_000)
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
    assert wait_for(lambda: f"control: {holder}" in env.text(env.watcher), 60), env.text(env.watcher)[:400]
    click_button(env.watcher, "take control", timeout_s=60)
    e0 = env.true_theta2()
    press_button(env.watcher, "lift up", timeout_s=60)  # a watcher's jog does nothing
    assert not wait_for(lambda: c.jog.pressed() or not env.neutral(), 2.0)
    env.watcher.mouse.up()
    assert c.arbiter.holder == env.op_id
    assert abs(env.true_theta2() - e0) < 0.05 * DEG


def test_a_watching_page_reports_at_the_idle_rate_the_holder_at_the_full_rate(env):
    """The channel tells each page whether it holds control: the holder's worker sends every
    50 ms; a watcher's, with nothing held and its main thread keeping up (stall < 100 ms), never
    sooner than the idle period (250 ms) after its last snapshot, by the page's own clock, and
    often enough to stay fresh for the display's pacing (1 s)."""
    from awp_console.console.page_input import IDLE_SEND_PERIOD_S, SEND_PERIOD_S, STALL_REPORT_S

    c = env.c
    assert c.arbiter.holder == env.op_id and env.watcher_id is not None
    seen: dict[int, list[tuple[float, float, float]]] = {env.op_id: [], env.watcher_id: []}
    plain = c.channel.on_message

    def counted(cid, obj, now):
        if cid in seen:
            seen[cid].append((now, float(obj.get("sent_ms", 0.0)), float(obj.get("stall_ms", 0.0))))
        return plain(cid, obj, now)

    c.channel.on_message = counted
    try:
        time.sleep(4.0)
    finally:
        c.channel.on_message = plain
    held, watching = seen[env.op_id], seen[env.watcher_id]
    assert len(held) >= 40, len(held)  # 20 a second (with a core busy: timers slip a little)
    assert len(watching) >= 8, len(watching)
    assert max(b[0] - a[0] for a, b in zip(watching, watching[1:])) < 1.0
    quick = [
        (b[1] - a[1], b[2])
        for a, b in zip(watching, watching[1:])
        if b[2] < 1000 * STALL_REPORT_S and b[1] - a[1] < 1000 * (IDLE_SEND_PERIOD_S - SEND_PERIOD_S / 2) - 1.0
    ]
    assert not quick, quick  # (gap ms, stall ms) of idle snapshots sent too soon
    assert len(watching) < 0.6 * len(held), (len(watching), len(held))


def test_input_quality_is_shown_on_the_page(env):
    assert wait_for(lambda: "input channel:" in env.text(env.op), 60), env.text(env.op)[-600:]
    s = env.c.quality.stats(time.monotonic())
    assert s is not None and s["n"] > 20


def test_six_second_hold_of_lift_up_moves_the_boom_for_the_whole_hold(env):
    """Held for 6 s at 30 Hz display with a core busy: engaged every tick of the hold and the
    lift cylinder extends by what the demanded flow says (piston side area)."""
    c = env.c
    env.settle()
    env.rec.start()
    press_button(env.op, "lift up", timeout_s=60)
    # the press reaches the server when the page's main thread gets to it (tens of seconds on a
    # starved machine); from then on it must hold
    assert wait_for(lambda: c.enable_state.enabled, 90), (c.enable_state.reason, c.quality.describe(time.monotonic()))
    t_on = time.monotonic()
    assert not wait_for(lambda: not c.enable_state.enabled, 6.0, poll_s=0.01), (
        c.enable_state.reason,
        c.quality.describe(time.monotonic()),
        list(c.page.released),
        c.input_faults + c.page_input_faults(),
    )
    env.op.mouse.up()
    assert wait_for(env.neutral, 5)
    rows = env.rec.stop()
    hold = [r for r in rows if t_on <= r[0] <= t_on + 6.0]
    assert len(hold) > 400  # 100 Hz loop
    lost = [r[4] for r in hold if not r[1]]
    assert not lost, f"not enabled in {len(lost)} ticks of the hold: {sorted(set(lost))}"
    assert not any("heartbeat" in r[4] for r in hold)
    cyl = c.m.hardware.lift_cylinder
    area = math.pi / 4 * cyl.bore_m**2
    dt = [(b[0] - a[0]) for a, b in zip(rows, rows[1:])]
    ticks = 1.0 / c.m.controller.rate_hz
    expected = sum(r[2] for r in rows) * ticks / area  # extension from the demanded flow
    level_flow = c.jog.level * c.m.hardware.valves.lift.max_flow_m3s
    assert expected > 0.85 * level_flow * 6.0 / area, "the demand did not stay at the jog level"
    actual = rows[-1][3] - rows[0][3]
    assert actual == pytest.approx(expected, rel=0.25), (actual, expected, max(dt))
    # and the lift angle went up by what that extension means
    k = c.kin
    assert k.theta2_from_l_ab(rows[-1][3]) - k.theta2_from_l_ab(rows[0][3]) > 0.5 * DEG


def test_cartesian_jog_moves_the_tip(env):
    c = env.c
    env.settle()
    c.ui.mode.value = "cartesian"
    assert wait_for(lambda: "+z up" in env.text(env.op), 60)  # the buttons are relabelled
    z0, x0 = env.st.tip.z, env.st.tip.x
    assert env.drive(env.op, "+z up", lambda: env.st.tip.z - z0 > 0.2), c.enable_state.reason
    env.op.mouse.up()
    assert wait_for(env.neutral, 5)
    assert abs(env.st.tip.x - x0) < 0.15  # straight up: x held by the closed loop
    c.ui.mode.value = "open_loop"
    assert wait_for(lambda: "lift up" in env.text(env.op), 60)


def test_a_plain_mouse_drag_on_a_knob_drives_the_axis_and_letting_go_stops(env):
    c = env.c
    env.settle()
    x, y = env.knob_xy(env.op, "left")
    e0 = env.st.joints.theta2
    page = env.op
    page.mouse.move(x, y)
    page.mouse.down()
    try:
        for k in range(1, 7):  # push the knob up (lift, open loop) in a few steps
            page.mouse.move(x, y - 6 * k)
        assert wait_for(lambda: c.sticks["left"].value[1] > 0.3, 90), c.sticks["left"].value
        assert wait_for(lambda: env.st.u[1] > 0 and env.st.joints.theta2 - e0 > 0.3 * DEG, 90), c.enable_state.reason
        assert abs(c.sticks["left"].value[0]) < 0.2
    finally:
        page.mouse.up()
    assert wait_for(lambda: c.sticks["left"].value == (0.0, 0.0), 30)  # spring return
    assert wait_for(env.neutral, 5)


def test_keyboard_held_key_drives_and_release_stops(env):
    c = env.c
    env.settle()
    e0 = env.st.joints.theta2
    env.op.keyboard.down("w")  # W = left stick up = lift up (open loop)
    try:
        assert wait_for(lambda: env.st.u[1] > 0 and env.st.joints.theta2 - e0 > 0.3 * DEG, 90), c.enable_state.reason
    finally:
        env.op.keyboard.up("w")
    assert wait_for(env.neutral, 5)
    l0 = env.st.joints.l3
    env.op.keyboard.down("ArrowUp")  # right stick up = telescope out
    try:
        assert wait_for(lambda: env.st.joints.l3 - l0 > 0.05, 90), c.enable_state.reason
    finally:
        env.op.keyboard.up("ArrowUp")
    assert wait_for(env.neutral, 5)


def pad_drive(env, axes, deadman, moved, timeout_s=90.0) -> bool:
    """Deadman with the sticks centred, then ``axes``, until ``moved()``. A page stalled longer
    than the deadman timeout on a loaded machine freezes the pad's timestamp: the pad is then
    lost until its deadman is released (as for an operator), so the press is repeated."""
    c, page = env.c, env.op
    centred = [0.0, 0.0, 0.0, 0.0]
    released = [0.0] * 17
    t_end = time.monotonic() + timeout_s
    while True:
        page.evaluate("([a, b]) => window.__setPad(a, b)", [centred, deadman])
        if not wait_for(lambda: c.enable_state.enabled or c.page.pad_lost(env.op_id), t_end - time.monotonic()):
            return False
        if c.enable_state.enabled:
            page.evaluate("([a, b]) => window.__setPad(a, b)", [axes, deadman])
            wait_for(lambda: moved() or c.page.pad_lost(env.op_id), max(0.1, t_end - time.monotonic()))
            if moved():
                return True
        if not c.page.pad_lost(env.op_id) or time.monotonic() > t_end:
            return False
        page.evaluate("([a, b]) => window.__setPad(a, b)", [centred, released])
        wait_for(lambda: not c.page.pad_lost(env.op_id), max(0.1, t_end - time.monotonic()))


def test_gamepad_drives_with_the_deadman_and_losing_it_stops(env):
    c, page = env.c, env.op
    env.settle()
    released = [0.0] * 17
    trigger = [0.0] * 7 + [1.0] + [0.0] * 9
    shoulder = [0.0] * 4 + [1.0] + [0.0] * 12
    # a stick pushed without the deadman moves nothing
    page.evaluate("([a, b]) => window.__setPad(a, b)", [[0.0, -1.0, 0.0, 0.0], released])
    assert wait_for(
        lambda: c.page._clients.get(env.op_id) is not None and c.page._clients[env.op_id].pad._ts is not None, 30
    )
    assert not wait_for(lambda: not env.neutral(), 2.0)
    # deadman first with the sticks centred, then push: the lift goes up
    e0 = env.st.joints.theta2
    lifted = pad_drive(
        env, [0.0, -0.8, 0.0, 0.0], trigger, lambda: env.st.u[1] > 0 and env.st.joints.theta2 - e0 > 0.3 * DEG
    )
    assert lifted, c.enable_state.reason
    # releasing the trigger stops
    page.evaluate("([a, b]) => window.__setPad(a, b)", [[0.0, -0.8, 0.0, 0.0], released])
    assert wait_for(env.neutral, 5)
    # shoulder button as deadman, right stick up: telescope out
    l0 = env.st.joints.l3
    assert pad_drive(env, [0.0, 0.0, 0.0, -0.8], shoulder, lambda: env.st.joints.l3 - l0 > 0.05), c.enable_state.reason
    # the pad hangs (timestamp frozen, no event): motion stops, and stays stopped when it wakes up
    page.evaluate("() => { window.__padFrozen = true; }")
    t0 = time.monotonic()
    assert wait_for(env.neutral, 10)
    assert c.page.pad_lost(env.op_id)
    assert time.monotonic() - t0 < c.m.controller.safety.deadman_timeout_s + 2.0
    page.evaluate("() => { window.__padFrozen = false; }")
    assert not wait_for(lambda: not env.neutral(), 2.0)
    # release and press again: it drives; then the pad is unplugged: stop
    page.evaluate("([a, b]) => window.__setPad(a, b)", [[0.0, 0.0, 0.0, 0.0], released])
    assert wait_for(lambda: not c.page.pad_lost(env.op_id), 30)
    assert pad_drive(env, [0.0, -0.8, 0.0, 0.0], trigger, lambda: not env.neutral()), c.enable_state.reason
    page.evaluate("() => window.__dropPad()")
    assert wait_for(env.neutral, 5)
    assert "enable released" in c.enable_state.reason or "heartbeat" in c.enable_state.reason


def test_estop_latches_and_only_the_holder_resets(env):
    c = env.c
    env.settle()
    # nothing covers E-STOP: not viser's "Software WebGL rendering detected" notice (shown on
    # every GPU-less PC, above the view at 640 px), nor an alarm notification
    assert covering(env.op, "E-STOP", timeout_s=60) is None, covering(env.op, "E-STOP")
    click_button(env.op, "E-STOP", timeout_s=60)
    assert wait_for(lambda: env.st.estop_latched, 10)
    assert wait_for(lambda: "E-STOP LATCHED" in env.text(env.op), 60)  # the red banner
    e0 = env.true_theta2()
    press_button(env.op, "lift up", timeout_s=60)
    assert not wait_for(lambda: not env.neutral(), 1.5)  # latched: no motion while held
    env.op.mouse.up()
    assert "e-stop" in c.enable_state.reason and abs(env.true_theta2() - e0) < 0.05 * DEG
    click_button(env.watcher, "reset e-stop / faults", timeout_s=60)  # a watcher cannot reset
    assert not wait_for(lambda: not env.st.estop_latched, 1.5)
    click_button(env.op, "reset e-stop / faults", timeout_s=60)
    assert wait_for(lambda: not env.st.estop_latched, 10)
    env.settle()
    assert env.drive(env.op, "lift up", lambda: not env.neutral()), c.enable_state.reason
    env.op.mouse.up()
    assert wait_for(env.neutral, 5)


def test_overload_stops_motion_and_shows_the_alarm(env):
    c = env.c
    env.settle()
    rated = c.m.rated_payload_kg
    assert c.ui.payload.max == pytest.approx(1.2 * rated)
    c.ui.payload.value = round(1.2 * rated)  # the slider's end: 120 % (trainable overload)
    assert wait_for(lambda: any("overload" in a for a in env.st.alarms), 10)
    assert wait_for(lambda: "ALARM: overload" in env.text(env.op), 60)
    # the alarm's notification (it stacks over the view) leaves E-STOP on top
    assert wait_for(lambda: "motion stopped" in env.text(env.op), 30)
    assert covering(env.op, "E-STOP") is None, covering(env.op, "E-STOP")
    press_button(env.op, "lift up", timeout_s=60)
    assert not wait_for(lambda: not env.neutral(), 1.5)  # the controller stops motion
    env.op.mouse.up()
    c.ui.payload.value = rated
    assert wait_for(lambda: not env.st.alarms, 10)
    assert wait_for(lambda: "ALARM" not in env.text(env.op), 60)


def test_frozen_renderer_stops_the_machine_within_the_deadman_time(env):
    """Hold a jog button, then SIGSTOP the renderers (worker and all): the websocket stays open
    but the page channel falls silent, so the server disengages within the deadman time."""
    c = env.c
    timeout_s = c.m.controller.safety.deadman_timeout_s
    env.settle()
    assert env.drive(env.op, "lift up", lambda: c.enable_state.enabled and not env.neutral()), c.enable_state.reason
    pids = renderer_pids()
    assert pids, "no Chromium renderer processes found"
    env.rec.start()
    with frozen(pids):
        t0 = time.monotonic()
        assert wait_for(lambda: not c.enable_state.enabled, 5, poll_s=0.005)
        assert wait_for(env.neutral, 5)  # flows ramped to zero
        assert env.op_id in c.clients and c.arbiter.holder == env.op_id  # the websocket stayed open
    rows = env.rec.stop()
    off = next(r for r in rows if not r[1])
    assert "heartbeat" in off[4]
    assert off[0] - t0 < timeout_s + 0.1, f"disengaged {off[0] - t0:.2f} s after the renderer froze"
    # the page wakes up with the button still down: the press is lost, the boom stays stopped
    assert wait_for(lambda: c.jog.lost(), 30)
    assert not wait_for(lambda: not env.neutral(), 1.0)
    env.op.mouse.up()
    assert wait_for(lambda: not c.jog.pressed(), 30)
    assert wait_for(lambda: c.enable_state.reason == "enable released", 10)


def test_closing_the_tab_stops_the_machine_and_frees_control(env):
    c = env.c
    env.settle()
    assert env.drive(env.op, "lift up", lambda: c.enable_state.enabled and not env.neutral()), c.enable_state.reason
    env.op.close()
    assert wait_for(lambda: c.arbiter.holder is None, 10)
    assert wait_for(env.neutral, 5)
    assert wait_for(lambda: "control: nobody" in env.text(env.watcher), 60)
    env.take_control(env.watcher, env.watcher_id)  # the watcher may take over now
