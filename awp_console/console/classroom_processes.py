"""``serve --classroom N --processes P``: the classroom's stations in P processes.

One Python process runs Python on one core at a time (the GIL): at 20 stations the classroom's
process is at a full core and each trainee's page gets a few frames a second while the second
core idles. With P > 1 the parent plans every port (stations consecutive, then the
instructor's), hosts the first slice of stations itself and starts P - 1 worker processes
("spawn", never fork: viser runs threads and an event loop), each a
:class:`~awp_console.console.classroom.Classroom` of its slice without an instructor page. The
parent hosts a slice rather than only the instructor page: the instructor page is light (4 Hz
text), so a parent of the page alone would leave most of a core idle, and P processes then use
P cores with one spawn (its start time and ~150 MB) fewer.

A worker reports ``("ready", [(station, url), ...])`` or ``("error", one line)`` (a taken port:
the parent raises it as InputError and stops the others), then answers requests on its pipe:
``(seq, kind, payload)`` -> ``(seq, ok, value)``; an error is its one-line message, never a
traceback. The parent's end closing (the parent died) stops the worker's stations and ends it:
a dead parent leaves no twin running. A worker ignores Ctrl-C (the terminal sends it to the
whole process group): the parent stops it, and terminates it after a grace period.

The instructor page reaches a worker's station through a :class:`RemoteStation` (the handle of
:mod:`.station_handle`): one lock per worker's pipe, 2 s for an answer (0.5 s for the page's
live text, which after a miss says "not answering" at once for a while instead of waiting
again). A worker that dies takes its twins with it; the parent logs it once, naming its
stations, and the page shows them as lost.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time

from awp_console.console import instructor_actions as act
from awp_console.console.classroom import Classroom, Station, plan_ports
from awp_console.errors import InputError

log = logging.getLogger(__name__)

STATIONS_PER_PROCESS = 10  # the auto rule's share of one process (20 stations fill one core)
ANSWER_S = 2.0  # an instructor action's wait for its station process
LIVE_ANSWER_S = 0.5  # the live view's wait (it runs at 4 Hz over every station)
QUIET_S = 2.0  # after a missed live answer, the live view does not wait on that process again for this long
READY_S = 120.0  # a worker's start (imports, viser servers, twins)
STOP_GRACE_S = 5.0  # a worker's own stop before it is terminated (and this per station)
STOP_PER_STATION_S = 0.5
NOT_ANSWERING = "**station process not answering**"
LOST = "**station lost**: its process ended (its twin with it)"


def auto_processes(n: int, cpus: int | None = None) -> int:
    """The processes for ``n`` stations: 1 up to 10, else one per 10 up to the core count."""
    if n <= STATIONS_PER_PROCESS:
        return 1
    return max(1, min(cpus if cpus is not None else (os.cpu_count() or 1), math.ceil(n / STATIONS_PER_PROCESS)))


def parse_processes(text, n: int) -> int:
    """``--processes`` value for ``n`` stations: an int 1..n or "auto"."""
    raw = str(text).strip().lower()
    if raw == "auto":
        return auto_processes(n)
    if not raw.isdigit() or not 1 <= int(raw) <= n:
        raise InputError(f"--processes {str(text)[:20]}: expected 1..{n} (the stations) or auto")
    return int(raw)


def split(n: int, processes: int) -> list[tuple[int, int]]:
    """``processes`` contiguous slices [lo, hi) of ``n`` stations; the parent's (first) is never
    the larger (it also runs the instructor page)."""
    base, extra = divmod(n, processes)
    sizes = [base] + [base + (1 if i < extra else 0) for i in range(processes - 1)]
    sizes[0] += n - sum(sizes)
    out, lo = [], 0
    for size in sizes:
        out.append((lo, lo + size))
        lo += size
    return out


def one_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


# -- the worker's side -------------------------------------------------------------------------
def station_stats(c, reset_late: bool = False) -> dict:
    """One station's twin clock, overruns, latest tick start, frames pushed, watchers, holder,
    injected faults and its twin's true joints (theta1, theta2 rad, l3 m, theta5 rad)."""
    snap = c.loop.latest
    truth = getattr(snap, "truth", None)
    j = getattr(truth, "joints", None)
    out = {
        "index": c.station.index,
        "perf_s": time.perf_counter(),
        "time_s": c.loop.link.time_s,
        "overruns": c.loop.overruns,
        "max_late_s": c.loop.max_late_s,
        "frames": c.frames,
        "clients": len(c.clients),
        "injected": tuple(c.loop.injected_faults),
        "holder": c.arbiter.holder_name(),
        "joints": None if j is None else (j.theta1, j.theta2, j.l3, j.theta5),
        "neutral": snap is None or snap.demands.is_neutral(),
    }
    if reset_late:
        c.loop.max_late_s = 0.0
    return out


