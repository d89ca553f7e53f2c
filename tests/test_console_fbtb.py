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
        n = c.moves
        click_button(page, "step 20 deg -> 0 deg")
        assert wait_for(lambda: c.moves > n, 10)
        assert wait_for(lambda: math.degrees(c.state.theta_rad) < 15.0, 20)  # the base swings toward 0
        assert wait_for(lambda: len(c.plot_angle.data[0]) > 50 and max(abs(v) for v in c.plot_torque.data[1]) > 10, 10)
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
