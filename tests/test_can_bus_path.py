"""The lockstep rig's per-frame path: frames built and copied without the constructor, the virtual
channel's queues fed and drained directly, a frame handed on as is only when its sender gave it
up; and a seeded run's frames are the DBC's bytes (cantools decodes and re-encodes every one)."""

from __future__ import annotations

import copy
import itertools
import threading
import time

import can
import pytest
from test_can_fast_codec import _slow as cantools_only

from awp_console.config import load_machine
from awp_console.config.awp import AwpMachine
from awp_console.link.can_bus import GuardedBus
from awp_console.link.can_link import CanLink
from awp_console.link.frames import copy_frame, extended_frame
from awp_console.link.vehicle_node import virtual_rig
from awp_console.recording import maneuver_commands
from awp_console.runtime import MachineLoop

_channels = itertools.count()


def _slots(m: can.Message) -> dict[str, object]:
    return {k: getattr(m, k) for k in can.Message.__slots__ if k != "__weakref__"}


def test_frames_set_every_slot_as_python_can_does() -> None:
    data = bytearray(b"\x01\x02\x03\x04\x05\x06\x07\x08")
    built = extended_frame(0x18FF0190, data)
    assert _slots(built) == _slots(can.Message(arbitration_id=0x18FF0190, is_extended_id=True, data=data))
    assert built.data is data  # kept, as the constructor keeps a bytearray
    odd = can.Message(timestamp=3.5, arbitration_id=0x123, is_extended_id=False, data=b"\x09", channel="x", is_rx=False)
    c = copy_frame(odd)
    assert _slots(c) == _slots(copy.deepcopy(odd)) and c.data is not odd.data
    # a slot python-can adds would be missing from both: the lists must stay the same
    assert {k for k in can.Message.__slots__ if k != "__weakref__"} == set(_slots(built))


def _virtual(channel: str, **kw: object) -> GuardedBus:
    return GuardedBus(can.Bus(interface="virtual", channel=channel, preserve_timestamps=True, **kw))


def test_owned_frame_goes_to_one_recipient_the_others_get_copies() -> None:
    ch = f"path-{next(_channels)}"
    tx, a, b = _virtual(ch), _virtual(ch), _virtual(ch)
    try:
        sent = extended_frame(0x18FF0190, bytearray(8))
        sent.timestamp = 12.0
        tx.send_owned(sent)
        got = [a.recv_now(), b.recv_now()]
        assert all(g is not None and bytes(g.data) == bytes(8) and g.timestamp == 12.0 and g.is_rx for g in got)
        assert sum(g is sent for g in got) == 1 and got[0].data is not got[1].data
        kept = extended_frame(0x18FF0190, bytearray(8))
        tx.send(kept)  # not given up: every recipient gets a copy
        again = [a.recv_now(), b.recv_now()]
        assert all(g is not None and g is not kept and g.data is not kept.data for g in again)
        assert tx.recv_now() is None and a.recv_now() is None  # nothing to itself, nothing twice
    finally:
        for bus in (tx, a, b):
            bus.shutdown()


def test_a_waiting_receiver_is_woken_and_a_full_queue_refuses() -> None:
    ch = f"path-{next(_channels)}"
    tx, rx, small = _virtual(ch), _virtual(ch), _virtual(ch, rx_queue_size=2)
    try:
        got: list[tuple[can.Message | None, float]] = []

        def wait() -> None:
            t0 = time.perf_counter()
            got.append((rx.recv(2.0), time.perf_counter() - t0))

        th = threading.Thread(target=wait)
        th.start()
        time.sleep(0.2)  # the receiver is waiting on the queue
        tx.send(extended_frame(0x18FF0190, bytearray(8)))
        th.join(3.0)
        assert got and got[0][0] is not None and got[0][1] < 1.0  # woken at once, not at its timeout
        tx.send(extended_frame(0x18FF0190, bytearray(8)), timeout=0.01)
        with pytest.raises(can.CanOperationError):
            tx.send(extended_frame(0x18FF0190, bytearray(8)), timeout=0.01)  # the small queue holds 2
        assert small.recv_now() is not None and small.recv_now() is not None and small.recv_now() is None
    finally:
        for bus in (tx, rx, small):
            bus.shutdown()


def seeded_frames(machine: AwpMachine, seed: int, seconds: float) -> tuple[list[can.Message], CanLink]:
    """Every frame of a seeded closed-loop run through the maneuver (a third bus on the channel
    hears both nodes), in order, and the run's (closed) link."""
    ch = f"path-{next(_channels)}"
    tap = _virtual(ch)
    link, node = virtual_rig(machine, ch, seed=seed)
    try:
        loop = MachineLoop(machine, link)
        for d, cmd in maneuver_commands(seconds):
            loop.run_for(d, cmd)
        frames = []
        while (f := tap.recv_now()) is not None:
            frames.append(f)
        return frames, link
    finally:
        link.close()
        node.close()
        tap.shutdown()


def test_a_seeded_runs_frames_are_the_dbcs_bytes() -> None:
    frames, link = seeded_frames(load_machine("awp24"), seed=7, seconds=3.0)
    fast, slow = link.codec, cantools_only(link.codec)
    names = set()
    for f in frames:
        name, values = fast.decode(f)
        assert repr(slow.decode(f)) == repr((name, values))  # repr: NaN == NaN
        names.add(name)
        x = slow._msgs[name]
        raw = x.db.decode(bytes(f.data), decode_choices=False, scaling=False)
        again = x.db.encode(raw, scaling=False, strict=False, padding=True)
        assert again == bytes(f.data), name  # every bit of the payload is cantools' layout
    assert len(frames) > 2500 and len(names) >= 9


def test_frames_sent_and_drained_in_one_call_keep_order_filters_and_limits() -> None:
    ch = f"path-{next(_channels)}"
    tx, a, b = _virtual(ch), _virtual(ch), _virtual(ch)
    filtered = GuardedBus(
        can.Bus(interface="virtual", channel=ch, can_filters=[{"can_id": 0x18FF0102, "can_mask": 0x1FFFFFFF}])
    )
    try:
        sent = [extended_frame(0x18FF0100 + i, bytearray([i] * 8)) for i in range(5)]
        assert tx.send_owned_all(sent)
        got_a, got_b = a.recv_all(100), b.recv_all(3)
        assert got_a is not None and got_b is not None
        assert [m.arbitration_id for m in got_a] == [m.arbitration_id for m in sent]
        assert [m.arbitration_id for m in got_b] == [m.arbitration_id for m in sent[:3]]  # at most the limit
        assert all(m.is_rx and m.channel == ch for m in got_a + got_b)
        rest_b = b.recv_all(100) or []
        assert len({id(m) for m in got_a + got_b + rest_b}) == 10 and len(rest_b) == 2  # no frame object shared
        assert [m.arbitration_id for m in filtered.recv_all(100) or []] == [0x18FF0102]
    finally:
        for bus in (tx, a, b, filtered):
            bus.shutdown()
    assert not tx.send_owned_all([extended_frame(0x18FF0100, bytearray(8))])  # closed: the one-by-one path says so


def test_a_bounded_queue_takes_frames_one_by_one() -> None:
    ch = f"path-{next(_channels)}"
    tx, small = _virtual(ch), _virtual(ch, rx_queue_size=4)
    try:
        assert not tx.send_owned_all([extended_frame(0x18FF0100, bytearray(8))])  # nothing sent
        assert small.recv_all(10) is None and small.recv_now() is None
    finally:
        tx.shutdown()
        small.shutdown()
