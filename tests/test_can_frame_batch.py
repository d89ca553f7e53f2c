"""The per-step batch paths of the lockstep rig give what the per-frame paths give: the compiled
frame kernel the bytes of the cantools path (random values, rounding ties, the general path's
cases), a seeded closed-loop run the same frames with and without it, and the batched receive the
same store, counters and reports as handling each frame alone."""

from __future__ import annotations

import itertools
import math
import random

import can
import pytest
from test_can_bus_path import seeded_frames
from test_can_fast_codec import MAPPINGS, _codec
from test_can_fast_codec import _slow as cantools_only

from awp_console.config import load_machine
from awp_console.link import frame_batch
from awp_console.link.can_node import CanEndpoint
from awp_console.link.codec import ACCEL_KEYS, BASKET_KEYS, BOOM_KEYS, ERROR, STATUS_KEYS
from awp_console.link.frame_batch import FrameBatch
from awp_console.link.frames import extended_frame
from awp_console.signals import AXES

_channels = itertools.count()


def _specs(codec) -> list[tuple[str, tuple[str, ...]]]:
    keys = [ACCEL_KEYS, BOOM_KEYS, BASKET_KEYS, *(STATUS_KEYS[a] for a in AXES)]
    keys.append(tuple(f"demand.{a}" for a in AXES) + ("demand.mode",))
    return [(codec.message_of(k[0]), k) for k in keys]


def _value(rng: random.Random, codec, key: str) -> object:
    lo, hi = codec.si_range(key)
    ref = codec.q[key]
    sig = next(s for s in codec._msgs[ref.message].sigs if s.name == ref.signal)
    r = rng.random()
    if r < 0.005:
        return ERROR  # not a number: the whole batch the general way, the counters going on
    if r < 0.04:
        return None
    if r < 0.07:
        return math.nan
    if r < 0.10:
        return hi + (hi - lo) + 1.0  # a measurement's error indicator, a demand saturated
    if r < 0.13:
        return lo - (hi - lo) - 1.0
    if r < 0.16:
        return rng.choice((-0.0, 0, lo, hi, math.inf, -math.inf))
    if r < 0.40:  # a rounding tie: the raw value half way between two steps
        raw = rng.randrange(sig.max_raw)
        return ref.scale * ((raw + 0.5) * sig.scale + sig.offset) + ref.offset
    return rng.uniform(lo, hi)


@pytest.mark.skipif(frame_batch._kernel() is None, reason="numba missing")
@pytest.mark.parametrize("mapping", MAPPINGS)
def test_the_frame_kernel_gives_the_cantools_bytes(mapping: str) -> None:
    codec = _codec(mapping)
    slow = cantools_only(codec)
    specs = [(name, keys) for name, keys in _specs(codec) if codec.kernel_rows(name, keys) is not None]
    assert len(specs) >= 7  # the vehicle node's seven frames at least (and J1939's ValveCommand)
    batch = FrameBatch(codec, specs)
    reference = [slow.quantity_encoder(name, keys) for name, keys in specs]
    assert batch.compiled
    rng = random.Random(31)
    kernel_frames = 0
    alive = dict.fromkeys((name for name, _keys in specs), 0)  # each message's next counter
    for _ in range(600):
        req: list[int] = []
        vals: list[object] = []
        want = []
        for _ in range(rng.randrange(1, 12)):
            spec = rng.randrange(len(specs))
            name, keys = specs[spec]
            v = [_value(rng, codec, k) if codec.has(k) else rng.uniform(-1, 1) for k in keys]
            req.append(spec)
            vals += v
            want.append(reference[spec](alive[name], *v))
            alive[name] = (alive[name] + 1) % 16
        got = batch.encode(req, vals)
        assert [(m.arbitration_id, bytes(m.data)) for m in got] == [(m.arbitration_id, bytes(m.data)) for m in want]
        kernel_frames += sum(a >= 0 for a in batch._sent[: len(req)].tolist())
    assert kernel_frames > 1000  # the kernel took these, not the general path


def _run(machine, seed: int) -> list[tuple[int, bytes]]:
    return [(f.arbitration_id, bytes(f.data)) for f in seeded_frames(machine, seed, 4.0)[0]]


def test_a_seeded_run_sends_the_same_frames_with_and_without_the_kernel(monkeypatch: pytest.MonkeyPatch) -> None:
    m = load_machine("awp24")
    fast = _run(m, seed=11)
    monkeypatch.setenv("AWP_LINK_JIT", "0")  # each frame its generated quantity encoder's
    reference = _run(m, seed=11)
    assert len(fast) > 3000 and fast == reference


def _stream(machine) -> list[can.Message]:
    """A seeded run's frames with bad ones mixed in: wrong CRCs, repeated and jumping counters,
    other nodes, short frames."""
    frames = seeded_frames(machine, 3, 2.0)[0]
    rng = random.Random(8)
    out: list[can.Message] = []
    for f in frames:
        r = rng.random()
        if r < 0.03:
            bad = bytearray(f.data)
            bad[rng.randrange(8)] ^= 1 << rng.randrange(8)
            out.append(extended_frame(f.arbitration_id, bad))
        elif r < 0.05:
            out.append(extended_frame(f.arbitration_id, bytearray(f.data)))  # then repeated: its counter again
        elif r < 0.06:
            out.append(extended_frame(0x18FF0001, bytearray(8)))  # another node
        elif r < 0.07:
            out.append(extended_frame(f.arbitration_id, bytearray(f.data[:5])))
        elif r < 0.08:
            continue  # lost: the next counter jumps
        out.append(f)
    return out


def _state(e: CanEndpoint) -> str:
    rx = {n: (r.last_counter, r.last_ok_s, r._chain, r._chain_len, list(r.bad_t)) for n, r in e.e2e.items()}
    return repr((e.latest, e.stats, list(e.events), rx))


def test_the_batched_receive_stores_counts_and_reports_as_each_frame_alone() -> None:
    m = load_machine("awp24")
    frames = _stream(m)
    t = [0.0]
    seen: list[list[tuple[str, float]]] = [[], []]
    one = CanEndpoint(None, lambda: t[0], on_message=lambda n, v, ts: seen[0].append((n, ts)))
    many = CanEndpoint(None, lambda: t[0], on_message=lambda n, v, ts: seen[1].append((n, ts)))
    rng = random.Random(4)
    i = 0
    while i < len(frames):
        k = rng.randrange(1, 15)
        batch, i = frames[i : i + k], i + k
        for f in batch:
            one.handle(f)
        many.handle_all(batch)
        # the readers' validity checks expire old bad frames; now and then a silence longer
        # than the window (a started re-sync chain outlives its bad frame)
        assert [one.signal_valid(n, t[0]) for n in one.e2e] == [many.signal_valid(n, t[0]) for n in many.e2e]
        t[0] += 0.5 if rng.random() < 0.05 else 0.01
        assert _state(one) == _state(many)
        names = tuple(many.e2e)
        for e in (one, many):  # clean's short cut: no bad frame in any window
            assert e.clean(names) == (not any(r.bad_t for r in e.e2e.values()))
    assert seen[0] == seen[1] and len(seen[0]) > 1000
    assert many.stats["checksum"] and many.stats["alive"] and many.stats["other_nodes"] and many.stats["malformed"]
