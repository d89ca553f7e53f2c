"""The controller's tick against the old code path (issue 15: the tick was sped up).

tests/ref_control_v0 is a frozen copy of awp_console/control before the speed-up. A 20 s
closed-loop run on the seeded twin (MachineLoop, Cartesian and open-loop moves, both shapers
re-designing, SDC, a stop, a shaper switch) drives the current controller; every tick the
reference controller gets the same frame, command and arguments, and the two must agree: the
valve demands and the status bit for bit (the speed-up only re-arranged the same float
operations).
"""

from __future__ import annotations

import math

import pytest
from ref_control_v0.controller import CartesianTarget as RefTarget
from ref_control_v0.controller import Controller as RefController
from ref_control_v0.controller import OperatorCommand as RefCommand
from ref_control_v0.kinematics import Pose as RefPose

from awp_console.config import load_machine
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.link import open_link
from awp_console.runtime import MachineLoop

MACHINE = load_machine("awp24")
DT_TICKS = 2000  # 20 s at 100 Hz

# (first tick, command): Cartesian moves in every direction, speeds, a release, open loop
SCRIPT = (
    (0, dict(mode="cartesian", sticks=(0.0, 0.0, 0.0, 0.0), enable=True)),
    (50, dict(mode="cartesian", sticks=(0.5, 0.0, 0.3, 0.0), enable=True)),
    (250, dict(mode="cartesian", sticks=(0.0, 0.4, 0.0, 0.3), enable=True)),
    (450, dict(mode="cartesian", sticks=(-0.4, 0.0, -0.3, 0.0), enable=True, speed=0.5)),
    (650, dict(mode="cartesian", sticks=(0.3, -0.4, 0.2, -0.3), enable=True)),
    (850, dict(mode="cartesian", sticks=(0.3, -0.4, 0.2, -0.3), enable=False)),  # a stop ramp
    (950, dict(mode="cartesian", sticks=(0.0, 0.0, 0.0, 0.0), enable=True)),
    (1000, dict(mode="cartesian", sticks=(1.0, 1.0, 1.0, 1.0), enable=True)),  # rate limiting, braking zones
    (1200, dict(mode="open_loop", sticks=(0.6, -0.5, 0.4, 0.2), enable=True)),
    (1400, dict(mode="open_loop", sticks=(-0.6, 0.5, -0.4, -0.2), enable=True, speed=0.25)),
    (1500, dict(mode="cartesian", sticks=(0.0, 0.0, 0.0, 0.0), enable=True)),
    (1550, dict(mode="cartesian", sticks=(-0.5, 0.3, -0.2, 0.1), enable=True)),
    (1750, dict(mode="cartesian", sticks=(0.0, 0.0, 0.0, 0.0), enable=True)),
)
SHAPER_SWITCH = {1300: "zv", 1600: "tvzv"}  # tick -> kind (both controllers)


def _command(k: int) -> dict:
    cmd = SCRIPT[0][1]
    for first, c in SCRIPT:
        if k >= first:
            cmd = c
    return cmd


def _same(a: object, b: object) -> bool:
    """Equal, NaN equal to NaN (tuples and named tuples element by element)."""
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


@pytest.mark.parametrize("sdc", [True, False])
def test_the_tick_matches_the_old_code_path_over_a_20_s_closed_loop_run(sdc):
    ctl = Controller(MACHINE, shaper="tvzv", sdc=sdc)
    ref = RefController(MACHINE, shaper="tvzv", sdc=sdc)
    link = open_link("twin", MACHINE, seed=7)
    loop = MachineLoop(MACHINE, link, ctl)
    step = ctl.step
    seen = {"ticks": 0, "designs": set(), "moving": 0}
    bad: list[str] = []

    def both(t_s, frame, cmd, command_age_s=0.0, stop=None):
        d = step(t_s, frame, cmd, command_age_s, stop)
        rcmd = RefCommand(cmd.mode, cmd.sticks, cmd.enable, cmd.estop, cmd.speed)
        if cmd.target is not None:
            tg = cmd.target
            rcmd = RefCommand(
                cmd.mode, cmd.sticks, cmd.enable, cmd.estop, cmd.speed, RefTarget(RefPose(*tg.pose), RefPose(*tg.rate))
            )
        r = ref.step(t_s, frame, rcmd, command_age_s, stop)
        k = seen["ticks"]
        s, rs = ctl.status, ref.status
        assert s is not None and rs is not None
        # (recorded, not raised: the loop would turn an exception into a loop fault)
        if not _same(tuple(d), tuple(r)):
            bad.append(f"tick {k}: demands {d} != reference {r}")
        for name in ("enabled", "sag_rad", "x_d", "u", "u_s", "shaping", "payload_kg", "clamped", "reason", "faults"):
            if not _same(getattr(s, name), getattr(rs, name)):
                bad.append(f"tick {k}: status.{name} {getattr(s, name)} != reference {getattr(rs, name)}")
        if not (_same(tuple(s.joints), tuple(rs.joints)) and _same(tuple(s.actuators), tuple(rs.actuators))):
            bad.append(f"tick {k}: measured joints or actuators differ")
        seen["ticks"] = k + 1
        seen["designs"].add(s.shaping[:4])
        seen["moving"] += s.enabled and any(s.u_s)
        return d

    ctl.step = both  # type: ignore[method-assign]
    try:
        for k in range(DT_TICKS):
            if k in SHAPER_SWITCH:
                ctl.set_shaper(SHAPER_SWITCH[k])
                ref.set_shaper(SHAPER_SWITCH[k])
            loop.set_command(OperatorCommand(**_command(k)))
            loop.step()
    finally:
        link.close()
    assert not bad, f"{len(bad)} differences from the old code path, the first: {bad[0]}"
    assert not loop.loop_faults
    assert seen["ticks"] == DT_TICKS
    # the run exercised what it is meant to: motion on most ticks, the tvzv re-designing
    assert seen["moving"] > DT_TICKS // 2
    assert len(seen["designs"]) > 100