def room_stats(room: Classroom, reset_late: bool = False) -> dict:
    """A classroom process's stations and its pacer's, display's and process's CPU."""
    d = room.display
    return {
        "perf_s": time.perf_counter(),
        "cpu_s": time.process_time(),
        "pacer_busy_s": room.pacer.busy_s,
        "pacer_cpu_s": room.pacer.cpu_s,
        "member_ticks": room.pacer.member_ticks,
        "display_cpu_s": d.cpu_s if d else 0.0,
        "display_frames": d.frames if d else 0,
        "display_hz": d.hz if d else 0.0,
        "pacer_policy": room.pacer.policy,
        "stations": [station_stats(c, reset_late) for c in room.consoles],
    }


def _answer(room: Classroom, kind: str, payload):
    by_index = {c.station.index: c for c in room.consoles}
    if kind == "do":
        index, action, args, kw = payload
        return act.run_action(by_index[index], action, *args, **kw)
    if kind == "live":
        c = by_index[payload]
        return act.live_text(c), c.arbiter.holder_name(), act.holds(c)
    if kind == "stats":
        return room_stats(room, bool(payload))
    if kind == "apply":  # a picklable fn(console) on every station (the bench's stick pattern)
        for c in room.consoles:
            payload(c)
        return None
    raise InputError(f"station process: unknown request {kind!r}")


def serve_requests(conn, room: Classroom) -> None:
    """Answer the parent until it says stop or its end closes."""
    while True:
        try:
            seq, kind, payload = conn.recv()
        except (EOFError, OSError):
            return  # the parent is gone: its twins go too
        if kind == "stop":
            return
        try:
            reply = (seq, True, _answer(room, kind, payload))
        except InputError as e:
            reply = (seq, False, one_line(e))
        except Exception as e:  # noqa: BLE001 - the parent gets one line, the log the traceback
            log.exception("station process: %s request", kind)
            reply = (seq, False, f"station process: {type(e).__name__}: {one_line(e)}")
        try:
            conn.send(reply)
        except (OSError, ValueError):
            return


def worker_main(conn, opts, names: tuple[str, ...], ports: tuple[int, ...], first_index: int) -> None:
    """A station process: its slice of the classroom, until the parent stops it or goes."""
    import signal
    import sys

    # the parent's stdout may be a --json document (``bench --json``): what a worker prints
    # (viser's banners, "Server stopped") is diagnostics, on stderr
    sys.stdout = sys.stderr
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group: the parent stops us
    logging.basicConfig(
        level=logging.WARNING,
        format=f"awp-console serve (stations from {first_index}): %(levelname)s %(name)s: %(message)s",
    )
    from awp_console.config import load_machine

    room = None
    try:
        room = Classroom(
            load_machine(opts.machine), opts, names, ports=ports, with_instructor=False, first_index=first_index
        )
        room.start()
        conn.send(("ready", [(c.station, c.url) for c in room.consoles]))
    except Exception as e:  # noqa: BLE001 - one line to the parent, which raises it
        if room is not None:
            room.stop()
        try:
            conn.send(("error", one_line(e) if isinstance(e, InputError) else f"{type(e).__name__}: {one_line(e)}"))
        except OSError:
            pass
        return
    try:
        serve_requests(conn, room)
    finally:
        room.stop()
        conn.close()


# -- the parent's side -------------------------------------------------------------------------
class _Unreachable(Exception):
    """The worker did not answer in time, or is gone."""


