"""Record the closed loop over a virtual bus, replay it: no frame lost; candump output decodes."""

from __future__ import annotations

import subprocess
import sys

import pytest

from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.link.can_log import ReplayLink, log_statistics, read_log
from awp_console.link.codec import DBC_PATH
from awp_console.recording import record

M = load_machine("awp24")


@pytest.mark.parametrize("suffix", [".log", ".blf", ".asc"])
def test_record_then_replay_loses_no_frame(tmp_path, suffix):
    path = tmp_path / f"run{suffix}"
    out = record(M, 1.0, path)
    assert out["faults"] == [] and out["frames"] > 900
    # every frame of both nodes: the ECU's sent frames and the vehicle's
    assert out["frames"] == out["ecu"]["tx"] + out["vehicle"]["tx"]
    st = log_statistics(path)
    assert st["frames"] == out["frames"]
    assert sum(st["messages"].values()) == out["frames"]  # all decode, none rejected
    assert st["rejected"] == {"unknown": 0, "malformed": 0, "out_of_range": 0, "alive": 0}
    assert st["rates_hz"]["TipAccel"] == pytest.approx(200, rel=0.02)
    # the replay link hands the same frames to the console, at link time
    link = ReplayLink(M, path)
    n = 0
    while not link.finished:
        link.advance(0.01)
        n += 1
    assert link.stats["rx"] == out["frames"]
    f = link.read_sensors()
    assert f.l_ab_m.value > 2.0 and f.t_s == pytest.approx(n * 0.01)
    assert link.read_only


def test_candump_log_decodes_with_cantools(tmp_path):
    path = tmp_path / "run.log"
    out = record(M, 0.3, path)
    text = path.read_text()
    r = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", str(DBC_PATH)],
        input=text,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 0, r.stderr
    decoded = r.stdout.count(" :: \n") + r.stdout.count(" ::\n")
    assert decoded == out["frames"] == len(text.splitlines())
    assert "Unknown frame id" not in r.stdout and "BoomSensors(" in r.stdout and "ValveCommand(" in r.stdout


def test_record_and_replay_commands(tmp_path, capsys):
    path = tmp_path / "cli.log"
    assert main(["record", "--seconds", "0.2", "--log", str(path)]) == 0
    assert "frames" in capsys.readouterr().err  # the summary line goes to stderr
    assert main(["replay", str(path), "--no-console"]) == 0
    out = capsys.readouterr().out
    assert "BoomSensors" in out and "rejected: unknown 0" in out
    # refused while parsing: one line, exit 2
    with pytest.raises(SystemExit) as e:
        main(["replay", str(tmp_path / "missing.log"), "--no-console"])
    assert e.value.code == 2 and "no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["record", "--seconds", "1", "--log", str(tmp_path / "x.xyz")])
    assert e.value.code == 2 and "suffix" in capsys.readouterr().err
    assert len(list(read_log(path))) > 100
