"""The shapers' per-tick functions (:mod:`awp_console.control.shaper_kernel`) compiled with numba
(:mod:`awp_console.jit`), unless ``AWP_CONTROL_JIT`` is "0" or numba is missing: then the same
functions run as Python on lists (without the packed tick, which needs arrays: None)."""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any, NamedTuple

from awp_console.control import shaper_kernel as sk


class ShaperKernels(NamedTuple):
    step: Callable[..., Any]
    push: Callable[..., Any]
    schedule: Callable[..., Any]
    output: Callable[..., Any]
    deadband: Callable[..., Any]
    design: Callable[..., Any]
    table_at: Callable[..., Any]
    output_stage: Callable[..., Any]
    step_packed: Callable[..., Any] | None
    compiled: bool


PYTHON = ShaperKernels(
    sk.step, sk.push, sk.schedule, sk.output, sk.deadband, sk.design, sk.table_at, sk.output_stage, None, False
)


def jit_wanted() -> bool:
    return os.environ.get("AWP_CONTROL_JIT", "1") != "0"


@functools.lru_cache(maxsize=1)
def compiled() -> ShaperKernels | None:
    """The compiled kernels, or None without numba."""
    try:
        from awp_console.jit import compile_functions

        f = compile_functions(
            sk._bisect_right,
            sk._locate,
            sk.table_at,
            sk.design,
            sk.push,
            sk.schedule,
            sk.output,
            sk.deadband,
            sk.step,
            sk.output_stage,
            sk.step_packed,
        )
    except ImportError:
        return None
    return ShaperKernels(
        f["step"],
        f["push"],
        f["schedule"],
        f["output"],
        f["deadband"],
        f["design"],
        f["table_at"],
        f["output_stage"],
        f["step_packed"],
        True,
    )


def kernels() -> ShaperKernels:
    """The kernels to use: compiled when numba is there and wanted, else Python."""
    if not jit_wanted():
        return PYTHON
    return compiled() or PYTHON


__all__ = ["PYTHON", "ShaperKernels", "compiled", "jit_wanted", "kernels"]
