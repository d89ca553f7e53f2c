"""What the AWP console and the test-bed page share: URL, access panel wiring, roles text, the
display thread, and the input guard. Subclasses set ``opts``, ``port``, ``arbiter``, ``clients``,
``lock``, ``jog``, ``display_hz``, ``_stop`` and define ``push_frame(n)``, ``_holder_md`` and
``_status_md`` (markdown handles) and ``_drop_inputs()`` (centre everything the holder moves).

Input guard (:meth:`attach_web` once the viser server exists): every browser message is checked
before use (:mod:`.guard`, via :mod:`.web`); a refusal is logged with the client id and element
name and shown as one line to that client. An exception in any GUI/drag callback or in the tick
listener (:meth:`guard_listener`) stops motion at once (:meth:`input_fault`): the command goes
neutral, every stick centres, every held jog button needs a new press, the enable disengages; the
traceback is logged and an alarm line shows in every browser until the holder resets. An exception
in a display frame does the same (:meth:`display_fault`).
"""

from __future__ import annotations

import html
import logging
import time
from collections.abc import Callable

from awp_console.console import panels as pn

log = logging.getLogger("awp_console.console")

#: distinct tracebacks logged per fault text (a listener failing every tick logs once)
_FAULT_LINES_MAX = 8


class ServedConsole:
    web = None  # the :class:`awp_console.console.web.Site` (attach_web)
    pin_gate = None  # :class:`awp_console.console.access.PinGate` when a PIN is set
    input_faults: tuple[str, ...] = ()
    _fault_line = None

    def __new__(cls, *args, **kwargs):
        # the gate must be in place before the subclass creates its viser server (web.install)
        from awp_console.console import web

        web.install()
        return super().__new__(cls)

    @property
    def url(self) -> str:
        host = self.opts.host
        return f"http://{'[' + host + ']' if ':' in host else host}:{self.port}"

    def arbitration_note(self) -> str:
        return self.arbiter.access.describe()

    def _drop_inputs(self) -> None:
        self.jog.clear()

    # -- the input guard -------------------------------------------------------------------
    def attach_web(self) -> None:
        """Origin gate, message checks, callback guard and the state endpoints for this server."""
        from awp_console.console.access import OriginPolicy, PinGate
        from awp_console.console.web import Site

        policy = OriginPolicy.for_console(self.opts.host, self.port, tuple(getattr(self.opts, "allow_origins", ())))
        pin = self.arbiter.access.pin
        self.pin_gate = PinGate(pin) if pin else None
        self.input_faults = ()
        self._fault_seen: dict[str, int] = {}
        self._fault_line = self._make_fault_line()
        self.web = Site(self.server, policy, self.state, self._on_refused, self._on_fault, self.display_hz)

    def _make_fault_line(self):
        """The (hidden) INPUT FAULT line at the top of the panel."""
        return self.server.gui.add_html("", visible=False, order=-1000.0)

    def close_web(self) -> None:
        if self.web is not None:
            self.web.close()

    def state(self) -> dict:
        """The read-only state (``GET /awp/state``); the AWP console has a machine loop."""
        from awp_console.console import state_api

        loop = getattr(self, "loop", None)
        reason = getattr(getattr(self, "enable_state", None), "reason", "")
        return state_api.state_dict(
            None if loop is None else loop.latest, self.arbiter.holder_name(), reason, self.input_faults
        )

    def _on_refused(self, client_id: int | None, element: str, reason: str) -> None:
        log.warning("client %s: input to %r refused: %s", client_id, element, reason)
        client = self.server.get_clients().get(client_id) if client_id is not None else None
        if client is not None:
            client.add_notification("input refused", f"{element}: {reason}", color="yellow", auto_close_seconds=5.0)
        if client_id is not None and client_id == self.arbiter.holder:
            # the driving browser sends garbage: its other inputs cannot be trusted either
            self.input_fault(f"input from the holder refused ({element}: {reason})")

    def _on_fault(self, client_id: int | None, where: str, tb: str) -> None:
        last = tb.strip().splitlines()[-1] if tb.strip() else "exception"
        self.input_fault(f"exception in {where} (browser {client_id}): {last}", tb)

    def guard_listener(self, fn):
        """Wrap a tick listener: an exception in it stops motion (never leaves the last command)."""
        import traceback

        def run(snap) -> None:
            try:
                fn(snap)
            except Exception as e:  # noqa: BLE001
                self.input_fault(f"exception in the tick listener: {type(e).__name__}: {e}", traceback.format_exc())

        return run

    def display_fault(self, e: Exception) -> None:
        """A display frame raised: motion stops as for an input fault (nobody may drive a view that
        no longer follows the machine), shown in every browser and in the status; the display
        thread carries on (a frame that raises every time keeps the machine stopped)."""
        import traceback

        text = f"display error: {type(e).__name__}: {e}"
        try:
            self.input_fault(text, traceback.format_exc())
        except Exception:  # noqa: BLE001 - the alarm line may be what failed (the stop comes first)
            log.exception("%s; showing it failed", text)
        try:
            self._status_md.content = text
        except Exception:  # noqa: BLE001 - the status line may be what failed
            pass

    def input_fault(self, text: str, tb: str = "") -> None:
        """Stop motion now, log ``tb``, show ``text`` in every browser (until the holder resets)."""
        with self.lock:  # the state the loop's next pull reads: sticks centred, enable dropped
            for s in getattr(self, "sticks", {}).values():
                s.centre()
            self.jog.invalidate()
            self.arbiter.fault_stop()
            fresh = text not in self.input_faults
            if fresh:
                self.input_faults = (self.input_faults + (text,))[-4:]
        seen = self._fault_seen.get(text, 0) if hasattr(self, "_fault_seen") else 0
        if seen < 1 and len(getattr(self, "_fault_seen", {})) < _FAULT_LINES_MAX * 8:
            log.error("INPUT FAULT, motion stopped: %s\n%s", text, tb)
        if hasattr(self, "_fault_seen"):
            self._fault_seen[text] = seen + 1
        if not fresh:
            return
        if self._fault_line is not None:
            self._fault_line.content = fault_html(self.input_faults)
            self._fault_line.visible = True
        for client in list(self.server.get_clients().values()):
            client.add_notification("INPUT FAULT", text + ": motion stopped", color="red", auto_close_seconds=10.0)

    def clear_input_faults(self) -> None:
        """The holder's reset: the alarm line goes (the stop already happened)."""
        self.input_faults = ()
        if self._fault_line is not None:
            self._fault_line.visible = False
            self._fault_line.content = ""

    def _refresh_roles(self) -> None:
        name = self.arbiter.holder_name()
        pn.show_text(
            self._holder_md,
            f"**control**: {name or 'nobody'} ({len(self.arbiter.clients)} connected)"
            f"  \n{self.arbiter.access.describe()}",
        )
        for cid, cp in list(self.clients.items()):
            pn.show_text(
                cp.role,
                "**you hold control**"
                if cid == self.arbiter.holder
                else f"watching (read-only); control: {name or 'nobody'}",
            )

    def _wire_access(self, client, cp) -> None:
        """Take / release control buttons of one browser."""
        cid = client.client_id
        if cp.pin is not None:
            client.gui.add_html(PIN_MASK_CSS.format(uuid=cp.pin._impl.uuid), order=-101.0)

        @cp.take.on_click
        async def _(event) -> None:
            pin = cp.pin.value if cp.pin is not None else None
            if self.pin_gate is not None and self.arbiter.holder != cid and not self.arbiter.access.read_only:
                address = self.web.address(cid) if self.web is not None else f"browser {cid}"
                ok, msg = self.pin_gate.attempt(address, pin, time.monotonic())
                if not ok:
                    client.add_notification("control refused", msg, color="red", auto_close_seconds=4.0)
                    return
            with self.lock:
                ok, msg = self.arbiter.request(cid, pin)
                if ok:
                    self.jog.clear()
            if not ok:
                client.add_notification("control refused", msg, color="red", auto_close_seconds=4.0)
            self._refresh_roles()

        @cp.release.on_click
        async def _(event) -> None:
            with self.lock:
                self.arbiter.release(cid)
                self._drop_inputs()
            self._refresh_roles()

    #: woken by the machine's tick past each frame's slot (a subclass whose tick listener calls
    #: ``tick_wake.tick()``); None: on the display's own timer
    tick_wake = None
    #: a frame waits this long past its slot for a tick, then comes on the timer
    TICK_WAKE_MARGIN_S = 0.02

    def _display_loop(self) -> None:
        from awp_console.console.pacing import next_slot

        period = 1.0 / self.display_hz
        next_t = time.monotonic()
        n = 0
        while not self._stop.is_set():
            try:
                self.push_frame(n)
            except Exception as e:  # noqa: BLE001 - the display must not die; motion stops, shown
                self.display_fault(e)
            n += 1
            now = time.monotonic()
            next_t = next_slot(next_t, period, now)  # absolute deadlines: no drift, no burst
            if self.tick_wake is not None:
                self.tick_wake.wait(next_t, self.TICK_WAKE_MARGIN_S)
            else:
                self._stop.wait(next_t - now)


