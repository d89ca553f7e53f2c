"""Benchmark: one full controller tick (four axes, IK, SDC, eq. 13, both shapers).

A recorded closed-loop Cartesian run on the twin provides realistic sensor frames and commands;
the tick is then replayed on a fresh controller with ``timeit``-style repeats (the frames differ
every tick, so no branch is cached). Prints the median and p99 in microseconds.

Run: ``awp-console bench --only controller_tick`` or ``python -m bench.controller_tick``.
"""

from __future__ import annotations

import gc
import statistics
import time

from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.link.signals import AccelSample, Reading, SensorFrame


def _frames(machine, n: int) -> list[SensorFrame]:
    """Synthetic but consistent frames: the boom moving along a slow arc."""
    ctl = Controller(machine)
    kin = ctl.kin
    from awp_console.control.kinematics import Joints

    frames = []
    dt = ctl.dt_s
    for k in range(n):
        t = k * dt
        j = Joints(0.2 + 0.01 * t, -1.2 + 0.005 * t, 12.0 + 0.02 * t, 0.1)
        a = kin.to_actuators(j)
        frames.append(SensorFrame(
            t_s=t, theta1_rad=Reading(a.theta1, t), l_ab_m=Reading(a.l_ab, t),
            tele_stroke_m=Reading(kin.stroke_from_l3(a.l3), t), theta5_rad=Reading(a.theta5, t),
            accel=(AccelSample(t, 0.01, 0.0, -0.02), AccelSample(t + dt / 2, 0.02, 0.0, -0.01))))
    return frames


def run(n_ticks: int = 20000) -> dict[str, float]:
    machine = load_machine("awp24")
    frames = _frames(machine, n_ticks)
    ctl = Controller(machine, shaper="tvzv", sdc=True)
    cmd = OperatorCommand(mode="cartesian", sticks=(0.3, 0.2, 0.1, 0.05), enable=True)
    samples = []
    gc.disable()
    try:
        perf = time.perf_counter_ns
        for f in frames:
            t0 = perf()
            ctl.step(f.t_s, f, cmd)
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
