"""``awp-console serve --machine fbtb``: the thesis's Flexible Beam Test Bed in the browser.

The twin (:class:`sim.fbtb.FbtbPlant`, 1 kHz) and the base-actuator controller
(:class:`awp_console.control.fbtb_controller.FbtbControl`, the gain-scheduled variant by default)
run in a paced thread, 10 cycles per 10 ms batch. The page shows the six beam sections bending in
the horizontal plane (seen from above, bending exaggerated), the platform at its present radius
(it moves with the mass shifting), a base-angle jog (hold-to-run buttons, the same deadman and
heartbeat as the AWP console), the thesis's moves (20 deg -> 0 deg step; translate 4 m <-> 2 m)
and live plots of base angle, tip deflection and actuator torque. Each move is measured as the
experiment measures it (:func:`awp_console.experiments.fbtb_tables.step_figures`: overshoot, 5 %
rise and settling of the base angle over the experiment's 30 s) and the tip's settling below 5 mm;
the page lists the last moves with their figures.

Access is the AWP console's: one browser holds control (moves, jog, tuning, reset), every other
one watches read-only; any browser may press E-STOP, which closes the valve (x_v = 0) and latches
until the holder resets.
"""

from __future__ import annotations

import logging
import math
import threading
import time

import numpy as np

from awp_console import collector, realtime
from awp_console.console import panels as pn
from awp_console.console import plots
from awp_console.console.arbitration import Access, Arbiter
from awp_console.console.joystick import Jog
from awp_console.console.served import ServedConsole

log = logging.getLogger(__name__)

DISPLAY_HZ = 10.0
BATCH = 10  # plant cycles per loop wake-up (10 ms)
JOG_RATE_DEG_S = 5.0  # base-angle jog at level 1
DEADMAN_S = 0.5  # the AWP machine file's controller.safety.deadman_timeout_s
BEAM_Z = 1.0  # beam height above the ground, m (drawing only)
WINDOW_S = 30.0  # the thesis's runs are 30 s
TUNING_DEFAULT = "scheduled"
MOVES_SHOWN = 5  # moves listed on the page, newest first

SUMMARY_MD = (
    "**PNL Flexible Beam Test Bed**: a flexible, hydraulically driven link of variable length "
    "(2-4 m by mass shifting), seen from above; the folder below tells more."
)
ABOUT_MD = """**The PNL Flexible Beam Test Bed** (Pacific Northwest National Laboratory, the thesis's test bed):
a 4.17 m flexible link swinging in the horizontal plane, driven at its base by a hydraulic rotary
actuator through a servo valve. Its length is varied by **mass shifting**: the beam's mass and the
240 kg tip platform move in toward 2 m (or out to 4 m), which changes its inertia and its first
bending mode (0.35 Hz at 4 m, 1.06 Hz at 2 m, base clamped). Drawn from above, bending
exaggerated: six rigid sections joined by five torsional springs, the platform in orange.

*Plots*: base angle (reference, the notch-filtered plan, the measured angle, the tip's angle),
the tip's deflection from the straight line at the base angle, the actuator's torque (limit
+-1000 N m). *Moves*: the thesis's 20 -> 0 deg step (Table 1) and the translations; each is
measured as `experiment fbtb-table1` does (overshoot, 5 % rise and settling of the base angle)
plus when the tip stays within 5 mm."""

ANGLE = plots.PlotSpec(
    "base angle (deg)",
    ("reference", "planned (notch-filtered)", "measured", "tip"),
    ("#7f7f7f", "#ff7f0e", "#1f77b4", "#2ca02c"),
)
DEFLECTION = plots.PlotSpec("tip deflection from the base line (mm)", ("deflection",), ("#d62728",))
TORQUE = plots.PlotSpec("actuator torque (N m)", ("torque",), ("#9467bd",))


def tip_deflection_m(theta: float, tip_xy: tuple[float, float]) -> float:
    """Lateral offset of the platform from the straight line at the base angle (left positive)."""
    x, y = tip_xy
    return -x * math.sin(theta) + y * math.cos(theta)


