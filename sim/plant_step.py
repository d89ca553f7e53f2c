"""The hot step of the twin: ``advance(S, P, TL, TS, n, EA, Z, H)`` runs ``n`` plant steps.

Per step (``P[DT]``, 1 ms): each valve's spool lag (exact ZOH), its stroke (trapezoid of the
flow fraction, direction-dependent gain, a reversal split at the zero crossing, end stops), the
rigid theta2 from the lift-cylinder length (inverse of eq. 11), the joints' rigid angular
accelerations (second differences) and the two modal oscillators forced by them (exact ZOH).
Events, by step count: the modal refresh (:func:`refresh`), the accelerometer (second difference
of the true tip, then the channel as fitted: basket frame, the mount's yaw terms, gravity, its
seeded noise and quantisation; :data:`~sim.plant_layout.ACC_OUT` per sample into ``EA``, its
latency applied by :func:`queue_accel`) and the position/valve sampling (:func:`sample`: readings
with their channels' seeded noise (``Z``/``H``, :mod:`sim.noise_streams`) and quantisation,
pushed into the ring of sample records in ``S``; :func:`poll` applies the channels' latency, so
``S[VIS:]`` holds what the ECU sees). Returns (accelerometer samples, sample events) written.
Same arithmetic as :mod:`sim.sensors` / :mod:`sim.plant_sensors` (the reference plant's path).

The four axes are unrolled and the state lives in locals between events: this function is the
production step, run compiled (:mod:`sim.plant_jit`) or, without numba, as Python on lists. It
is held to the plain step of :mod:`sim.reference_step` by tests/test_sim_reference.py.
"""

from __future__ import annotations

from math import acos, cos, pi, sin

from awp_console.sim.boom_modes import refresh_modal
from awp_console.sim.hydraulics import stroke_increment
from awp_console.sim.plant_layout import (
    ACC_CAP,
    ACC_D,
    ACC_HIST,
    ACC_K,
    ACC_LAG,
    ACC_LAT,
    ACC_LSB,
    ACC_NOISE,
    ACC_OUT,
    ACC_RING,
    ACC_W,
    AT_STOP,
    C_ACCEL,
    C_LIFT,
    C_LOAD,
    C_SLEW,
    C_TELE,
    C_VALVE,
    C_YAW,
    COMP,
    DT,
    EVERY_ACCEL,
    EVERY_LOAD,
    EVERY_REFRESH,
    EVERY_SAMPLE,
    FRAME_ACC,
    FRAME_ACC_CAP,
    FRAME_DUE,
    FRAME_FIRST,
    FRAME_LOAD_SEQ,
    FRAME_T,
    GAINS,
    GAML,
    GAMS,
    GEOM,
    GRAVITY,
    H1A,
    H1B,
    H2A,
    H2B,
    JL,
    JS,
    L3_RET,
    L_O0O1,
    LAST_ACCEL,
    LATENCY,
    LEVER,
    MODAL_L3,
    MODAL_TH2,
    MOUNT,
    NOISE,
    P_LSB,
    P_NOISE,
    PAYLOAD,
    POS,
    PRESS,
    QL,
    QMAX,
    QS,
    QSL,
    RING,
    RING_CAP,
    RING_N,
    SAMPLE_REC,
    SPOOL,
    STOPS,
    TELE_RATIO,
    TH2,
    VIS,
    VIS_SEQ,
    VIS_VALVE,
    VL,
    VS,
    YAW_HIST,
    YV,
    ZOHL,
    ZOHS,
    N,
    U,
    Y,
)
from awp_console.sim.port_pressures import refresh_ports


def refresh(S, P, TL, TS) -> None:
    """The refresh: the modal part when (l3, theta2) moved, then the port pressures."""
    l3 = P[L3_RET] + P[TELE_RATIO] * S[POS + 2]
    th2 = S[TH2]
    if l3 != S[MODAL_L3] or th2 != S[MODAL_TH2]:  # NaN (stale) compares unequal
        refresh_modal(S, P, TL, TS, l3, th2)
    refresh_ports(S, P)


