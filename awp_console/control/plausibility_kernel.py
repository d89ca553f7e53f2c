"""The sensor plausibility checks' quiet tick as a plain function on one flat array, compiled
(:mod:`awp_console.control.motion_jit`): the common tick, in which no check has anything to say.

:class:`~awp_console.control.plausibility.PlausibilityMonitor` holds its state and constants in
one array ``ST`` (the slots below) and calls :func:`quiet_tick` first every tick. It returns
``QUIET`` with the tick's state updates made, the same float operations in the same order as
the monitor's Python check (tests/test_plausibility_kernel.py), or ``LOUD`` having changed
nothing: a step beyond one tick's allowance, a valve reporting a code or a flow outside its
tolerance (or an axis with a mismatch or fail-safe under way), motion that does not match the
flow, a clock that went back, the first tick, a frame without four valve statuses, monitor mode.
Then the monitor's Python check runs the tick (the reference).
"""

from __future__ import annotations

from collections.abc import MutableSequence

QUIET = 0
LOUD = 1

# -- state ------------------------------------------------------------------------------------
T_PREV = 0  # the last tick's time, s (-inf: none)
INIT = 1  # 1: LAST_* hold a sample of each reading
LAST_V = 2  # the latest sample of each reading: value (4), its time (4)
LAST_T = 6
TRAVEL = 10  # integral of the flow-derived rate, per axis (4)
REF_V = 14  # (reading, travel) at the start of each axis's motion window (4 + 4)
REF_TR = 18
LEFT = 22  # updates of the axis left in its window (4)
Q_EXP = 26  # the valve model's expected flow, m^3/s (4)
SINCE = 30  # when the axis's flow mismatch began, s (nan: none) (4)
FAIL_SAFE = 34  # 1: the axis's valve reports fail-safe (4)
# -- constants (PlausibilityMonitor.__init__) -------------------------------------------------
ALLOW = 38  # one tick's allowed step per reading: (+, -) (8)
RATE_POS4 = 46  # travel per m^3/s over the 4 ticks between two updates of an axis: +, - (4 + 4)
RATE_NEG4 = 50
TOL = 54  # the motion check's tolerance per axis (4)
FLOW_TOL = 58  # the valve check's tolerance per axis, m^3/s (4)
LAG_ALPHA4 = 62  # the valve's lag over 4 ticks
N_WINDOW = 63  # updates of one axis in a motion window
VALVE_STALE = 64  # a valve status older than this is not used, s
SENT = 65  # the demands of the last ticks, a ring of 4 per tick
STATE_SLOTS = ALLOW  # the slots before the constants: what reset() sets back (with the ring)


def quiet_tick(
    ST: MutableSequence[float],
    t_s: float,
    v0: float,
    t0: float,
    v1: float,
    t1: float,
    v2: float,
    t2: float,
    v3: float,
    t3: float,
    i: int,
    k: int,
    q_status: float,
    code: float,
    t_status: float,
    s0: float,
    s1: float,
    s2: float,
    s3: float,
) -> int:
    """The tick at ``t_s`` of readings (v0, t0) .. (v3, t3), axis ``i``'s valve status (flow,
    code, time) and the demands sent last tick (s0..s3), ``k`` the demand ring's slot: QUIET with
    the state updated, or LOUD with nothing changed."""
    if not t_s >= ST[T_PREV] or ST[INIT] == 0.0:
        return LOUD
    # 1. jumps: each reading within one tick's allowance of the previous sample
    d = v0 - ST[LAST_V]
    if d > ST[ALLOW] or d < ST[ALLOW + 1]:
        return LOUD
    d = v1 - ST[LAST_V + 1]
    if d > ST[ALLOW + 2] or d < ST[ALLOW + 3]:
        return LOUD
    d = v2 - ST[LAST_V + 2]
    if d > ST[ALLOW + 4] or d < ST[ALLOW + 5]:
        return LOUD
    d = v3 - ST[LAST_V + 3]
    if d > ST[ALLOW + 6] or d < ST[ALLOW + 7]:
        return LOUD
    # 2., 3.: axis i, the valve model (the demand, delayed, through the valve's lag)
    value = v0 if i == 0 else v1 if i == 1 else v2 if i == 2 else v3
    sent_i = s0 if i == 0 else s1 if i == 1 else s2 if i == 2 else s3
    slot = SENT + 4 * k
    e = ST[Q_EXP + i]
    e += (ST[slot + i] - e) * ST[LAG_ALPHA4]
    fresh = t_status >= t_s - ST[VALVE_STALE]
    q = sent_i
    if fresh:
        tol = ST[FLOW_TOL + i]
        since = ST[SINCE + i]
        if code != 0.0 or since == since or ST[FAIL_SAFE + i] != 0.0 or not -tol <= q_status - e <= tol:
            return LOUD
        q = q_status
    # motion vs flow within the axis's window
    tr = ST[TRAVEL + i] + q * (ST[RATE_POS4 + i] if q >= 0.0 else ST[RATE_NEG4 + i])
    left = ST[LEFT + i]
    if left > 0.0:
        tol = ST[TOL + i]
        err = (value - ST[REF_V + i]) - (tr - ST[REF_TR + i])
        if err > tol or err < -tol:
            return LOUD
    # quiet: the updates
    ST[T_PREV] = t_s
    ST[LAST_V], ST[LAST_V + 1], ST[LAST_V + 2], ST[LAST_V + 3] = v0, v1, v2, v3
    ST[LAST_T], ST[LAST_T + 1], ST[LAST_T + 2], ST[LAST_T + 3] = t0, t1, t2, t3
    ST[Q_EXP + i] = e
    ST[slot], ST[slot + 1], ST[slot + 2], ST[slot + 3] = s0, s1, s2, s3
    ST[TRAVEL + i] = tr
    if left <= 0.0:  # a new window begins
        ST[REF_V + i], ST[REF_TR + i] = value, tr
        left = ST[N_WINDOW]
    ST[LEFT + i] = left - 1.0
    return QUIET


__all__ = ["LOUD", "QUIET", "quiet_tick"]
