"""The page input logic with explicit time: snapshot checks, gamepad/keyboard mapping, the
pad watch, the driver feeding the arbiter/jog/sticks, input quality and the adaptive display rate."""

import math

import pytest

from awp_console.console.arbitration import Access, Arbiter
from awp_console.console.display import AdaptiveRate
from awp_console.console.joystick import JOG_LABELS, Jog, Stick, combine, read
from awp_console.console.page_driver import PageDriver, key_press, label_key
from awp_console.console.page_input import PAGE_STALL_LIMIT_S, InputQuality, Pad, PadWatch, pad_sticks, parse
from awp_console.errors import InputError

T = 0.5  # deadman timeout, s
LABELS = {lb for mode in JOG_LABELS.values() for pair in mode for lb in pair} | {"ENABLE (hold)"}


def msg(**kw):
    base = {"seq": 1, "jog": [], "enable": False, "mouse": {}, "keys": [], "pad": None, "stall_ms": 10.0}
    base.update(kw)
    return base


def pad(axes=(0.0, 0.0, 0.0, 0.0), b7=0.0, b4=False, b5=False, ts=1.0):
    return {"axes": list(axes), "b4": b4, "b5": b5, "b7": b7, "ts": ts}


# -- parse ---------------------------------------------------------------------------------------
def test_parse_accepts_a_full_snapshot():
    p = parse(msg(jog=["lift up"], mouse={"left": [[0.2, 0.8], [0.2, 0.7]]}, keys=["KeyW"], pad=pad(b7=0.9)), LABELS)
    assert p.jog == ("lift up",) and p.keys == ("KeyW",) and p.pad.deadman and p.live
    assert p.mouse["left"] == ((0.2, 0.8), (0.2, 0.7))


@pytest.mark.parametrize(
    "bad, word",
    [
        ("nope", "JSON object"),
        (msg(jog=["launch missiles"]), "unknown name"),
        (msg(keys=["KeyQ"]), "unknown name"),
        (msg(enable="yes"), "enable"),
        (msg(seq=-1), "seq"),
        (msg(stall_ms=float("nan")), "stall_ms"),
        (msg(mouse={"middle": [[0, 0], [0, 0]]}), "mouse"),
        (msg(mouse={"left": [[0, 0], [1e308, 0]]}), "mouse.left now"),
        (msg(pad=pad(axes=(0.0, 2.0, 0.0, 0.0))), "pad.axes"),
        (msg(pad=pad(b7=float("inf"))), "pad.b7"),
        (msg(pad={"axes": [0, 0]}), "pad.axes"),
        (msg(extra=1), "unknown key"),
        (msg(jog=["x" * 100000]), "unknown name"),
    ],
)
def test_parse_refuses_bad_values_with_one_line(bad, word):
    with pytest.raises(InputError) as e:
        parse(bad, LABELS)
    assert word in str(e.value) and "\n" not in str(e.value) and len(str(e.value)) < 200


def test_a_snapshot_the_main_thread_did_not_confirm_lately_is_not_live():
    assert not parse(msg(stall_ms=1000 * PAGE_STALL_LIMIT_S + 1), LABELS).live


# -- mapping -------------------------------------------------------------------------------------
def test_gamepad_standard_mapping_and_deadband():
    s = pad_sticks((0.05, -1.0, 0.5, 0.0))
    assert s["left"] == (0.0, 1.0)  # axis 1 up (negative) = stick up
    assert s["right"][0] == pytest.approx((0.5 - 0.1) / 0.9) and s["right"][1] == 0.0
    # open loop: left y = lift, right y = tele, right x = yaw
    left, right = pad_sticks((0.0, -1.0, 0.0, -1.0))["left"], pad_sticks((0.0, -1.0, 0.0, -1.0))["right"]
    st_l, st_r = Stick("left"), Stick("right")
    st_l.hold(1, left, 0.0)
    st_r.hold(1, right, 0.0)
    assert read(st_l, st_r, "open_loop").sticks == (0.0, 1.0, 1.0, 0.0)
    assert read(st_l, st_r, "cartesian").sticks == (1.0, 0.0, 1.0, 0.0)  # vx, vy, vz, phi


def test_pad_deadman_is_trigger_or_shoulder():
    assert parse(msg(pad=pad(b7=0.51)), LABELS).pad.deadman
    assert not parse(msg(pad=pad(b7=0.5)), LABELS).pad.deadman
    assert parse(msg(pad=pad(b4=True)), LABELS).pad.deadman
    assert parse(msg(pad=pad(b5=True)), LABELS).pad.deadman


def test_keys_and_labels_map_to_jog_presses():
    assert key_press("open_loop", "KeyW") == (1, 1)  # lift up
    assert key_press("open_loop", "KeyA") == (0, 1)  # left stick left = slew left (theta1 +)
    assert key_press("open_loop", "ArrowUp") == (2, 1)  # tele out
    assert key_press("open_loop", "ArrowRight") == (3, -1)  # basket yaw right
    assert key_press("cartesian", "KeyW") == (0, 1)  # +x forward
    assert label_key("open_loop", "lift up") == (1, 1)
    assert label_key("cartesian", "lift up") is None
    assert label_key("cartesian", "-z down") == (2, -1)


