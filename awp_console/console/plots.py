"""Live plots: fixed-size ring buffers (pure numpy), the spectrum, and the uPlot handles.

Data arrive per control tick (100 Hz) and per accelerometer sample (200 Hz); plots are rebuilt
from the buffers at the display rate by assigning ``handle.data`` (full arrays each time, viser's
fast path, docs/design.md section 6). Time axes show seconds relative to now (-10..0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

WINDOW_S = 10.0
#: a time plot's traces are drawn from their first to their last sample: ends within this of the
#: axis' ends (-WINDOW_S, 0) show the same line (the plot is >= 250 px wide: 40 ms a pixel)
FLAT_END_TOL_S = 0.025
DISPLAY_POINTS = 500  # per series per plot: 4 x 500 float64 = 16 KiB a frame
M3S_TO_LPM = 60000.0


class Ring:
    """Last ``capacity`` samples of ``channels`` values with a time stamp each."""

    def __init__(self, capacity: int, channels: int):
        self.t = np.full(capacity, np.nan)
        self.v = np.full((capacity, channels), np.nan)
        self.n = 0  # samples ever written
        self.capacity = capacity

    def append(self, t_s: float, values: tuple[float, ...]) -> None:
        i = self.n % self.capacity
        self.t[i] = t_s
        self.v[i] = values
        self.n += 1

    def clear(self) -> None:
        self.t[:] = np.nan
        self.v[:] = np.nan
        self.n = 0

    def ordered(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, v) oldest first, only the samples written."""
        if self.n <= self.capacity:
            return self.t[: self.n], self.v[: self.n]
        i = self.n % self.capacity
        return np.concatenate((self.t[i:], self.t[:i])), np.concatenate((self.v[i:], self.v[:i]))

    def window(
        self, now_s: float, window_s: float = WINDOW_S, points: int = DISPLAY_POINTS
    ) -> tuple[np.ndarray, np.ndarray]:
        """Samples of the last ``window_s``, decimated to at most ``points``; t relative to now."""
        t, v = self.ordered()
        keep = t >= now_s - window_s
        t, v = t[keep], v[keep]
        step = max(1, math.ceil(len(t) / points))
        return t[::step] - now_s, v[::step]


def accel_motion(sample, theta5_rad: float) -> tuple[float, float, float]:
    """An accelerometer sample (specific force, basket frame) as the tip's motion in the
    turntable frame, gravity removed: x along the boom, y the slew plane, z up (with x the lift
    plane); what the acceleration plot and the spectrum show."""
    from awp_console.control.accel import tip_accel_turntable

    return tip_accel_turntable(sample, theta5_rad)


