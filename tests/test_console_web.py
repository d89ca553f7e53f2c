"""The console's web front door under attack (issue 10 items 1, 8): raw websocket clients send what
a hostile page or a broken browser could send, in viser 1.1.1's wire format (tests/viser_raw.py).

Every fault is injected over a real websocket into a Console on the twin; checks are server-side
(the arbiter, the loop's snapshots, the log) with ``wait_for`` timeouts.
"""

import json
import logging
import math
import time
import urllib.error
import urllib.request

import pytest
import websockets.exceptions
from viser_raw import Holder, RawClient

from awp_console.config import load_machine
from awp_console.console.browser import wait_for
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.link import open_link
from awp_console.runtime import MachineLoop

JOG_LEVEL = 0.6


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def make_console(machine, **opts):
    from awp_console.console.app import Console, ServeOptions

    c = Console(machine, open_link("twin", machine), ServeOptions(port=0, **opts), port=0, display_hz=2.0)
    c.start()
    return c


@pytest.fixture()
def console(machine):
    c = make_console(machine)
    try:
        yield c
    finally:
        c.stop()


def join(c, origin="own"):
    """A raw client registered as a viser client; returns (client, its client id)."""
    n = set(c.clients)
    cl = RawClient(c.url, origin=c.url if origin == "own" else origin).connect()
    assert wait_for(lambda: set(c.clients) - n, 10), "raw client not registered"
    return cl, max(set(c.clients) - n)


def take(c, cl, cid):
    cl.click(c.clients[cid].take._impl.uuid)
    assert wait_for(lambda: c.arbiter.holder == cid, 5)


def l_ab(c):
    return c.loop.latest.status.actuators.l_ab


def lift_jog(c, cl, rise_m, timeout_s=20.0):
    """Hold "lift up" from ``cl`` until the lift cylinder has extended ``rise_m``; returns the
    running :class:`Holder`. A loop overrun on a loaded machine stops motion until the button
    is pressed again (as it does for an operator): then the press is repeated."""
    uuid = c.ui.jog[(1, 1)]._impl.uuid
    t_end = time.monotonic() + timeout_s
    while True:
        h = Holder(cl, uuid).start()
        l0 = l_ab(c)
        wait_for(
            lambda: l_ab(c) > l0 + rise_m or "overrun" in c.loop.latest.status.reason,
            max(0.1, t_end - time.monotonic()),
        )
        if l_ab(c) > l0 + rise_m:
            return h
        h.stop()
        reason = c.loop.latest.status.reason
        assert "overrun" in reason and time.monotonic() < t_end, (
            "the jog did not lift",
            c.enable_state.reason,
            reason,
            c.jog.pressed(),
            c.input_faults,
        )
        assert wait_for(lambda: not c.jog.pressed(), 5), "the hold did not end"


# -- 10.8: Origin ---------------------------------------------------------------------------
def forbidden(url, origin):
    with pytest.raises(websockets.exceptions.InvalidStatus) as e:
        RawClient(url, origin=origin).connect()
    return e.value.response.status_code


def test_hostile_origin_is_refused_with_403_before_any_viser_message(console, caplog):
    c = console
    caplog.set_level(logging.WARNING, logger="awp_console.console.web")
    for origin in (
        "http://evil.example",
        "null",
        f"http://127.0.0.1:{c.port + 1}",
        f"https://127.0.0.1:{c.port}",
        f"http://127.0.0.1.evil.example:{c.port}",
    ):
        assert forbidden(c.url, origin) == 403, origin
    assert c.web.denied == 5 and not c.clients and c.arbiter.holder is None
    assert any("evil.example" in r.getMessage() for r in caplog.records)
    # the state endpoint too: a hostile page may not read it
    req = urllib.request.Request(c.url + "/awp/state", headers={"Origin": "http://evil.example"})
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(req, timeout=5)
    assert e.value.code == 403
    # the console's own origin in each loopback spelling, and no Origin (a non-browser tool), pass
    for origin in (c.url, f"http://localhost:{c.port}", f"http://[::1]:{c.port}", None):
        cl = RawClient(c.url, origin=origin).connect()
        cl.close()


