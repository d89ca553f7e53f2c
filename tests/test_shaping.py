"""Input shapers (paper section III.E, eqs. 14-19): the math, the per-tick shaper, the CLI."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from awp_console.config import load_machine
from awp_console.config.awp import ShaperCalibration, ShaperTable
from awp_console.control.shaping import (
    SHAPERS,
    AxisShaper,
    design_for_l3,
    ei,
    max_zv_delay,
    residual_vibration,
    zv,
    zvd,
)
from awp_console.errors import InputError

MACHINE = load_machine("awp24")
CAL = MACHINE.controller.shaper
RATE = MACHINE.controller.rate_hz
DT = 1.0 / RATE
FIXED = (MACHINE.controller.fixed_zv.omega_rad_s, MACHINE.controller.fixed_zv.zeta)
# the paper's eq. 14 table over l3 alone (no payload axis): the rated-load row of the calibration
CAL1D = ShaperCalibration(*(ShaperTable(t.l3_m, t.omega_rows[-1], t.zeta_rows[-1]) for t in (CAL.lift, CAL.slew)))

modes = st.tuples(st.floats(0.5, 60.0), st.floats(0.0, 0.3))


def run(shaper: AxisShaper, us, l3s) -> list[float]:
    return [shaper.step(u, l3) for u, l3 in zip(us, l3s)]


def step_impulses(shaper: AxisShaper, l3: float, settle: int = 200, n: int = 300):
    """The implemented shaper's impulse sequence: the increments of its response to a unit step."""
    run(shaper, [0.0] * settle, [l3] * settle)
    ys = [0.0] + run(shaper, [1.0] * n, [l3] * n)
    return [b - a for a, b in zip(ys, ys[1:])], [k * DT for k in range(n)]


# -- the pure shapers ---------------------------------------------------------------------------


def test_zv_fixes_the_sign_typo_of_eqs_15_16():
    omega, zeta = 9.2, 0.026
    (a1, a2), (t1, t2) = zv(omega, zeta)
    k = math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    assert a1 > a2 and a2 / a1 == pytest.approx(k, rel=1e-12)
    assert (t1, t2) == (0.0, pytest.approx(math.pi / (omega * math.sqrt(1 - zeta**2))))  # eq. 18
    assert residual_vibration((a1, a2), (t1, t2), omega, zeta) < 1e-12
    k_paper = math.exp(+zeta * math.pi / math.sqrt(1 - zeta**2))  # as printed
    paper = (1 / (1 + k_paper), k_paper / (1 + k_paper))
    assert residual_vibration(paper, (t1, t2), omega, zeta) > 0.05


def test_residual_formula_against_a_simulated_oscillator():
    """V from the formula equals the ratio of residual amplitudes of a damped oscillator hit by the
    impulses (integrated with scipy, not the formula), for a shaper that is not tuned to it."""
    from scipy.integrate import solve_ivp

    omega, zeta = 7.0, 0.05
    amps, times = zv(8.0, 0.02)  # off design: V clearly nonzero

    def amplitude_after(imps):
        x = np.zeros(2)
        t = 0.0
        for a, ti in sorted(zip(imps[0], imps[1]), key=lambda p: p[1]):
            if ti > t:
                x = solve_ivp(
                    lambda _, y: [y[1], -2 * zeta * omega * y[1] - omega**2 * y[0]], (t, ti), x, rtol=1e-11, atol=1e-13
                ).y[:, -1]
                t = ti
            x = x + [0.0, a]  # an impulse changes the velocity
        wd = omega * math.sqrt(1 - zeta**2)
        return math.hypot(x[1] + zeta * omega * x[0], wd * x[0]) / wd  # envelope at t

    # Singer-Seering normalize by the unshaped impulse's amplitude as it is applied (equivalently:
    # an impulse applied at t_N), so V depends on the sequence, not on how long it lasts
    ratio = amplitude_after((amps, times)) / amplitude_after(((1.0,), (0.0,)))
    assert ratio == pytest.approx(residual_vibration(amps, times, omega, zeta), rel=1e-6)
    assert 0.05 < ratio < 0.5


