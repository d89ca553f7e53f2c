"""Scripted Cartesian paths respect the actuators (issue 13 item 5): a path faster than the
telescope is time-scaled, keeps its shape, and is flagged; unscaled it lags and the controller
flags every tick it cannot follow."""

import math

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.control.kinematics import Actuators, Joints, Kinematics, Pose
from awp_console.control.path_timing import TopSpeeds, overspeed, time_scale
from awp_console.errors import InputError
from awp_console.experiments.tracking import Path3, errors, run_case

M = load_machine("awp24")
KIN = Kinematics(M)
TOP = TopSpeeds.from_machine(M)
TRACKING_BOUND_M = 0.05  # the tracking experiment's goal with SDC (docs/design.md 4.1)


def radial_path(speed_mps):
    """Straight out along the boom at 20 deg elevation, l3 10 -> 15 m: the telescope alone."""
    th2 = math.radians(20.0 - 90.0)
    a, b = KIN.fk(Joints(0.0, th2, 10.0, 0.0)), KIN.fk(Joints(0.0, th2, 15.0, 0.0))
    return Path3(((a.x, a.y, a.z), (b.x, b.y, b.z)), speed_mps, 0.5)


def test_top_speeds_from_the_machine_file():
    assert TOP.extend[2] == pytest.approx(0.255, abs=0.001)  # the telescope's 0.255 m/s of l3
    need, axis = overspeed(Actuators(0.0, 0.0, 0.51, 0.0), TOP)
    assert axis == 2 and need == pytest.approx(0.51 / TOP.extend[2])


def test_a_path_at_twice_the_telescope_speed_is_time_scaled_kept_and_flagged():
    v = 2.0 * TOP.extend[2]
    path = radial_path(v)
    timed = time_scale(lambda t: (Pose(*path.at(t)[0], 0.0), Pose(*path.at(t)[1], 0.0)), path.duration_s, KIN, TOP)
    assert timed.need == pytest.approx(2.0, rel=0.02)
    assert timed.scale == pytest.approx(2.0 / 0.85, rel=0.02)  # to the controller's 85 % share
    assert timed.flag.startswith(f"path time-scaled {100 * timed.scale:.0f} %: tele needs")
    # same path, slower clock
    for f in (0.0, 0.3, 0.7, 1.0):
        p0, r0 = path.at(f * path.duration_s)
        p1, r1 = timed.at(f * timed.duration_s)
        assert (p1.x, p1.y, p1.z) == pytest.approx(p0)
        assert (r1.x, r1.y, r1.z) == pytest.approx(tuple(x / timed.scale for x in r0))

    tr = run_case(M, path, sdc=True, shaper="tvzv")
    assert tr.time_scale == timed.scale and tr.flag == timed.flag
    assert tr.t[-1] == pytest.approx(timed.duration_s + 2.0, abs=0.02)  # about 2.35x the scripted time
    assert float(errors(tr).max()) < TRACKING_BOUND_M
    assert max(tr.l3) == pytest.approx(15.0, abs=0.05)  # the whole path


def test_unscaled_it_lags_and_the_controller_flags_it():
    path = radial_path(2.0 * TOP.extend[2])
    tr = run_case(M, path, sdc=True, shaper="tvzv", time_scaled=False)
    assert tr.time_scale == 1.0
    assert tr.flag.startswith("target faster than the actuators: tele needs")
    assert float(errors(tr).max()) > 0.2  # the lag the issue saw, now never silent


def test_bad_timing_arguments_are_refused():
    path = radial_path(0.1)
    fn = lambda t: (Pose(*path.at(t)[0], 0.0), Pose(*path.at(t)[1], 0.0))  # noqa: E731
    with pytest.raises(InputError, match="duration"):
        time_scale(fn, -1.0, KIN, TOP)
    with pytest.raises(InputError, match="share"):
        time_scale(fn, 1.0, KIN, TOP, share=1.5)
    assert time_scale(fn, path.duration_s, KIN, TOP).flag == ""  # slow enough: untouched
    assert np.isfinite(path.duration_s)
