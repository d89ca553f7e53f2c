"""Every command with --json prints exactly one JSON document on stdout (progress, banners and
logs go to stderr). Each command runs as a real subprocess, from a folder outside the repository."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

CASES = {
    "kinematics-fk": ["kinematics", "--fk", "10", "-45", "15", "5", "--json"],
    "kinematics-ik": ["kinematics", "--ik", "10", "2", "8", "0", "--json"],
    "shaper-fixed": ["shaper", "--kind", "ei", "--omega", "9.2", "--zeta", "0.026", "--json"],
    "shaper-table": ["shaper", "--kind", "tvzv", "--l3", "15", "--json"],
    "ringdown": ["experiment", "ringdown", "--l3", "12", "--seconds", "3", "--csv", "ring.csv", "--json"],
    "modes": ["experiment", "modes", "--seconds", "3", "--json"],
    "tracking": ["experiment", "tracking", "--legs", "1", "--sdc", "on", "--no-report", "--json"],
    "calibrate": [
        "experiment",
        "calibrate",
        "--l3",
        "10",
        "20",
        "--axis",
        "lift",
        "--payload-kg",
        "0",
        "--record-s",
        "4",
        "--table-points",
        "2",
        "--jobs",
        "1",
        "--no-report",
        "--json",
    ],
    "shaping-with-report": [
        "experiment",
        "shaping",
        "--l3",
        "15",
        "--shapers",
        "none",
        "tvzv",
        "--move-s",
        "1",
        "--window-s",
        "2",
        "--max-settle-s",
        "5",
        "--jobs",
        "1",
        "--out",
        "rep",
        "--json",
    ],
    "fbtb-table1": ["experiment", "fbtb-table1", "--tuning", "2m", "--json"],
    "fbtb-modes": ["experiment", "fbtb-modes", "--json"],
    "bench": ["bench", "--only", "controller_tick", "--json"],
    "exercise-list": ["exercise", "list", "--json"],
    "exercise-run": ["exercise", "run", "fault", "--trainee", "T", "--autopilot", "--db", "rec.sqlite", "--json"],
}


def _run(args: list[str], cwd: Path, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "awp_console", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


@pytest.mark.parametrize("name", list(CASES))
def test_stdout_is_one_json_document(name, tmp_path):
    r = _run(CASES[name], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    doc = json.loads(r.stdout)  # the whole of stdout: one document, nothing before or after
    assert isinstance(doc, dict) and doc
    if name == "bench":  # the machine's own speed before and after the figures (bench/machine.py)
        assert doc["controller_tick_us_median"] > 0
        assert 0 < doc["machine_ref_loop_ns"] < 1e5 and 0 < doc["machine_ref_loop_ns_end"] < 1e5
    if name == "shaping-with-report":
        assert Path(doc["report"]).is_absolute() or (tmp_path / doc["report"]).is_file()


def test_replay_json_of_a_recorded_log(tmp_path):
    r = _run(["record", "--seconds", "1", "--log", "run.log"], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    r = _run(["replay", "run.log", "--no-console", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)


def test_json_with_verbose_logging_keeps_stdout_clean(tmp_path):
    r = _run(["-vv", "experiment", "fbtb-modes", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    json.loads(r.stdout)


VISER_UNDER_BENCH = """
import json, sys
import viser
from awp_console.commands.bench import output_to_stderr
with output_to_stderr():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=True)  # prints its banner
    server.stop()  # viser's thread prints "(viser) Server stopped"
print(json.dumps({"port": server.get_port()}))
"""


def test_viser_banner_and_stop_line_go_to_stderr_under_bench(tmp_path):
    """What `bench --only console --json` does around its viser server (that bench itself runs
    headless Chromium for minutes; `make bench` runs it)."""
    r = subprocess.run(
        [sys.executable, "-c", VISER_UNDER_BENCH],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert json.loads(r.stdout)["port"] > 0
    assert "Server stopped" in r.stderr