def _reading(v: float, P, Z, H, c: int) -> float:
    """Channel c's reading of the true value v: its next deviate times its noise, quantised
    (sim.sensors.Channel.sample's arithmetic)."""
    noise, lsb = P[NOISE + 2 * c], P[NOISE + 2 * c + 1]
    if noise > 0.0:
        v += 0.0 + Z[c][H[c]] * noise
        H[c] += 1
    return round(v / lsb) * lsb if lsb > 0.0 else v


def sample(S, P, Z, H, k: int) -> None:
    """One sample event at step k, pushed into the ring of sample records (the oldest dropped):
    readings of the lasers (the lift laser sees the oil compression), encoders (the slew one the
    slew plane's), load cell and valve status (delivered flow, port pressures with valve 0's
    noise stream); then the channels' queues are polled at its time."""
    seq = int(S[RING_N])
    o = RING + (seq % RING_CAP) * SAMPLE_REC
    S[o] = k * P[DT]
    S[o + 1] = _reading(S[POS + 1] + S[LEVER] * S[JL] * S[QL], P, Z, H, C_LIFT)
    S[o + 2] = _reading(S[POS + 2], P, Z, H, C_TELE)
    S[o + 3] = _reading(S[POS] + S[JS] * S[QS], P, Z, H, C_SLEW)
    S[o + 4] = _reading(S[POS + 3], P, Z, H, C_YAW)
    if k % int(P[EVERY_LOAD]) == 0:
        S[o + 5], S[o + 6] = 1.0, _reading(S[PAYLOAD], P, Z, H, C_LOAD)
    else:
        S[o + 5], S[o + 6] = 0.0, 0.0
    pn, q = P[P_NOISE], P[P_LSB]
    for i in range(4):
        yi = S[Y + i]  # the delivered flow
        if S[AT_STOP + i] != 0.0 and (yi > 0.0) == (S[POS + i] >= P[STOPS + 2 * i + 1]):
            f = 0.0
        else:
            f = yi * (S[COMP + 2 * i] if yi > 0.0 else S[COMP + 2 * i + 1]) * P[QMAX + i]
        S[o + 7 + i] = _reading(f, P, Z, H, C_VALVE + i)
        pa, pb = S[PRESS + 2 * i], S[PRESS + 2 * i + 1]
        if pn > 0.0:
            pa += 0.0 + Z[C_VALVE][H[C_VALVE]] * pn  # rng.gauss(0.0, pn)
            pb += 0.0 + Z[C_VALVE][H[C_VALVE] + 1] * pn
            H[C_VALVE] += 2
        S[o + 11 + 2 * i] = round(pa / q) * q if q else pa
        S[o + 12 + 2 * i] = round(pb / q) * q if q else pb
    S[RING_N] = seq + 1
    poll(S, P, k * P[DT])


def poll(S, P, now: float) -> None:
    """The channels' latency queues at ``now`` (sim.sensors.Channel.poll: of the entries due by
    now the latest wins): each latency group (VIS_GROUPS) shows the newest sample record due
    by now, the load cell the newest that read it."""
    lim = now + 1e-9
    count = int(S[RING_N])
    first = count - RING_CAP
    for g in range(6):
        seen = int(S[VIS_SEQ + g])
        lat = P[LATENCY + g]
        seq = seen
        i = seen + 1 if seen + 1 > first else first
        while i < count:
            o = RING + (i % RING_CAP) * SAMPLE_REC
            if g == 4 and S[o + 5] == 0.0:  # this record has no load reading
                i += 1
                continue
            if S[o] + lat > lim:
                break
            seq = i
            i += 1
        if seq == seen:
            continue
        S[VIS_SEQ + g] = seq
        o = RING + (seq % RING_CAP) * SAMPLE_REC
        if g == 5:
            S[VIS_VALVE] = S[o]
            for j in range(12):
                S[VIS_VALVE + 1 + j] = S[o + 7 + j]
        else:
            f = 3 if g == 0 else 1 if g == 1 else 2 if g == 2 else 4 if g == 3 else 6
            S[VIS + 2 * g], S[VIS + 2 * g + 1] = S[o + f], S[o]


