"""Status texts shown through panels.show_text: a text already shown costs no markdown parse and
no message; a changed one goes out."""

from __future__ import annotations

import pytest

from awp_console.console import panels as pn


@pytest.fixture
def server():
    import viser

    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield s
    finally:
        s.stop()


def test_an_unchanged_text_is_neither_parsed_nor_sent(server, monkeypatch):
    from viser import _gui_handles

    parsed: list[str] = []
    parse = _gui_handles._parse_markdown

    def counted(content, image_root):
        parsed.append(content)
        return parse(content, image_root)

    monkeypatch.setattr(_gui_handles, "_parse_markdown", counted)
    md = server.gui.add_markdown("a")
    parsed.clear()  # its creation's
    buf = server._websock_server._broadcast_buffer
    n = buf.message_counter
    pn.show_text(md, "a")
    assert (parsed, buf.message_counter) == ([], n)
    pn.show_text(md, "**b**")
    assert parsed == ["**b**"] and md.content == "**b**"
    assert buf.message_counter == n + 1
    pn.show_text(md, "**b**")
    assert parsed == ["**b**"] and buf.message_counter == n + 1
