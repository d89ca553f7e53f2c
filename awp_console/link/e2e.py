"""End-to-end protection of the safety messages: AUTOSAR E2E Profile 1 style CRC8 + 4-bit counter.

Layout (every message of ``assets/can/awp.dbc`` that has a ``Crc`` signal): byte 7 is the CRC,
bits 52..55 the sequence counter (``AliveCounter``, +1 mod 16 per frame). The CRC is
CRC-8/SAE-J1850 (polynomial 0x1D, initial value 0xFF, final XOR 0xFF; check value 0x4B for
"123456789") over the 16-bit Data ID, low byte first, then data bytes 0..6. The Data ID is the
message's J1939 PDU format and PDU specific byte (bits 8..23 of the 29-bit identifier), so a
payload sent under another message's identifier fails the CRC too.

Receiver rules (:class:`E2eReceiver`, pure bookkeeping, time passed in):

- a frame counts only if its CRC matches and its counter advanced by 1..:data:`MAX_DELTA` from the
  last *accepted* frame. A bad frame never moves that reference: the receiver does not re-sync to
  whatever counter an injector sent last.
- a real sender restart (its counter jumps) is re-synchronised only when no frame has counted for
  :data:`MAX_DELTA` cycles (the old sequence is gone) and then only by :data:`SYNC_FRAMES`
  consecutive frames with a good CRC and counters that advance by exactly 1 among themselves.
  While the real sender goes on, its frames keep counting and nothing re-syncs; frames of another
  sender interleaved break a chain.
- :data:`BAD_LIMIT` bad frames (CRC, counter) within :data:`WINDOW_CYCLES` cycles of the message
  make the signal invalid; it stays invalid until a whole window passes without enough bad
  frames. An invalid signal is treated as stale by its consumer (the valve node goes neutral,
  the ECU's readings get no valid time).

What this protects against is a sender that does not know the E2E configuration (a faulty or
misconfigured node, corrupted or misrouted frames, a tool replaying frames of another message, a
babbling node): it cannot make a frame count. A deliberate attacker who knows the DBC, the
algorithm and the Data IDs needs message authentication (AUTOSAR SecOC), which this bus does not
carry; the invalid-after-K-bad-frames rule still turns such an attacker's random counters into a
stop within a few frames.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

COUNTER_MODULO = 16
#: a frame counts if its counter advanced by 1..MAX_DELTA (MAX_DELTA - 1 lost frames tolerated)
MAX_DELTA = 3
#: bad frames within the window that make the signal invalid
BAD_LIMIT = 3
#: the window, in cycles of the message (GenMsgCycleTime)
WINDOW_CYCLES = 20
#: consecutive in-sequence frames (good CRC) that re-synchronise to a restarted sender
SYNC_FRAMES = 3

CRC_BYTE = 7  # frame_crc unrolls bytes 0..6
CRC_SIGNAL = "Crc"


def _table() -> tuple[int, ...]:
    out = []
    for b in range(256):
        c = b
        for _ in range(8):
            c = ((c << 1) ^ 0x1D) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        out.append(c)
    return tuple(out)


TABLE = _table()  # also read by the codec's generated functions (crc_lines)


def crc8_sae_j1850(data: bytes | bytearray, crc: int = 0xFF) -> int:
    """CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF) of ``data``."""
    t = TABLE
    for b in data:
        crc = t[crc ^ b]
    return crc ^ 0xFF


def data_id(frame_id: int) -> int:
    """The E2E Data ID of a message: PDU format and PDU specific of its 29-bit identifier."""
    return (frame_id >> 8) & 0xFFFF


def crc_seed(did: int) -> int:
    """The CRC register after the initial value and Data ID ``did``: a message's constant start."""
    return TABLE[TABLE[0xFF ^ (did & 0xFF)] ^ (did >> 8)]