class Worker:
    """The parent's end of one station process."""

    def __init__(self, ctx, opts, stations: list[Station]):
        self.stations = stations
        self.lost = False
        self.stopping = False
        self._seq = 0
        self._lock = threading.Lock()
        self._lost_lock = threading.Lock()  # one thread marks the worker lost (and logs it)
        self._quiet_until = 0.0
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(
            target=worker_main,
            args=(child, opts, tuple(s.name for s in stations), tuple(s.port for s in stations), stations[0].index),
            name=f"awp-classroom-stations-{stations[0].index}",
            daemon=True,  # multiprocessing's exit handler ends it with the parent too
        )
        self.proc.start()
        child.close()  # the parent's copy: the worker's death then reads as EOF here

    def names(self) -> str:
        return ", ".join(f"{s.index} ({s.name})" for s in self.stations)

    def wait_ready(self, deadline: float) -> list[tuple[Station, str]]:
        try:
            if not self.conn.poll(max(0.0, deadline - time.monotonic())):
                raise InputError(f"classroom: the process of stations {self.names()} did not start in {READY_S:g} s")
            kind, value = self.conn.recv()
        except (EOFError, OSError):
            self.proc.join(2.0)
            raise InputError(
                f"classroom: the process of stations {self.names()} ended while starting (exit code {self.proc.exitcode})"
            ) from None
        if kind != "ready":
            raise InputError(value)
        self.stations = [st for st, _ in value]
        return value

    def mark_lost(self) -> None:
        with self._lost_lock:  # (a request and the monitor may notice at once: one line)
            if self.lost or self.stopping:
                return
            self.lost = True
        code = self.proc.exitcode
        log.error(
            "classroom: the process of stations %s ended (exit code %s): their twins are gone", self.names(), code
        )

    def request(self, kind: str, payload=None, timeout_s: float = ANSWER_S, live: bool = False):
        """The worker's answer, InputError with its one line, or _Unreachable."""
        if self.lost or self.stopping or (live and time.monotonic() < self._quiet_until):
            raise _Unreachable
        if not self._lock.acquire(timeout=timeout_s):  # another request waits on a hung worker
            self._quiet_until = time.monotonic() + QUIET_S
            raise _Unreachable
        try:
            self._seq += 1
            seq, deadline = self._seq, time.monotonic() + timeout_s
            self.conn.send((seq, kind, payload))
            while True:
                if not self.conn.poll(max(0.0, deadline - time.monotonic())):
                    self._quiet_until = time.monotonic() + QUIET_S
                    raise _Unreachable
                got, ok, value = self.conn.recv()
                if got == seq:  # an older answer (its request timed out) is dropped
                    break
        except (EOFError, OSError):
            self.proc.join(0.5)
            self.mark_lost()
            raise _Unreachable from None
        finally:
            self._lock.release()
        if not ok:
            raise InputError(value)
        return value

    def stop(self) -> None:
        """Ask the worker to stop (it stops its stations and exits); join() waits for it."""
        self.stopping = True
        if self._lock.acquire(timeout=0.5):
            try:
                self.conn.send((0, "stop", None))
            except OSError:
                pass
            finally:
                self._lock.release()

    def join(self) -> None:
        self.proc.join(STOP_GRACE_S + STOP_PER_STATION_S * len(self.stations))
        if self.proc.is_alive():
            log.warning("classroom: the process of stations %s did not stop: terminated", self.names())
            self.proc.terminate()
            self.proc.join(2.0)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join(2.0)
        self.conn.close()


class RemoteStation:
    """A station in a worker process, as the instructor page's handle (station_handle.py)."""

    def __init__(self, worker: Worker, station: Station, url: str):
        self.worker, self.station, self.url = worker, station, url
        self._holder: str | None = None

    @property
    def lost(self) -> bool:
        return self.worker.lost

    def _ask(self, kind: str, payload):
        try:
            return self.worker.request(kind, payload)
        except _Unreachable:
            raise InputError(
                f"station {self.station.index} ({self.station.name}): its process does not answer"
            ) from None

    def do(self, action: str, *args, **kw) -> str:
        if action not in act.ACTIONS:  # refused here: no round trip for a wrong name
            act.run_action(None, action)
        return self._ask("do", (self.station.index, action, args, kw))

    def live_text(self) -> str:
        try:
            text, self._holder, _ = self.worker.request("live", self.station.index, LIVE_ANSWER_S, live=True)
        except _Unreachable:
            return LOST if self.worker.lost else NOT_ANSWERING
        except InputError as e:
            return f"**live view refused**: {e}"
        return text

    def holds(self) -> bool:
        return self._ask("live", self.station.index)[2]

    def holder_name(self) -> str | None:
        return self._holder  # as of the live view's last answer (the state endpoint must not wait)


