"""The classroom in several processes (``serve --classroom N --processes P``): the parent's
instructor actions reach a worker's station, a dead worker is lost (not waited on), a dead
parent leaves no twin running and stop() leaves no child process. Real processes, servers and
twins throughout."""

from __future__ import annotations

import json
import logging
import os
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from awp_console.config import load_machine
from awp_console.console.browser import wait_for
from awp_console.console.classroom import parse_slots
from awp_console.console.classroom_processes import (
    LOST,
    NOT_ANSWERING,
    ProcessClassroom,
    RemoteStation,
    auto_processes,
    parse_processes,
    split,
)
from awp_console.console.options import ServeOptions
from awp_console.console.station_handle import LocalStation
from awp_console.errors import InputError


def children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the live child processes of ``pid`` (from /proc), multiprocessing's
    resource tracker aside (it lives as long as the process that started a spawn child)."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()  # state, ppid, ...
        if int(fields[1]) == pid and fields[0] != "Z" and "resource_tracker" not in cmd:
            out.append((int(d.name), cmd))
    return out


def station_children() -> list[tuple[int, str]]:
    return [(p, cmd) for p, cmd in children(os.getpid()) if "multiprocessing" in cmd]


@pytest.fixture(scope="module")
def room():
    r = ProcessClassroom(load_machine("awp24"), ServeOptions(port=0), parse_slots("anna,ben,cleo"), 2)
    r.start()
    yield r
    r.stop()


def stats_of(room, index: int) -> dict:
    return next(s for p in room.stats() for s in p["stations"] if s["index"] == index)


# -- the rule and the values ---------------------------------------------------------------------
def test_auto_rule_one_process_up_to_ten_stations_then_one_per_ten_up_to_the_cores():
    assert [auto_processes(n, cpus=2) for n in (1, 10, 11, 20, 21, 40)] == [1, 1, 2, 2, 2, 2]
    assert [auto_processes(n, cpus=8) for n in (10, 11, 21, 40)] == [1, 2, 3, 4]
    assert auto_processes(40, cpus=1) == 1
    assert parse_processes("auto", 4) == 1 and parse_processes(" 2 ", 4) == 2


@pytest.mark.parametrize("text", ["0", "5", "two", "-1", "1.5", ""])
def test_bad_processes_are_one_line_naming_the_option_and_the_range(text):
    with pytest.raises(InputError) as e:
        parse_processes(text, 4)
    assert "--processes" in str(e.value) and "1..4" in str(e.value) and "\n" not in str(e.value)


def test_slices_are_contiguous_and_the_parents_is_never_the_larger():
    assert split(3, 2) == [(0, 1), (1, 3)]
    assert split(4, 2) == [(0, 2), (2, 4)]
    s = split(23, 3)
    assert s[0][0] == 0 and s[-1][1] == 23 and all(a[1] == b[0] for a, b in zip(s, s[1:]))
    assert s[0][1] - s[0][0] <= min(hi - lo for lo, hi in s[1:])


