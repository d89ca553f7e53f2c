"""Experiments on every core: wall time of the full shaping set and of the shaper calibration.

- ``shaping_full_wall_s``: `experiment shaping --axis both --payload-kg 0 227 --elevation-deg
  0 35 70 --extend` (every shaper, the default lengths), target <= 30 s;
- ``calibrate_wall_s``: `experiment calibrate` with its default grid (8 lengths x 7 elevations x
  2 payloads x 2 planes), target <= 15 s.

Both run their independent cases in ``os.cpu_count()`` worker processes (the experiments'
default) and include everything the command does: the machine file, the plant's modal table,
the runs, the identification, the table; not the report (``--no-report``). ``experiments_cpus``
is the worker count; ``*_cases`` the number of independent runs; ``*_cpu_s`` the CPU time of the
command and its workers (on a shared machine the wall time also holds the other load's share).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import time

SHAPING_FULL = ["--axis", "both", "--payload-kg", "0", "227", "--elevation-deg", "0", "35", "70", "--extend"]


def _cpu_s() -> float:
    """CPU time of this process and its finished children (the workers), s."""
    import resource

    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _wall(module, argv: list[str]) -> tuple[float, int, float]:
    """(wall time, cases, CPU time of all processes) of one experiment run as the CLI runs it,
    its output swallowed."""
    import json

    p = argparse.ArgumentParser()
    module.add_arguments(p)
    args = p.parse_args(argv + ["--no-report", "--json"])
    out = io.StringIO()
    t0, c0 = time.perf_counter(), _cpu_s()
    with contextlib.redirect_stdout(out):
        rc = module.run(args)
    wall, cpu = time.perf_counter() - t0, _cpu_s() - c0
    if rc != 0:
        raise RuntimeError(f"bench experiments: {module.__name__} exited {rc}")
    return wall, len(json.loads(out.getvalue())["cases"]), cpu


def _forget_modal_tables() -> None:
    import awp_console.sim.modal_table as mt

    clear = getattr(getattr(mt, "_build", None), "cache_clear", None)
    if clear is not None:
        clear()


def run() -> dict[str, float]:
    from awp_console.experiments import calibrate, shaping

    _forget_modal_tables()
    shaping_s, shaping_n, shaping_cpu = _wall(shaping, list(SHAPING_FULL))
    _forget_modal_tables()  # each figure pays for its own modal table, as a fresh command does
    cal_s, cal_n, cal_cpu = _wall(calibrate, [])
    return {
        "shaping_full_wall_s": round(shaping_s, 2),
        "shaping_full_cases": float(shaping_n),
        "shaping_full_cpu_s": round(shaping_cpu, 2),
        "calibrate_wall_s": round(cal_s, 2),
        "calibrate_cases": float(cal_n),
        "calibrate_cpu_s": round(cal_cpu, 2),
        "experiments_cpus": float(os.cpu_count() or 1),
    }
