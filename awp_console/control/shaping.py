"""Input shapers: ZV, ZVD, EI and the paper's time-varying ZV (section III.E, eqs. 14-19).

The pieces, one job each:

- :mod:`awp_console.control.shapers`: the shapers as pure functions in one table (``SHAPERS``;
  ``SHAPER_KINDS`` is derived from it);
- :mod:`awp_console.control.residual`: the Singer-Seering residual vibration and the
  insensitivity band;
- :mod:`awp_console.control.shaper_table`: eq. 14's calibration table, looked up at l3,
  elevation and payload (trilinear);
- :mod:`awp_console.control.axis_shaper`: :class:`AxisShaper`, one flow demand shaped at the
  control rate.

This module gathers them under the name the rest of the code has always imported.
"""

from __future__ import annotations

from awp_console.control.axis_shaper import (
    DESIGN_RESOLUTION_KG,
    DESIGN_RESOLUTION_L3_M,
    DESIGN_RESOLUTION_RAD,
    AxisShaper,
)
from awp_console.control.residual import insensitive_band, residual_vibration
from awp_console.control.shaper_table import TableGrid, design_for_l3, max_zv_delay, table_grid
from awp_console.control.shapers import (
    EI_MAX_ZETA,
    KINDS,
    SHAPER_KINDS,
    SHAPERS,
    Impulses,
    ShaperDef,
    ei,
    none,
    zv,
    zvd,
)

__all__ = [
    "KINDS",
    "SHAPER_KINDS",
    "SHAPERS",
    "ShaperDef",
    "AxisShaper",
    "zv",
    "zvd",
    "ei",
    "none",
    "residual_vibration",
    "insensitive_band",
    "design_for_l3",
    "max_zv_delay",
    "EI_MAX_ZETA",
    "TableGrid",
    "table_grid",
    "Impulses",
    "DESIGN_RESOLUTION_KG",
    "DESIGN_RESOLUTION_L3_M",
    "DESIGN_RESOLUTION_RAD",
]