def test_cli_refuses_a_bad_processes_value_in_one_line():
    p = subprocess.run(
        [sys.executable, "-m", "awp_console", "serve", "--classroom", "2", "--processes", "3", "--port", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert p.returncode == 1 and "Traceback" not in p.stderr
    assert p.stderr.strip().count("\n") == 0 and "--processes 3" in p.stderr and "1..2" in p.stderr


# -- a 2-process classroom ------------------------------------------------------------------------
def test_the_parent_hosts_the_first_slice_and_a_worker_the_rest(room):
    kinds = [type(h) for h in room.handles]
    assert kinds == [LocalStation, RemoteStation, RemoteStation]
    assert [h.station.index for h in room.handles] == [1, 2, 3]
    assert [h.station.name for h in room.handles] == ["anna", "ben", "cleo"]
    (w,) = room.workers
    assert w.proc.is_alive() and w.proc.pid != os.getpid()
    assert [p for p, _ in station_children()] == [w.proc.pid]


def test_every_station_and_the_instructor_page_answer_http(room):
    for url in [h.url for h in room.handles] + [room.instructor.url]:
        with urllib.request.urlopen(url, timeout=10) as r:
            assert r.status == 200
    assert len({h.url for h in room.handles}) == 3


def test_the_instructor_takes_over_and_hands_back_a_workers_station(room):
    h = room.handles[1]
    assert h.do("take_over") == "ground control holds the station"
    assert h.holds() and "control: **ground control**" in h.live_text()
    assert wait_for(lambda: room.instructor.state()["stations"][1]["holder"] == "ground control", 5)
    assert "handed back" in h.do("hand_back")
    assert not h.holds() and "control: **nobody**" in h.live_text()


def test_pause_freezes_a_workers_twin_and_resume_runs_it(room):
    h = room.handles[2]
    assert wait_for(lambda: stats_of(room, 3)["time_s"] > 0.5, 20)
    assert h.do("pause") == "paused"
    t = stats_of(room, 3)["time_s"]
    time.sleep(0.3)
    assert stats_of(room, 3)["time_s"] == t and "twin paused" in h.live_text()
    assert h.do("resume") == "running"
    assert wait_for(lambda: stats_of(room, 3)["time_s"] > t + 0.3, 10)


def test_an_injected_fault_shows_in_the_workers_twin_and_clears(room):
    h = room.handles[1]
    assert h.do("inject", "chassis_tilt") == "chassis_tilt injected"
    assert stats_of(room, 2)["injected"] == ("chassis_tilt",) and stats_of(room, 3)["injected"] == ()
    assert wait_for(lambda: "tilt: chassis at" in h.live_text(), 10), h.live_text()
    assert "tilt" not in room.handles[2].live_text()
    h.do("clear_faults")
    assert stats_of(room, 2)["injected"] == ()
    assert wait_for(lambda: "tilt: chassis" not in h.live_text(), 10)


def test_refusals_from_a_worker_come_back_as_their_one_line(room):
    h = room.handles[2]
    with pytest.raises(InputError, match="fault 'bogus': expected one of") as e:
        h.do("inject", "bogus")
    assert "\n" not in str(e.value) and "Traceback" not in str(e.value)
    with pytest.raises(InputError, match="exercise 'nope'"):
        h.do("set_exercise", "nope")
    with pytest.raises(InputError, match="instructor action 'explode'"):
        h.do("explode")
    assert stats_of(room, 3)["injected"] == ()


def test_the_estop_reaches_a_workers_station(room):
    h = room.handles[2]
    assert "e-stop latched" in h.do("estop")
    assert wait_for(lambda: "E-STOP" in h.live_text(), 5)


# -- failures -------------------------------------------------------------------------------------
def test_a_killed_worker_is_lost_and_refused_at_once_and_stop_leaves_no_child(caplog):
    caplog.set_level(logging.ERROR)
    before = station_children()  # the module's classroom's worker, if it runs
    r = ProcessClassroom(load_machine("awp24"), ServeOptions(port=0), parse_slots("anna,ben"), 2)
    try:
        r.start()
        h = r.handles[1]
        assert "control:" in h.live_text()
        # a worker that hangs: the live view waits once (0.5 s), then says so at once
        os.kill(r.workers[0].proc.pid, signal.SIGSTOP)
        try:
            t0 = time.monotonic()
            assert h.live_text() == NOT_ANSWERING and h.live_text() == NOT_ANSWERING
            assert time.monotonic() - t0 < 1.5
            with pytest.raises(InputError, match=r"^station 2 \(ben\): its process does not answer$"):
                h.do("pause")
            assert time.monotonic() - t0 < 4.0
        finally:
            os.kill(r.workers[0].proc.pid, signal.SIGCONT)
        # answered again, each request its own answer (the late ones are dropped)
        assert h.do("take_over") == "ground control holds the station" and h.holds()
        assert h.do("resume") == "running"  # the late pause reached the worker after all
        os.kill(r.workers[0].proc.pid, signal.SIGKILL)
        assert wait_for(lambda: h.lost, 3), "the dead worker was not noticed"
        t0 = time.monotonic()
        with pytest.raises(InputError) as e:
            h.do("take_over")
        assert time.monotonic() - t0 < 3.0
        assert str(e.value) == "station 2 (ben): its process does not answer"
        assert h.live_text() == LOST
        assert "control:" in r.handles[0].live_text()  # the parent's station runs on

        # the worker is marked lost before its line is logged (the refusal comes first): the
        # line follows from the thread that noticed, once, however late that thread runs
        def lost():
            return [rec for rec in caplog.records if "ended" in rec.getMessage()]

        assert wait_for(lambda: lost(), 3), "the lost worker was not logged"
        time.sleep(0.2)
        assert len(lost()) == 1 and "2 (ben)" in lost()[0].getMessage()
    finally:
        r.stop()
    assert station_children() == before


def test_a_worker_that_cannot_start_is_one_line_and_the_others_stop():
    from awp_console.console.classroom import plan_ports

    before = station_children()
    with socket.socket() as held:  # station 2's port (the worker's first) is taken
        held.bind(("127.0.0.1", 0))
        held.listen()
        taken = held.getsockname()[1]
        a, c, instr = plan_ports("127.0.0.1", 0, 3)
        opts = ServeOptions(port=a)  # consecutive ports were asked for: the taken one is named
        with pytest.raises(InputError) as e:
            ProcessClassroom(load_machine("awp24"), opts, parse_slots("3"), 2, ports=(a, taken, c, instr))
    assert f"port {taken}" in str(e.value) and "\n" not in str(e.value)
    assert station_children() == before


def running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def serve_in_two_processes():
    """``serve --classroom 2 --processes 2`` in its own session (as a terminal's job): (the
    process, its worker's pid) once it printed its stations."""
    p = subprocess.Popen(
        [sys.executable, "-m", "awp_console", "serve", "--classroom", "2", "--processes", "2", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,  # read after the end, for the assertion messages
        text=True,
        start_new_session=True,
        # Ctrl-C as at a terminal: a shell's background job (`make test &`, CI runners) inherits
        # SIGINT ignored, and Python then never raises KeyboardInterrupt
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    t_end = time.monotonic() + 120
    lines: list[str] = []
    while time.monotonic() < t_end and not any("instructor:" in ln for ln in lines):
        line = p.stdout.readline()
        if not line:
            break
        lines.append(line)
    assert any("instructor:" in ln for ln in lines), "".join(lines)
    assert any("2 processes" in ln for ln in lines), "".join(lines)
    workers = [pid for pid, cmd in children(p.pid) if "multiprocessing" in cmd]
    assert len(workers) == 1
    return p, workers[0]


def test_a_dead_parent_leaves_no_twin_running():
    """The classroom's parent is killed (no stop): its worker sees its pipe close and ends."""
    p, worker = serve_in_two_processes()
    try:
        p.kill()
        p.wait(10)
        assert wait_for(lambda: not running(worker), 15), "the worker outlived its parent"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)


def test_ctrl_c_stops_the_classroom_and_its_worker():
    """Ctrl-C reaches the whole job (the worker too, which leaves the stop to its parent)."""
    p, worker = serve_in_two_processes()
    try:
        os.killpg(p.pid, signal.SIGINT)
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 0, out[-3000:]
        assert not running(worker)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(10)


def test_stop_joins_every_worker_and_leaves_no_child(room):
    (w,) = room.workers
    room.stop()
    assert not w.proc.is_alive() and w.proc.exitcode == 0, w.proc.exitcode
    assert station_children() == []


JSON_AFTER_A_CLASSROOM = """
import contextlib, json, sys
from awp_console.config import load_machine
from awp_console.console.classroom_processes import ProcessClassroom
from awp_console.console.options import ServeOptions

with contextlib.redirect_stdout(sys.stderr):  # as `bench --json` runs its benches
    room = ProcessClassroom(load_machine("awp24"), ServeOptions(port=0), ("a", "b"), 2, with_instructor=False)
    room.start()
    room.stop()
print(json.dumps({"stations": 2}))
"""


def test_a_workers_output_stays_off_a_json_stdout():
    """``bench --json`` keeps stdout for its one document: a worker's viser banners and
    "Server stopped" lines (its own stdout, inherited) go to stderr."""
    p = subprocess.run([sys.executable, "-c", JSON_AFTER_A_CLASSROOM], capture_output=True, text=True, timeout=180)
    assert p.returncode == 0, p.stderr[-2000:]
    assert json.loads(p.stdout) == {"stations": 2}, p.stdout[:500]
    assert "Server stopped" in p.stderr  # the workers' and the parent's servers said so, there
