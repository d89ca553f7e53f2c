"""The boom's two modes at the current pose: modal-table lookup, exact oscillator transitions,
the lift cylinder's lever arm and the static (gravity) port pressures. The lift cylinder's
static force is the statics of the whole boom: the weight moment about the pivot of the
telescoped sections (each at its centre), the basket and the payload at the tip, over the
cylinder's lever arm d l_AB / d theta2 (the first mode's root moment times the static tip
deflection, used before, missed 3-19 % of it: one mode does not carry the root moment of the
distributed self-weight).

``refresh_modal(S, P, TL, TS, l3, th2)`` writes the modal part of the state vector (layout:
:mod:`sim.plant_layout`); ``TL``/``TS`` are the lift/slew tables of the current payload slice
(:class:`sim.modal_table.PayloadSlice`), indexed ``[i][j][field]``. Plain arithmetic on
indexable floats, so it runs as Python (lists) or compiled (arrays) alike.
"""

from __future__ import annotations

from math import cos, exp, sin, sqrt

from awp_console.sim.plant_layout import (
    AREA,
    BASKET_KG,
    BOOM_M0,
    BOOM_M1,
    COMP_FREE,
    DT,
    F_STATIC_LIFT,
    GAML,
    GAMS,
    GEOM,
    GRAVITY,
    GRID,
    JL,
    JS,
    LEVER,
    MARGIN,
    ML,
    MODAL_L3,
    MODAL_TH2,
    MODE,
    MS,
    PAYLOAD,
    PRESS2,
    PS,
    QSL,
    STATIC,
    TELE_MASS_MOMENT,
    TELE_TIP_STAGE,
    ZOHL,
    ZOHS,
)


def refresh_modal(S, P, TL, TS, l3: float, th2: float) -> None:
    """The part of the refresh that depends only on (l3, theta2) and the payload: the
    bilinear modal-table lookup (PayloadSlice.lookup), the oscillators' exact ZOH transitions,
    the lever arm (LiftGeometry.dl_ab_dtheta2) and the static loads."""
    g = GRID
    n_l3, n_th = int(P[g + 2]), int(P[g + 5])
    u = (l3 - P[g]) / P[g + 1]
    i = int(u)
    i = 0 if i < 0 else n_l3 - 2 if i > n_l3 - 2 else i
    fu = u - i
    fu = 0.0 if fu < 0.0 else 1.0 if fu > 1.0 else fu
    w = (th2 - P[g + 3]) / P[g + 4]
    j = int(w)
    j = 0 if j < 0 else n_th - 2 if j > n_th - 2 else j
    fw = w - j
    fw = 0.0 if fw < 0.0 else 1.0 if fw > 1.0 else fw
    w00, w01, w10, w11 = (1 - fu) * (1 - fw), (1 - fu) * fw, fu * (1 - fw), fu * fw
    a, b, c, d = TL[i][j], TL[i][j + 1], TL[i + 1][j], TL[i + 1][j + 1]
    wL = w00 * a[0] + w01 * b[0] + w10 * c[0] + w11 * d[0]
    zL = w00 * a[1] + w01 * b[1] + w10 * c[1] + w11 * d[1]
    gL = w00 * a[2] + w01 * b[2] + w10 * c[2] + w11 * d[2]
    qsg = w00 * a[3] + w01 * b[3] + w10 * c[3] + w11 * d[3]
    jL = w00 * a[4] + w01 * b[4] + w10 * c[4] + w11 * d[4]
    mL = w00 * a[5] + w01 * b[5] + w10 * c[5] + w11 * d[5]
    a, b, c, d = TS[i][j], TS[i][j + 1], TS[i + 1][j], TS[i + 1][j + 1]
    wS = w00 * a[0] + w01 * b[0] + w10 * c[0] + w11 * d[0]
    zS = w00 * a[1] + w01 * b[1] + w10 * c[1] + w11 * d[1]
    gS = w00 * a[2] + w01 * b[2] + w10 * c[2] + w11 * d[2]
    jS = w00 * a[4] + w01 * b[4] + w10 * c[4] + w11 * d[4]
    mS = w00 * a[5] + w01 * b[5] + w10 * c[5] + w11 * d[5]
    S[MODE], S[MODE + 1], S[MODE + 2], S[MODE + 3] = wL, zL, wS, zS
    S[GAML], S[GAMS] = gL / (wL * wL), gS / (wS * wS)
    qsL = qsg * P[GRAVITY] * sin(th2)  # g . n_lift = g sin(theta2) (eq. 9's sin theta2)
    S[QSL] = qsL
    S[JL], S[JS], S[ML], S[MS] = jL, jS, mL, mS
    ka, kb, ang = P[GEOM], P[GEOM + 1], P[GEOM + 2] - th2
    lever = -ka * kb * sin(ang) / sqrt(ka * ka + kb * kb - 2.0 * ka * kb * cos(ang))
    S[LEVER] = lever
    dt = P[DT]
    for plane in range(2):  # exact transition of x'' + 2 z w x' + w^2 x = 0 over dt
        w_, z_ = (wL, zL) if plane == 0 else (wS, zS)
        s = z_ * w_
        wd = w_ * sqrt(1.0 - z_ * z_)
        e = exp(-s * dt)
        cc, sn = cos(wd * dt), sin(wd * dt)
        o = ZOHL if plane == 0 else ZOHS
        S[o], S[o + 1] = e * (cc + s / wd * sn), e * sn / wd
        S[o + 2], S[o + 3] = -e * w_ * w_ / wd * sn, e * (cc - s / wd * sn)
    ft = P[GRAVITY] * cos(th2) * (P[TELE_MASS_MOMENT] + P[TELE_TIP_STAGE] * (P[BASKET_KG] + S[PAYLOAD]))
    mom = P[BOOM_M0] + P[BOOM_M1] * l3 + (P[BASKET_KG] + S[PAYLOAD]) * l3
    f = P[GRAVITY] * -sin(th2) * mom / lever  # horizontal reach of the boom: -l3 sin(theta2)
    S[F_STATIC_LIFT] = f
    if f >= 0.0:  # (p_a, p_b) holding force f
        s1a, s1b = f / P[AREA + 2], 0.0
    else:
        s1a, s1b = 0.0, -f / P[AREA + 3]
    if ft >= 0.0:
        s2a, s2b = ft / P[AREA + 4], 0.0
    else:
        s2a, s2b = 0.0, -ft / P[AREA + 5]
    for k in range(8):
        S[STATIC + k] = 0.0
    S[STATIC + 2], S[STATIC + 3], S[STATIC + 4], S[STATIC + 5] = s1a, s1b, s2a, s2b
    ps, m = P[PS], P[MARGIN]
    S[PRESS2] = ps if ps < s2a else s2a  # min(p, ps)
    S[PRESS2 + 1] = ps if ps < s2b else s2b
    for k in range(5):  # compensator_factor of the free valves, lift a/b, tele a/b
        dp = ps - (0.0, s1a, s1b, s2a, s2b)[k]
        cf = 1.0 if dp >= m else 0.0 if dp <= 0.0 else sqrt(dp / m)
        if k == 0:
            S[COMP_FREE], S[COMP_FREE + 1], S[COMP_FREE + 6], S[COMP_FREE + 7] = cf, cf, cf, cf
        else:
            S[COMP_FREE + 1 + k] = cf
    S[MODAL_L3], S[MODAL_TH2] = l3, th2