def test_allow_origin_admits_exactly_the_named_origin(machine):
    c = make_console(machine, allow_origins=("http://panel.example:9000",))
    try:
        RawClient(c.url, origin="http://panel.example:9000").connect().close()
        assert forbidden(c.url, "http://panel.example:9001") == 403
    finally:
        c.stop()


def test_a_hostile_page_cannot_jog_the_lift(console):
    """The issue's attack: Origin http://evil.example took control and jogged 61 mm."""
    c = console
    assert forbidden(c.url, "http://evil.example") == 403
    t_end = time.monotonic() + 0.5
    while time.monotonic() < t_end:  # nobody took control, no valve moved
        assert c.arbiter.holder is None and c.loop.latest.demands.is_neutral() and not c.clients
        time.sleep(0.02)


# -- 10.1: values checked before use ---------------------------------------------------------
def test_bad_values_are_refused_logged_and_never_reach_the_loop(console, caplog):
    c = console
    caplog.set_level(logging.WARNING, logger="awp_console.console")
    cl, cid = join(c)  # a watcher: refusals only
    ui = c.ui
    attacks = [
        (ui.speed, {"value": "bogus"}, "speed range"),
        (ui.mode, {"value": 3}, "mode"),
        (ui.payload, {"value": float("nan")}, "payload"),
        (ui.payload, {"value": float("inf")}, "payload"),
        (ui.payload, {"value": 1e9}, "payload"),
        (ui.jog_level, {"value": "0.6"}, "jog level"),
        (ui.sdc, {"value": "yes"}, "deflection compensation"),
        (ui.shaper, {"value": "x" * 100_000}, "shaper"),
        (ui.payload, {"max": 1e9}, "payload"),  # a property a browser may not set
    ]
    before = [(h, h.value) for h, _, _ in attacks]
    for h, upd, _ in attacks:
        cl.gui_update(h._impl.uuid, **upd)
    cl.send({"type": "GuiUpdateMessage", "uuid": ui.speed._impl.uuid, "updates": "bogus"})  # wrong shape
    cl.send_raw(b"\xc1\xc1 not msgpack")
    cl.send({"type": "NoSuchMessage"})
    assert wait_for(lambda: c.web.refused >= len(attacks) + 3, 10), c.web.refused
    time.sleep(0.2)
    for h, v in before:
        assert h.value == v, (h.label, h.value)
    assert ui.payload.max < 1e6
    refused = [r.getMessage() for r in caplog.records if "refused" in r.getMessage()]
    for h, _, name in attacks:
        assert h.label.startswith(name)
        assert any(f"client {cid}: input to {h.label!r} refused" in m for m in refused), name
    assert all(len(m) < 300 for m in refused)  # one line each, the 100 kB string not echoed
    assert not c.loop.loop_faults and not c.input_faults
    assert c.arbiter.holder is None
    cl.close()


def stop_distance_m(machine, shaper):
    """The twin's own controlled stop from the jog speed (batch loop, no browser)."""
    loop = MachineLoop(machine, open_link("twin", machine), Controller(machine))
    loop.controller.set_shaper(shaper)
    loop.run(1.0, OperatorCommand(enable=True))
    s = loop.run(4.0, OperatorCommand(enable=True, sticks=(0.0, JOG_LEVEL, 0.0, 0.0)))
    l0 = s[-1].status.actuators.l_ab
    s = loop.run(3.0, OperatorCommand(enable=False))
    return s[-1].status.actuators.l_ab - l0


