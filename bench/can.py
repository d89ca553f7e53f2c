"""CAN benchmarks: closed loop through the virtual bus; demand-to-status latency through the hub.

- ``can_closed_loop_realtime_factor``: controller <-> vehicle node (the twin) over a ``virtual``
  bus in lockstep, the record maneuver, simulated seconds per wall second.
- ``can_latency_ms_p99``: ECU and vehicle node in two processes through the socketcand-protocol
  hub; wall time from sending a ValveCommand that toggles neutral/flow to the first
  ValveStatusLift frame whose ValveState reflects it. It includes up to one status cycle (10 ms)
  of waiting for the node's next scheduled frame and the node's step (2 ms).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time


def _realtime_factor(seconds: float = 5.0) -> float:
    from awp_console.config import load_machine
    from awp_console.link.can_log import maneuver_commands
    from awp_console.runtime import MachineLoop
    from awp_console.link.vehicle_node import virtual_rig

    m = load_machine("awp24")
    link, node = virtual_rig(m, "bench-can")
    try:
        loop = MachineLoop(m, link)
        t0 = time.perf_counter()
        for d, cmd in maneuver_commands(seconds):
            loop.run(d, cmd)
        return link.time_s / (time.perf_counter() - t0)
    finally:
        link.close()
        node.close()


def _latency_ms_p99(samples: int = 200) -> float:
    import can

    from awp_console.link.can_hub import CanHub
    from awp_console.link.codec import VALVE_STATUS, CanCodec
    from awp_console.link.signals import ValveDemands

    import logging

    logging.getLogger("can.interfaces.socketcand.socketcand").setLevel(logging.ERROR)  # split TCP reads
    codec = CanCodec()
    hub = CanHub(port=0).start()
    proc = subprocess.Popen([sys.executable, "-m", "awp_console", "vehicle", "--interface", "socketcand",
                             "--port", str(hub.port), "--step", "0.002"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ))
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
            ok = False
            while time.perf_counter() - t0 < 0.2:  # a command not reflected in 0.2 s counts as lost
                msg = bus.recv(0.2)
                if msg is None:
                    raise RuntimeError("vehicle node stopped answering")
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
        proc.terminate()
        proc.wait(timeout=10)
        hub.stop()


def run() -> dict[str, float]:
    return {"can_closed_loop_realtime_factor": _realtime_factor(),
            "can_latency_ms_p99": _latency_ms_p99()}


if __name__ == "__main__":
    print(run())