class SharedDisplay:
    """One display thread for many consoles (the classroom's stations), within a CPU budget.

    Every watched station gets frames at the same per-station rate ``hz``, each on its own
    schedule (staggered, so the stations' frames spread over the period instead of one burst
    that holds the interpreter for tens of ms). A station nobody watches skips its frames (its
    machine loop runs on regardless); a station whose machine did not tick since its last frame
    (paused) or whose twin is at rest with nothing new to show (:func:`frame_key`) gets a frame
    every ``REST_PERIOD_S`` only.

    The rate: what fits the display's CPU budget (``cpu_share`` of one core for building the
    frames and viser's sending of them, ``VIEWER_FACTOR`` times the measured build cost, shared
    by the watched stations), at most ``max_hz`` and never below ``floor_hz``, the rate an
    operator still sees as motion (:data:`FLOOR_HZ`). Only the machines come before that floor:
    while the pacer (``pacer``, a :class:`awp_console.runtime.LoopGroup`) starts its ticks late,
    the rate halves, down to ``min_hz``, and it comes back once the ticks are on time.

    With a pacer the thread works in the pacer's slack: it wakes when a group tick ends and
    builds the due frames that fit before the next tick is due (at least one per wake, so a
    busy pacer cannot starve the display). A station's own :class:`AdaptiveRate` can still slow
    its frames for a slow browser.
    """

    #: an operator's floor: 8 Hz (125 ms between frames) still reads as motion, not as jumps
    #: (apparent motion breaks up below about 5-8 Hz), adds at most 125 ms (62 ms on average) to
    #: what the trainee sees of the twin's reaction, under the ~200 ms of a human's visual
    #: reaction, and shows the boom's fastest tip (about 0.5 m/s) in steps of about 6 cm
    FLOOR_HZ = 8.0
    REST_PERIOD_S = 0.5  # a station at rest (frame_key unchanged) gets a frame this often
    LATE_HIGH_S = 0.03  # a pacer tick this late: the display halves its rate
    LATE_LOW_S = 0.01  # every pacer tick within this: the rate may rise again
    UP_AFTER_S = 2.0
    DOWN_AFTER_S = 0.5
    VIEWER_FACTOR = 2.0  # viser's sending of a frame, relative to building it
    WAKE_S = 0.01  # about the pacer's period: the display wakes this long before a frame is due
    RETRY_S = 0.01  # a frame the station's own rate held back: asked again this soon
    SLACK_MARGIN_S = 0.001  # a frame starts in the pacer's slack only with this much to spare
    UNWATCHED_LOOK_S = 0.2  # how often a station nobody watches is looked at (a browser came?)

    def __init__(
        self,
        consoles,
        max_hz: float,
        *,
        pacer=None,
        cpu_share: float = 0.3,
        floor_hz: float = FLOOR_HZ,
        min_hz: float = 2.0,
    ):
        import threading

        self.consoles = list(consoles)
        self.max_hz = float(max_hz)
        self.floor_hz = min(float(floor_hz), self.max_hz)
        self.min_hz = min(float(min_hz), self.floor_hz)
        self.hz = self.max_hz  # every watched station's frame rate now
        self.budget_hz = self.max_hz  # what the CPU budget allows (before the floor)
        self.pacer = pacer
        self.cpu_share = cpu_share
        self.frame_cpu_s = 0.0  # smoothed CPU time of one station frame, s
        self.frame_wall_s = 0.0  # smoothed wall time of one, s (what fits in the pacer's slack)
        self.rounds = 0  # wakes of the display thread
        self.frames = 0  # station frames pushed
        self.cpu_s = 0.0  # the display thread's CPU time building frames, s
        self.skipped = 0  # station frame slots skipped for want of a browser
        n = len(self.consoles)
        self._shown: list = [None] * n  # the snapshot each station's last frame showed
        self._keys: list = [None] * n  # its frame_key
        self._shown_s = [-float("inf")] * n  # when (perf_counter s)
        self._due = [0.0] * n  # when each station's next frame is due (perf_counter s)
        self._limit_hz = self.max_hz  # the load-feedback limit (halved on late pacer ticks)
        self._changed_s = -float("inf")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="classroom-display", daemon=True)

    def start(self) -> None:
        now, n = time.perf_counter(), max(1, len(self.consoles))
        self._due = [now + i / (n * self.hz) for i in range(len(self.consoles))]  # staggered
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)

    def watched(self) -> int:
        return sum(1 for c in self.consoles if c.clients)

    def _fits(self) -> bool:
        """Another frame fits before the pacer's next tick is due."""
        if self.pacer is None:
            return True
        return self.pacer.slack_s() > self.frame_wall_s + self.SLACK_MARGIN_S

    def _round(self, now_s: float) -> int:
        """The due frames of the watched stations, most overdue first, as many as fit in the
        pacer's slack (at least one); returns how many were pushed. A paused twin's page keeps
        its last frame."""
        period = 1.0 / self.hz
        due = []
        for i, c in enumerate(self.consoles):
            if self._due[i] > now_s:
                continue
            if not c.clients:
                self.skipped += 1
                self._due[i] = now_s + max(period, self.UNWATCHED_LOOK_S)
                continue
            due.append(i)
        due.sort(key=self._due.__getitem__)
        pushed = 0
        for i in due:
            if pushed and not self._fits():
                break  # the rest wait for the next slack (they stay due, most overdue first)
            pushed += self._frame(i, time.perf_counter(), period)
        return pushed

    def _frame(self, i: int, now_s: float, period: float) -> int:
        """Station ``i``'s frame if it has something to show; 1 if pushed."""
        c = self.consoles[i]
        snap = c.loop.latest
        key = frame_key(snap, c) if snap is not self._shown[i] else self._keys[i]
        if snap is self._shown[i] or (
            key is not None and key == self._keys[i] and now_s - self._shown_s[i] < self.REST_PERIOD_S
        ):
            self._due[i] = now_s + period  # paused or at rest: nothing new (texts at the rest rate)
            return 0
        frames = c.frames
        c0 = time.thread_time()
        try:
            c.push_frame(self.rounds)
        except Exception as e:  # noqa: BLE001 - one station's display must not stop the others
            c.display_fault(e)
        cpu, wall = time.thread_time() - c0, time.perf_counter() - now_s
        self.cpu_s += cpu
        if c.frames <= frames:  # held back by the station's own rate (a slow browser)
            self._due[i] = now_s + self.RETRY_S
            return 0
        self._shown[i], self._keys[i], self._shown_s[i] = snap, key, now_s
        # on schedule: the next one a period after this one was due (the stagger stays); far
        # behind: a period from now (no burst of catch-up frames)
        self._due[i] = max(self._due[i] + period, now_s)
        first = self.frame_cpu_s == 0.0
        self.frame_cpu_s = cpu if first else 0.9 * self.frame_cpu_s + 0.1 * cpu
        self.frame_wall_s = wall if first else 0.9 * self.frame_wall_s + 0.1 * wall
        return 1

    def adapt(self, frame_cpu_s: float, watched: int, pacer_late_s: float, now_s: float) -> float:
        """Every watched station's next frame rate from the frame cost, the number of watched
        stations and the pacer's latest lateness."""
        if pacer_late_s > self.LATE_HIGH_S and now_s - self._changed_s > self.DOWN_AFTER_S:
            self._limit_hz, self._changed_s = max(self.min_hz, self._limit_hz / 2), now_s
        elif pacer_late_s < self.LATE_LOW_S and now_s - self._changed_s > self.UP_AFTER_S:
            if self._limit_hz < self.max_hz:
                self._limit_hz, self._changed_s = min(self.max_hz, self._limit_hz * 2), now_s
        cost = self.VIEWER_FACTOR * frame_cpu_s * max(1, watched)
        self.budget_hz = self.cpu_share / cost if cost > 0 else self.max_hz
        budget = max(self.floor_hz, min(self.max_hz, self.budget_hz))
        self.hz = max(self.min_hz, min(self._limit_hz, budget))
        return self.hz

    def _run(self) -> None:
        while not self._stop.is_set():
            # asleep until about a pacer period before the next frame is due, then the slack
            # after the next group tick (no wake per tick when no frame is due)
            ahead = min(self._due, default=0.0) - time.perf_counter()
            if self.pacer is not None and self.pacer.members:
                if ahead > 2 * self.WAKE_S:
                    self._stop.wait(ahead - self.WAKE_S)
                self.pacer.wait_tick(self.WAKE_S * 5)
            else:
                self._stop.wait(max(ahead, self.WAKE_S / 10))
            if self._stop.is_set():
                break
            now = time.perf_counter()
            self.frames += self._round(now)
            self.rounds += 1
            late = self.pacer.take_peak_late() if self.pacer is not None else 0.0
            self.adapt(self.frame_cpu_s, self.watched(), late, time.perf_counter())


