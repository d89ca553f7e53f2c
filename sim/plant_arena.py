"""The compiled twin's arrays in one: state, parameters, modal tables, accelerometer records,
noise buffers and cursors and the accelerometer's queue back to back in one float64 array, the
"arena"; the plant's attributes (``S``, ``P`` ...) are views of it.

Why: numba unboxes every array argument of a compiled call (about 0.2 us each, a number 0.02 us)
and the step takes seven, each 10 ms tick. :func:`run` takes the arena alone and slices the
parts out of it (free in compiled code) by the offsets and shapes in its head.
"""

from __future__ import annotations

import numpy as np

from awp_console.sim.plant_layout import DT, N
from awp_console.sim.plant_step import advance, queue_accel, stage_frame

#: the parts, in the arena's order: sim.plant_step.advance's arrays, then the accelerometer's queue
PARTS = ("S", "P", "TL", "TS", "EA", "Z", "H", "Q")
# the head: each part's offset, then the end (part i is A[A[i] : A[i + 1]]); the shapes of TL, TS, Z
TL_SHAPE, TS_SHAPE, Z_SHAPE = 9, 12, 15
HEAD_LEN = 17


def pack(parts: tuple[np.ndarray, ...]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
    """A new arena holding copies of ``parts`` (:data:`PARTS`' arrays; H int64, the rest float64),
    and its views that stand for them, of their shapes and types."""
    tl, ts, z = parts[2].shape, parts[3].shape, parts[5].shape
    if (len(tl), len(ts), len(z)) != (3, 3, 2):
        raise ValueError(f"plant arena: TL, TS, Z of shapes {tl}, {ts}, {z}: run() slices 3, 3 and 2 dimensions")
    ends = np.cumsum([HEAD_LEN] + [p.size for p in parts])
    A = np.zeros(int(ends[-1]))
    A[: len(ends)] = ends
    A[TL_SHAPE : TL_SHAPE + 3], A[TS_SHAPE : TS_SHAPE + 3], A[Z_SHAPE : Z_SHAPE + 2] = tl, ts, z
    views = []
    for p, a, b in zip(parts, ends[:-1], ends[1:]):
        v = A[a:b] if p.dtype == np.float64 else A[a:b].view(p.dtype)  # H: the cursors, int64
        v = v.reshape(p.shape)
        v[...] = p
        views.append(v)
    return A, tuple(views)


def run(A, n: int, r: float) -> None:
    """``n`` plant steps (:func:`sim.plant_step.advance`) on the arena ``A``; the accelerometer's
    records then join its queue (:func:`sim.plant_step.queue_accel`, at the plant's time after
    them, ``r`` records handed out) and the frame's values are staged (:func:`sim.plant_step.stage_frame`)."""
    s, p, tl, ts, ea, z, h, q, end = (
        int(A[0]), int(A[1]), int(A[2]), int(A[3]), int(A[4]), int(A[5]), int(A[6]), int(A[7]), int(A[8])
    )  # fmt: skip
    S, P, EA, Q = A[s:p], A[p:tl], A[ea:z], A[q:end]
    TL = A[tl:ts].reshape((int(A[TL_SHAPE]), int(A[TL_SHAPE + 1]), int(A[TL_SHAPE + 2])))
    TS = A[ts:ea].reshape((int(A[TS_SHAPE]), int(A[TS_SHAPE + 1]), int(A[TS_SHAPE + 2])))
    Z = A[z:h].reshape((int(A[Z_SHAPE]), int(A[Z_SHAPE + 1])))
    na = advance(S, P, TL, TS, n, EA, Z, A[h:q].view(np.int64))[0]
    now = S[N] * P[DT]
    first, due = queue_accel(Q, EA, na, now, int(r))
    stage_frame(S, Q, now, first, due)
