"""Twin speed: simulated seconds per CPU second of the 24 m AWP plant alone, at its production
step (plant.step_s), valves moving (a slew + lift + telescope maneuver), sensors sampled and
read at 100 Hz, on one core. ``twin_step_compiled`` says whether that was the compiled step
(numba); then ``twin_realtime_factor_python_step`` is the same run on the Python fallback.

Timed with the CPU time of the calling thread (``time.thread_time``): other load on the machine
does not count, and neither do numpy's OpenBLAS worker threads, which spin for a few seconds
after the modal table's eigen-solves at start-up (with ``time.process_time`` they inflated the
measured time by up to 2x on a 2-core machine). Afterwards the step's vectors are checked for the types it runs fastest on."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from awp_console.sim.awp import AwpPlant


def _check_floats(plant) -> None:
    """Raise if the step's vectors are not what it runs fastest on: float64 arrays for the
    compiled step, lists of plain floats for the Python one (one np.float64 leaking into the
    Python step halves its speed)."""
    import numpy as np

    for name in ("S", "P", "TL", "TS"):
        v = getattr(plant, name)
        if plant.compiled:
            if not (isinstance(v, np.ndarray) and v.dtype == np.float64 and v.flags.c_contiguous):
                raise TypeError(f"bench.twin: plant.{name} is not a contiguous float64 array")
            continue
        stack = [v]
        while stack:
            e = stack.pop()
            if isinstance(e, list):
                stack.extend(e)
            elif type(e) not in (float, int):
                raise TypeError(f"bench.twin: plant.{name} holds a {type(e).__name__}, not float")


def _factor(jit: bool | None) -> tuple[float, AwpPlant]:
    from awp_console.config import load_machine
    from awp_console.link.twin import TwinLink
    from awp_console.signals import ValveDemands

    machine = load_machine("awp24")
    v = machine.hardware.valves
    link = TwinLink(machine, seed=1)
    if jit is not None:
        from awp_console.sim.awp import AwpPlant

        link.plant = AwpPlant(machine, seed=1, jit=jit)
    moves = [
        ValveDemands(0.5 * v.slew.max_flow_m3s, 0.5 * v.lift.max_flow_m3s, 0.3 * v.tele.max_flow_m3s, 0.0),
        ValveDemands(-0.5 * v.slew.max_flow_m3s, -0.3 * v.lift.max_flow_m3s, 0.0, 0.5 * v.yaw.max_flow_m3s),
        ValveDemands(),
    ]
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
    return sim_s / cpu, link.plant


def run() -> dict[str, float]:
    factor, plant = _factor(None)  # the production step, as the twin link opens it
    out = {"twin_realtime_factor": factor, "twin_step_compiled": float(plant.compiled)}
    if plant.compiled:
        out["twin_realtime_factor_python_step"] = _factor(False)[0]
    return out


if __name__ == "__main__":
    print(run())
