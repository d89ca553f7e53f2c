"""Benchmark: all eight runs of the thesis's Table 1 (30 s each), wall time on one core.

The thesis needed 20-35 min per run on an SGI workstation; the issue's target is <= 60 s for all 8.
``fbtb_table1_wall_s`` is the experiment's default actuator model (thesis-code, the code as run);
``fbtb_table1_consistent_wall_s`` the consistent model's.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from awp_console.config.fbtb import FbtbMachine


def _time_table1(machine: FbtbMachine, model: str) -> tuple[float, float, int]:
    from awp_console.experiments.fbtb_tables import table1

    t0 = time.perf_counter()
    c0 = time.process_time()
    rows = table1(machine, ("2m", "4m"), model=model)
    return time.perf_counter() - t0, time.process_time() - c0, len(rows)


def run() -> dict[str, float]:
    from awp_console.config import load_machine

    machine = load_machine("fbtb")
    wall, cpu, n = _time_table1(machine, "thesis_code")
    wall_c, _cpu_c, _ = _time_table1(machine, "consistent")
    return {
        "fbtb_table1_wall_s": round(wall, 3),
        "fbtb_table1_cpu_s": round(cpu, 3),
        "fbtb_table1_runs": float(n),
        "fbtb_realtime_factor": round(n * machine.experiment.duration_s / wall, 1),
        "fbtb_table1_consistent_wall_s": round(wall_c, 3),
    }
