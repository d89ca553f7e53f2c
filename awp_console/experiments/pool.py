"""Independent experiment cases over every core: the ``--jobs`` option and :func:`pool_map`.

Each case is a fresh, seeded twin, so a case's result does not depend on the process it ran in:
results come back in order and are identical to a serial run (``--jobs 1``). What every case
reads (``warm``: the modal table, the compiled step, the shapers' history sizing or the fit's
imports) is built once in the parent; forked workers inherit it and numba's on-disk cache
(``cache=True``) spares a spawned worker recompiling the step.
"""

from __future__ import annotations

import argparse
import contextlib
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING

from awp_console import collector
from awp_console.errors import InputError

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine

JOBS_HELP = "worker processes (default: the CPU count; 1: serial, same results)"


def add_jobs_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("--jobs", type=int, default=None, help=JOBS_HELP)


def check_jobs(jobs: int | None) -> None:
    if jobs is not None and jobs < 1:
        raise InputError(f"--jobs {jobs} must be >= 1")


def cpu_count() -> int:
    """The CPUs this process may run on (its affinity), at least 1."""
    import os

    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def start_method() -> str:
    """How workers start: "fork" (cheap: they inherit the parent's tables and compiled step) only
    while this process runs a single thread; a fork copies whatever lock another thread holds at
    that instant (logging's, a C library's), and a worker that needs it hangs for good. With
    other threads running (a console serving, a test session's servers) workers are spawned."""
    import multiprocessing
    import threading

    if "fork" in multiprocessing.get_all_start_methods() and threading.active_count() == 1:
        return "fork"
    return "spawn"


_worker: dict = {}  # in a worker process: "machine", the machine its jobs refer to


def _init_worker(machine: AwpMachine, warm: Callable[[AwpMachine], None]) -> None:
    """A worker's start (the pool's initializer): the machine its jobs refer to and what
    ``warm`` builds for them. Forked workers inherit that from the parent (nothing to do but
    note the machine); spawned ones build it here, once per worker rather than once per case."""
    _worker["machine"] = machine
    warm(machine)
    collector.hold()  # see pool_map (a forked worker inherits the parent's hold: it only freezes)


def warm_closed_loop(machine: AwpMachine) -> None:
    """What a closed-loop case reads: the modal table, the compiled step, the shapers' history
    sizing (the default ``warm`` of :func:`pool_map`)."""
    from awp_console.control.shaper_table import max_zv_delay
    from awp_console.sim.modal_table import modal_table
    from awp_console.sim.plant_jit import kernels

    modal_table(machine)
    kernels()
    for table in (machine.controller.shaper.lift, machine.controller.shaper.slew):
        max_zv_delay(table)


def _call(job):
    """A job of :func:`pool_map` in a worker: ``fn(w)``, the machine put back where it was cut."""
    fn, cut, rest = job
    return fn((_worker["machine"], *rest) if cut else rest)


def pool_map(
    fn,
    work: list,
    machine: AwpMachine,
    jobs: int | None = None,
    warm: Callable[[AwpMachine], None] = warm_closed_loop,
) -> list:
    """``[fn(w) for w in work]``, in ``jobs`` (default :func:`cpu_count`) worker processes when
    there are several, in order. ``warm(machine)`` (a module-level function) builds what every
    case reads (default :func:`warm_closed_loop`): forked workers inherit what the parent built
    with it here; spawned ones (:func:`start_method`) build it again, once each (the pool's
    initializer). A job that is a tuple starting with ``machine`` is sent
    without it (the workers hold it from their start: a machine is about 25 kB of pickle a job).
    Jobs go out one at a time, so a worker that drew short cases takes the next one while the
    other is still on a long one (cases differ several-fold: settling, ring-down lengths)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from awp_console.experiments.report import track

    jobs = jobs or cpu_count()
    if jobs <= 1 or len(work) <= 1:
        with _heap_held():
            return [fn(w) for w in track(work, "runs")]
    warm(machine)  # built once here; forked workers inherit the caches
    ctx = multiprocessing.get_context(start_method())
    workers = min(jobs, len(work))
    sent = []
    for w in work:
        cut = isinstance(w, tuple) and len(w) > 0 and w[0] is machine
        sent.append((fn, cut, w[1:] if cut else w))
    with (
        _heap_held(),
        ProcessPoolExecutor(
            max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(machine, warm)
        ) as ex,
    ):
        return list(track(ex.map(_call, sent, chunksize=1), "runs", total=len(work)))


@contextlib.contextmanager
def _heap_held() -> Iterator[None]:
    """What is alive now (modules, the machine, the warm caches) kept out of the collector's
    passes while the cases run (:func:`awp_console.collector.hold`): a case makes its twin and
    controller afresh, and the passes their objects set off walked the whole heap, some 7 % of
    a case's CPU time (1-2 % frozen). Forked workers inherit the frozen heap."""
    collector.hold()
    try:
        yield
    finally:
        collector.release()
