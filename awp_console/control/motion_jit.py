"""The Cartesian motion path and the measurement (:mod:`awp_console.control.motion_kernel`), the
plausibility checks' quiet tick (:mod:`awp_console.control.plausibility_kernel`) and the output
stage (:func:`awp_console.control.shaper_kernel.output_stage`, compiled with the shapers)
compiled with numba (:mod:`awp_console.jit`), unless ``AWP_CONTROL_JIT`` is "0" or numba is
missing: then the controller runs its Python path (the reference the kernels are held to)."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from awp_console.control import motion_kernel as mk
from awp_console.control import plausibility_kernel as pk
from awp_console.control.shaper_jit import compiled, jit_wanted


@functools.lru_cache(maxsize=1)
def _compiled() -> dict[str, Callable[..., Any]] | None:
    try:
        from awp_console.jit import compile_functions

        shapers = compiled()  # the output stage, compiled with the shapers' functions it calls
        if shapers is None:
            return None
        return compile_functions(
            mk._dl_mul,
            mk._norm,
            mk.hypot,
            mk.ik,
            mk.joint_rates,
            mk.lever,
            mk.axis_step,
            mk.cartesian,
            mk.measure,
            pk.quiet_tick,
            output_stage=shapers.output_stage,
        )
    except ImportError:
        return None


def kernel() -> Callable[..., Any] | None:
    """The compiled :func:`motion_kernel.cartesian` (the Cartesian tick, and the output stage
    with it when asked), or None (not wanted, or no numba)."""
    f = _compiled() if jit_wanted() else None
    return f["cartesian"] if f is not None else None


def measure_kernel() -> Callable[..., Any] | None:
    """The compiled :func:`motion_kernel.measure`, or None (not wanted, or no numba)."""
    f = _compiled() if jit_wanted() else None
    return f["measure"] if f is not None else None


def plausibility_kernel() -> Callable[..., Any] | None:
    """The compiled :func:`plausibility_kernel.quiet_tick`, or None (not wanted, or no numba)."""
    f = _compiled() if jit_wanted() else None
    return f["quiet_tick"] if f is not None else None


def output_kernel() -> Callable[..., Any] | None:
    """The compiled :func:`shaper_kernel.output_stage`, or None (not wanted, or no numba)."""
    shapers = compiled() if jit_wanted() else None
    return shapers.output_stage if shapers is not None else None


__all__ = ["kernel", "measure_kernel", "output_kernel", "plausibility_kernel"]
