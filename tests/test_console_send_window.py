"""The sender's window loop (awp_console.console.send_window): viser's own buffers, messages and
event loop; a real viser server and websocket client for the parts that need one."""

from __future__ import annotations

import asyncio
import threading
import time

import pytest
from viser import _messages
from viser.infra._async_message_buffer import AsyncMessageBuffer

from awp_console.console import send_window


def _msg(name: str, x: float = 0.0):
    return _messages.SetPositionMessage(name, (x, 0.0, 0.0))


def _names(window) -> list[str]:
    return [getattr(m, "name", type(m).__name__) for m in window]


async def _next(gen, timeout_s: float = 1.0):
    return await asyncio.wait_for(gen.__anext__(), timeout_s)


def _run(coro_fn, *, persistent: bool = True):
    async def main():
        buf = AsyncMessageBuffer(asyncio.get_running_loop(), persistent_messages=persistent)
        return await coro_fn(buf)

    return asyncio.run(main())


@pytest.fixture(autouse=True)
def _installed():
    send_window.install()


def test_the_backlog_marker_comes_right_after_the_connect_time_backlog():
    marker = _messages.RemoveSceneNodeMessage("/marker")

    async def body(buf):
        for i in range(3):
            buf.push(_msg(f"/old{i}"))
        gen = buf.window_generator(7, backlog_done_message=marker)
        buf.push(_msg("/live"))  # after connect, before the first window: after the marker
        first = await _next(gen)
        second = await _next(gen)
        await gen.aclose()
        return first, second

    first, second = _run(body)
    assert _names(first) == ["/old0", "/old1", "/old2", "/marker"]
    assert _names(second) == ["/live"]


def test_a_block_holds_its_messages_and_they_go_out_in_one_window_after_it():
    async def body(buf):
        gen = buf.window_generator(1)
        buf.push(_msg("/a"))
        assert _names(await _next(gen)) == ["/a"]
        buf.atomic_start()
        for name in ("/b", "/c", "/d"):
            buf.push(_msg(name))
        task = asyncio.ensure_future(gen.__anext__())
        await asyncio.sleep(0.1)
        held = task.done()
        buf.atomic_end()
        window = await asyncio.wait_for(task, 1.0)
        await gen.aclose()
        return held, window

    held, window = _run(body)
    assert not held  # nothing left inside the block
    assert _names(window) == ["/b", "/c", "/d"]


def test_a_window_stops_at_the_buffer_s_window_size():
    async def body(buf):
        buf.max_window_size = 4
        for i in range(10):
            buf.push(_msg(f"/n{i}"))
        gen = buf.window_generator(1)
        sizes = [len(await _next(gen)) for _ in range(3)]
        await gen.aclose()
        return sizes

    assert _run(body) == [4, 4, 2]


def test_a_message_excluded_for_this_client_is_skipped_and_passed():
    async def body(buf):
        gen = buf.window_generator(5)
        excluded = _msg("/mine")
        excluded.excluded_self_client = 5
        buf.push(excluded)
        buf.push(_msg("/other"))
        window = await _next(gen)
        cursor = buf.generator_cursors[5]
        await gen.aclose()
        return window, cursor, buf.message_counter

    window, cursor, counter = _run(body)
    assert _names(window) == ["/other"]
    assert cursor == counter - 1  # the skipped message is consumed too: the floor moves past it


def test_a_buffer_that_does_not_persist_pops_what_it_sent():
    async def body(buf):
        gen = buf.window_generator(1)
        buf.push(_msg("/a"))
        buf.push(_msg("/b"))
        window = await _next(gen)
        left = dict(buf.message_from_id)
        await gen.aclose()
        return window, left

    window, left = _run(body, persistent=False)
    assert _names(window) == ["/a", "/b"]
    assert left == {}


def test_two_connections_waiting_on_one_buffer_both_get_a_push_from_another_thread():
    """The buffer's message event is shared: one connection clearing it must not strand the other."""

    async def body(buf):
        gens = [buf.window_generator(cid) for cid in (1, 2)]
        tasks = [asyncio.ensure_future(g.__anext__()) for g in gens]
        await asyncio.sleep(0.05)  # both wait on the event
        threading.Thread(target=buf.push, args=(_msg("/x"),)).start()
        windows = await asyncio.wait_for(asyncio.gather(*tasks), 2.0)
        # and again, now that one of them may have cleared the event first
        tasks = [asyncio.ensure_future(g.__anext__()) for g in gens]
        await asyncio.sleep(0.05)
        threading.Thread(target=buf.push, args=(_msg("/y"),)).start()
        windows += await asyncio.wait_for(asyncio.gather(*tasks), 2.0)
        for g in gens:
            await g.aclose()
        return windows, dict(buf.generator_cursors)

    windows, cursors = _run(body)
    assert [_names(w) for w in windows] == [["/x"], ["/x"], ["/y"], ["/y"]]
    assert cursors == {}  # both connections' floors dropped when their loops ended


def test_a_done_buffer_ends_a_waiting_loop():
    async def body(buf):
        gen = buf.window_generator(1)
        task = asyncio.ensure_future(gen.__anext__())
        await asyncio.sleep(0.05)
        buf.set_done()
        try:
            await asyncio.wait_for(task, 1.0)
        except StopAsyncIteration:
            return "ended", dict(buf.generator_cursors)
        return "window", dict(buf.generator_cursors)

    assert _run(body) == ("ended", {})


def test_a_held_block_with_a_message_waiting_does_not_spin_viser_s_thread():
    """A real server and browser connection: while a block holds a queued message the sender
    waits (a loop polling it would run viser's thread flat out)."""
    import viser

    from awp_console.console.access import OriginPolicy
    from awp_console.console.browser import Watcher, wait_for
    from awp_console.console.web import Site

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    site = Site(
        server, OriginPolicy.for_console("127.0.0.1", server.get_port()), dict, lambda *a: None, lambda *a: None
    )
    w = Watcher(f"http://127.0.0.1:{server.get_port()}").start()
    try:
        assert wait_for(lambda: w.windows > 0, 20)
        frame = server.scene.add_frame("/f", show_axes=False)
        buf = server._websock_server._broadcast_buffer
        thread = server._websock_server._server_thread
        assert wait_for(lambda: all(c == buf.message_counter - 1 for c in buf.generator_cursors.values()), 10)
        windows = w.windows
        buf.atomic_start()
        frame.position = (1.0, 2.0, 3.0)
        cpu0, t0 = _thread_cpu_s(thread), time.monotonic()
        time.sleep(0.5)
        busy = (_thread_cpu_s(thread) - cpu0) / (time.monotonic() - t0)
        sent_inside = w.windows - windows
        buf.atomic_end()
        assert wait_for(lambda: w.windows > windows, 5)
    finally:
        w.stop()
        site.close()
        server.stop()
    assert sent_inside == 0
    assert busy < 0.3, f"viser's thread ran {busy:.0%} of the time while the block was held"


def _thread_cpu_s(thread) -> float:
    with open(f"/proc/self/task/{thread.native_id}/schedstat") as f:
        return int(f.read().split()[0]) / 1e9
