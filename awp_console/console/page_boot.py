"""The boot script in the page's ``<head>`` (``static/awp_boot.js``): it runs before viser's
client, so it can set the render resolution of a software WebGL renderer and govern how much
of the page's main thread the 3D view may take (the operator's input needs the rest).

:func:`insert` rewrites viser's ``index.html`` response; :mod:`web` calls it from its HTTP gate.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

from awp_console.console import page_layout
from awp_console.console.options import DISPLAY_HZ

SCRIPT = Path(__file__).with_name("static") / "awp_boot.js"
#: a software renderer draws at this fraction of the device pixel ratio (pixels cost 4x less)
RENDER_SCALE = 0.5
#: frames may take at most this share of the page's main thread
FRAME_DUTY = 0.5
#: a software renderer's frame cap is the console's display rate but never below this: the
#: camera the user turns between the console's frames stays smooth (a 2 Hz test console)
MIN_FRAME_CAP_HZ = 30.0
TITLE = "awp-console"


def frame_cap_hz(display_hz: float) -> float:
    """The most frames a second a software renderer draws for a console at ``display_hz``."""
    return max(float(display_hz), MIN_FRAME_CAP_HZ)


def boot_tag(render_scale: float = RENDER_SCALE, duty: float = FRAME_DUTY, max_hz: float = DISPLAY_HZ) -> bytes:
    """The boot script's tag; ``max_hz``: the most frames a software renderer draws a second
    (the console's display rate; 0: no cap)."""
    if not 0.0 < render_scale <= 1.0 or not 0.0 < duty <= 1.0:
        raise ValueError(f"render_scale {render_scale} and duty {duty} must be in (0, 1]")
    if not (max_hz == 0.0 or 1.0 <= max_hz <= 240.0):
        raise ValueError(f"max_hz {max_hz} must be 0 (no cap) or in [1, 240]")
    src = SCRIPT.read_text(encoding="utf-8").replace(
        "__AWP_BOOT_CONFIG__", json.dumps({"render_scale": render_scale, "duty": duty, "max_hz": max_hz})
    )
    style = page_layout.safety_style()
    return b"<style>" + style.encode("utf-8") + b"</style><script>" + src.encode("utf-8") + b"</script>"


def insert(html: bytes, tag: bytes) -> bytes:
    """``html`` with ``tag`` as the first element of its ``<head>`` (unchanged if it has none)."""
    lower = html.lower()
    at = lower.find(b"<head")
    if at < 0:
        return html
    end = html.find(b">", at)
    if end < 0:
        return html
    return html[: end + 1] + tag + html[end + 1 :]


def rewrite_response(response, tag: bytes):
    """viser's response for the page, with the boot script inserted (gzip kept if it was)."""
    from websockets.datastructures import Headers
    from websockets.http11 import Response

    headers = response.headers
    if not headers.get("Content-Type", "").startswith("text/html") or response.status_code != 200:
        return response
    gz = headers.get("Content-Encoding", "identity") == "gzip"
    body = gzip.decompress(response.body) if gz else response.body
    body = insert(body, tag)
    if gz:
        body = gzip.compress(body, mtime=0)
    new = Headers({k: v for k, v in headers.raw_items() if k.lower() != "content-length"})
    new["Content-Length"] = str(len(body))
    new["Cache-Control"] = "no-store"
    return Response(response.status_code, response.reason_phrase, new, body)
