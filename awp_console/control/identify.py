"""omega_n and zeta of a decaying vibration from an accelerometer record (no model knowledge).

Method: a damped-sinusoid least-squares fit. The start values come from the spectrum peak
(zero-padded FFT, parabolic interpolation) and from a log-linear fit of the Hilbert envelope of
the band-passed signal; the final fit is made on the raw record (no filter, so no filter bias):

    a(t) = exp(-zeta omega t) (A cos(omega_d t) + B sin(omega_d t)) + c,  omega_d = omega sqrt(1 - zeta^2)

With white measurement noise the least-squares estimate is unbiased to first order; half-power
bandwidth on a power spectrum, by contrast, underestimates zeta = 0.026 by about a third for a
record of a few decay times (leakage of the finite window dominates). The tests check the bias
on synthetic records with known omega and zeta.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.optimize
import scipy.signal

from awp_console.errors import InputError


@dataclass(frozen=True)
class ModalFit:
    omega_rad_s: float
    zeta: float
    amplitude: float  # initial envelope amplitude, signal units
    residual_rms: float  # fit residual, signal units (about the noise level when the fit is good)


def spectrum_peak(t: np.ndarray, a: np.ndarray, f_min_hz: float = 0.2) -> float:
    """Angular frequency of the largest spectrum peak above ``f_min_hz``, rad/s."""
    dt = float(np.median(np.diff(t)))
    n = 1 << int(math.ceil(math.log2(len(a) * 8)))
    spec = np.abs(np.fft.rfft((a - a.mean()) * np.hanning(len(a)), n))
    f = np.fft.rfftfreq(n, dt)
    spec[f < f_min_hz] = 0.0
    k = int(np.argmax(spec))
    if 0 < k < len(spec) - 1:  # parabolic interpolation of the log peak
        y0, y1, y2 = np.log(spec[k - 1 : k + 2] + 1e-300)
        k = k + 0.5 * (y0 - y2) / (y0 - 2 * y1 + y2)
    return 2 * math.pi * k / (n * dt)


def envelope_decay(t: np.ndarray, a: np.ndarray, omega: float) -> float:
    """Decay rate sigma (1/s) from the Hilbert envelope of the band-passed signal."""
    fs = 1.0 / float(np.median(np.diff(t)))
    f0 = omega / (2 * math.pi)
    lo, hi = 0.6 * f0, min(1.5 * f0, 0.45 * fs)
    sos = scipy.signal.butter(2, [lo, hi], btype="band", fs=fs, output="sos")
    env = np.abs(scipy.signal.hilbert(scipy.signal.sosfiltfilt(sos, a - a.mean())))
    m = len(env)
    keep = slice(m // 10, m - m // 10)  # drop the filter/Hilbert edge effects
    e = env[keep]
    good = e > 0.2 * e.max()
    if good.sum() < 10:
        return 0.02 * omega
    slope = float(np.polyfit(t[keep][good], np.log(e[good]), 1)[0])
    return max(-slope, 1e-4 * omega)


def fit_damped(
    t_s: Sequence[float] | np.ndarray, a_in: Sequence[float] | np.ndarray, omega0: float | None = None
) -> ModalFit:
    """Least-squares damped-sinusoid fit of signal ``a_in`` at times ``t_s`` (starting anywhere: shifted to 0)."""
    t = np.asarray(t_s, dtype=float)
    a = np.asarray(a_in, dtype=float)
    if t.ndim != 1 or t.shape != a.shape or len(t) < 50:
        raise InputError(
            f"identify: need matching 1-D time and signal arrays of >= 50 samples, got {t.shape} and {a.shape}"
        )
    if not (np.all(np.isfinite(a)) and np.all(np.diff(t) > 0)):
        raise InputError("identify: signal must be finite and time strictly increasing")
    t = t - t[0]
    w0 = spectrum_peak(t, a) if omega0 is None else omega0
    s0 = envelope_decay(t, a, w0)
    z0 = min(max(s0 / w0, 1e-3), 0.5)

    def basis(w: float, z: float) -> np.ndarray:  # the columns filled in place: column_stack's values
        sig, wd = z * w, w * math.sqrt(1 - z * z)
        e = np.exp(-sig * t)
        X = np.empty((len(t), 3))
        wdt = wd * t
        np.multiply(e, np.cos(wdt), out=X[:, 0])
        np.multiply(e, np.sin(wdt), out=X[:, 1])
        X[:, 2] = 1.0
        return X

    def residual(p: np.ndarray) -> np.ndarray:  # variable projection: the linear amplitudes solved exactly per (w, z)
        X = basis(p[0], p[1])
        coef, *_ = np.linalg.lstsq(X, a, rcond=None)
        r: np.ndarray = X @ coef - a
        return r

    sol = scipy.optimize.least_squares(
        residual, [w0, z0], bounds=([0.5 * w0, 1e-4], [2.0 * w0, 0.9]), x_scale=[w0, z0], xtol=1e-12, ftol=1e-12
    )
    w, z = float(sol.x[0]), float(sol.x[1])
    X = basis(w, z)
    coef, *_ = np.linalg.lstsq(X, a, rcond=None)
    return ModalFit(w, z, float(math.hypot(coef[0], coef[1])), float(np.sqrt(np.mean(sol.fun**2))))


def dominant_component(signals: np.ndarray) -> np.ndarray:
    """Project a (n, k) multi-axis record on its principal direction (after removing means)."""
    x = signals - signals.mean(axis=0)
    _, _, vt = np.linalg.svd(x, full_matrices=False)
    out: np.ndarray = x @ vt[0]
    return out


def half_power_zeta(t: np.ndarray, a: np.ndarray) -> tuple[float, float]:
    """(omega, zeta) by the half-power bandwidth of the power spectrum: the biased reference."""
    dt = float(np.median(np.diff(t)))
    n = 1 << int(math.ceil(math.log2(len(a) * 16)))
    p = np.abs(np.fft.rfft(a - np.mean(a), n)) ** 2
    f = np.fft.rfftfreq(n, dt)
    p[f < 0.2] = 0
    k = int(np.argmax(p))
    half = p[k] / 2
    i = k
    while i > 0 and p[i] > half:
        i -= 1
    j = k
    while j < len(p) - 1 and p[j] > half:
        j += 1
    return 2 * math.pi * float(f[k]), float((f[j] - f[i]) / (2 * f[k]))
