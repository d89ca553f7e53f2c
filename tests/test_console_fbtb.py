"""``awp-console serve --machine fbtb``: the test-bed page, its geometry helpers, and in headless
Chromium that it renders and the thesis's moves run (checked on the server side)."""

import io
import math
import os
import time
from pathlib import Path

import pytest

from awp_console.console.browser import CHROMIUM, VIEWPORT, chromium_browser, click_button, press_button, wait_for
from awp_console.console.fbtb_app import section_poses, tip_deflection_m

ART = Path(__file__).parent / "artifacts"
# centre of the innermost element whose text is exactly the argument, scrolled into view
_FIND_TEXT = """(t) => {
  const all = [...document.querySelectorAll('body *')].filter(el => el.textContent.trim() === t);
  const inner = all.filter(el => !all.some(o => o !== el && el.contains(o)));
  for (const el of inner) {
    el.scrollIntoView({block: 'center'});
    const r = el.getBoundingClientRect();
    if (r.width > 0) return [r.x + r.width / 2, r.y + r.height / 2];
  }
  return null;
}"""
chromium_only = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="Debian chromium not installed")


def test_straight_beam_sections_line_up_and_bending_is_exaggerated():
    lengths = (0.5, 1.0, 1.0)
    poses = section_poses(lengths, (0.3, 0.3, 0.3), 0.3, 10.0)
    d = (math.cos(0.3), math.sin(0.3))
    for (xy, head), r in zip(poses, (0.25, 1.0, 2.0)):
        assert head == pytest.approx(0.3) and xy == pytest.approx((r * d[0], r * d[1]))
    bent = section_poses(lengths, (0.0, 0.01, 0.02), 0.0, 10.0)
    assert [h for _, h in bent] == pytest.approx([0.0, 0.1, 0.2])
    assert tip_deflection_m(0.0, (4.0, 0.05)) == pytest.approx(0.05)
    assert tip_deflection_m(math.pi / 2, (-0.05, 4.0)) == pytest.approx(0.05)


@pytest.fixture(scope="module")
def fbtb():
    from awp_console.config import load_machine
    from awp_console.console.app import ServeOptions
    from awp_console.console.fbtb_app import FbtbConsole

    c = FbtbConsole(load_machine("fbtb"), ServeOptions(machine="fbtb", port=0), port=0, display_hz=2.0)
    c.start()
    yield c
    c.stop()


def test_the_twin_runs_in_real_time_and_a_step_move_heads_for_zero(fbtb):
    c = fbtb
    t0 = c.t_s
    assert wait_for(lambda: c.t_s - t0 > 0.5, 5)  # paced 1 kHz plant
    c.arbiter.connect(-1, "script")
    assert c.arbiter.request(-1)[0]
    assert "step 20 deg -> 0 deg" in c.start_move("step")
    assert math.degrees(c.state.theta_rad) == pytest.approx(20.0, abs=0.5)
    assert wait_for(lambda: math.degrees(c.state.theta_rad) < 10.0, 20)
    c.arbiter.disconnect(-1)


