"""omega/zeta identification: unbiased on synthetic ring-downs with known omega, zeta, noise."""

import math

import numpy as np
import pytest

from awp_console.control.identify import fit_damped, half_power_zeta
from awp_console.errors import InputError


def _record(w, z, rng, fs=200.0, seconds=20.0, noise=0.01):
    t = np.arange(0, seconds, 1 / fs)
    a = 1.5 * np.exp(-z * w * t) * np.cos(w * math.sqrt(1 - z * z) * t + rng.uniform(0, 2 * math.pi))
    return t, a + rng.normal(0, noise, len(t)) + 0.003


@pytest.mark.parametrize("w,z", [(16.0, 0.037), (9.2, 0.026), (5.5, 0.021), (9.2, 0.04)])
def test_fit_is_unbiased(w, z):
    rng = np.random.default_rng(42)
    fits = [fit_damped(*_record(w, z, rng)) for _ in range(12)]
    assert np.mean([f.omega_rad_s for f in fits]) == pytest.approx(w, rel=1e-3)
    assert np.mean([f.zeta for f in fits]) == pytest.approx(z, rel=0.02)


def test_short_record_half_power_is_biased_fit_is_not():
    rng = np.random.default_rng(1)
    t, a = _record(9.2, 0.026, rng, seconds=6.0)
    assert fit_damped(t, a).zeta == pytest.approx(0.026, rel=0.03)
    assert abs(half_power_zeta(t, a)[1] - 0.026) > 0.1 * 0.026


def test_bad_input_is_a_clear_error():
    with pytest.raises(InputError, match="50 samples"):
        fit_damped([0, 1, 2], [0, 1, 0])
