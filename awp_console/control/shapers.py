"""The shapers as tiny pure functions in one table (Klipper ``shaper_defs`` style).

Each takes the mode's natural frequency ``omega_rad_s`` and damping ratio ``zeta`` and returns
``(amplitudes, times_s)`` with the amplitudes summing to 1 and the first impulse at t = 0.
:data:`SHAPERS` has exactly the kinds of :data:`SHAPER_KINDS` (what the console lists and the
controller accepts; data in ``config/shaper_kinds.py`` so the config layer checks an exercise's
shaper without importing control), in its order: checked at import.

Seed typo fixed here (eqs. 15-16): the paper writes K = exp(+zeta*pi/sqrt(1-zeta^2)), which with
A1 = 1/(1+K), A2 = K/(1+K) gives A1 < A2 and leaves residual vibration (7.8 % of the unshaped
at the paper's zeta = 0.026; the corrected ZV leaves 1e-16). Zero residual needs
A2/A1 = exp(-zeta*pi/sqrt(1-zeta^2)): the second impulse must be smaller, as the first impulse's
response has decayed for half a damped period when it arrives. So K carries a minus sign.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from awp_console.config.shaper_kinds import SHAPER_KINDS  # the one kind list, owned by config (data)
from awp_console.errors import InputError

Impulses = tuple[tuple[float, ...], tuple[float, ...]]  # (amplitudes, times_s)

_NAN = float("nan")
EI_MAX_ZETA = 0.4  # the range of the damped-EI fit below (Klipper's max_damping_ratio too)


def check_mode(omega_rad_s: float, zeta: float, max_zeta: float = 0.99) -> None:
    """One clear error unless omega is finite and > 0 and zeta in [0, max_zeta]."""
    if not (math.isfinite(omega_rad_s) and omega_rad_s > 0.0):
        raise InputError(f"omega {omega_rad_s!r} rad/s must be a finite number > 0")
    if not (0.0 <= zeta <= max_zeta):
        why = "an underdamped mode" if max_zeta >= 0.99 else "the range of the shaper's fit"
        raise InputError(f"zeta {zeta!r} must be in [0, {max_zeta}] ({why})")


def zv_raw(omega_rad_s: float, zeta: float) -> tuple[float, float]:
    """(A1, dT2) of the ZV shaper, unchecked (the per-tick path of the time-varying ZV)."""
    s = math.sqrt(1.0 - zeta * zeta)
    k = math.exp(-zeta * math.pi / s)  # eqs. 15-16 with the sign typo fixed (see module doc)
    return 1.0 / (1.0 + k), math.pi / (omega_rad_s * s)  # A1 (eq. 15), dT2 (eq. 18)


def none(omega_rad_s: float = _NAN, zeta: float = _NAN) -> Impulses:
    """No shaping: one unit impulse at t = 0 (the arguments are ignored)."""
    return (1.0,), (0.0,)


def zv(omega_rad_s: float, zeta: float) -> Impulses:
    """Zero Vibration shaper (eqs. 15-18, K sign fixed): two impulses half a damped period apart."""
    check_mode(omega_rad_s, zeta)
    a1, dt2 = zv_raw(omega_rad_s, zeta)
    return (a1, 1.0 - a1), (0.0, dt2)


def zvd(omega_rad_s: float, zeta: float) -> Impulses:
    """Zero Vibration and Derivative shaper [1]: V and dV/domega vanish at the design point."""
    check_mode(omega_rad_s, zeta)
    s = math.sqrt(1.0 - zeta * zeta)
    k = math.exp(-zeta * math.pi / s)
    n = (1.0 + k) ** 2
    half = math.pi / (omega_rad_s * s)
    a1, a2 = 1.0 / n, 2.0 * k / n
    return (a1, a2, 1.0 - a1 - a2), (0.0, half, 2.0 * half)


def ei(omega_rad_s: float, zeta: float, vtol: float = 0.05) -> Impulses:
    """Extra-Insensitive shaper: V = vtol at the design point (a hump), V = 0 at two frequencies
    either side of it (about +-14 % for vtol = 0.05), so V <= vtol over a wide band.

    Undamped: A = ((1+vtol)/4, (1-vtol)/2, (1+vtol)/4), t = (0, T/2, T). With damping,
    Singhose's polynomial fits in zeta and vtol (as Klipper uses them) give the amplitudes and the
    middle time. Measured for vtol = 0.05, zeta <= 0.2: V at the design point within 2.5 % of vtol,
    the two side zeros below 5e-4 (at about 0.86 and 1.14 omega). For vtol far from 0.05 the fit
    drifts (vtol = 0.01: V at design 0.0089-0.0116).
    """
    check_mode(omega_rad_s, zeta, EI_MAX_ZETA)
    if not (0.0 < vtol <= 0.2):
        raise InputError(f"vtol {vtol!r} must be in (0, 0.2] (a fraction of the unshaped vibration)")
    v, z = vtol, zeta
    period = 2.0 * math.pi / (omega_rad_s * math.sqrt(1.0 - z * z))
    a1 = (0.24968 + 0.24961 * v) + ((0.80008 + 1.23328 * v) + (0.49599 + 3.17316 * v) * z) * z
    a3 = (0.25149 + 0.21474 * v) + ((-0.83249 + 1.41498 * v) + (0.85181 - 4.90094 * v) * z) * z
    t2 = (
        0.4999 + ((0.46159 + 8.57843 * v) * v + ((4.26169 - 108.644 * v) * v + (1.75601 + 336.989 * v) * v * z) * z) * z
    )
    return (a1, 1.0 - a1 - a3, a3), (0.0, t2 * period, period)


@dataclass(frozen=True)
class ShaperDef:
    """One entry of :data:`SHAPERS`: what the console lists and the CLI accepts."""

    name: str
    function: Callable[..., Impulses]
    n_impulses: int
    description: str
    max_zeta: float = 0.99
    scheduled: bool = False  # parameters follow l3, elevation and payload every tick (eq. 14)


# in the order the console lists them
SHAPERS: dict[str, ShaperDef] = {
    "none": ShaperDef("none", none, 1, "no shaping"),
    "zv": ShaperDef("zv", zv, 2, "ZV, fixed omega and zeta (the paper's conventional shaper)"),
    "tvzv": ShaperDef(
        "tvzv",
        zv,
        2,
        "time-varying ZV: omega and zeta from l3, the elevation and the payload (eqs. 14-19)",
        scheduled=True,
    ),
    "zvd": ShaperDef("zvd", zvd, 3, "ZVD, fixed; robust, twice the ZV delay"),
    "ei": ShaperDef("ei", ei, 3, "extra-insensitive, fixed; V <= 5 % over the widest band", max_zeta=EI_MAX_ZETA),
}

if tuple(SHAPERS) != SHAPER_KINDS:  # the one kind list: console, controller, AxisShaper, exercises
    raise ImportError(f"shaper table {tuple(SHAPERS)} != config.shaper_kinds.SHAPER_KINDS {SHAPER_KINDS}")
KINDS = SHAPER_KINDS

__all__ = [
    "EI_MAX_ZETA",
    "Impulses",
    "KINDS",
    "SHAPERS",
    "SHAPER_KINDS",
    "ShaperDef",
    "check_mode",
    "ei",
    "none",
    "zv",
    "zv_raw",
    "zvd",
]
