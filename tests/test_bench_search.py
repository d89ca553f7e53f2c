"""The classroom bench's search for the largest classroom kept at real time (bench/classroom.py)."""

from __future__ import annotations

import pytest

from awp_console.bench.classroom import search_largest


def keeps_up_to(limit: int):
    tried: list[int] = []

    def trial(n: int) -> dict:
        tried.append(n)
        return {"ok": n <= limit, "n": n}

    return trial, tried


@pytest.mark.parametrize("first", [1, 7, 15, 20, 31, 40])
@pytest.mark.parametrize("limit", [0, 1, 5, 18, 20, 21, 33, 40])
def test_the_search_finds_the_boundary_from_any_first_guess(first, limit):
    trial, tried = keeps_up_to(limit)
    results = search_largest(trial, first, 40, max_trials=16)
    best = max((n for n, r in results.items() if r["ok"]), default=0)
    assert best == limit, (tried, limit)
    assert list(results) == tried and len(set(tried)) == len(tried)  # no N run twice


def test_a_stop_at_twenty_is_found_from_the_bare_twins_first_guess():
    """Stop 20's search ran 15 then 22 (failed) then stepped by 25 % and reported 15 or 18 where
    20 stations kept up: it now bisects between them."""
    trial, tried = keeps_up_to(20)
    results = search_largest(trial, 15, 40)
    assert tried == [15, 22, 18, 20, 21] and results[20]["ok"]


def test_the_search_stops_at_the_trial_budget():
    trial, tried = keeps_up_to(39)
    search_largest(trial, 1, 40, max_trials=4)
    assert tried == [1, 2, 3, 5]
