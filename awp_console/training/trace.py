"""An attempt's trace: one row per control tick of the operator's input and the machine's state.

Columns (:data:`COLUMNS`, SI units): the input (sticks, enable, e-stop, e-stop reset, cartesian
mode), the true tip (twin) or the controller's estimate, the measured joints and basket heading,
the valve demands, the tip acceleration's magnitude (gravity removed), what the machine showed
(motion allowed, an alarm, a latched fault, e-stop latched), whether an injected fault was active,
the laser dot on the building face (NaN without one) and the load-cell reading.
Stored as one compressed ``.npz`` blob (:func:`to_blob`, :func:`from_blob`).
"""

from __future__ import annotations

import io
import math

import numpy as np

from awp_console.control.accel import tip_accel_turntable

COLUMNS = (
    "t_s",
    "stick_1x",
    "stick_1y",
    "stick_2x",
    "stick_2y",
    "enable",
    "estop",
    "reset",
    "cartesian",
    "tip_x_m",
    "tip_y_m",
    "tip_z_m",
    "heading_rad",
    "theta1_rad",
    "theta2_rad",
    "l3_m",
    "theta5_rad",
    "q_slew_m3s",
    "q_lift_m3s",
    "q_tele_m3s",
    "q_yaw_m3s",
    "accel_mps2",
    "motion",
    "alarm",
    "fault",
    "estop_latched",
    "injected",
    "dot_x_m",
    "dot_y_m",
    "dot_z_m",
    "load_kg",
)
INDEX = {name: i for i, name in enumerate(COLUMNS)}
NAN = float("nan")


def tip_of(snap) -> tuple[float, float, float]:
    """The true tip (twin) or the controller's estimate, O0, m (NaN before the first status)."""
    tr = snap.truth
    if tr is not None and getattr(tr, "tip", None) is not None:
        t = tr.tip
        return float(t[0]), float(t[1]), float(t[2])
    st = snap.status
    if st is None:
        return NAN, NAN, NAN
    p = st.tip
    return p.x, p.y, p.z


def row(snap, t_s: float, *, reset: bool, injected: bool, dot=None) -> list[float]:
    """One trace row of ``snap`` at attempt time ``t_s``."""
    cmd, st, fr, d = snap.command, snap.status, snap.frame, snap.demands
    s = cmd.sticks
    x, y, z = tip_of(snap)
    if st is not None:
        j = st.joints
        joints = [j.theta1 + j.theta5, j.theta1, j.theta2, j.l3, j.theta5]
        flags = [float(st.enabled), float(bool(st.alarms)), float(bool(st.faults)), float(st.estop_latched)]
    else:
        joints = [NAN] * 5
        flags = [0.0, 0.0, float(bool(snap.faults)), 0.0]
    acc = NAN
    if fr is not None and fr.accel:
        a = tip_accel_turntable(fr.accel[-1], fr.theta5_rad.value)
        acc = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    load = fr.load_kg.value if fr is not None and fr.load_kg is not None else NAN
    dx, dy, dz = (NAN, NAN, NAN) if dot is None else (float(dot[0]), float(dot[1]), float(dot[2]))
    return [
        t_s,
        s[0],
        s[1],
        s[2],
        s[3],
        float(cmd.enable),
        float(cmd.estop),
        float(reset),
        float(cmd.mode == "cartesian"),
        x,
        y,
        z,
        *joints,
        d.slew_m3s,
        d.lift_m3s,
        d.tele_m3s,
        d.yaw_m3s,
        acc,
        *flags,
        float(injected),
        dx,
        dy,
        dz,
        load,
    ]


class Trace:
    """Rows appended tick by tick; ``col(name)`` as a numpy array."""

    def __init__(self, rows: list[list[float]] | np.ndarray | None = None):
        self._rows: list[list[float]] = [] if rows is None else [list(r) for r in np.asarray(rows).tolist()]
        self._array: np.ndarray | None = None

    def append(self, r: list[float]) -> None:
        self._rows.append(r)
        self._array = None

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def array(self) -> np.ndarray:
        if self._array is None:
            self._array = np.array(self._rows, dtype=float).reshape(len(self._rows), len(COLUMNS))
        return self._array

    def col(self, name: str) -> np.ndarray:
        return self.array[:, INDEX[name]]

    def as_dict(self) -> dict[str, np.ndarray]:
        a = self.array
        return {name: a[:, i] for i, name in enumerate(COLUMNS)}


def to_blob(trace: Trace) -> bytes:
    """The trace as a compressed ``.npz`` (array ``trace``, names in ``columns``)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, trace=trace.array, columns=np.array(COLUMNS))
    return buf.getvalue()


def from_blob(blob: bytes) -> Trace:
    """A trace from :func:`to_blob`'s bytes (columns matched by name; missing ones NaN)."""
    with np.load(io.BytesIO(blob), allow_pickle=False) as z:
        a, names = z["trace"], [str(n) for n in z["columns"]]
    out = np.full((a.shape[0], len(COLUMNS)), np.nan)
    for i, name in enumerate(names):
        if name in INDEX:
            out[:, INDEX[name]] = a[:, i]
    return Trace(out)
