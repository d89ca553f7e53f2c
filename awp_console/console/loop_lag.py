"""How late the web server's event loop runs: the page input channel's snapshots, every GUI
event and every outgoing display frame share that one loop, so its lag is the delay the
operator's hand meets on the server. The display backs off while the lag is high
(:class:`awp_console.console.display.AdaptiveRate`).

Two measures, the larger counts:

- busy spans: how long the loop ran callbacks between two waits in its selector (the loop's
  selector is wrapped, :class:`_TimedSelector`): an event that arrived meanwhile waited at most
  that long. Exact, and no extra wake of the loop. A span still running counts up to now.
- a probe: a small task sleeps :data:`PROBE_PERIOD_S` on the loop and records how much longer it
  took, which also sees a loop woken late (its thread not scheduled, the interpreter held by
  another thread) and a loop whose selector could not be wrapped. A lag reads up to one period
  short here; the spans read it whole.

The probe slept 20 ms alone: 50 wakes a second of a loop otherwise woken about 25 times a
second at rest, each about 0.1 ms of CPU on the 2-core test machine (a classroom's 40 stations
probed every 50 ms for that). With the spans it sleeps 50 ms everywhere (issue 15).
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import deque

PROBE_PERIOD_S = 0.05
#: a busy span shorter than this is not recorded (the thresholds that matter are tens of ms)
SPAN_MIN_S = 0.002


class _TimedSelector:
    """A selector that tells ``lag`` when its loop stops and starts running callbacks."""

    def __init__(self, selector, lag: LoopLag):
        self._selector = selector
        self._lag = lag

    def select(self, timeout=None):
        lag = self._lag
        t = time.monotonic()
        since = lag._busy_since
        if since is not None and t - since >= SPAN_MIN_S:
            lag.add(t, t - since, probe=False)
        lag._busy_since = None
        try:
            return self._selector.select(timeout)
        finally:
            lag._busy_since = time.monotonic()

    def __getattr__(self, name):  # register, unregister, close, get_map, ...
        return getattr(self._selector, name)


class LoopLag:
    def __init__(self, window_s: float = 5.0, period_s: float = PROBE_PERIOD_S):
        self.window_s = window_s
        #: the probe's sleep, s: a longer one wakes the loop less often (the classroom: one loop
        #: per station) and reads a lag up to this much short
        self.period_s = period_s
        self._lags: deque[tuple[float, float]] = deque()  # (monotonic time, lag s)
        self._lock = threading.Lock()
        self._future = None
        #: when the loop left its selector to run callbacks (None: waiting in it, or not wrapped)
        self._busy_since: float | None = None
        self.spans = False  # the loop's selector is wrapped (busy spans measured)
        self._probe_t: float | None = None  # the probe's last report

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Run the probe on ``loop`` (another thread's running loop) and time its busy spans."""
        loop.call_soon_threadsafe(self._wrap_selector, loop)
        self._future = asyncio.run_coroutine_threadsafe(self._probe(), loop)

    def _wrap_selector(self, loop) -> None:
        """In the loop's thread, between two selects: time the waits of its selector (asyncio's
        selector loops keep it as ``_selector``; another loop is probed only)."""
        sel = getattr(loop, "_selector", None)
        if sel is None or not callable(getattr(sel, "select", None)) or isinstance(sel, _TimedSelector):
            return
        self._busy_since = time.monotonic()
        loop._selector = _TimedSelector(sel, self)
        self.spans = True

    def stop(self) -> None:
        if self._future is not None:
            self._future.cancel()

    async def _probe(self) -> None:
        while True:
            period = self.period_s
            t0 = time.monotonic()
            await asyncio.sleep(period)
            t1 = time.monotonic()
            self.add(t1, max(0.0, t1 - t0 - period))

    def add(self, t_s: float, lag_s: float, probe: bool = True) -> None:
        """Record a lag at ``t_s``: the probe's (``probe``) or a busy span's."""
        with self._lock:
            if probe:
                self._probe_t = t_s
            self._lags.append((t_s, lag_s))
            while self._lags and self._lags[0][0] < t_s - self.window_s:
                self._lags.popleft()

    def recent_max(self, now_s: float, window_s: float = 1.0) -> float | None:
        """The longest lag in the last ``window_s``; None before the probe has run. A probe that
        has not come back counts as lagging since its last report, a busy span still running as
        lagging since it began."""
        since = self._busy_since
        running = 0.0 if since is None else max(0.0, now_s - since)
        with self._lock:
            last_t = self._probe_t
            if last_t is None:
                return None
            worst, since = 0.0, now_s - window_s
            for t, lag in reversed(self._lags):  # newest first: only the window's (of 5 s) are read
                if t < since:
                    break
                if lag > worst:
                    worst = lag
        return max(worst, running, now_s - last_t - self.period_s)
