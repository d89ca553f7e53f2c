"""How late the web server's event loop runs: the page input channel's snapshots, every GUI
event and every outgoing display frame share that one loop, so its lag is the delay the
operator's hand meets on the server. A small task sleeps :data:`PROBE_PERIOD_S` on the loop and
records how much longer it took; the display backs off while the lag is high
(:class:`awp_console.console.display.AdaptiveRate`).
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import deque

PROBE_PERIOD_S = 0.02


class LoopLag:
    def __init__(self, window_s: float = 5.0, period_s: float = PROBE_PERIOD_S):
        self.window_s = window_s
        #: the probe's sleep, s: a longer one wakes the loop less often (the classroom: one loop
        #: per station) and reads a lag up to this much short
        self.period_s = period_s
        self._lags: deque[tuple[float, float]] = deque()  # (monotonic time, lag s)
        self._lock = threading.Lock()
        self._future = None

    def start(self, loop: asyncio.AbstractEventLoop) -> None:
        """Run the probe on ``loop`` (another thread's running loop)."""
        self._future = asyncio.run_coroutine_threadsafe(self._probe(), loop)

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

    def add(self, t_s: float, lag_s: float) -> None:
        with self._lock:
            self._lags.append((t_s, lag_s))
            while self._lags and self._lags[0][0] < t_s - self.window_s:
                self._lags.popleft()

    def recent_max(self, now_s: float, window_s: float = 1.0) -> float | None:
        """The longest lag in the last ``window_s``; None before the probe has run. A probe that
        has not come back counts as lagging since its last report."""
        with self._lock:
            if not self._lags:
                return None
            last_t = self._lags[-1][0]
            worst, since = 0.0, now_s - window_s
            for t, lag in reversed(self._lags):  # newest first: only the window's (of 5 s) are read
                if t < since:
                    break
                if lag > worst:
                    worst = lag
        return max(worst, now_s - last_t - self.period_s)
