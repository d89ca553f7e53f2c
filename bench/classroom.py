"""Classroom: how many operator stations (a twin + its controller each, as bench/closed_loop.py
makes them) one process steps at real time at 100 Hz on this machine.

The per-station tick cost in batch gives a first guess; then N stations are stepped paced to
the wall clock (every 10 ms all N loops tick, round robin, then the pacer waits for the next
deadline) for a few seconds; N grows while a run keeps up with time to spare and shrinks when it does not
(kept up: at the end no more than one tick behind, never more than 50 ms behind on the way). Each station drives its own
stick pattern (a different phase of the closed-loop bench's). The largest N
that kept up there is "classroom_bare_twins_realtime" (one stepping thread, nothing else).

The classroom itself (``serve --classroom``, :mod:`awp_console.console.classroom`) runs more
per station: its own paced loop thread, a display thread pushing frames at the display rate and
a viser server. :func:`run_consoles` starts that runtime (no browser) for N stations, for a few
seconds each trial, and counts a station as real time when its twin's clock kept up with the
wall clock (no overrun, never more than 50 ms late); "classroom_twins_realtime" is the largest N
where every station did, "classroom_display_hz_min" the slowest station's display rate there.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from awp_console.bench.closed_loop import command, make_loop

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine
    from awp_console.control.controller import OperatorCommand
    from awp_console.runtime import MachineLoop

RUN_S = 4.0  # paced seconds per trial
MAX_LAG_S = 0.05
MAX_TRIALS = 6


def _trial(loops, cmds, run_s: float) -> tuple[bool, float]:
    """Step ``loops`` paced at their rate for ``run_s``; (kept up, busy share of the period)."""
    dt = loops[0].dt_s
    ticks = round(run_s / dt)
    busy = 0.0
    start = time.perf_counter()
    for k in range(ticks):
        t0 = time.perf_counter()
        for i, lp in enumerate(loops):
            # refreshed every tick as the console does (one set every 2 s reads as a stale command)
            lp.set_command(cmds[i][(k // 200) % len(cmds[i])])
            lp.step()
        t1 = time.perf_counter()
        busy += t1 - t0
        deadline = start + (k + 1) * dt
        if t1 - deadline > MAX_LAG_S:
            return False, busy / (t1 - start)
        if deadline > t1:
            time.sleep(deadline - t1)
    end = time.perf_counter()
    return end - (start + ticks * dt) <= dt, busy / (end - start)


def run() -> dict[str, float]:
    from awp_console.config import load_machine

    machine = load_machine("awp24")
    probe = make_loop(machine)
    probe.step()
    t0 = time.perf_counter()
    for _ in range(300):
        probe.step()
    per_tick = (time.perf_counter() - t0) / 300
    n = max(1, int(0.85 * probe.dt_s / per_tick))
    loops: list[MachineLoop] = []
    cmds: list[list[OperatorCommand]] = []
    best, best_share = 0, 0.0
    for _ in range(MAX_TRIALS):
        while len(loops) < n:
            i = len(loops)
            loops.append(make_loop(machine, seed=i + 1))
            cmds.append([command(200 * j, phase=i) for j in range(4)])
            loops[-1].step()
        ok, share = _trial(loops[:n], cmds[:n], RUN_S)
        if ok:
            if n > best:
                best, best_share = n, share
            grow = int(n * 0.9 / max(share, 1e-3))
            if share > 0.8 or grow <= n:
                break
            n = grow
        else:
            n = max(1, min(n - 1, int(n * 0.85)))
            if n <= best:
                break
    faults = [f for lp in loops for f in lp.loop_faults]
    if faults:
        raise RuntimeError(f"bench.classroom: a station's loop reported a fault: {faults[-1]}")
    consoles = run_consoles(machine, first_guess=max(1, int(0.5 * best)))
    return {"classroom_bare_twins_realtime": float(best), "classroom_busy_share": best_share, **consoles}


CONSOLE_RUN_S = 4.0
CONSOLE_WARMUP_S = 1.0


def _console_trial(machine: AwpMachine, n: int) -> tuple[bool, float]:
    """N classroom stations for CONSOLE_RUN_S: (all kept up, slowest display rate Hz)."""
    from awp_console.console.classroom import Classroom
    from awp_console.console.options import ServeOptions

    room = Classroom(machine, ServeOptions(port=0), tuple(f"t{i}" for i in range(n)), with_instructor=False)
    try:
        room.start()  # no browser holds control: each twin and controller runs at rest
        time.sleep(CONSOLE_WARMUP_S)
        start = [(time.perf_counter(), c.loop.link.time_s, c.loop.overruns, c.frames) for c in room.consoles]
        for c in room.consoles:
            c.loop.max_late_s = 0.0
        time.sleep(CONSOLE_RUN_S)
        ok, hz = True, float("inf")
        for (w0, t0, o0, f0), c in zip(start, room.consoles):
            wall = time.perf_counter() - w0
            lag = wall - (c.loop.link.time_s - t0)
            ok &= c.loop.overruns == o0 and c.loop.max_late_s <= MAX_LAG_S and lag <= MAX_LAG_S
            hz = min(hz, (c.frames - f0) / wall)
        return ok, hz
    finally:
        room.stop()


def run_consoles(machine: AwpMachine, first_guess: int) -> dict[str, float]:
    """The largest classroom (stations as ``serve --classroom`` runs them) kept at real time."""
    n, best, best_hz = first_guess, 0, 0.0
    tried: set[int] = set()
    for _ in range(MAX_TRIALS):
        tried.add(n)
        ok, hz = _console_trial(machine, n)
        if ok:
            best, best_hz = max(best, n), hz if n >= best else best_hz
            nxt = int(n * 1.4) + 1
        else:
            nxt = max(1, int(n * 0.75))
            if nxt <= best:
                break
        if nxt in tried:
            break
        n = nxt
    return {"classroom_twins_realtime": float(best), "classroom_display_hz_min": round(best_hz, 1)}


if __name__ == "__main__":
    print(run())
