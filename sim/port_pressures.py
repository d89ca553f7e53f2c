"""Port pressures and compensator factors at the refresh (every modal_refresh_s).

The static (gravity) loads set the compensators' margin; the dynamic part from the modal root
moment (about the static deflection) is reported (clipped at relief) but does not feed back into the flow: the flow-driven
actuator model has no rigid-body inertia to balance it. An actuator pushing on its end stop
sees relief pressure on that side and its compensator loses the margin there.
``refresh_ports(S, P)`` works on the vectors of :mod:`sim.plant_layout` (Python or compiled).
"""

from __future__ import annotations

from math import sqrt

from awp_console.sim.plant_layout import (
    AREA,
    COMP,
    COMP_FREE,
    F_STATIC_LIFT,
    LEVER,
    MARGIN,
    ML,
    MS,
    POS,
    PRESS,
    PRESS2,
    PS,
    QL,
    QS,
    QSL,
    STATIC,
    STOP_BAND,
    Y,
)


def refresh_ports(S, P) -> None:
    ps = P[PS]
    f = S[MS] * S[QS] / P[AREA]  # port pressures (p_a, p_b) holding force f
    if f >= 0.0:
        d0a, d0b = f / 1.0, 0.0
    else:
        d0a, d0b = 0.0, -f / 1.0
    f = S[F_STATIC_LIFT] - S[ML] * (S[QL] - S[QSL]) / S[LEVER]  # statics + the mode's dynamic part
    if f >= 0.0:
        d1a, d1b = f / P[AREA + 2], 0.0
    else:
        d1a, d1b = 0.0, -f / P[AREA + 3]
    for k in range(8):
        S[COMP + k] = S[COMP_FREE + k]
    b = STOP_BAND
    if (
        P[b] < S[POS] < P[b + 1]
        and P[b + 2] < S[POS + 1] < P[b + 3]
        and P[b + 4] < S[POS + 2] < P[b + 5]
        and P[b + 6] < S[POS + 3] < P[b + 7]
    ):  # no actuator at a stop (the common case)
        S[PRESS], S[PRESS + 1] = (ps if ps < d0a else d0a), (ps if ps < d0b else d0b)
        S[PRESS + 2], S[PRESS + 3] = (ps if ps < d1a else d1a), (ps if ps < d1b else d1b)
        S[PRESS + 4], S[PRESS + 5] = S[PRESS2], S[PRESS2 + 1]
        S[PRESS + 6], S[PRESS + 7] = 0.0, 0.0
        return
    m = P[MARGIN]
    for i in range(4):
        if i == 0:
            da, db = d0a, d0b
        elif i == 1:
            da, db = d1a, d1b
        else:
            da, db = S[STATIC + 2 * i], S[STATIC + 2 * i + 1]
        x, lo, hi, yi = S[POS + i], P[b + 2 * i], P[b + 2 * i + 1], S[Y + i]
        hit_hi = x >= hi and yi > 0.0
        hit_lo = x <= lo and yi < 0.0
        if hit_hi or hit_lo:
            pa, pb = S[STATIC + 2 * i], S[STATIC + 2 * i + 1]
            if hit_hi:
                pa = da = ps  # pushing on the stop: relief pressure
            if hit_lo:
                pb = db = ps
            for k in range(2):  # compensator_factor
                dp = ps - (pa if k == 0 else pb)
                S[COMP + 2 * i + k] = 1.0 if dp >= m else 0.0 if dp <= 0.0 else sqrt(dp / m)
        S[PRESS + 2 * i] = ps if ps < da else da  # min(d, ps)
        S[PRESS + 2 * i + 1] = ps if ps < db else db