def queue_accel(Q, EA, na: int, now: float, r: int) -> tuple[int, int]:
    """The accelerometer's ``na`` records in ``EA`` (t, ax, ay, az) into its latency queue ``Q``
    (:data:`~sim.plant_layout.ACC_W` ...), then the count due at ``now`` (a record is due at
    t + latency; sim.sensors.AccelChannel.poll's test). ``r`` records were handed out; returns
    (the first record to hand out, the first not due): r, or later if the ring dropped it."""
    w = int(Q[ACC_W])
    for i in range(max(0, na - ACC_CAP), na):  # the older ones would be dropped at once
        o, e = ACC_RING + ((w + i) % ACC_CAP) * ACC_OUT, i * ACC_OUT
        for j in range(ACC_OUT):
            Q[o + j] = Q[o + ACC_CAP * ACC_OUT + j] = EA[e + j]
    w += na
    r = max(r, w - ACC_CAP)
    d = max(int(Q[ACC_D]), r)
    lim, lat = now + 1e-9, Q[ACC_LAT]
    while d < w and Q[ACC_RING + (d % ACC_CAP) * ACC_OUT] + lat <= lim:
        d += 1
    Q[ACC_W], Q[ACC_D] = w, d
    return r, d


def stage_frame(S, Q, now: float, r: int, d: int) -> None:
    """What the plant's frame reads besides VIS, after it (:data:`~sim.plant_layout.FRAME_T` ...):
    the time ``now``, the load cell's VIS_SEQ entry, the accelerometer's records to hand out, [r, d)
    of its queue ``Q``, and the records themselves when they are at most FRAME_ACC_CAP."""
    S[FRAME_T], S[FRAME_LOAD_SEQ], S[FRAME_FIRST], S[FRAME_DUE] = now, S[VIS_SEQ + 4], r, d  # (4: poll's load cell)
    if d - r <= FRAME_ACC_CAP:
        o = ACC_RING + (r % ACC_CAP) * ACC_OUT
        for j in range((d - r) * ACC_OUT):
            S[FRAME_ACC + j] = Q[o + j]


