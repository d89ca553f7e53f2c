"""Kinematics (paper eqs. 1-8, 11-12): properties over the whole envelope, and the CLI."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from awp_console.config import load_machine
from awp_console.control.kinematics import Joints, Kinematics, Pose, wrap_pi
from awp_console.errors import ConfigError, UnreachableError

M = load_machine("awp24")
K = Kinematics(M)
D = math.radians
settings.register_profile("kin", max_examples=300, deadline=None)
settings.load_profile("kin")


def with_geometry(**changes):
    """A copy of the machine with geometry fields replaced."""
    return dataclasses.replace(M, geometry=dataclasses.replace(M.geometry, **changes))


def with_joint_limits(**changes):
    jl = dataclasses.replace(M.limits.joints, **changes)
    return dataclasses.replace(M, limits=dataclasses.replace(M.limits, joints=jl))


def joint_values(th1=(K.t1_min, K.t1_max), th2=(K.t2_min, K.t2_max)):
    f = st.floats
    return st.tuples(f(*th1), f(*th2), f(K.l3_min, K.l3_max), f(K.t5_min, K.t5_max))


def close_pose(a: Pose, b: Pose, tol=1e-9):
    assert max(abs(a.x - b.x), abs(a.y - b.y), abs(a.z - b.z)) < tol, (a, b)
    assert abs(wrap_pi(a.phi - b.phi)) < tol, (a, b)


def close_joints(a: Joints, b: Joints, tol=1e-9):
    for f in ("theta1", "theta2", "l3", "theta5"):
        assert abs(getattr(a, f) - getattr(b, f)) < tol, (f, a, b)


# ---- forward ---------------------------------------------------------------------------------


@given(st.tuples(st.floats(-7, 7), st.floats(-math.pi, math.pi), st.floats(0.5, 30), st.floats(-7, 7)))
@example((0.0, 0.0, 10.0, 0.0))  # boom vertical
@example((math.pi, -math.pi / 2, 22.65, -math.pi))  # horizontal, slewed to the back
def test_generic_dh_equals_closed_form(q):
    j = Joints(*q)
    close_pose(K.fk_dh(j), K._fk_closed(j))
    frames = K.fk_frames(j)
    assert len(frames) == len(M.geometry.dh) + 1
    assert np.allclose(frames[0], np.eye(4))
    assert abs(frames[-1][2, 2] - 1.0) < 1e-12  # z5 up: the basket is level (theta4 = -theta2)


def test_paper_theta4_equals_theta2_tilts_the_basket():
    """The text's theta4 = theta2 (gain +1) with Table II's rows tilts the basket by 2 theta2."""
    rows = list(M.geometry.dh)
    rows[3] = dataclasses.replace(rows[3], coupling_gain=1.0)
    k = Kinematics(with_geometry(dh=tuple(rows)))
    assert not k.closed_form
    t = k.fk_frames(Joints(0.0, D(-45), 10.0, 0.0))[-1]
    assert abs(t[2, 2] - math.cos(D(90))) < 1e-12  # z5 is horizontal for theta2 = -45 deg
    with pytest.raises(ConfigError, match="closed-form inverse"):
        k.ik(Pose(10, 0, 5, 0))
    j = Joints(0.3, -0.7, 12.0, 0.1)
    close_pose(k.fk(j), k.fk_dh(j))  # fk falls back to the generic chain


def test_generic_dh_any_table():
    """A different table (d and theta offsets, extra link) evaluates as the plain product of eq. 2."""
    dh_row = type(M.geometry.dh[0])
    rows = (
        dh_row("theta1", "revolute", 0.3, 90.0, d_m=1.2, theta_deg=10.0),
        dh_row("theta2", "revolute", 2.0, 0.0),
        dh_row("l3", "prismatic", 0.0, -90.0, d_m=0.5),
        dh_row("theta5", "revolute", 0.1, 0.0),
    )
    k = Kinematics(with_geometry(dh=rows))
    j = Joints(0.4, -0.3, 3.0, 0.2)

    def T(th, d, a, al):
        ct, st_, ca, sa = math.cos(th), math.sin(th), math.cos(al), math.sin(al)
        return np.array(
            [[ct, -st_ * ca, st_ * sa, a * ct], [st_, ct * ca, -ct * sa, a * st_], [0, sa, ca, d], [0, 0, 0, 1]]
        )

    want = T(0.4 + D(10), 1.2, 0.3, D(90)) @ T(-0.3, 0, 2.0, 0) @ T(0, 3.5, 0, D(-90)) @ T(0.2, 0, 0.1, 0)
    assert np.allclose(k.fk_frames(j)[-1], want, atol=1e-12)
    assert not k.closed_form


# ---- inverse -----------------------------------------------------------------------------------


@given(joint_values(), st.floats(-math.pi + 0.01, math.pi - 0.01))
@example((D(180), D(-14), 8.75, 0.0), 0.0)  # near vertical, slewed to the back
@example((D(-180), D(-90), 22.0, D(80)), 0.0)  # horizontal boom (eq. 8's l3 = z0/cos singular)
@example((D(179.999), D(-89.9999), 15.0, D(-80)), 0.0)
@example((D(349.9), D(-104), 22.65, 0.0), 0.0)  # boom below horizontal (eq. 8's arctan fails)
@example((D(-350), D(-30), 22.65, 0.0), 0.0)
def test_ik_after_fk_recovers_joints(q, offset):
    j = Joints(*q)
    assume(K.within_limits(j))
    p = K.fk(j)
    # any theta1_near within half a turn of the true slew angle picks that branch
    near = j.theta1 + offset
    got = K.ik(p, theta1_near=near)
    close_joints(got, j, tol=1e-8)
    close_pose(K.fk(got), p)


@given(joint_values())
@example((D(0), D(-14), 8.75, 0.0))
@example((D(180), D(-90), 22.0, 0.0))
def test_fk_after_ik_is_identity_over_envelope(q):
    """Targets sampled over the envelope (as the tip of reachable joints, any yaw)."""
    p0 = K.fk(Joints(*q))
    assume(K.within_limits(Joints(*q)))
    p = Pose(p0.x, p0.y, p0.z, wrap_pi(p0.phi))
    close_pose(K.fk(K.ik(p)), p)


@given(st.floats(-math.pi, 0.0), st.floats(1.0, 40.0), st.floats(-math.pi, math.pi))
@example(0.0, 10.0, 0.5)  # exactly vertical
@example(-math.pi / 2, 22.65, 0.5)  # exactly horizontal
@example(-math.pi, 10.0, -3.0)  # straight down
def test_closed_form_inverse_whole_half_plane(t2, l3, t1):
    """The atan2/hypot form (no limits) inverts the forward map for every forward boom angle."""
    j = Joints(t1, t2, l3, 0.0)
    assume(K.L - l3 * math.sin(t2) > 1e-6)  # tip not on the slew axis
    got = K._solve(*tuple(K.fk(j)), theta1_near=t1)
    close_joints(got, j, tol=1e-9)


def test_theta1_branch_nearest_within_limits():
    p = K.fk(Joints(D(170), D(-45), 15.0, 0.0))
    assert K.ik(p, theta1_near=D(-170)).theta1 == pytest.approx(D(-190))
    assert K.ik(p, theta1_near=D(300)).theta1 == pytest.approx(D(170))
    # the branch nearest -400 deg is -550 deg, outside [-350, 350]: the next one inside is taken
    assert K.ik(p, theta1_near=D(-400)).theta1 == pytest.approx(D(-190))


@pytest.mark.parametrize(
    "target, needle",
    [
        (Pose(30.0, 0.0, 5.0, 0.0), "limits.cartesian.reach_max_m"),
        (Pose(30.0, 0.0, 5.0, 0.0), "limits.joints.l3_m"),
        (Pose(10.0, 0.0, -4.0, 0.0), "limits.cartesian.z_min_m"),
        (Pose(2.0, 0.0, 20.0, 0.0), "limits.joints.theta2_deg"),
        (Pose(4.0, 0.0, 3.0, 0.0), "limits.joints.l3_m"),
        (Pose(10.0, 0.0, 5.0, D(120)), "limits.joints.theta5_deg"),
        (Pose(-0.2, 0.0, 20.0, 0.0), "limits.joints.theta2_deg"),  # behind the pivot
    ],
)
def test_unreachable_names_the_limit(target, needle):
    with pytest.raises(UnreachableError, match=needle.replace(".", r"\.")) as e:
        K.ik(target)
    assert "unreachable" in str(e.value) and "\n" not in str(e.value)


def test_lift_stroke_limits_the_boom_when_joint_limits_are_wider():
    k = Kinematics(with_joint_limits(theta2_deg=type(M.limits.joints.theta2_deg)(-120.0, -2.0)))
    with pytest.raises(UnreachableError, match="lift cylinder L_AB"):
        k.ik(k.fk(Joints(0.0, D(-3), 10.0, 0.0)))


@given(st.floats(-30, 30), st.floats(-30, 30), st.floats(-10, 30), st.floats(-4, 4), st.floats(-7, 7))
@settings(max_examples=200, deadline=None)
def test_ik_clamped_respects_limits_and_is_nearest(x, y, z, phi, near):
    p = Pose(x, y, z, phi)
    assume(math.hypot(x, y) > 1e-3)
    j, clamped = K.ik_clamped(p, theta1_near=near)
    assert K.within_limits(j), K.violations(j)
    try:
        exact = K.ik(p, theta1_near=near)
    except UnreachableError:
        assert clamped
        # nearest in the boom plane: no reachable point of a fine (l3, theta2) grid is closer
        q = K.fk(j)
        c, s = math.cos(j.theta1), math.sin(j.theta1)
        r_t, r_c = x * c + y * s - K.L, q.x * c + q.y * s - K.L
        d_c = math.hypot(r_c - r_t, q.z - z)
        for l3 in np.linspace(K.l3_min, K.l3_max, 25):
            for t2 in np.linspace(K.t2_min, K.t2_max, 25):
                g = Joints(j.theta1, float(t2), float(l3), j.theta5)
                if K.within_limits(g):
                    d_g = math.hypot(-l3 * math.sin(t2) - r_t, l3 * math.cos(t2) - z)
                    assert d_c <= d_g + 1e-9
    else:
        assert not clamped and j == exact


# ---- joint <-> actuator (eqs. 11-12) --------------------------------------------------------------


@given(st.floats(K.t2_min, K.t2_max))
@example(K.t2_min)
@example(K.t2_max)
def test_l_ab_round_trip_and_derivative(t2):
    l = K.l_ab(t2)
    assert K.l_ab_min - 1e-9 <= l <= K.l_ab_max + 1e-9  # the stroke covers the theta2 limits
    assert K.theta2_from_l_ab(l) == pytest.approx(t2, abs=1e-9)
    h = 1e-6
    fd = (K.l_ab(t2 + h) - K.l_ab(t2 - h)) / (2 * h)
    assert K.dl_ab_dtheta2(t2) == pytest.approx(fd, rel=1e-6)
    assert K.dl_ab_dtheta2(t2) > 0  # extending the lift cylinder raises the boom (interfaces.md)


def test_l_ab_law_of_cosines_by_coordinates():
    """Eq. 11 against positions of A and B drawn in the boom plane (pivot O1 at the origin)."""
    lm = M.geometry.lift_mount
    for t2 in np.linspace(K.t2_min, K.t2_max, 7):
        elev = t2 + math.pi / 2
        a_dir = math.pi + D(lm.angle_O0O1A_deg)  # from O1->O0 (backward) on round past down
        b_dir = elev + D(lm.angle_BO1O3_deg)
        A = lm.L_AO1_m * np.array([math.cos(a_dir), math.sin(a_dir)])
        B = lm.L_BO1_m * np.array([math.cos(b_dir), math.sin(b_dir)])
        assert K.l_ab(t2) == pytest.approx(float(np.linalg.norm(B - A)), rel=1e-12)


def test_theta2_from_impossible_l_ab():
    with pytest.raises(UnreachableError, match="L_AB = 5.0000 m is impossible"):
        K.theta2_from_l_ab(5.0)


@given(joint_values())
def test_actuator_round_trip(q):
    j = Joints(*q)
    close_joints(K.to_joints(K.to_actuators(j)), j, tol=1e-9)


def test_telescope_stroke():
    t = M.hardware.tele_cylinder
    assert K.l3_from_stroke(0.0) == M.geometry.l3_retracted_m
    assert K.l3_from_stroke(t.stroke_m) == pytest.approx(M.limits.joints.l3_m.max)
    assert K.stroke_from_l3(K.l3_from_stroke(1.234)) == pytest.approx(1.234)


# ---- velocities ------------------------------------------------------------------------------------


@given(joint_values(th1=(K.t1_min + 1e-3, K.t1_max - 1e-3)), st.tuples(*[st.floats(-1, 1)] * 4))
@example((D(180), D(-14), 8.75, 0.0), (0.3, -0.5, 0.2, 0.1))
@example((0.0, D(-90), 22.65, 0.0), (0.5, 0.5, 0.4, 0.17))
def test_rates_match_finite_difference_of_ik(q, v):
    # (theta1 kept off its limits: there ik's branch choice jumps by a turn, on purpose)
    j = Joints(*q)
    h = 1e-5
    p = K.fk(j)
    step = lambda s: Pose(p.x + s * v[0], p.y + s * v[1], p.z + s * v[2], p.phi + s * v[3])  # noqa: E731
    jp, jm = K._solve(*tuple(step(h)), j.theta1), K._solve(*tuple(step(-h)), j.theta1)
    rate = Pose(*v)
    got = K.joint_rates(j, rate)
    for f in ("theta1", "theta2", "l3", "theta5"):
        fd = (getattr(jp, f) - getattr(jm, f)) / (2 * h)
        assert getattr(got, f) == pytest.approx(fd, rel=1e-5, abs=1e-7), f
    a = K.actuator_rates(j, rate)
    fd_lab = (K.l_ab(jp.theta2) - K.l_ab(jm.theta2)) / (2 * h)
    assert a.l_ab == pytest.approx(fd_lab, rel=1e-5, abs=1e-7)
    assert (a.theta1, a.l3, a.theta5) == (got.theta1, got.l3, got.theta5)


def test_joint_rates_bounded_on_the_slew_axis():
    """Tip on the slew axis (rho = 0): the slew rate saturates instead of dividing by zero."""
    l3 = 10.0
    j = Joints(0.0, math.asin(K.L / l3), l3, 0.0)
    assert abs(K.L - l3 * math.sin(j.theta2)) < 1e-12
    r = K.joint_rates(j, Pose(0.0, 0.1, 0.0, 0.0))
    assert math.isfinite(r.theta1) and abs(r.theta1) <= 0.1 / 0.05 + 1e-12
    assert r.theta5 == -r.theta1  # basket yaw held: phi_dot = 0


# ---- configuration errors ---------------------------------------------------------------------------


def test_theta2_limit_past_vertical_rejected():
    with pytest.raises(ConfigError, match=r"theta2_deg\.max"):
        Kinematics(with_joint_limits(theta2_deg=type(M.limits.joints.theta2_deg)(-100.0, 10.0)))


def test_lift_cylinder_dead_centre_rejected():
    lm = dataclasses.replace(M.geometry.lift_mount, angle_O0O1A_deg=75.0)  # gamma = 180 at -23 deg
    with pytest.raises(ConfigError, match="dead centre"):
        Kinematics(with_geometry(lift_mount=lm))


# ---- command line ----------------------------------------------------------------------------------


def cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "awp_console", "kinematics", *args], capture_output=True, text=True, timeout=60
    )


def test_cli_ik_json():
    r = cli("--ik", "12", "3", "8", "20", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert set(out) >= {"joints", "actuators", "tip"}
    assert set(out["joints"]) >= {"theta1_deg", "theta2_deg", "l3_m", "theta5_deg"}
    assert set(out["actuators"]) >= {"theta1_deg", "l_ab_m", "l3_m", "theta5_deg"}
    assert set(out["tip"]) >= {"x_m", "y_m", "z_m", "phi_deg"}
    t = out["tip"]
    assert (t["x_m"], t["y_m"], t["z_m"], t["phi_deg"]) == pytest.approx((12, 3, 8, 20), abs=1e-9)
    jo = out["joints"]
    j = K.ik(Pose(12, 3, 8, D(20)))
    assert jo["theta2_deg"] == pytest.approx(math.degrees(j.theta2))
    assert out["actuators"]["l_ab_m"] == pytest.approx(K.l_ab(j.theta2))


def test_cli_fk_text_and_json():
    r = cli("--fk", "10", "-45", "15", "5", "--json")
    assert r.returncode == 0, r.stderr
    t = json.loads(r.stdout)["tip"]
    p = K.fk(Joints(D(10), D(-45), 15.0, D(5)))
    assert (t["x_m"], t["y_m"], t["z_m"]) == pytest.approx((p.x, p.y, p.z))
    r = cli("--fk", "10", "-45", "15", "5")
    assert r.returncode == 0 and "l_ab_m" in r.stdout


@pytest.mark.parametrize(
    "args, needle",
    [
        (("--ik", "40", "0", "5", "0"), "reach_max_m"),
        (("--fk", "0", "-5", "15", "0"), "theta2_deg"),
        (("--ik", "1", "2", "x", "3"), "invalid float"),
        (("--ik", "1", "2", "nan", "3"), "finite"),
        (("--ik", "1", "2", "3"), "expected 4 arguments"),
        (("--ik", "12", "3", "8", "20", "--machine", "nope"), "nope"),
    ],
)
def test_cli_errors_are_one_line(args, needle):
    r = cli(*args)
    assert r.returncode != 0
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


@given(st.tuples(st.floats(-7, 7), st.floats(-2.2, 0.0), st.floats(5, 30), st.floats(-2, 2)))
def test_within_limits_agrees_with_violations(q):
    j = Joints(*q)
    assert K.within_limits(j) == (not K.violations(j))
