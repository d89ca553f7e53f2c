"""Frame integrity (E2E CRC + sequence counter) on a real python-can virtual bus, faults injected."""

from __future__ import annotations

import math
import random

import can
import pytest

from awp_console.config import load_machine
from awp_console.control.controller import NEUTRAL_COMMAND, OperatorCommand
from awp_console.link.can_bus import bus_config
from awp_console.link.codec import ALIVE, BOOM_SENSORS, VALVE_COMMAND, VALVE_FAULT_INVALID, CanCodec
from awp_console.link.e2e import (
    MAX_DELTA,
    SYNC_FRAMES,
    WINDOW_CYCLES,
    E2eReceiver,
    crc8_sae_j1850,
    crc_ok,
    data_id,
)
from awp_console.link.vehicle_node import virtual_rig
from awp_console.runtime import MachineLoop
from awp_console.signals import ValveDemands

M = load_machine("awp24")
CODEC = CanCodec()
FULL_LIFT = ValveDemands(0.0, 8e-4, 0.0, 0.0)


@pytest.fixture
def rig(request):
    link, node = virtual_rig(M, f"e2e-{request.node.name}")
    yield link, node
    link.close()
    node.close()


def injector(channel: str) -> can.BusABC:
    return can.Bus(**bus_config("virtual", channel, None, {}))


