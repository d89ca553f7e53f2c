"""The mode tracker on the AWP page (issue 13 item 2): a raw websocket client (tests/viser_raw.py)
takes control, presses "Calibrate" and holds ENABLE; the console runs the ring-downs on the twin
through its machine loop (on the twin, and on a machine over CAN), shows the identified modes
beside the table's and restores the shaper."""

import pytest
from viser_raw import Holder, RawClient

from awp_console.config import load_machine
from awp_console.console.browser import wait_for
from awp_console.link import open_link


@pytest.fixture(params=["twin", "can"])
def console(request):
    """The console on the twin, and on a machine over CAN (a vehicle node on a python-can
    virtual bus, real frame encoding, in lockstep with the console's paced loop)."""
    from awp_console.console.app import Console, ServeOptions
    from awp_console.link.vehicle_node import virtual_rig

    m = load_machine("awp24")
    node = None
    if request.param == "can":
        link, node = virtual_rig(m, f"tracker-{request.node.name}")
    else:
        link = open_link("twin", m)
    c = Console(m, link, ServeOptions(port=0), port=0, display_hz=5.0)
    c.start()
    try:
        yield c, (link if node is None else node).plant  # the plant: its true basket load
    finally:
        c.stop()
        if node is not None:
            node.close()


def join(c):
    n = set(c.clients)
    cl = RawClient(c.url, origin=c.url).connect()
    assert wait_for(lambda: set(c.clients) - n, 10), "raw client not registered"
    return cl, max(set(c.clients) - n)


def test_calibrate_from_the_console_shows_both_planes_beside_the_table(console):
    c, plant = console
    panel = c.display.tracker
    watcher, _ = join(c)
    watcher.click(panel.button._impl.uuid)  # nobody holds control: refused
    cl, cid = join(c)
    cl.click(c.clients[cid].take._impl.uuid)
    assert wait_for(lambda: c.arbiter.holder == cid, 5)
    assert c.scenarios.active is None and c.loop.controller.shaper_kind == "tvzv"
    cl.click(panel.button._impl.uuid)
    assert wait_for(lambda: c.scenarios.active is not None, 5)
    assert wait_for(lambda: c.loop.controller.shaper_kind == "none", 5)  # off while calibrating
    h = Holder(cl, c.ui.enable._impl.uuid).start()
    try:
        tracker = c.telemetry.tracker
        assert wait_for(lambda: {"lift", "slew"} <= set(tracker.latest), 60), list(tracker.skipped)
    finally:
        h.stop()
        cl.close()
        watcher.close()
    for plane in ("lift", "slew"):
        e = tracker.latest[plane]
        assert abs(e.drift) < 0.03, e.describe()
    assert wait_for(lambda: "slew: omega" in panel.text.content and "lift: omega" in panel.text.content, 5)
    assert wait_for(lambda: c.loop.controller.shaper_kind == "tvzv", 10)  # put back
    assert tracker.notice() == ""
    # the load from the lift pressures beside the load cell's (the twin's default basket load)
    assert wait_for(lambda: "from lift pressure" in panel.load.content and "n/a" not in panel.load.content, 5)
    # within 5 kg of the true basket load (the cell itself reads it with 2 kg of noise)
    assert abs(c.telemetry.payload.value - plant.payload_kg) < 5.0, (panel.load.content, plant.payload_kg)