@pytest.mark.parametrize("shaper", ["none", "tvzv"])
def test_issue_reproduction_bogus_speed_range_then_disconnect_stops_the_boom(machine, shaper, capsys):
    """The holder jogs lift up, a GUI update "speed range" = "bogus" arrives, the holder
    disconnects: before, the KeyError left enable + lift 0.6 in force for 12 s and more."""
    c = make_console(machine)
    try:
        c.ui.shaper.value = shaper
        assert wait_for(lambda: c.loop.controller.shaper_kind == shaper, 5)
        cl, cid = join(c)
        take(c, cl, cid)
        h = lift_jog(c, cl, 0.03)
        cl.gui_update(c.ui.speed._impl.uuid, value="bogus")
        l_inj, t_inj = l_ab(c), time.monotonic()
        h.stop()
        cl.close()
        assert wait_for(lambda: c.loop.latest.demands.is_neutral(), 5)
        t_zero = time.monotonic() - t_inj
        time.sleep(1.0)
        moved = l_ab(c) - l_inj
        assert c.ui.speed.value == "normal" and not c.loop.loop_faults
        assert any("speed range" in f for f in c.input_faults)  # the holder's garbage stopped motion
        ref = stop_distance_m(machine, shaper)
        with capsys.disabled():
            print(
                f"\n[{shaper}] lift cylinder after the injection {1000 * moved:.1f} mm, zero flow after "
                f"{t_zero:.2f} s (the twin's own controlled stop from jog {JOG_LEVEL}: {1000 * ref:.1f} mm)"
            )
        assert moved < ref + 0.001  # no more than the machine's controlled stop, plus < 1 mm latency
        if shaper == "none":
            assert moved < 0.005
    finally:
        c.stop()


def test_exception_in_a_gui_callback_stops_motion_at_once_and_is_logged(console, caplog):
    c = console
    caplog.set_level(logging.ERROR, logger="awp_console.console")

    @c.ui.exaggeration.on_update
    async def _(event):  # an injected bug in a GUI callback
        raise RuntimeError("injected callback fault")

    cl, cid = join(c)
    take(c, cl, cid)
    h = lift_jog(c, cl, 0.01)
    try:
        cl.gui_update(c.ui.exaggeration._impl.uuid, value=7.0)
        t0 = time.monotonic()
        assert wait_for(lambda: c.input_faults, 5)
        # the hold stream goes on, the boom stops: the held button needs a new press
        assert wait_for(lambda: c.loop.latest.demands.is_neutral(), 3)
        t_zero = time.monotonic() - t0
        l1 = l_ab(c)
        time.sleep(1.0)
        assert abs(l_ab(c) - l1) < 0.002 and h._thread.is_alive()
    finally:
        h.stop()
        cl.close()
    assert "injected callback fault" in c.input_faults[-1] and "exaggeration" in c.input_faults[-1]
    logged = "\n".join(r.getMessage() for r in caplog.records)
    assert "Traceback (most recent call last)" in logged and "RuntimeError: injected callback fault" in logged
    assert c._fault_line.visible and "INPUT FAULT" in c._fault_line.content
    state = c.state()
    assert any("injected callback fault" in a for a in state["alarms"])
    print(f"zero flow {t_zero:.2f} s after the callback fault")


def test_exception_in_the_command_source_makes_the_command_neutral(console):
    """The loop pulls the command each tick; input state it cannot build a command from is an
    input fault (every browser shows it) and the tick is neutral."""
    c = console
    cl, cid = join(c)
    take(c, cl, cid)
    h = lift_jog(c, cl, 0.01)
    try:
        with c.lock:
            c.sticks["left"].value = (None, 0.0)  # corrupt input state: the command cannot be built
        assert wait_for(lambda: c.input_faults, 3)
        assert not c.loop.command.enable and c.loop.command.sticks == (0.0,) * 4
        assert wait_for(lambda: c.loop.latest.demands.is_neutral(), 3)
    finally:
        h.stop()
        cl.close()
    assert "command source" in c.input_faults[-1]
    assert any("command source failed" in f for f in c.loop.loop_faults)


# -- 10.8: the PIN ---------------------------------------------------------------------------
PIN = "7391"


@pytest.fixture()
def pin_console(machine):
    c = make_console(machine, operator_pin=PIN)
    try:
        yield c
    finally:
        c.stop()


