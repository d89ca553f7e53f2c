"""Experiments on every core: wall time of the full shaping set and of the shaper calibration.

- ``shaping_full_wall_s``: `experiment shaping --axis both --payload-kg 0 227 --elevation-deg
  0 35 70 --extend` (every shaper, the default lengths), target <= 30 s;
- ``calibrate_wall_s``: `experiment calibrate` with its default grid (8 lengths x 7 elevations x
  2 payloads x 2 planes), target <= 15 s.

Both run their independent cases in ``os.cpu_count()`` worker processes (the experiments'
default) and include everything the command does: the machine file, the plant's modal table
(as a command finds it after the first: in the disk cache, sim/modal_cache.py), the runs, the
identification, the table; not the report (``--no-report``). ``modal_table_build_s`` is the
first command's extra (the table built and stored), ``modal_table_load_s`` a later one's read. ``experiments_cpus``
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


def _modal_table_s() -> tuple[float, float]:
    """(build and store, load) times of the modal table, s, in a cache directory of their own."""
    import tempfile

    from awp_console.config import load_machine
    from awp_console.sim import modal_cache
    from awp_console.sim.modal_table import modal_table

    machine = load_machine("awp24")
    saved = os.environ.get(modal_cache.ENV)
    with tempfile.TemporaryDirectory() as d:
        os.environ[modal_cache.ENV] = d
        try:
            out = []
            for _ in range(2):  # cold: built and stored; then as a later process: read
                _forget_modal_tables()
                t0 = time.perf_counter()
                modal_table(machine)
                out.append(time.perf_counter() - t0)
        finally:
            if saved is None:
                os.environ.pop(modal_cache.ENV, None)
            else:
                os.environ[modal_cache.ENV] = saved
            _forget_modal_tables()
    return out[0], out[1]


def run() -> dict[str, float]:
    from awp_console.experiments import calibrate, shaping

    build_s, load_s = _modal_table_s()
    _forget_modal_tables()
    shaping_s, shaping_n, shaping_cpu = _wall(shaping, list(SHAPING_FULL))
    _forget_modal_tables()  # each figure reads its own modal table (from the disk cache), as a fresh command does
    cal_s, cal_n, cal_cpu = _wall(calibrate, [])
    return {
        "shaping_full_wall_s": round(shaping_s, 2),
        "shaping_full_cases": float(shaping_n),
        "shaping_full_cpu_s": round(shaping_cpu, 2),
        "calibrate_wall_s": round(cal_s, 2),
        "calibrate_cases": float(cal_n),
        "calibrate_cpu_s": round(cal_cpu, 2),
        "experiments_cpus": float(os.cpu_count() or 1),
        "modal_table_build_s": round(build_s, 3),
        "modal_table_load_s": round(load_s, 4),
    }