# -- the pad watch -------------------------------------------------------------------------------
def test_a_frozen_pad_timestamp_is_a_loss_until_the_deadman_is_released():
    w = PadWatch(T)
    held = lambda ts: Pad((0.0,) * 4, True, ts)  # noqa: E731
    assert w.update(held(1.0), 0.0)
    assert w.update(held(2.0), 0.3)
    assert w.update(held(2.0), 0.3 + T)  # frozen for exactly the timeout: still counts
    assert not w.update(held(2.0), 0.31 + T) and w.lost
    assert not w.update(held(3.0), 1.5)  # wakes up with the deadman held: stays lost
    assert not w.update(Pad((0.0,) * 4, False, 4.0), 1.6) and not w.lost
    assert w.update(held(5.0), 1.7)


def test_a_pad_unplugged_while_held_stays_lost_when_plugged_back_held():
    w = PadWatch(T)
    assert w.update(Pad((0.0,) * 4, True, 1.0), 0.0)
    assert not w.update(None, 0.1) and w.lost
    assert not w.update(Pad((0.0,) * 4, True, 2.0), 0.2)
    assert not w.update(Pad((0.0,) * 4, False, 3.0), 0.3)
    assert w.update(Pad((0.0,) * 4, True, 4.0), 0.4)


# -- the driver ----------------------------------------------------------------------------------
class Rig:
    def __init__(self):
        self.arb = Arbiter(Access(), T)
        self.arb.connect(1)
        assert self.arb.request(1)[0]
        self.jog = Jog(T, level=0.6)
        self.sticks = {"left": Stick("left"), "right": Stick("right")}
        self.drv = PageDriver(self.arb, self.jog, self.sticks, T)

    def send(self, t, mode="open_loop", **kw):
        self.drv.apply(1, parse(msg(**kw), LABELS), mode, t)

    def command(self, t, mode="open_loop"):
        s = combine(read(self.sticks["left"], self.sticks["right"], mode).sticks, self.jog.sticks(t))
        return self.arb.update(t, all(v == 0 for v in s)), s


def test_a_steady_page_keeps_a_held_jog_running_and_silence_stops_it():
    r = Rig()
    for k in range(120):  # 6 s at 50 ms
        r.send(0.05 * k, jog=["lift up"])
        en, s = r.command(0.05 * k + 0.01)
        assert en.enabled and s == (0.0, 0.6, 0.0, 0.0)
    last = 0.05 * 119
    assert r.command(last + T)[0].enabled
    en, s = r.command(last + T + 0.01)  # the page fell silent (frozen renderer)
    assert not en.enabled and "heartbeat" in en.reason and s == (0.0, 0.0, 0.0, 0.0)
    r.send(last + 2.0, jog=["lift up"])  # it wakes up, button still down: lost, stays stopped
    assert r.command(last + 2.01)[1] == (0.0, 0.0, 0.0, 0.0)
    r.send(last + 2.1)  # released
    r.send(last + 2.2, jog=["lift up"])  # pressed again: runs
    assert r.command(last + 2.21)[0].enabled


def test_a_stalled_main_thread_is_no_heartbeat():
    r = Rig()
    r.send(0.0, jog=["lift up"])
    assert r.command(0.01)[0].enabled
    for k in range(1, 20):
        r.send(0.05 * k, jog=["lift up"], stall_ms=1000 * PAGE_STALL_LIMIT_S + 50)
    en, _ = r.command(0.96)
    assert not en.enabled and "heartbeat" in en.reason


def test_a_key_is_a_hold_to_run_button():
    r = Rig()
    r.send(0.0, keys=["KeyW"])
    en, s = r.command(0.01)
    assert en.enabled and s == (0.0, 0.6, 0.0, 0.0)
    r.send(0.05)  # key up
    en, s = r.command(0.06)
    assert not en.enabled and s == (0.0, 0.0, 0.0, 0.0)


def test_a_mouse_drag_is_its_own_deadman_and_engages_from_centre():
    r = Rig()
    r.send(0.0, mouse={"left": [[0.2, 0.8], [0.2, 0.8]]})  # grab: centred
    assert r.command(0.01)[0].enabled
    r.send(0.05, mouse={"left": [[0.2, 0.8], [0.2, 0.72]]})  # pushed up: full lift
    en, s = r.command(0.06)
    assert en.enabled and s[1] == pytest.approx(1.0)
    r.send(0.1)  # let go
    en, s = r.command(0.11)
    assert not en.enabled and s == (0.0, 0.0, 0.0, 0.0) and r.sticks["left"].value == (0.0, 0.0)


def test_a_drag_that_starts_deflected_needs_centring():
    r = Rig()
    r.send(0.0, mouse={"left": [[0.2, 0.8], [0.2, 0.7]]})  # resumed mid-drag after a stall
    en, _ = r.command(0.01)
    assert not en.enabled and "centre" in en.reason