@chromium_only
def test_fbtb_page_renders_and_the_thesis_moves_run(fbtb):
    c = fbtb
    with chromium_browser() as (pw, browser):
        page = browser.new_context(viewport=VIEWPORT).new_page()
        page.goto(c.url)
        assert wait_for(lambda: len(c.clients) >= 1, 40), "browser did not connect"
        cid = max(c.clients)
        t_end = time.monotonic() + 60
        while c.arbiter.holder != cid and time.monotonic() < t_end:
            click_button(page, "take control")
            wait_for(lambda: c.arbiter.holder == cid, 3)
        assert c.arbiter.holder == cid
        text = lambda: page.evaluate("() => document.body.innerText")  # noqa: E731
        assert wait_for(lambda: "PNL Flexible Beam Test Bed" in text(), 20)
        assert "mass shifting" not in text().split("About the test bed", 1)[1][:200]  # folded
        about = lambda: (
            "Its length is varied by mass shifting" in text()  # noqa: E731
            and "the tip's deflection from the straight line" in text()
        )
        for _ in range(5):  # unfold it (a real click; retried while the panel is still laying out)
            x, y = page.evaluate(_FIND_TEXT, "About the test bed")
            page.mouse.click(x, y)
            if wait_for(about, 3):
                break
        assert about(), "the About folder did not unfold"
        n = c.moves
        click_button(page, "step 20 deg -> 0 deg")
        assert wait_for(lambda: c.moves > n, 10)
        assert wait_for(lambda: math.degrees(c.state.theta_rad) < 15.0, 20)  # the base swings toward 0
        assert wait_for(lambda: len(c.plot_angle.data[0]) > 50 and max(abs(v) for v in c.plot_torque.data[1]) > 10, 10)
        # the move's figures, as experiment fbtb-table1 measures them, appear once it has risen
        assert wait_for(lambda: c.move_log[-1].figures().get("rise_s") is not None, 30)
        with c.lock:
            f = c.move_log[-1].figures()
        # the page shows them at its display rate, which a loaded 2-core VM slows (a fresh-clone
        # run missed 10 s once)
        assert wait_for(lambda: f"{f['rise_s']:.2f} s" in text() and f"{f['overshoot_pct']:.2f} %" in text(), 30)
        assert "overshoot" in text() and "settling (5 %)" in text()
        click_button(page, "translate 4 m -> 2 m")
        assert wait_for(lambda: c.state.length_m < 3.9, 10)  # mass shifting: the platform moves in
        assert wait_for(lambda: "translate 4.0 m -> 2 m" in page.evaluate("() => document.body.innerText"), 20)
        ART.mkdir(exist_ok=True)
        png = page.screenshot(path=str(ART / "console_fbtb.png"))
        from matplotlib.image import imread

        assert imread(io.BytesIO(png))[:, : int(VIEWPORT["width"] * 0.45), :3].std() > 0.03, "blank 3D view"
        # base-angle jog: hold-to-run moves the reference, release stops it
        r0 = c.ref
        press_button(page, "base angle + (hold)")
        ok = wait_for(lambda: c.ref - r0 > math.radians(0.5), 15)
        page.mouse.up()
        assert ok, c.enable_state.reason
        assert wait_for(lambda: not c.jog.pressed(), 10)
        r1 = c.ref
        assert not wait_for(lambda: abs(c.ref - r1) > 1e-9, 1.0)
        # e-stop latches (valve closed), only the holder's reset clears it
        click_button(page, "E-STOP")
        assert wait_for(lambda: c.estop_latched, 5)
        assert c.start_move("to4").startswith("e-stop")
        click_button(page, "reset e-stop")
        assert wait_for(lambda: not c.estop_latched, 5)


def test_the_console_step_settles_the_tip_and_its_figures_are_the_experiments():
    # the console's own default reading and cycle (machine file's twin, the default tuning),
    # stepped without pacing: after "step 20 deg -> 0 deg" the tip's swing decays below 5 mm
    # within 30 s (it was +-64 mm with +-390 N m for minutes with eq. 7's rigid estimate), the
    # torque stays within its 1000 N m relief, and the page's figures are fbtb-table1's
    from awp_console.config import load_machine
    from awp_console.console.app import ServeOptions
    from awp_console.console.fbtb_app import TUNING_DEFAULT, FbtbConsole, moves_markdown
    from awp_console.experiments.fbtb_tables import simulate

    m = load_machine("fbtb")
    c = FbtbConsole(m, ServeOptions(machine="fbtb", port=0), port=0)
    try:
        assert c.tuning == TUNING_DEFAULT and c.m.model == "consistent"
        assert c.start_move("step").startswith("step 20 deg -> 0 deg at 4.0 m")
        t0, tip_after_30, torque_max = c.t_s, 0.0, 0.0
        with c.lock:
            while c.t_s - t0 < 40.0:
                c._cycles(10, time.monotonic())
                d_mm = 1000 * tip_deflection_m(c.state.theta_rad, c.state.tip_xy_m)
                torque_max = max(torque_max, abs(c.state.torque_Nm))
                if c.t_s - t0 >= 30.0:
                    tip_after_30 = max(tip_after_30, abs(d_mm))
        assert tip_after_30 < 5.0
        assert torque_max <= m.plant.hydraulics.torque_limit_Nm + 1e-6
        rec = c.move_log[-1]
        assert not rec.recording  # frozen after the experiment's 30 s
        f = rec.figures()
        ref = simulate(m, 4.0, 4.0, TUNING_DEFAULT)  # the same run, as the experiment runs it
        assert f["overshoot_pct"] == pytest.approx(ref.overshoot_pct, abs=0.05)
        assert f["rise_s"] == pytest.approx(ref.rise_s, abs=0.02)  # the page samples every 10 ms
        assert f["settling_s"] == pytest.approx(ref.settling_s, abs=0.02)
        assert f["tip_settling_s"] is not None and f["tip_settling_s"] < 30.0
        md = moves_markdown(c.move_log)
        assert f"{f['rise_s']:.2f} s" in md and f"{f['overshoot_pct']:.2f} %" in md
    finally:
        c.stop()


