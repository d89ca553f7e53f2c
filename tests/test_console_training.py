"""Exercises in the browser (issue 11 items 2, 3, 7): real headless Chromium on one console.

A trainee types their name and signs in, picks an exercise from the list by its title, starts it;
the exercise's scripted driver (the autopilot, or the careless one) drives through the loop's
command on the server side; the page shows PASS or FAIL as the criteria say, and the record is
in ``awp-console records export --csv`` run as a real subprocess on the test's SQLite file.
The attempts run on the console's own loop, stepped by a test thread (about twice real time)
instead of the pacer: on this loaded 2-core box paced ticks start late now and then, and the
machine then stops motion until the sticks come back to neutral (as it must), which a timed
script cannot do. Everything else (listeners, command, display, page) is the console's.
The instructor injects a fault and the trainee's page shows the machine's alarm; a replay drives
the page from the stored trace and never the machine.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
import threading
import time
from contextlib import contextmanager

import pytest

from awp_console.config import load_machine
from awp_console.console import instructor_actions as act
from awp_console.console.app import Console
from awp_console.console.browser import chromium_browser, click_button, wait_for
from awp_console.console.exercise_run import check_trainee_name
from awp_console.console.options import ServeOptions, open_machine_link
from awp_console.errors import InputError
from awp_console.training.autopilot import autopilot, bad_driver

DEG = math.pi / 180
EXERCISE = "smooth"
TITLE = "Smooth operation (shaper off)"
NAME = "Anna Schmidt"


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    db = tmp_path_factory.mktemp("records") / "records.sqlite"
    m = load_machine("awp24")
    opts = ServeOptions(port=0, records_db=str(db))
    c = Console(m, open_machine_link(opts, m), opts, display_hz=10.0)  # less load on a busy machine
    c.start()
    try:
        with chromium_browser() as (pw, browser):
            page = browser.new_context(viewport={"width": 800, "height": 500}).new_page()
            page.goto(c.url)
            assert wait_for(lambda: len(c.clients) > 0, 90), "browser did not connect"
            cid = max(c.clients)
            for _ in range(20):
                click_button(page, "take control", timeout_s=60)
                if wait_for(lambda: c.arbiter.holder == cid, 3):
                    break
            assert c.arbiter.holder == cid
            yield c, page, db
    finally:
        c.stop()


def text(page) -> str:
    return page.evaluate("() => document.body.innerText")


def centre_of(page, selector: str) -> tuple[float, float]:
    assert wait_for(lambda: page.evaluate(f'() => !!document.querySelector("{selector}")'), 60), selector
    return page.evaluate(f"""() => {{ const e = document.querySelector("{selector}");
        e.scrollIntoView({{block: 'center'}}); const r = e.getBoundingClientRect();
        return [r.x + r.width / 2, r.y + r.height / 2]; }}""")


def field(handle) -> str:
    """The input element of a viser GUI field (its label is ``<label for=UUID>``)."""
    return f".mantine-Flex-root:has(label[for='{handle._impl.uuid}']) input"


def type_into(page, handle, value: str) -> None:
    page.mouse.click(*centre_of(page, field(handle)))
    page.keyboard.press("Control+A")
    page.keyboard.type(value)
    assert wait_for(lambda: handle.value == value, 10), f"the field holds {handle.value!r}"


def pick(page, handle, option: str) -> None:
    """Open a viser dropdown and click one of its options (real mouse clicks)."""
    page.mouse.click(*centre_of(page, field(handle)))
    opt = '[role="option"]'
    find = f"""() => {{ for (const o of document.querySelectorAll('{opt}')) {{
        if (o.textContent.trim() === {option!r}) {{ o.scrollIntoView({{block: 'center'}});
          const r = o.getBoundingClientRect(); if (r.width > 0) return [r.x + r.width / 2, r.y + r.height / 2]; }} }}
        return null; }}"""
    assert wait_for(lambda: page.evaluate(find) is not None, 20), f"no option {option!r}"
    page.mouse.click(*page.evaluate(find))
    assert wait_for(lambda: handle.value == option, 10), f"the dropdown holds {handle.value!r}"


@contextmanager
def stepped(loop):
    """``loop`` stepped by a thread of the test (unpaced, a tick every half period), then paced again."""
    loop.stop()
    done = threading.Event()

    def run() -> None:
        while not done.is_set():
            loop.step()
            time.sleep(loop.dt_s / 2)

    th = threading.Thread(target=run, name="test-stepper", daemon=True)
    th.start()
    try:
        yield
    finally:
        done.set()
        th.join(timeout=5.0)
        loop.start()


def test_names_are_checked_in_one_line():
    assert check_trainee_name("  Anna  ") == "Anna"
    for bad, words in (("", "empty"), ("x" * 41, "at most 40"), ("a\tb", "not allowed"), ("<b>", "not allowed")):
        with pytest.raises(InputError) as e:
            check_trainee_name(bad)
        assert words in str(e.value) and "\n" not in str(e.value)


def test_the_pages_estop_reset_is_in_the_trace(tmp_path):
    """A trainee's reset on the page (the controller's latch let go) is marked in the trace."""
    from awp_console.console.exercise_run import ExerciseRun
    from awp_console.control.controller import OperatorCommand
    from awp_console.link.twin import TwinLink
    from awp_console.runtime import MachineLoop

    m = load_machine("awp24")
    loop = MachineLoop(m, TwinLink(m, seed=2))
    run = ExerciseRun(m, loop, tmp_path / "r.sqlite")
    loop.add_listener(run.on_tick)
    run.start("familiarisation", NAME)
    loop.set_command(OperatorCommand(estop=True))
    for _ in range(20):
        loop.step()
    assert loop.latest.status.estop_latched
    loop.set_command(OperatorCommand())
    with loop.locked():
        loop.controller.reset_estop()  # what the page's reset button does
    for _ in range(5):
        loop.step()
    col = run.attempt.trace.col("reset")
    assert col.sum() == 1.0 and col[20] == 1.0
    run.stop()


def test_serve_refuses_a_bad_records_file_in_one_line(tmp_path):
    bad = tmp_path / "not-records.sqlite"
    bad.write_text("hello, not SQLite\n" * 100)
    for db, words in ((tmp_path, "is a folder"), (bad, "not an awp-console records file")):
        p = subprocess.run(
            [sys.executable, "-m", "awp_console", "serve", "--port", "0", "--db", str(db)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert p.returncode == 1 and words in p.stderr, p.stderr
        assert p.stderr.strip().count("\n") == 0 and "Traceback" not in p.stderr


def run_attempt(c, page, verdict: str) -> tuple[int, bool, float]:
    """Press Start; the attempt ends with ``verdict`` on the page; (record id, passed, score)."""
    tp = c.training
    click_button(page, "Start exercise")
    assert wait_for(lambda: tp.run.running, 20), "the attempt did not start"
    att = tp.run.attempt
    assert wait_for(lambda: "EXERCISE RUNNING" in text(page), 30)
    assert wait_for(lambda: att.finished, 120), f"the attempt did not end ({att.time_s:.1f} s)"
    assert wait_for(lambda: tp.run.saved.is_set(), 20) and tp.run.save_error is None
    r = att.result
    assert r.passed == all(x.passed for x in r.criteria)  # as its criteria say
    assert r.passed is (verdict == "PASS"), [(x.metric, x.value, x.threshold) for x in r.criteria]
    assert wait_for(lambda: f"{verdict}: score {r.score:.1f}" in text(page), 30)
    assert wait_for(lambda: f"stored as record {tp.run.record_id}" in text(page), 30)
    return tp.run.record_id, r.passed, r.score


def test_a_trainee_signs_in_and_the_exercise_passes_or_fails_as_its_criteria_say(env):
    c, page, db = env
    tp = c.training
    type_into(page, tp.name, "x" * 45)
    click_button(page, "sign in")
    assert wait_for(lambda: "trainee name: 45 characters, at most 40" in text(page), 30)
    assert tp.run.trainee is None
    type_into(page, tp.name, NAME)
    click_button(page, "sign in")
    assert wait_for(lambda: f"signed in: {NAME}" in text(page), 30)
    pick(page, tp.pick, TITLE)
    assert wait_for(lambda: "vibration shaper OFF" in text(page), 20), "no guidance"  # its guidance
    assert "time limit 60 s" in text(page)

    outcomes = []
    for driver, verdict in ((autopilot, "PASS"), (bad_driver, "FAIL")):
        tp.run.driver_factory = driver  # the scripted operator, through the loop's command
        with stepped(c.loop):
            outcomes.append(run_attempt(c, page, verdict))
    tp.run.driver_factory = None

    out = db.parent / "attempts.csv"
    p = subprocess.run(
        [sys.executable, "-m", "awp_console", "records", "export", "--csv", str(out), "--db", str(db)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    rows = {int(r["id"]): r for r in csv.DictReader(out.open())}
    for rid, passed, score in outcomes:
        r = rows[rid]
        assert r["trainee"] == NAME and r["exercise"] == EXERCISE
        assert r["passed"].lower() in (("1", "true") if passed else ("0", "false"))
        assert float(r["score"]) == pytest.approx(score)


def truth(c) -> tuple[float, ...]:
    j = c.loop.latest.truth.joints
    return (j.theta1, j.theta2, j.l3, j.theta5)


def test_replay_shows_REPLAY_and_drives_the_view_not_the_machine(env):
    c, page, _ = env
    tp = c.training
    assert tp.run.record_id is not None, "needs the attempts of the test before"
    j0 = truth(c)
    click_button(page, "Replay last attempt")
    assert wait_for(lambda: "REPLAY" in text(page), 30)
    rp = tp.run.replay
    basket, moved, neutral = [], 0.0, True
    t_end = time.monotonic() + 6.0
    while time.monotonic() < t_end and tp.run.replay is not None:
        basket.append(tuple(c.scene.basket.position))
        cmd = c.loop.command
        neutral &= all(v == 0.0 for v in cmd.sticks) and not cmd.enable
        moved = max(moved, max(abs(a - b) for a, b in zip(truth(c), j0)))
        time.sleep(0.1)
    # the view follows the trace (the careless driver lifted the boom at full stick)
    spread = max(abs(a[2] - b[2]) for a in basket for b in basket)
    assert spread > 0.05, f"the basket did not move in the view ({spread:.3f} m)"
    assert tp.plot_accel.visible and tp.plot_flows.visible  # the replay plots
    assert len(tp.plot_flows.data[0]) > 10, "the replay plots got no data"
    assert neutral, "the machine got a command during the replay"
    assert moved < 0.02 * DEG, f"the twin moved {moved:.5f} during the replay"
    assert rp.duration_s > 5.0
    click_button(page, "Stop replay")
    assert wait_for(lambda: tp.run.replay is None and "REPLAY" not in text(page), 30)
    assert wait_for(lambda: not tp.plot_accel.visible, 10)


def test_the_instructors_pick_starts_it_and_a_fault_shows_as_the_machines_alarm(env):
    c, page, _ = env
    tp = c.training
    act.set_exercise(c, "cartesian")  # the instructor page's pick: Console.start_exercise
    assert tp.run.running and tp.run.attempt.exercise.id == "cartesian" and not tp.run.attempt.autopilot
    assert wait_for(lambda: "EXERCISE RUNNING" in text(page) and "Drive the tip in cartesian mode" in text(page), 30)
    assert c.mode == "cartesian"  # the page follows the exercise's mode
    assert "chassis at" not in text(page)
    act.inject(c, "chassis_tilt", tilt_deg=7.0)
    try:
        assert wait_for(lambda: "chassis at 7.0 deg > 5.0 deg" in text(page), 60)
        assert "chassis_tilt" not in text(page)  # what the machine shows, not what the instructor did
    finally:
        act.clear_faults(c)
    click_button(page, "Stop exercise")  # the trainee ends it early: scored and stored
    assert wait_for(lambda: tp.run.saved.is_set(), 30) and tp.run.save_error is None
    assert tp.run.attempt.result.ended_by == "trainee"
    assert wait_for(lambda: "FAIL: score" in text(page), 30)


def test_the_run_stores_the_attempt_and_a_replay_commands_neutral(tmp_path):
    """ExerciseRun on a loop stepped by hand (no browser): the autopilot's attempt passes, is
    stored, and its replay keeps the command neutral; the console's E-STOP beats the driver."""
    from awp_console.console.exercise_run import ExerciseRun
    from awp_console.control.controller import OperatorCommand
    from awp_console.link.twin import TwinLink
    from awp_console.runtime import MachineLoop
    from awp_console.training.records import Records

    m = load_machine("awp24")
    loop = MachineLoop(m, TwinLink(m, seed=1))
    latched = [False]  # the console's E-STOP latch
    run = ExerciseRun(m, loop, tmp_path / "r.sqlite", estop_latched=lambda: latched[0])
    loop.add_listener(run.on_tick)
    with pytest.raises(InputError, match="empty"):
        run.start(EXERCISE)  # nobody signed in
    run.sign_in(NAME)
    run.driver_factory = autopilot
    console_cmd = OperatorCommand(mode="open_loop")
    loop.set_source(lambda: run.command(console_cmd))  # the console's arbitration, pulled each tick
    run.start(EXERCISE)
    for _ in range(200):
        loop.step()
    assert run.command(console_cmd, estop_latched=False).enable  # the driver drives
    live = run.live_criteria()  # measured on the trace so far: raised a little, not 10 deg yet
    assert [c.label for c in live] == [c.label for c in run.attempt.exercise.criteria]
    assert 0.0 < live[0].measured < 10.0 and not live[0].passed
    stop = run.command(console_cmd, estop_latched=True)
    assert stop.estop and not stop.enable and all(v == 0.0 for v in stop.sticks)
    while run.running:
        loop.step()
        if len(run.attempt.trace) % 700 == 0:
            run.live_criteria()  # converted piecewise as the trace grows
    assert run.saved.wait(20) and run.save_error is None
    assert run.attempt.result.passed
    assert [(c.measured, c.passed) for c in run.live_criteria()] == [
        (r.value, r.passed) for r in run.attempt.result.criteria
    ]
    assert len(run._live[1]) > 1000  # the live copy grew with the trace
    with Records(tmp_path / "r.sqlite") as rec:
        row = rec.attempt(run.record_id)
    assert row["trainee"] == NAME and row["passed"] and row["trace_rows"] == len(run.attempt.trace)
    run.start(EXERCISE)  # again: E-STOP pressed between ticks, the driver's next command cannot undo it
    for _ in range(50):
        loop.step()
    latched[0] = True
    loop.step()
    loop.step()
    assert loop.command.estop and not loop.command.enable and loop.latest.status.estop_latched
    latched[0] = False
    run.stop()
    assert run.saved.wait(20) and not run.attempt.result.passed
    run.start_replay()
    cmd = run.command(OperatorCommand(mode="open_loop", sticks=(0.0, 1.0, 0.0, 0.0), enable=True), False)
    assert not cmd.enable and all(v == 0.0 for v in cmd.sticks)
    assert run.replay_row() is not None
    run.stop_replay()
    assert run.command(console_cmd, False) is console_cmd
