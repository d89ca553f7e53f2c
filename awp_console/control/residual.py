"""How much vibration an impulse sequence leaves: the Singer-Seering measure every shaper is
checked against, and the frequency band over which it stays small."""

from __future__ import annotations

import math
from collections.abc import Sequence

from awp_console.errors import InputError

_NAN = float("nan")


def residual_vibration(amplitudes: Sequence[float], times_s: Sequence[float], omega_rad_s: float, zeta: float) -> float:
    """Singer-Seering residual vibration V(omega, zeta) of an impulse sequence: the vibration
    amplitude left after the last impulse, as a fraction of the amplitude a single impulse of the
    same total size starts (1.0 = no reduction):
    V = exp(-zeta*omega*t_N) * |sum A_i exp(zeta*omega*t_i) exp(j*omega_d*t_i)| / sum A_i."""
    total = sum(amplitudes)
    if total == 0.0:
        raise InputError("residual vibration: the amplitudes sum to zero")
    wd = omega_rad_s * math.sqrt(1.0 - zeta * zeta)
    t_end = max(t for a, t in zip(amplitudes, times_s) if a != 0.0)  # trailing zeros change nothing
    c = s = 0.0
    for a, t in zip(amplitudes, times_s):
        e = a * math.exp(-zeta * omega_rad_s * (t_end - t))
        c += e * math.cos(wd * t)
        s += e * math.sin(wd * t)
    return math.hypot(c, s) / abs(total)


def insensitive_band(
    amplitudes: Sequence[float], times_s: Sequence[float], omega_rad_s: float, zeta: float, vmax: float = 0.05
) -> tuple[float, float]:
    """The frequency band (lo, hi) around omega_rad_s, in rad/s, in which V <= vmax: how far the
    real mode may be from the design before the shaper lets more than vmax through.
    (A scan in 0.1 % steps from 0.3 to 3 times omega; (nan, nan) if V > vmax at the design.)"""

    def ok(w: float) -> bool:
        return residual_vibration(amplitudes, times_s, w, zeta) <= vmax

    if not ok(omega_rad_s):
        return _NAN, _NAN
    lo = hi = omega_rad_s
    step = 0.001 * omega_rad_s
    while lo - step > 0.3 * omega_rad_s and ok(lo - step):
        lo -= step
    while hi + step < 3.0 * omega_rad_s and ok(hi + step):
        hi += step
    return lo, hi


__all__ = ["insensitive_band", "residual_vibration"]