def spectrum(samples: np.ndarray, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum (Hann window, mean removed): (omega rad/s, amplitude).

    ``samples`` is (n,) or (n, k); amplitude is scaled so a sine of amplitude A peaks near A.
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    if n < 8:
        return np.zeros(0), np.zeros((0, x.shape[1]))
    w = np.hanning(n)
    xf = np.fft.rfft((x - x.mean(axis=0)) * w[:, None], axis=0)
    amp = 2.0 * np.abs(xf) / w.sum()
    omega = 2 * np.pi * np.fft.rfftfreq(n, 1.0 / rate_hz)
    return omega, amp


def marker(omega: np.ndarray, at: float | None, height: float) -> np.ndarray:
    """A spike series marking ``at`` (rad/s) on the frequency axis: zero elsewhere."""
    out = np.zeros(len(omega))
    if at is None or len(omega) < 2 or not math.isfinite(at):
        return out
    i = int(np.argmin(np.abs(omega - at)))
    out[i] = height
    return out


@dataclass(frozen=True)
class PlotSpec:
    title: str
    labels: tuple[str, ...]
    colors: tuple[str, ...]
    x_label: str = "t (s)"
    y_label: str = ""
    x_range: tuple[float, float] = (-WINDOW_S, 0.0)  # the axis of an empty plot too
    y_soft: tuple[float, float] = (-1.0, 1.0)  # shown at least (no 0..100 on an empty plot)


ACCEL = PlotSpec(
    "tip acceleration", ("ax", "ay", "az"), ("#d62728", "#2ca02c", "#1f77b4"), y_label="m/s^2", y_soft=(-0.5, 0.5)
)
SPECTRUM = PlotSpec(
    "spectrum of tip acceleration",
    ("|ay| slew plane", "|az| lift plane", "slew shaper w", "lift shaper w"),
    ("#2ca02c", "#1f77b4", "#9467bd", "#ff7f0e"),
    x_label="omega (rad/s)",
    y_label="amplitude (m/s^2)",
    x_range=(0.0, 40.0),
    y_soft=(0.0, 0.05),
)
TRACKING = PlotSpec(
    "tracking error", ("|X_d - tip|", "laser to edge"), ("#d62728", "#8c564b"), y_label="m", y_soft=(0.0, 0.1)
)
FLOWS = PlotSpec(
    "flow demand",
    ("lift U", "lift U_s", "slew U", "slew U_s"),
    ("#aec7e8", "#1f77b4", "#98df8a", "#2ca02c"),
    y_label="L/min",
    y_soft=(-10.0, 10.0),
)
#: the last finished test, frozen: its whole run from the start of the move
LAST_WINDOW_S = 10.0
#: a time plot's traces are drawn from their first to their last sample: ends within this of the
#: axis' ends (-WINDOW_S, 0) show the same line (the plot is >= 250 px wide: 40 ms a pixel)
FLAT_END_TOL_S = 0.025
LAST_ACCEL = PlotSpec(
    "last test: tip acceleration",
    ("ax", "ay", "az"),
    ACCEL.colors,
    x_label="t from the start of the move (s)",
    y_label="m/s^2",
    x_range=(0.0, LAST_WINDOW_S),
    y_soft=(-0.5, 0.5),
)
LAST_SPECTRUM = PlotSpec(
    "last test: spectrum after the stop",
    SPECTRUM.labels[:2],
    SPECTRUM.colors[:2],
    x_label="omega (rad/s)",
    y_label="amplitude (m/s^2)",
    x_range=(0.0, 40.0),
    y_soft=(0.0, 0.05),
)
Y_AXIS_PX = 64  # room for tick labels like "-0.25" (a 40 px axis clipped the minus sign)


def add_uplot(gui, spec: PlotSpec, height: int = 170):
    """Create one uPlot chart with empty data (its axes already scaled); returns the handle."""
    series = ({"label": spec.x_label},) + tuple(
        {"label": lab, "stroke": col, "width": 1.5, "spanGaps": False} for lab, col in zip(spec.labels, spec.colors)
    )
    lo, hi = spec.y_soft
    scales = {
        "x": {"time": False, "range": spec.x_range},
        # soft limits (mode 1): the axis spans at least [lo, hi] and grows with the data
        "y": {"range": {"min": {"soft": lo, "mode": 1, "pad": 0.1}, "max": {"soft": hi, "mode": 1, "pad": 0.1}}},
    }
    axes = ({"label": spec.x_label, "size": 44}, {"label": spec.y_label, "size": Y_AXIS_PX, "labelSize": 18})
    return gui.add_uplot(
        data=empty_data(spec),
        series=series,
        title=spec.title,
        height=height,
        scales=scales,
        axes=axes,
        legend={"show": True},
    )


def empty_data(spec: PlotSpec) -> tuple[np.ndarray, ...]:
    """An empty plot's data: its x axis, zero traces."""
    return (np.array(spec.x_range, dtype=float),) + tuple(np.zeros(2) for _ in spec.labels)


def as_data(t: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, ...]:
    """uPlot data tuple (x first)."""
    if len(t) < 2:
        return tuple(np.zeros(2) for _ in range(cols.shape[1] + 1))
    return (np.ascontiguousarray(t, dtype=float),) + tuple(
        np.ascontiguousarray(cols[:, j], dtype=float) for j in range(cols.shape[1])
    )


def flat_key(t: np.ndarray, cols: np.ndarray, window_s: float = WINDOW_S) -> tuple[float, ...] | None:
    """The constants of a time plot (t relative to now, s) whose every trace is one constant
    over the whole window: the x axis is fixed, so the page draws the same lines for any such
    data with the same constants. None when a sample differs (a NaN always does) or the traces
    do not span the window: such data must be sent."""
    if len(t) < 2 or t[0] > -window_s + FLAT_END_TOL_S or t[-1] < -FLAT_END_TOL_S:
        return None
    first = cols[0]
    if not bool(np.all(cols == first)):
        return None
    return tuple(first.tolist())


class TimePlots:
    """Sends the live time plots' data, except a flat plot already showing the same constants
    (a machine at rest: the tracking error and flow plots are flat zeros at 10 Hz otherwise)."""

    def __init__(self) -> None:
        self._flat: dict[int, tuple[float, ...] | None] = {}  # per handle: flat_key last sent

    def send(self, handle, t: np.ndarray, cols: np.ndarray) -> bool:
        """Assign ``handle.data`` from (t, cols) unless it would draw what the page shows."""
        key = flat_key(t, cols)
        if key is not None and self._flat.get(id(handle)) == key:
            return False
        self._flat[id(handle)] = key
        handle.data = as_data(t, cols)
        return True
