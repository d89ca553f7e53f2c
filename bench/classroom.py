"""Classroom: how many operator stations (a twin + its controller each, as bench/closed_loop.py
makes them) one process steps at real time at 100 Hz on this machine.

The per-station tick cost in batch gives a first guess; then N stations are stepped paced to
the wall clock (every 10 ms all N loops tick, round robin, then the pacer waits for the next
deadline) for a few seconds; N grows while a run keeps up with time to spare and shrinks when it does not
(kept up: at the end no more than one tick behind, never more than 50 ms behind on the way). Each station drives its own
stick pattern (a different phase of the closed-loop bench's). Reports the largest N that kept
up as "classroom_twins_realtime", and the wall-clock share of the tick the stations took.
"""

from __future__ import annotations

import time

from awp_console.bench.closed_loop import command, make_loop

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
            lp.set_command(cmds[i][(k // 200) % len(cmds[i])])  # re-sent every tick (dead man)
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
    loops, cmds = [], []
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
    return {"classroom_twins_realtime": float(best), "classroom_busy_share": best_share}


if __name__ == "__main__":
    print(run())
