"""A node's frames of one step encoded in one compiled call (:mod:`awp_console.link.frame_kernel`).

:class:`FrameBatch` is built for a list of specs ``(message, quantity keys)``, each what
:meth:`CanCodec.quantity_encoder` encodes (``f(alive, *values)``): the codec's layout of the
message and the mapping's scaling of each key become the kernel's tables. :meth:`FrameBatch.encode`
takes the step's requests (a spec each, their values one after the other) and returns the frames,
every one the bytes its quantity encoder gives (tests/test_can_frame_batch.py: against cantools,
and a seeded rig both ways); a frame whose values the kernel does not take (None, NaN, a
measurement beyond its range, not a number) is built by that encoder, which then decides as
before. The batch keeps the alive counter of each of its messages (+1 mod 16 a frame built).

Compiled unless ``AWP_LINK_JIT`` is "0" or numba is missing (or a spec has a layout the kernel
does not take: :meth:`CanCodec.kernel_rows`): then each frame is its quantity encoder's.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from typing import Any

import can
import numpy as np

from awp_console.link import frame_kernel as fk
from awp_console.link.codec import CanCodec
from awp_console.link.e2e import TABLE
from awp_console.link.frames import extended_frame

_EXACT = 1 << 53  # raw values, shifts and seeds held exactly in the kernel's float and int tables


def jit_wanted() -> bool:
    return os.environ.get("AWP_LINK_JIT", "1") != "0"


@functools.lru_cache(maxsize=1)
def _kernel() -> Callable[..., int] | None:
    """The compiled :func:`frame_kernel.pack`, or None without numba."""
    try:
        from awp_console.jit import compile_functions

        return compile_functions(fk.pack)["pack"]
    except ImportError:
        return None


class FrameBatch:
    """The frames of a step from their specs' values, in one kernel call (see the module); it
    keeps the alive counter of each of their messages."""

    def __init__(self, codec: CanCodec, specs: Sequence[tuple[str, tuple[str, ...]]]):
        #: each spec's quantity encoder: a frame the kernel does not take, or every frame without it
        self.slow = [codec.quantity_encoder(name, keys) for name, keys in specs]
        self.widths = [len(keys) for _name, keys in specs]  # values per request of each spec
        names = list(dict.fromkeys(name for name, _keys in specs))
        self._slot = [names.index(name) for name, _keys in specs]
        self._next = [0] * len(names)  # each message's next alive counter (without the kernel)
        rows = [codec.kernel_rows(name, keys) for name, keys in specs]
        kernel = _kernel() if jit_wanted() else None
        self.compiled = kernel is not None and all(r is not None for r in rows)
        if not self.compiled:
            return
        assert kernel is not None
        msg_rows: list[list[int]] = []
        sig_i: list[list[int]] = []
        sig_f: list[list[float]] = []
        self.frame_ids: list[int] = []
        self.lengths: list[int] = []
        for row, width, slot in zip(rows, self.widths, self._slot):
            assert row is not None
            frame_id, length, crc_seed, pad, signals = row
            start = len(sig_i)
            for kind, shift, top, index, floats in signals:
                sig_i.append([kind, shift, top, index])
                sig_f.append(list(floats))
            seed = 0 if crc_seed is None else crc_seed
            msg_rows.append(
                [start, len(sig_i), length, int(crc_seed is not None), seed, pad & 0xFFFFFFFF, pad >> 32, width, slot]
            )
            self.frame_ids.append(frame_id)
            self.lengths.append(length)
        self._msg_i = np.array(msg_rows, dtype=np.int64)
        self._sig_i = np.array(sig_i, dtype=np.int64)
        self._sig_f = np.array(sig_f, dtype=np.float64)
        self._crc = np.array(TABLE, dtype=np.int64)
        self._alive = np.zeros(len(names), dtype=np.int64)
        self._kernel = kernel
        self._grow(64, 256)

    def _grow(self, requests: int, values: int) -> None:
        from awp_console.jit import entry_point

        self._req = np.zeros(requests, dtype=np.int64)
        self._sent = np.zeros(requests, dtype=np.int64)
        self._vals = np.zeros(values, dtype=np.float64)
        self._buf = bytearray(8 * requests)
        self._out = np.frombuffer(self._buf, dtype=np.uint8)
        args = (self._msg_i, self._sig_i, self._sig_f, self._req, 0, self._vals, self._crc, self._out)
        self._pack = entry_point(self._kernel, *args, self._alive, self._sent)

    def encode(self, req: list[int], vals: list[Any]) -> list[can.Message]:
        """The frames of requests ``req`` (a spec each; each takes the next alive counter of its
        message), in order, their values one after the other in ``vals``."""
        n = len(req)
        if not self.compiled:
            return self._general(req, vals)
        if n > len(self._req) or len(vals) > len(self._vals):
            self._grow(max(n, 2 * len(self._req)), max(len(vals), 2 * len(self._vals)))
        try:
            self._vals[: len(vals)] = vals  # None: NaN (the general path)
        except (TypeError, ValueError):  # not a number (codec.ERROR): every frame the general way
            return self._general(req, vals)
        self._req[:n] = req
        failed = self._pack(
            self._msg_i,
            self._sig_i,
            self._sig_f,
            self._req,
            n,
            self._vals,
            self._crc,
            self._out,
            self._alive,
            self._sent,
        )
        buf, fids, lengths = self._buf, self.frame_ids, self.lengths
        if not failed:
            return [extended_frame(fids[spec], buf[8 * k : 8 * k + lengths[spec]]) for k, spec in enumerate(req)]
        out, first = [], 0
        for k, (spec, a) in enumerate(zip(req, self._sent[:n].tolist())):
            w = self.widths[spec]
            if a < 0:  # marked: its quantity encoder decides, with the counter it took
                out.append(self.slow[spec](-1 - a, *vals[first : first + w]))
            else:
                out.append(extended_frame(fids[spec], buf[8 * k : 8 * k + lengths[spec]]))
            first += w
        return out

    def _general(self, req: list[int], vals: list[Any]) -> list[can.Message]:
        """Each request's frame from its quantity encoder, with its message's next alive counter."""
        counters = self._alive if self.compiled else self._next
        out, first = [], 0
        for spec in req:
            slot, w = self._slot[spec], self.widths[spec]
            a = int(counters[slot])
            counters[slot] = (a + 1) % 16
            out.append(self.slow[spec](a, *vals[first : first + w]))
            first += w
        return out
