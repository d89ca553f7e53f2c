"""The payloads of a batch of frames from SI quantities in one call: the kernel of
:class:`awp_console.link.frame_batch.FrameBatch`, compiled with numba (:mod:`awp_console.jit`).

Written on flat arrays, table-driven (the tables are the codec's layouts and the mapping's
scalings, :mod:`awp_console.link.frame_batch`), it computes what the codec's generated quantity
encoders compute (``codec._quantity_lines``: the quantity's scaling, a demand's saturation or a
measurement's range check, the raw value rounded half to even and clamped to its field, the
fields or-ed over the padding, the E2E CRC), the same bytes; a value it does not take (NaN: the
encoders' None, NaN or a measurement beyond its range) marks its frame for the general path.
"""

from __future__ import annotations

import numpy as np

KIND_CONST, KIND_COUNTER, KIND_CRC, KIND_VALUE = 0, 1, 2, 3  # sig_i[:, 0]


def pack(msg_i, sig_i, sig_f, req, n, vals, crc_table, out, alive_next, sent):  # type: ignore[no-untyped-def]
    """Payload ``k`` of the first ``n`` requests (``req[k]``: a message spec) into
    ``out[8k : 8k + length]``, request ``k``'s values following those of the requests before it
    in ``vals``.

    ``msg_i[m]``: first and end row of message spec ``m``'s signals, payload length, 1 if it
    carries the E2E CRC in byte 7, the CRC's seed, the padding's low and high 32 bits, its
    number of values, its alive counter's slot in ``alive_next`` (each frame takes the slot's
    value and moves it on by 1 mod 16, sent or not). ``sig_i[s]``: kind, bit position, largest
    raw value, value index (``KIND_VALUE``: the value is ``vals[first value + index]``);
    ``sig_f[s]``: the quantity's offset and scale, the signal's minimum and maximum, offset and
    scale, 1.0 for a demand (saturates; else a measurement out of range goes to the general
    path). ``sent[k]``: the alive counter request ``k`` took, or ``-1 - counter`` for a request
    marked for the general path (its payload left as it was). Returns how many were marked."""
    failed = 0
    first = 0
    for k in range(n):
        m = req[k]
        slot = msg_i[m, 8]
        alive = alive_next[slot]
        alive_next[slot] = (alive + 1) % 16
        v = np.uint64(msg_i[m, 5]) | (np.uint64(msg_i[m, 6]) << np.uint64(32))
        ok = True
        for s in range(msg_i[m, 0], msg_i[m, 1]):
            kind = sig_i[s, 0]
            if kind == KIND_CRC:
                continue
            if kind == KIND_CONST:
                r = sig_i[s, 2]
            elif kind == KIND_COUNTER:
                r = alive % 16
            else:
                x = vals[first + sig_i[s, 3]]
                if x != x:
                    ok = False
                    break
                u = (x - sig_f[s, 0]) / sig_f[s, 1]
                lo = sig_f[s, 2]
                hi = sig_f[s, 3]
                if sig_f[s, 6] != 0.0:
                    if u < lo:
                        u = lo
                    elif u > hi:
                        u = hi
                elif not (lo <= u <= hi):
                    ok = False
                    break
                f = np.rint((u - sig_f[s, 4]) / sig_f[s, 5])
                top = sig_i[s, 2]
                if f < 0.0:
                    r = 0
                elif f > top:
                    r = top
                else:
                    r = np.int64(f)
            v |= np.uint64(r) << np.uint64(sig_i[s, 1])
        first += msg_i[m, 7]
        if not ok:
            sent[k] = -1 - alive
            failed += 1
            continue
        sent[k] = alive
        b = 8 * k
        for j in range(msg_i[m, 2]):
            out[b + j] = np.uint8((v >> np.uint64(8 * j)) & np.uint64(0xFF))
        if msg_i[m, 3] != 0:
            c = np.int64(msg_i[m, 4])
            for j in range(7):
                c = np.int64(crc_table[c ^ np.int64(out[b + j])])
            out[b + 7] = np.uint8(c ^ 0xFF)
    return failed
