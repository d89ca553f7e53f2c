"""The machine's own speed, reported beside the figures: a fixed pure-Python loop that no change
to the project touches (float arithmetic, a tuple packed and unpacked, a method call: what a
tick's glue is made of), timed with the thread's CPU time at the start of a bench run and again
at its end.

Figures of two runs, or of two machines, compare only as far as their references do: the
2-core VM here ran the same code up to 1.7x slower from one minute to the next, and one
session's VM ran it 2-3x slower than another's (docs/design.md, section 8).
"""

from __future__ import annotations

import time

N_ITER = 200_000
ROUNDS = 5


class _Axis:
    def __init__(self) -> None:
        self.gain = 0.5

    def step(self, e: float) -> float:
        return self.gain * e


def _loop(n: int) -> float:
    ax = _Axis()
    t = (1.0, 2.0, 3.0, 4.0)
    x = 0.0
    for i in range(n):
        a, b, c, d = t
        t = (b, c, d, a + 1e-9 * i)
        x += ax.step(a * b - c / (d + 1.0))
    return x


def reference_ns() -> float:
    """One iteration of the reference loop, ns: the fastest of ``ROUNDS`` rounds (thread CPU time)."""
    best = float("inf")
    for _ in range(ROUNDS):
        t0 = time.thread_time_ns()
        _loop(N_ITER)
        best = min(best, time.thread_time_ns() - t0)
    return best / N_ITER


def run() -> dict[str, float]:
    return {"machine_ref_loop_ns": reference_ns()}


if __name__ == "__main__":
    print(run())