@pytest.mark.parametrize("kind", ["zv", "zvd"])
@settings(max_examples=60, deadline=None)
@given(mode=modes)
def test_zv_zvd_vanish_at_design_and_sum_to_one(kind, mode):
    amps, times = SHAPERS[kind].function(*mode)
    assert len(amps) == SHAPERS[kind].n_impulses
    assert sum(amps) == pytest.approx(1.0, abs=1e-15) and times[0] == 0.0
    assert all(a > 0 for a in amps) and list(times) == sorted(times)
    assert residual_vibration(amps, times, *mode) < 1e-9  # far below the 0.5 % requirement


@settings(max_examples=40, deadline=None)
@given(mode=modes)
def test_zvd_derivative_vanishes_too(mode):
    omega, zeta = mode
    amps, times = zvd(omega, zeta)
    h = 1e-4 * omega
    slope = (residual_vibration(amps, times, omega + h, zeta) - residual_vibration(amps, times, omega - h, zeta)) / (
        2 * h
    )
    assert abs(slope * omega) < 1e-6  # ZV has |dV/domega * omega| ~ pi/2 here


@settings(max_examples=40, deadline=None)
@given(omega=st.floats(0.5, 60.0), zeta=st.floats(0.0, 0.2))
def test_ei_hump_at_design_zeros_either_side(omega, zeta):
    """EI is not zero at its design point: V = vtol there (a local maximum), V = 0 at two
    frequencies either side, V <= vtol in between. So the '< 0.5 % at design' rule cannot apply to
    EI by construction (unless vtol < 0.5 %); this is what holds instead."""
    vtol = 0.05
    amps, times = ei(omega, zeta, vtol)
    assert sum(amps) == pytest.approx(1.0, abs=1e-15)
    ratios = np.linspace(0.7, 1.3, 601)
    v = np.array([residual_vibration(amps, times, omega * r, zeta) for r in ratios])
    at_design = residual_vibration(amps, times, omega, zeta)
    assert at_design == pytest.approx(vtol, rel=0.025)  # the accuracy of Singhose's damped-EI fit
    lo = int(np.argmin(v[:300]))
    hi = 300 + int(np.argmin(v[300:]))
    assert v[lo] < 1e-3 and v[hi] < 1e-3 and 0.8 < ratios[lo] < 0.9 and 1.1 < ratios[hi] < 1.2
    assert v[lo : hi + 1].max() <= at_design * 1.01  # the hump is at the design point


def test_insensitivity_grows_zv_zvd_ei():
    omega, zeta = FIXED

    def band(fn):  # width of omega (fraction) with V <= 5 % around the design
        amps, times = fn(omega, zeta)
        r = np.linspace(0.5, 1.5, 2001)
        ok = np.array([residual_vibration(amps, times, omega * x, zeta) <= 0.0505 for x in r])
        return ok.sum() * (r[1] - r[0])

    b_zv, b_zvd, b_ei = band(zv), band(zvd), band(ei)
    assert b_zv < b_zvd < b_ei
    assert b_zv == pytest.approx(0.064, abs=0.005)  # the ZV's well-known narrow notch


@pytest.mark.parametrize(
    "bad", [(0.0, 0.02), (-1.0, 0.02), (math.nan, 0.02), (math.inf, 0.02), (9.2, 1.0), (9.2, -0.01), (9.2, math.nan)]
)
@pytest.mark.parametrize("fn", [zv, zvd, ei])
def test_bad_mode_is_a_clear_error(fn, bad):
    with pytest.raises(InputError, match="omega|zeta"):
        fn(*bad)


def test_ei_rejects_out_of_fit_damping_and_vtol():
    with pytest.raises(InputError, match="zeta 0.5"):
        ei(9.2, 0.5)
    with pytest.raises(InputError, match="vtol"):
        ei(9.2, 0.02, vtol=0.0)


