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
from awp_console.link.codec import ERROR, CanCodec, FrameError, _pgn_key
from awp_console.link.e2e import frame_crc


def _slow(c: CanCodec) -> CanCodec:
    """A copy of codec ``c`` with every fast path off: cantools encodes and decodes."""
    s = CanCodec(can_map=c.map)
    s._msgs = {n: dataclasses.replace(x, layout=None, enc=None, dec=None, encq=None) for n, x in s._msgs.items()}
    s._by_key = {x.key: x for x in s._msgs.values()}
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
