"""The shaper kinds, as data the config layer owns (an exercise's ``shaper:`` is checked against it).

The one kind list: ``awp_console.control.shapers.SHAPERS`` (the shaper table) has exactly these
kinds in this order (checked when it is imported) and re-exports this tuple as ``SHAPER_KINDS``,
so config never imports control.
"""

from __future__ import annotations

#: in the order the console lists them
SHAPER_KINDS: tuple[str, ...] = ("none", "zv", "tvzv", "zvd", "ei")

__all__ = ["SHAPER_KINDS"]
