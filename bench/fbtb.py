"""Benchmark: all eight runs of the thesis's Table 1 (30 s each), wall time on one core.

The thesis needed 20-35 min per run on an SGI workstation; the issue's target is <= 60 s for all 8.
"""

from __future__ import annotations

import time


def run() -> dict[str, float]:
    from awp_console.config import load_machine
    from awp_console.experiments.fbtb_tables import table1

    machine = load_machine("fbtb")
    t0 = time.perf_counter()
    c0 = time.process_time()
    rows = table1(machine, ("2m", "4m"))
    wall = time.perf_counter() - t0
    cpu = time.process_time() - c0
    return {"fbtb_table1_wall_s": round(wall, 3), "fbtb_table1_cpu_s": round(cpu, 3),
            "fbtb_table1_runs": float(len(rows)),
            "fbtb_realtime_factor": round(len(rows) * machine.experiment.duration_s / wall, 1)}
