"""An attempt's outcome: each criterion's measured value and verdict, pass/fail and a score.

The exercise itself is data (awp_console/config/exercise.py). ``evaluate(exercise, metrics)``
judges the metrics against its criteria; the score (0..100) gives each criterion an equal share:
full for a pass, for a miss the share left after its relative shortfall (a value 20 % beyond its
threshold keeps 80 % of the share), none for a missing value. The attempt passes only when every
criterion does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from awp_console.config.exercise import Criterion, Exercise


@dataclass(frozen=True)
class CriterionResult:
    metric: str
    op: str
    threshold: float
    unit: str
    value: float
    passed: bool
    label: str = ""

    def as_dict(self) -> dict:
        return {
            "metric": self.metric,
            "op": self.op,
            "threshold": self.threshold,
            "unit": self.unit,
            "value": None if math.isnan(self.value) else self.value,
            "passed": self.passed,
            "label": self.label,
        }


def credit(c: Criterion, value: float) -> float:
    """A criterion's share of the score, 0..1."""
    if math.isnan(value):
        return 0.0
    if c.passes(value):
        return 1.0
    scale = max(abs(c.threshold), 1.0)
    return max(0.0, 1.0 - abs(value - c.threshold) / scale)


def evaluate(ex: Exercise, metrics: dict[str, float]) -> tuple[tuple[CriterionResult, ...], bool, float]:
    """(each criterion's result, passed, score 0..100) of ``metrics`` against ``ex``'s criteria."""
    results = []
    total = 0.0
    for c in ex.criteria:
        v = float(metrics.get(c.metric, math.nan))
        ok = c.passes(v)
        results.append(CriterionResult(c.metric, c.op, c.threshold, c.unit, v, ok, c.label))
        total += credit(c, v)
    score = round(100.0 * total / len(ex.criteria), 1)
    return tuple(results), all(r.passed for r in results), score


@dataclass
class AttemptResult:
    """One finished attempt (what the records store)."""

    exercise: Exercise
    trainee: str
    started_at: str  # ISO 8601, UTC
    ended_at: str
    duration_s: float  # attempt (machine) time
    metrics: dict[str, float]
    criteria: tuple[CriterionResult, ...]
    passed: bool
    score: float
    trace: object  # awp_console.training.trace.Trace
    ended_by: str = "done"  # "done", "time limit", "driver", "trainee"
    autopilot: bool = False
    faults: list[dict] = field(default_factory=list)  # the faults injected: name, params, at_s, cleared_s

    def summary(self) -> dict:
        return {
            "id": self.exercise.id,
            "trainee": self.trainee,
            "passed": self.passed,
            "score": self.score,
            "metrics": {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in self.metrics.items()},
        }