def try_pin(c, cl, cid, text):
    cl.gui_update(c.clients[cid].pin._impl.uuid, value=text)
    cl.click(c.clients[cid].take._impl.uuid)


def test_pin_brute_force_is_locked_out_and_every_failure_logged(pin_console, caplog, capsys):
    c = pin_console
    caplog.set_level(logging.WARNING, logger="awp_console.console.access")
    cl, cid = join(c)
    t0 = time.monotonic()
    for n in range(100):
        try_pin(c, cl, cid, f"{n:04d}" if f"{n:04d}" != PIN else "0000")
    try_pin(c, cl, cid, PIN)  # the right one, after the lockout
    assert wait_for(lambda: sum("PIN" in r.getMessage() for r in caplog.records) >= 101, 20)
    dt = time.monotonic() - t0
    gate = c.pin_gate
    with capsys.disabled():
        print(
            f"\nbrute force: 101 tries in {dt:.2f} s, {gate.compares} compared "
            f"({gate.compares / dt:.1f} compares/s), then locked out"
        )
    assert gate.compares <= gate.max_failures and c.arbiter.holder is None
    assert gate.locked("127.0.0.1", time.monotonic())
    msgs = [r.getMessage() for r in caplog.records]
    assert sum("PIN failure" in m for m in msgs) == gate.max_failures  # then "locked out" refusals
    assert all("127.0.0.1" in m for m in msgs if "PIN" in m)
    cl.close()


def test_pin_back_off_then_the_right_pin_is_accepted(machine):
    from awp_console.console.access import PinGate

    g = PinGate(PIN, max_failures=5, backoff_s=1.0)
    assert g.attempt("a", "0000", 0.0) == (False, "wrong PIN; next try in 1 s")
    assert g.attempt("a", PIN, 0.5)[0] is False  # inside the back-off: not even compared
    assert g.compares == 1
    assert g.attempt("a", PIN, 2.5) == (True, "PIN accepted")  # after the doubled wait (2 s)
    for t in range(5):
        g.attempt("b", "0000", 100.0 * t)
    assert g.locked("b", 401.0) and g.attempt("b", PIN, 401.0)[0] is False
    assert g.attempt("c", PIN, 401.0)[0]  # per address


@pytest.mark.parametrize("text", ["7391é", "٧٣٩١", "\ud800", "x" * 100_000, None, 7391])
def test_any_pin_input_is_safe(text):
    from awp_console.console.access import PinGate
    from awp_console.console.arbitration import Access, Arbiter

    ok, msg = PinGate(PIN).attempt("a", text, 0.0)
    assert not ok and len(msg) < 120
    arb = Arbiter(Access(pin=PIN), 0.5)
    arb.connect(1)
    assert arb.request(1, text) == (False, "wrong PIN")


def test_non_ascii_pin_over_the_websocket_is_a_clear_refusal(pin_console, caplog):
    c = pin_console
    caplog.set_level(logging.WARNING, logger="awp_console.console.access")
    cl, cid = join(c)
    try_pin(c, cl, cid, "7391é")
    assert wait_for(lambda: any("ASCII" in r.getMessage() for r in caplog.records), 5)
    assert not c.loop.loop_faults and not c.input_faults and c.arbiter.holder is None
    cl.close()


def test_pin_from_file_or_environment_and_argv_warns(tmp_path):
    from awp_console.console.access import PIN_ENV, load_pin
    from awp_console.errors import InputError

    f = tmp_path / "pin"
    f.write_text("7391\n")
    assert load_pin(str(f), None, {}) == ("7391", [])
    assert load_pin(None, None, {PIN_ENV: "7391"}) == ("7391", [])
    pin, warnings = load_pin(None, "7391", {})
    assert pin == "7391" and "process list" in warnings[0] and "--operator-pin-file" in warnings[0]
    for args, env, part in [
        ((str(tmp_path / "missing"), None), {}, "No such file"),
        ((str(f), "1"), {}, "given twice"),
        ((None, None), {PIN_ENV: "12"}, "4..64 printable ASCII"),
        ((None, None), {PIN_ENV: "73é91"}, "printable ASCII"),
    ]:
        with pytest.raises(InputError, match=part):
            load_pin(*args, env)


