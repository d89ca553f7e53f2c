"""The trainee's page (issue 11 item 5): the layout in real headless Chromium, and the pure
pieces behind it (labels, payload banner hysteresis, distances, camera views, the frozen test)."""

from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.console import cameras, distances, page_layout, plots
from awp_console.console import choices as ch
from awp_console.console import panels as pn
from awp_console.console.browser import chromium_browser, click_button, wait_for
from awp_console.console.scenario_run import ScenarioRun
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.errors import InputError
from awp_console.link import open_link
from awp_console.runtime import MachineLoop
from awp_console.training.scenarios import load_building

NAN = re.compile(r"\bnan\b", re.IGNORECASE)
WIDE = {"width": 1280, "height": 800}

_RECT = """(text) => {
  for (const b of document.querySelectorAll('button')) {
    if (b.textContent.trim() === text) { const r = b.getBoundingClientRect();
      if (r.width > 0) return [r.x, r.y, r.width, r.height]; } }
  return null; }"""
_FOLDER_XY = """(text) => {
  let best = null;
  for (const e of document.querySelectorAll('*')) {
    const own = Array.from(e.childNodes).filter(n => n.nodeType === 3).map(n => n.textContent).join('').trim();
    if (own === text) { const r = e.getBoundingClientRect();
      if (r.width > 0) best = [r.x + r.width / 2, r.y + r.height / 2]; } }
  return best; }"""
_ALL_TEXT = """() => document.body.innerText + '\\n' +
  Array.from(document.querySelectorAll('input')).map(i => i.value).join('\\n')"""


# -- in Chromium ---------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def page_env():
    from awp_console.console.app import Console, ServeOptions

    m = load_machine("awp24")
    opts = ServeOptions(port=0)
    c = Console(m, open_link("twin", m), opts, port=0)
    c.start()
    try:
        with chromium_browser() as (pw, browser):
            page = browser.new_context(viewport=WIDE).new_page()
            page.goto(c.url)
            assert wait_for(lambda: len(c.clients) == 1, 90), "browser did not connect"
            assert wait_for(lambda: page.evaluate(_RECT, "E-STOP") is not None, 90)
            assert wait_for(lambda: "omega_n" in page.evaluate(_ALL_TEXT), 90), "no status text"
            yield c, page
    finally:
        c.stop()


def rect(page, text):
    r = page.evaluate(_RECT, text)
    assert r is not None, f"no visible button {text!r}"
    return r


def same(a, b, tol_px=1.0):
    return all(abs(x - y) <= tol_px for x, y in zip(a, b))


def test_the_tab_is_titled_with_the_product_name(page_env):
    c, page = page_env
    assert wait_for(lambda: page.title() == page_layout.PRODUCT_NAME, 30), page.title()


def test_estop_stays_put_when_folders_open_the_panel_scrolls_and_alarms_come(page_env):
    c, page = page_env
    estop0 = rect(page, "E-STOP")
    take0 = rect(page, "take control")
    # folders closed and opened again
    for label in ("Machine", "Scenario", "Status", "Machine"):
        xy = page.evaluate(_FOLDER_XY, label)
        assert xy is not None, f"no folder {label!r}"
        page.mouse.click(*xy)
        time.sleep(0.3)
        assert same(rect(page, "E-STOP"), estop0), f"E-STOP moved after toggling {label!r}"
    # the control panel scrolls (the take-control button goes up), E-STOP does not
    page.mouse.move(take0[0] + take0[2] / 2, take0[1] + take0[3] / 2)
    page.mouse.wheel(0, 1500)
    assert wait_for(
        lambda: page.evaluate(_RECT, "take control") is None or rect(page, "take control")[1] < take0[1] - 100, 10
    ), "the control panel did not scroll"
    assert same(rect(page, "E-STOP"), estop0), "E-STOP scrolled with the panel"
    page.mouse.wheel(0, -5000)
    assert wait_for(lambda: same(rect(page, "take control"), take0), 10)
    # an alarm row (e-stop latched) and the payload banner appear: nothing else moves
    click_button(page, "E-STOP")
    assert wait_for(lambda: "E-STOP LATCHED" in page.evaluate(_ALL_TEXT), 30)
    rated = c.m.rated_payload_kg
    c.ui.payload.value = round(1.1 * rated)
    assert wait_for(lambda: "% of rated" in page.evaluate(_ALL_TEXT), 30), "no payload banner"
    for label, before in (("E-STOP", estop0), ("take control", take0)):
        assert same(rect(page, label), before), f"{label!r} moved when the alarm bar filled"
    c.ui.payload.value = rated
    with c.loop.locked(), c.lock:  # the reset handler's steps, server side (nobody holds control)
        c.arbiter.estop_latched, c.arbiter.estop_by = False, None
        c.loop.controller.reset_estop()
        c.loop.set_command(OperatorCommand(estop=False))
    assert wait_for(lambda: "E-STOP LATCHED" not in page.evaluate(_ALL_TEXT), 30)
    assert same(rect(page, "E-STOP"), estop0) and same(rect(page, "take control"), take0)


