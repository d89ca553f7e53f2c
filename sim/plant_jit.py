"""The twin's step compiled with numba when it is installed (and ``AWP_TWIN_JIT`` is not "0"),
else the same functions run as Python on lists (the fallback).

The step's functions call each other through their modules' globals; compiling rebinds those
names to the compiled versions. Compiled code is cached on disk (numba ``cache=True``), so a
process pays the compile time (a few seconds) only the first time after a change.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import NamedTuple

from awp_console.jit import cache_named, njit_cached, sources_digest
from awp_console.sim import boom_modes, hydraulics, noise_streams, plant_arena, plant_layout, plant_step, port_pressures


class Kernels(NamedTuple):
    advance: Callable
    refresh: Callable
    sample: Callable
    poll: Callable
    queue_accel: Callable
    stage_frame: Callable
    run: Callable | None  # the step on the plant's arena (sim.plant_arena); None: the Python step, on lists
    noise_refill: Callable | None  # None: the noise streams are drawn as Python
    compiled: bool


PYTHON = Kernels(
    plant_step.advance,
    plant_step.refresh,
    plant_step.sample,
    plant_step.poll,
    plant_step.queue_accel,
    plant_step.stage_frame,
    None,
    None,
    False,
)


def jit_wanted() -> bool:
    return os.environ.get("AWP_TWIN_JIT", "1") != "0"


@functools.lru_cache(maxsize=1)
def compiled() -> Kernels | None:
    """The compiled kernels, or None without numba."""
    try:
        import numba  # noqa: F401 - only: is numba there
    except ImportError:
        return None

    # the set's functions call each other across these files: each is cached under a name that
    # follows all of them (awp_console.jit.sources_digest; numba checks only a function's own file)
    digest = sources_digest(
        m.__name__
        for m in (hydraulics, boom_modes, port_pressures, plant_layout, plant_step, plant_arena, noise_streams)
    )

    def jit(fn, **names):
        g = dict(fn.__globals__)
        g.update(names)
        return njit_cached(cache_named(fn, g, digest))

    stroke = jit(hydraulics.stroke_increment)
    modal = jit(boom_modes.refresh_modal)
    ports = jit(port_pressures.refresh_ports)
    refresh = jit(plant_step.refresh, refresh_modal=modal, refresh_ports=ports)
    reading = jit(plant_step._reading)
    poll = jit(plant_step.poll)
    sample = jit(plant_step.sample, _reading=reading, poll=poll)
    advance = jit(plant_step.advance, refresh=refresh, stroke_increment=stroke, sample=sample, poll=poll)
    queue = jit(plant_step.queue_accel)
    stage = jit(plant_step.stage_frame)
    run = jit(plant_arena.run, advance=advance, queue_accel=queue, stage_frame=stage)
    temper = jit(noise_streams.temper)
    word = jit(noise_streams.word, _twist=jit(noise_streams._twist, _mix=jit(noise_streams._mix)), temper=temper)
    fraction = jit(noise_streams.fraction)
    draw = jit(noise_streams.draw, fractions=jit(noise_streams.fractions, word=word, fraction=fraction, temper=temper))
    return Kernels(advance, refresh, sample, poll, queue, stage, run, jit(noise_streams.refill, draw=draw), True)


def kernels(jit: bool | None = None) -> Kernels:
    """The step to use: compiled if asked (None: if available and wanted), else Python."""
    explicit = jit is not None
    if not (jit if explicit else jit_wanted()):
        return PYTHON
    k = compiled()
    if k is None:
        if explicit:
            raise RuntimeError("the compiled twin step needs numba (pip install numba)")
        return PYTHON
    return k
