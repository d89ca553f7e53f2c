"""The controller's compiled Cartesian path (control/motion_kernel.py) gives the bits of its
Python path: two controllers, one compiled and one with ``AWP_CONTROL_JIT=0``, closing the loop
on the same rigid machine through stick moves that run into the envelope (the clamped ticks
fall back to Python), an enable drop, open loop, creep speed, a scripted target and random sticks;
every status field and every demand compared on every tick. Also CPython's two-argument hypot,
which the kernel computes itself."""

from __future__ import annotations

import math
import random

import pytest

from awp_console.config import load_machine
from awp_console.control.controller import CartesianTarget, Controller, OperatorCommand
from awp_console.control.kinematics import Joints, Pose
from awp_console.control.motion_jit import kernel
from awp_console.control.motion_kernel import hypot
from awp_console.signals import AccelSample, Reading, SensorFrame, ValveStatus

pytestmark = pytest.mark.skipif(kernel() is None, reason="numba not installed")


class _Rig:
    """A rigid machine that moves as the demanded flow says (bench/controller_tick.py's rig)."""

    def __init__(self, ctl: Controller, j0: tuple[float, float, float, float]):
        self.ctl, self.kin = ctl, ctl.kin
        a = self.kin.to_actuators(Joints(*j0))
        self.y = [a.theta1, a.l_ab, a.l3, a.theta5]
        self.q = (0.0, 0.0, 0.0, 0.0)

    def frame(self, t: float) -> SensorFrame:
        y = self.y
        return SensorFrame(
            t_s=t,
            theta1_rad=Reading(y[0], t),
            l_ab_m=Reading(y[1], t),
            tele_stroke_m=Reading(self.kin.stroke_from_l3(y[2]), t),
            theta5_rad=Reading(y[3], t),
            accel=(AccelSample(t, 0.01, 0.0, -0.02),),
            valves=tuple(ValveStatus(x, 1.0e7, 1.0e6, 0, t) for x in self.q),
            load_kg=Reading(150.0 + 20.0 * math.sin(t), t),
        )

    def apply(self, q: tuple[float, ...], dt: float) -> None:
        self.q = q
        for i, x in enumerate(q):
            self.y[i] += self.ctl.drives[i].velocity(x) * dt


def _segments(rnd: random.Random) -> list[tuple]:
    """(ticks, mode, sticks, enable, speed, scripted target) pieces: into the envelope (out and
    down, sideways), back, the enable dropped, open loop, creep, a scripted target, then random
    sticks held for a second or two."""
    full = [
        (2500, "cartesian", (0.3, 0.0, -1.0, 0.0), True, 1.0, False),
        (300, "cartesian", (0.0, 0.0, 1.0, 0.3), True, 1.0, False),
        (50, "cartesian", (0.0, 0.0, 1.0, 0.3), False, 1.0, False),
        (700, "cartesian", (-0.2, 1.0, 0.0, -0.5), True, 1.0, False),
        (300, "open_loop", (0.3, -0.2, 0.1, 0.0), True, 1.0, False),
        (500, "cartesian", (-1.0, -1.0, 0.5, 1.0), True, 0.25, False),
        (300, "cartesian", (0.0, 0.0, 0.0, 0.0), True, 1.0, True),
    ]
    for _ in range(40):
        sticks = tuple(rnd.choice([0.0, -0.0, rnd.uniform(-1, 1), 1.0, -1.0]) for _ in range(4))
        full.append((rnd.randint(50, 300), "cartesian", sticks, rnd.random() > 0.05, rnd.choice([1.0, 0.25]), False))
    return full


