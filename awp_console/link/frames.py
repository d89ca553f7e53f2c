"""python-can frames built and copied without ``can.Message``'s keyword handling.

A frame of the lockstep rig is built once by the codec and copied once per extra recipient; the
constructor's keyword parsing and ``copy.deepcopy``'s generic machinery were a good part of a
frame's cost. Both functions set every slot of ``can.Message`` (tests/test_can_bus_path.py checks
the list against python-can's), so the objects are what the constructor would give.
"""

from __future__ import annotations

import can

_new = can.Message.__new__


def extended_frame(arbitration_id: int, data: bytearray) -> can.Message:
    """``can.Message(arbitration_id=..., is_extended_id=True, data=data)`` (``data`` is kept)."""
    m: can.Message = _new(can.Message)
    m.timestamp = 0.0
    m.arbitration_id = arbitration_id
    m.is_extended_id = True
    m.is_remote_frame = False
    m.is_error_frame = False
    m.channel = None
    m.dlc = len(data)
    m.data = data
    m.is_fd = False
    m.is_rx = True
    m.bitrate_switch = False
    m.error_state_indicator = False
    return m


def copy_frame(msg: can.Message) -> can.Message:
    """What ``copy.deepcopy(msg)`` gives: the data copied, the other slots immutable values."""
    c: can.Message = _new(can.Message)
    c.timestamp = msg.timestamp
    c.arbitration_id = msg.arbitration_id
    c.is_extended_id = msg.is_extended_id
    c.is_remote_frame = msg.is_remote_frame
    c.is_error_frame = msg.is_error_frame
    c.channel = msg.channel
    c.dlc = msg.dlc
    c.data = bytearray(msg.data)
    c.is_fd = msg.is_fd
    c.is_rx = msg.is_rx
    c.bitrate_switch = msg.bitrate_switch
    c.error_state_indicator = msg.error_state_indicator
    return c
