"""The distances a trainee judges by eye, as text: laser dot to the edge, to the start and end
targets, and the basket to the wall (pure; the display shows it under Drive)."""

from __future__ import annotations

import numpy as np

from awp_console.training.scenarios import distance_to_polyline


def describe(laser, tip: np.ndarray | None, building) -> str:
    """Two lines, always (the panel below never jumps). ``laser`` is (origin, hit) or None."""
    if tip is None or building is None:
        wall = "basket to wall: -"
    else:
        gap = building.x_min - float(tip[0])
        wall = f"basket to wall: **{gap:.2f} m**" if gap >= 0 else f"basket **{-gap:.2f} m past the wall face**"
    if laser is None or building is None:
        return f"**laser dot**: not on the wall  \n{wall}"
    hit = np.asarray(laser[1], dtype=float)
    path = building.edge_path
    edge = distance_to_polyline(hit, path)
    start = float(np.linalg.norm(hit - path[0]))
    end = float(np.linalg.norm(hit - path[-1]))
    return f"**laser dot**: edge {edge:.2f} m, start (green) {start:.2f} m, end (red) {end:.2f} m  \n{wall}"
