"""Paced loops and Python's cyclic garbage collector (docs/interfaces.md, "Control loop", Collector).

A full (generation 2) pass of the collector walks every tracked object with the interpreter
held, so no other thread runs meanwhile. A console process holds about 180 000 such objects
(viser, the scene, numpy, scipy, the twin): one full pass took 91 ms on the 2-core CI VM, and
215 ms in a test process holding more; the machine loop's overrun limit is 100 ms, so an
ordinary pass stopped the boom.

While a paced loop runs, :func:`hold` keeps everything alive at its start (modules, the machine,
the server, the scene) out of those passes (``gc.freeze``): a full pass then walks only what was
made since, a few tens of thousands of objects. The first holder runs one full collection first,
before its loop paces, so nothing already garbage is kept; later holders only freeze, as a full
pass then would stall the loops already running. :func:`release` by the last holder gives the
objects back to the collector.
"""

from __future__ import annotations

import gc
import threading

_lock = threading.Lock()
_holders = 0


def hold() -> None:
    """A paced loop is starting: freeze what is alive now (collect first if it is the first)."""
    global _holders
    with _lock:
        if _holders == 0:
            gc.collect()
        gc.freeze()
        _holders += 1


def release() -> None:
    """A paced loop has stopped: the last one gives every frozen object back to the collector."""
    global _holders
    with _lock:
        if _holders == 0:
            return
        _holders -= 1
        if _holders == 0:
            gc.unfreeze()


def holders() -> int:
    """How many paced loops hold the heap frozen now."""
    return _holders