#: joint changes below these show no difference on the page (rad, m): the twin is at rest
REST_ANGLE_RAD = 1e-4
REST_LENGTH_M = 2e-4


def frame_key(snap, console):
    """What a frame shows that must reach the page at once: the twin's pose (quantised to what
    is visible), the alarms, faults, e-stop and stop reason. None: no status yet (always push)."""
    st = getattr(snap, "status", None)
    if st is None:
        return None
    tr = getattr(snap, "truth", None)
    j = getattr(tr, "joints", None) or st.joints
    pose = (
        round(j.theta1 / REST_ANGLE_RAD),
        round(j.theta2 / REST_ANGLE_RAD),
        round(j.l3 / REST_LENGTH_M),
        round(j.theta5 / REST_ANGLE_RAD),
    )
    return (
        pose,
        st.alarms,
        st.faults,
        snap.faults,
        st.estop_latched,
        st.enabled,
        st.reason,
        tuple(getattr(console, "input_faults", ())),
        getattr(console, "_input_fault", None),
    )


#: the PIN field is drawn as dots: viser 1.1.1's text input has no password type; it renders the
#: label as ``<label for=UUID>`` (the handle's uuid) in the same flex row as the input, so the
#: row is found with ``:has()``; ``-webkit-text-security`` works in Chromium, Safari and Firefox
#: (>= 124). A style element in GUI HTML applies; no script runs.
PIN_MASK_CSS = (
    "<style>.mantine-Flex-root:has(label[for='{uuid}']) input {{-webkit-text-security: disc !important;}}</style>"
)


def fault_html(lines: tuple[str, ...]) -> str:
    return "".join(
        f'<div style="background:#c92a2a;color:white;font-weight:700;padding:6px 8px;margin:2px 8px;'
        f'border-radius:4px">INPUT FAULT: {html.escape(t)}: motion stopped; release every control '
        f"(the holder resets)</div>"
        for t in lines
    )


def run_until_interrupt(
    stop: Callable[[], None],
    start: Callable[[], None] | None = None,
    banner: Callable[[], str] | None = None,
) -> int:
    """``start()``, print ``banner()``, block until Ctrl-C, then ``stop()`` (a served console or
    classroom): the serve commands' end. A Ctrl-C at any moment from ``start`` on (while it
    starts, or just after the banner, before the wait: a script that waits for the banner and
    interrupts at once) ends in ``stop()`` and exit 0, never a traceback past a running server."""
    try:
        if start is not None:
            start()
        if banner is not None:
            print(banner(), flush=True)
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("awp-console: stopping", flush=True)
    finally:
        stop()
    return 0
