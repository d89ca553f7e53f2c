"""Console state without a browser: arbitration, deadman/heartbeat, joystick mapping, geometry, plots."""

import asyncio
import contextlib
import math
import socket
import threading
import time

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.console import geometry as geo
from awp_console.console.arbitration import Access, Arbiter
from awp_console.console.joystick import Stick, deflection, stick_axes
from awp_console.console.plots import Ring, marker, spectrum
from awp_console.control.kinematics import Joints, Kinematics
from awp_console.errors import InputError
from awp_console.training.scenarios import EdgeFollow, VibrationTest, load_building

T = 0.5  # deadman timeout of the machine file


def held(arb: Arbiter, cid: int, t0: float, t1: float, dt: float = 0.1) -> None:
    t = t0
    while t <= t1 + 1e-9:
        arb.enable_hold(cid, t)
        t += dt


def test_only_one_client_holds_control_and_others_see_who():
    arb = Arbiter(Access(), T)
    arb.connect(1, "alice")
    arb.connect(2, "bob")
    assert arb.request(1) == (True, "you hold control")
    ok, msg = arb.request(2)
    assert not ok and "alice holds control" in msg
    arb.disconnect(1)  # closing the tab frees control
    assert arb.holder is None and arb.request(2)[0]


def test_remote_host_is_read_only_without_pin_and_needs_the_pin_with_one():
    arb = Arbiter(Access.for_host("0.0.0.0", None, False), T)
    arb.connect(1)
    assert not arb.request(1)[0] and arb.access.read_only
    arb = Arbiter(Access.for_host("0.0.0.0", "4711", False), T)
    arb.connect(1)
    assert arb.request(1, "1234") == (False, "wrong PIN")
    assert arb.request(1, "4711")[0]
    mon = Arbiter(Access.for_host("127.0.0.1", "4711", True), T)
    mon.connect(1)
    assert not mon.request(1, "4711")[0]


def test_enable_needs_holding_and_times_out_without_heartbeat():
    arb = Arbiter(Access(), T)
    arb.connect(1)
    arb.connect(2)
    arb.request(1)
    assert not arb.update(0.0, True).enabled
    held(arb, 2, 0.0, 1.0)  # a watcher's holds count for nothing
    assert not arb.update(1.0, True).enabled
    held(arb, 1, 1.0, 2.0)
    assert arb.update(2.0, True).enabled
    assert arb.update(2.0 + T - 0.01, False).enabled  # deflected sticks keep running while held
    st = arb.update(2.0 + T + 0.01, False)  # no hold event for > 0.5 s
    assert not st.enabled and "heartbeat" in st.reason
    arb.enable_hold(1, 3.0)  # the stream resumes with the sticks deflected: no restart
    assert arb.update(3.0, False).reason == "centre the sticks to engage"
    assert arb.update(3.05, True).enabled


def test_releasing_enable_stops_at_once():
    arb = Arbiter(Access(), T)
    arb.connect(1)
    arb.request(1)
    held(arb, 1, 0.0, 0.3)
    assert arb.update(0.3, True).enabled
    arb.enable_release(1, 0.31)
    assert arb.update(0.32, True).reason == "enable released"


def test_trigger_drag_is_an_enable_and_a_heartbeat():
    arb = Arbiter(Access(), T)
    arb.connect(1)
    arb.request(1)
    arb.stick_event(1, 0.0, trigger=True)
    assert arb.update(0.1, True).enabled
    arb.stick_event(1, 0.4, trigger=True)
    assert arb.update(0.8, False).enabled
    assert not arb.update(0.95, False).enabled


def test_estop_latches_until_the_holder_resets():
    arb = Arbiter(Access(), T)
    arb.connect(1)
    arb.connect(2)
    arb.request(1)
    held(arb, 1, 0.0, 0.2)
    arb.estop(2)  # any browser may stop the machine
    held(arb, 1, 0.3, 1.0)
    assert "e-stop latched" in arb.update(1.0, True).reason
    assert not arb.reset(2)[0]
    assert arb.reset(1)[0]
    held(arb, 1, 1.1, 1.2)
    assert arb.update(1.2, True).enabled


