"""``awp-console watch``: a read-only client of a running console, run as a real subprocess against a
Console on the twin while a (raw websocket) holder jogs the lift (issue 10 item 9)."""

import http.server
import json
import socket
import subprocess
import sys
import threading

import pytest
from viser_raw import Holder, RawClient

from awp_console.config import load_machine
from awp_console.console.browser import wait_for
from awp_console.link import open_link

KEYS = {"t_s", "holder", "mode", "enabled", "reason", "joints", "tip", "demands", "alarms", "faults"}


def watch(*args, timeout=30):
    return subprocess.run(
        [sys.executable, "-m", "awp_console", "watch", *args], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="module")
def console():
    from awp_console.console.app import Console, ServeOptions

    m = load_machine("awp24")
    c = Console(m, open_link("twin", m), ServeOptions(port=0), port=0, display_hz=2.0)
    c.start()
    try:
        yield c
    finally:
        c.stop()


def test_watch_prints_json_lines_at_10_hz_and_sees_the_holder_move_the_boom(console):
    c = console
    cl = RawClient(c.url, origin=c.url).connect()
    assert wait_for(lambda: c.clients, 10)
    cid = max(c.clients)
    cl.click(c.clients[cid].take._impl.uuid)
    assert wait_for(lambda: c.arbiter.holder == cid, 5)
    h = Holder(cl, c.ui.jog[(1, 1)]._impl.uuid).start()
    try:
        assert wait_for(lambda: not c.loop.latest.demands.is_neutral(), 10)
        r = watch(c.url, "--seconds", "2", "--json")
    finally:
        h.stop()
        cl.close()
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]  # every line is one JSON object
    assert len(rows) >= 20, len(rows)  # >= 10 Hz over 2 s
    span = rows[-1]["t_s"] - rows[0]["t_s"]
    assert (len(rows) - 1) / span >= 10.0
    for row in rows:
        assert set(row) == KEYS
        assert set(row["joints"]) == {"theta1_deg", "theta2_deg", "l3_m", "theta5_deg"}
        assert set(row["tip"]) == {"x_m", "y_m", "z_m"}
        assert set(row["demands"]) == {"slew_m3s", "lift_m3s", "tele_m3s", "yaw_m3s"}
        assert isinstance(row["alarms"], list) and isinstance(row["faults"], list)
    assert all(row["holder"] == f"browser {cid}" for row in rows)
    assert sum(row["enabled"] for row in rows) > len(rows) // 2
    assert max(row["demands"]["lift_m3s"] for row in rows) > 0  # lifting
    th2 = [row["joints"]["theta2_deg"] for row in rows]
    assert abs(th2[-1] - th2[0]) > 0.05  # the boom moved (deg)
    # watching never takes control: once the holder's connection has gone (its close reaches
    # the server a moment later), nobody holds it
    assert wait_for(lambda: c.arbiter.holder is None, 5), c.arbiter.holder


def test_watch_live_line_without_json(console):
    r = watch(console.url, "--seconds", "1")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert len(lines) >= 10 and all("holder" in x and "th1" in x for x in lines)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_watch_errors_are_one_clear_line():
    r = watch(f"http://127.0.0.1:{free_port()}", "--seconds", "1")
    assert r.returncode != 0 and r.stderr.count("\n") == 1 and "cannot connect" in r.stderr
    r = watch("not a url")
    assert r.returncode != 0 and r.stderr.count("\n") == 1 and "expected http://host:port" in r.stderr
    r = watch("http://127.0.0.1:notaport")
    assert r.returncode != 0 and r.stderr.count("\n") == 1
    r = watch("http://127.0.0.1:80", "--seconds", "-1")
    assert r.returncode != 0 and "--seconds" in r.stderr


def test_watch_refuses_a_server_that_is_not_an_awp_console():
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    th = threading.Thread(target=srv.serve_forever, daemon=True)
    th.start()
    try:
        r = watch(f"http://127.0.0.1:{srv.server_address[1]}", "--seconds", "1")
    finally:
        srv.shutdown()
    assert r.returncode != 0 and r.stderr.count("\n") == 1 and "not an awp console" in r.stderr, r.stderr


def test_state_reads_the_controllers_reason_and_active_faults_when_it_has_them():
    import dataclasses

    from awp_console.console.state_api import state_dict
    from awp_console.control.controller import Controller, OperatorCommand
    from awp_console.runtime import MachineLoop
    from awp_console.signals import Fault

    m = load_machine("awp24")
    loop = MachineLoop(m, open_link("twin", m), Controller(m))
    snap = loop.run(0.5, OperatorCommand(enable=True, sticks=(0.0, 0.5, 0.0, 0.0)))[-1]
    s = state_dict(snap, "browser 3", "enabled", ("INPUT FAULT x",))
    assert s["holder"] == "browser 3" and s["enabled"] and s["demands"]["lift_m3s"] > 0
    assert s["reason"] == getattr(snap.status, "reason", None) or "enabled"
    assert "INPUT FAULT x" in s["alarms"] and json.dumps(s, allow_nan=False)
    later = snap.status._replace(reason="command stale", faults_active=(Fault(5001, 2, "lift laser erratic"),))
    s = state_dict(dataclasses.replace(snap, status=later), None, "enabled")
    assert s["reason"] == "command stale" and s["faults"] == ["lift laser erratic (SPN 5001 FMI 2)"]
    assert state_dict(None, None, "waiting")["joints"] is None
