"""Bus load of a mapping: frames per second and the share of the bitrate, worst-case bit stuffing.

A CAN 2.0B data frame with ``n`` data bytes has 54 + 8n bits that bit stuffing applies to (29-bit
id) plus 13 that it does not (CRC delimiter, ACK, end of frame, intermission); the worst case adds
one stuff bit per 4 bits after the first: ``floor((54 + 8n - 1) / 4)`` (Davis, Burns, Bril and
Lukkien's bound). 8 data bytes: 131 bits, 160 at worst. The rate of each message is its
``GenMsgCycleTime``; DM1 counts one frame per cycle (one active DTC or none).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # for the annotation only: counting bits needs no cantools at run time
    from cantools.database.can import Message

_STUFFED_EXT, _STUFFED_STD, _UNSTUFFED = 54, 34, 13


def frame_bits(dlc: int, extended: bool = True, worst: bool = True) -> int:
    """Bits on the wire of one data frame with ``dlc`` data bytes."""
    g = (_STUFFED_EXT if extended else _STUFFED_STD) + 8 * dlc
    return g + _UNSTUFFED + ((g - 1) // 4 if worst else 0)


@dataclass(frozen=True)
class BusLoad:
    frames_per_s: float
    bits_per_s: float
    bitrate_bps: int
    rates_hz: dict[str, float]

    @property
    def percent(self) -> float:
        return 100.0 * self.bits_per_s / self.bitrate_bps


def bus_load(messages: Iterable[Message], bitrate_bps: int, worst: bool = True) -> BusLoad:
    """The load of cantools ``messages`` sent at their cycle times (messages without one: not sent)."""
    rates: dict[str, float] = {}
    bits = 0.0
    for m in messages:
        if not m.cycle_time:
            continue
        hz = 1000.0 / m.cycle_time
        rates[m.name] = hz
        bits += hz * frame_bits(m.length, m.is_extended_frame, worst)
    return BusLoad(sum(rates.values()), bits, bitrate_bps, rates)
