"""Real-time scheduling for the pacer threads (docs/interfaces.md, "Control loop", Real-time).

A machine loop's pacer competes for the cores with everything else on the PC: the console's
display and web threads, other stations' processes, the browser. Under the normal policy the
scheduler may leave a woken pacer waiting behind them for tens of milliseconds, and the loop
stops the boom when a tick starts more than ``safety.loop_overrun_s`` late. The display also
reads the pacer's lateness as load and slows down. So each pacer thread asks for the first-in,
first-out real-time policy (SCHED_FIFO) at a low real-time priority as it starts: a runnable
pacer then takes a core at once. It holds a core only for its tick (a few ms per 10 ms period)
and sleeps between ticks; Linux keeps 5 % of every second for normal threads in any case
(``sched_rt_runtime_us``).

A real-time thread that never sleeps would keep every normal thread off its core: the web
server's, the one that takes a browser's E-STOP. So a pacer running behind (an overloaded PC:
its ticks take longer than their period) still sleeps :data:`MIN_YIELD_SHARE` of a period after
each tick; it then falls further behind and the loop's overrun stop ends motion, as under the
normal policy, while input and the pages keep at least that share of its core.

The OS grants the policy to root or with CAP_SYS_NICE or an RLIMIT_RTPRIO (``ulimit -r``) of
at least the priority; otherwise the pacer stays under the normal policy, logged once. The
environment variable ``AWP_RT_PRIORITY`` sets the priority, 1-99; 0 keeps the normal policy.
"""

from __future__ import annotations

import logging
import os
import threading

from awp_console.errors import InputError

ENV = "AWP_RT_PRIORITY"
DEFAULT_PRIORITY = 10  # above every normal thread, below the kernel's own real-time threads
FIFO, NORMAL = "fifo", "normal"
MIN_YIELD_SHARE = 0.1  # of a control period: what a real-time pacer sleeps after a tick at the least

log = logging.getLogger(__name__)
_refusals_logged: set[str] = set()
_lock = threading.Lock()


def wanted_priority() -> int:
    """The pacers' real-time priority from ``AWP_RT_PRIORITY`` (unset: the default; 0: none).
    Raises InputError naming the variable on anything but an integer 0-99."""
    text = os.environ.get(ENV, "").strip()
    if not text:
        return DEFAULT_PRIORITY
    try:
        priority = int(text)
    except ValueError:
        raise InputError(f"{ENV}={text!r}: not an integer 0-99 (0: no real-time priority)") from None
    if not 0 <= priority <= 99:
        raise InputError(f"{ENV}={priority}: out of 0-99 (0: no real-time priority)")
    return priority


def promote(priority: int) -> str:
    """Run the calling thread under SCHED_FIFO at ``priority`` (0: leave it normal). Returns the
    policy the thread runs under: :data:`FIFO` or :data:`NORMAL` (refused, or no such policy).
    Never raises: a pacer thread that died here would leave its loop without ticks."""
    setter = getattr(os, "sched_setscheduler", None)
    if priority <= 0 or setter is None:
        return NORMAL
    try:
        setter(0, os.SCHED_FIFO, os.sched_param(priority))  # pid 0: the calling thread (Linux)
    except Exception as e:  # noqa: BLE001 - whatever the OS or a platform says: the pacer paces on, normal
        reason = (e.strerror if isinstance(e, OSError) else None) or f"{type(e).__name__}: {e}"
        with _lock:
            first = reason not in _refusals_logged
            _refusals_logged.add(reason)
        if first:
            log.info(
                "pacer: real-time priority %d refused (%s): the loop runs under the normal policy "
                "(grant CAP_SYS_NICE or ulimit -r %d, or set %s=0 to silence this)",
                priority,
                reason,
                priority,
                ENV,
            )
        return NORMAL
    return FIFO


def pause_s(until_next_s: float, period_s: float, policy: str) -> float:
    """How long a pacer sleeps after a tick, ``until_next_s`` before the next deadline (negative:
    behind): that long, and under :data:`FIFO` at least :data:`MIN_YIELD_SHARE` of a period (a
    real-time pacer running behind still yields its core)."""
    if policy == FIFO:
        floor = MIN_YIELD_SHARE * period_s
        return floor if until_next_s < floor else until_next_s
    return until_next_s


def current_policy() -> str:
    """The calling thread's policy: :data:`FIFO` or :data:`NORMAL`."""
    getter = getattr(os, "sched_getscheduler", None)
    if getter is None:
        return NORMAL
    return FIFO if getter(0) == os.SCHED_FIFO else NORMAL
