"""The AWP console: a viser server wired to a :class:`MachineLoop` (twin or CAN link).

This module composes the pieces and owns the operator's command; each job lives in its own
module: options (:mod:`options`), GUI callbacks (:mod:`input_wiring`), the page input script and
its channel (:mod:`input_channel`, :mod:`page_input`, :mod:`page_driver`), the loop-thread
buffers (:mod:`telemetry`), the display frame (:mod:`display`) and the scenarios
(:mod:`scenario_run`).

Threads: the machine loop (100 Hz, paced, owns the link) pulls the operator's command at the
start of every tick from :meth:`Console.command_source` (the one place a command is made, from
the input state) and calls :meth:`Console._on_tick` after it (telemetry, the scenario);
viser's event loop runs the GUI, drag and page-channel callbacks, which only change the input
state under ``Console.lock`` (no handler sends a command); a display thread pushes frames at
``display_hz`` inside ``server.atomic()``.

The command's arbitration (:meth:`Console.current_command`): the holder's sticks, jog buttons
or the CAN joystick, gated by the arbiter's deadman and E-STOP; then the scenario's scripted
sticks; then the exercise run (a replay sends neutral, a scripted driver's command replaces the
operator's); E-STOP latched beats all of them. An input fault, the instructor's E-STOP or a reset
change the state the next pull reads, so none of them can be overtaken by a command computed
before it.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
import traceback

from awp_console.console import cameras, input_wiring, page_layout
from awp_console.console import choices as ch
from awp_console.console import panels as pn
from awp_console.console.arbitration import Access, Arbiter
from awp_console.console.can_input import CanJoystickDriver
from awp_console.console.display import AdaptiveRate, Display
from awp_console.console.joystick import JOG_LABELS, SPEED_RANGES, ZERO, Jog, Stick, command_sticks
from awp_console.console.loop_lag import LoopLag
from awp_console.console.options import DISPLAY_HZ, ServeOptions, check_display_hz, check_port, open_machine_link
from awp_console.console.pacing import TickWake
from awp_console.console.page_driver import PageDriver
from awp_console.console.page_input import (
    IDLE_SEND_PERIOD_S,
    KEYS,
    MAX_MESSAGE_BYTES,
    SEND_PERIOD_S,
    STALL_REPORT_S,
    InputQuality,
    parse,
)
from awp_console.console.scenario_run import ScenarioRun
from awp_console.console.served import ServedConsole, run_until_interrupt
from awp_console.console.telemetry import Telemetry, actual_tip
from awp_console.console.training_panel import TrainingPanel
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.control.kinematics import Kinematics
from awp_console.errors import AwpError, InputError
from awp_console.runtime import MachineLoop, StampedCommand
from awp_console.training.scenarios import load_building

__all__ = ["Console", "ServeOptions", "DISPLAY_HZ", "check_port", "open_machine_link", "run_console"]
ENABLE_LABEL = "ENABLE (hold)"
#: the page script grabs a knob within this radius (fraction of the view's half-height)
KNOB_GRAB = pn.KNOB_TRAVEL + 2 * pn.KNOB_RADIUS
#: the stall assumed for a browser whose page has not reported for a second
PENDING_STALL_S = 1.0
#: the longest a tick waits for the input state (an input handler holds it): the last command
#: is used instead, ageing on the loop's clock until the deadman makes it neutral
SOURCE_LOCK_WAIT_S = 0.005
log = logging.getLogger(__name__)


class Console(ServedConsole):
    station = None  # the classroom station (classroom.Station) this console serves, if any
    paused = False  # the instructor froze the twin (its loop stopped)
    exercise_id: str | None = None  # the exercise the instructor picked
    training = None  # the exercise panel (training_panel.TrainingPanel)

    def __init__(
        self,
        machine,
        link,
        opts: ServeOptions,
        *,
        port: int | None = None,
        verbose: bool = False,
        display_hz: float | None = None,
    ):
        import viser

        from awp_console.console.input_channel import InputChannel
        from awp_console.console.scene import TwinScene

        self.display_hz = check_display_hz(opts.display_hz if display_hz is None else display_hz)
        self.m, self.opts = machine, opts
        self.kin = Kinematics(machine)
        self.loop = MachineLoop(machine, link, Controller(machine), source=self.command_source)
        self.has_truth = callable(getattr(link, "truth", None))
        timeout_s = machine.controller.safety.deadman_timeout_s
        self.arbiter = Arbiter(Access.for_host(opts.host, opts.operator_pin, opts.monitor or link.read_only), timeout_s)
        self.can_joystick = CanJoystickDriver.for_link(self.arbiter, link)  # None: no joystick on the link
        self.sticks = {"left": Stick("left"), "right": Stick("right")}
        self.jog = Jog(timeout_s)
        self.page = PageDriver(self.arbiter, self.jog, self.sticks, timeout_s)
        self.quality = InputQuality()  # the holder's page
        self._page_stall: dict[int, tuple[float, float]] = {}  # client -> (arrival, stall) of its last snapshot
        # arbiter, sticks, jog, page driver and scenario state. The locks' order: this one, then
        # the loop's (:meth:`between_ticks`), then the telemetry's. The loop thread holds the
        # loop's during a tick and takes the others only with a timeout (SOURCE_LOCK_WAIT_S), so
        # a handler that holds this one, however long, never holds up a tick
        self.lock = threading.Lock()
        self.enable_state = self.arbiter.update(0.0, True)
        self.building = load_building()
        self.scenarios = ScenarioRun(self.building)
        self.telemetry = Telemetry(machine, self.building)
        self.frames = 0  # display frames pushed (for the benchmark)
        self.last_demand_change_s = -math.inf
        self.last_stick_event_s = -math.inf  # arrival of the holder's last input event (benchmark)
        self.last_jog_fresh_s = -math.inf  # arrival of the holder's last fresh jog press (benchmark)
        self._last_demands = (0.0, 0.0, 0.0, 0.0)
        self._loop_t_s = 0.0
        self._input_fault: str | None = None
        self._pulled: StampedCommand | None = None  # the command the loop pulled last
        self._made: tuple | None = None  # (fields, command) of the last neutral-stick command made
        self.ticks_unrecorded = 0  # ticks whose scenario step was skipped: a handler held the state
        self._knobs_shown: dict[int, tuple] = {}
        self.eye_clients: set[int] = set()  # browsers whose camera rides in the basket

        self.server = viser.ViserServer(host=opts.host, port=opts.port if port is None else port, verbose=verbose)
        self.port = self.server.get_port()
        page_layout.install_page(self.server)
        self.scene = TwinScene(self.server.scene, machine, self.building)
        self.ui = pn.build_shared(self.server.gui, machine, self.loop.controller, self.arbiter.access.describe())
        # the settings the command needs, held here (the loop thread never reads a GUI handle)
        self._mode = ch.internal(ch.MODE_LABELS, self.ui.mode.value, "mode")
        self._speed = SPEED_RANGES[self.ui.speed.value]
        with self.server.gui.add_folder("Input quality"):
            self.ui_input_quality = self.server.gui.add_markdown(self.quality.describe(0.0))
        self.scene.set_track(self.ui.track.value)
        self.scene.exaggeration = self.ui.exaggeration.value
        self.jog.level = self.ui.jog_level.value
        self.clients: dict[int, pn.ClientPanels] = {}
        labels = sorted({lb for mode in JOG_LABELS.values() for pair in mode for lb in pair} | {ENABLE_LABEL})
        self._labels = frozenset(labels)
        self.channel = InputChannel(
            self.server,
            {
                "period_ms": 1000 * SEND_PERIOD_S,
                "idle_period_ms": 1000 * IDLE_SEND_PERIOD_S,
                "stall_report_ms": 1000 * STALL_REPORT_S,
                "labels": labels,
                "enable_label": ENABLE_LABEL,
                "keys": sorted(KEYS),
                "knob_spots": pn.KNOB_SPOTS,
                "knob_grab": KNOB_GRAB,
            },
            self._on_page_message,
            self._on_page_close,
            self._on_page_error,
            MAX_MESSAGE_BYTES,
            holds=lambda cid: cid == self.arbiter.holder,
        )
        self.display = Display(self)
        self.rate = AdaptiveRate(self.display_hz)
        input_wiring.wire_shared(self)
        self.attach_web()  # Origin gate, input checks, callback guard, /awp/state (served.py)
        self.loop_lag = LoopLag()  # the web server's event loop: input and display share it
        self.loop_lag.start(self.web.event_loop)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self.loop.add_listener(self.guard_listener(self._on_tick))
        self.training = TrainingPanel(self)  # its driver's command reaches the loop through current_command
        self._stop = threading.Event()
        self.tick_wake = TickWake()  # the tick past a frame's slot wakes the display (_on_tick)
        self._display = threading.Thread(target=self._display_loop, name="console-display", daemon=True)

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> None:
        self.loop.start()
        self._display.start()

    def stop(self) -> None:
        self._stop.set()
        self.tick_wake.release()
        if self._display.is_alive():
            self._display.join(timeout=2.0)
        self.loop.stop()
        self.loop_lag.stop()
        self.close_web()
        self.server.stop()
        self.loop.link.close()

    @property
    def _holder_md(self):
        return self.ui.holder_text

    @property
    def _status_md(self):
        return self.ui.status

    @contextlib.contextmanager
    def between_ticks(self):
        """Hold the input state and the loop (no tick runs), in that order: for a change to
        both, such as an e-stop reset. A tick that starts as they are let go cannot reuse a
        command made before the change: it gets a neutral one."""
        with self.lock:
            try:
                with self.loop.locked():
                    yield
            finally:  # (a change that failed half-way too)
                self._pulled = None

    def _drop_inputs(self) -> None:
        for s in self.sticks.values():
            s.centre()
        self.jog.clear()

    # -- clients -------------------------------------------------------------------------
    async def _on_connect(self, client) -> None:
        with self.lock:
            self.arbiter.connect(client.client_id)
        self.channel.attach(client)  # first: the rest waits for the browser's camera
        cameras.apply(client, cameras.View(*cameras.HOME))
        cp = pn.build_client(client, needs_pin=self.arbiter.access.pin is not None)
        wide = client.camera.image_width >= page_layout.WIDE_SCREEN_PX
        views = page_layout.build_client_page(client, self.ui, wide)
        self.clients[client.client_id] = cp
        input_wiring.wire_client(self, client, cp)
        input_wiring.wire_views(self, client, views)
        self._refresh_roles()

    async def _on_disconnect(self, client) -> None:
        cid = client.client_id
        self.channel.detach(cid)
        with self.lock:
            was_holder = self.arbiter.holder == cid
            self.arbiter.disconnect(cid)
            self.page.drop(cid, time.monotonic())
            for s in self.sticks.values():
                if s.owner == cid:
                    s.centre()
            if was_holder:
                self.jog.clear()
        self.clients.pop(cid, None)
        self._knobs_shown.pop(cid, None)
        self.eye_clients.discard(cid)
        page_layout.detach_client(self.ui, cid)
        self._refresh_roles()

    # -- the page input channel (viser's event loop) -------------------------------------
    def _on_page_message(self, cid: int, obj, now: float) -> None:
        inp = parse(obj, self._labels)  # InputError: refused by the channel
        with self.lock:
            self._page_stall[cid] = (now, inp.stall_s)
            if cid != self.arbiter.holder or self.arbiter.access.read_only:
                return
            self.quality.add(now, inp.stall_s, inp.sent_s)
            self.page.apply(cid, inp, self.mode, now)
            self.note_input(cid, now)

    def _on_page_close(self, cid: int, now: float) -> None:
        with self.lock:
            self._page_stall.pop(cid, None)
            self.page.drop(cid, now)

    def _on_page_error(self, cid: int | None, text: str) -> None:
        """A refused snapshot: that browser's holds are released (press again), the fault shown."""
        now = time.monotonic()
        with self.lock:
            self._input_fault = f"page input refused: {text[:120]}"
            if cid is not None:
                self.page.drop(cid, now)

    def note_input(self, cid: int, now: float, fresh: bool = False) -> None:
        """An input event of the holder arrived (benchmark time stamps)."""
        self.last_stick_event_s = now
        if fresh:
            self.last_jog_fresh_s = now

    def _make_fault_line(self):
        """The INPUT FAULT line sits in the safety panel, under E-STOP (moves no control)."""
        with self.ui.safety_tab:
            return self.server.gui.add_html("", visible=False)

    def clear_input_faults(self) -> None:
        """The holder's reset: the web guard's faults and the page channel's refusal."""
        super().clear_input_faults()
        self._input_fault = None

    def page_input_faults(self) -> tuple[str, ...]:
        """The page input channel's refusal, if any (the web guard's are ``input_faults``)."""
        return () if self._input_fault is None else (self._input_fault,)

    def input_quality_text(self) -> str:
        now = time.monotonic()
        with self.lock:
            lag = self.loop_lag.recent_max(now, self.quality.window_s)
            text = (
                self.quality.describe(now)
                + f"  \ndisplay {self.rate.hz:.0f} Hz (of {self.display_hz:.0f})"
                + ("" if lag is None else f"; server event loop lag max {1000 * lag:.0f} ms")
            )
            if self.arbiter.holder is not None and self.page.pad_lost(self.arbiter.holder):
                text += "  \n**gamepad lost**: release the deadman and press it again"
        return text

    # -- settings ------------------------------------------------------------------------
    @property
    def mode(self) -> str:
        """The drive mode's internal value (the dropdown shows its label)."""
        return self._mode

    def set_mode(self, mode: str) -> None:
        """The mode dropdown changed (its callback): the next tick drives in ``mode``."""
        mode = ch.internal(ch.MODE_LABELS, mode, "mode")
        with self.lock:
            self._mode = mode
            self.jog.invalidate()  # a held button changes meaning: release and press again
        pn.relabel_jog(self.ui.jog, mode)

    def select_mode(self, mode: str) -> None:
        """The console itself picks ``mode`` (a scenario, an exercise): at once, and on the page."""
        mode = ch.internal(ch.MODE_LABELS, mode, "mode")
        with self.lock:
            self._mode = mode
        self.ui.mode.value = ch.label(ch.MODE_LABELS, mode)  # its callback relabels the jog buttons

    def set_speed(self, range_name: str) -> None:
        """The speed range dropdown changed: its scale for the next tick."""
        if range_name not in SPEED_RANGES:
            raise InputError(f"speed range {range_name!r}: one of {', '.join(SPEED_RANGES)}")
        with self.lock:
            self._speed = SPEED_RANGES[range_name]

    def set_jog_level(self, level: float) -> None:
        with self.lock:
            self.jog.level = float(level)

    def set_payload(self, kg: float) -> None:
        self.loop.controller.set_payload(kg)
        set_plant = getattr(self.loop.link, "set_payload", None)
        if set_plant is not None:
            set_plant(kg)  # the twin carries what the operator loads

    def start_exercise(self, exercise_id: str) -> None:
        """Start ``exercise_id`` on this console (the instructor's pick; the page's Start)."""
        self.training.start(exercise_id)

    def start_scenario(self, kind: str) -> None:
        kind = ch.internal(ch.SCENARIO_LABELS | ch.BUTTON_SCENARIO_LABELS, kind, "scenario")
        with self.lock:
            self.telemetry.clear_paths()
            mode = self.scenarios.start(kind, self.loop.controller.shaper_kind)
        if mode is not None:
            self.select_mode(mode)
        self.ui.scenario_text.content = self.scenarios.text()

    # -- the command ---------------------------------------------------------------------
    def current_command(self, now: float) -> OperatorCommand:
        """The operator's command at monotonic time ``now`` from the arbiter, sticks, jog and
        scenario (call under ``self.lock``). The one place a command is made."""
        mode = self._mode
        sticks = command_sticks(self.sticks["left"], self.sticks["right"], mode, self.jog.sticks(now))
        joy = self.can_joystick.update(now) if self.can_joystick is not None else None
        if joy is not None:  # the CAN joystick holds control: its sticks and mode
            sticks, mode = joy.sticks, joy.mode or mode
        neutral = sticks is ZERO or all(v == 0.0 for v in sticks)
        self.enable_state = self.arbiter.update(now, neutral or self.scenarios.scripted)
        enabled = self.enable_state.enabled
        sticks = self.scenarios.sticks(self._loop_t_s, enabled, sticks)
        cmd = self._made_command(mode, sticks, enabled, self.arbiter.estop_latched, self._speed)
        return cmd if self.training is None else self.training.command(cmd)  # replay, scripted driver

    def _made_command(self, mode: str, sticks: tuple, enable: bool, estop: bool, speed: float) -> OperatorCommand:
        """``OperatorCommand(...)`` of these fields; the last one again when it had the same
        fields and every stick at zero (most ticks: a command is immutable, and building and
        checking one each tick took a sixth of the console's share of a cold tick)."""
        key = (mode, enable, estop, speed)
        made = self._made
        if sticks is ZERO and made is not None and made[0] == key:
            return made[1]
        cmd = OperatorCommand(mode=mode, sticks=sticks, enable=enable, estop=estop, speed=speed)
        self._made = (key, cmd) if sticks is ZERO else None
        return cmd

    def command_source(self) -> StampedCommand:
        """The loop's command source, pulled at the start of every tick (the loop thread).

        It waits at most :data:`SOURCE_LOCK_WAIT_S` for the input state; if an input handler
        holds it longer, the tick gets the last command with its old stamp, which ages and turns
        neutral at the deadman timeout. An exception here is an input fault (motion stops, every
        browser shows it) and the loop makes this tick neutral."""
        loop = self.loop
        if not self.lock.acquire(timeout=SOURCE_LOCK_WAIT_S):
            return self._pulled if self._pulled is not None else loop.stamp(OperatorCommand(mode=self._mode))
        try:
            pulled = loop.stamp(self.current_command(time.monotonic()))
        except Exception as e:
            self.lock.release()
            self.input_fault(f"exception in the command source: {type(e).__name__}: {e}", traceback.format_exc())
            raise
        self._pulled = pulled
        self.lock.release()
        return pulled

    # -- the loop thread -----------------------------------------------------------------
    def _on_tick(self, snap) -> None:
        """After each 100 Hz tick: buffer data, run the scenario. Keep it cheap: the display
        thread records the tick (telemetry.py) unless a scenario runs, which reads it now."""
        tel = self.telemetry
        now = time.monotonic()
        if self.scenarios.active is None:
            self._loop_t_s = snap.t_s
            if tel.defer(snap):  # nobody builds frames: record the queue here
                self._record_now(tel, None)
        else:
            self._record_now(tel, snap)
        d = snap.demands.as_tuple()
        if d != self._last_demands:
            self._last_demands = d
            self.last_demand_change_s = now
        self.tick_wake.tick()

    def _record_now(self, tel: Telemetry, snap) -> None:
        """Record the queued ticks, then ``snap`` (if given) with the scenario's step (the loop
        thread; it waits for neither lock longer than :data:`SOURCE_LOCK_WAIT_S`)."""
        if not tel.lock.acquire(timeout=SOURCE_LOCK_WAIT_S):
            if snap is not None:  # the display records the queue: this tick waits its turn there
                tel.defer(snap)
                self.ticks_unrecorded += 1  # the scenario misses this tick
            return
        try:
            tel.drain_locked()
            if snap is None:
                return
            tel.record(snap)
            if self.lock.acquire(timeout=SOURCE_LOCK_WAIT_S):  # the loop thread never waits on a handler
                try:
                    self._loop_t_s = snap.t_s
                    tel.record_flows(snap, self.scenarios.edge_error(snap.t_s, lambda: tel.laser, tel.accel_mag))
                    self.scenarios.tick(snap.t_s, self.enable_state.enabled, tel.accel_mag)
                finally:
                    self.lock.release()
            else:
                self.ticks_unrecorded += 1  # the scenario and the flow plot miss this tick
        finally:
            tel.lock.release()

    # -- the display thread --------------------------------------------------------------
    def push_frame(self, n: int) -> None:
        now = time.monotonic()
        with self.lock:
            stall = self._pace_stall(now)
        self.rate.update(stall, now, self.loop_lag.recent_max(now))
        if not self.rate.due(now):
            return
        # the frame, every browser's part of it included (its plots, the holder's knobs), goes
        # out when complete, in a window of its own, with one wake of viser's sender
        # (FrameWindow.frame flushes). viser otherwise windows messages for 1/60 s after each
        # window (and again after a poll that fell inside a frame's atomic block): frames went
        # out 17-35 ms after they were made, and two frames shared one window a few times a
        # minute (29.8 windows/s at 30 Hz)
        with self.display.window.frame():
            pushed = self.display.push_frame(self.frames)
            if pushed:
                self._show_knobs()
        if pushed:
            self.frames += 1

    def _pace_stall(self, now: float) -> float | None:
        """The main-thread stall that sets the display pace: the holder's page, or the slowest page
        while nobody drives; a browser that has not reported lately (loading, no script) counts
        as stalled, so a page still loading is not flooded at the full rate."""
        cids = [self.arbiter.holder] if self.arbiter.holder is not None else list(self.clients)
        stalls = []
        for cid in cids:
            t, s = self._page_stall.get(cid, (-math.inf, 0.0))
            stalls.append(s if t >= now - 1.0 else PENDING_STALL_S)
        return max(stalls) if stalls else None

    def follow_basket(self, client) -> None:
        """Put one browser's camera in the basket (the operator's view)."""
        snap = self.loop.latest
        if snap is None or snap.status is None:
            return
        j = snap.status.joints
        tip = actual_tip(snap)
        if tip is not None:
            cameras.apply(client, cameras.basket_eye(tip, j.theta1 + j.theta5))

    def _show_knobs(self) -> None:
        """The holder's knobs follow the sticks (per-browser scene, sent only on change)."""
        cid = self.arbiter.holder
        cp = self.clients.get(cid) if cid is not None else None
        if cp is None or not cp.knobs:
            return
        values = tuple(self.sticks[n].value for n in cp.knobs)
        if self._knobs_shown.get(cid) == values:
            return
        self._knobs_shown[cid] = values
        for name, knob in cp.knobs.items():  # this browser's scene: its own buffer, out with the frame
            knob.position = pn.knob_position(cp.rests[name], self.sticks[name].value, cp.travel)


