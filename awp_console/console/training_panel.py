"""The trainee's exercise panel on the AWP page (viser GUI): sign in by name, pick an exercise by
its title, read its guidance, Start / Stop, the live criteria (measured vs threshold), the time
left, PASS/FAIL with the score, and "Replay last attempt".

The run itself (attempt, loop listener, records, replay timing) is :mod:`.exercise_run`; this
module only builds the panel, handles its buttons and draws what the run says. During a replay
the 3D model and the replay plots follow the stored trace (:meth:`TrainingPanel.replay_frame`),
never the machine, and the panel says REPLAY.

Who may act: signing in, starting, stopping and replaying are refused (one line to that browser)
while another browser holds control or the console is read-only; the instructor's pick goes
through :meth:`TrainingPanel.start` directly (``Console.start_exercise``).
"""

from __future__ import annotations

import html
import logging
import math
import time

import numpy as np

from awp_console.console import choices as ch
from awp_console.console import geometry as geo
from awp_console.console import plots
from awp_console.console.exercise_run import ExerciseRun, row_value
from awp_console.control.kinematics import Joints
from awp_console.errors import InputError

log = logging.getLogger(__name__)

REPLAY_WINDOW_S = 10.0
LIVE_TEXT_PERIOD_S = 1.0  # the live criteria are measured on the trace this often, at most
LIVE_CPU_SHARE_MAX = 0.05  # and take at most this share of the display thread's time
REPLAY_ACCEL = plots.PlotSpec(
    "replay: tip acceleration", ("|a| (gravity removed)",), ("#d62728",), y_label="m/s^2", y_soft=(0.0, 0.5)
)
REPLAY_FLOWS = plots.PlotSpec(
    "replay: valve demand",
    ("slew", "lift", "tele", "yaw"),
    ("#2ca02c", "#1f77b4", "#ff7f0e", "#9467bd"),
    y_label="L/min",
    y_soft=(-10.0, 10.0),
)
_FLOW_COLS = ("q_slew_m3s", "q_lift_m3s", "q_tele_m3s", "q_yaw_m3s")


def _fmt(v: float) -> str:
    return "-" if not math.isfinite(v) else f"{v:.3g}"


def banner_html(text: str, color: str) -> str:
    return (
        f'<div style="background:{color};color:white;font-weight:700;padding:4px 8px;margin:2px 8px;'
        f'border-radius:4px">{html.escape(text)}</div>'
    )


