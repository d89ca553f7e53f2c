"""The display frame's quiet atomic block (awp_console.console.frame_window): a frame that queues
nothing wakes no sender; every message queued still reaches a connected client."""

from __future__ import annotations

import threading

import pytest

from awp_console.console.browser import Watcher, wait_for
from awp_console.console.frame_window import FrameWindow


def _ignore(*args) -> None:
    pass


@pytest.fixture
def served():
    """(server, its frame window, a connected watcher, the list of wakes of viser's loop)."""
    import viser

    from awp_console.console.access import OriginPolicy
    from awp_console.console.web import Site

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    site = Site(server, OriginPolicy.for_console("127.0.0.1", server.get_port()), dict, _ignore, _ignore)
    w = Watcher(f"http://127.0.0.1:{server.get_port()}").start()
    buf = server._websock_server._broadcast_buffer
    loop = buf.event_loop
    wakes: list[object] = []
    plain = loop.call_soon_threadsafe

    def counted(callback, *args, **kwargs):
        wakes.append(callback)
        return plain(callback, *args, **kwargs)

    try:
        assert wait_for(lambda: w.windows > 0, 20)
        loop.call_soon_threadsafe = counted
        yield server, FrameWindow(server), w, wakes
    finally:
        loop.call_soon_threadsafe = plain
        w.stop()
        site.close()
        server.stop()


def _drained(server) -> bool:
    buf = server._websock_server._broadcast_buffer
    return bool(buf.generator_cursors) and all(c == buf.message_counter - 1 for c in buf.generator_cursors.values())


def test_a_frame_that_queues_nothing_wakes_no_sender(served):
    server, fw, _, wakes = served
    assert wait_for(lambda: _drained(server), 10)
    fw.flush()  # the messages of the connection's setup
    wakes.clear()
    for _ in range(5):
        with fw.atomic():
            pass
        fw.flush()
    assert wakes == []
    assert server._websock_server._broadcast_buffer.atomic_counter == 0


def test_a_frame_s_messages_go_out_in_one_window_after_it(served):
    server, fw, w, wakes = served
    frame = server.scene.add_frame("/f", show_axes=False)
    assert wait_for(lambda: _drained(server), 10)
    fw.flush()
    windows = w.windows
    wakes.clear()
    with fw.atomic():
        frame.position = (1.0, 0.0, 0.0)
        frame.wxyz = (0.0, 1.0, 0.0, 0.0)
        assert wakes == []  # nothing leaves inside the block
    fw.flush()
    assert len(wakes) == 2  # the block's end, the flush
    assert wait_for(lambda: w.windows == windows + 1, 5)
    assert _drained(server)


def test_a_message_another_thread_queues_during_the_frame_goes_out(served):
    server, fw, w, _ = served
    assert wait_for(lambda: _drained(server), 10)
    windows = w.windows
    with fw.atomic():
        t = threading.Thread(target=lambda: server.scene.add_frame("/other", show_axes=False))
        t.start()
        t.join()
    assert wait_for(lambda: w.windows > windows, 5)
    assert wait_for(lambda: _drained(server), 5)


def test_a_message_waiting_from_before_the_frame_is_not_stranded(served):
    """The sender polled inside the frame's block (nothing to take yet: the block holds it) and
    waits for the wake that ends the block: the block queued nothing, but it still wakes."""
    server, fw, w, _ = served
    assert wait_for(lambda: _drained(server), 10)
    buf = server._websock_server._broadcast_buffer
    hold, held = threading.Event(), threading.Event()

    def block_loop() -> None:  # the sender's loop held until the frame's block is open
        held.set()
        hold.wait(5)

    buf.event_loop.call_soon_threadsafe(block_loop)
    assert held.wait(5)
    windows = w.windows
    server.scene.add_frame("/before", show_axes=False)  # its wake waits behind the held loop
    with fw.atomic():
        hold.set()
        # the sender takes the wake, finds the block open, then waits past its 1/60 s window
        assert not wait_for(lambda: w.windows > windows, 0.2)
    assert wait_for(lambda: w.windows > windows, 2)
    assert wait_for(lambda: _drained(server), 5)


def _client_buffer(server):
    """The watcher's own buffer (each connection has one: its browser's GUI and scene)."""
    states = tuple(server._websock_server._client_state_from_id.values())
    assert len(states) == 1
    return states[0].message_buffer


def test_a_frame_with_broadcast_and_per_browser_messages_wakes_the_sender_once(served):
    from viser import _messages

    server, fw, w, wakes = served
    frame = server.scene.add_frame("/g", show_axes=False)
    assert wait_for(lambda: _drained(server), 10)
    fw.flush()
    client = _client_buffer(server)
    windows = w.windows
    wakes.clear()
    with fw.frame():
        frame.position = (2.0, 0.0, 0.0)
        with fw.atomic():  # the display's own block inside the frame's
            frame.wxyz = (0.0, 1.0, 0.0, 0.0)
        client.push(_messages.RunJavascriptMessage(source="void 0;"))  # a browser's own message
        client.push(_messages.RunJavascriptMessage(source="void 1;"))
        assert wakes == []  # nothing leaves inside the frame
    assert len(wakes) == 1  # one wake: both buffers' events, flushed
    assert wait_for(lambda: w.windows >= windows + 2, 5)  # the broadcast window and the browser's
    assert _drained(server)
    assert client.atomic_counter == 0 and server._websock_server._broadcast_buffer.atomic_counter == 0


def test_a_frame_that_queues_nothing_wakes_no_sender_for_any_buffer(served):
    server, fw, _, wakes = served
    assert wait_for(lambda: _drained(server), 10)
    client = _client_buffer(server)
    with fw.frame():
        pass
    wakes.clear()
    for _ in range(5):
        with fw.frame():
            with fw.atomic():
                pass
    assert wakes == []
    assert client.atomic_counter == 0


def test_a_per_browser_message_queued_by_another_thread_during_the_frame_goes_out(served):
    from viser import _messages

    server, fw, w, _ = served
    assert wait_for(lambda: _drained(server), 10)
    client = _client_buffer(server)
    windows = w.windows
    with fw.frame():
        t = threading.Thread(target=lambda: client.push(_messages.RunJavascriptMessage(source="void 2;")))
        t.start()
        t.join()
        assert not wait_for(lambda: w.windows > windows, 0.1)  # held by the frame
    assert wait_for(lambda: w.windows > windows, 5)


def test_an_exception_inside_the_frame_releases_every_buffer_and_sends(served):
    server, fw, w, _ = served
    frame = server.scene.add_frame("/h", show_axes=False)
    assert wait_for(lambda: _drained(server), 10)
    client = _client_buffer(server)
    windows = w.windows
    with pytest.raises(ZeroDivisionError):
        with fw.frame():
            frame.position = (3.0, 0.0, 0.0)
            raise ZeroDivisionError("a failed frame")
    assert client.atomic_counter == 0 and server._websock_server._broadcast_buffer.atomic_counter == 0
    assert wait_for(lambda: w.windows > windows, 5)