def section_poses(
    radii_lengths: tuple[float, ...], angles: tuple[float, ...], theta: float, exaggeration: float
) -> list[tuple[tuple[float, float], float]]:
    """(centre xy, heading) per section, with the bending (angle minus base angle) exaggerated."""
    out, p = [], np.zeros(2)
    for L, a in zip(radii_lengths, angles):
        h = theta + exaggeration * (a - theta)
        d = np.array([math.cos(h), math.sin(h)])
        out.append(((float(p[0] + d[0] * L / 2), float(p[1] + d[1] * L / 2)), h))
        p = p + d * L
    return out


def _wxyz_z(angle: float) -> tuple[float, float, float, float]:
    return (math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2))


class MoveRecord:
    """One move as the page measures it: the base angle, tip deflection and torque from its start,
    for the experiment's duration (30 s), then frozen. ``target_rad`` None: a translation (the
    base holds its angle; only the tip and torque are measured)."""

    def __init__(
        self,
        label: str,
        t0_s: float,
        theta0_rad: float,
        target_rad: float | None,
        duration_s: float,
        band: float,
        defl0_mm: float,
        torque0_Nm: float,
    ):
        self.label, self.t0_s, self.theta0, self.target = label, t0_s, theta0_rad, target_rad
        self.duration_s, self.band = duration_s, band
        self.t, self.theta, self.defl_mm, self.torque = [0.0], [theta0_rad], [defl0_mm], [torque0_Nm]
        self.recording = True
        self.note = ""

    def add(self, t_s: float, theta_rad: float, defl_mm: float, torque_Nm: float) -> None:
        dt = t_s - self.t0_s
        if dt <= self.t[-1]:
            return
        self.t.append(dt)
        self.theta.append(theta_rad)
        self.defl_mm.append(defl_mm)
        self.torque.append(torque_Nm)
        if dt >= self.duration_s:
            self.recording = False

    def stop(self, note: str) -> None:
        self.recording, self.note = False, note

    def figures(self) -> dict:
        """Overshoot %, rise s, settling s (None: not settled (yet)) of the base angle by the
        experiment's own function; the tip's settling below TIP_BAND_MM; peak torque."""
        from awp_console.experiments.fbtb_tables import TIP_BAND_MM, step_figures, tip_settling_s

        out = {
            "elapsed_s": self.t[-1],
            "peak_torque_Nm": max(abs(v) for v in self.torque),
            "tip_settling_s": tip_settling_s(self.t, self.defl_mm, TIP_BAND_MM),
            "tip_now_mm": self.defl_mm[-1],
        }
        if self.target is not None and len(self.t) >= 2:
            m = step_figures(self.t, self.theta, self.theta0, self.target, self.band)
            out.update(overshoot_pct=m.overshoot_pct, rise_s=m.rise_s, settling_s=m.settling_s)
        return out


def _s(v: float | None, final: bool) -> str:
    return f"{v:.2f} s" if v is not None else ("> 30 s" if final else "not yet")


def moves_markdown(log: list[MoveRecord]) -> str:
    """The page's move list, newest first: figures as experiment fbtb-table1 reports them."""
    if not log:
        return "no move yet: run the step or a translation"
    from awp_console.experiments.fbtb_tables import TIP_BAND_MM

    rows = [
        f"| move | overshoot | rise (5 %) | settling (5 %) | tip < {TIP_BAND_MM:g} mm | peak torque |",
        "|---|---|---|---|---|---|",
    ]
    for r in reversed(log):
        f = r.figures()
        final = not r.recording
        state = "" if final else f" (running, {f['elapsed_s']:.0f} s)"
        if r.note:
            state = f" ({r.note})"
        if "rise_s" in f:
            figs = f"{f['overshoot_pct']:.2f} % | {_s(f['rise_s'], final)} | {_s(f['settling_s'], final)}"
        else:
            figs = "- | - | -"
        rows.append(f"| {r.label}{state} | {figs} | {_s(f['tip_settling_s'], final)} | {f['peak_torque_Nm']:.0f} N m |")
    return "\n".join(rows)


