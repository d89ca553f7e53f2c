"""The console: a viser server wired to a :class:`MachineLoop` (twin or CAN link).

Threads: the machine loop (100 Hz, paced, owns the link) calls :meth:`Console._on_tick` after
each tick, which buffers plot data and sets the next tick's command from the arbiter and the
joystick; viser's event loop runs the (async, ordered) GUI and drag callbacks; a display thread
assigns scene and plot handles at ``display_hz`` inside ``server.atomic()``.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from dataclasses import dataclass

import numpy as np

from awp_console.console import geometry as geo
from awp_console.console import panels as pn
from awp_console.console import plots
from awp_console.console.arbitration import Access, Arbiter
from awp_console.console.joystick import SPEED_RANGES, Jog, Stick, combine, read
from awp_console.console.served import ServedConsole
from awp_console.console.scenarios import EdgeFollow, VibrationTest, load_building, results_table
from awp_console.control.controller import Controller, OperatorCommand
from awp_console.control.kinematics import Joints, Kinematics
from awp_console.errors import AwpError, InputError
from awp_console.runtime import MachineLoop

DISPLAY_HZ = 30.0
SPECTRUM_EVERY = 8  # display frames per spectrum update
TEXT_EVERY = 6  # display frames per status text update
PATHS_EVERY = 15  # display frames per tip-path update


@dataclass(frozen=True)
class ServeOptions:
    machine: str = "awp24"
    link: str = "twin"
    can_interface: str = "socketcand"
    can_channel: str | None = None
    monitor: bool = False
    host: str = "127.0.0.1"
    port: int = 8080
    operator_pin: str | None = None
    allow_origins: tuple[str, ...] = ()


def check_port(host: str, port: int) -> int:
    """Bind-test (host, port); 0 picks a free port. Returns the port or raises InputError."""
    if not 0 <= port <= 65535:
        raise InputError(f"--port {port}: expected 0..65535")
    with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
        try:
            s.bind((host, port))
        except OSError as e:
            raise InputError(f"cannot listen on {host}:{port}: {e.strerror} (is another console running? "
                             f"try --port 0 for a free port)") from None
        return s.getsockname()[1]


def open_machine_link(opts: ServeOptions, machine):
    from awp_console.link import open_link

    if opts.monitor and opts.link != "can":
        raise InputError("--monitor watches a real machine: it needs --link can")
    if opts.link == "twin":
        return open_link("twin", machine)
    kw = {"interface": opts.can_interface, "read_only": opts.monitor}
    if opts.can_channel is not None:
        kw["channel"] = opts.can_channel
    return open_link("can", machine, **kw)


class Console(ServedConsole):
    def __init__(self, machine, link, opts: ServeOptions, *, port: int | None = None, verbose: bool = False,
                 display_hz: float = DISPLAY_HZ):
        import viser

        self.display_hz = display_hz
        self.m, self.opts = machine, opts
        self.kin = Kinematics(machine)
        self.loop = MachineLoop(machine, link, Controller(machine))
        self.has_truth = callable(getattr(link, "truth", None))
        self.arbiter = Arbiter(Access.for_host(opts.host, opts.operator_pin, opts.monitor or link.read_only),
                               machine.controller.safety.deadman_timeout_s)
        self.sticks = {"left": Stick("left"), "right": Stick("right")}
        self.jog = Jog(machine.controller.safety.deadman_timeout_s)
        self.lock = threading.Lock()  # arbiter, sticks and scenario state
        self.enable_state = self.arbiter.update(0.0, True)
        self.scenario: EdgeFollow | VibrationTest | None = None
        self.vib_results: list[tuple[str, dict[str, float]]] = []
        self.building = load_building()
        # buffers (written by the loop thread)
        acc_rate = machine.sensors.tip_accelerometer.rate_hz
        self.acc_rate = acc_rate
        self.accel = plots.Ring(int(plots.WINDOW_S * acc_rate) + 16, 3)
        self.ticks = plots.Ring(int(plots.WINDOW_S * 100) + 16, 6)  # err, laser err, U/U_s lift, slew
        self.path_d = plots.Ring(2000, 3)
        self.path_a = plots.Ring(2000, 3)
        self._accel_mag = 0.0
        self._tick_n = 0
        self.frames = 0  # display frames pushed (for the benchmark)
        self.last_demand_change_s = -math.inf
        self.last_stick_event_s = -math.inf  # arrival of the holder's last drag/jog event (benchmark)
        self.last_jog_fresh_s = -math.inf  # arrival of the holder's last fresh jog press (benchmark)
        self._alarm_key = None
        self._last_demands = (0.0, 0.0, 0.0, 0.0)
        self._laser = None
        self._laser_err = float("nan")

        self.server = viser.ViserServer(host=opts.host, port=opts.port if port is None else port, verbose=verbose)
        self.port = self.server.get_port()
        from awp_console.console.scene import TwinScene

        self.scene = pn_scene = TwinScene(self.server.scene, machine, self.building)
        self.ui = pn.build_shared(self.server.gui, machine, self.loop.controller, self.arbiter.access.describe())
        pn_scene.set_track(self.ui.track.value)
        pn_scene.exaggeration = self.ui.exaggeration.value
        self.jog.level = self.ui.jog_level.value
        self.clients: dict[int, pn.ClientPanels] = {}
        self._wire_shared()
        self.attach_web()  # Origin gate, input checks, callback guard, /awp/state (served.py)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self.loop.add_listener(self.guard_listener(self._on_tick))
        self._stop = threading.Event()
        self._display = threading.Thread(target=self._display_loop, name="console-display", daemon=True)

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> None:
        self.loop.start()
        self._display.start()

    def stop(self) -> None:
        self._stop.set()
        if self._display.is_alive():
            self._display.join(timeout=2.0)
        self.loop.stop()
        self.close_web()
        self.server.stop()
        self.loop.link.close()

    @property
    def _holder_md(self):
        return self.ui.holder_text

    @property
    def _status_md(self):
        return self.ui.status

    def _drop_inputs(self) -> None:
        for s in self.sticks.values():
            s.centre()
        self.jog.clear()

    # -- clients -------------------------------------------------------------------------
    async def _on_connect(self, client) -> None:
        with self.lock:
            self.arbiter.connect(client.client_id)
        client.camera.position = (-9.0, -17.0, 9.0)
        client.camera.look_at = (7.0, 0.0, 3.0)
        cp = pn.build_client(client, needs_pin=self.arbiter.access.pin is not None)
        self.clients[client.client_id] = cp
        self._wire_client(client, cp)
        self._refresh_roles()

    async def _on_disconnect(self, client) -> None:
        cid = client.client_id
        with self.lock:
            was_holder = self.arbiter.holder == cid
            self.arbiter.disconnect(cid)
            for s in self.sticks.values():
                if s.owner == cid:
                    s.centre()
            if was_holder:
                self.jog.clear()
        self.clients.pop(cid, None)
        self._refresh_roles()

    def _wire_client(self, client, cp: pn.ClientPanels) -> None:
        self._wire_access(client, cp)

        @client.camera.on_update
        async def _(camera) -> None:
            pn.place_hud(client, cp)

        for name, knob in cp.knobs.items():
            self._wire_knob(client, cp, name, knob)

    def _wire_knob(self, client, cp: pn.ClientPanels, name: str, knob) -> None:
        cid = client.client_id
        stick = self.sticks[name]

        async def on_drag(event) -> None:
            now = time.monotonic()
            trigger = event.modifier == "shift"
            with self.lock:
                if cid != self.arbiter.holder:
                    return
                stick.drag(event.phase, cid, event.end_screen_pos, now, trigger=trigger and event.phase != "end")
                self.last_stick_event_s = now
                self.arbiter.stick_event(cid, now, any(s.trigger for s in self.sticks.values()),
                                         all(s.value == (0.0, 0.0) for s in self.sticks.values()))
                value = stick.value
            knob.position = pn.knob_position(cp.rests[name], value, cp.travel)

        knob.on_drag("left")(on_drag)
        knob.on_drag("left", modifier="shift")(on_drag)

    # -- shared GUI ----------------------------------------------------------------------
    def _holder_only(self, event) -> bool:
        return event.client_id == self.arbiter.holder

    def _wire_jog(self, btn, axis: int, sign: int) -> None:
        """A hold-to-run button: its hold stream runs the function and is the heartbeat."""

        @btn.on_hold(callback_hz=20.0)
        async def _(event) -> None:
            now = time.monotonic()
            cid = event.client_id
            with self.lock:
                if cid != self.arbiter.holder or self.arbiter.access.read_only:
                    return
                res = self.jog.hold(cid, axis, sign, now)
                if res == "lost":
                    return  # a stream that resumes after a stall never restarts the boom
                others = (all(s.value == (0.0, 0.0) for s in self.sticks.values())
                          and self.jog.running(now) == [(axis, sign)])
                self.arbiter.jog_hold(cid, now, fresh=res == "fresh", others_neutral=others)
                self.last_stick_event_s = now
                if res == "fresh":
                    self.last_jog_fresh_s = now

        @btn.on_click
        async def _(event) -> None:
            cid = event.client_id
            with self.lock:
                if cid != self.arbiter.holder:
                    mine = False
                else:
                    mine = True
                    self.jog.release(cid, axis, sign)
                    self.arbiter.jog_release(cid, time.monotonic(), any_left=self.jog.pressed())
            if not mine and event.client is not None:
                event.client.add_notification("read-only", "take control to drive", color="yellow",
                                              auto_close_seconds=3.0)

    def _wire_shared(self) -> None:
        ui, ctl = self.ui, self.loop.controller
        for (axis, sign), btn in ui.jog.items():
            self._wire_jog(btn, axis, sign)

        @ui.enable.on_hold(callback_hz=20.0)
        async def _(event) -> None:
            with self.lock:
                self.arbiter.enable_hold(event.client_id, time.monotonic())

        @ui.enable.on_click
        async def _(event) -> None:
            with self.lock:
                self.arbiter.enable_release(event.client_id, time.monotonic())

        @ui.estop.on_click
        async def _(event) -> None:
            with self.lock:
                self.arbiter.estop(event.client_id)
                self.scenario = None if isinstance(self.scenario, VibrationTest) else self.scenario
                self.loop.set_command(OperatorCommand(estop=True))

        @ui.reset.on_click
        async def _(event) -> None:
            # between ticks (loop lock), and no command computed before the reset may follow it
            with self.loop.locked(), self.lock:
                ok, msg = self.arbiter.reset(event.client_id)
                if ok:
                    ctl.reset_estop()
                    self.loop.set_command(OperatorCommand(estop=False))
                    self.clear_input_faults()
            if not ok and event.client is not None:
                event.client.add_notification("reset refused", msg, color="red", auto_close_seconds=4.0)

        def setting(handle, apply):
            state = {"value": handle.value, "reverting": False}

            @handle.on_update
            async def _(event) -> None:
                if state["reverting"]:
                    state["reverting"] = False
                    return
                server_side = event.client_id is None  # set by the console itself (scenario, tests)
                if not server_side and (self.arbiter.access.read_only or not self._holder_only(event)):
                    state["reverting"] = True
                    handle.value = state["value"]
                    if event.client is not None:
                        event.client.add_notification("read-only", "take control to change settings",
                                                      color="yellow", auto_close_seconds=3.0)
                    return
                state["value"] = handle.value
                with self.loop.locked():
                    apply(handle.value)

        setting(ui.shaper, ctl.set_shaper)
        setting(ui.sdc, ctl.set_sdc)
        setting(ui.payload, self._set_payload)
        setting(ui.mode, self._set_mode)
        setting(ui.jog_level, self._set_jog_level)
        setting(ui.speed, lambda v: None)

        @ui.track.on_update
        async def _(event) -> None:
            self.scene.set_track(ui.track.value)

        @ui.exaggeration.on_update
        async def _(event) -> None:
            self.scene.exaggeration = ui.exaggeration.value

        @ui.start_scenario.on_click
        async def _(event) -> None:
            if not self._holder_only(event):
                return
            self.start_scenario(ui.scenario.value)

    def _set_mode(self, mode: str) -> None:
        with self.lock:
            self.jog.invalidate()  # a held button changes meaning: release and press again
        pn.relabel_jog(self.ui.jog, mode)

    def _set_jog_level(self, level: float) -> None:
        with self.lock:
            self.jog.level = float(level)

    def _set_payload(self, kg: float) -> None:
        self.loop.controller.set_payload(kg)
        set_plant = getattr(self.loop.link, "set_payload", None)
        if set_plant is not None:
            set_plant(kg)  # the twin carries what the operator loads

    def start_scenario(self, kind: str) -> None:
        with self.lock:
            self.path_d.clear()
            self.path_a.clear()
            if kind == "edge":
                self.scenario = EdgeFollow(self.building)
                self.ui.mode.value = "cartesian"
            elif kind == "vibration":
                self.scenario = VibrationTest(self.loop.controller.shaper_kind)
                self.ui.mode.value = "open_loop"
            else:
                self.scenario = None
        self.ui.scenario_text.content = self._scenario_text()

    def _scenario_text(self) -> str:
        sc = self.scenario
        if isinstance(sc, EdgeFollow):
            return sc.describe()
        if isinstance(sc, VibrationTest):
            return f"vibration test ({sc.shaper}): hold ENABLE; full lift for {sc.move_s:.0f} s, then stop"
        return "free operation  \n" + (results_table(self.vib_results) if self.vib_results else "")

    # -- the loop thread -----------------------------------------------------------------
    def _on_tick(self, snap) -> None:
        """After each 100 Hz tick: buffer data, set the next command. Keep it cheap."""
        frame, st = snap.frame, snap.status
        if frame is not None:
            for a in frame.accel:
                self.accel.append(a.t_s, plots.accel_motion(a, frame.theta5_rad.value))
            if frame.accel:
                self._accel_mag = math.sqrt(sum(v * v for v in plots.accel_motion(frame.accel[-1], 0.0)))
        tip = self._actual_tip(snap)
        err = float("nan")
        if st is not None:
            if st.x_d is not None and tip is not None:
                err = math.sqrt((st.x_d.x - tip[0]) ** 2 + (st.x_d.y - tip[1]) ** 2 + (st.x_d.z - tip[2]) ** 2)
            self._tick_n += 1
            if self._tick_n % 5 == 0:  # paths at 20 Hz
                if st.x_d is not None:
                    self.path_d.append(snap.t_s, (st.x_d.x, st.x_d.y, st.x_d.z))
                if tip is not None:
                    self.path_a.append(snap.t_s, tuple(tip))
            self._laser = self._laser_ray(st.joints, tip)
        now = time.monotonic()
        with self.lock:
            sc = self.scenario
            laser_err = float("nan")
            if isinstance(sc, EdgeFollow):
                e = sc.update(snap.t_s, None if self._laser is None else self._laser[1], self._accel_mag)
                laser_err = float("nan") if e is None else e
            self._laser_err = laser_err
            u, us = (st.u, st.u_s) if st is not None else ((0.0,) * 4, (0.0,) * 4)
            k = plots.M3S_TO_LPM
            self.ticks.append(snap.t_s, (err, laser_err, u[1] * k, us[1] * k, u[0] * k, us[0] * k))
            # set under the lock: a reset/e-stop handler then never races a stale command
            self.loop.set_command(self._command(now, snap.t_s))
        d = snap.demands.as_tuple()
        if d != self._last_demands:
            self._last_demands = d
            self.last_demand_change_s = now

    def _command(self, now: float, t_s: float) -> OperatorCommand:
        mode = self.ui.mode.value
        reading = read(self.sticks["left"], self.sticks["right"], mode)
        sticks = combine(reading.sticks, self.jog.sticks(now))
        neutral = all(v == 0.0 for v in sticks)
        sc = self.scenario
        self.enable_state = self.arbiter.update(now, neutral or isinstance(sc, VibrationTest))
        if isinstance(sc, VibrationTest):
            if self.enable_state.enabled:
                sticks = sc.sticks(t_s)
                if sc.update(t_s, self._accel_mag):
                    self.vib_results.append((sc.shaper, sc.result))
                    self.scenario = None
            else:
                sticks = (0.0, 0.0, 0.0, 0.0)
        return OperatorCommand(mode=mode, sticks=sticks, enable=self.enable_state.enabled,
                               estop=self.arbiter.estop_latched, speed=SPEED_RANGES[self.ui.speed.value])

    def _actual_tip(self, snap) -> np.ndarray | None:
        """True tip (twin) or the controller's estimate (real machine), O0, m."""
        tr = snap.truth
        if tr is not None:
            tip = getattr(tr, "tip", None)
            if tip is not None:
                return np.array([tip.x, tip.y, tip.z]) if hasattr(tip, "x") else np.asarray(tip[:3], dtype=float)
        st = snap.status
        return None if st is None else np.array([st.tip.x, st.tip.y, st.tip.z])

    def _laser_ray(self, j: Joints, tip: np.ndarray | None):
        if tip is None:
            return None
        phi = j.theta1 + j.theta5
        d = np.array([math.cos(phi), math.sin(phi), 0.0])
        origin = tip + 0.9 * d + np.array([0.0, 0.0, -0.3])
        hit = geo.laser_hit(origin, d, self.building.face_point, self.building.face_normal)
        if hit is None or not (self.building.y_min <= hit[1] <= self.building.y_max) or \
                not (-self.m.geometry.base_height_m <= hit[2] <= self.building.height_m - self.m.geometry.base_height_m):
            return None
        return origin, hit

    # -- the display thread --------------------------------------------------------------
    def push_frame(self, n: int) -> None:
        snap = self.loop.latest
        if snap is None or snap.status is None:
            return
        st = snap.status
        tip = self._actual_tip(snap)
        tr = snap.truth
        if tr is not None and getattr(tr, "tip_rigid", None) is not None:
            defl = tip - np.asarray(tr.tip_rigid, dtype=float)
        else:  # real machine: the controller's sag estimate
            rigid = self.kin.fk(st.joints)
            defl = np.zeros(3) if tip is None else tip - np.array([rigid.x, rigid.y, rigid.z])
        pose = geo.boom_pose(self.m.geometry.L_O0O1_m, st.joints.theta1, st.joints.theta2, st.joints.l3)
        defl = defl - (defl @ pose.axis) * pose.axis  # bending only, no axial part
        now = snap.t_s
        ui = self.ui
        with self.server.atomic():
            self.scene.update(st.joints, defl, st.payload_kg, self._laser)
            t, v = self.accel.window(now)
            ui.plot_accel.data = plots.as_data(t, v)
            t, v = self.ticks.window(now)
            ui.plot_tracking.data = plots.as_data(t, np.nan_to_num(v[:, 0:2]))
            ui.plot_flows.data = plots.as_data(t, v[:, 2:6])
            if n % SPECTRUM_EVERY == 0:
                self._push_spectrum(st)
            self._push_alarm(snap)
            if n % TEXT_EVERY == 0:
                ui.status.content = pn.status_markdown(snap, self.enable_state.reason, self.kin)
                ui.scenario_text.content = self._scenario_text()
                self._refresh_roles()
            if n % PATHS_EVERY == 0:
                self.scene.update_paths(self.path_d.ordered()[1], self.path_a.ordered()[1])
        self.frames += 1

    def _push_alarm(self, snap) -> None:
        """The red banner (only sent when it changes) and a notification when an alarm starts."""
        st = snap.status
        faults = tuple(st.faults) + tuple(snap.faults)
        key = (st.alarms, faults, st.estop_latched, round(st.payload_kg))
        if key == self._alarm_key:
            return
        new = [a for a in st.alarms if self._alarm_key is None or a.split(":")[0] not in
               " ".join(self._alarm_key[0])]
        self._alarm_key = key
        html = pn.alarm_html(st.alarms, faults, st.estop_latched, st.payload_kg, self.m.rated_payload_kg)
        self.ui.alarm.content = html
        self.ui.alarm.visible = bool(html)
        for a in new:
            for client in list(self.server.get_clients().values()):
                client.add_notification("ALARM", a + ": motion stopped", color="red", auto_close_seconds=8.0)

    def _push_spectrum(self, st) -> None:
        _, v = self.accel.ordered()
        v = v[~np.isnan(v).any(axis=1)] if len(v) else v
        omega, amp = plots.spectrum(v[:, 1:3] if len(v) else np.zeros((0, 2)), self.acc_rate)
        keep = omega <= 40.0
        omega, amp = omega[keep], amp[keep]
        if len(omega) < 2:
            return
        top = float(amp.max()) if amp.size else 1.0
        top = top if top > 0 else 1.0
        on = st.shaper != "none"
        cols = np.column_stack([amp, plots.marker(omega, st.omega_n.get("slew") if on else None, top),
                                plots.marker(omega, st.omega_n.get("lift") if on else None, top)])
        self.ui.plot_spectrum.data = plots.as_data(omega, cols)


def run_console(opts: ServeOptions, *, ready=None) -> int:
    """Serve until Ctrl-C. ``ready(console)`` is called once the server listens."""
    from awp_console.config import load_machine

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
    console.start()
    print(f"awp-console: serving {machine.name} on {console.url}  ({console.arbitration_note()})", flush=True)
    if ready is not None:
        ready(console)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        print("awp-console: stopping", flush=True)
    finally:
        console.stop()
    return 0