def test_no_nan_on_the_page_with_the_shaper_off(page_env):
    c, page = page_env
    c.ui.shaper.value = "none"  # the internal value: the server maps it
    assert wait_for(lambda: c.loop.controller.shaper_kind == "none", 10)
    assert wait_for(lambda: "shaper No shaper" in page.evaluate(_ALL_TEXT), 30)
    text = page.evaluate(_ALL_TEXT)
    assert not NAN.search(text), NAN.findall(text)
    # dropdowns show human names, never the internal ones
    assert "Open loop (each joint)" in text and "No shaper" in text and "Free operation" in text
    assert "open_loop" not in text and "tvzv" not in text
    # an empty plot does not say 0..100 (its soft y range is set)
    assert "100" not in page.evaluate(
        "() => Array.from(document.querySelectorAll('.u-axis')).map(a => a.innerText).join(' ')"
    )
    c.ui.shaper.value = ch.label(ch.SHAPER_LABELS, "tvzv")
    assert wait_for(lambda: c.loop.controller.shaper_kind == "tvzv", 10)


def test_basket_eye_and_reset_views_move_this_browsers_camera(page_env):
    c, page = page_env
    client = next(iter(c.server.get_clients().values()))
    click_button(page, cameras.VIEW_LABELS["basket"])
    snap = c.loop.latest
    j = snap.status.joints
    from awp_console.console.telemetry import actual_tip

    want = cameras.basket_eye(actual_tip(snap), j.theta1 + j.theta5)
    assert wait_for(lambda: np.linalg.norm(np.asarray(client.camera.position) - want.position) < 0.3, 20)
    click_button(page, cameras.VIEW_LABELS["reset"])
    assert wait_for(lambda: np.linalg.norm(np.asarray(client.camera.position) - cameras.HOME[0]) < 0.3, 20)
    assert client.client_id not in c.eye_clients


# -- pure pieces ----------------------------------------------------------------------------------
def test_dropdown_labels_map_to_internal_values_both_ways():
    for table in (ch.MODE_LABELS, ch.SHAPER_LABELS, ch.SCENARIO_LABELS):
        for key, lab in table.items():
            assert ch.internal(table, lab) == key and ch.internal(table, key) == key
    with pytest.raises(InputError) as e:
        ch.internal(ch.SHAPER_LABELS, "bogus", "shaper")
    assert "shaper" in str(e.value) and "TV-ZV" in str(e.value) and "\n" not in str(e.value)


def test_payload_banner_does_not_toggle_at_the_default_payload():
    """The twin's load cell at the rated load for 30 s: the banner never shows; at 110 % it
    shows and stays."""
    m = load_machine("awp24")
    for kg, want in ((m.rated_payload_kg, False), (1.1 * m.rated_payload_kg, True)):
        link = open_link("twin", m)
        link.set_payload(kg)
        ctl = Controller(m)
        ctl.set_payload(kg)
        loop = MachineLoop(m, link, ctl)
        shown, changes = False, 0
        for snap in loop.run(30.0, OperatorCommand()):
            if snap.status is None or snap.t_s < 2.0:  # the load filter settles
                continue
            new = pn.payload_warning(shown, snap.status.payload_kg, m.rated_payload_kg)
            changes += new != shown
            shown = new
        assert shown is want and changes == (1 if want else 0), (kg, changes)