def run_console(opts: ServeOptions, *, ready=None) -> int:
    """Serve until Ctrl-C. ``ready(console)`` is called once the server listens."""
    from awp_console.config import load_machine

    check_display_hz(opts.display_hz)
    machine = load_machine(opts.machine)
    kind = getattr(machine, "kind", None)
    if kind not in ("awp", "fbtb"):
        raise AwpError(f"--machine {opts.machine}: no console view for machine kind {kind!r}")
    port = check_port(opts.host, opts.port)
    if kind == "fbtb":
        if opts.link != "twin" or opts.monitor:
            raise InputError("--machine fbtb: the test bed runs on its twin only (--link twin, no --monitor)")
        from awp_console.console.fbtb_app import FbtbConsole

        console = FbtbConsole(machine, opts, port=port)
    else:
        link = open_machine_link(opts, machine)
        console = Console(machine, link, opts, port=port)
    if console.port != port:  # viser moved to another port: someone took ours meanwhile
        console.stop()
        raise InputError(f"port {port} on {opts.host} was taken while starting (viser chose {console.port})")

    def start() -> None:
        console.start()
        if ready is not None:
            ready(console)

    return run_until_interrupt(
        console.stop,
        start,
        lambda: f"awp-console: serving {machine.name} on {console.url}  ({console.arbitration_note()})",
    )
