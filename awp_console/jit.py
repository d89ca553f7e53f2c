"""Plain functions compiled with numba (``njit``, cached on disk), or left as Python.

The hot arithmetic of the twin (:mod:`awp_console.sim.plant_jit`) and of the controller's
shapers (:mod:`awp_console.control.shaper_jit`) is written once as plain functions on flat float
sequences. :func:`compile_functions` compiles a set of them that call each other through their
module's globals (each name rebound to its compiled version); :func:`entry_point` picks the
compiled version for one argument signature (about 1 us a call, no per-call type dispatch).
Compiled code is cached on disk (numba ``cache=True``; a read-only install falls back to numba's
user-wide cache), so a process pays the compile time only the first time after a change.
"""

from __future__ import annotations

import logging
import types
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)


def njit_cached(f: Callable[..., Any]) -> Callable[..., Any]:
    """``f`` compiled lazily (nopython, nogil, Python's error model), its machine code cached
    on disk. Where numba finds no writable cache location (a read-only install and no writable
    home: numba raises RuntimeError when the function is decorated), compiled without the cache,
    logged once per function: every process then pays the compile time."""
    import numba

    try:
        return numba.njit(cache=True, nogil=True, error_model="python")(f)
    except RuntimeError as e:
        log.warning("numba cannot cache %s (%s): compiled in each process", f.__qualname__, e)
        return numba.njit(cache=False, nogil=True, error_model="python")(f)


def compile_functions(*fns: Callable, **names: Callable) -> dict[str, Callable]:
    """``fns`` compiled (nopython, nogil, Python's error model), each calling the compiled
    versions of the others (and ``names``, already compiled) where its code names them; by name.
    Raises ImportError without numba."""
    import numba  # noqa: F401 - ImportError here: no numba

    out: dict[str, Callable] = {}
    spaces = []
    for fn in fns:
        g = dict(fn.__globals__)  # its module's names; the compiled ones replace them below
        f = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
        f.__qualname__, f.__module__ = fn.__qualname__, fn.__module__
        out[fn.__name__] = njit_cached(f)
        spaces.append(g)
    for g in spaces:  # read when each is first compiled (lazily, at its first call)
        g.update(names)
        g.update(out)
    return out


def entry_point(fn: Callable, *args) -> Callable:
    """``fn`` (a kernel) for arguments of exactly the types of ``args``: compiled, the compiled
    version's entry point (no per-call type dispatch, about 1 us a call; call it with arguments
    of those types only), else ``fn`` itself."""
    compile_ = getattr(fn, "compile", None)
    if compile_ is None:
        return fn
    import numba

    return compile_(tuple(numba.typeof(a) for a in args))


__all__ = ["compile_functions", "entry_point", "njit_cached"]
