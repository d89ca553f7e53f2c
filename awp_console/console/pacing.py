"""Absolute frame deadlines: a pacer keeps ``start + k * period`` (no drift from late wakes),
skips the slots it missed and never catches up in a burst."""

from __future__ import annotations

import math


def next_slot(deadline_s: float, period_s: float, now_s: float) -> float:
    """The first deadline after ``deadline_s`` on its grid (``deadline_s + k * period_s``,
    k >= 1) that is still ahead of ``now_s``: the slots already missed are skipped."""
    nxt = deadline_s + period_s
    if nxt <= now_s:
        nxt += (math.floor((now_s - nxt) / period_s) + 1) * period_s
        if nxt <= now_s:  # rounding at a slot's edge
            nxt += period_s
    return nxt
