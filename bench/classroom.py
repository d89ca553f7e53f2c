"""Classroom: how many operator stations (a twin + its controller each, as bench/closed_loop.py
makes them) one process steps at real time at 100 Hz on this machine.

The per-station tick cost in batch gives a first guess; then N stations are stepped paced to
the wall clock (every 10 ms all N loops tick, round robin, then the pacer waits for the next
deadline) for a few seconds; N grows while a run keeps up with time to spare and shrinks when it does not
(kept up: at the end no more than one tick behind, never more than 50 ms behind on the way). Each station drives its own
stick pattern (a different phase of the closed-loop bench's). The largest N
that kept up there is "classroom_bare_twins_realtime" (one stepping thread, nothing else).

The classroom itself (``serve --classroom``, :mod:`awp_console.console.classroom`) runs more
per station: its machine loop in the shared pacer thread, its frames from the shared display
thread and a viser server. :func:`run_consoles` starts that runtime for N stations, each watched
by one lightweight websocket client (bench/classroom_watch.py, in its own process as a browser
would be; it registers as a viser client, so the station pushes frames and viser sends them), for
a few seconds each trial, and counts a station as real time when its twin's clock kept up with
the wall clock (no overrun, no tick started more than 50 ms late). Each station's twin moves
(its loop pulls the closed-loop bench's stick pattern, its own phase), so every frame has
something new to show. Each trial runs N stations in the processes ``serve --classroom N``'s
auto rule picks for N (:func:`~awp_console.console.classroom_processes.auto_processes`: 1 up to
10 stations, else one per 10 up to the core count); the stations' figures come from each
process's "stats" request. "classroom_twins_realtime" is the largest N where every station did (:func:`search_largest`: N
grows by 40 % until a trial falls behind, then bisects between the largest N that kept up and the
smallest that did not),
"classroom_processes" the processes at that N; at that N, "classroom_display_hz_min" and
"classroom_display_hz_median" are the stations' display rates (frames pushed per second),
"classroom_watcher_hz_min" the slowest watcher's rate of viser message windows received,
"classroom_pacer_busy_share" the busiest pacer thread's busy share of the wall clock and
"classroom_late_ms_max" the latest tick start (or clock lag) of any station;
"classroom_pacer_realtime" is 1 when every process's pacer ran under the real-time policy
(:mod:`awp_console.realtime`), 0 when the OS refused it or ``AWP_RT_PRIORITY=0``.
What a station costs, load aside (CPU time does not grow while other processes hold the
cores): "classroom_station_cpu_share" (the server processes' CPU seconds per second, per station,
watcher process excluded), "classroom_tick_cpu_ms" (the pacer's CPU per station tick),
"classroom_frame_cpu_ms" (the display thread's CPU per station frame) and
"classroom_twins_cpu_capacity", how many stations fit in 80 % of one core at that cost (one
process runs Python on one core at a time): what an idle machine would keep at real time.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from awp_console.bench.closed_loop import command, make_loop

if TYPE_CHECKING:
    from awp_console.control.controller import OperatorCommand
    from awp_console.runtime import MachineLoop

RUN_S = 4.0  # paced seconds per trial
MAX_LAG_S = 0.05
MAX_TRIALS = 8
MAX_STATIONS = 40  # the classroom's --classroom limit
CPU_BUDGET = 0.8  # of one core (one process: the GIL), for "classroom_twins_cpu_capacity"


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
    n = first = max(1, int(0.85 * probe.dt_s / per_tick))
    loops: list[MachineLoop] = []
    cmds: list[list[OperatorCommand]] = []
    best, best_share = 0, 0.0
    failed = None  # the smallest count that did not keep up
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
            if failed is not None:  # between what kept up and what did not
                grow = min(grow, (n + failed) // 2)
            if share > 0.8 or grow <= n:
                break
            n = grow
        else:  # bisect down: the first guess is an idle core's, a loaded machine is far below it
            failed = n if failed is None else min(failed, n)
            n = (best + n) // 2 if best else n // 2
            if n <= best or n < 1:
                break
    faults = [f for lp in loops for f in lp.loop_faults]
    if faults:
        raise RuntimeError(f"bench.classroom: a station's loop reported a fault: {faults[-1]}")
    # half the bare count; if no bare run kept up (a loaded machine: the first guess is an idle
    # core's), a quarter of the first guess, not 1 (six trials from 1 reach 12 at most)
    consoles = run_consoles(machine, first_guess=max(1, int(0.5 * best) if best else first // 4))
    return {"classroom_bare_twins_realtime": float(best), "classroom_busy_share": best_share, **consoles}


CONSOLE_RUN_S = 4.0
CONSOLE_WARMUP_S = 1.0
WATCH_READY_S = 60.0


def _read_line(proc, timeout_s: float) -> str:
    """One line from the watcher process, or "" after ``timeout_s``."""
    import select

    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    return proc.stdout.readline().strip() if ready else ""


def _start_watchers(urls):
    """The watcher process (bench/classroom_watch.py): one registered websocket per station."""
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-m", "awp_console.bench.classroom_watch", *urls],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    if _read_line(proc, WATCH_READY_S) != "ready":
        proc.kill()
        proc.wait()
        raise RuntimeError(f"bench.classroom: the watcher clients did not connect to {len(urls)} stations")
    return proc


def drive_bench_pattern(c) -> None:
    """Station ``c``'s twin moves with its own phase of the closed-loop bench's stick pattern
    (module-level: a station process gets it by name)."""
    i = c.station.index - 1
    c.loop.set_source(lambda lp=c.loop, i=i: command(round(lp.link.time_s / lp.dt_s), phase=i))


def _room_stats(room, reset_late: bool = False) -> list[dict]:
    """Every classroom process's stations and CPU (classroom_processes.room_stats)."""
    from awp_console.console.classroom_processes import room_stats

    return room.stats(reset_late) if hasattr(room, "workers") else [room_stats(room, reset_late)]


