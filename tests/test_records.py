"""Trainee records in a real SQLite file: attempts stored with criteria, metrics and the trace,
read back for replay, listed, exported to CSV, reported as HTML with plots; bad files refused in
one line."""

from __future__ import annotations

import csv
import json
import sqlite3
import subprocess
import sys

import numpy as np
import pytest

from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.config.exercise import load_exercise
from awp_console.errors import InputError
from awp_console.training import records as records_mod
from awp_console.training.attempt import run_batch
from awp_console.training.autopilot import autopilot, bad_driver
from awp_console.training.records import SCHEMA_VERSION, Records, load_trace
from awp_console.training.trace import COLUMNS

M = load_machine("awp24")


@pytest.fixture(scope="module")
def attempts():
    """A passed and a failed real attempt (the smooth-operation exercise, autopilot and careless)."""
    ex = load_exercise("smooth")
    good = run_batch(ex, M, autopilot(ex, M), "Bea Trainee", seed=5)
    bad = run_batch(ex, M, bad_driver(ex, M), "Cal Trainee", seed=5)
    assert good.passed and not bad.passed
    return good, bad


@pytest.fixture
def db(tmp_path, attempts):
    path = tmp_path / "records.sqlite"
    with Records(path) as rec:
        ids = [rec.save(a) for a in attempts]
    return path, ids


def test_schema_has_a_version_and_the_tables(db):
    path, _ = db
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    assert {"trainees", "attempts", "criteria", "metrics", "traces"} <= tables
    con.close()


def test_an_attempt_round_trips_with_its_trace(db, attempts):
    path, (good_id, bad_id) = db
    good, bad = attempts
    with Records(path) as rec:
        d = rec.attempt(good_id)
        assert d["trainee"] == "Bea Trainee" and d["exercise"] == "smooth" and d["passed"] is True
        assert d["score"] == good.score and d["started_at"] == good.started_at and d["ended_at"] == good.ended_at
        assert [c["metric"] for c in d["criteria"]] == [c.metric for c in good.criteria]
        assert [c["value"] for c in d["criteria"]] == pytest.approx([c.value for c in good.criteria])
        assert d["metrics"] == pytest.approx(good.metrics)
        assert d["trace_rows"] == len(good.trace) and d["trace_rate_hz"] == 100.0
        assert rec.attempt(bad_id)["passed"] is False
        assert rec.trainees() == ["Bea Trainee", "Cal Trainee"]
    tr = load_trace(path, good_id)  # the replay API
    assert np.array_equal(tr.array, good.trace.array, equal_nan=True)
    assert tr.col("stick_1y").max() == pytest.approx(0.8)


def test_list_filters_and_unknown_ids(db):
    path, (good_id, _) = db
    with Records(path) as rec:
        assert [a["id"] for a in rec.attempts(trainee="Bea Trainee")] == [good_id]
        assert len(rec.attempts(exercise="smooth")) == 2 and rec.attempts(exercise="edge") == []
        with pytest.raises(InputError, match="no attempt with id 99"):
            rec.attempt(99)


def test_records_export_csv_one_row_per_attempt(db, tmp_path, capsys):
    path, ids = db
    out = tmp_path / "out.csv"
    assert main(["records", "export", "--csv", str(out), "--db", str(path)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [int(r["id"]) for r in rows] == ids
    assert {"trainee", "exercise", "started_at", "passed", "score"} <= set(rows[0])
    assert rows[0]["trainee"] == "Bea Trainee" and rows[0]["passed"] == "True" and float(rows[0]["score"]) == 100.0
    assert rows[1]["passed"] == "False" and float(rows[1]["score"]) < 100.0
    assert capsys.readouterr().out == ""


def test_records_list_and_export_json(db, capsys):
    path, ids = db
    assert main(["records", "list", "--json", "--db", str(path)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert [a["id"] for a in d["attempts"]] == ids
    assert main(["records", "export", "--json", "--db", str(path)]) == 0
    assert json.loads(capsys.readouterr().out) == d
    assert main(["records", "list", "--db", str(path)]) == 0
    text = capsys.readouterr().out
    assert "Bea Trainee" in text and "PASS" in text and "FAIL" in text


def test_html_report_with_plots(db, tmp_path):
    path, _ = db
    out = tmp_path / "bea.html"
    assert main(["records", "report", "Bea Trainee", "--html", str(out), "--db", str(path)]) == 0
    html = out.read_text()
    assert "Training record: Bea Trainee" in html and "PASS" in html
    assert html.count("data:image/png;base64,") == 2  # path and input plots of the one attempt
    assert "Cal Trainee" not in html


def test_html_report_without_matplotlib_says_so(db, tmp_path, monkeypatch, capsys):
    path, _ = db
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # as if the report extra were not installed
    out = tmp_path / "bea.html"
    assert main(["records", "report", "Bea Trainee", "--html", str(out), "--db", str(path)]) == 0
    assert "data:image/png" not in out.read_text() and "need matplotlib" in out.read_text()
    assert "pip install 'awp-console[report]'" in capsys.readouterr().err


def test_report_for_an_unknown_trainee_is_one_line(db, capsys):
    path, _ = db
    assert main(["records", "report", "Nobody", "--html", "x.html", "--db", str(path)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no attempts by trainee 'Nobody'" in err[0] and "Bea Trainee" in err[0]


def test_bad_records_files_are_one_line(tmp_path):
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"this is not a database" * 100)
    other = tmp_path / "other.sqlite"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE x (a)")
    con.execute("PRAGMA user_version = 7")
    con.commit()
    con.close()
    for path, message in (
        (junk, "not an awp-console records file"),
        (other, "schema version 7, this awp-console reads version 1"),
        (tmp_path / "missing.sqlite", "no such file"),
        (tmp_path, "is a folder"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "awp_console", "records", "list", "--db", str(path)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 1 and len(lines) == 1, r.stderr
        assert message in lines[0] and str(path) in lines[0]


def test_default_path_is_per_user(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "data"))
    monkeypatch.setitem(sys.modules, "platformdirs", None)
    assert records_mod.default_path() == tmp_path / "data" / "awp-console" / "records.sqlite"
    monkeypatch.delenv("XDG_DATA_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert records_mod.default_path() == tmp_path / "home" / ".local" / "share" / "awp-console" / "records.sqlite"


def test_trace_blob_keeps_every_column(attempts):
    from awp_console.training.trace import from_blob, to_blob

    tr = attempts[0].trace
    back = from_blob(to_blob(tr))
    assert back.array.shape == (len(tr), len(COLUMNS))
    assert np.array_equal(back.array, tr.array, equal_nan=True)