def advance(S, P, TL, TS, n, EA, Z, H):
    if n <= 0:
        return 0, 0
    dt = P[DT]
    hdt = 0.5 * dt
    inv_dt2 = 1.0 / (dt * dt)
    a11, a12, a21, a22, b1, b2 = P[SPOOL], P[SPOOL + 1], P[SPOOL + 2], P[SPOOL + 3], P[SPOOL + 4], P[SPOOL + 5]
    u0, u1, u2, u3 = S[U], S[U + 1], S[U + 2], S[U + 3]
    y0, y1, y2, y3 = S[Y], S[Y + 1], S[Y + 2], S[Y + 3]
    w0, w1, w2, w3 = S[YV], S[YV + 1], S[YV + 2], S[YV + 3]
    x0, x1, x2, x3 = S[POS], S[POS + 1], S[POS + 2], S[POS + 3]
    s0, s1, s2, s3 = S[AT_STOP], S[AT_STOP + 1], S[AT_STOP + 2], S[AT_STOP + 3]
    lo0, hi0, lo1, hi1 = P[STOPS], P[STOPS + 1], P[STOPS + 2], P[STOPS + 3]
    lo2, hi2, lo3, hi3 = P[STOPS + 4], P[STOPS + 5], P[STOPS + 6], P[STOPS + 7]
    # theta2 from the lift-cylinder length (LiftGeometry.theta2, same arithmetic), recomputed
    # only when the cylinder moves
    ka, kb, koff = P[GEOM], P[GEOM + 1], P[GEOM + 2]
    kab2, k2ab, two_pi = ka * ka + kb * kb, 2.0 * ka * kb, 2.0 * pi
    c = (kab2 - x1 * x1) / k2ab
    c = 1.0 if c > 1.0 else -1.0 if c < -1.0 else c
    th2 = koff - (two_pi - acos(c))
    h2a, h2b, h1a, h1b = S[H2A], S[H2B], S[H1A], S[H1B]
    qL, vL, qS, vS = S[QL], S[VL], S[QS], S[VS]
    l3_ret, tele_ratio, L01 = P[L3_RET], P[TELE_RATIO], P[L_O0O1]
    acc_k, acc_lag = P[ACC_K], P[ACC_LAG]
    acc_noise, acc_lsb, grav = P[ACC_NOISE], P[ACC_LSB], P[GRAVITY]
    mount_x, mount_y, mount_on = P[MOUNT], P[MOUNT + 1], P[MOUNT + 2]
    R, A, Q = int(P[EVERY_REFRESH]), int(P[EVERY_ACCEL]), int(P[EVERY_SAMPLE])
    if len(EA) < (n // A + 1) * ACC_OUT:
        raise ValueError("advance: the accelerometer buffer is too short for n steps")
    na = ns = 0
    reload = True
    k = int(S[N])
    end = k + n
    gp0 = gn0 = gp1 = gn1 = gp2 = gn2 = gp3 = gn3 = 0.0
    qsL = gamL = ngamS = L11 = L12 = L21 = L22 = S11 = S12 = S21 = S22 = 0.0
    while k < end:
        if reload:  # what the modal refresh sets
            reload = False
            gp0, gn0 = P[GAINS] * S[COMP], P[GAINS + 1] * S[COMP + 1]
            gp1, gn1 = P[GAINS + 2] * S[COMP + 2], P[GAINS + 3] * S[COMP + 3]
            gp2, gn2 = P[GAINS + 4] * S[COMP + 4], P[GAINS + 5] * S[COMP + 5]
            gp3, gn3 = P[GAINS + 6] * S[COMP + 6], P[GAINS + 7] * S[COMP + 7]
            qsL, gamL, ngamS = S[QSL], S[GAML], -S[GAMS]
            L11, L12, L21, L22 = S[ZOHL], S[ZOHL + 1], S[ZOHL + 2], S[ZOHL + 3]
            S11, S12, S21, S22 = S[ZOHS], S[ZOHS + 1], S[ZOHS + 2], S[ZOHS + 3]
        nxt = min(end, k - k % R + R, k - k % A + A, k - k % Q + Q)
        for _ in range(nxt - k):
            # valves: spool ZOH; an idle valve at neutral (u = y = y' = 0) stays there
            if u0 != 0.0 or y0 != 0.0 or w0 != 0.0:
                yn = a11 * y0 + a12 * w0 + b1 * u0
                w0 = a21 * y0 + a22 * w0 + b2 * u0
                if u0 == 0.0 and -1e-12 < yn < 1e-12 and -1e-9 < w0 < 1e-9:
                    yn = w0 = 0.0  # spool back at neutral
                if y0 != 0.0 or yn != 0.0:
                    if y0 >= 0.0 and yn >= 0.0:
                        x = x0 + hdt * (y0 + yn) * gp0
                    elif y0 <= 0.0 and yn <= 0.0:
                        x = x0 + hdt * (y0 + yn) * gn0
                    else:
                        x = x0 + stroke_increment(y0, yn, dt, gp0, gn0)
                    if lo0 < x < hi0:  # in travel (the common case)
                        x0, s0 = x, 0.0
                    elif x >= hi0 and yn > 0.0:
                        x0, s0 = hi0, 1.0
                    elif x <= lo0 and yn < 0.0:
                        x0, s0 = lo0, 1.0
                    else:
                        x0, s0 = x, 0.0
                y0 = yn
            if u1 != 0.0 or y1 != 0.0 or w1 != 0.0:
                yn = a11 * y1 + a12 * w1 + b1 * u1
                w1 = a21 * y1 + a22 * w1 + b2 * u1
                if u1 == 0.0 and -1e-12 < yn < 1e-12 and -1e-9 < w1 < 1e-9:
                    yn = w1 = 0.0
                if y1 != 0.0 or yn != 0.0:
                    if y1 >= 0.0 and yn >= 0.0:
                        x = x1 + hdt * (y1 + yn) * gp1
                    elif y1 <= 0.0 and yn <= 0.0:
                        x = x1 + hdt * (y1 + yn) * gn1
                    else:
                        x = x1 + stroke_increment(y1, yn, dt, gp1, gn1)
                    if lo1 < x < hi1:
                        x1, s1 = x, 0.0
                    elif x >= hi1 and yn > 0.0:
                        x1, s1 = hi1, 1.0
                    elif x <= lo1 and yn < 0.0:
                        x1, s1 = lo1, 1.0
                    else:
                        x1, s1 = x, 0.0
                    c = (kab2 - x1 * x1) / k2ab
                    c = 1.0 if c > 1.0 else -1.0 if c < -1.0 else c
                    th2 = koff - (two_pi - acos(c))
                y1 = yn
            if u2 != 0.0 or y2 != 0.0 or w2 != 0.0:
                yn = a11 * y2 + a12 * w2 + b1 * u2
                w2 = a21 * y2 + a22 * w2 + b2 * u2
                if u2 == 0.0 and -1e-12 < yn < 1e-12 and -1e-9 < w2 < 1e-9:
                    yn = w2 = 0.0
                if y2 != 0.0 or yn != 0.0:
                    if y2 >= 0.0 and yn >= 0.0:
                        x = x2 + hdt * (y2 + yn) * gp2
                    elif y2 <= 0.0 and yn <= 0.0:
                        x = x2 + hdt * (y2 + yn) * gn2
                    else:
                        x = x2 + stroke_increment(y2, yn, dt, gp2, gn2)
                    if lo2 < x < hi2:
                        x2, s2 = x, 0.0
                    elif x >= hi2 and yn > 0.0:
                        x2, s2 = hi2, 1.0
                    elif x <= lo2 and yn < 0.0:
                        x2, s2 = lo2, 1.0
                    else:
                        x2, s2 = x, 0.0
                y2 = yn
            if u3 != 0.0 or y3 != 0.0 or w3 != 0.0:
                yn = a11 * y3 + a12 * w3 + b1 * u3
                w3 = a21 * y3 + a22 * w3 + b2 * u3
                if u3 == 0.0 and -1e-12 < yn < 1e-12 and -1e-9 < w3 < 1e-9:
                    yn = w3 = 0.0
                if y3 != 0.0 or yn != 0.0:
                    if y3 >= 0.0 and yn >= 0.0:
                        x = x3 + hdt * (y3 + yn) * gp3
                    elif y3 <= 0.0 and yn <= 0.0:
                        x = x3 + hdt * (y3 + yn) * gn3
                    else:
                        x = x3 + stroke_increment(y3, yn, dt, gp3, gn3)
                    if lo3 < x < hi3:
                        x3, s3 = x, 0.0
                    elif x >= hi3 and yn > 0.0:
                        x3, s3 = hi3, 1.0
                    elif x <= lo3 and yn < 0.0:
                        x3, s3 = lo3, 1.0
                    else:
                        x3, s3 = x, 0.0
                y3 = yn
            # rigid angular accelerations (second differences), then the two modes (exact ZOH)
            aL = (th2 - 2.0 * h2a + h2b) * inv_dt2
            h2b, h2a = h2a, th2
            aS = (x0 - 2.0 * h1a + h1b) * inv_dt2
            h1b, h1a = h1a, x0
            e = qsL - gamL * aL
            d = qL - e
            qL, vL = e + L11 * d + L12 * vL, L21 * d + L22 * vL
            e = ngamS * aS
            d = qS - e
            qS, vS = e + S11 * d + S12 * vS, S21 * d + S22 * vS
        k = nxt
        ev_r, ev_a, ev_p = k % R == 0, k % A == 0, k % Q == 0
        if ev_r or ev_a or ev_p or k == end:
            S[Y], S[Y + 1], S[Y + 2], S[Y + 3] = y0, y1, y2, y3
            S[YV], S[YV + 1], S[YV + 2], S[YV + 3] = w0, w1, w2, w3
            S[POS], S[POS + 1], S[POS + 2], S[POS + 3] = x0, x1, x2, x3
            S[AT_STOP], S[AT_STOP + 1], S[AT_STOP + 2], S[AT_STOP + 3] = s0, s1, s2, s3
            S[TH2], S[H2A], S[H2B], S[H1A], S[H1B] = th2, h2a, h2b, h1a, h1b
            S[QL], S[VL], S[QS], S[VS] = qL, vL, qS, vS
            S[N] = k
            if ev_r:
                refresh(S, P, TL, TS)
                reload = True
            if ev_a:  # the accelerometer: second difference of the true tip
                l3 = l3_ret + tele_ratio * x2
                sn2, cs2 = sin(th2), cos(th2)
                r = L01 - l3 * sn2 - cs2 * qL
                tz = l3 * cs2 - sn2 * qL
                sn1, cs1 = sin(x0), cos(x0)
                tx, ty = r * cs1 - sn1 * qS, r * sn1 + cs1 * qS
                h = ACC_HIST
                ax = (tx - 2 * S[h + 3] + S[h]) * acc_k
                ay = (ty - 2 * S[h + 4] + S[h + 1]) * acc_k
                az = (tz - 2 * S[h + 5] + S[h + 2]) * acc_k
                S[h], S[h + 1], S[h + 2] = S[h + 3], S[h + 4], S[h + 5]
                S[h + 3], S[h + 4], S[h + 5] = tx, ty, tz
                bx = S[LAST_ACCEL] = cs1 * ax + sn1 * ay
                by = S[LAST_ACCEL + 1] = -sn1 * ax + cs1 * ay
                bz = S[LAST_ACCEL + 2] = az
                # the accelerometer as fitted (sim.sensors.AccelChannel.sample's arithmetic):
                # into the basket frame, the mount's share of the yaw motion, gravity, noise
                if x3 != 0.0:
                    c5, s5 = cos(x3), sin(x3)
                    bx, by = c5 * bx + s5 * by, -s5 * bx + c5 * by
                if mount_on != 0.0:
                    yaw2, yaw1 = S[YAW_HIST], S[YAW_HIST + 1]
                    yaw0 = x0 + x3
                    S[YAW_HIST], S[YAW_HIST + 1] = yaw1, yaw0
                    alpha = (yaw0 - 2.0 * yaw1 + yaw2) / (acc_lag * acc_lag)
                    rate = (yaw0 - yaw2) / (2.0 * acc_lag)
                    bx += -alpha * mount_y - rate * rate * mount_x
                    by += alpha * mount_x - rate * rate * mount_y
                bz += grav
                if acc_noise > 0.0:
                    hc = H[C_ACCEL]
                    bx += 0.0 + Z[C_ACCEL][hc] * acc_noise
                    by += 0.0 + Z[C_ACCEL][hc + 1] * acc_noise
                    bz += 0.0 + Z[C_ACCEL][hc + 2] * acc_noise
                    H[C_ACCEL] = hc + 3
                if acc_lsb > 0.0:
                    bx, by, bz = (
                        round(bx / acc_lsb) * acc_lsb,
                        round(by / acc_lsb) * acc_lsb,
                        round(bz / acc_lsb) * acc_lsb,
                    )
                o = na * ACC_OUT
                EA[o] = k * dt - acc_lag  # the second difference is centred one period back
                EA[o + 1], EA[o + 2], EA[o + 3] = bx, by, bz
                na += 1
            if ev_p:  # the lasers, encoders, load cell and valve status
                sample(S, P, Z, H, k)
                ns += 1
    poll(S, P, end * dt)
    return na, ns