def test_state_endpoint_answers_a_tool_without_origin(console):
    state = json.loads(urllib.request.urlopen(console.url + "/awp/state", timeout=5).read())
    assert state["kind"] == "awp-console-state" and set(state["joints"]) == {
        "theta1_deg",
        "theta2_deg",
        "l3_m",
        "theta5_deg",
    }


def drag(cl, cid, phase, screen, modifier="shift"):
    cl.send(
        {
            "type": "SceneNodeDragMessage",
            "phase": phase,
            "name": "/hud/left_knob",
            "instance_index": None,
            "start_position": [0.0, 0.0, 3.0],
            "start_screen_pos": [0.3, 0.8],
            "end_position": [0.0, 0.0, 3.0],
            "end_screen_pos": list(screen),
            "button": "left",
            "modifier": modifier,
            "owner": str(cid),
        }
    )


def test_a_knob_drag_drives_the_stick_and_a_nan_drag_is_refused_and_stops(console):
    c = console
    cl, cid = join(c)
    take(c, cl, cid)
    try:
        drag(cl, cid, "start", (0.3, 0.8))
        drag(cl, cid, "update", (0.3, 0.76))  # half deflection up: lift
        assert wait_for(lambda: c.sticks["left"].value[1] > 0.4, 5)  # the crafted drag is well formed
        drag(cl, cid, "update", (math.nan, 0.7))
        assert wait_for(lambda: c.input_faults, 5)
        assert "left_knob" in c.input_faults[-1] and "not finite" in c.input_faults[-1]
        assert c.sticks["left"].value == (0.0, 0.0) and not c.loop.loop_faults
        drag(cl, cid, "update", (0.3, 0.7))  # the drag in progress stays dead: a new start is needed
        time.sleep(0.3)
        assert c.sticks["left"].value == (0.0, 0.0)
    finally:
        cl.close()


def test_an_exception_in_a_drag_callback_stops_motion(console, caplog):
    c = console
    caplog.set_level(logging.ERROR, logger="awp_console.console")
    cl, cid = join(c)
    take(c, cl, cid)

    async def broken(event):  # an injected bug in a drag callback
        raise ValueError("injected drag fault")

    c.clients[cid].knobs["right"].on_drag("left", modifier="shift")(broken)
    try:
        drag(cl, cid, "start", (0.3, 0.8))
        drag(cl, cid, "update", (0.3, 0.76))
        assert wait_for(lambda: c.sticks["left"].value[1] > 0.4, 5)
        right = {
            "type": "SceneNodeDragMessage",
            "phase": "start",
            "name": "/hud/right_knob",
            "instance_index": None,
            "start_position": [0.0, 0.0, 3.0],
            "start_screen_pos": [0.6, 0.8],
            "end_position": [0.0, 0.0, 3.0],
            "end_screen_pos": [0.6, 0.8],
            "button": "left",
            "modifier": "shift",
            "owner": str(cid),
        }
        cl.send(right)
        assert wait_for(lambda: c.input_faults, 5)
        assert c.sticks["left"].value == (0.0, 0.0)  # every input dropped, not only the broken one
        assert wait_for(lambda: not c.loop.command.enable, 2)
    finally:
        cl.close()
    assert "injected drag fault" in c.input_faults[-1] and "broken()" in c.input_faults[-1]
    assert any("Traceback" in r.getMessage() for r in caplog.records)