def test_design_for_l3_interpolates_and_clamps():
    t = CAL1D.lift
    assert design_for_l3(t, t.l3_m[0]) == (t.omega_rad_s[0], t.zeta[0])
    assert design_for_l3(t, 1.0) == (t.omega_rad_s[0], t.zeta[0])
    assert design_for_l3(t, 99.0) == (t.omega_rad_s[-1], t.zeta[-1])
    mid = 0.5 * (t.l3_m[0] + t.l3_m[1])
    w, z = design_for_l3(t, mid)
    assert w == pytest.approx(0.5 * (t.omega_rad_s[0] + t.omega_rad_s[1]))
    assert z == pytest.approx(0.5 * (t.zeta[0] + t.zeta[1]))
    with pytest.raises(InputError, match="l3"):
        design_for_l3(t, math.nan)


# -- AxisShaper: the implementation at 100 Hz ---------------------------------------------------


def tv(initial: float = 0.0, table: ShaperTable = CAL.lift) -> AxisShaper:
    return AxisShaper("tvzv", RATE, table=table, fixed=FIXED, initial=initial)


@pytest.mark.parametrize("l3", [8.75, 11.0, 15.07, 19.0, 22.65])
def test_tvzv_implementation_residual_at_its_own_mode(l3):
    """The impulses the ring buffer actually applies (interpolation splits the delayed impulse
    over two ticks) leave < 0.5 % at the table's mode for this l3."""
    omega, zeta = design_for_l3(CAL.lift, l3)
    amps, times = step_impulses(tv(), l3)
    assert residual_vibration(amps, times, omega, zeta) < 0.005


@pytest.mark.parametrize("kind", ["zv", "zvd", "ei"])
def test_fixed_implementation_residual(kind):
    amps, times = step_impulses(AxisShaper(kind, RATE, fixed=FIXED), 15.0)
    v = residual_vibration(amps, times, *FIXED)
    assert v < 0.005 if kind != "ei" else v == pytest.approx(0.05, abs=0.002)


def test_delay_is_interpolated_not_rounded():
    s = AxisShaper("zv", RATE, fixed=FIXED)
    (a1, a2), (_, dt2) = zv(*FIXED)
    x = dt2 * RATE
    i, f = int(x), x - int(x)
    assert 0.05 < f < 0.95  # 34.16 ticks: a rounded delay would not show the fraction
    ys = [s.step(1.0, 0.0) for _ in range(i + 2)]  # step at tick 1 (history holds 0)
    assert ys[i - 1] == pytest.approx(a1, abs=1e-15)  # tick i: read point between samples 0 and 1
    assert ys[i] == pytest.approx(a1 + a2 * (1 - f), rel=1e-12)
    assert ys[i + 1] == pytest.approx(1.0, abs=1e-15)


@pytest.mark.parametrize("kind", ["none", "zv", "zvd", "ei", "tvzv"])
def test_starts_filled_with_the_current_command(kind):
    s = AxisShaper(kind, RATE, table=CAL.lift, fixed=FIXED, initial=0.7)
    assert s.step(0.7, 12.0) == 0.7  # at once, not ramping up from zeros
    assert all(s.step(0.7, 12.0) == pytest.approx(0.7, abs=1e-15) for _ in range(300))


@settings(max_examples=30, deadline=None)
@given(u0=st.floats(-1e-3, 1e-3), l3a=st.floats(8.0, 24.0), l3b=st.floats(8.0, 24.0))
def test_tvzv_amplitudes_sum_to_one_and_constant_passes_unchanged(u0, l3a, l3b):
    s = tv(initial=u0)
    for l3 in np.linspace(l3a, l3b, 150):  # l3 changing while the command is constant
        y = s.step(u0, float(l3))
        assert sum(s.amplitudes) == 1.0
        assert y == pytest.approx(u0, abs=1e-15 + 1e-15 * abs(u0))


