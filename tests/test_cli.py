"""The command line as a user meets it: --version, help texts, logging and progress on stderr, and
bad arguments refused in one line (before any long run), never a traceback."""

from __future__ import annotations

import logging
import os
import pty
import select
import subprocess
import sys
import time
from pathlib import Path

import pytest

from awp_console import __version__
from awp_console.cli import _from_config, main


def _cli(args: list[str], cwd: Path | None = None, timeout: float = 120, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "awp_console", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        **kw,
    )


def test_version():
    r = _cli(["--version"])
    assert r.returncode == 0 and r.stdout.strip() == f"awp-console {__version__}"


def test_top_level_help_describes_the_tool_and_every_command():
    r = _cli(["--help"])
    assert r.returncode == 0
    assert "The ``awp-console`` command" not in r.stdout
    assert "digital twin" in r.stdout and "-v, --verbose" in r.stdout and "--log-level" in r.stdout
    for cmd in (
        "serve",
        "kinematics",
        "shaper",
        "experiment",
        "bench",
        "vehicle",
        "can-hub",
        "record",
        "replay",
        "export",
    ):
        assert f"    {cmd}" in r.stdout, cmd


def test_experiment_help_has_one_full_sentence_each_and_distinct_fbtb_entries():
    from awp_console.commands.experiment import EXPERIMENTS

    texts = {name: text for name, (_m, text) in EXPERIMENTS.items()}
    assert len(set(texts.values())) == len(texts)
    for name, text in texts.items():
        assert text[0].isupper() and text.endswith(".") and len(text) > 60, name
    r = _cli(["experiment", "--help"])
    flat = " ".join(r.stdout.split()).replace("- ", "-")  # argparse wraps lines at hyphens
    for name, text in texts.items():
        assert name in flat and text in flat, name
    descriptions = {}
    for name in texts:  # each experiment's own --help opens with its own description
        r = _cli(["experiment", name, "--help"])
        assert r.returncode == 0, name
        descriptions[name] = r.stdout.split("\n\n")[1]
        assert len(descriptions[name]) > 60, name
    assert len(set(descriptions.values())) == len(descriptions)


def test_log_level_and_verbose_set_the_root_logger_on_stderr(capsys):
    assert main(["--log-level", "debug", "kinematics", "--fk", "0", "-45", "15", "0"]) == 0
    root = logging.getLogger()
    assert root.level == logging.DEBUG
    assert any(getattr(h, "stream", None) is sys.stderr for h in root.handlers)
    assert main(["-v", "kinematics", "--fk", "0", "-45", "15", "0"]) == 0
    assert logging.getLogger().level == logging.INFO
    assert main(["kinematics", "--fk", "0", "-45", "15", "0"]) == 0
    assert logging.getLogger().level == logging.WARNING
    logging.getLogger("awp_console.test").warning("to stderr")
    out = capsys.readouterr()
    assert "to stderr" not in out.out


