"""A display frame's messages in one window, with one wake of viser's sender at most (issue 15).

viser 1.1.1's ``server.atomic()`` ends with a wake of the websocket thread's event loop (a
self-pipe write, then a pass of every connection's window loop), and ``server.flush()`` is a
second wake, even for a frame that changed nothing: at rest about 28 of the 30 frames a second
queue no broadcast message. Per-browser messages (each browser's own plots, the holder's knobs,
a notification) go to that browser's own buffer, outside the broadcast buffer's atomic block:
each woke the sender on its own. On this VM such a wake costs the display thread 0.1-0.2 ms
(the write, then the interpreter handed to the woken loop) and the loop a pass of its own.

:meth:`FrameWindow.frame` holds the atomic counters of the broadcast buffer and of every
connected browser's buffer (under each buffer's lock, as ``atomic_start``/``atomic_end`` do)
while the frame is built, then releases them and wakes the sender once, for the buffers that
got a message during the frame or have a connection waiting, flushing those that got one since
their last flush (viser's ``flush``: no 1/60 s window delay). A frame that queued nothing wakes
nothing. Every message still goes out as before: a wake is skipped only when there is nothing
to send. :meth:`atomic` and :meth:`flush` are the broadcast buffer's block and flush alone. The
viser version is pinned by :mod:`.input_channel`.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

#: the attribute a buffer's message count at its last flush is kept in (the buffers are
#: unhashable dataclasses)
FLUSHED = "_awp_flushed"


def _waiting(buf) -> bool:
    """A connection has not taken every message of ``buf`` yet (its window loop may have polled
    inside the block and wait for the wake that ends it)."""
    last = buf.message_counter - 1
    return any(cursor < last for cursor in tuple(buf.generator_cursors.values()))


def _wake(events) -> None:
    """In viser's event loop: set each event (the buffers' message and flush events)."""
    for e in events:
        e.set()


class FrameWindow:
    def __init__(self, server):
        self._ws = server._websock_server
        self._buf = self._ws._broadcast_buffer
        self._depth = 0  # nested frame() blocks (only the outermost releases and wakes)

    # -- the broadcast buffer alone ----------------------------------------------------------
    @contextmanager
    def atomic(self) -> Iterator[None]:
        """``server.atomic()``, quiet when the block queued nothing (by any thread); inside
        :meth:`frame`, part of the frame's block."""
        if self._depth:
            yield
            return
        buf = self._buf
        with buf.buffer_lock:
            buf.atomic_counter += 1
            n0 = buf.message_counter
        try:
            yield
        finally:
            with buf.buffer_lock:  # a push counts under this lock: none slips past the test
                quiet = buf.message_counter == n0 and not _waiting(buf)
                if quiet:
                    buf.atomic_counter -= 1
            if not quiet:
                buf.atomic_end()

    def flush(self) -> None:
        """``server.flush()`` if a message was queued since the last flush."""
        buf = self._buf
        n = buf.message_counter
        if n != getattr(buf, FLUSHED, -1):
            setattr(buf, FLUSHED, n)
            buf.flush()

    # -- a whole frame -----------------------------------------------------------------------
    @contextmanager
    def frame(self) -> Iterator[None]:
        """The frame's block over the broadcast buffer and every connected browser's buffer;
        at its end one wake (with a flush) for the buffers with something to send."""
        if self._depth:
            self._depth += 1
            try:
                yield
            finally:
                self._depth -= 1
            return
        bufs = [self._buf] + [s.message_buffer for s in tuple(self._ws._client_state_from_id.values())]
        held = []
        try:
            for buf in bufs:
                with buf.buffer_lock:
                    buf.atomic_counter += 1
                    held.append((buf, buf.message_counter))
            self._depth = 1
            yield
        finally:
            self._depth = 0
            events = []
            for buf, n0 in held:
                with buf.buffer_lock:  # a push counts under this lock: none slips past the test
                    buf.atomic_counter -= 1
                    n = buf.message_counter
                    wake = buf.atomic_counter == 0 and (n != n0 or _waiting(buf))
                if wake:
                    events.append(buf.message_event)
                    if n != getattr(buf, FLUSHED, -1):
                        setattr(buf, FLUSHED, n)
                        events.append(buf.flush_event)
            if events:
                try:
                    self._buf.event_loop.call_soon_threadsafe(_wake, events)
                except RuntimeError:  # the loop closed (the server stopped): nothing to wake
                    pass
