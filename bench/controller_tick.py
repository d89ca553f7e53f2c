"""Benchmark: one full controller tick (four axes, IK, SDC, eq. 13, both shapers).

Closed-loop Cartesian mode with all four sticks deflected (IK, rate limiting, SDC with the load
cell, eq. 13 on four axes, both time-varying shapers re-designing as l3 and the load change, the
sensor plausibility checks); every tick gets a new, consistent sensor frame from a rigid machine
that follows the demanded flow, made just before it as the link would. Prints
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
from awp_console.signals import AccelSample, Reading, SensorFrame, ValveStatus


class _Rig:
    """A rigid machine closing the loop: the actuators move exactly as the demanded flow says,
    the valves report that flow, the load cell wobbles. The controller's plausibility checks see
    a healthy machine, so every tick runs the full motion path."""

    def __init__(self, ctl, j0):
        from awp_console.control.kinematics import Joints

        self.ctl, self.kin = ctl, ctl.kin
        a = self.kin.to_actuators(Joints(*j0))
        self.y = [a.theta1, a.l_ab, a.l3, a.theta5]
        self.q = (0.0, 0.0, 0.0, 0.0)

    def frame(self, t: float, dt: float) -> SensorFrame:
        y, q = self.y, self.q
        return SensorFrame(
            t_s=t,
            theta1_rad=Reading(y[0], t),
            l_ab_m=Reading(y[1], t),
            tele_stroke_m=Reading(self.kin.stroke_from_l3(y[2]), t),
            theta5_rad=Reading(y[3], t),
            accel=(AccelSample(t, 0.01, 0.0, -0.02), AccelSample(t + dt / 2, 0.02, 0.0, -0.01)),
            valves=tuple(ValveStatus(x, 1.0e7, 1.0e6, 0, t) for x in q),
            load_kg=Reading(227.0 + 0.5 * math.sin(t), t),
        )

    def apply(self, d, dt: float) -> None:
        self.q = d.as_tuple()
        for i, x in enumerate(self.q):
            self.y[i] += self.ctl.drives[i].velocity(x) * dt


def run(n_ticks: int = 20000) -> dict[str, float]:
    machine = load_machine("awp24")
    ctl = Controller(machine, shaper="tvzv", sdc=True)
    dt = ctl.dt_s
    rig = _Rig(ctl, (0.2, -1.2, 12.0, 0.1))
    go = (0.3, 0.2, 0.1, 0.05)
    cmds = [
        OperatorCommand(mode="cartesian", sticks=(sign * go[0], sign * go[1], sign * go[2], sign * go[3]), enable=True)
        for sign in (1, -1)
    ]
    gc.disable()
    try:
        samples, cpu_s, d = _loop(ctl.step, rig, cmds, n_ticks, dt, None)
        # the same loop with the tick left out (the rig moved by the last demands): the harness
        y0 = list(rig.y)
        harness_s = _loop(None, rig, cmds, n_ticks, dt, d)[1]
        rig.y = y0
    finally:
        gc.enable()
    st = ctl.status
    if st is None:
        raise RuntimeError("controller_tick bench: the controller has no status after the run")
    if not st.enabled or st.faults:  # a stopped controller skips most of the tick
        raise RuntimeError(f"controller_tick bench: the controller stopped: {st.faults or st.alarms}")
    samples = samples[200:]  # warm-up
    samples.sort()
    return {
        "controller_tick_us_median": statistics.median(samples) / 1000.0,
        "controller_tick_us_p99": samples[int(0.99 * len(samples))] / 1000.0,
        # CPU time of this thread (other load on the machine does not count): the timed loop
        # less the same loop without the tick, per tick (a mean, not a median)
        "controller_tick_cpu_us_mean": max(0.0, cpu_s - harness_s) / n_ticks * 1e6,
    }


def _loop(step, rig, cmds, n_ticks: int, dt: float, hold):
    """(tick times in ns, thread CPU time of the loop, last demands): ``step`` (the controller's,
    or None: the tick left out, the rig follows the demands ``hold``) every tick."""
    perf, samples = time.perf_counter_ns, []
    d = hold
    c0 = time.thread_time()
    for k in range(n_ticks):
        # the frame is made just before the tick, as the link hands over a fresh one (a
        # pre-built list of 20000 frames measured cache misses of the harness, ~16 us);
        # the sticks reverse every 5 s, so the tip stays inside the envelope
        t = k * dt
        f = rig.frame(t, dt)
        cmd = cmds[(k // 500) % 2]
        t0 = perf()
        if step is not None:
            d = step(t, f, cmd)
        samples.append(perf() - t0)
        rig.apply(d, dt)
    return samples, time.thread_time() - c0, d


if __name__ == "__main__":
    for k, v in run().items():
        print(f"{k:32s} {v:8.2f}")
