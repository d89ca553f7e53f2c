"""CAN benchmarks: closed loop through the virtual bus; demand-to-status latency through the hub.

- ``can_closed_loop_realtime_factor``: controller <-> vehicle node (the twin) over a ``virtual``
  bus in lockstep, the record maneuver, simulated seconds per wall second;
  ``can_closed_loop_realtime_factor_cpu`` the same per CPU second of the process (a shared
  machine's load does not count).
- ``can_latency_ms_p99``: ECU and vehicle node in two processes through the socketcand-protocol
  hub; wall time from sending a ValveCommand that toggles neutral/flow to the first
  ValveStatusLift frame whose ValveState reflects it (the command repeated at its 10 ms cycle
  meanwhile, as an ECU does: a valve node left without commands goes fail-safe). It includes up
  to one status cycle (10 ms) of waiting for the node's next scheduled frame and the node's step
  (2 ms).
- ``can_flood_stale_fraction``: the same two processes through the hub, the ECU loop paced and
  commanding lift, while a third process floods the bus with a low-priority id (J1939 priority 7)
  at :data:`FLOOD_FPS` frames/s: the fraction of ECU ticks that found a stale sensor (a stop).
  ``can_flood_delivered_fps``: flood frames/s the hub passed on to the ECU.

``python -m bench.can flood PORT FPS SECONDS`` is the flooder (also used by the tests): a
socketcand client sending one id at FPS frames/s and reading (and discarding) what it receives.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time


def _realtime_factor(seconds: float = 5.0) -> tuple[float, float]:
    """(simulated s per wall s, simulated s per CPU s of this process: the ECU, the vehicle
    node and the bus all run in it, so other load on the machine does not count)."""
    from awp_console.config import load_machine
    from awp_console.link.vehicle_node import virtual_rig
    from awp_console.recording import maneuver_commands
    from awp_console.runtime import MachineLoop

    m = load_machine("awp24")
    link, node = virtual_rig(m, "bench-can")
    try:
        loop = MachineLoop(m, link)
        t0, c0 = time.perf_counter(), time.process_time()
        for d, cmd in maneuver_commands(seconds):
            loop.run_for(d, cmd)  # the snapshots are not read: none kept
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        return link.time_s / wall, link.time_s / cpu
    finally:
        link.close()
        node.close()


def _latency_ms_p99(samples: int = 200) -> float:
    import logging

    import can

    from awp_console.link import rig
    from awp_console.link.can_hub import CanHub
    from awp_console.link.codec import VALVE_STATUS, CanCodec
    from awp_console.signals import ValveDemands

    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)  # split TCP reads
    codec = CanCodec()
    hub = CanHub(port=0).start()
    proc = rig.start_vehicle(hub.port)
    bus = can.Bus(interface="socketcand", channel="awp", host="127.0.0.1", port=hub.port, tcp_tune=True)
    status_id = codec.message(VALVE_STATUS["lift"]).frame_id
    alive = 0
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and (bus.recv(0.5) is None):
            pass  # the vehicle process builds its plant first
        lat: list[float] = []
        lost = 0
        for i in range(samples + 10):
            flow = i % 2 == 0
            d = ValveDemands(0.0, 1e-4 if flow else 0.0, 0.0, 0.0)
            t0 = time.perf_counter()
            bus.send(codec.encode_demands(d, alive))
            alive += 1
            next_send = t0 + 0.01
            ok = False
            while time.perf_counter() - t0 < 0.2:  # a command not reflected in 0.2 s counts as lost
                if time.perf_counter() >= next_send:  # repeated at its cycle, as an ECU does
                    bus.send(codec.encode_demands(d, alive))
                    alive += 1
                    next_send += 0.01
                msg = bus.recv(0.005)
                if msg is None:
                    continue
                if msg.arbitration_id == status_id and (codec.decode(msg)[1]["ValveState"] == 1) == flow:
                    ok = True
                    break
            if i >= 10:
                if ok:
                    lat.append((time.perf_counter() - t0) * 1e3)
                else:
                    lost += 1
            time.sleep(0.005)
        if lost:
            print(f"bench can: {lost} of {samples} demands not reflected within 0.2 s", file=sys.stderr)
        lat.sort()
        return lat[min(len(lat) - 1, int(0.99 * len(lat)))]
    finally:
        bus.shutdown()
        rig.stop_process(proc)
        hub.stop()


FLOOD_ID = 0x1CFFFF01  # priority 7, PGN 0xFFFF (proprietary B), source 0x01
FLOOD_FPS = 37000


def flood(port: int, fps: float, seconds: float, host: str = "127.0.0.1") -> int:
    """Send ``FLOOD_ID`` frames at ``fps`` for ``seconds`` through the hub; returns frames sent."""
    import socket
    import threading

    sock = socket.create_connection((host, port))
    sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def expect(text: bytes) -> None:
        buf = b""
        while text not in buf:
            chunk = sock.recv(4096)
            if not chunk:
                raise RuntimeError("hub closed the connection")
            buf += chunk

    expect(b"< hi >")
    sock.sendall(b"< open awp >")
    expect(b"< ok >")
    sock.sendall(b"< rawmode >")
    expect(b"< ok >")

    def drain() -> None:
        try:
            while sock.recv(65536):
                pass
        except OSError:
            pass

    threading.Thread(target=drain, daemon=True).start()
    one = f"< send {FLOOD_ID:08X} 8 DE AD BE EF 00 11 22 33 >".encode()
    tick_s = 0.005
    per_tick = max(1, int(round(fps * tick_s)))
    burst = one * per_tick
    sent = 0
    t0 = time.perf_counter()
    next_t = t0
    while time.perf_counter() - t0 < seconds:
        try:
            sock.sendall(burst)
        except OSError:
            break
        sent += per_tick
        next_t += tick_s
        delay = next_t - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
    sock.close()
    return sent


def start_hub_process(cmd: list[str] | None = None) -> tuple[subprocess.Popen, int]:
    """``awp-console can-hub --port 0`` as its own process (as in use); returns (process, port)."""
    cmd = cmd or [sys.executable, "-m", "awp_console", "can-hub", "--port", "0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=dict(os.environ))
    assert proc.stdout is not None  # stdout=PIPE
    line = proc.stdout.readline()  # "awp-console can-hub: socketcand protocol on HOST:PORT"
    try:
        return proc, int(line.rsplit(":", 1)[1])
    except (IndexError, ValueError):
        proc.kill()
        raise RuntimeError(f"can-hub did not start: {line!r}") from None


def flood_stale_fraction(
    seconds: float = 4.0, fps: float = FLOOD_FPS, hub_cmd: list[str] | None = None
) -> dict[str, float]:
    """ECU loop (paced, lift commanded) and vehicle process through a hub process, flooded: the
    fraction of ticks with a stale sensor."""
    import logging

    from awp_console.config import load_machine
    from awp_console.control.controller import OperatorCommand
    from awp_console.link import open_link, rig
    from awp_console.link.can_link import CanLink
    from awp_console.runtime import MachineLoop

    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)
    m = load_machine("awp24")
    hub_proc, port = start_hub_process(hub_cmd)
    proc = rig.start_vehicle(port)
    link = open_link("can", m, interface="socketcand", channel="awp", port=port)
    assert isinstance(link, CanLink)
    flooder = None
    flood_rx = [0]
    flood_id = FLOOD_ID
    link.node.raw_listeners.append(lambda msg: flood_rx.__setitem__(0, flood_rx[0] + (msg.arbitration_id == flood_id)))
    try:
        end = time.monotonic() + 60
        while link.stats["rx"] < 100 and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.05)
        loop = MachineLoop(m, link)
        ticks = [0, 0]

        def count(snap) -> None:
            if snap.frame is not None:
                ticks[0] += 1
                ticks[1] += bool(link.stale_signals(snap.frame, snap.t_s))

        loop.set_command(OperatorCommand("open_loop", (0.0, 0.3, 0.0, 0.0), enable=True))
        loop.start()
        here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        flooder = subprocess.Popen(
            [sys.executable, "-m", "awp_console.bench.can", "flood", str(port), str(fps), str(seconds)],
            cwd=here,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        time.sleep(0.5)  # the flood is under way
        loop.add_listener(count)
        rx0, t0 = flood_rx[0], time.monotonic()
        time.sleep(seconds - 1.0)
        rx1, t1 = flood_rx[0], time.monotonic()
        loop.stop()
        return {
            "can_flood_stale_fraction": ticks[1] / max(ticks[0], 1),
            "can_flood_delivered_fps": (rx1 - rx0) / (t1 - t0),
            "ticks": ticks[0],
        }
    finally:
        link.close()
        if flooder is not None:
            flooder.kill()
            flooder.wait(timeout=10)
        rig.stop_process(proc)
        hub_proc.terminate()
        hub_proc.wait(timeout=10)


def run() -> dict[str, float]:
    wall, cpu = _realtime_factor()
    out = {"can_closed_loop_realtime_factor": wall, "can_closed_loop_realtime_factor_cpu": cpu}
    out["can_latency_ms_p99"] = _latency_ms_p99()
    f = flood_stale_fraction()
    out["can_flood_stale_fraction"] = f["can_flood_stale_fraction"]
    out["can_flood_delivered_fps"] = f["can_flood_delivered_fps"]
    return out


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "flood":
        flood(int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4]))
    else:
        print(run())