def crc_lines(target: str, data: str = "data", table: str = "T", seed: str = "C") -> list[str]:
    """Python lines that leave in ``target`` the CRC register over bytes 0..6 of ``data`` (the
    codec's generated functions: ``table`` is :data:`TABLE`, ``seed`` the message's :func:`crc_seed`;
    the CRC byte is then ``target ^ 0xFF``)."""
    first = f"    {target} = {table}[{seed} ^ {data}[0]]"
    return [first] + [f"    {target} = {table}[{target} ^ {data}[{i}]]" for i in range(1, CRC_BYTE)]


def frame_crc(did: int, data: bytes | bytearray) -> int:
    """The CRC byte of a frame with Data ID ``did`` and payload ``data`` (bytes 0..6 used)."""
    t = TABLE
    c = crc_seed(did)
    # bytes 0..CRC_BYTE-1 (= 6), unrolled: one table step each
    c = t[c ^ data[0]]
    c = t[c ^ data[1]]
    c = t[c ^ data[2]]
    c = t[c ^ data[3]]
    c = t[c ^ data[4]]
    c = t[c ^ data[5]]
    c = t[c ^ data[6]]
    return c ^ 0xFF


def crc_ok(did: int, data: bytes | bytearray) -> bool:
    return len(data) == 8 and frame_crc(did, data) == data[CRC_BYTE]


@dataclass
class E2eReceiver:
    """Counter and validity bookkeeping of one received message (times in s, receiver clock)."""

    cycle_s: float
    last_counter: int | None = None
    last_ok_s: float = -math.inf  # when the last frame counted
    _chain: int | None = None  # last counter of a candidate re-sync chain
    _chain_len: int = 0
    bad_t: deque[float] = field(default_factory=deque)  # times of the recent bad frames, s (empty: valid)

    def accept(self, counter: int, t_s: float) -> str | None:
        """Check a frame whose CRC matched; None if it counts, else what was wrong."""
        prev = self.last_counter
        if prev is None:  # the first frame since start or a reset: nothing to compare with
            self._take(counter, t_s)
            return None
        delta = (counter - prev) % COUNTER_MODULO
        if 1 <= delta <= MAX_DELTA:
            self.last_counter, self.last_ok_s = counter, t_s  # _take, inline (every frame)
            if self._chain is not None:
                self._chain, self._chain_len = None, 0
            return None
        # out of sequence: maybe a restarted sender; re-sync only on a clean chain of its own
        if self._chain is not None and counter == (self._chain + 1) % COUNTER_MODULO:
            self._chain, self._chain_len = counter, self._chain_len + 1
        else:
            self._chain, self._chain_len = counter, 1
        if self._chain_len >= SYNC_FRAMES and t_s - self.last_ok_s > MAX_DELTA * self.cycle_s:
            self._take(counter, t_s)
            self.bad(t_s)
            return f"counter re-synchronised to {counter} after {SYNC_FRAMES} frames in sequence"
        self.bad(t_s)
        return (
            f"counter {counter} after {prev}: repeated"
            if delta == 0
            else f"counter {counter} after {prev}: expected {(prev + 1) % COUNTER_MODULO}"
            f"..{(prev + MAX_DELTA) % COUNTER_MODULO}"
        )

    @property
    def window_s(self) -> float:
        return WINDOW_CYCLES * self.cycle_s

    def _take(self, counter: int, t_s: float) -> None:
        self.last_counter = counter
        self.last_ok_s = t_s
        self._chain, self._chain_len = None, 0

    def bad(self, t_s: float) -> None:
        """Record a bad frame (wrong CRC or counter) at ``t_s``."""
        self.bad_t.append(t_s)
        self._expire(t_s)

    def _expire(self, t_s: float) -> None:
        b = self.bad_t
        while b and b[0] < t_s - WINDOW_CYCLES * self.cycle_s:
            b.popleft()

    def valid(self, t_s: float) -> bool:
        """False while BAD_LIMIT or more bad frames fell within the last window."""
        if not self.bad_t:
            return True
        self._expire(t_s)
        return len(self.bad_t) < BAD_LIMIT

    def reset(self) -> None:
        """Forget the counter (a reconnect, a replay restarting); the bad-frame window stays."""
        self.last_counter = None
        self._chain, self._chain_len = None, 0
