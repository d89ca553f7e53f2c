"""Twin speed: simulated seconds per CPU second of the 24 m AWP plant alone, at its production
step (plant.step_s), valves moving (a slew + lift + telescope maneuver), sensors sampled and
read at 100 Hz, on one core.

Timed with the CPU time of the calling thread (``time.thread_time``): other load on the machine
does not count, and neither do numpy's OpenBLAS worker threads, which spin for a few seconds
after the modal table's eigen-solves at start-up (with ``time.process_time`` they inflated the
measured time by up to 2x on a 2-core machine). Afterwards the plant's loop state is checked for
values that are not plain ``float`` (docs/design.md section 8: one ``np.float64`` leaking into the
step halves its speed)."""

from __future__ import annotations

import time


def _check_floats(plant) -> None:
    """Raise if any number the hot loop carries is not a plain float (e.g. an np.float64)."""
    sp = plant.spool
    state = {"y": plant.y, "yv": plant.yv, "pos": plant.pos, "u": plant.u, "comp": plant.comp,
             "gains": plant.gains, "stops": plant.stops, "zohL": plant.zohL, "zohS": plant.zohS,
             "spool": (sp.a11, sp.a12, sp.a21, sp.a22, sp.b1, sp.b2), "th2_hist": plant.th2_hist,
             "th1_hist": plant.th1_hist, "dt": plant.dt,
             **{k: getattr(plant, k) for k in ("th2", "qL", "vL", "qS", "vS", "qsL", "gamL", "gamS",
                                               "jL", "jS", "lever", "t_s")}}

    def walk(name, v):
        if isinstance(v, (tuple, list)):
            for i, e in enumerate(v):
                walk(f"{name}[{i}]", e)
        elif type(v) is not float:
            raise TypeError(f"bench.twin: plant.{name} is {type(v).__name__}, not float "
                            "(docs/design.md section 8: no numpy scalars in the step)")

    for name, v in state.items():
        walk(name, v)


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
    t0 = time.thread_time()
    for k in range(ticks):
        if k % 200 == 0:
            link.send_demands(moves[(k // 200) % len(moves)])
        link.advance(0.01)
        link.read_sensors()
    cpu = time.thread_time() - t0
    _check_floats(link.plant)
    return {"twin_realtime_factor": sim_s / cpu}


if __name__ == "__main__":
    print(run())