def test_stick_spring_return_and_clamp():
    s = Stick("left")
    s.drag("start", 7, (0.5, 0.5), 0.0)
    s.drag("update", 7, (0.5 + 0.04, 0.5 - 0.5), 0.1)  # far up: clamped to the unit disc
    x, y = s.value
    assert math.hypot(x, y) == pytest.approx(1.0) and y > 0.99
    s.drag("update", 8, (0.1, 0.1), 0.2)  # another client's update is ignored
    assert s.value == (x, y)
    s.drag("end", 7, (0.0, 0.0), 0.3)
    assert s.value == (0.0, 0.0) and not s.active
    with pytest.raises(InputError, match="finite"):
        deflection((0.5, 0.5), (float("nan"), 0.5))


def test_stick_mapping_both_modes():
    # left stick right and up; right stick up
    assert stick_axes((1.0, 0.5), (0.0, 1.0), "open_loop") == (-1.0, 0.5, 1.0, -0.0)
    assert stick_axes((1.0, 0.5), (0.0, 1.0), "cartesian") == (0.5, -1.0, 1.0, -0.0)
    vx = stick_axes((0.0, 0.55), (0.0, 0.0), "cartesian", deadband=0.1)[0]
    assert vx == pytest.approx(0.5)
    with pytest.raises(InputError, match="mode"):
        stick_axes((0, 0), (0, 0), "joint")


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def test_drawn_boom_and_cylinder_match_the_kinematics(machine):
    kin = Kinematics(machine)
    lm = machine.geometry.lift_mount
    for t1, t2, l3 in ((0.3, -1.2, 12.0), (-2.0, -0.4, 22.0), (1.0, -1.75, 8.75)):
        j = Joints(t1, t2, l3, 0.0)
        p = kin.fk(j)
        assert np.allclose(geo.boom_pose(machine.geometry.L_O0O1_m, t1, t2, l3).tip, (p.x, p.y, p.z), atol=1e-9)
        a, b = geo.lift_pins(
            machine.geometry.L_O0O1_m,
            t1,
            t2,
            lm.L_AO1_m,
            lm.L_BO1_m,
            math.radians(lm.angle_O0O1A_deg),
            math.radians(lm.angle_BO1O3_deg),
        )
        assert np.linalg.norm(b - a) == pytest.approx(kin.l_ab(t2), abs=1e-9)


def test_sections_nest_and_bend_to_the_given_tip_deflection(machine):
    lengths = tuple(s.length_m for s in machine.plant.boom.sections)
    l3_min = machine.geometry.l3_retracted_m
    for l3 in (l3_min, 15.0, machine.limits.joints.l3_m.max):
        spans = geo.section_spans(lengths, l3_min, l3)
        assert spans[-1][1] == pytest.approx(l3)
        for (_, b0), (a1, b1) in zip(spans, spans[1:]):
            assert a1 < b0 < b1  # the inner section slides inside the outer with overlap
    pose = geo.boom_pose(0.5, 0.0, -math.pi / 2, 20.0)
    d = np.array([0.0, 0.0, -0.5])
    pos, q, sc, col = geo.boom_instances(pose, lengths, l3_min, d)
    assert pos.shape == (18, 3) and sc.shape == (18, 3) and np.allclose(np.linalg.norm(q, axis=1), 1)
    assert pos[-1][2] < -0.4  # last segment near the tip sags by almost the full deflection
    assert abs(pos[0][2]) < 0.01  # root barely moves


def test_spectrum_finds_the_mode_and_marker_marks_it():
    rate = 200.0
    t = np.arange(2000) / rate
    x = 0.3 * np.sin(9.2 * t)
    omega, amp = spectrum(x, rate)
    i = int(np.argmax(amp[:, 0]))
    assert omega[i] == pytest.approx(9.2, abs=2 * np.pi * rate / 2000)
    assert amp[i, 0] == pytest.approx(0.3, rel=0.2)
    m = marker(omega, 9.2, 1.0)
    assert m.max() == 1.0 and np.count_nonzero(m) == 1


def test_ring_window_keeps_the_last_seconds_and_decimates():
    r = Ring(300, 1)
    for k in range(1000):
        r.append(k * 0.01, (float(k),))
    t, v = r.window(9.99, window_s=2.0, points=50)
    assert t[0] >= -2.0 and t[-1] <= 0 and len(t) <= 50
    assert v[-1, 0] >= 990


