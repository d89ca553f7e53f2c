"""A seeded run of the twin: random valve demands and payload, every sensor reading recorded.

Used to pin the plant's output (tests/data/twin_seeded_120s.npz holds the run of the plant as it
was before its speed work) and by the reference-step test. Only the plant's public API is used.
"""

from __future__ import annotations

import random

import numpy as np

from awp_console.signals import ValveDemands

TICK_S = 0.01  # the controller's period: demands change and frames are read at 100 Hz


def demand_schedule(machine, seconds: float, seed: int) -> list[tuple[float, tuple[float, ...], float | None]]:
    """[(t_s, demands as fractions of max flow, payload_kg or None)]: piecewise-constant
    demands held 0.2 .. 2.5 s (some axes idle, some inside the deadband), payload changes."""
    rng = random.Random(seed)
    out = []
    t = 0.0
    rated = machine.rated_payload_kg
    while t < seconds:
        fr = []
        for _ in range(4):
            r = rng.random()
            fr.append(0.0 if r < 0.3 else rng.uniform(-0.015, 0.015) if r < 0.4 else rng.uniform(-1.0, 1.0))
        pay = rng.uniform(0.0, 1.2 * rated) if rng.random() < 0.1 else None
        out.append((round(t / TICK_S) * TICK_S, tuple(fr), pay))
        t += rng.uniform(0.2, 2.5)
    return out


def seeded_run(plant, machine, seconds: float, seed: int) -> dict[str, np.ndarray]:
    """Drive ``plant`` for ``seconds`` with :func:`demand_schedule` at 100 Hz; return every
    reading of every frame (encoders, lasers, valve status, load cell, accelerometer)."""
    v = machine.hardware.valves
    qmax = (v.slew.max_flow_m3s, v.lift.max_flow_m3s, v.tele.max_flow_m3s, v.yaw.max_flow_m3s)
    sched = demand_schedule(machine, seconds, seed)
    ticks = round(seconds / TICK_S)
    at = {round(t / TICK_S): (fr, pay) for t, fr, pay in sched}
    pos = np.empty((ticks, 4, 2))
    valves = np.empty((ticks, 4, 4))
    load = np.empty((ticks, 2))
    accel = []
    for k in range(ticks):
        if k in at:
            fr, pay = at[k]
            if pay is not None:
                plant.set_payload(pay)
            plant.set_demands(ValveDemands(*(f * q for f, q in zip(fr, qmax))))
        plant.step(TICK_S)
        f = plant.sensor_frame()
        for i, r in enumerate((f.theta1_rad, f.l_ab_m, f.tele_stroke_m, f.theta5_rad)):
            pos[k, i] = r.value, r.t_s
        for i, s in enumerate(f.valves):
            valves[k, i] = s.flow_m3s, s.p_a_Pa, s.p_b_Pa, s.t_s
        load[k] = (f.load_kg.value, f.load_kg.t_s) if f.load_kg is not None else (np.nan, np.nan)
        accel.extend(f.accel)
    return {
        "positions": pos,
        "valves": valves,
        "load": load,
        "accel": np.array([tuple(a) for a in accel]).reshape(-1, 4),
    }
