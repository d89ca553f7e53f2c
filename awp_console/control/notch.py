"""Robust notch filter (Kwon 1995, Bills 1994, as the thesis uses it on the planned trajectory).

One section: ``H(s) = (wp^2 / wz^2) (s^2 + wz^2) / (s + wp)^2``: zeros on the imaginary axis at the
mode's frequency ``wz`` (robust: the mode's damping need not be known), a critically damped
low-pass pair at ``wp = alpha * wz`` (the code's ``aux3``, "pole/zero ratio alpha"), unit DC gain.
The thesis cascades two, at the first two modes. Discretized by the bilinear transform prewarped at
``wz``, so the discrete zeros sit exactly at ``exp(+-j wz dt)`` and the DC gain stays exactly 1.
"""

from __future__ import annotations

import cmath
import math

from awp_console.errors import InputError


def notch_coefficients(f_hz: float, pole_ratio: float, dt: float) -> tuple[float, ...]:
    """(b0, b1, b2, a1, a2) of one section, a0 = 1."""
    if not (f_hz > 0 and pole_ratio > 0 and dt > 0):
        raise InputError(f"notch: frequency {f_hz} Hz, pole ratio {pole_ratio} and dt {dt} s must be > 0")
    wz = 2.0 * math.pi * f_hz
    if wz * dt >= math.pi:
        raise InputError(f"notch: {f_hz} Hz is above the Nyquist frequency {0.5 / dt} Hz")
    wp = pole_ratio * wz
    k = wz / math.tan(0.5 * wz * dt)
    g = (wp * wp) / (wz * wz)
    a0 = (k + wp) ** 2
    b0 = g * (k * k + wz * wz) / a0
    b1 = g * 2.0 * (wz * wz - k * k) / a0
    a1 = 2.0 * (k + wp) * (wp - k) / a0
    a2 = (wp - k) ** 2 / a0
    dc = (1.0 + a1 + a2) / (2.0 * b0 + b1)  # = 1 up to rounding; makes the DC gain exactly 1
    return b0 * dc, b1 * dc, b0 * dc, a1, a2


class NotchCascade:
    """Cascade of robust notches in direct form I (past inputs and outputs as state), floats only.

    Direct form I, because the gain-scheduled controller retunes the filter while it runs: its
    state is the signal itself, so new coefficients keep a steady signal steady (unit DC gain),
    where the states of a transposed form would jump.
    """

    def __init__(self, freqs_hz: tuple[float, ...], pole_ratio: float, dt: float, x0: float = 0.0):
        self.dt = dt
        self._coef = [notch_coefficients(f, pole_ratio, dt) for f in freqs_hz]
        self._s = [[0.0, 0.0, 0.0, 0.0] for _ in freqs_hz]  # x[n-1], x[n-2], y[n-1], y[n-2]
        self.reset(x0)

    def retune(self, freqs_hz: tuple[float, ...], pole_ratio: float) -> None:
        """New notch frequencies (same count), keeping the filter state (gain scheduling)."""
        if len(freqs_hz) != len(self._coef):
            raise InputError(f"notch: expected {len(self._coef)} frequencies, got {len(freqs_hz)}")
        self._coef = [notch_coefficients(f, pole_ratio, self.dt) for f in freqs_hz]

    def reset(self, x0: float) -> None:
        """Steady state at a constant input x0 (output x0)."""
        for s in self._s:
            s[:] = [x0, x0, x0, x0]

    def step(self, x: float) -> float:
        for (b0, b1, b2, a1, a2), s in zip(self._coef, self._s):
            y = b0 * x + b1 * s[0] + b2 * s[1] - a1 * s[2] - a2 * s[3]
            s[1] = s[0]
            s[0] = x
            s[3] = s[2]
            s[2] = y
            x = y
        return x

    def response(self, f_hz: float) -> complex:
        """Frequency response at f_hz (for tests and plots)."""
        z = cmath.exp(1j * 2.0 * math.pi * f_hz * self.dt)
        h = 1.0 + 0j
        for b0, b1, b2, a1, a2 in self._coef:
            h *= (b0 * z * z + b1 * z + b2) / (z * z + a1 * z + a2)
        return h