def test_edge_follow_scores_max_rms_time_and_residual():
    b = load_building()
    ef = EdgeFollow(b)
    path = b.edge_path
    t = 0.0
    ef.update(t, path[0], 0.0)
    assert ef.state == "running"
    for k in range(1, 101):  # move along the first edge 0.05 m off it
        t += 0.1
        p = path[0] + (path[1] - path[0]) * k / 100 + np.array([0.0, 0.05, 0.0])
        ef.update(t, p, 0.0)
    ef.update(t, path[-1], 0.0)
    assert ef.state == "settling"
    while ef.state != "done":
        t += 0.01
        ef.update(t, path[-1], 0.2)
    s = ef.score
    assert s.max_error_m == pytest.approx(0.05, abs=1e-9) and s.time_s == pytest.approx(10.0)
    assert s.residual_rms_mps2 == pytest.approx(0.2)


def test_vibration_test_script_moves_then_stops_and_records():
    vt = VibrationTest("zv", move_s=1.0, settle_s=2.0)
    t, done = 0.0, False
    while not done:
        sticks = vt.sticks(t)
        assert sticks[1] == (1.0 if t < 1.0 else 0.0)
        done = vt.update(t, 0.1)
        t += 0.01
    assert vt.result["rms_mps2"] == pytest.approx(0.1)


def test_a_trigger_drag_start_engages_even_if_the_first_update_beats_the_tick():
    arb = Arbiter(Access(), T)
    arb.connect(1)
    arb.request(1)
    arb.stick_event(1, 0.0, trigger=True, sticks_neutral=True)  # drag start, knob centred
    arb.stick_event(1, 0.02, trigger=True)  # first update, already deflected
    assert arb.update(0.03, False).enabled
    arb.estop(1)
    arb.stick_event(1, 0.05, trigger=True, sticks_neutral=True)
    assert not arb.update(0.06, True).enabled


# -- the ground-control jog panel (hold-to-run buttons) -------------------------------------
from awp_console.console.joystick import Jog, combine, jog_label  # noqa: E402


def jog_stream(jog: Jog, arb: Arbiter, cid: int, axis: int, sign: int, t0: float, t1: float, dt: float = 0.1):
    """Hold events as the app forwards them: lost presses are no heartbeat."""
    t = t0
    while t <= t1 + 1e-9:
        res = jog.hold(cid, axis, sign, t)
        if res != "lost":
            arb.jog_hold(cid, t, fresh=res == "fresh", others_neutral=jog.running(t) == [(axis, sign)])
        t += dt


def jog_setup():
    arb = Arbiter(Access(), T)
    arb.connect(1)
    arb.connect(2)
    arb.request(1)
    return Jog(T, level=0.6), arb


def test_jog_is_hold_to_run_and_release_stops():
    jog, arb = jog_setup()
    jog_stream(jog, arb, 1, 1, +1, 0.0, 0.0)  # the first hold event (pointer down)
    assert arb.update(0.01, False).enabled  # a fresh press engages at once
    assert jog.sticks(0.01) == (0.0, 0.6, 0.0, 0.0)  # lift up at the jog level
    jog_stream(jog, arb, 1, 1, +1, 0.1, 2.0)
    assert arb.update(2.05, False).enabled and jog.sticks(2.05)[1] == 0.6
    jog.release(1, 1, +1)
    arb.jog_release(1, 2.1, any_left=jog.pressed())
    st = arb.update(2.11, True)
    assert not st.enabled and st.reason == "enable released" and jog.sticks(2.11) == (0.0,) * 4


def test_jog_heartbeat_lost_after_the_timeout_and_a_resumed_stream_never_restarts():
    jog, arb = jog_setup()
    jog_stream(jog, arb, 1, 0, -1, 0.0, 1.0)
    assert arb.update(1.0, False).enabled and jog.sticks(1.0) == (-0.6, 0.0, 0.0, 0.0)
    assert arb.update(1.0 + T - 0.01, False).enabled  # within the deadman
    st = arb.update(1.0 + T + 0.01, False)  # no hold event for > 0.5 s (frozen renderer)
    assert not st.enabled and "heartbeat" in st.reason and jog.sticks(1.0 + T + 0.01) == (0.0,) * 4
    jog_stream(jog, arb, 1, 0, -1, 2.0, 3.0)  # the stream resumes, the button still down
    assert jog.lost() and jog.sticks(3.0) == (0.0,) * 4
    assert "heartbeat" in arb.update(3.0, True).reason  # still stopped, says why
    jog.release(1, 0, -1)
    arb.jog_release(1, 3.1, any_left=jog.pressed())
    assert arb.update(3.15, True).reason == "enable released"
    jog_stream(jog, arb, 1, 0, -1, 3.2, 3.5)  # release and press again: runs
    assert arb.update(3.5, False).enabled