# -- the algorithm ------------------------------------------------------------------------------
def test_crc8_is_sae_j1850_and_covers_the_data_id():
    assert crc8_sae_j1850(b"123456789") == 0x4B  # the catalogued check value of CRC-8/SAE-J1850
    msg = CODEC.encode_demands(FULL_LIFT, 5)
    did = data_id(msg.arbitration_id)
    assert crc_ok(did, msg.data)
    assert not crc_ok(data_id(CODEC.message(BOOM_SENSORS).frame_id), msg.data)  # same bytes, other message
    for bit in range(56):  # every single-bit error in the payload is caught
        d = bytearray(msg.data)
        d[bit // 8] ^= 1 << (bit % 8)
        assert not crc_ok(did, d), bit


def test_receiver_never_follows_interleaved_random_counters_but_resyncs_a_restarted_sender():
    rng = random.Random(7)
    r = E2eReceiver(cycle_s=0.01)
    assert r.accept(0, 0.0) is None
    t, legit = 0.0, 0
    for _ in range(200):  # the sender goes on; random counters in between, never in its window
        t += 0.001
        c = rng.choice([x for x in range(16) if not 1 <= (x - legit) % 16 <= MAX_DELTA])
        assert r.accept(c, t) is not None and r.last_counter == legit
        if rng.random() < 0.1:
            legit = (legit + 1) % 16
            assert r.accept(legit, t) is None
    assert not r.valid(t)
    # a restarted sender (counter jumps, its old sequence gone silent) is taken back only after
    # SYNC_FRAMES in sequence, one per cycle
    start = (legit + 8) % 16
    for i in range(SYNC_FRAMES - 1):
        t += 0.01
        assert r.accept((start + i) % 16, t) is not None and r.last_counter == legit
    t += 0.01
    r.accept((start + SYNC_FRAMES - 1) % 16, t)
    assert r.last_counter == (start + SYNC_FRAMES - 1) % 16
    t += 0.01
    assert r.accept((start + SYNC_FRAMES) % 16, t) is None
    assert not r.valid(t) and r.valid(
        t + WINDOW_CYCLES * 0.01 + 1e-6
    )  # valid again once the window holds no bad frames


# -- the attack of the issue ----------------------------------------------------------------------
def _attack(rig, frame_for, seconds: float = 2.0, rate_x: int = 10):
    """The ECU commands neutral; an injector sends ``rate_x`` frames per ValveCommand cycle."""
    link, node = rig
    inj = injector(link.node.keeper.cfg["channel"])
    loop = MachineLoop(M, link)
    loop.run(0.3, NEUTRAL_COMMAND)
    tip0 = node.truth().tip
    applied0 = node.applied_steps
    rng = random.Random(11)
    sent = 0
    invalid_steps = 0
    loop.set_command(NEUTRAL_COMMAND)
    for _ in range(int(round(seconds / loop.dt_s))):
        for _ in range(rate_x):
            inj.send(frame_for(rng))
            sent += 1
        loop.step()
        invalid_steps += node.command_invalid
    tip1 = node.truth().tip
    inj.shutdown()
    return sent, node.applied_steps - applied0, math.dist(tip0, tip1), invalid_steps, loop


def test_random_counter_injection_at_ten_times_the_rate_moves_nothing(rig):
    """Valid-range full-lift commands with a correct CRC (the worst case: the injector knows the
    E2E) and random counters, 10 per ECU cycle while the ECU commands neutral."""
    link, node = rig
    sent, applied, moved_m, invalid_steps, loop = _attack(
        rig, lambda rng: CODEC.encode_demands(FULL_LIFT, rng.randrange(16))
    )
    print(
        f"\ninjected {sent} ValveCommand frames (CRC right, random counters): applied in {applied} "
        f"node steps, tip moved {moved_m * 1e3:.3f} mm, command invalid in {invalid_steps} of 200 ticks"
    )
    assert sent == 2000
    assert applied == 0
    assert moved_m < 1e-4
    assert node.stats["alive"] > 1000  # counted as bad frames
    assert invalid_steps >= 195  # the command signal is invalid: the valve node holds neutral
    f = link.read_sensors()  # the valve node says why
    assert all(v.fault & VALVE_FAULT_INVALID for v in f.valves)
    # the attack stops: the ECU's own frames are taken again, the signal turns valid, its neutral
    # re-arms the valve node (fail-safe is latched until a neutral command), then it follows
    loop.run(WINDOW_CYCLES * 0.01 + 0.1, NEUTRAL_COMMAND)
    assert not node.command_invalid and not node.failsafe
    loop.run(0.3, OperatorCommand("open_loop", (0.0, 0.6, 0.0, 0.0), enable=True))
    assert node.demands.lift_m3s > 0, (loop.latest.status.reason, loop.latest.status.faults, loop.latest.faults)


def test_a_node_that_does_not_know_the_checksum_moves_nothing(rig):
    """Frames with the right layout and counters in sequence, but no CRC (a node built from an
    older DBC, a bus tool): every one rejected, the counter reference never moves."""
    link, node = rig
    m = CODEC.message(VALVE_COMMAND)
    seq = iter(range(10**6))

    def no_crc(rng):
        values = {
            "SlewFlowDemand": 0.0,
            "LiftFlowDemand": 8e-4,
            "TeleFlowDemand": 0.0,
            "YawFlowDemand": 0.0,
            "ValveMode": 1,
            ALIVE: next(seq) % 16,
            "Crc": 0,
        }
        return can.Message(arbitration_id=m.frame_id, is_extended_id=True, data=m.encode(values))

    sent, applied, moved_m, invalid_steps, _ = _attack(rig, no_crc)
    print(f"\ninjected {sent} frames without CRC: applied in {applied} node steps, tip moved {moved_m * 1e3:.3f} mm")
    assert applied == 0 and moved_m < 1e-4
    assert node.stats["checksum"] >= sent - sent // 256 - 5  # a CRC byte of 0 matches about 1 in 256
    assert invalid_steps >= 195


def test_random_sensor_frames_make_the_ecu_stop_and_report(rig):
    """BoomSensors frames with random counters at 10x: the readings get no valid time (stale), the
    controller ramps to a stop, DM1 names the readings."""
    link, node = rig
    inj = injector(link.node.keeper.cfg["channel"])
    loop = MachineLoop(M, link)
    loop.run(0.5, OperatorCommand("open_loop", (0.0, 0.6, 0.0, 0.0), enable=True))
    assert link.read_sensors().l_ab_m.t_s > link.time_s - 0.05
    rng = random.Random(3)
    snaps = []
    for _ in range(100):
        for _ in range(10):
            inj.send(CODEC.encode_boom(0.5, 2.9, 1.0, rng.randrange(16)))
        snaps.append(loop.step())
    inj.shutdown()
    f = link.read_sensors()
    assert f.l_ab_m.t_s == -math.inf and "l_ab_m" in link.stale_signals(f)
    assert snaps[-1].demands.is_neutral()
    assert link.active_dtc is not None
    # an injected value (2.9 m, far from where the lift is) never reached the controller as valid data
    h = link._stale_after_s["l_ab_m"]
    used = [
        s
        for s in snaps
        if s.frame is not None and abs(s.frame.l_ab_m.value - 2.9) < 0.05 and s.t_s - s.frame.l_ab_m.t_s <= h
    ]
    assert used == []
    assert link.stats["alive"] > 500
