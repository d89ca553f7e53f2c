"""The CAN commands as a user meets them: python-can's bus options and configuration (~/.canrc,
CAN_CONFIG), `record` in every format python-can writes and stopped by SIGTERM/SIGINT as a real
subprocess, `monitor` listening only (live and on a recorded log), bad arguments and bad logs
refused in one line."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import can
import pytest

from awp_console.bus_monitor import STATE_KEYS
from awp_console.cli import main
from awp_console.config import load_machine
from awp_console.link.can_log import READ_SUFFIXES, WRITE_SUFFIXES, Recorder, log_statistics
from awp_console.recording import record

M = load_machine("awp24")
EEC1_ID = 0x0CF00400  # J1939 EEC1 from an engine ECU at address 0x00: another node's traffic


def _cli(args: list[str], cwd: Path, env: dict | None = None, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "awp_console", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
        env=env,
    )


def _clean_env(home: Path, **extra: str) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("CAN_")}
    return {**env, "HOME": str(home), **extra}


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("rec") / "run.blf"
    out = record(M, 1.0, path)
    assert out["faults"] == [] and out["frames"] == out["sent"] > 900
    return path, out


# -- formats ------------------------------------------------------------------------------------
def test_every_python_can_writer_is_offered():
    from can.io.logger import MESSAGE_WRITERS

    for sfx in MESSAGE_WRITERS:
        assert sfx in WRITE_SUFFIXES or sfx == ".mf4"  # .mf4 only with asammdf
    for sfx in (".db", ".txt", ".log.gz", ".asc.gz", ".csv.gz", ".trc.gz"):
        assert sfx in WRITE_SUFFIXES
    assert ".blf.gz" not in WRITE_SUFFIXES and ".txt" not in READ_SUFFIXES


@pytest.mark.parametrize("suffix", WRITE_SUFFIXES)
def test_recorder_writes_each_format_completely(recorded, tmp_path, suffix):
    frames = list(can.LogReader(str(recorded[0])))
    path = tmp_path / f"out{suffix}"
    rec = Recorder(path)
    for m in frames:
        rec(m)
    rec.stop()
    rec.stop()  # idempotent
    if suffix in (".txt", ".txt.gz"):  # python-can's Printer: one line a frame, no reader
        import gzip

        text = gzip.open(path, "rt").read() if suffix.endswith(".gz") else path.read_text()
        assert len(text.splitlines()) == len(frames)
        return
    back = list(can.LogReader(str(path)))
    assert len(back) == len(frames)  # the last buffer too (.db: the writer's whole queue)
    assert [(m.arbitration_id, bytes(m.data)) for m in back] == [(m.arbitration_id, bytes(m.data)) for m in frames]


# -- record stopped by a signal, as a real process -----------------------------------------------
def _wait_for(cond, timeout_s: float, what: str) -> None:
    t_end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > t_end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


@pytest.mark.parametrize(
    "sig, suffix, started_bytes",
    [(signal.SIGTERM, ".blf", 144), (signal.SIGINT, ".db", 8192), (signal.SIGTERM, ".asc", 2000)],
)
def test_record_closes_the_log_cleanly_on_a_signal(tmp_path, sig, suffix, started_bytes):
    path = tmp_path / f"run{suffix}"
    p = subprocess.Popen(
        [sys.executable, "-m", "awp_console", "record", "--seconds", "3600", "--log", path.name],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
    )
    try:
        # frames reached the file: the writer flushed at least one buffer (BLF: a container)
        _wait_for(lambda: path.is_file() and path.stat().st_size > started_bytes, 240, "frames in the log")
        p.send_signal(sig)
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0, err
    assert "Traceback" not in err and out == ""
    summary = err.strip().splitlines()[-1]
    m = re.search(r"(\d+) frames of (\d+) sent, .* stopped by (\w+)", summary)
    assert m, summary
    frames, sent = int(m.group(1)), int(m.group(2))
    assert frames == sent > 0 and m.group(3) == sig.name
    back = list(can.LogReader(str(path)))
    assert len(back) == frames
    if suffix == ".blf":
        reader = can.BLFReader(str(path))
        assert reader.object_count == frames and reader.file_size == path.stat().st_size
    if suffix == ".asc":
        assert path.read_text().rstrip().endswith("End TriggerBlock")


# -- bad arguments, bad logs ----------------------------------------------------------------------
def _garbage(tmp_path: Path) -> None:
    (tmp_path / "empty.blf").write_bytes(b"")
    (tmp_path / "garbage.blf").write_bytes(bytes(range(256)) * 20)
    (tmp_path / "garbage.asc").write_text("this is not\na CAN log at all\n" * 20)
    (tmp_path / "garbage.log").write_text("hello there\n" * 20)


@pytest.mark.parametrize(
    "args, words",
    [
        (["can-hub", "--port", "-1"], "argument --port: -1 outside the TCP ports 0 .. 65535"),
        (["can-hub", "--port", "70000"], "argument --port: 70000 outside the TCP ports 0 .. 65535"),
        (["record", "--seconds", "1", "--log", "/nonexistent/dir/x.blf"], "folder /nonexistent/dir does not exist"),
        (["record", "--seconds", "1", "--log", "x.xyz"], "suffix .xyz is not one python-can can write"),
        (["replay", "empty.blf", "--no-console"], "log file empty.blf: empty file"),
        (["replay", "garbage.blf", "--no-console"], "log file garbage.blf: not a .blf log"),
        (["replay", "garbage.asc", "--no-console"], "log file garbage.asc: no CAN frames in it"),
        (["replay", "garbage.log", "--no-console", "--json"], "log file garbage.log: not a .log log"),
        (["replay", "missing.blf", "--no-console"], "log file missing.blf: no such file"),
        (["monitor", "--log", "garbage.blf", "--json"], "log file garbage.blf: not a .blf log"),
        (["monitor", "--interface", "nosuch"], "argument -i/--interface: invalid choice"),
    ],
)
def test_bad_can_arguments_are_one_line_exit_2(tmp_path, args, words):
    _garbage(tmp_path)
    r = _cli(args, tmp_path, env=_clean_env(tmp_path))
    assert r.returncode == 2, r.stderr
    assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr, r.stderr
    assert words in r.stderr, r.stderr


def test_bad_canrc_is_one_line(tmp_path):
    (tmp_path / ".canrc").write_text("[default]\ninterface = nosuch\n")
    r = _cli(["monitor", "--seconds", "0.1"], tmp_path, env=_clean_env(tmp_path))
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and 'Unknown interface type "nosuch"' in r.stderr


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log"])
def test_truncated_log_replays_with_a_warning_naming_how_far_it_got(recorded, tmp_path, suffix):
    full = tmp_path / f"full{suffix}"
    rec = Recorder(full)
    for m in can.LogReader(str(recorded[0])):
        rec(m)
    rec.stop()
    data = full.read_bytes()
    cut = tmp_path / f"cut{suffix}"
    cut.write_bytes(data[: len(data) // 2 + 7])  # mid-record
    r = _cli(["replay", cut.name, "--no-console", "--json"], tmp_path)
    assert r.returncode == 0, r.stderr
    st = json.loads(r.stdout)
    assert 0 < st["frames"] < recorded[1]["frames"]
    warn = [line for line in r.stderr.splitlines() if "truncated" in line]
    assert len(warn) == 1 and f"read {st['frames']} frames" in warn[0] and cut.name in warn[0], r.stderr
    r = _cli(["replay", full.name, "--no-console", "--json"], tmp_path)  # the whole one: no warning
    assert r.returncode == 0 and "truncated" not in r.stderr and json.loads(r.stdout)["frames"] == recorded[1]["frames"]


def test_blf_left_unfinished_by_a_killed_writer_warns(recorded, tmp_path):
    path = tmp_path / "killed.blf"
    w = can.BLFWriter(str(path))
    frames = list(can.LogReader(str(recorded[0]))) * 4  # more than one container (128 kB)
    for m in frames:
        w.on_message_received(m)
    w.file.flush()  # what a killed process leaves: the flushed containers, the header of the start
    messages: list[str] = []
    from awp_console.link.can_log import read_log

    n = sum(1 for _ in read_log(path, on_truncated=messages.append))
    assert 0 < n < len(frames) and len(messages) == 1 and f"read {n} frames" in messages[0]
    w.stop()


# -- python-can configuration ---------------------------------------------------------------------
def test_bus_options_resolve_through_python_can_config(tmp_path, monkeypatch):
    from awp_console.cli import build_parser
    from awp_console.commands.can_args import bus_from_args

    for k in [k for k in os.environ if k.startswith("CAN_")]:
        monkeypatch.delenv(k)
    monkeypatch.setenv("HOME", str(tmp_path))
    parser = build_parser()
    args = parser.parse_args(["monitor"])
    assert bus_from_args(args) == {"interface": "socketcand", "channel": "awp"}  # nothing configured
    (tmp_path / ".canrc").write_text("[default]\ninterface = virtual\nchannel = from-canrc\nbitrate = 250000\n")
    assert bus_from_args(args) == {"interface": "virtual", "channel": "from-canrc", "bitrate": 250000}
    args = parser.parse_args(["monitor", "--bitrate", "500000", "-c", "cli"])  # given beats the file
    assert bus_from_args(args) == {"interface": "virtual", "channel": "cli", "bitrate": 500000}
    monkeypatch.setenv("CAN_CONFIG", json.dumps({"interface": "virtual", "channel": "env", "bitrate": 125000}))
    assert bus_from_args(parser.parse_args(["monitor"]))["channel"] == "env"  # environment beats the file
    # serve keeps --can-interface / --can-channel, now aliases of python-can's options
    args = parser.parse_args(["serve", "--link", "can", "--can-interface", "socketcand", "--can-channel", "x"])
    assert bus_from_args(args) == {"interface": "socketcand", "channel": "x", "bitrate": 125000}
    args = parser.parse_args(["vehicle", "-i", "virtual", "--bus-kwargs", "preserve_timestamps=True"])
    assert bus_from_args(args) == {
        "interface": "virtual",
        "channel": "env",
        "bitrate": 125000,
        "preserve_timestamps": True,
    }


def test_serve_passes_the_bus_configuration_to_the_can_link(tmp_path, monkeypatch):
    from awp_console.console.options import ServeOptions, open_machine_link

    ch = "serve-canrc"
    opts = ServeOptions(
        link="can", can_interface="virtual", can_channel=ch, can_bus=(("bitrate", 250000),), monitor=True
    )
    link = open_machine_link(opts, M)
    try:
        assert link.node.keeper.cfg["bitrate"] == 250000 and link.node.keeper.cfg["channel"] == ch
    finally:
        link.close()


def test_record_of_the_twin_refuses_bus_options(tmp_path, capsys):
    assert main(["record", "--seconds", "1", "--log", str(tmp_path / "x.blf"), "-i", "virtual"]) == 1
    assert "they need --source bus" in capsys.readouterr().err and not (tmp_path / "x.blf").exists()


def test_monitor_on_a_dead_hub_is_one_line(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    env = _clean_env(tmp_path)
    r = _cli(["monitor", "--seconds", "1", "--bus-kwargs", f"port={port}"], tmp_path, env=env, timeout=60)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "cannot open CAN bus socketcand:awp" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_record_a_bus_named_by_can_config(tmp_path):
    env = _clean_env(tmp_path, CAN_CONFIG=json.dumps({"interface": "virtual", "channel": "cfg-bus"}))
    r = _cli(["record", "--source", "bus", "--seconds", "0.3", "--log", "bus.log"], tmp_path, env=env)
    assert r.returncode == 0, r.stderr
    assert "virtual:cfg-bus -> bus.log" in r.stderr and "0 frames" in r.stderr.splitlines()[-1]


# -- monitor ---------------------------------------------------------------------------------------
class _Traffic:
    """The vehicle node publishing (paced) and another node's EEC1 at 100 Hz on one virtual
    channel; an observer bus counts every frame on it."""

    def __init__(self, channel: str):
        from awp_console.link.vehicle_node import VehicleNode

        self.observer = can.Bus(interface="virtual", channel=channel)
        self.node = VehicleNode(M, interface="virtual", channel=channel, clock="monotonic")
        self.foreign = can.Bus(interface="virtual", channel=channel)
        self.foreign_sent = 0
        self.seen = 0
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=f, daemon=True) for f in (self._vehicle, self._eec1, self._observe)]
        for t in self._threads:
            t.start()

    def _vehicle(self) -> None:
        while not self._stop.is_set():
            self.node.step(0.01)
            self._stop.wait(0.01)

    def _eec1(self) -> None:
        while not self._stop.is_set():
            self.foreign.send(can.Message(arbitration_id=EEC1_ID, data=bytes(8), is_extended_id=True))
            self.foreign_sent += 1
            self._stop.wait(0.01)

    def _observe(self) -> None:
        while not self._stop.is_set():
            if self.observer.recv(0.05) is not None:
                self.seen += 1

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(5)
        while self.observer.recv(0.0) is not None:
            self.seen += 1
        for b in (self.observer, self.foreign):
            b.shutdown()
        self.node.close()


def test_monitor_listens_only_and_decodes_live_traffic_named_by_canrc(tmp_path, monkeypatch, capsys):
    for k in [k for k in os.environ if k.startswith("CAN_")]:
        monkeypatch.delenv(k)
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / ".canrc").write_text("[default]\ninterface = virtual\nchannel = monitor-live\nbitrate = 250000\n")
    traffic = _Traffic("monitor-live")
    try:
        assert main(["monitor", "--seconds", "1.5", "--period", "0.5", "--json"]) == 0
    finally:
        traffic.stop()
    out, err = capsys.readouterr()
    assert "listening on virtual:monitor-live" in err
    states = [json.loads(line) for line in out.splitlines()]
    assert len(states) >= 3 and all(set(STATE_KEYS) <= set(s) for s in states)
    last = states[-1]
    # nothing from the monitor on the bus: the observer saw exactly the two senders' frames
    assert traffic.seen == traffic.node.stats["tx"] + traffic.foreign_sent
    assert 0 < last["frames"] <= traffic.seen and last["other_node_frames"] > 0
    assert last["frames"] - last["other_node_frames"] > 0 and not any(last["rejected"].values())
    assert last["alarms"] == [] and last["demands"] is None  # no ECU on this bus
    truth = traffic.node.truth()
    j = last["joints"]
    assert j["l3_m"] == pytest.approx(truth.joints.l3, abs=0.01), (j, truth)
    assert last["rates_hz"]["BoomSensors"] > 0


def test_monitor_decodes_a_recorded_log_with_foreign_traffic(recorded, tmp_path):
    path, out = recorded
    mixed = tmp_path / "mixed.blf"
    rec = Recorder(mixed)
    foreign = 0
    for i, m in enumerate(can.LogReader(str(path))):
        rec(m)
        if i % 10 == 0:  # other nodes' frames in between ours
            rec(can.Message(timestamp=m.timestamp, arbitration_id=EEC1_ID, data=bytes(8), is_extended_id=True))
            foreign += 1
    rec.stop()
    r = _cli(["monitor", "--log", mixed.name, "--json", "--period", "0.25"], tmp_path)
    assert r.returncode == 0, r.stderr
    states = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(states) >= 4 and all(set(STATE_KEYS) <= set(s) for s in states)
    last = states[-1]
    assert last["frames"] == out["frames"] + foreign and last["other_node_frames"] == foreign
    assert not any(last["rejected"].values()) and last["alarms"] == []
    assert last["t_s"] == pytest.approx(log_statistics(path)["seconds"], abs=1e-6)
    assert last["rates_hz"]["TipAccel"] == pytest.approx(200, rel=0.05)
    # the maneuver moved the boom: joints and demands decoded, inside the machine's ranges
    lim = M.limits.joints
    j = last["joints"]
    assert lim.theta2_deg.min - 1 <= j["theta2_deg"] <= lim.theta2_deg.max + 1
    assert lim.l3_m.min - 0.01 <= j["l3_m"] <= lim.l3_m.max + 0.01
    assert set(last["demands"]) == {"slew_m3s", "lift_m3s", "tele_m3s", "yaw_m3s"}
    moving = [s for s in states if s["demands"] and any(abs(v) > 1e-6 for v in s["demands"].values())]
    assert moving  # the first seconds of the maneuver command flow
    thetas = {round(s["joints"]["theta2_deg"], 3) for s in states if s["joints"]}
    assert len(thetas) > 1
    r = _cli(["monitor", "--log", mixed.name], tmp_path)  # the table (stdout not a terminal: once)
    assert r.returncode == 0 and "other nodes" in r.stdout and "theta2_deg" in r.stdout, r.stderr