def test_a_watchers_jog_does_nothing():
    jog, arb = jog_setup()
    arb.jog_hold(2, 0.0, fresh=True, others_neutral=True)  # the app also drops it; the arbiter too
    assert not arb.update(0.05, True).enabled
    st = arb.update(0.05, True)
    assert st.reason == "enable released"


def test_jog_estop_latches_and_a_held_button_needs_a_new_press_after_reset():
    jog, arb = jog_setup()
    jog_stream(jog, arb, 1, 2, +1, 0.0, 0.5)
    arb.estop(2)  # any browser may stop
    jog_stream(jog, arb, 1, 2, +1, 0.6, 1.5)
    assert "e-stop" in arb.update(1.5, False).reason
    assert not arb.reset(2)[0] and arb.reset(1)[0]
    jog_stream(jog, arb, 1, 2, +1, 1.6, 2.0)  # still held through the reset
    assert arb.update(2.0, False).reason == "centre the sticks to engage"
    jog.release(1, 2, +1)
    arb.jog_release(1, 2.05)
    jog_stream(jog, arb, 1, 2, +1, 2.1, 2.3)
    assert arb.update(2.3, False).enabled


def test_jog_second_button_keeps_running_and_mode_switch_invalidates():
    jog, arb = jog_setup()
    jog_stream(jog, arb, 1, 1, +1, 0.0, 0.3)
    jog_stream(jog, arb, 1, 2, +1, 0.3, 0.6)  # a second finger: not a fresh engage, but runs
    jog.hold(1, 1, +1, 0.6)
    assert jog.sticks(0.6) == (0.0, 0.6, 0.6, 0.0)
    jog.release(1, 1, +1)
    arb.jog_release(1, 0.65, any_left=jog.pressed())
    assert arb.update(0.65, False).enabled  # the other button still runs
    jog.invalidate()  # mode switch: the buttons change meaning
    assert jog.sticks(0.7) == (0.0,) * 4 and jog.hold(1, 2, +1, 0.7) == "lost"


def test_jog_labels_by_mode_and_combine_clamps():
    assert jog_label("open_loop", 1, +1) == "lift up" and jog_label("open_loop", 3, -1) == "basket yaw right"
    assert jog_label("cartesian", 0, +1) == "+x forward" and jog_label("cartesian", 2, -1) == "-z down"
    with pytest.raises(InputError, match="mode"):
        jog_label("joint", 0, 1)
    with pytest.raises(InputError, match="axis"):
        Jog(T).hold(1, 4, 1, 0.0)
    assert combine((0.8, 0.0, -0.5, 0.0), (0.6, 0.0, -0.6, 0.0)) == (1.0, 0.0, -1.0, 0.0)


def test_display_rate_backs_off_while_the_server_event_loop_lags():
    """The input channel shares the web server's event loop with the display: a lagging loop
    halves the display rate even when the page keeps up, and it comes back once the loop is quick."""
    from awp_console.console.display import AdaptiveRate

    r = AdaptiveRate(30.0)
    t = 0.0
    while t < 3.0:
        r.update(0.01, t, lag_s=0.2)
        t += 0.1
    assert r.hz <= 7.5
    while t < 20.0:
        r.update(0.01, t, lag_s=0.005)
        t += 0.1
    assert r.hz == 30.0


@contextlib.contextmanager
def lag_on_a_loop(lag):
    """``lag`` started on an asyncio loop running in its own thread; yields the loop."""
    loop = asyncio.new_event_loop()
    th = threading.Thread(target=loop.run_forever, daemon=True)
    th.start()
    try:
        lag.start(loop)
        yield loop
    finally:
        lag.stop()
        loop.call_soon_threadsafe(loop.stop)
        th.join(2)


def test_event_loop_lag_probe_measures_a_blocked_loop():
    from awp_console.console.loop_lag import LoopLag

    lag = LoopLag()
    with lag_on_a_loop(lag) as loop:
        time.sleep(0.3)
        quiet = lag.recent_max(time.monotonic())
        loop.call_soon_threadsafe(time.sleep, 0.4)  # a callback that blocks the loop
        time.sleep(0.7)
        blocked = lag.recent_max(time.monotonic())
    assert quiet is not None and quiet < 0.2
    assert blocked is not None and blocked > 0.3


