"""The page's boot script (``static/awp_boot.js``) in real headless Chromium, on its own page, with
one core busy elsewhere (a busy-loop subprocess for the whole module): a
software renderer draws at most the console's frame cap (issue 15: the 3D view at 60 Hz drew
every other frame for nothing), every frame's callbacks still run together, a cancelled one
never runs; and the cap's arguments, checked."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from awp_console.console import page_boot
from awp_console.console.browser import CHROMIUM, chromium

#: a page with the boot script and two animation loops, each counting the frames it ran in
PAGE = """<!doctype html><html><head></head><body><script>
window.__runs = [0, 0]; window.__same = 0; window.__cancelled_ran = false;
function loop(k) { requestAnimationFrame((t) => { window.__runs[k] += 1;
  if (k === 1 && t === window.__t0) window.__same += 1; if (k === 0) window.__t0 = t; loop(k); }); }
loop(0); loop(1);
</script></body></html>"""
URL = "http://awp-boot.test/"
SECONDS = 3.0

needs_chromium = pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="Debian chromium not installed")


@pytest.fixture(scope="module")
def ctx():
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])  # one core busy elsewhere
    try:
        with chromium() as (pw, context):
            yield context
    finally:
        busy.kill()
        busy.wait()


def _open(ctx, max_hz: float):
    page = ctx.new_page()
    html = page_boot.insert(PAGE.encode(), page_boot.boot_tag(max_hz=max_hz))
    page.route(URL, lambda route: route.fulfill(body=html, content_type="text/html"))
    page.goto(URL)
    return page


def _rates(page) -> tuple[float, float, dict]:
    """(frames drawn a second, frames each loop ran in a second, the boot script's report)."""
    a = page.evaluate("() => [performance.now(), window.__awpRender.draws, window.__runs[0]]")
    page.wait_for_timeout(SECONDS * 1000)
    b = page.evaluate("() => [performance.now(), window.__awpRender.draws, window.__runs[0]]")
    s = (b[0] - a[0]) / 1000.0
    return (b[1] - a[1]) / s, (b[2] - a[2]) / s, page.evaluate("() => window.__awpRender")


@needs_chromium
def test_a_software_renderer_draws_at_most_the_cap(ctx):
    page = _open(ctx, 10.0)
    draws, runs, stats = _rates(page)
    assert stats["software"], "headless Chromium without SwiftShader: the cap is for software renderers"
    assert stats["max_hz"] == 10.0
    assert 6.0 <= draws <= 10.5, f"{draws:.1f} frames a second with a 10 Hz cap"
    assert abs(runs - draws) <= 1.0, f"the page's loop ran {runs:.1f} times a second, frames {draws:.1f}"
    page.close()


@needs_chromium
def test_without_a_cap_the_same_page_draws_at_the_browsers_rate(ctx):
    page = _open(ctx, 0.0)
    draws, _, stats = _rates(page)
    assert stats["max_hz"] == 0
    assert draws > 20.0, f"{draws:.1f} frames a second uncapped: the capped test above could not fail"
    page.close()


@needs_chromium
def test_every_callback_asked_for_before_a_frame_runs_in_it(ctx):
    """Two animation loops (viser's scene and a plot, say): the cap delays both to the same frames,
    it never lets one run and starve the other."""
    page = _open(ctx, 10.0)
    page.wait_for_timeout(1500)
    runs, same = page.evaluate("() => [window.__runs, window.__same]")
    assert abs(runs[0] - runs[1]) <= 1, runs
    assert same >= runs[1] - 2, f"the second loop ran in {same} of the first's {runs[1]} frames"
    page.close()


@needs_chromium
def test_a_cancelled_callback_never_runs_under_the_cap(ctx):
    page = _open(ctx, 10.0)
    ran = page.evaluate("""() => new Promise((done) => {
        requestAnimationFrame(() => {  // now in a frame: the next request waits out the period
          let hit = false;
          const id = requestAnimationFrame(() => { hit = true; });
          cancelAnimationFrame(id);
          setTimeout(() => done(hit), 400);
        }); })""")
    assert ran is False
    page.close()


def test_the_cap_follows_the_display_rate_and_never_drops_below_a_smooth_camera():
    assert page_boot.frame_cap_hz(60.0) == 60.0
    assert page_boot.frame_cap_hz(30.0) == 30.0
    assert page_boot.frame_cap_hz(2.0) == page_boot.MIN_FRAME_CAP_HZ


@pytest.mark.parametrize("bad", [-1.0, 0.5, 241.0, float("nan")])
def test_a_bad_cap_is_refused_with_its_value(bad):
    with pytest.raises(ValueError, match="max_hz"):
        page_boot.boot_tag(max_hz=bad)


@needs_chromium
def test_a_callback_cancelled_by_another_in_the_same_frame_does_not_run(ctx):
    page = _open(ctx, 10.0)
    ran = page.evaluate("""() => new Promise((done) => {
        requestAnimationFrame(() => {
          let second = null, hit = false;
          requestAnimationFrame(() => cancelAnimationFrame(second));
          second = requestAnimationFrame(() => { hit = true; });
          setTimeout(() => done(hit), 400);
        }); })""")
    assert ran is False
    page.close()


@needs_chromium
def test_a_callback_that_throws_does_not_stop_the_others_in_its_frame(ctx):
    page = _open(ctx, 10.0)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    ran = page.evaluate("""() => new Promise((done) => {
        requestAnimationFrame(() => {
          requestAnimationFrame(() => { throw new Error("boom in a frame"); });
          requestAnimationFrame(() => done(true));
        }); })""")
    page.wait_for_timeout(200)
    assert ran is True
    assert any("boom in a frame" in e for e in errors), errors
    page.close()
