"""Experiments on every core: wall time of the full shaping set and of the shaper calibration.

- ``shaping_full_wall_s``: `experiment shaping --axis both --payload-kg 0 227 --elevation-deg
  0 35 70 --extend` (every shaper, the default lengths), target <= 30 s;
- ``calibrate_wall_s``: `experiment calibrate` with its default grid (8 lengths x 7 elevations x
  2 payloads x 2 planes), target <= 15 s.

Both run their independent cases in ``os.cpu_count()`` worker processes (the experiments'
default) and include everything the command does: the machine file, the plant's modal table,
the runs, the identification, the table; not the report (``--no-report``). ``experiments_cpus``
is the worker count; ``*_cases`` the number of independent runs.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import time

SHAPING_FULL = ["--axis", "both", "--payload-kg", "0", "227", "--elevation-deg", "0", "35", "70", "--extend"]


def _wall(module, argv: list[str]) -> tuple[float, int]:
    """(wall time, cases) of one experiment run as the CLI runs it, its output swallowed."""
    import json

    p = argparse.ArgumentParser()
    module.add_arguments(p)
    args = p.parse_args(argv + ["--no-report", "--json"])
    out = io.StringIO()
    t0 = time.perf_counter()
    with contextlib.redirect_stdout(out):
        rc = module.run(args)
    wall = time.perf_counter() - t0
    if rc != 0:
        raise RuntimeError(f"bench experiments: {module.__name__} exited {rc}")
    return wall, len(json.loads(out.getvalue())["cases"])


def _forget_modal_tables() -> None:
    import awp_console.sim.modal_table as mt

    clear = getattr(getattr(mt, "_build", None), "cache_clear", None)
    if clear is not None:
        clear()


def run() -> dict[str, float]:
    from awp_console.experiments import calibrate, shaping

    _forget_modal_tables()
    shaping_s, shaping_n = _wall(shaping, list(SHAPING_FULL))
    _forget_modal_tables()  # each figure pays for its own modal table, as a fresh command does
    cal_s, cal_n = _wall(calibrate, [])
    return {
        "shaping_full_wall_s": round(shaping_s, 2),
        "shaping_full_cases": float(shaping_n),
        "calibrate_wall_s": round(cal_s, 2),
        "calibrate_cases": float(cal_n),
        "experiments_cpus": float(os.cpu_count() or 1),
    }
