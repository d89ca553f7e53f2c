"""The codec's integer fast paths (layout, generated encoders/decoders) give exactly what the
cantools path gives: the same bytes for seeded random signal values on every mapped frame, the
same decoded values, the same errors."""

from __future__ import annotations

import dataclasses
import math
import random

import can
import pytest
from cantools import j1939

from awp_console.config.can_map import load_can_map, mapping_path
from awp_console.link.codec import (
    _ABSENT,
    ERROR,
    MODE_FLOW,
    MODE_NEUTRAL,
    MODE_STOP,
    VALVE_FAULT_INVALID,
    CanCodec,
    FrameError,
    _pgn_key,
)
from awp_console.link.e2e import frame_crc
from awp_console.signals import AXES, AccelSample, ValveDemands, ValveStatus


def _slow(c: CanCodec) -> CanCodec:
    """A copy of codec ``c`` with every fast path off: cantools encodes and decodes."""
    s = CanCodec(can_map=c.map)
    s._msgs = {n: dataclasses.replace(x, layout=None, enc=None, dec=None, encq=None) for n, x in s._msgs.items()}
    s._by_key = {x.key: x for x in s._msgs.values()}
    s._by_id = {}
    return s


MAPPINGS = ("awp_j1939.yaml", "awp_isobus.yaml")  # the shipped mappings (assets/can/)


def _codec(mapping: str) -> CanCodec:
    return CanCodec(can_map=load_can_map(mapping_path(mapping)))


def _value(rng: random.Random, sig) -> object:
    r = rng.random()
    lo = sig.lo if sig.lo is not None else 0.0
    hi = sig.hi if sig.hi is not None else sig.max_raw * sig.scale + sig.offset
    if r < 0.05:
        return None
    if r < 0.08:
        return math.nan
    if r < 0.10:
        return ERROR
    if r < 0.12:
        return hi + (hi - lo)  # out of range
    if r < 0.20:
        return rng.choice((lo, hi, int(lo)))
    return rng.uniform(lo, hi)


def _decoded(c: CanCodec, msg: can.Message) -> str:
    try:
        return repr(("ok", c.decode_checked(msg)))  # repr: NaN == NaN
    except FrameError as e:
        return repr(("error", e.kind, str(e)))


def _outcome(fn):
    try:
        m = fn()
    except FrameError as e:
        return ("error", e.kind, str(e))
    return ("ok", m.arbitration_id, bytes(m.data))


@pytest.mark.parametrize("mapping", MAPPINGS)
def test_fast_encode_decode_match_cantools(mapping: str) -> None:
    codec = _codec(mapping)
    slow = _slow(codec)
    rng = random.Random(1234)
    fast_frames = fast_hits = 0
    for name in codec.messages:
        x = codec._msgs[name]
        assert x.layout is not None and x.enc is not None and x.dec is not None  # every frame of our DBCs
        for _ in range(300):
            alive = rng.randrange(40)
            values = {
                s.name: _value(rng, s) for s in x.sigs if s.name not in (x.counter, x.crc) and rng.random() > 0.05
            }
            a = _outcome(lambda: codec.encode(name, values, alive))
            b = _outcome(lambda: slow.encode(name, values, alive))
            assert a == b, (name, values)
            if a[0] != "ok":
                continue
            fast_frames += 1
            fast_hits += x.enc(values, alive) is not None and x.dec(a[2]) is not None
            msg = can.Message(arbitration_id=a[1], is_extended_id=True, data=a[2])
            assert _decoded(codec, msg) == _decoded(slow, msg)
        # any payload decodes (or fails) the same, CRC fixed up so the decoder is reached
        for _ in range(300):
            data = bytearray(rng.randbytes(x.db.length))
            if x.crc is not None:
                data[7] = frame_crc(x.did, data)
            msg = can.Message(arbitration_id=x.frame_id, is_extended_id=True, data=data)
            assert _decoded(codec, msg) == _decoded(slow, msg), name
    assert fast_frames > 100 * len(codec.messages)
    assert fast_hits > 30 * len(codec.messages)  # the generated functions took these (not the general path)


@pytest.mark.parametrize("mapping", MAPPINGS)
def test_fast_quantities_match_general_path(mapping: str) -> None:
    codec = _codec(mapping)
    slow = _slow(codec)
    rng = random.Random(99)
    hits = 0
    for name in codec.messages:
        keys = [k for k, ref in codec.q.items() if ref.message == name]
        for _ in range(300):
            q: dict[str, object] = {}
            for k in keys:
                lo, hi = codec.si_range(k)
                r = rng.random()
                q[k] = (
                    None
                    if r < 0.05
                    else math.nan
                    if r < 0.08
                    else hi + (hi - lo) + 1.0
                    if r < 0.12
                    else rng.choice((lo, hi, 0.0, 0))
                    if r < 0.25
                    else rng.uniform(lo, hi)
                )
            alive = rng.randrange(40)
            a = _outcome(lambda: codec.encode_quantities(name, q, alive))
            b = _outcome(lambda: slow.encode_quantities(name, q, alive))
            assert a == b, (name, q)
            x = codec._msgs[name]
            hits += x.encq is not None and x.encq(q, alive) is not None
    assert hits > 100  # the generated quantity encoders took these