def test_status_has_no_nan_with_the_shaper_off():
    m = load_machine("awp24")
    ctl = Controller(m, shaper="none")
    loop = MachineLoop(m, open_link("twin", m), ctl)
    snap = loop.run(0.5, OperatorCommand())[-1]
    text = pn.status_markdown(snap, "enabled", None)
    assert "omega_n" in text and not NAN.search(text), text


def test_distances_name_the_edge_the_targets_and_the_wall():
    b = load_building()
    hit = b.edge_path[0] + np.array([0.0, 0.3, 0.0])
    text = distances.describe((hit - np.array([5.0, 0, 0]), hit), np.array([b.x_min - 7.0, 0.0, 5.0]), b)
    assert "start (green) 0.30 m" in text and "basket to wall: **7.00 m**" in text
    assert text.count("\n") == 1
    assert distances.describe(None, None, b).count("\n") == 1 and "not on the wall" in distances.describe(None, None, b)


def test_basket_eye_stands_in_the_basket_and_looks_along_its_heading():
    tip = np.array([8.0, 2.0, 10.0])
    v = cameras.basket_eye(tip, math.pi / 2)
    eye, ahead = np.array(v.position), np.array(v.look_at)
    assert np.linalg.norm(eye[:2] - tip[:2]) < 0.5 and 0.0 < eye[2] - tip[2] < 1.0
    d = ahead - eye
    assert d[1] > 9.0 and abs(d[0]) < 1e-6 and d[2] < 0  # +y for a heading of 90 deg, a bit down


def test_the_vibration_test_aborts_when_enable_is_released():
    run = ScenarioRun(load_building())
    run.start("vibration", "tvzv")
    for k in range(50):
        run.sticks(k * 0.01, True, (0.0,) * 4)
        run.tick(k * 0.01, True, 0.0)
    run.sticks(0.5, False, (0.0,) * 4)
    run.tick(0.5, False, 0.0)
    assert run.active is None and "aborted: ENABLE released" in run.text()
    assert not run.vib_results


def test_the_calibrate_scenario_ends_after_its_moves_and_ring_downs():
    run = ScenarioRun(load_building())
    assert run.start("calibrate", "tvzv") == "open_loop"
    sc = run.active
    assert sc is not None and run.scripted
    n = int(round(sc.duration_s / 0.01))
    for k in range(n - 1):
        run.sticks(k * 0.01, True, (0.0,) * 4)
        run.tick(k * 0.01, True, 0.0)
    assert run.active is sc  # still running just before its end
    run.sticks(n * 0.01, True, (0.0,) * 4)
    run.tick(n * 0.01, True, 0.0)
    assert run.active is None and not run.scripted


def test_a_finished_test_freezes_from_its_move_start():
    from awp_console.console.display import last_test
    from awp_console.console.telemetry import Telemetry

    m = load_machine("awp24")
    tel = Telemetry(m, load_building())
    rate = tel.acc_rate
    for k in range(int(9 * rate)):
        t = 100.0 + k / rate
        tel.accel.append(t, (0.0, 0.1 * math.sin(2 * math.pi * 1.5 * t), 0.0))
    (t, v), (omega, amp) = last_test(tel, 101.0, 2.5)
    assert t[0] >= 0.0 and t[0] < 0.05 and t[-1] <= plots.LAST_WINDOW_S
    peak = omega[np.argmax(amp[:, 0])]
    assert abs(peak - 2 * math.pi * 1.5) < 0.5  # the spectrum after the stop sees the 1.5 Hz ringing
    assert last_test(tel, None, 2.5) is None


def test_the_per_browser_tab_icons_are_read_at_start_not_on_the_first_connection():
    """Ten browsers connecting at once each read viser's icon zip for the tabs their page adds
    (its icon cache has no lock) and held the machine loops 100-170 ms: the console reads them
    when it installs its page, so a connection finds them cached."""
    from viser._icons import svg_from_icon

    svg_from_icon.cache_clear()
    page_layout.warm_page_icons()
    before = svg_from_icon.cache_info()
    assert before.currsize >= len(page_layout.CLIENT_PAGE_ICONS)
    for name in page_layout.CLIENT_PAGE_ICONS:
        svg_from_icon(name)
    after = svg_from_icon.cache_info()
    assert after.hits - before.hits == len(page_layout.CLIENT_PAGE_ICONS) and after.misses == before.misses