def test_event_loop_busy_spans_read_a_blocked_loop_whole_between_probes():
    """The busy spans (the loop's selector timed): a probe asleep for 10 s sees nothing, the
    spans read a 0.4 s callback while it runs and after, whole; the loop still serves its
    readers through the wrapped selector."""
    from awp_console.console.loop_lag import LoopLag

    lag = LoopLag(period_s=10.0)
    a, b = socket.socketpair()
    got = threading.Event()
    try:
        with lag_on_a_loop(lag) as loop:
            time.sleep(0.2)
            lag.add(time.monotonic(), 0.0)  # as if the probe had reported (it sleeps 10 s)
            assert lag.spans
            quiet = lag.recent_max(time.monotonic())
            loop.call_soon_threadsafe(loop.add_reader, a.fileno(), got.set)
            time.sleep(0.05)
            b.send(b"x")
            assert got.wait(2)  # a reader through the wrapped selector
            loop.call_soon_threadsafe(time.sleep, 0.4)
            time.sleep(0.25)
            during = lag.recent_max(time.monotonic())
            time.sleep(0.4)
            after = lag.recent_max(time.monotonic())
    finally:
        a.close()
        b.close()
    assert quiet is not None and quiet < 0.05
    assert during is not None and 0.15 < during < 0.45
    assert after is not None and 0.39 < after < 0.6


def test_display_deadlines_stay_on_their_grid_and_skip_missed_slots():
    """The pacer's deadlines: start + k * period after late wakes (no drift), a slot missed by
    a long stall is skipped (no burst of catch-up frames)."""
    from awp_console.console.pacing import next_slot

    period, d = 1 / 30, 100.0
    for k in range(1, 300):
        late = (0.0, 0.004, 0.02, 0.0329)[k % 4]  # woken late, but within the period
        d = next_slot(d, period, 100.0 + (k - 1) * period + late)
        assert d == pytest.approx(100.0 + k * period, abs=1e-9)
    # a 100 ms stall after slot k: the slots in it are skipped, the next is the grid's next one
    now = d + 0.1
    nxt = next_slot(d, period, now)
    assert now < nxt <= now + period
    assert (nxt - 100.0) / period == pytest.approx(round((nxt - 100.0) / period), abs=1e-6)


def test_display_rate_gives_every_slot_to_jittered_calls():
    """The display thread calls at 30 Hz, each call woken 0-12 ms late, one call 1.5 periods
    late (a stalled thread: its slot is lost, no extra frame after it): every other call is a
    frame at 30 Hz, every other slot at 15 Hz, and the deadlines stay on the first call's grid."""
    from awp_console.console.display import AdaptiveRate

    rng = np.random.default_rng(15)
    jitter = np.concatenate(([0.012], rng.uniform(0.0, 0.012, 899)))
    calls = 5.0 + np.arange(900) / 30.0 + jitter
    calls = np.concatenate((calls[:400], [calls[400] + 0.05], calls[402:]))  # slot 401 missed
    r = AdaptiveRate(30.0)
    assert sum(r.due(t) for t in calls) == 899
    assert (r._next_s - 5.012) * 30.0 == pytest.approx(900, abs=1e-6)
    r = AdaptiveRate(30.0)
    r.hz = 15.0
    assert sum(r.due(t) for t in calls) == 450


def test_loop_lag_window_max_reads_only_the_window():
    """recent_max scans newest first and stops at the window's start: the same value as the
    maximum over every stored lag in the window."""
    from awp_console.console.loop_lag import LoopLag

    rng = np.random.default_rng(15)
    lag = LoopLag(window_s=5.0)
    t = 0.0
    for _ in range(600):
        t += rng.uniform(0.01, 0.05)
        lag.add(t, float(rng.exponential(0.01)))
        for w in (0.3, 1.0, 3.0):
            now = t + rng.uniform(0.0, 0.03)
            inside = [x for s, x in lag._lags if s >= now - w]
            want = max(max(inside, default=0.0), now - t - lag.period_s)
            assert lag.recent_max(now, w) == want