def test_gamepad_through_the_driver():
    r = Rig()
    r.send(0.0, pad=pad(axes=(0.0, -1.0, 0.0, 0.0), ts=1.0))  # no deadman: nothing
    assert not r.command(0.01)[0].enabled and r.sticks["left"].value == (0.0, 0.0)
    r.send(0.05, pad=pad(b7=1.0, ts=2.0))
    assert r.command(0.06)[0].enabled
    r.send(0.1, pad=pad(axes=(0.0, -1.0, 0.0, 0.0), b7=1.0, ts=3.0))
    en, s = r.command(0.11)
    assert en.enabled and s == (0.0, 1.0, 0.0, 0.0)
    for k in range(3, 20):  # timestamp frozen from here
        r.send(0.05 * k, pad=pad(axes=(0.0, -1.0, 0.0, 0.0), b7=1.0, ts=3.0))
    assert r.drv.pad_lost(1)
    en, s = r.command(0.96)
    assert not en.enabled and s == (0.0, 0.0, 0.0, 0.0)


def test_channel_close_releases_everything():
    r = Rig()
    r.send(0.0, jog=["lift up"], enable=True, mouse={"right": [[0.5, 0.8], [0.5, 0.8]]})
    assert r.command(0.01)[0].enabled
    r.drv.drop(1, 0.02)
    en, s = r.command(0.03)
    assert not en.enabled and s == (0.0, 0.0, 0.0, 0.0) and not r.jog.pressed()


def test_a_mode_switch_drops_a_held_label():
    r = Rig()
    r.send(0.0, jog=["lift up"])
    assert r.command(0.01)[1] == (0.0, 0.6, 0.0, 0.0)
    r.send(0.05, mode="cartesian", jog=["lift up"])  # no such button in cartesian
    assert r.command(0.06, "cartesian")[1] == (0.0, 0.0, 0.0, 0.0)


# -- quality and display rate --------------------------------------------------------------------
def test_input_quality_counts_spacing_and_late_events():
    q = InputQuality(window_s=5.0, late_s=0.15)
    assert q.stats(0.0) is None and "no page input" in q.describe(0.0)
    t = 0.0
    for gap in [0.05] * 10 + [0.4] + [0.05] * 5:
        t += gap
        q.add(t, 0.02)
    s = q.stats(t)
    assert s["max_s"] == pytest.approx(0.4) and s["late"] == 1
    assert s["mean_s"] == pytest.approx((t - 0.05) / 15)
    assert q.stats(t + 1.0)["max_s"] == pytest.approx(1.0)  # a silent page shows as a gap
    assert "late (>150 ms) 1" in q.describe(t)


def test_adaptive_display_rate_backs_off_for_a_stalled_page_and_recovers():
    r = AdaptiveRate(30.0, min_hz=2.0)
    assert r.update(None, 0.0) == 30.0
    t = 0.0
    for _ in range(10):
        t += 0.6
        r.update(0.8, t)
    assert r.hz == 2.0
    for _ in range(10):
        t += 2.1
        r.update(0.02, t)
    assert r.hz == 30.0
    frames = sum(r.due(1.0 + k / 60.0) for k in range(60))  # called at 60 Hz for 1 s
    assert abs(frames - 30) <= 1
    r.update(0.8, t + 100)
    assert r.hz == 15.0 and not math.isnan(r.hz)


def test_display_hz_out_of_range_is_one_clear_error():
    from awp_console.console.app import ServeOptions, run_console

    for bad in (0.0, -5.0, 1e9, float("nan")):
        with pytest.raises(InputError, match="--display-hz"):
            run_console(ServeOptions(display_hz=bad))


def test_a_stick_refuses_a_deflection_outside_the_unit_disc():
    s = Stick("left")
    with pytest.raises(InputError, match="unit disc"):
        s.hold(1, (1.0, 1.0), 0.0)
    with pytest.raises(InputError, match="finite"):
        s.hold(1, (float("nan"), 0.0), 0.0)
    s.hold(1, (0.6, 0.8), 0.0)
    assert s.value == (0.6, 0.8) and s.owner == 1 and s.trigger


def test_page_send_gap_is_told_apart_from_the_arrival_gap():
    """A snapshot late at the server but sent on time by the page: the server side was slow."""
    q = InputQuality(window_s=5.0, late_s=0.15)
    t = 0.0
    for k in range(20):  # sent every 50 ms; the 10th arrives 450 ms late
        t = 0.05 * k + (0.45 if k >= 10 else 0.0)
        q.add(t, 0.01, 0.05 * k)
    s = q.stats(t)
    assert s["max_s"] == pytest.approx(0.5)
    assert s["page_gap_max_s"] == pytest.approx(0.05)
    assert "page send gap max 50 ms" in q.describe(t)


def test_a_snapshot_with_a_bad_send_time_is_refused():
    with pytest.raises(InputError, match="sent_ms"):
        parse({"seq": 1, "sent_ms": "soon"}, set())
    assert parse({"seq": 1, "sent_ms": 1234.5}, set()).sent_s == pytest.approx(1.2345)
