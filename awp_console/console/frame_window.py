"""A display frame's broadcast messages in one window, without waking viser's sender for a
frame that queued nothing (issue 15).

viser 1.1.1's ``server.atomic()`` ends with a wake of the websocket thread's event loop (a
self-pipe write, then a pass of every connection's window loop), and ``server.flush()`` is a
second wake, even for a frame that changed nothing: at rest about 28 of the 30 frames a second
queue no broadcast message. :class:`FrameWindow` holds viser's atomic counter itself (the
broadcast buffer's, under its lock, as ``atomic_start``/``atomic_end`` do) and skips the wake
when no message was queued during the block and none is waiting for a connection; it flushes
only when a message was queued since its last flush. Every message still goes out as before:
a wake is skipped only when there is nothing to send. The viser version is pinned by
:mod:`.input_channel`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


class FrameWindow:
    def __init__(self, server):
        self._buf = server._websock_server._broadcast_buffer
        self._flushed = -1  # the buffer's message count at the last flush

    @contextmanager
    def atomic(self) -> Iterator[None]:
        """``server.atomic()``, quiet when the block queued nothing (by any thread)."""
        buf = self._buf
        with buf.buffer_lock:
            buf.atomic_counter += 1
            n0 = buf.message_counter
        try:
            yield
        finally:
            with buf.buffer_lock:  # a push counts under this lock: none slips past the test
                quiet = buf.message_counter == n0 and not self._waiting()
                if quiet:
                    buf.atomic_counter -= 1
            if not quiet:
                buf.atomic_end()

    def _waiting(self) -> bool:
        """A connection has not taken every message yet (its window loop may have polled inside
        the block and wait for the wake that ends it)."""
        last = self._buf.message_counter - 1
        return any(cursor < last for cursor in tuple(self._buf.generator_cursors.values()))

    def flush(self) -> None:
        """``server.flush()`` if a message was queued since the last flush."""
        n = self._buf.message_counter
        if n != self._flushed:
            self._flushed = n
            self._buf.flush()