def test_a_flat_time_plot_is_sent_once_and_any_change_at_the_next_update():
    """A plot whose traces are one constant over the whole window draws the same at every
    update (its x axis is fixed): sent once. A changed sample, changed constants, a trace not
    spanning the window or a NaN are sent at the next update."""
    from awp_console.console.plots import WINDOW_S, TimePlots

    class Handle:
        data = None
        sent = 0

        def __setattr__(self, name, value):
            object.__setattr__(self, name, value)
            if name == "data":
                object.__setattr__(self, "sent", self.sent + 1)

    h, plots_ = Handle(), TimePlots()
    t = np.linspace(-WINDOW_S + 0.01, -0.01, 500)
    zeros = np.zeros((500, 2))
    assert plots_.send(h, t, zeros) and not plots_.send(h, t - 0.004, zeros)  # scrolled: same lines
    bump = zeros.copy()
    bump[-1, 1] = 1e-9  # one new sample differs, far below a pixel: sent anyway
    assert plots_.send(h, t, bump)
    assert plots_.send(h, t, zeros)
    assert plots_.send(h, t, zeros + 0.5)  # other constants
    assert not plots_.send(h, t, zeros + 0.5)
    assert plots_.send(h, t[250:], zeros[250:] + 0.5) and plots_.send(h, t[250:], zeros[250:] + 0.5)  # half window
    nan = zeros + 0.5
    nan[:, 0] = np.nan
    assert plots_.send(h, t, nan) and plots_.send(h, t, nan)
    assert h.sent == 8
    np.testing.assert_array_equal(h.data[2], nan[:, 1])  # the last data sent is what the page has


@pytest.mark.parametrize("at", ["start", "banner"])
def test_a_ctrl_c_while_starting_or_right_after_the_banner_still_stops_the_server(at, capsys):
    """`serve` prints its banner and waits for Ctrl-C; a script that interrupts as soon as it
    reads the banner (or a user while the server starts) must get stop() and exit 0, not a
    KeyboardInterrupt traceback past a running server."""
    from awp_console.console.served import run_until_interrupt

    calls: list[str] = []

    def interrupt(what: str):
        def f():
            calls.append(what)
            if what == at:
                raise KeyboardInterrupt
            return "banner"

        return f

    assert run_until_interrupt(lambda: calls.append("stop"), interrupt("start"), interrupt("banner")) == 0
    assert calls[-1] == "stop" and calls.count("stop") == 1
    assert calls[: calls.index("stop")] == (["start"] if at == "start" else ["start", "banner"])
    assert "stopping" in capsys.readouterr().out


def _bits(v: tuple[float, ...]) -> tuple[str, ...]:
    return tuple(x.hex() + ("-" if math.copysign(1.0, x) < 0 else "+") for x in v)  # the zero's sign too


def test_command_sticks_are_combine_of_read_bit_for_bit():
    """The command's sticks from the knobs and the jog sum (its fast path for centred knobs and
    no jog included): the same floats, zeros' signs too, as ``combine(read(...).sticks, jog)``."""
    from awp_console.console.joystick import ZERO, command_sticks, read

    rng = np.random.default_rng(5)
    jog = Jog(0.5)
    values = [(0.0, 0.0), (-0.0, 0.0), (0.0, -0.0), (1.0, 0.0), (-0.6, 0.8)]
    values += [tuple(v) for v in rng.uniform(-0.7, 0.7, (20, 2))]
    jogs = [ZERO, (0.0, 0.0, 0.0, 0.0), (1.0, 0.0, -1.0, 0.0), (0.0, -0.5, 0.0, 0.5)]
    seen_fast = 0
    for mode in ("open_loop", "cartesian"):
        for lv in values:
            for rv in values[:6]:
                for j in jogs:
                    left, right = Stick("left"), Stick("right")
                    left.value, right.value = lv, rv
                    got = command_sticks(left, right, mode, j)
                    want = combine(read(left, right, mode).sticks, j)
                    assert _bits(got) == _bits(want), (mode, lv, rv, j)
                    seen_fast += got is ZERO
    assert seen_fast > 0
    assert jog.sticks(0.0) is ZERO  # nothing pressed
    jog.hold(1, 0, -1, 0.0)
    jog.release(1, 0, -1)
    assert _bits(jog.sticks(0.0)) == _bits((0.0,) * 4)
    with pytest.raises(InputError):
        command_sticks(Stick("left"), Stick("right"), "sideways", ZERO)