def move(n_ramp=40, n_hold=150, n_total=500, top=4e-4):
    """A flow demand: ramp up (the rate limit of U), hold, ramp down, rest."""
    up = [top * k / n_ramp for k in range(n_ramp)]
    down = [top * (1 - k / n_ramp) for k in range(n_ramp)]
    u = up + [top] * n_hold + down
    return u + [0.0] * (n_total - len(u))


def read_points(shaper: AxisShaper, us, l3s):
    ys, reads = [], []
    for k, (u, l3) in enumerate(zip(us, l3s), 1):
        ys.append(shaper.step(u, l3))
        reads.append(k * DT - shaper.delay_s)
    return ys, reads


def test_boom_extending_while_moving_is_smooth():
    """Telescope at 0.25 m/s from retracted to full during a lift move: dT2 follows l3 (0.20 s
    -> 0.58 s), the read point only moves forward, and the output steps no more than the input."""
    us = move()
    l3s = [min(22.65, 8.75 + 0.25 * k * DT) for k in range(len(us))]
    s = tv()
    ys, reads = read_points(s, us, l3s)
    assert all(b >= a - 1e-12 for a, b in zip(reads, reads[1:]))
    du = max(abs(b - a) for a, b in zip(us, us[1:]))
    assert max(abs(b - a) for a, b in zip(ys, ys[1:])) <= 1.01 * du
    _, (_, dt2) = zv(*design_for_l3(CAL.lift, l3s[-1]))
    assert s.delay_s == pytest.approx(dt2, rel=1e-12)  # the limiter never bit at this speed


def test_l3_jump_never_replays_old_commands():
    """A step of l3 (e.g. a sensor jump) asks dT2 to grow by 0.38 s at once: the read point must
    stall, not jump back; the way back down must not skip ahead by more than a tick per tick."""
    us = move()
    l3s = [8.75] * 100 + [22.65] * 150 + [8.75] * 250
    s = tv()
    ys, reads = read_points(s, us, l3s)
    steps = [b - a for a, b in zip(reads, reads[1:])]
    assert min(steps) >= -1e-12 and max(steps) <= 2 * DT + 1e-12
    du = max(abs(b - a) for a, b in zip(us, us[1:]))
    assert max(abs(b - a) for a, b in zip(ys, ys[1:])) <= 2.0 * du
    assert s.delay_s == pytest.approx(zv(*design_for_l3(CAL.lift, 8.75))[1][-1])


@pytest.mark.parametrize(
    "kind,l3_rate", [("zv", 0.0), ("zvd", 0.0), ("ei", 0.0), ("tvzv", 0.0), ("tvzv", 0.25), ("tvzv", -0.25)]
)
def test_stop_reaches_exact_zero_within_the_delay(kind, l3_rate):
    us = move()
    stop = next(k for k in range(1, len(us)) if us[k] == 0.0 and us[k - 1] > 0.0)
    l3_0 = 15.0 if l3_rate == 0.0 else (8.75 if l3_rate > 0 else 22.65)
    l3s = [l3_0 + l3_rate * k * DT for k in range(len(us))]
    s = AxisShaper(kind, RATE, table=CAL.lift, fixed=FIXED)
    ys, delays = [], []
    for u, l3 in zip(us, l3s):
        ys.append(s.step(u, l3))
        delays.append(s.delay_s)
    t_stop = stop * DT
    first_zero = next(k for k in range(stop, len(ys)) if all(y == 0.0 for y in ys[k:]))
    # zero at every tick at or after t_stop + the delay applied at that tick ...
    assert all(ys[k] == 0.0 for k in range(stop, len(ys)) if k * DT >= t_stop + delays[k] - 1e-12)
    # ... and not long before it (the last impulse really carries the old command until then)
    assert first_zero * DT > t_stop + delays[first_zero] - DT - 1e-12
    assert (
        delays[first_zero]
        <= SHAPERS[kind].function(*(FIXED if kind != "tvzv" else design_for_l3(CAL.lift, l3s[first_zero])))[1][-1]
        + 1e-12
    )


