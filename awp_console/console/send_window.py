"""The sender's window loop: each connection's messages taken from a buffer as they come, with
one pass of viser's event loop per window (issue 15).

viser 1.1.1's ``AsyncMessageBuffer._window_loop`` (one per connection and buffer: a browser
has two, the broadcast buffer's and its own) follows every window with a wait of up to
1/60 s for a flush: an ``asyncio.wait`` with a timeout (a timer, a future, its callbacks) and a
new ``Event.wait`` task whenever the flush came. At rest on the 2-core test machine a browser's
two loops ran 73 task steps a second for about 20 windows sent, 1.7-2.2 % of a core in viser's
thread; with ten browsers on the broadcast buffer that wait ran ten times per window.

The console's frames need no such wait: :class:`.frame_window.FrameWindow` holds each frame's
messages in an atomic block and wakes the sender once when it ends. So this loop sends what it
finds and then waits for the buffer's message event alone. Messages that come while a window is
being sent go out together in the next one (a busy sender still batches); one pushed outside
any block, by another thread, goes out on the wake its push makes instead of up to 1/60 s later.
What it keeps of viser's loop, line for line: a window stops at an atomic block
(``atomic_counter``) and at ``max_window_size``; the end-of-replay marker comes right after the
backlog captured at connect, never after a live message; the connection's cursor (the buffer's
deletion floor) advances past every message taken and is dropped when the loop ends; a
persistent buffer keeps its messages, another pops them; a message excluded for this client is
skipped. In the same 2-core measure viser's thread ran 1.1-1.5 % instead of 1.7-2.2 %.

Installed by :func:`awp_console.console.web.install` (patch point 5), for viser 1.1.1 only.
"""

from __future__ import annotations

from collections.abc import AsyncGenerator, Sequence


async def window_loop(
    self, client_id: int, backlog_last_id: int, backlog_done_message
) -> AsyncGenerator[Sequence, None]:
    """``AsyncMessageBuffer._window_loop`` for ``self`` (a buffer), without the window delay."""
    last_sent_id = -1
    backlog_done_pending = backlog_done_message is not None
    event = self.message_event
    self.generator_cursors[client_id] = last_sent_id
    try:
        while not self.done:
            window: list = []
            most_recent_id = self.message_counter - 1
            if backlog_done_pending:  # the marker goes right after the connect-time backlog
                most_recent_id = min(most_recent_id, backlog_last_id)
            while last_sent_id < most_recent_id and len(window) < self.max_window_size and self.atomic_counter == 0:
                last_sent_id += 1
                if self.persistent_messages:
                    message = self.message_from_id.get(last_sent_id, None)
                else:
                    with self.buffer_lock:
                        message = self.pop_message_locked(last_sent_id)
                if message is not None and message.excluded_self_client != client_id:
                    window.append(message)
            self.generator_cursors[client_id] = last_sent_id  # the deletion floor: all taken
            if backlog_done_pending and last_sent_id >= backlog_last_id and self.atomic_counter == 0:
                backlog_done_pending = False
                window.append(backlog_done_message)
            if window:
                yield window
            elif self.atomic_counter or self.message_counter - 1 <= last_sent_id:
                # nothing to take (or a block holds it): until the next push or block's end. A push
                # counts its message before it sets the event, so one that lands after the poll
                # above leaves the event set, and a clear that comes first is followed by a poll
                # that sees it
                await event.wait()
                event.clear()
    finally:
        self.generator_cursors.pop(client_id, None)  # a departed client holds no floor down


def install() -> None:
    """Replace viser's window loop (every buffer's, the buffers created later included)."""
    from viser.infra._async_message_buffer import AsyncMessageBuffer

    AsyncMessageBuffer._window_loop = window_loop