class ProcessClassroom:
    """A classroom split over ``processes`` processes: the first slice and the instructor page
    here, the others in worker processes. Started and stopped together, like a Classroom."""

    def __init__(
        self,
        machine,
        opts,
        names: tuple[str, ...],
        processes: int,
        *,
        instructor_pin: str | None = None,
        ports: tuple[int, ...] | None = None,
        with_instructor: bool = True,
    ):
        import multiprocessing

        n = len(names)
        if not 2 <= processes <= n:
            raise InputError(f"--processes {processes}: expected 2..{n} for a classroom in several processes")
        ports = ports or plan_ports(opts.host, opts.port, n + (1 if with_instructor else 0))
        self.opts = opts
        self.workers: list[Worker] = []
        self.local: Classroom | None = None
        self.instructor = None
        self.handles: list = []
        self.stations: tuple[Station, ...] = ()
        self._done = threading.Event()
        self._watch = threading.Thread(target=self._watch_loop, name="classroom-processes", daemon=True)
        slices = split(n, processes)
        ctx = multiprocessing.get_context("spawn")
        try:
            for lo, hi in slices[1:]:  # they start while the parent builds its own slice
                stations = [Station(i + 1, names[i], ports[i]) for i in range(lo, hi)]
                self.workers.append(Worker(ctx, opts, stations))
            lo, hi = slices[0]
            self.local = Classroom(machine, opts, names[lo:hi], ports=ports[lo:hi], with_instructor=False)
            self.handles = list(self.local.handles)
            deadline = time.monotonic() + READY_S
            for w in self.workers:
                self.handles += [RemoteStation(w, st, url) for st, url in w.wait_ready(deadline)]
            self.stations = tuple(h.station for h in self.handles)
            if with_instructor:
                from awp_console.console.instructor import InstructorPage

                self.instructor = InstructorPage(self, opts.host, ports[n], instructor_pin)
        except BaseException:
            self.stop()
            raise

    def start(self) -> None:
        assert self.local is not None
        self.local.start()  # the workers' stations run since they reported ready
        self._watch.start()
        if self.instructor is not None:
            self.instructor.start()

    def _watch_loop(self) -> None:
        while not self._done.wait(0.2):
            for w in self.workers:
                if not w.proc.is_alive():
                    w.mark_lost()

    def stop(self) -> None:
        if self._done.is_set():
            return  # stopped already (stop is also the failed start's clean-up)
        self._done.set()
        if self._watch.is_alive():
            self._watch.join(timeout=1.0)
        for w in self.workers:
            w.stop()  # every worker stops its stations at once, in parallel
        if self.instructor is not None:
            self.instructor.stop()
        if self.local is not None:
            self.local.stop()
        for w in self.workers:
            w.join()

    def describe(self) -> str:
        rows = [f"  station {h.station.index} ({h.station.name}): {h.url}" for h in self.handles]
        rows.append(f"  ({len(self.workers) + 1} processes: {', '.join(self._slices())})")
        if self.instructor is not None:
            rows.append(f"  instructor: {self.instructor.url}  ({self.instructor.access_note()})")
        return "\n".join(rows)

    def _slices(self) -> list[str]:
        local = [c.station.index for c in self.local.consoles] if self.local else []
        groups = [local] + [[s.index for s in w.stations] for w in self.workers]
        return [f"stations {g[0]}-{g[-1]}" if len(g) > 1 else f"station {g[0]}" for g in groups if g]

    # -- the bench's and the tests' requests --------------------------------------------------
    def apply(self, fn) -> None:
        """``fn(console)`` on every station (``fn`` picklable: a module-level function)."""
        assert self.local is not None
        for c in self.local.consoles:
            fn(c)
        for w in self.workers:
            self._ask(w, "apply", fn)

    def stats(self, reset_late: bool = False) -> list[dict]:
        """Every process's :func:`room_stats` (this one's first)."""
        assert self.local is not None
        return [room_stats(self.local, reset_late)] + [self._ask(w, "stats", reset_late) for w in self.workers]

    @staticmethod
    def _ask(w: Worker, kind: str, payload):
        try:
            return w.request(kind, payload, timeout_s=10.0)
        except _Unreachable:
            raise InputError(f"classroom: the process of stations {w.names()} does not answer") from None


def build_room(machine, opts, names: tuple[str, ...], processes: int, **kw):
    """The classroom as ``serve --classroom`` runs it: in this process for 1, else split."""
    if processes == 1:
        return Classroom(machine, opts, names, **kw)
    return ProcessClassroom(machine, opts, names, processes, **kw)


__all__ = ["RemoteStation", "ProcessClassroom", "auto_processes", "parse_processes", "build_room"]
