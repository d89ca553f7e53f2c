"""Step-response figures of a move from y0 to y_target, as the thesis defines them (section 4.1).

- overshoot: how far the response passes the target, in % of the move |y_target - y0| (0 if never);
- rise time: first time the response comes within ``band`` (5 %) of the move from the target;
- settling time: time after which it stays within that band to the end of the record; None if
  it is outside the band at the end (the thesis's "> 30").
Times are relative to ``t[0]``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from awp_console.errors import InputError


@dataclass(frozen=True)
class StepMetrics:
    overshoot_pct: float
    rise_s: float | None
    settling_s: float | None


def step_metrics(t: Sequence[float], y: Sequence[float], y0: float, y_target: float, band: float = 0.05) -> StepMetrics:
    if len(t) != len(y) or len(t) < 2:
        raise InputError(f"step_metrics: need equal-length t and y with >= 2 samples, got {len(t)}, {len(y)}")
    move = y_target - y0
    if move == 0:
        raise InputError("step_metrics: y0 equals y_target, no move to measure")
    sign = 1.0 if move > 0 else -1.0
    tol = band * abs(move)
    past = max(sign * (v - y_target) for v in y)
    overshoot = max(0.0, past) / abs(move) * 100.0
    rise = next((ti - t[0] for ti, v in zip(t, y) if abs(v - y_target) <= tol), None)
    settling = None
    if abs(y[-1] - y_target) <= tol:
        settling = 0.0
        for i in range(len(y) - 1, -1, -1):
            if abs(y[i] - y_target) > tol:
                settling = t[i + 1] - t[0]
                break
    return StepMetrics(overshoot, rise, settling)
