"""Twin speed: simulated seconds per wall second of the 24 m AWP plant alone, at its production
step (plant.step_s), valves moving (a slew + lift + telescope maneuver), sensors sampled and
read at 100 Hz, on one core (CPU time of this process, so other load on the machine does not count)."""

from __future__ import annotations

import time


def run() -> dict[str, float]:
    from awp_console.config import load_machine
    from awp_console.link.signals import ValveDemands
    from awp_console.link.twin import TwinLink

    machine = load_machine("awp24")
    v = machine.hardware.valves
    link = TwinLink(machine, seed=1)
    moves = [ValveDemands(0.5 * v.slew.max_flow_m3s, 0.5 * v.lift.max_flow_m3s, 0.3 * v.tele.max_flow_m3s, 0.0),
             ValveDemands(-0.5 * v.slew.max_flow_m3s, -0.3 * v.lift.max_flow_m3s, 0.0, 0.5 * v.yaw.max_flow_m3s),
             ValveDemands()]
    sim_s = 20.0
    ticks = round(sim_s / 0.01)
    t0 = time.process_time()
    for k in range(ticks):
        if k % 200 == 0:
            link.send_demands(moves[(k // 200) % len(moves)])
        link.advance(0.01)
        link.read_sensors()
    wall = time.process_time() - t0
    return {"twin_realtime_factor": sim_s / wall}


if __name__ == "__main__":
    print(run())