class TrainingPanel:
    def __init__(self, console):
        from awp_console.config.exercise import load_exercises

        self.c = console
        self.run = ExerciseRun(
            console.m,
            console.loop,
            getattr(console.opts, "records_db", None),
            building=console.building,
            estop_latched=lambda: console.arbiter.estop_latched,
        )
        console.loop.add_listener(console.guard_listener(self.run.on_tick))
        self.exercises = {ex.title: ex for ex in load_exercises()}
        self._by_id = {ex.id: ex for ex in self.exercises.values()}
        self._live_at = -math.inf
        self._shown: tuple = ()
        self._replaying = False
        self._period_s = LIVE_TEXT_PERIOD_S
        gui = console.server.gui
        titles = tuple(self.exercises) or ("(no exercise)",)
        with gui.add_folder("Exercise (training)", order=-50.0, expand_by_default=True):
            self.banner = gui.add_html("")
            self.name = gui.add_text("trainee name", initial_value="")
            self.sign_in_button = gui.add_button("sign in", color="indigo")
            self.who = gui.add_markdown("**not signed in**: type your name and press sign in")
            self.pick = gui.add_dropdown("exercise", options=titles, initial_value=titles[0])
            self.guidance = gui.add_markdown(self._guidance(titles[0]))
            self.start_button = gui.add_button("Start exercise", color="green")
            self.stop_button = gui.add_button("Stop exercise", color="gray")
            self.live = gui.add_markdown("")
            self.replay_button = gui.add_button("Replay last attempt", color="violet")
            self.stop_replay_button = gui.add_button("Stop replay", color="gray")
            # shown only while replaying: a chart costs a software renderer even when idle
            self.plot_accel = plots.add_uplot(gui, REPLAY_ACCEL, height=140)
            self.plot_flows = plots.add_uplot(gui, REPLAY_FLOWS, height=140)
            self._show_plots(False)
        self._wire()

    # -- buttons ----------------------------------------------------------------------------
    def _refusal(self, client_id) -> str | None:
        """Why this browser may not act on the exercise now (None: it may)."""
        arb = self.c.arbiter
        if arb.access.read_only:
            return arb.access.describe()
        if client_id is not None and arb.holder is not None and arb.holder != client_id:
            return f"{arb.holder_name()} holds control: only the holder runs exercises"
        return None

    def _act(self, event, what: str, fn) -> None:
        why = self._refusal(event.client_id)
        try:
            if why is not None:
                raise InputError(why)
            fn()
        except InputError as e:
            self.who.content = f"**{what} refused**: {html.escape(str(e))}"
            if event.client is not None:
                event.client.add_notification(f"{what} refused", str(e), color="red", auto_close_seconds=5.0)
        self.update_text(force=True)

    def _wire(self) -> None:
        def sign_in() -> None:
            name = self.run.sign_in(self.name.value)
            self.who.content = f"**signed in: {html.escape(name)}**"

        @self.sign_in_button.on_click
        async def _(event) -> None:
            self._act(event, "sign in", sign_in)

        @self.pick.on_update
        async def _(event) -> None:
            self.guidance.content = self._guidance(self.pick.value)

        @self.start_button.on_click
        async def _(event) -> None:
            self._act(event, "start", lambda: self.start(self._id_of(self.pick.value)))

        @self.stop_button.on_click
        async def _(event) -> None:
            self._act(event, "stop", self.run.stop)

        @self.replay_button.on_click
        async def _(event) -> None:
            self._act(event, "replay", self.run.start_replay)

        @self.stop_replay_button.on_click
        async def _(event) -> None:
            self.run.stop_replay()
            self.update_text(force=True)

    def _id_of(self, title: str) -> str:
        ex = self.exercises.get(title)
        if ex is None:
            raise InputError(f"exercise {str(title)[:60]!r}: not in the list")
        return ex.id

    def _guidance(self, title: str) -> str:
        ex = self.exercises.get(title)
        if ex is None:
            return "no exercise files found (assets/exercises)"
        crit = "  \n".join(f"- {html.escape(c.label or c.metric)}" for c in ex.criteria)
        return f"{html.escape(ex.guidance)}  \n**time limit** {ex.time_limit_s:.0f} s; **to pass**:  \n{crit}"

    # -- starting ---------------------------------------------------------------------------
    def start(self, exercise_id: str, trainee: str | None = None) -> None:
        """Start ``exercise_id`` on this station (the page's Start, the instructor's pick)."""
        c = self.c
        if trainee is None and self.run.trainee is None and c.station is not None:
            trainee = c.station.name  # the instructor picked before the trainee signed in
        ex = self.run.start(exercise_id, trainee)
        with c.lock:
            c.scenarios.start("free", c.loop.controller.shaper_kind)
            c.telemetry.clear_paths()
            c._drop_inputs()
        # the page's settings follow the exercise (the twin already has them)
        c.select_mode(ex.mode)
        c.ui.shaper.value = ch.label(ch.SHAPER_LABELS, ex.shaper)
        if ex.title in self.exercises and self.pick.value != ex.title:
            self.pick.value = ex.title
        self.update_text(force=True)

    def command(self, cmd):
        """The console's command as the run changes it (replay: neutral; a scripted driver's)."""
        return self.run.command(cmd)

    # -- the display thread -----------------------------------------------------------------
    def update_text(self, force: bool = False) -> None:
        """The banner and the live criteria (measured at most once a second)."""
        now = self.run.clock()
        if not force and now - self._live_at < self._period_s:
            return
        self._live_at = now
        t0 = time.perf_counter()
        banner, live = self._texts()
        # a long trace (the edge task's metrics loop over it) costs more: measure less often,
        # so the measuring never takes more than a few percent of the CPU from the machine loop
        self._period_s = max(LIVE_TEXT_PERIOD_S, (time.perf_counter() - t0) / LIVE_CPU_SHARE_MAX)
        if (banner, live) == self._shown:
            return
        self._shown = (banner, live)
        self.banner.content = banner
        self.live.content = live

    def _texts(self) -> tuple[str, str]:
        run = self.run
        rp = run.replay
        if rp is not None:
            return (
                banner_html(f"REPLAY of attempt {rp.attempt_id}: the machine does not move", "#7048e8"),
                f"replaying attempt {rp.attempt_id} ({rp.duration_s:.0f} s); the twin holds still",
            )
        att = run.attempt
        if att is None:
            return "", ""
        rows = [
            f"| {'ok' if r.passed else '..' if att.result is None else 'FAIL'} | {html.escape(r.label)} "
            f"| {_fmt(r.measured)} | {r.op} {r.threshold:g} {html.escape(r.unit)} |"
            for r in run.live_criteria()
        ]
        table = "| | criterion | measured | to pass |\n|---|---|---|---|\n" + "\n".join(rows)
        head = f"**{html.escape(att.exercise.title)}**, trainee {html.escape(att.trainee)}"
        if att.result is None:
            drv = " (scripted driver)" if att.autopilot else ""
            return (
                banner_html(f"EXERCISE RUNNING{drv}: {run.time_left_s():.0f} s left", "#1971c2"),
                f"{head}  \ntime {att.time_s:.0f} s of {att.exercise.time_limit_s:.0f} s  \n\n{table}",
            )
        r = att.result
        verdict = f"{'PASS' if r.passed else 'FAIL'}: score {r.score:.1f} of 100"
        if run.save_error:
            stored = f"**not stored**: {html.escape(run.save_error)}"
        elif run.record_id is not None:
            stored = f"stored as record {run.record_id}"
        else:
            stored = "storing..."
        return (
            banner_html(verdict, "#2b8a3e" if r.passed else "#c92a2a"),
            f"{head}  \n{verdict} (ended by {html.escape(r.ended_by)}, {r.duration_s:.0f} s); {stored}  \n\n{table}",
        )

    def replay_frame(self, n: int) -> bool:
        """While replaying: the 3D model and the replay plots from the trace (False otherwise)."""
        got = self.run.replay_row()
        if got is None:
            if self._replaying:  # the replay just ended: the banner and its plots go
                self._replaying = False
                self._show_plots(False)
                self.update_text(force=True)
            return False
        if not self._replaying:
            self._replaying = True
            self._show_plots(True)
        t, row = got
        c = self.c
        j = Joints(*(row_value(row, n) for n in ("theta1_rad", "theta2_rad", "l3_m", "theta5_rad")))
        if not all(math.isfinite(v) for v in (j.theta1, j.theta2, j.l3, j.theta5)):
            return True
        tip = np.array([row_value(row, "tip_x_m"), row_value(row, "tip_y_m"), row_value(row, "tip_z_m")])
        rigid = c.kin.fk(j)
        defl = tip - np.array([rigid.x, rigid.y, rigid.z]) if np.isfinite(tip).all() else np.zeros(3)
        pose = geo.boom_pose(c.m.geometry.L_O0O1_m, j.theta1, j.theta2, j.l3)
        defl = defl - (defl @ pose.axis) * pose.axis
        load = row_value(row, "load_kg")
        payload = load if math.isfinite(load) else c.m.rated_payload_kg
        laser = c.telemetry.laser_ray(j, tip) if np.isfinite(tip).all() else None
        with c.server.atomic():
            c.scene.update(j, defl, payload, laser)
            if n % 3 == 0:
                self._replay_plots(t)
        self.update_text()
        return True

    def _show_plots(self, on: bool) -> None:
        self.plot_accel.visible = self.plot_flows.visible = on

    def _replay_plots(self, t_s: float) -> None:
        rp = self.run.replay
        if rp is None:
            return
        a = rp.trace.array
        t = a[:, 0]
        keep = (t >= t_s - REPLAY_WINDOW_S) & (t <= t_s)
        step = max(1, int(np.ceil(keep.sum() / plots.DISPLAY_POINTS)))
        tt = t[keep][::step]
        acc = rp.trace.col("accel_mps2")[keep][::step, None]
        flows = np.column_stack([rp.trace.col(n)[keep][::step] for n in _FLOW_COLS]) * plots.M3S_TO_LPM
        self.plot_accel.data = plots.as_data(tt, np.nan_to_num(acc))
        self.plot_flows.data = plots.as_data(tt, flows)
