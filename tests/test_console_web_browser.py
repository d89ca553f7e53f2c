"""The web guard as a person sees it, in real headless Chromium (issue 10 items 1 and 8): the PIN
field is masked and the PIN typed into it takes control; an input fault shows in every browser."""

import os
import time

import pytest
from viser_raw import RawClient

from awp_console.config import load_machine
from awp_console.console.browser import CHROMIUM, VIEWPORT, chromium_browser, click_button, wait_for
from awp_console.link import open_link

pytestmark = [
    pytest.mark.skipif(not os.path.exists(CHROMIUM), reason="Debian chromium not installed"),
]
PIN = "7391"


@pytest.fixture(scope="module")
def env():
    from awp_console.console.app import Console, ServeOptions

    m = load_machine("awp24")
    c = Console(m, open_link("twin", m), ServeOptions(port=0, operator_pin=PIN), port=0, display_hz=2.0)
    c.start()
    try:
        with chromium_browser() as (pw, browser):
            yield c, browser
    finally:
        c.stop()


def open_page(c, browser):
    n = set(c.clients)
    page = browser.new_context(viewport=VIEWPORT).new_page()
    page.goto(c.url)
    assert wait_for(lambda: set(c.clients) - n, 90), "browser did not connect"
    cid = max(set(c.clients) - n)
    return page, cid


def text(page):
    return page.evaluate("() => document.body.innerText")


def test_pin_field_is_masked_and_the_typed_pin_takes_control(env):
    c, browser = env
    page, cid = open_page(c, browser)
    uuid = c.clients[cid].pin._impl.uuid
    sel = f".mantine-Flex-root:has(label[for='{uuid}']) input"
    assert wait_for(lambda: page.evaluate(f'() => !!document.querySelector("{sel}")'), 60)
    masked = page.evaluate(
        f"() => getComputedStyle(document.querySelector(\"{sel}\")).getPropertyValue('-webkit-text-security')"
    )
    assert masked == "disc"
    # a real click at the field's centre (playwright's locator checks stall under software WebGL)
    x, y = page.evaluate(f"""() => {{ const e = document.querySelector("{sel}");
        e.scrollIntoView({{block: 'center'}}); const r = e.getBoundingClientRect();
        return [r.x + r.width / 2, r.y + r.height / 2]; }}""")
    page.mouse.click(x, y)
    page.keyboard.type(PIN)
    assert wait_for(lambda: c.clients[cid].pin.value == PIN, 10)
    for _ in range(10):
        click_button(page, "take control")
        if wait_for(lambda: c.arbiter.holder == cid, 3):
            break
    assert c.arbiter.holder == cid
    page.context.close()
    assert wait_for(lambda: c.arbiter.holder is None, 10)


def test_an_exception_in_a_callback_is_shown_in_every_browser(env):
    c, browser = env
    pages = [open_page(c, browser)[0] for _ in range(2)]

    @c.ui.exaggeration.on_update
    async def _(event):  # an injected bug in a GUI callback
        raise ZeroDivisionError("injected display fault")

    cl = RawClient(c.url, origin=c.url).connect()
    try:
        cl.gui_update(c.ui.exaggeration._impl.uuid, value=9.0)
        assert wait_for(lambda: c.input_faults, 10)
        for page in pages:
            assert wait_for(lambda: "INPUT FAULT" in text(page) and "injected display fault" in text(page), 30)
        t0 = time.monotonic()
        click_button(pages[0], "reset e-stop / faults")  # not the holder: the line stays
        time.sleep(1.0)
        assert c.input_faults and time.monotonic() - t0 < 30
    finally:
        cl.close()
        for page in pages:
            page.context.close()