def test_bypass_is_immediate_and_refills_history():
    s = tv()
    us = move()
    for k in range(100):
        s.step(us[k], 15.0)
    assert s.bypass(0.0) == 0.0  # e-stop mid-move: zero at once, no shaped tail
    assert all(s.step(0.0, 15.0) == 0.0 for _ in range(200))
    s.step(3e-4, 15.0)
    assert s.bypass(2e-4) == 2e-4
    assert s.step(2e-4, 15.0) == 2e-4  # back from e-stop at the same command: no jump


def test_set_kind_is_bumpless_and_keeps_history():
    us = [1e-4 * math.sin(0.02 * k) for k in range(1200)]  # a smoothly varying demand
    s = AxisShaper("none", RATE, table=CAL.lift, fixed=FIXED)
    plan = {100: "zv", 250: "zvd", 400: "none", 550: "tvzv", 800: "ei", 1000: "zv"}
    ys, kinds = [], []
    for k, u in enumerate(us):
        if k in plan:
            s.set_kind(plan[k])
        ys.append(s.step(u, 12.0))
        kinds.append(s.kind)
    du = max(abs(b - a) for a, b in zip(us, us[1:]))
    assert max(abs(b - a) for a, b in zip(ys, ys[1:])) <= 2.0 * du  # read points move <= 2 ticks
    assert kinds[-1] == "zv" and set(kinds) == {"none", "zv", "zvd", "ei", "tvzv"}
    assert s.delay_s == pytest.approx(zv(*FIXED)[1][-1])


def test_switch_at_rest_takes_effect_at_once():
    """While the history is one constant (at rest since creation or an e-stop) nothing can jump,
    so a switch needs no transition: the controller's none -> tvzv at start-up is live at once."""
    s = AxisShaper("none", RATE, table=CAL.lift, fixed=FIXED)
    s.set_kind("tvzv")
    assert s.step(0.0, 15.07) == 0.0
    assert s.kind == "tvzv" and s.delay_s == zv(*design_for_l3(CAL.lift, 15.07))[1][-1]
    s.step(1e-4, 15.07)  # moving: the next switch goes through the bumpless transition
    s.set_kind("zvd")
    s.step(1e-4, 15.07)
    assert s.kind == "tvzv" and s.delay_s < zv(*design_for_l3(CAL.lift, 15.07))[1][-1]
    s.bypass(0.0)  # e-stop: history constant again, the pending switch completes
    assert s.kind == "zvd" and s.delay_s == zvd(*FIXED)[1][-1]


def test_history_sized_once_for_the_longest_delay():
    s = tv(table=CAL1D.lift)
    longest = max(max_zv_delay(CAL1D.lift), zvd(*FIXED)[1][-1])
    assert longest == pytest.approx(
        zv(CAL1D.lift.omega_rad_s[-1], CAL1D.lift.zeta[-1])[1], rel=1e-2
    ) or longest == pytest.approx(zvd(*FIXED)[1][-1])
    assert longest * RATE + 1 < s.history_len <= longest * RATE * 1.01 + 4
    buf = s._buf
    for l3 in np.linspace(8.75, 22.65, 500):
        s.step(1e-4, float(l3))
    s.set_kind("ei")
    assert s._buf is buf and len(buf) == s.history_len  # no reallocation in step or set_kind
    s.set_kind("zvd", fixed=(1.0, 0.02))  # a slower mode than planned for: grows, keeps history
    assert s.history_len > 2 * math.pi * RATE
    assert s.step(1e-4, 15.0) == pytest.approx(1e-4, abs=1e-18)


def test_lift_and_slew_each_shaped_with_their_own_mode():
    lift, slew = tv(table=CAL1D.lift), tv(table=CAL1D.slew)
    l3 = CAL1D.lift.l3_m[1]
    assert CAL1D.slew.l3_m[1] == l3
    lift.step(0.0, l3)
    slew.step(0.0, l3)
    assert (lift.omega_n, slew.omega_n) == (CAL1D.lift.omega_rad_s[1], CAL1D.slew.omega_rad_s[1])
    assert slew.delay_s != lift.delay_s or slew.design_delay_s > lift.design_delay_s


