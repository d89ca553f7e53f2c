"""Benchmark: one full controller tick (four axes, IK, SDC, eq. 13, both shapers).

Closed-loop Cartesian mode with all four sticks deflected (IK, rate limiting, SDC with the load
cell, eq. 13 on four axes, both time-varying shapers re-designing as l3 and the load change);
every tick gets a new, consistent sensor frame, made just before it as the link would. Prints
the median and p99 of the tick in microseconds.

Run: ``awp-console bench --only controller_tick`` or ``python -m bench.controller_tick``.
"""

from __future__ import annotations

import gc
import math
import statistics
import time

from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.link.signals import AccelSample, Reading, SensorFrame


def _frame(kin, t: float, dt: float) -> SensorFrame:
    """A consistent frame at time t: the boom moving along a slow arc."""
    from awp_console.control.kinematics import Joints

    j = Joints(0.2 + 0.01 * t, -1.2 + 0.005 * t, 12.0 + 0.02 * t, 0.1)
    a = kin.to_actuators(j)
    return SensorFrame(
        t_s=t, theta1_rad=Reading(a.theta1, t), l_ab_m=Reading(a.l_ab, t),
        tele_stroke_m=Reading(kin.stroke_from_l3(a.l3), t), theta5_rad=Reading(a.theta5, t),
        accel=(AccelSample(t, 0.01, 0.0, -0.02), AccelSample(t + dt / 2, 0.02, 0.0, -0.01)),
        load_kg=Reading(227.0 + 0.5 * math.sin(t), t))


def run(n_ticks: int = 20000) -> dict[str, float]:
    machine = load_machine("awp24")
    ctl = Controller(machine, shaper="tvzv", sdc=True)
    kin, dt = ctl.kin, ctl.dt_s
    cmd = OperatorCommand(mode="cartesian", sticks=(0.3, 0.2, 0.1, 0.05), enable=True)
    samples = []
    gc.disable()
    try:
        perf = time.perf_counter_ns
        for k in range(n_ticks):
            # the frame is made just before the tick, as the link hands over a fresh one (a
            # pre-built list of 20000 frames measured cache misses of the harness, ~16 us)
            t = k * dt
            f = _frame(kin, t, dt)
            t0 = perf()
            ctl.step(t, f, cmd)
            samples.append(perf() - t0)
    finally:
        gc.enable()
    samples = samples[200:]  # warm-up
    samples.sort()
    return {
        "controller_tick_us_median": statistics.median(samples) / 1000.0,
        "controller_tick_us_p99": samples[int(0.99 * len(samples))] / 1000.0,
    }


if __name__ == "__main__":
    for k, v in run().items():
        print(f"{k:32s} {v:8.2f}")