class FbtbConsole(ServedConsole):
    """The test-bed page; the same lifecycle as :class:`awp_console.console.app.Console`."""

    def __init__(
        self,
        machine,
        opts,
        *,
        port: int | None = None,
        verbose: bool = False,
        display_hz: float = DISPLAY_HZ,
        tuning: str = TUNING_DEFAULT,
    ):
        import viser

        from awp_console.sim.fbtb import FbtbPlant

        self.m, self.opts = machine, opts
        self.display_hz = display_hz
        self._Plant = FbtbPlant
        self.tuning = tuning
        self.lock = threading.Lock()  # plant, controller, arbiter, jog
        self.arbiter = Arbiter(Access.for_host(opts.host, opts.operator_pin, opts.monitor), DEADMAN_S)
        self.jog = Jog(DEADMAN_S, level=1.0)
        self.enable_state = self.arbiter.update(0.0, True)
        self.estop_latched = False
        self.loop_fault = ""  # why the loop stopped the bed (an exception in a cycle), until a reset
        self.pacer_policy = realtime.NORMAL  # the loop thread's scheduling policy (realtime.py)
        self._priority = 0
        self.t_s = 0.0
        self._reset_plant(4.0, 0.0)
        self._torque_limit = machine.plant.hydraulics.torque_limit_Nm - 1e-6
        self.ring = plots.Ring(int(WINDOW_S * 100) + 16, 6)  # ref, plan, theta, tip (deg), defl mm, torque
        self.frames = 0
        self.moves = 0  # moves started (tests)
        self.last_move = ""
        self.move_log: list[MoveRecord] = []  # newest last; the first MOVES_SHOWN are listed
        self.server = viser.ViserServer(host=opts.host, port=opts.port if port is None else port, verbose=verbose)
        self.port = self.server.get_port()
        self._build_gui()
        self.attach_web()  # Origin gate, input checks, callback guard (served.py)
        self._build_scene()
        self.clients: dict[int, pn.ClientPanels] = {}
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)
        self._stop = threading.Event()
        self._loop = threading.Thread(target=self._run_loop, name="fbtb-loop", daemon=True)
        self._display = threading.Thread(target=self._display_loop, name="fbtb-display", daemon=True)

    # -- plant and controller ------------------------------------------------------------
    def _reset_plant(self, length_m: float, theta: float) -> None:
        from awp_console.control.fbtb_controller import FbtbControl

        self.plant = self._Plant(self.m, length_m, theta)
        self.ctl = FbtbControl(self.m.controller, self.tuning, self.plant.dt, theta, length_m, self.m.model)
        self.ref = theta
        self._meas = (theta, 0.0, 0.0)
        self._t_origin = self.t_s - self.plant.t  # console time = plant time + origin
        self.state = self.plant.state

    def reset_estop(self, client_id: int) -> tuple[bool, str]:
        """The holder's reset: the e-stop and a loop fault cleared, a new controller at the
        measured angle. (False, why) for anyone else."""
        with self.lock:
            ok, msg = self.arbiter.reset(client_id)
            if ok:
                self.estop_latched = False
                self.loop_fault = ""
                self._restart_controller()
        return ok, msg

    def _restart_controller(self) -> None:
        """A new controller at the measured angle (tuning change, e-stop reset)."""
        from awp_console.control.fbtb_controller import FbtbControl

        th = self._meas[0]
        self.ctl = FbtbControl(self.m.controller, self.tuning, self.plant.dt, th, self.plant.length_m, self.m.model)
        self.ref = th

    def _cycles(self, n: int, now: float) -> None:
        """``n`` plant cycles with the present command; called with the lock held."""
        self.enable_state = self.arbiter.update(now, not self.jog.running(now))
        rate = 0.0
        if self.enable_state.enabled:
            s = self.jog.sticks(now)[0]
            rate = math.radians(JOG_RATE_DEG_S) * s
        plant, ctl, act, dt = self.plant, self.ctl, self.plant.actuator, self.plant.dt
        lo, hi = math.radians(-60.0), math.radians(60.0)
        meas = self._meas
        for _ in range(n):
            if rate:
                self.ref = min(hi, max(lo, self.ref + rate * dt))
            if self.estop_latched:
                xv = 0.0
            else:
                xv = ctl.step(
                    (self.ref, rate, 0.0), meas, act.torque_Nm, plant.length_m, plant.inertia_length_m, act.pressure_Pa
                )
            t, th, w, a = plant.step(xv)
            meas = (th, w, a)
        self._meas = meas
        self.t_s = self._t_origin + plant.t
        st = plant.state
        tip = math.atan2(st.tip_xy_m[1], st.tip_xy_m[0])
        self.state = st
        defl_mm = 1000.0 * tip_deflection_m(st.theta_rad, st.tip_xy_m)
        self.ring.append(
            self.t_s,
            (
                math.degrees(self.ref),
                math.degrees(ctl.filtered[0]),
                math.degrees(st.theta_rad),
                math.degrees(tip),
                defl_mm,
                st.torque_Nm,
            ),
        )
        if self.move_log and self.move_log[-1].recording:
            self.move_log[-1].add(self.t_s, st.theta_rad, defl_mm, st.torque_Nm)

    def _run_loop(self) -> None:
        self.pacer_policy = realtime.promote(self._priority)
        collector.hold()  # a full collector pass would stall the 1 kHz plant (collector.py)
        try:
            period = BATCH * self.plant.dt
            next_t = time.perf_counter()
            while not self._stop.is_set():
                with self.lock:
                    try:
                        self._cycles(BATCH, time.monotonic())
                    except Exception as e:  # noqa: BLE001 - the loop must not die: valve closed, shown
                        self._cycle_failed(e)
                next_t += period
                ahead = next_t - time.perf_counter()
                if ahead < -0.5:
                    next_t = time.perf_counter()  # far behind (a stall): do not race to catch up
                delay = realtime.pause_s(ahead, period, self.pacer_policy)
                if delay > 0:
                    self._stop.wait(delay)
        finally:
            collector.release()

    def _cycle_failed(self, e: Exception) -> None:
        """A plant/controller cycle raised (called with the lock held): the e-stop latches (the
        valve closes, jogs end), every browser's banner says why, logged once per fault text.
        The loop goes on with the valve closed; the holder's reset restarts the controller."""
        text = f"test-bed loop failed: {type(e).__name__}: {e}"
        if text != self.loop_fault:
            log.error("%s: e-stop latched, valve closed", text, exc_info=e)
        self.loop_fault = text
        self.estop_latched = True
        self.jog.clear()
        try:  # the plant on with the valve closed (a fault in the plant itself: it stands still)
            self._cycles(BATCH, time.monotonic())
        except Exception:  # noqa: BLE001
            pass

    # -- moves (the thesis's) ------------------------------------------------------------
    def start_move(self, kind: str) -> str:
        """``step``: rest at 20 deg at the present length, then the step to 0 deg (section 4.1);
        ``to2`` / ``to4``: mass shifting to 2 m / 4 m over the translation time (Table 1)."""
        e = self.m.experiment
        with self.lock:
            if self.estop_latched:
                return "e-stop latched: reset first"
            if kind == "step":
                length = round(self.plant.length_m * 2) / 2
                self._reset_plant(min(4.0, max(2.0, length)), math.radians(e.start_deg))
                self.ref = math.radians(e.target_deg)
                msg = f"step {e.start_deg:g} deg -> {e.target_deg:g} deg at {self.plant.length_m:.1f} m"
                target = self.ref
            elif kind in ("to2", "to4"):
                to = 2.0 if kind == "to2" else 4.0
                if abs(self.plant.length_m - to) < 1e-6:
                    return f"already at {to:g} m"
                self.plant.translate(to, e.translation_time_s)
                msg = f"translate {self.plant.length_m:.1f} m -> {to:g} m over {e.translation_time_s:g} s"
                target = None  # the base holds its angle: no step to measure
            else:
                raise ValueError(f"unknown move {kind!r}")
            self.moves += 1
            self.last_move = msg
            if self.move_log and self.move_log[-1].recording:
                self.move_log[-1].stop("interrupted by the next move")
            st = self.plant.state
            self.move_log.append(
                MoveRecord(
                    msg,
                    self.t_s,
                    st.theta_rad,
                    target,
                    e.duration_s,
                    e.band,
                    1000.0 * tip_deflection_m(st.theta_rad, st.tip_xy_m),
                    st.torque_Nm,
                )
            )
            del self.move_log[:-MOVES_SHOWN]
        return msg

    # -- GUI -----------------------------------------------------------------------------
    def _build_gui(self) -> None:
        gui = self.server.gui
        e = self.m.experiment
        gui.configure_theme(control_width="medium", dark_mode=False)
        self._holder_md = gui.add_markdown("**control**: nobody")
        self.alarm = gui.add_html("", visible=False)
        self.summary = gui.add_markdown(SUMMARY_MD)
        with gui.add_folder("About the test bed", expand_by_default=False):
            self.about = gui.add_markdown(ABOUT_MD)
        with gui.add_folder("Test bed"):
            self.estop = gui.add_button("E-STOP", color="red", icon="alert-octagon")
            self.reset = gui.add_button("reset e-stop", color="gray")
            self.jog_minus = gui.add_button("base angle - (hold)", color="cyan")
            self.jog_plus = gui.add_button("base angle + (hold)", color="blue")
            self.move_step = gui.add_button(f"step {e.start_deg:g} deg -> {e.target_deg:g} deg")
            self.move_to2 = gui.add_button("translate 4 m -> 2 m")
            self.move_to4 = gui.add_button("translate 2 m -> 4 m")
            from awp_console.control.fbtb_controller import TUNINGS

            self.tuning_dd = gui.add_dropdown("controller tuning", options=TUNINGS, initial_value=self.tuning)
            self.exaggeration = gui.add_slider("bending exaggeration", min=1.0, max=50.0, step=1.0, initial_value=10.0)
        with gui.add_folder("Status"):
            self._status_md = self.status = gui.add_markdown("starting ...")
        with gui.add_folder("Moves (as experiment fbtb-table1 measures them)"):
            self.moves_md = gui.add_markdown(moves_markdown([]))
        with gui.add_folder("Plots"):
            self.plot_angle = plots.add_uplot(gui, ANGLE)
            self.plot_defl = plots.add_uplot(gui, DEFLECTION)
            self.plot_torque = plots.add_uplot(gui, TORQUE)
        self._wire_gui()

    def _wire_gui(self) -> None:
        for btn, sign in ((self.jog_minus, -1), (self.jog_plus, 1)):
            self._wire_jog(btn, sign)

        @self.estop.on_click
        async def _(event) -> None:
            with self.lock:
                self.arbiter.estop(event.client_id)
                self.estop_latched = True
                self.jog.clear()

        @self.reset.on_click
        async def _(event) -> None:
            ok, msg = self.reset_estop(event.client_id)
            if not ok and event.client is not None:
                event.client.add_notification("reset refused", msg, color="red", auto_close_seconds=4.0)

        for btn, kind in ((self.move_step, "step"), (self.move_to2, "to2"), (self.move_to4, "to4")):
            self._wire_move(btn, kind)

        state = {"value": self.tuning_dd.value}

        @self.tuning_dd.on_update
        async def _(event) -> None:
            if event.client_id is not None and (
                event.client_id != self.arbiter.holder or self.arbiter.access.read_only
            ):
                if self.tuning_dd.value != state["value"]:
                    self.tuning_dd.value = state["value"]
                return
            state["value"] = self.tuning_dd.value
            with self.lock:
                self.tuning = self.tuning_dd.value
                self._restart_controller()

    def _wire_move(self, btn, kind: str) -> None:
        @btn.on_click
        async def _(event) -> None:
            if event.client_id != self.arbiter.holder or self.arbiter.access.read_only:
                if event.client is not None:
                    event.client.add_notification(
                        "read-only", "take control to run a move", color="yellow", auto_close_seconds=3.0
                    )
                return
            msg = self.start_move(kind)
            if event.client is not None:
                event.client.add_notification("move", msg, auto_close_seconds=4.0)

    def _wire_jog(self, btn, sign: int) -> None:
        @btn.on_hold(callback_hz=20.0)
        async def _(event) -> None:
            now, cid = time.monotonic(), event.client_id
            with self.lock:
                if cid != self.arbiter.holder or self.arbiter.access.read_only:
                    return
                res = self.jog.hold(cid, 0, sign, now)
                if res != "lost":
                    self.arbiter.jog_hold(
                        cid, now, fresh=res == "fresh", others_neutral=self.jog.running(now) == [(0, sign)]
                    )

        @btn.on_click
        async def _(event) -> None:
            with self.lock:
                if event.client_id == self.arbiter.holder:
                    self.jog.release(event.client_id, 0, sign)
                    self.arbiter.jog_release(event.client_id, time.monotonic(), any_left=self.jog.pressed())

    # -- scene ---------------------------------------------------------------------------
    def _build_scene(self) -> None:
        s = self.server.scene
        s.set_up_direction("+z")
        s.add_light_directional("/light/sun", intensity=2.0, wxyz=(0.9, 0.3, -0.3, 0.0), cast_shadow=False)
        s.add_grid(
            "/ground",
            width=12.0,
            height=12.0,
            cell_size=0.5,
            section_size=1.0,
            position=(2.0, 0.0, 0.0),
            plane="xy",
            shadow_opacity=0.0,
        )
        s.add_cylinder(
            "/base/pedestal", radius=0.25, height=BEAM_Z, color=(90, 90, 90), position=(0.0, 0.0, BEAM_Z / 2)
        )
        s.add_cylinder("/base/actuator", radius=0.35, height=0.25, color=(240, 200, 40), position=(0.0, 0.0, BEAM_Z))
        b = self.m.plant.beam
        self.lengths = tuple(b.section_length_m)
        self.sections = [
            s.add_box(
                f"/beam/section{k}",
                dimensions=(L - 0.02, 0.12, 0.2),
                color=(200, 200, 210) if k % 2 == 0 else (150, 160, 180),
                position=(sum(self.lengths[:k]) + L / 2, 0.0, BEAM_Z),
            )
            for k, L in enumerate(self.lengths)
        ]
        self.platform = s.add_box(
            "/platform",
            dimensions=(0.5, 0.6, 0.35),
            color=(220, 80, 40),
            position=(b.platform_radius_4m_m, 0.0, BEAM_Z + 0.28),
        )
        total = sum(self.lengths)
        self.ref_line = s.add_box(
            "/reference", dimensions=(total, 0.02, 0.02), color=(40, 160, 40), position=(total / 2, 0.0, BEAM_Z + 0.15)
        )
        for r in (2.0, 4.0):
            s.add_icosphere(f"/marks/{r:g}m", radius=0.05, color=(40, 40, 40), position=(r, 0.0, 0.02))

    def _update_scene(self, st, ref: float) -> None:
        ex = self.exaggeration.value
        for h, ((x, y), head) in zip(
            self.sections, section_poses(self.lengths, st.section_angles_rad, st.theta_rad, ex)
        ):
            h.position = (x, y, BEAM_Z)
            h.wxyz = _wxyz_z(head)
        # the platform rides on the beam at its radius (bending exaggerated like the sections)
        r, p = st.platform_radius_m, np.zeros(2)
        a_k = 0.0
        for L, a in zip(self.lengths, st.section_angles_rad):
            h = st.theta_rad + ex * (a - st.theta_rad)
            d = np.array([math.cos(h), math.sin(h)])
            if r <= a_k + L + 1e-9:
                p = p + d * (r - a_k)
                break
            p, a_k = p + d * L, a_k + L
        self.platform.position = (float(p[0]), float(p[1]), BEAM_Z + 0.28)
        self.platform.wxyz = _wxyz_z(math.atan2(p[1], p[0]))
        total = sum(self.lengths)
        self.ref_line.position = (total / 2 * math.cos(ref), total / 2 * math.sin(ref), BEAM_Z + 0.15)
        self.ref_line.wxyz = _wxyz_z(ref)

    # -- clients -------------------------------------------------------------------------
    async def _on_connect(self, client) -> None:
        with self.lock:
            self.arbiter.connect(client.client_id)
        client.camera.position = (3.6, -4.0, 7.0)  # from above and in front; the beam left of the panel
        client.camera.look_at = (3.6, 0.4, BEAM_Z)
        cp = pn.build_client(client, needs_pin=self.arbiter.access.pin is not None, knobs=False)
        self.clients[client.client_id] = cp
        self._wire_access(client, cp)
        self._refresh_roles()

    async def _on_disconnect(self, client) -> None:
        with self.lock:
            if self.arbiter.holder == client.client_id:
                self.jog.clear()
            self.arbiter.disconnect(client.client_id)
        self.clients.pop(client.client_id, None)
        self._refresh_roles()

    # -- display -------------------------------------------------------------------------
    def _status_text(self, st) -> str:
        g = self.ctl.gains
        return "  \n".join(
            [
                f"**{'E-STOP LATCHED' if self.estop_latched else ('JOG ENABLED' if self.enable_state.enabled else 'servo holding')}**"
                f": {self.enable_state.reason}",
                f"base {math.degrees(st.theta_rad):6.2f} deg (reference {math.degrees(self.ref):6.2f}), "
                f"rate {math.degrees(st.theta_dot_rad_s):6.2f} deg/s",
                f"length {st.length_m:.2f} m, platform at {st.platform_radius_m:.2f} m, tip x {st.tip_xy_m[0]:.3f} "
                f"y {st.tip_xy_m[1]:.3f} m, deflection {1000 * tip_deflection_m(st.theta_rad, st.tip_xy_m):.1f} mm",
                f"torque {st.torque_Nm:7.1f} N m"
                + (" (at its limit)" if abs(st.torque_Nm) >= self._torque_limit else "")
                + f", load pressure {st.pressure_Pa / 1e5:6.1f} bar",
                f"tuning {self.tuning}: Kp {g.Kp:.0f} V/rad, Kd {g.Kd:.2f} V s/rad, notches "
                + ", ".join(f"{f:.3f}" for f in g.notch_hz)
                + " Hz, pressure feedback "
                + ("on the measured load pressure" if self.ctl.needs_pressure else "on J th''/Dm")
                + f" x {g.aux:.3g} V/Pa",
                f"last move: {self.last_move or '-'}",
            ]
        )

    def push_frame(self, n: int) -> None:
        with self.lock:
            st = self.state
            ref, now = self.ref, self.t_s
            t, v = self.ring.window(now, WINDOW_S, plots.DISPLAY_POINTS)
        with self.server.atomic():
            self._update_scene(st, ref)
            self.plot_angle.data = plots.as_data(t, v[:, 0:4])
            self.plot_defl.data = plots.as_data(t, v[:, 4:5])
            self.plot_torque.data = plots.as_data(t, v[:, 5:6])
            if n % 3 == 0:
                self.status.content = self._status_text(st)
                with self.lock:
                    md = moves_markdown(self.move_log)
                pn.show_text(self.moves_md, md)
                faults = (self.loop_fault,) if self.loop_fault else ()
                html = pn.alarm_html((), faults, self.estop_latched, 0.0, 1.0)  # e-stop: valve closed
                self.alarm.content = html
                self.alarm.visible = bool(html)
                self._refresh_roles()
        self.frames += 1

    # -- lifecycle -----------------------------------------------------------------------
    def start(self) -> None:
        self._priority = realtime.wanted_priority()  # a bad AWP_RT_PRIORITY: one line, nothing started
        self._loop.start()
        self._display.start()

    def stop(self) -> None:
        self._stop.set()
        for th in (self._display, self._loop):
            if th.is_alive():
                th.join(timeout=2.0)
        self.close_web()
        self.server.stop()
