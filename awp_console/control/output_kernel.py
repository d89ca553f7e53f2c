"""The output stage of one controller tick, compiled: the unshaped flow demand U rate-limited to
full flow per stop ramp (bumpless mode switches, ramped stops), then the slew and lift flows
through their shapers (eqs. 14-19, :func:`awp_console.control.shaper_kernel.step`).

The compiled twin of the Python path of :meth:`Controller.step` (the ramp) and
:meth:`AxisShaper.step`: the same operations in the same order (tests/test_motion_kernel.py
compares every status field). The controller uses it when no e-stop is latched and neither shaper
has a kind switch pending; a command that is not finite returns its code before that shaper is
touched, so the Python path raises its error.

``R``: the ramp's step per axis; ``U``: the ramp state; ``O``: U, the two shaped flows, then
(omega, zeta, delay) of the slew and of the lift shaper.
"""

from __future__ import annotations

from collections.abc import MutableSequence, Sequence

from awp_console.control import shaper_kernel as sk
from awp_console.control.shaper_kernel import step as shaper_step

OK = 0
SLEW_NOT_FINITE = 1  # the slew command is NaN or infinite: the shaper's own check raises
SLEW_NO_L3 = 2  # tvzv without a measured l3 (after the slew shaper took the sample)
LIFT_NOT_FINITE = 3
LIFT_NO_L3 = 4
OUT_SIZE = 12


def output_stage(
    R: Sequence[float],
    U: MutableSequence[float],
    O: MutableSequence[float],
    S1: MutableSequence[float],
    b1: MutableSequence[float],
    G1: Sequence[float],
    S2: MutableSequence[float],
    b2: MutableSequence[float],
    G2: Sequence[float],
    t0: float,
    t1: float,
    t2: float,
    t3: float,
    l3: float,
    payload_kg: float,
    theta2: float,
) -> int:
    """Ramp U toward the target (t0..t3), shape U's slew (S1) and lift (S2) flows; into O."""
    r = R[0]
    du = t0 - U[0]
    U[0] += r if du > r else -r if du < -r else du
    r = R[1]
    du = t1 - U[1]
    U[1] += r if du > r else -r if du < -r else du
    r = R[2]
    du = t2 - U[2]
    U[2] += r if du > r else -r if du < -r else du
    r = R[3]
    du = t3 - U[3]
    U[3] += r if du > r else -r if du < -r else du
    u = U[0]
    if u - u != 0.0:
        return SLEW_NOT_FINITE
    y0 = shaper_step(S1, b1, G1, u, l3, payload_kg, theta2)
    if y0 != y0:
        return SLEW_NO_L3
    u = U[1]
    if u - u != 0.0:
        return LIFT_NOT_FINITE
    y1 = shaper_step(S2, b2, G2, u, l3, payload_kg, theta2)
    if y1 != y1:
        return LIFT_NO_L3
    O[0], O[1], O[2], O[3] = U[0], U[1], U[2], U[3]
    O[4], O[5] = y0, y1
    O[6], O[7], O[8] = S1[sk.OMEGA], S1[sk.ZETA], S1[sk.D]
    O[9], O[10], O[11] = S2[sk.OMEGA], S2[sk.ZETA], S2[sk.D]
    return OK


__all__ = ["OK", "OUT_SIZE", "output_stage"]