def test_origin_policy_pure():
    from awp_console.console.access import OriginPolicy, normalise_origin
    from awp_console.errors import InputError

    p = OriginPolicy.for_console("127.0.0.1", 8080)
    assert p.check("http://localhost:8080")[0] and p.check("http://[::1]:8080")[0]
    assert p.check("HTTP://127.0.0.1:8080")[0] and p.check(None)[0]
    for bad in (
        "http://localhost:8081",
        "http://evil.example:8080",
        "null",
        "file://",
        "http://u:p@localhost:8080",
        "http://localhost:8080/path",
        "ws://localhost:8080",
        "x" * 1000,
    ):
        assert not p.check(bad)[0], bad
    assert normalise_origin("https://a.example") == "https://a.example:443"
    wide = OriginPolicy.for_console("0.0.0.0", 8080)
    assert wide.check("http://127.0.0.1:8080")[0] and not wide.check("http://evil.example:8080")[0]
    lan = OriginPolicy.for_console("192.168.7.3", 8080)
    assert lan.check("http://192.168.7.3:8080")[0] and not lan.check("http://localhost:8080")[0]
    with pytest.raises(InputError, match="--allow-origin"):
        OriginPolicy.for_console("127.0.0.1", 8080, ("not an origin",))


def test_after_an_input_fault_enable_needs_a_release():
    from awp_console.console.arbitration import Access, Arbiter

    arb = Arbiter(Access(), 0.5)
    arb.connect(1)
    arb.request(1)
    arb.enable_hold(1, 0.0)
    assert arb.update(0.1, True).enabled
    arb.fault_stop()
    for t in (0.15, 0.2, 0.3):
        arb.enable_hold(1, t)  # the hold stream goes on
        assert not arb.update(t, True).enabled
    arb.enable_release(1, 0.35)
    arb.enable_hold(1, 0.4)
    assert arb.update(0.45, True).enabled


def test_serve_pin_and_origin_options_fail_in_one_line():
    import subprocess
    import sys

    def serve(*args, env=None):
        import os

        e = dict(os.environ, **(env or {}))
        e.pop("AWP_OPERATOR_PIN", None) if env is None else None
        return subprocess.run(
            [sys.executable, "-m", "awp_console", "serve", "--port", "0", *args],
            capture_output=True,
            text=True,
            timeout=60,
            env=e,
        )

    r = serve("--allow-origin", "evil")
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "--allow-origin 'evil'" in r.stderr
    r = serve("--operator-pin", "12")  # deprecated (warns: the process list) and too short
    lines = r.stderr.splitlines()
    assert r.returncode == 1 and len(lines) == 2 and "process list" in lines[0] and "4..64" in lines[1]
    r = serve(env={"AWP_OPERATOR_PIN": "12é"})
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "AWP_OPERATOR_PIN" in r.stderr


def test_a_write_to_a_departed_browser_s_page_is_dropped_without_viser_s_warning(console):
    """The console writes a browser's own handles from several threads and the browser can
    leave between any check and the write (CI saw viser's "Queued a ... on a closed connection"
    from the page build and the role refresh): for a console's connection that write is
    sanctioned; without the scope it is what viser warns of."""
    import warnings

    c = console
    cl, cid = join(c)
    cp = c.clients[cid]
    client = c.server.get_clients()[cid]
    buf = client._websock_connection.get_message_buffer()
    cl.close()
    assert wait_for(lambda: buf.done and cid not in c.clients, 10)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        cp.role.content = "written after the browser left"
    assert not [w for w in seen if "closed connection" in str(w.message)]
    buf._sanctioned_dead_writes -= 1  # the scope the site took at connect, given back
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        cp.role.content = "and again, unsanctioned"
    assert [w for w in seen if "closed connection" in str(w.message)]


def test_a_write_after_the_console_stopped_is_dropped_without_viser_s_warning(machine):
    """A browser's connect callback can still be running while the console stops (CI saw the
    warning at a test's teardown, from the role refresh of a page build): the stopped server's
    broadcast writes are sanctioned too."""
    import warnings

    c = make_console(machine)
    c.stop()
    buf = c.server._websock_server.get_message_buffer()
    assert buf.done
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        c.ui.holder_text.content = "written after the stop"
    assert not [w for w in seen if "closed connection" in str(w.message)]
