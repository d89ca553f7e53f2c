"""``awp-console serve --classroom N|NAMES``: a twin per trainee, and the instructor's page.

One console (viser server, MachineLoop, twin, controller, display thread) per trainee on
consecutive ports from ``--port``; the instructor's page on the next port. Why one server per
trainee rather than one server with per-client routing: the console's GUI and 3D scene are
server-wide in viser (one message to every browser of that console: the alarm bar, the
E-STOP, the twin's pose), so a per-client router would have to rebuild every handle per
browser and could still leak one trainee's scene into another's page by one wrong scope. A
server per trainee keeps each trainee's page exactly the single-console page (same code, same
tests), isolates a misbehaving browser to its own station, and lets a watcher (a second browser
of the same trainee, the instructor) open that station's page read-only.

Threads: one pacer (:class:`awp_console.runtime.LoopGroup`) ticks every station's machine loop
each control period (each loop keeps its own command expiry, overrun stop and fault handling; a
station whose tick raises stops alone), one display thread
(:class:`awp_console.console.served.SharedDisplay`) pushes frames to the stations a browser
watches, staggered, in the pacer's slack, at a per-station rate that fits a CPU budget (never
below an operator's 8 Hz floor unless the pacer itself runs late), and viser's event loop per
station. While a classroom runs the interpreter switches threads every 1 ms (the pacer waits
less for the others), the long-lived heap is frozen out of the cyclic collector's full passes,
and each station's event-loop lag probe wakes every 50 ms. The instructor's
pause and resume stop and start a station's loop as before (it leaves and rejoins the pacer).
``bench/classroom.py`` measures how many stations this runtime keeps at real time.

This is one process; ``--processes P`` splits the stations over P processes
(:mod:`.classroom_processes`), each slice one Classroom like this, without the instructor page
(the parent's has it). The instructor page works through each station's handle
(:mod:`.station_handle`), wherever the console runs.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

from awp_console.console.options import ServeOptions, check_port, open_machine_link
from awp_console.console.served import run_until_interrupt
from awp_console.errors import InputError

log = logging.getLogger(__name__)

MAX_TRAINEES = 40
#: the interpreter's thread switch interval while a classroom runs (CPython's default is 5 ms).
#: The pacer shares one interpreter with the display thread and a viser event loop per
#: station; a thread that wants the interpreter waits until the holder has run this long, and
#: with many threads ready the pacer could wait several intervals per group tick (measured at
#: 12 stations: the pacer's busy share of the wall clock 0.78 at 5 ms, 0.48 at 1 ms, its latest
#: tick 370 ms late vs 28 ms). 1 ms bounds that at a few hundred extra switches a second.
SWITCH_INTERVAL_S = 0.001
NAME_MAX_CHARS = 40


@dataclass(frozen=True)
class Station:
    index: int  # 1-based
    name: str
    port: int


def parse_slots(text: str) -> tuple[str, ...]:
    """``--classroom`` value: a count ("4": trainee 1..4) or comma-separated trainee names."""
    raw = str(text).strip()
    if raw.isdigit():
        n = int(raw)
        if not 1 <= n <= MAX_TRAINEES:
            raise InputError(f"--classroom {raw}: expected 1..{MAX_TRAINEES} trainees")
        return tuple(f"trainee {i}" for i in range(1, n + 1))
    names = tuple(s.strip() for s in raw.split(","))
    if not raw or any(not s for s in names):
        raise InputError(f"--classroom {raw[:60]!r}: expected a count or names separated by commas (no empty name)")
    for s in names:
        if len(s) > NAME_MAX_CHARS or not all(ch.isprintable() and ch not in "<>&" for ch in s):
            raise InputError(
                f"--classroom: trainee name {s[:60]!r} must be up to {NAME_MAX_CHARS} printable characters without <>&"
            )
    if len(set(names)) != len(names):
        dup = next(s for s in names if names.count(s) > 1)
        raise InputError(f"--classroom: trainee name {dup!r} is given twice")
    if len(names) > MAX_TRAINEES:
        raise InputError(f"--classroom: {len(names)} trainees, at most {MAX_TRAINEES}")
    return names


def plan_ports(host: str, base_port: int, count: int) -> tuple[int, ...]:
    """``count`` ports: consecutive from ``base_port`` (each bind-tested), or free ones for 0."""
    if base_port == 0:
        return tuple(check_port(host, 0) for _ in range(count))
    if base_port + count - 1 > 65535:
        raise InputError(f"--port {base_port}: {count} consecutive ports do not fit below 65536")
    return tuple(check_port(host, base_port + i) for i in range(count))


class Classroom:
    """The trainees' consoles and the instructor page, started and stopped together."""

    def __init__(
        self,
        machine,
        opts: ServeOptions,
        names: tuple[str, ...],
        *,
        instructor_pin: str | None = None,
        ports: tuple[int, ...] | None = None,
        with_instructor: bool = True,
        first_index: int = 1,
    ):
        from awp_console.console.app import Console
        from awp_console.console.served import SharedDisplay
        from awp_console.console.station_handle import LocalStation
        from awp_console.runtime import LoopGroup

        n = len(names)
        ports = ports or plan_ports(opts.host, opts.port, n + (1 if with_instructor else 0))
        self.machine, self.opts = machine, opts
        # first_index: this process's first station of a classroom split over processes
        stations = [Station(first_index + i, names[i], ports[i]) for i in range(n)]
        self.stations = tuple(stations)
        self.consoles: list = []
        self.handles: list = []  # what the instructor page works through (station_handle.py)
        self.pacer = LoopGroup(name="classroom-loops")
        self.display = None
        try:
            for k, st in enumerate(stations):
                o = replace(opts, port=st.port)
                c = Console(machine, open_machine_link(o, machine), o, port=st.port)
                self.consoles.append(c)
                self.handles.append(LocalStation(c))
                if c.port != st.port:  # someone took the port between the check and viser's bind
                    if opts.port != 0:  # consecutive ports were asked for: say which one went
                        raise InputError(
                            f"port {st.port} on {opts.host} was taken while starting (viser chose {c.port})"
                        )
                    st = stations[k] = replace(st, port=c.port)  # --port 0: any free port will do
                    self.stations = tuple(stations)
                c.station = st
                self.pacer.add(c.loop)
                c.server.gui.add_markdown(f"**station {st.index}: {st.name}**", order=-200.0)
            self.display = SharedDisplay(self.consoles, self.consoles[0].display_hz if n else 1.0, pacer=self.pacer)
            self.instructor = None
            if with_instructor:
                from awp_console.console.instructor import InstructorPage

                self.instructor = InstructorPage(self, opts.host, ports[n], instructor_pin)
        except BaseException:
            self.stop()
            raise

    def start(self) -> None:
        import sys

        if getattr(self, "_switch_s", None) is None:
            self._switch_s = sys.getswitchinterval()
            sys.setswitchinterval(min(self._switch_s, SWITCH_INTERVAL_S))
        for c in self.consoles:
            # joins the shared pacer (the console's own display thread stays idle); the first
            # start freezes every station's server, scene and twin out of the collector's full
            # passes (awp_console/collector.py: at 20 stations one took ~0.1 s)
            c.loop.start()
        self.display.start()
        if self.instructor is not None:
            self.instructor.start()

    def stop(self) -> None:
        if getattr(self, "instructor", None) is not None:
            self.instructor.stop()
        if getattr(self, "display", None) is not None:
            self.display.stop()
        for c in self.consoles:
            try:
                c.stop()
            except Exception:  # noqa: BLE001 - stop the others anyway
                log.exception("stopping station %s", getattr(c, "station", "?"))
        if getattr(self, "pacer", None) is not None:
            self.pacer.close()
        if getattr(self, "_switch_s", None) is not None:
            import sys

            sys.setswitchinterval(self._switch_s)  # the process's own again
            self._switch_s = None

    def describe(self) -> str:
        rows = [f"  station {s.index} ({s.name}): {c.url}" for s, c in zip(self.stations, self.consoles)]
        if self.instructor is not None:
            rows.append(f"  instructor: {self.instructor.url}  ({self.instructor.access_note()})")
        return "\n".join(rows)


def run_classroom(
    opts: ServeOptions, names: tuple[str, ...], instructor_pin: str | None, processes: int | str = "auto"
) -> int:
    """Serve a classroom until Ctrl-C (in ``processes`` processes: classroom_processes.py)."""
    from awp_console.config import load_machine
    from awp_console.console.classroom_processes import build_room, parse_processes
    from awp_console.console.options import check_display_hz

    count = parse_processes(processes, len(names))
    check_display_hz(opts.display_hz)
    if opts.link != "twin" or opts.monitor:
        raise InputError("--classroom gives each trainee a twin: it needs --link twin (no --monitor)")
    machine = load_machine(opts.machine)
    if getattr(machine, "kind", None) != "awp":
        raise InputError(f"--classroom: machine {opts.machine!r} has no trainee console (only the AWP has)")
    room = build_room(machine, opts, names, count, instructor_pin=instructor_pin)
    return run_until_interrupt(
        room.stop, room.start, lambda: f"awp-console: classroom of {len(names)} on {machine.name}\n{room.describe()}"
    )