@pytest.mark.parametrize(
    "args, words",
    [
        (["kinematics", "--machine", "fbtb", "--fk", "0", "-45", "15", "0"], "kind 'fbtb' has no boom kinematics"),
        (["kinematics", "--machine", "nosuch", "--fk", "0", "-45", "15", "0"], "no such machine file"),
        (["shaper", "--kind", "zv", "--omega", "1e-308", "--zeta", "0.02"], "--omega 1e-308 rad/s outside"),
        (["shaper", "--kind", "zv", "--omega", "inf", "--zeta", "0.02"], "--omega inf rad/s outside"),
        (["shaper", "--kind", "tvzv", "--l3", "-5"], "--l3 -5 m outside the boom's range 8.75 .. 22.65 m"),
        (["shaper", "--kind", "tvzv", "--l3", "1e9"], "--l3 1e+09 m outside the boom's range"),
        (["shaper", "--kind", "tvzv", "--l3", "15", "--payload-kg", "1e9"], "--payload-kg 1e+09 outside 0 .. 227 kg"),
        (["shaper", "--kind", "tvzv", "--l3", "15", "--payload-kg", "-1"], "--payload-kg -1 outside"),
        (
            ["bench", "--only", "bogus"],
            "unknown bench module; expected one or more of twin, closed_loop, classroom, controller_tick",
        ),
        (
            ["experiment", "ringdown", "--l3", "12", "--csv", "/nonexistent/dir/x"],
            "folder /nonexistent/dir does not exist",
        ),
        (
            ["experiment", "ringdown", "--l3", "12", "--theta2-deg", "1000", "--csv", "x.csv"],
            "--theta2-deg 1000 outside the boom's range -104 .. -14 deg (elevation -14 .. 76 deg)",
        ),
        (
            ["experiment", "calibrate", "--write", "/nonexistent/cal.yaml", "--no-report"],
            "--write /nonexistent/cal.yaml",
        ),
        (["experiment", "shaping", "--out", "/proc/nope"], "--out /proc/nope: cannot create"),
        (["experiment", "modes", "--theta2-deg", "1000"], "--theta2-deg 1000.0 deg outside the machine's range"),
    ],
)
def test_bad_arguments_are_one_line_before_any_run(tmp_path, args, words):
    t0 = time.monotonic()
    r = _cli(args, cwd=tmp_path)
    assert r.returncode == 1, r.stderr
    assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
    assert words in r.stderr, r.stderr
    assert time.monotonic() - t0 < 30  # refused up front, not after the experiment


NO_MATPLOTLIB = (
    "import sys; sys.modules['matplotlib'] = None; from awp_console.cli import main; raise SystemExit(main())"
)


def test_missing_matplotlib_names_the_report_extra_before_the_run(tmp_path):
    r = subprocess.run(
        [sys.executable, "-c", NO_MATPLOTLIB, "experiment", "shaping", "--out", "rep"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    )
    assert r.returncode == 1 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "pip install 'awp-console[report]'" in r.stderr and "--no-report" in r.stderr
    r = subprocess.run(
        [sys.executable, "-c", NO_MATPLOTLIB, "experiment", "fbtb-modes", "--json"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        stdin=subprocess.DEVNULL,
    )
    assert r.returncode == 0, r.stderr  # no report: no matplotlib needed


def test_config_value_errors_are_recognised_as_the_machine_files():
    from awp_console.config.awp import Range

    try:
        Range(1.0, 0.0)._check()
    except ValueError as e:
        assert _from_config(e.__traceback__)
    try:
        raise ValueError("not from config")
    except ValueError as e:
        assert not _from_config(e.__traceback__)


def _with_tty_stderr(args: list[str], cwd: Path) -> tuple[str, str]:
    """Run with stderr on a pseudo-terminal (as in a shell) and stdout on a pipe."""
    master, slave = pty.openpty()
    p = subprocess.Popen(
        [sys.executable, "-m", "awp_console", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=slave,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "COLUMNS": "100"},
    )
    os.close(slave)
    err = b""
    while True:
        ready, _, _ = select.select([master], [], [], 120)
        if not ready:
            p.kill()
            raise AssertionError("no output for 120 s")
        try:
            chunk = os.read(master, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        err += chunk
    out = p.stdout.read().decode()
    assert p.wait(60) == 0, err.decode(errors="replace")
    os.close(master)
    return out, err.decode(errors="replace")


def test_progress_bar_on_a_terminal_only_and_never_with_json(tmp_path):
    out, err = _with_tty_stderr(["experiment", "fbtb-modes"], tmp_path)
    assert "lengths" in err and "5/5" in err  # the bar, on stderr
    assert "lengths" not in out and "clamped modes" in out
    out, err = _with_tty_stderr(["experiment", "fbtb-modes", "--json"], tmp_path)
    assert "lengths" not in err and out.lstrip().startswith("{")
    r = _cli(["experiment", "fbtb-modes"], cwd=tmp_path)  # stderr a pipe: silent
    assert r.returncode == 0 and r.stderr == ""