def test_step_returns_plain_floats():
    s = tv()
    y = s.step(np.float64(1e-4), np.float64(12.0))
    assert type(y) is float and type(s.delay_s) is float and type(s.omega_n) is float


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(kind="zvq"), "kind 'zvq'"),
        (dict(kind="zv"), "needs fixed"),
        (dict(kind="tvzv"), "needs the calibration table"),
        (dict(kind="zv", fixed=(9.2, 1.0)), "zeta"),
        (dict(kind="zv", fixed=(0.0, 0.02)), "omega"),
        (dict(kind="none", rate_hz=0.0), "rate"),
    ],
)
def test_bad_shaper_setup_is_a_clear_error(kwargs, match):
    kwargs.setdefault("rate_hz", RATE)
    with pytest.raises(InputError, match=match):
        AxisShaper(kwargs.pop("kind"), kwargs.pop("rate_hz"), **kwargs)


def test_refused_switch_changes_nothing():
    s = AxisShaper("zv", RATE, fixed=FIXED)
    with pytest.raises(InputError, match="zeta 0.6"):
        s.set_kind("ei", fixed=(9.2, 0.6))  # beyond the EI fit
    assert s.kind == "zv" and s.omega_n == FIXED[0]
    s.set_kind("zvd")
    s.step(0.0, 15.0)
    assert s.amplitudes == pytest.approx(zvd(*FIXED)[0])


def test_non_finite_command_is_refused():
    s = tv()
    with pytest.raises(InputError, match="not finite"):
        s.step(math.nan, 12.0)


# -- the command line ---------------------------------------------------------------------------


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "awp_console", "shaper", *args], capture_output=True, text=True, timeout=60
    )


