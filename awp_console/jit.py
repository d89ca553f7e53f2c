"""Plain functions compiled with numba (``njit``, cached on disk), or left as Python.

The hot arithmetic of the twin (:mod:`awp_console.sim.plant_jit`) and of the controller's
shapers (:mod:`awp_console.control.shaper_jit`) is written once as plain functions on flat float
sequences. :func:`compile_functions` compiles a set of them that call each other through their
module's globals (each name rebound to its compiled version); :func:`entry_point` picks the
compiled version for one argument signature (about 1 us a call, no per-call type dispatch).
Compiled code is cached on disk (numba ``cache=True``; a read-only install falls back to numba's
user-wide cache) under names that follow every source file of a compile set
(:func:`sources_digest`), so a process pays the compile time only the first time after a change
to any of them.
"""

from __future__ import annotations

import hashlib
import inspect
import logging
import sys
import types
from collections.abc import Callable, Iterable
from pathlib import Path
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


def sources_digest(modules: Iterable[str]) -> str:
    """A short hash of the source files of the named (imported) modules.

    numba's disk cache knows a compiled function by its name and checks only its own file's
    time stamp: a function compiled with a callee from another file kept running the old callee
    after that file changed. Each function of a compile set is cached under its name plus this
    digest of every file of the set, so a change to any of them compiles the set afresh."""
    h = hashlib.sha256()
    for name in sorted(set(modules)):
        path = inspect.getsourcefile(sys.modules[name])
        h.update(name.encode())
        h.update(Path(path).read_bytes() if path else b"")
    return h.hexdigest()[:12]


def cache_named(fn: Callable, g: dict[str, Any], digest: str) -> Callable:
    """A copy of plain function ``fn`` reading its globals from ``g``, named for the disk cache
    with ``digest`` (:func:`sources_digest` of its compile set)."""
    f = types.FunctionType(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__)
    f.__qualname__, f.__module__ = f"{fn.__qualname__}__{digest}", fn.__module__
    return f


def compile_functions(*fns: Callable, **names: Callable) -> dict[str, Callable]:
    """``fns`` compiled (nopython, nogil, Python's error model), each calling the compiled
    versions of the others (and ``names``, already compiled) where its code names them; by name.
    Cached on disk under names that change with any file of the set (:func:`sources_digest`).
    Raises ImportError without numba."""
    import numba  # noqa: F401 - ImportError here: no numba

    digest = sources_digest(
        [fn.__module__ for fn in fns] + [getattr(v, "py_func", v).__module__ for v in names.values()]
    )
    out: dict[str, Callable] = {}
    spaces = []
    for fn in fns:
        g = dict(fn.__globals__)  # its module's names; the compiled ones replace them below
        out[fn.__name__] = njit_cached(cache_named(fn, g, digest))
        spaces.append(g)
    for g in spaces:  # read when each is first compiled (lazily, at its first call)
        g.update(names)
        g.update(out)
    return out


def entry_point(fn: Callable, *args) -> Callable:
    """``fn`` (a kernel) for arguments of exactly the types of ``args``: compiled, the compiled
    version's entry point (no per-call type dispatch, about 1 us a call; call it with arguments
    of those types only), else ``fn`` itself. Looked up by :func:`_type_key` of the arguments
    (numba's own typing and signature lookup took half of building a controller)."""
    compile_ = getattr(fn, "compile", None)
    if compile_ is None:
        return fn
    key = (fn, *map(_type_key, args))
    found = _entry_points.get(key) if None not in key else None
    if found is None:
        import numba

        found = compile_(tuple(numba.typeof(a) for a in args))
        if None not in key:
            _entry_points[key] = found
    return found


_entry_points: dict[tuple, Callable] = {}  # (kernel, the arguments' type keys) -> entry point


def _type_key(a: Any) -> Any:
    """What numba's type of ``a`` depends on (None: typed each time).

    A float's, bool's or (int64) int's class; an array's dtype, dimensions, layout, alignment
    and writability (numba types it as Array(dtype, ndim, layout, readonly, aligned)); None for
    anything else (a tuple's or list's type depends on its items)."""
    t = type(a)
    if t is float or t is bool:
        return t
    if t is int:
        return t if -(2**63) <= a < 2**63 else None  # int64 (beyond: uint64 or refused)
    if t.__module__ == "numpy" and t.__name__ == "ndarray":
        f = a.flags
        return (a.dtype.str, a.ndim, f.c_contiguous, f.f_contiguous, f.writeable, f.aligned)
    return None


__all__ = ["cache_named", "compile_functions", "entry_point", "njit_cached", "sources_digest"]
