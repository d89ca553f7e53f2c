"""The training exercises: the shipped files load and validate, bad files are one clear line,
every exercise's scripted driver passes its own criteria on the twin, careless drivers fail
them, attempts start from the exercise's pose, and the `exercise` command's JSON contract."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.config.exercise import TASK_METRICS, exercise_ids, load_exercise, load_exercises
from awp_console.errors import ConfigError
from awp_console.link.twin import TwinLink
from awp_console.runtime import MachineLoop
from awp_console.training.attempt import run_batch
from awp_console.training.autopilot import autopilot, bad_driver

M = load_machine("awp24")
REQUIRED_TASKS = {"familiarisation", "targets", "edge", "precision_stop", "smooth", "overload", "fault", "cartesian"}


def test_at_least_eight_exercises_covering_the_training_tasks():
    exs = load_exercises()
    assert len(exs) >= 8
    assert REQUIRED_TASKS <= {e.task for e in exs}
    for e in exs:
        assert e.guidance.strip() and e.reference.strip() and e.title.strip()
        assert e.time_limit_s > 0 and e.criteria
        for c in e.criteria:
            assert c.unit == TASK_METRICS[e.task][c.metric]
    assert {f.fault for f in load_exercise("overload").faults} == {"overload"}
    assert load_exercise("smooth").shaper == "none"
    assert all(abs(t.x_m) > 0 for t in load_exercise("targets").targets) and len(load_exercise("targets").targets) == 3
    assert load_exercise("targets").tolerance_m == 0.15


GOOD = """\
kind: exercise
id: mine
title: t
reference: r
task: targets
guidance: g
time_limit_s: 30
start: {theta1_deg: 0, theta2_deg: -75, l3_m: 10, theta5_deg: 0}
targets: [{x_m: 10, y_m: 0, z_m: 3}]
criteria:
  - {metric: targets_reached, op: ">=", threshold: 1, unit: count}
"""


@pytest.mark.parametrize(
    "old, new, key, message",
    [
        ("metric: targets_reached", "metric: speed", "criteria[0].metric", "unknown metric 'speed' for task 'targets'"),
        ("unit: count", "unit: m", "criteria[0].unit", "unit 'm' is wrong: targets_reached is in count"),
        ('op: ">="', 'op: "=="', "criteria[0].op", "wrong value '=='"),
        ("task: targets", "task: juggling", "task", "wrong value 'juggling'"),
        ("time_limit_s: 30", "time_limit_s: -1", "time_limit_s", "out of range"),
        ("targets: [{x_m: 10, y_m: 0, z_m: 3}]", "targets: []", "targets", "needs at least one target"),
        ("guidance: g\n", "", "guidance", "missing key"),
        ("task: targets", "task: targets\nshaper: magic", "shaper", "unknown shaper 'magic'"),
        (
            "task: targets",
            "task: targets\nfaults: [{fault: meteor, at_s: 1}]",
            "faults[0].fault",
            "unknown fault 'meteor'",
        ),
        (
            "task: targets",
            "task: targets\nfaults: [{fault: overload, at_s: 99}]",
            "faults[0].at_s",
            "is not before time_limit_s",
        ),
    ],
)
def test_a_bad_exercise_file_names_file_and_key(tmp_path, old, new, key, message):
    assert old in GOOD
    p = tmp_path / "mine.yaml"
    p.write_text(GOOD.replace(old, new))
    with pytest.raises(ConfigError) as e:
        load_exercise(p)
    assert e.value.file == str(p) and e.value.key_path == key
    assert message in e.value.message


def test_good_file_loads_and_unknown_id_is_refused(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text(GOOD)
    assert load_exercise(p).id == "mine"
    with pytest.raises(ConfigError, match="no such exercise: expected a YAML path or one of"):
        load_exercise("nonexistent")


def test_cli_bad_exercise_is_one_line_without_traceback(tmp_path):
    p = tmp_path / "mine.yaml"
    p.write_text(GOOD.replace("unit: count", "unit: m"))
    r = subprocess.run(
        [sys.executable, "-m", "awp_console", "exercise", "show", str(p)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 1 and r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "criteria[0].unit" in lines[0] and str(p) in lines[0]


@pytest.mark.parametrize("ex_id", exercise_ids())
def test_every_autopilot_passes_its_own_criteria(ex_id):
    ex = load_exercise(ex_id)
    r = run_batch(ex, M, autopilot(ex, M), "autopilot", seed=2)
    failed = [(c.metric, c.value, c.op, c.threshold) for c in r.criteria if not c.passed]
    assert r.passed, f"{ex_id}: failed {failed}"
    assert r.score == 100.0
    assert set(r.metrics) == set(TASK_METRICS[ex.task])
    assert r.duration_s <= ex.time_limit_s
    assert len(r.trace) == pytest.approx(r.duration_s * M.controller.rate_hz, abs=2)  # one row per control tick


@pytest.mark.parametrize(
    "ex_id, failing",
    [("smooth", "residual_rms_mps2"), ("overload", "reaction_s"), ("precision_stop", "min_clearance_m")],
)
def test_a_careless_driver_fails_the_criterion_it_breaks(ex_id, failing):
    ex = load_exercise(ex_id)
    r = run_batch(ex, M, bad_driver(ex, M), "careless", seed=2)
    assert not r.passed and r.score < 100.0
    assert failing in [c.metric for c in r.criteria if not c.passed]


def test_attempts_restart_from_the_start_pose_so_they_compare():
    ex = load_exercise("cartesian")
    loop = MachineLoop(M, TwinLink(M, seed=4))
    a = run_batch(ex, M, autopilot(ex, M), "x", loop=loop)
    b = run_batch(ex, M, autopilot(ex, M), "x", loop=loop)  # same twin, moved by the first attempt
    assert a.trace.array[0, 9:12] == pytest.approx(b.trace.array[0, 9:12], abs=1e-9)
    assert a.metrics == pytest.approx(b.metrics)
    s = ex.start
    j = b.trace.array[0]
    assert math.degrees(j[14]) == pytest.approx(s.theta2_deg, abs=0.3)  # measured theta2 at the start


def test_exercise_list_json_contract(capsys):
    assert main(["exercise", "list", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [e["id"] for e in d["exercises"]] == exercise_ids()
    for e in d["exercises"]:
        assert {"id", "title", "criteria"} <= set(e)
        assert all({"metric", "op", "threshold", "unit"} <= set(c) for c in e["criteria"])


def test_exercise_run_json_contract_records_the_attempt(tmp_path, capsys):
    db = tmp_path / "rec.sqlite"
    assert main(["exercise", "run", "cartesian", "--trainee", "Ann", "--autopilot", "--db", str(db), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert set(d) == {"id", "trainee", "passed", "score", "metrics", "record_id"}
    assert d["id"] == "cartesian" and d["trainee"] == "Ann" and d["passed"] is True and d["score"] == 100.0
    assert d["metrics"]["reach_gained_m"] >= 3.0
    assert isinstance(d["record_id"], int)
    assert main(["records", "show", str(d["record_id"]), "--db", str(db), "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["trainee"] == "Ann" and rec["passed"] is True and rec["metrics"] == pytest.approx(d["metrics"])


def test_exercise_run_without_autopilot_says_where_trainees_drive(capsys):
    assert main(["exercise", "run", "targets", "--trainee", "Ann"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--autopilot" in err[0] and "serve" in err[0]