def _run(ctl: Controller, seed: int) -> tuple[list[tuple], int]:
    rnd = random.Random(seed)
    rig = _Rig(ctl, (0.2, -1.2, 12.0, 0.1))
    out, clamped, k = [], 0, 0
    for ticks, mode, sticks, enable, speed, scripted in _segments(rnd):
        target = None
        if scripted:
            tip = ctl.status.tip
            target = CartesianTarget(Pose(tip.x + 0.02, tip.y, tip.z, tip.phi), Pose(0.1, 0.0, 0.0, 0.0))
        cmd = OperatorCommand(mode=mode, sticks=sticks, enable=enable, speed=speed, target=target)
        for _ in range(ticks):
            t = k * ctl.dt_s
            k += 1
            d = ctl.step(t, rig.frame(t), cmd)
            st = ctl.status
            clamped += st.clamped
            out.append(
                (d.as_tuple(), st.u, st.u_s, st.x_d, st.joints, st.sag_rad, st.shaping, st.reason, st.clamped)
                + (st.faults, st.notes)
                + tuple((a.integral, a.saturated, a.q) for a in ctl.axes)
            )
            rig.apply(d.as_tuple()[:4], ctl.dt_s)
    return out, clamped


@pytest.mark.parametrize("seed", [1])
def test_the_compiled_cartesian_path_is_the_python_path(monkeypatch, seed):
    m = load_machine("awp24")
    fast = Controller(m, shaper="tvzv", sdc=True)
    monkeypatch.setenv("AWP_CONTROL_JIT", "0")
    plain = Controller(m, shaper="tvzv", sdc=True)
    assert fast._motion is not None and plain._motion is None
    a, clamped = _run(fast, seed)
    b, _ = _run(plain, seed)
    bad = [i for i, (x, y) in enumerate(zip(a, b)) if x != y]
    assert not bad, f"{len(bad)} ticks differ, the first at {bad[0]}:\n{a[bad[0]]}\n{b[bad[0]]}"
    moving = sum(1 for x in a if x[7] == "" and any(x[1]))
    assert clamped > 20 and moving > 3000, (clamped, moving)  # both paths taken, and motion


def test_hypot_is_cpythons():
    rnd = random.Random(5)
    for _ in range(100000):
        x = rnd.uniform(-30.0, 30.0) * 10.0 ** rnd.randint(-4, 3)
        y = rnd.uniform(-30.0, 30.0)
        assert hypot(x, y) == math.hypot(x, y), (x, y)
    for x, y in ((0.0, 0.0), (3.0, 4.0), (0.0, -2.0), (math.inf, math.nan), (math.nan, 1.0), (1e-310, 1e-310)):
        a, b = hypot(x, y), math.hypot(x, y)
        assert a == b or (a != a and b != b), (x, y, a, b)


@pytest.mark.parametrize("root", [True, False])
def test_the_compiled_measurement_is_the_python_one(root):
    """theta2 from L_AB (the inverse of eq. 11) and the sag (eq. 10 + root term), compiled, against
    Kinematics.theta2_from_l_ab and deflection.sag_function over the lift's whole range, with and
    without the root compliance; outside the triangle and for a negative payload it returns NaN
    (the Python functions then raise)."""
    import dataclasses

    m = load_machine("awp24")
    if not root:
        c = m.controller
        m = dataclasses.replace(
            m,
            controller=dataclasses.replace(c, deflection=dataclasses.replace(c.deflection, root_stiffness_Nm_rad=None)),
        )
    ctl = Controller(m)
    rnd = random.Random(3)
    for _ in range(20000):
        l_ab, l3, p = rnd.uniform(1.6, 3.15), rnd.uniform(8.0, 25.0), rnd.uniform(0.0, 300.0)
        t2, sag = ctl._measure(ctl._arena, l_ab, l3, p, True)
        ref = ctl.kin.theta2_from_l_ab(l_ab)
        assert (t2, sag) == (ref, ctl._sag(l3, ref, p)), (l_ab, l3, p)
        assert ctl._measure(ctl._arena, l_ab, l3, p, False) == (ref, 0.0)
    assert math.isnan(ctl._measure(ctl._arena, 10.0, 12.0, 0.0, True)[0])
    assert math.isnan(ctl._measure(ctl._arena, 2.4, 12.0, -1.0, True)[1])
