"""Step-response metrics on signals whose answers are known by hand."""

import math

import pytest

from awp_console.errors import InputError
from awp_console.experiments.metrics import step_metrics


def _grid(n=3001, T=30.0):
    return [i * T / (n - 1) for i in range(n)]


def test_first_order_decay_from_20_to_0():
    t = _grid()
    y = [20.0 * math.exp(-ti / 2.0) for ti in t]
    m = step_metrics(t, y, 20.0, 0.0)
    # within 5 % of the move (1 deg) when exp(-t/2) = 0.05: t = 2 ln 20 = 5.99 s
    assert m.overshoot_pct == 0.0
    assert m.rise_s == pytest.approx(2 * math.log(20), abs=0.01)
    assert m.settling_s == pytest.approx(2 * math.log(20), abs=0.01)


def test_underdamped_overshoot_rise_and_settling():
    t = _grid(30001)
    z, wn = 0.2, 1.0
    wd = wn * math.sqrt(1 - z * z)
    y = [1 - math.exp(-z * wn * ti) * (math.cos(wd * ti) + z / math.sqrt(1 - z * z) * math.sin(wd * ti)) for ti in t]
    m = step_metrics(t, y, 0.0, 1.0)
    assert m.overshoot_pct == pytest.approx(100 * math.exp(-z * math.pi / math.sqrt(1 - z * z)), abs=0.01)
    # rise: first time y >= 0.95 is before the first peak at pi/wd
    assert m.rise_s < math.pi / wd
    assert 1 - y[int(m.rise_s * 1000)] <= 0.05 + 1e-3
    # settles after the envelope exp(-z wn t) * 1/sqrt(1-z^2) falls near 5 %, never before a peak
    assert 10.0 < m.settling_s < -math.log(0.05 * math.sqrt(1 - z * z)) / (z * wn) + 0.01


def test_never_settles_gives_none_and_never_rises_gives_none():
    t = _grid()
    y = [20.0 - 10.0 * min(ti, 1.0) + 3.0 * math.sin(ti) for ti in t]
    m = step_metrics(t, y, 20.0, 0.0)
    assert m.rise_s is None and m.settling_s is None
    y2 = [20.0 * math.exp(-ti) + 2.0 * math.sin(3 * ti) for ti in t]  # keeps swinging +-2 deg
    m2 = step_metrics(t, y2, 20.0, 0.0)
    assert m2.rise_s is not None and m2.settling_s is None
    assert m2.overshoot_pct == pytest.approx(10.0, abs=0.2)


def test_bad_input_is_a_clear_error():
    with pytest.raises(InputError, match="no move"):
        step_metrics([0, 1], [1, 1], 1.0, 1.0)
    with pytest.raises(InputError, match="equal-length"):
        step_metrics([0, 1, 2], [1, 1], 0.0, 1.0)