def test_cli_fixed_and_calibrated_json():
    r = cli("--kind", "zvd", "--omega", "9.2", "--zeta", "0.026", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    amps, times = zvd(9.2, 0.026)
    assert out["amplitudes"] == pytest.approx(amps) and out["times_s"] == pytest.approx(times)
    assert out["kind"] == "zvd" and out["residual_vibration"] < 1e-9
    r = cli("--kind", "tvzv", "--l3", "19", "--axis", "slew", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    kg = MACHINE.controller.payload_kg  # default load: the controller's assumed payload
    omega, zeta = design_for_l3(CAL.slew, 19.0, kg)
    assert (out["omega_rad_s"], out["zeta"]) == pytest.approx((omega, zeta))
    assert out["times_s"] == pytest.approx(zv(omega, zeta)[1]) and out["l3_m"] == 19.0
    assert out["payload_kg"] == kg and out["axis"] == "slew" and "band_v10pct_rad_s" in out
    r = cli("--kind", "tvzv", "--l3", "19", "--axis", "slew", "--payload-kg", "0", "--json")
    empty = json.loads(r.stdout)
    assert empty["payload_kg"] == 0.0
    assert empty["omega_rad_s"] == pytest.approx(design_for_l3(CAL.slew, 19.0, 0.0)[0])
    assert empty["omega_rad_s"] > 1.1 * out["omega_rad_s"]  # an empty basket: a stiffer mode
    r = cli("--kind", "ei", "--omega", "5", "--zeta", "0.02")
    assert r.returncode == 0 and "residual vibration" in r.stdout


@pytest.mark.parametrize(
    "args,match",
    [
        (("--kind", "zv", "--omega", "9.2", "--zeta", "1.0"), "zeta"),
        (("--kind", "zv", "--omega", "0", "--zeta", "0.02"), "omega"),
        (
            (
                "--kind",
                "tvzv",
            ),
            "--l3",
        ),
        (("--kind", "zvd", "--omega", "9.2"), "--zeta"),
        (("--kind", "zv", "--l3", "12", "--omega", "9.2"), "not both"),
        (("--kind", "tvzv", "--l3", "12", "--machine", "no_such_machine"), "no_such_machine"),
        (("--kind", "zv", "--omega", "9.2", "--zeta", "0.02", "--payload-kg", "50"), "--payload-kg needs --l3"),
        (("--kind", "tvzv", "--l3", "12", "--payload-kg", "-5"), "--payload-kg -5"),
        (
            (
                "--kind",
                "bogus",
            ),
            "invalid choice",
        ),
    ],
)
def test_cli_bad_arguments_one_line(args, match):
    r = cli(*args)
    assert r.returncode != 0
    assert match in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", ["zv", "zvd", "ei", "tvzv"])
def test_first_move_right_after_a_switch_at_rest_is_fully_shaped(kind):
    """A move that starts on the first tick after set_kind (or after creation) must be shaped
    at once: the history behind it is constant, so the delay may take its design value."""
    s = AxisShaper("none", 100.0, table=CAL.lift, fixed=(9.2, 0.026))
    for _ in range(5):
        s.step(0.0, 15.0)
    s.set_kind(kind)
    s.step(1.0, 15.0)
    assert s.delay_s == pytest.approx(s.design_delay_s) and s.delay_s > 0.1
    fresh = AxisShaper(kind, 100.0, table=CAL.lift, fixed=(9.2, 0.026))
    y = fresh.step(1.0, 15.0)
    assert fresh.delay_s == pytest.approx(fresh.design_delay_s) and y < 0.7


# -- eq. 14 extended: f(l3, m_payload) ---------------------------------------------------------

GRID = ShaperTable(
    l3_m=(10.0, 15.0, 20.0),
    payload_kg=(0.0, 200.0),
    omega_rad_s=((16.0, 11.0, 8.0), (14.0, 9.0, 6.0)),
    zeta=((0.04, 0.03, 0.02), (0.036, 0.026, 0.018)),
)


def test_bilinear_at_known_points_and_clamped():
    for i, l3 in enumerate(GRID.l3_m):
        for j, kg in enumerate(GRID.payload_kg):
            assert design_for_l3(GRID, l3, kg) == (GRID.omega_rad_s[j][i], GRID.zeta[j][i])  # exact
    w, z = design_for_l3(GRID, 12.5, 100.0)  # the middle of a cell: the mean of its 4 corners
    assert w == pytest.approx((16.0 + 11.0 + 14.0 + 9.0) / 4) and z == pytest.approx((0.04 + 0.03 + 0.036 + 0.026) / 4)
    assert design_for_l3(GRID, 15.0, 50.0) == pytest.approx((11.0 - 0.25 * 2.0, 0.03 - 0.25 * 0.004))
    assert design_for_l3(GRID, 17.5, 200.0) == pytest.approx((7.5, 0.022))
    assert design_for_l3(GRID, 5.0, -10.0) == (16.0, 0.04)  # clamped at every edge
    assert design_for_l3(GRID, 30.0, 1e4) == (6.0, 0.018)
    assert design_for_l3(GRID, 30.0, 100.0) == pytest.approx((7.0, 0.019))
    assert design_for_l3(GRID, 15.0) == (11.0, 0.03)  # no payload: the first row
    with pytest.raises(InputError, match="payload"):
        design_for_l3(GRID, 15.0, math.nan)


def test_table_without_payload_axis_is_the_same_at_every_load():
    t1 = CAL1D.lift
    rows = ShaperTable(t1.l3_m, (t1.omega_rad_s, t1.omega_rad_s), (t1.zeta, t1.zeta), payload_kg=(0.0, 227.0))
    for l3 in (8.0, 9.3, 15.07, 22.65, 30.0):
        for kg in (0.0, 100.0, 300.0):
            assert design_for_l3(t1, l3, kg) == design_for_l3(t1, l3) == pytest.approx(design_for_l3(rows, l3, kg))
    assert max_zv_delay(t1) == pytest.approx(max_zv_delay(rows))


def test_longest_delay_over_the_whole_2d_table():
    longest = max_zv_delay(GRID)
    assert longest == pytest.approx(zv(6.0, 0.018)[1][-1], rel=1e-12)  # the longest, heaviest corner
    s = AxisShaper("tvzv", RATE, table=GRID)
    assert longest * RATE + 1 < s.history_len <= longest * RATE * 1.01 + 4
    buf = s._buf
    for kg in (0.0, 200.0, 500.0):
        for l3 in (10.0, 20.0, 25.0):
            s.step(1e-4, l3, kg)
    assert s._buf is buf  # never reallocated in the tick
    assert s.design_delay_s == pytest.approx(longest)


@pytest.mark.parametrize("l3,kg", [(8.75, 0.0), (11.0, 50.0), (15.07, 113.5), (19.0, 227.0), (22.65, 272.0)])
def test_tvzv_with_payload_residual_at_its_own_mode(l3, kg):
    """The applied impulses leave < 0.5 % at the table's mode for this (l3, payload), and they
    sum to 1."""
    omega, zeta = design_for_l3(CAL.lift, l3, kg)
    s = tv()
    run(s, [0.0] * 200, [l3] * 200)
    ys = [0.0] + [s.step(1.0, l3, kg) for _ in range(300)]
    amps = [b - a for a, b in zip(ys, ys[1:])]
    assert sum(s.amplitudes) == 1.0 and sum(amps) == pytest.approx(1.0, abs=1e-12)
    assert (s.omega_n, s.zeta, s.payload_kg) == (omega, zeta, kg)
    assert residual_vibration(amps, [k * DT for k in range(300)], omega, zeta) < 0.005


def test_payload_none_keeps_the_previous_one():
    s = tv()
    assert s.payload_kg == CAL.lift.payload_axis[0]  # before any reading: the first row
    s.step(0.0, 15.0)
    assert s.omega_n == design_for_l3(CAL.lift, 15.0)[0]
    s.step(0.0, 15.0, 227.0)
    heavy = s.omega_n
    assert heavy == design_for_l3(CAL.lift, 15.0, 227.0)[0] < 0.9 * design_for_l3(CAL.lift, 15.0, 0.0)[0]
    s.step(0.0, 15.0)
    s.step(0.0, 15.0, math.nan)
    assert s.payload_kg == 227.0 and s.omega_n == heavy
    s.step(0.0, math.nan, 0.0)  # no l3 this tick: the previous length, the new load
    assert s.omega_n == design_for_l3(CAL.lift, 15.0, 0.0)[0]
    assert AxisShaper("tvzv", RATE, table=CAL.lift, payload_kg=100.0).payload_kg == 100.0
    with pytest.raises(InputError, match="payload"):
        AxisShaper("tvzv", RATE, table=CAL.lift, payload_kg=math.inf)


def test_controller_passes_its_payload_to_both_shapers():
    from awp_console.experiments.shaping import start_joints, twin_loop

    for kg in (0.0, 227.0):
        loop = twin_loop(MACHINE, start_joints(MACHINE, 15.0, 0.0), kg)
        loop.controller.set_shaper("tvzv")
        loop.run(2.0)  # the load cell's low-pass (1 s) settles near the basket load
        ctrl = loop.controller
        assert ctrl.payload_kg == pytest.approx(kg, abs=5.0)
        l3 = ctrl.status.joints.l3
        for axis in ("lift", "slew"):
            sh = ctrl.shapers[axis]
            assert sh.payload_kg == ctrl.payload_kg
            el = ctrl.status.joints.theta2 + math.pi / 2  # and its measured elevation
            assert sh.elevation_rad == pytest.approx(el, abs=5e-4)
            assert ctrl.status.omega_n[axis] == pytest.approx(
                design_for_l3(getattr(CAL, axis), l3, ctrl.payload_kg, el)[0], rel=1e-4
            )