def test_an_exception_in_the_loop_latches_the_estop_every_browser_sees_and_the_loop_lives(caplog):
    """A bug in a cycle (here the controller raising) must not kill the 1 kHz loop thread: the
    e-stop latches (valve closed), the banner every browser gets names the fault, it is logged
    once, the plant goes on; the holder's reset brings a fresh controller back."""
    from awp_console.config import load_machine
    from awp_console.console.app import ServeOptions
    from awp_console.console.fbtb_app import FbtbConsole

    c = FbtbConsole(load_machine("fbtb"), ServeOptions(machine="fbtb", port=0), port=0, display_hz=10.0)
    c.start()
    try:
        assert wait_for(lambda: c.t_s > 0.2, 10)
        from awp_console import collector

        assert collector.holders() >= 1  # the loop keeps the heap out of the collector's full passes

        def broken(*_a, **_k):
            raise RuntimeError("injected controller bug")

        with c.lock:
            c.ctl.step = broken
        assert wait_for(lambda: c.estop_latched and "injected controller bug" in c.loop_fault, 5)
        t1 = c.t_s
        assert wait_for(lambda: c.t_s > t1 + 0.3, 10), "the loop thread died"
        assert c._loop.is_alive()
        assert wait_for(lambda: "injected controller bug" in c.alarm.content and c.alarm.visible, 10)
        assert "E-STOP LATCHED" in c.alarm.content
        time.sleep(0.3)
        logged = [r for r in caplog.records if "test-bed loop failed" in r.getMessage()]
        assert len(logged) == 1
        c.arbiter.connect(-1, "script")
        assert c.arbiter.request(-1)[0]
        ok, _ = c.reset_estop(-1)
        assert ok
        time.sleep(0.3)
        assert not c.estop_latched and c.loop_fault == ""
        assert wait_for(lambda: "injected" not in c.alarm.content, 10)
    finally:
        c.stop()


def test_after_a_stall_the_loop_resyncs_instead_of_racing_to_catch_up():
    """The loop held off for 1 s (the lock taken, as a stalled process would be): afterwards the
    plant runs at real time from where it stood, not 1 s of cycles in a burst. Under SCHED_FIFO
    the pacer's minimum yield makes every pause positive, so the resync must not hang on it."""
    from awp_console.config import load_machine
    from awp_console.console.app import ServeOptions
    from awp_console.console.fbtb_app import FbtbConsole

    c = FbtbConsole(load_machine("fbtb"), ServeOptions(machine="fbtb", port=0), port=0, display_hz=2.0)
    c.start()
    try:
        assert wait_for(lambda: c.t_s > 0.2, 10)
        with c.lock:
            time.sleep(1.0)
            t_held = c.t_s
        time.sleep(0.3)
        gained = c.t_s - t_held
        assert 0.1 < gained < 0.6, f"{gained:.2f} s of plant time in 0.3 s after a 1 s stall (policy {c.pacer_policy})"
    finally:
        c.stop()
