"""Robust notch cascade: zeros exactly at the modes, unit DC gain, steady start, retuning."""

import math

import pytest

from awp_console.control.notch import NotchCascade, notch_coefficients
from awp_console.errors import InputError

DT = 1e-3


@pytest.mark.parametrize("freqs,ratio", [((0.195, 2.94), 0.85), ((0.654, 9.35), 0.075), ((1.0,), 2.0)])
def test_zeros_at_the_modes_and_unit_dc_gain(freqs, ratio):
    f = NotchCascade(freqs, ratio, DT)
    assert abs(f.response(0.0) - 1.0) < 1e-12
    for fz in freqs:
        assert abs(f.response(fz)) < 1e-9
        assert abs(f.response(fz)) < 1e-6 * abs(f.response(fz * 1.3))  # a notch, not a stop band


def test_time_domain_sinusoid_at_the_notch_is_removed_and_dc_passes():
    f = NotchCascade((0.5,), 1.0, DT)
    w = 2 * math.pi * 0.5
    out = [f.step(math.sin(w * k * DT)) for k in range(40000)]
    assert max(abs(v) for v in out[30000:]) < 1e-4
    g = NotchCascade((0.5, 3.0), 0.5, DT, x0=0.0)
    y = [g.step(1.0) for _ in range(60000)]
    assert y[-1] == pytest.approx(1.0, abs=1e-6)


def test_reset_starts_in_steady_state_and_retune_keeps_dc():
    f = NotchCascade((0.195, 2.94), 0.85, DT, x0=0.349)
    assert [f.step(0.349) for _ in range(5)] == pytest.approx([0.349] * 5, abs=1e-12)
    f.retune((0.3, 4.0), 0.5)
    assert f.step(0.349) == pytest.approx(0.349, abs=1e-12)
    assert abs(f.response(0.3)) < 1e-9
    with pytest.raises(InputError, match="expected 2 frequencies"):
        f.retune((0.3,), 0.5)


def test_bad_parameters_are_clear_errors():
    with pytest.raises(InputError, match="Nyquist"):
        notch_coefficients(600.0, 1.0, DT)
    with pytest.raises(InputError, match="must be > 0"):
        notch_coefficients(1.0, 0.0, DT)