def _console_trial(machine, n: int, processes: int = 1) -> dict:
    """N classroom stations in ``processes`` processes, one watcher client each, for
    CONSOLE_RUN_S: whether every station kept real time, each station's display rate (frames
    pushed/s; windows reaching its watcher/s) and the busiest pacer's busy share."""
    from awp_console.console.browser import wait_for
    from awp_console.console.classroom_processes import build_room
    from awp_console.console.options import ServeOptions

    room = build_room(machine, ServeOptions(port=0), tuple(f"t{i}" for i in range(n)), processes, with_instructor=False)
    watchers = None
    try:
        if processes == 1:
            for c in room.consoles:  # each twin moves (its own stick pattern): frames to show
                drive_bench_pattern(c)
        else:
            room.apply(drive_bench_pattern)
        room.start()
        watchers = _start_watchers([h.url for h in room.handles])
        watched = lambda: all(s["clients"] for p in _room_stats(room) for s in p["stations"])  # noqa: E731
        if not wait_for(watched, WATCH_READY_S):
            raise RuntimeError("bench.classroom: a station did not register its watcher client")
        time.sleep(CONSOLE_WARMUP_S)
        before = _room_stats(room, reset_late=True)
        wall0 = time.perf_counter()
        watchers.stdin.write("reset\n")
        watchers.stdin.flush()
        time.sleep(CONSOLE_RUN_S)
        watchers.stdin.write("report\n")
        watchers.stdin.flush()
        after = _room_stats(room)
        span = time.perf_counter() - wall0
        ok, hz, late = True, [], 0.0
        for p0, p1 in zip(before, after):
            for s0, s1 in zip(p0["stations"], p1["stations"]):
                wall = s1["perf_s"] - s0["perf_s"]
                lag = wall - (s1["time_s"] - s0["time_s"])
                ok &= s1["overruns"] == s0["overruns"] and s1["max_late_s"] <= MAX_LAG_S and lag <= MAX_LAG_S
                late = max(late, s1["max_late_s"], lag)
                hz.append((s1["frames"] - s0["frames"]) / wall)
        d = lambda key: [p1[key] - p0[key] for p0, p1 in zip(before, after)]  # noqa: E731
        busy = max(b / (p1["perf_s"] - p0["perf_s"]) for b, p0, p1 in zip(d("pacer_busy_s"), before, after))
        cpu_share = sum(d("cpu_s")) / span  # every process's CPU seconds per second
        tick_ms = 1000 * sum(d("pacer_cpu_s")) / max(1, sum(d("member_ticks")))
        frame_ms = 1000 * sum(d("display_cpu_s")) / max(1, sum(d("display_frames")))
        line = _read_line(watchers, 10.0)
        seen = json.loads(line) if line else {}
        got = [float(seen.get(h.url, 0.0)) for h in room.handles]
        hz.sort()
        return {
            "ok": ok and len(got) == n,
            "display_hz_min": hz[0],
            "display_hz_median": hz[n // 2],
            "watcher_hz_min": min(got),
            "pacer_busy_share": busy,
            "late_ms_max": 1000 * late,
            "display_round_hz": min(p["display_hz"] for p in after),
            "n": n,
            "processes": processes,
            "process_cpu_share": cpu_share,
            "tick_cpu_ms": tick_ms,
            "frame_cpu_ms": frame_ms,
            # every process's pacer under the real-time policy (awp_console/realtime.py)
            "pacer_realtime": float(all(p["pacer_policy"] == "fifo" for p in after)),
        }
    finally:
        if watchers is not None:
            watchers.kill()
            watchers.wait()
        room.stop()


def search_largest(
    trial: Callable[[int], dict], first: int, max_n: int, max_trials: int = MAX_TRIALS
) -> dict[int, dict]:
    """Every trial's result by N (in the order run), searching for the largest N whose
    ``trial(N)["ok"]``: N grows by 40 % from ``first`` until a trial fails, shrinks by 25 % until
    one passes, then bisects between the largest N that passed and the smallest that failed."""
    n, best, fail = max(1, min(first, max_n)), 0, max_n + 1
    results: dict[int, dict] = {}
    for _ in range(max_trials):
        results[n] = r = trial(n)
        if r["ok"]:
            best = max(best, n)
        else:
            fail = min(fail, n)
        if fail <= best + 1:
            break  # the boundary is found
        if fail > max_n:
            nxt = min(max_n, int(n * 1.4) + 1)
        elif best == 0:
            nxt = max(1, int(n * 0.75))
        else:
            nxt = (best + fail) // 2
        if nxt in results:
            break
        n = nxt
    return results


def run_consoles(machine, first_guess: int) -> dict[str, float]:
    """The largest classroom (stations as ``serve --classroom`` runs them, in the processes its
    auto rule picks for N, a watcher client on each) kept at real time, and what its stations got."""
    from awp_console.console.classroom_processes import auto_processes

    def trial(n: int) -> dict:
        r = _console_trial(machine, n, auto_processes(n))
        print(  # stderr: stdout holds the --json document alone
            f"bench classroom: {n} stations in {r['processes']} processes "
            f"{'kept up' if r['ok'] else 'fell behind'}: latest tick {r['late_ms_max']:.0f} ms, "
            f"display {r['display_hz_min']:.1f}-{r['display_hz_median']:.1f} Hz",
            file=sys.stderr,
            flush=True,
        )
        return r

    results = search_largest(trial, first_guess, MAX_STATIONS)
    best = max((n for n, r in results.items() if r["ok"]), default=0)
    at_best = results.get(best)
    last = list(results.values())[-1]
    r = at_best or {}
    cost = at_best or last  # the CPU cost per station (the process's CPU time, one core's worth)
    per_station = cost["process_cpu_share"] / cost["n"]
    return {
        "classroom_twins_realtime": float(best),
        "classroom_processes": float(r.get("processes", 0)),
        "classroom_display_hz_min": round(r.get("display_hz_min", 0.0), 1),
        "classroom_display_hz_median": round(r.get("display_hz_median", 0.0), 1),
        "classroom_watcher_hz_min": round(r.get("watcher_hz_min", 0.0), 1),
        "classroom_pacer_busy_share": round(r.get("pacer_busy_share", 0.0), 3),
        "classroom_late_ms_max": round(r.get("late_ms_max", 0.0), 1),
        "classroom_station_cpu_share": round(per_station, 4),
        "classroom_tick_cpu_ms": round(cost["tick_cpu_ms"], 3),
        "classroom_frame_cpu_ms": round(cost["frame_cpu_ms"], 3),
        "classroom_twins_cpu_capacity": float(int(CPU_BUDGET / per_station)) if per_station > 0 else 0.0,
        "classroom_pacer_realtime": float(cost.get("pacer_realtime", 0.0)),
    }


if __name__ == "__main__":
    print(run())