def test_pgn_key_matches_cantools() -> None:
    rng = random.Random(7)
    ids = [rng.getrandbits(29) for _ in range(5000)] + [0, 0x1FFFFFFF, 0x18FECA27, 0x0CEF8027]
    for fid in ids:
        assert _pgn_key(fid) == (j1939.pgn_from_frame_id(fid), fid & 0xFF)


def _number(rng: random.Random, lo: float, hi: float) -> object:
    r = rng.random()
    if r < 0.05:
        return None
    if r < 0.08:
        return math.nan
    if r < 0.12:
        return hi + (hi - lo) + 1.0  # beyond the range: saturated (demand) or the error indicator
    if r < 0.16:
        return -0.0 if r < 0.14 else lo - (hi - lo) - 1.0
    if r < 0.25:
        return rng.choice((lo, hi, 0.0, 0))
    return rng.uniform(lo, hi)


@pytest.mark.parametrize("mapping", MAPPINGS)
def test_typed_encoders_match_the_general_path(mapping: str) -> None:
    """The typed helpers' generated positional encoders give the bytes (or errors) the cantools path gives."""
    codec = _codec(mapping)
    slow = _slow(codec)
    rng = random.Random(2024)

    def num(key: str) -> object:
        return _number(rng, *codec.si_range(key)) if codec.has(key) else rng.uniform(-1.0, 1.0)

    def flt(key: str) -> float:  # a float field (a NamedTuple's): NaN, never None
        v = num(key)
        return math.nan if v is None else v

    for _ in range(400):
        alive = rng.randrange(40)
        d = ValveDemands(*(flt(f"demand.{a}") for a in AXES))
        mode = rng.choice((MODE_FLOW, MODE_STOP, MODE_NEUTRAL))
        cases = [lambda c, n=n: c.encode_command(n, d, alive, mode) for n in codec.command_messages]
        fault, state = rng.choice((0, 1, 2, 3)), rng.choice((0, 1, 2))
        st = ValveStatus(flt("status.lift.flow"), flt("status.lift.pressure_a"), flt("status.lift.pressure_b"), fault)
        acc = AccelSample(0.0, flt("sensor.accel_x"), flt("sensor.accel_y"), flt("sensor.accel_z"))
        boom = [num("sensor.theta1"), num("sensor.l_ab"), num("sensor.tele_stroke")]
        th5, load = num("sensor.theta5"), rng.choice((None, -3.0, 120.0, math.nan, 5e6))
        cases += [lambda c, a=a: c.encode_valve_status(a, st, alive, state) for a in AXES]
        cases += [
            lambda c: c.encode_boom(*boom, alive, fault=rng.choice((0, 1))),
            lambda c: c.encode_basket(th5, alive, load_kg=load),
            lambda c: c.encode_accel(acc, alive),
            lambda c: c.encode_ecu_status(rng.choice((1, 3)), rng.randrange(1 << 17), rng.randrange(70000), alive),
        ]
        for case in cases:
            state_rng = rng.getstate()
            a = _outcome(lambda: case(codec))
            rng.setstate(state_rng)  # the same draws for the cantools path
            b = _outcome(lambda: case(slow))
            assert a == b


def test_a_quantity_not_given_is_left_out_as_encode_quantities_leaves_it() -> None:
    codec = _codec("awp_j1939.yaml")
    keys = ("sensor.theta1", "sensor.l_ab", "sensor.tele_stroke", "sensor.boom_fault")
    f = codec.quantity_encoder(codec.message_of("sensor.theta1"), keys)
    for values in ((0.5, _ABSENT, 1.0, 0), (_ABSENT, _ABSENT, _ABSENT, _ABSENT), (0.5, 2.5, _ABSENT, 1)):
        q = {k: v for k, v in zip(keys, values) if v is not _ABSENT}
        want = codec.encode_quantities(codec.message_of("sensor.theta1"), q, 5)
        assert bytes(f(5, *values).data) == bytes(want.data)


@pytest.mark.parametrize("mapping", MAPPINGS)
def test_valve_status_is_si_of_each_quantity(mapping: str) -> None:
    codec = _codec(mapping)
    rng = random.Random(5)
    for axis in AXES:
        k = f"status.{axis}."
        name = codec.message_of(k + "flow")
        for _ in range(50):
            msg = codec.encode_valve_status(axis, ValveStatus(rng.uniform(-3e-3, 3e-3), 1e7, 0.0, 0), 3, 1)
            values = codec.decode(msg)[1]
            values = {s: (math.nan if rng.random() < 0.1 else v) for s, v in values.items()}
            fault = codec.si(k + "fault", values)
            want = [codec.si(k + q, values) for q in ("flow", "pressure_a", "pressure_b")]
            got = codec.valve_status(values, 2.0, axis)
            assert repr(got) == repr(ValveStatus(*want, int(fault) if fault == fault else VALVE_FAULT_INVALID, 2.0)), (
                name
            )
