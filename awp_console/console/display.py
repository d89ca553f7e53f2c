"""The display frame: scene, plots, alarm banner and status text pushed to every browser.

Called by the display thread (:meth:`ServedConsole._display_loop`) at the display rate; the
scene moves every frame, plots and texts at lower rates (what a person reads) so a slow
renderer has less to do.
"""

from __future__ import annotations

import math

import numpy as np

from awp_console.console import choices as ch
from awp_console.console import distances, page_layout, plots
from awp_console.console import panels as pn
from awp_console.console import telemetry as tm
from awp_console.console.frame_window import FrameWindow
from awp_console.console.pacing import next_slot
from awp_console.console.scene_frame import bending_only
from awp_console.console.telemetry import actual_tip
from awp_console.console.tracker_panel import TrackerPanel

PLOTS_EVERY = 3  # display frames per time-plot update (10 Hz at 30 Hz)
#: display frames per spectrum update (2 Hz at 30 Hz: each one adds 5 % new data to its 10 s
#: window; at 3.75 Hz it was a third of a point of the console's CPU at rest, issue 15)
SPECTRUM_EVERY = 15
TEXT_EVERY = 6  # display frames per status text update
PATHS_EVERY = 15  # display frames per tip-path update


def reads_telemetry(n: int) -> bool:
    """Frame ``n`` reads the telemetry buffers (plots, spectrum, texts, paths): it records the
    queued ticks first. The others draw the scene from the frame's own snapshot: the ticks wait
    for the next frame that reads (in a batch the first tick costs 78 us to record and each next
    one 16-28 us: draining on a third of the frames halved its CPU, 0.63 -> 0.30 % of a core)."""
    return n % PLOTS_EVERY == 0 or n % SPECTRUM_EVERY == 0 or n % TEXT_EVERY == 0 or n % PATHS_EVERY == 0


class AdaptiveRate:
    """The display rate the holder's page keeps up with: halved while its main thread stalls
    (each frame makes a software renderer draw for a while), raised back step by step once it
    keeps up. Scene updates go to every browser, so the holder's page sets the pace."""

    STALL_HIGH_S = 0.25
    STALL_LOW_S = 0.10
    #: the server's event loop (which also carries the operator's input) lagging this much
    #: halves the rate too, and it must be below LAG_LOW_S to raise it again
    LAG_HIGH_S = 0.08
    LAG_LOW_S = 0.03
    DOWN_AFTER_S = 0.5
    UP_AFTER_S = 2.0

    def __init__(self, max_hz: float, min_hz: float = 2.0):
        self.max_hz, self.min_hz = max_hz, min(min_hz, max_hz)
        self.hz = max_hz
        self._changed_s = -float("inf")
        self._next_s = -float("inf")

    def update(self, stall_s: float | None, now_s: float, lag_s: float | None = None) -> float:
        """Feed the holder's recent main-thread stall (None: no page reports) and the server's
        recent event-loop lag (None: not measured)."""
        lag = 0.0 if lag_s is None else lag_s
        if stall_s is None and lag <= self.LAG_HIGH_S:
            self.hz = self.max_hz
            return self.hz
        stall = 0.0 if stall_s is None else stall_s
        high = stall > self.STALL_HIGH_S or lag > self.LAG_HIGH_S
        low = stall < self.STALL_LOW_S and lag < self.LAG_LOW_S
        if high and now_s - self._changed_s > self.DOWN_AFTER_S and self.hz > self.min_hz:
            self.hz, self._changed_s = max(self.min_hz, self.hz / 2), now_s
        elif low and now_s - self._changed_s > self.UP_AFTER_S and self.hz < self.max_hz:
            self.hz, self._changed_s = min(self.max_hz, self.hz * 2), now_s
        return self.hz

    def due(self, now_s: float) -> bool:
        """A frame is due at ``now_s`` (the display thread calls at the top rate, each call up
        to half its period off its slot). The deadlines stay on one grid (a late call moves
        none of the later ones; missed slots are skipped), so the rate is exactly ``hz``."""
        if not math.isfinite(self._next_s):
            self._next_s = now_s
        elif now_s < self._next_s - 0.5 / self.max_hz:
            return False
        self._next_s = next_slot(self._next_s, 1.0 / self.hz, now_s)
        return True


def _drain(tel) -> None:
    """Record the queued ticks; an exception is the tick listener's (motion stops, shown)."""
    tel.drain()


class Display:
    def __init__(self, console):
        self.c = console
        self._alarm_key = None
        self.tracker = TrackerPanel(console)  # the mode tracker's text and "Calibrate" button
        self._payload_warn = False
        self._results_seen = 0
        self.time_plots = plots.TimePlots()  # a flat plot is not re-sent
        self.window = FrameWindow(console.server)  # a frame that queues nothing wakes no sender

    def push_frame(self, n: int) -> bool:
        """One frame; False if the machine has no status yet."""
        c = self.c
        tel = c.telemetry
        if reads_telemetry(n) or tel.queued() >= tm.DRAIN_AT:  # (a slow display: no long queue)
            c.guard_listener(_drain)(tel)  # the ticks since the last drain (queued by the loop thread)
        snap = c.loop.latest
        if snap is None or snap.status is None:
            return False
        if c.training is not None and c.training.replay_frame(n):  # the trace drives the view
            with self.window.atomic():
                self._push_alarm(snap)
            return True
        st, ui = snap.status, c.ui
        tip = actual_tip(snap)
        now = snap.t_s
        # no websocket connected: no scene and no plots to build. One that connects gets the
        # scene's last state, then the parts that moved since, in its first frame. (Connections,
        # not viser's clients: those are listed after their first camera message only, and every
        # connection gets the broadcast scene before)
        watched = bool(c.server._websock_server._live_connections)
        with self.window.atomic():
            if watched:
                self._push_scene(snap, tip)
            if watched and n % PLOTS_EVERY == 0:
                t, v = tel.accel.window(now)
                self.time_plots.send(ui.plot_accel, t, v)
                t, v = tel.ticks.window(now)
                self.time_plots.send(ui.plot_tracking, t, np.nan_to_num(v[:, 0:2]))
                self.time_plots.send(ui.plot_flows, t, v[:, 2:6])
            if watched and n % SPECTRUM_EVERY == 0:
                self._push_spectrum(st)
            self._push_alarm(snap)
            if n % TEXT_EVERY == 0:
                pn.show_text(ui.status, pn.status_markdown(snap, c.enable_state.reason, c.kin))
                pn.show_text(ui.scenario_text, c.scenarios.text())
                pn.show_text(ui.distances, distances.describe(tel.laser_of(snap), tip, c.building))
                self._freeze_last_test(now)
                pn.show_text(c.ui_input_quality, c.input_quality_text())
                c._refresh_roles()
                self.tracker.update()
                if c.training is not None:
                    c.training.update_text()
            if n % PLOTS_EVERY == 1:
                for cid in list(c.eye_clients):
                    client = c.server.get_clients().get(cid)
                    if client is not None:
                        c.follow_basket(client)
            if watched and n % PATHS_EVERY == 0:
                c.scene.update_paths(tel.path_d.ordered()[1], tel.path_a.ordered()[1])
        return True

    def _push_scene(self, snap, tip) -> None:
        """The 3D twin: the sensed joints, the drawn deflection (bending only), payload, laser."""
        c, st, tr = self.c, snap.status, snap.truth
        rigid = None if tr is None else getattr(tr, "tip_rigid", None)
        if rigid is not None and tip is not None:  # the twin: plain floats, as tip's own values
            t0, t1, t2 = tip.tolist()
            d = (t0 - rigid[0], t1 - rigid[1], t2 - rigid[2])
        else:  # real machine: the controller's sag estimate
            r = c.kin.fk(st.joints)
            d = (0.0, 0.0, 0.0) if tip is None else tuple((tip - np.array([r.x, r.y, r.z])).tolist())
        j = st.joints
        defl = bending_only(d, j.theta1, j.theta2)  # no axial part
        c.scene.update(j, defl, st.payload_kg, c.telemetry.laser_of(snap))

    def _push_alarm(self, snap) -> None:
        """The red banner (only sent when it changes) and a notification when an alarm starts."""
        c, st = self.c, snap.status
        faults = tuple(st.faults) + tuple(snap.faults) + tuple(c.input_faults) + c.page_input_faults()
        self._payload_warn = pn.payload_warning(self._payload_warn, st.payload_kg, c.m.rated_payload_kg)
        shown_kg = round(st.payload_kg / 5.0) * 5 if self._payload_warn else 0  # no redraw per kg of noise
        key = (st.alarms, faults, st.estop_latched, self._payload_warn, shown_kg)
        if key == self._alarm_key:
            return
        new = [a for a in st.alarms if self._alarm_key is None or a.split(":")[0] not in " ".join(self._alarm_key[0])]
        self._alarm_key = key
        html = pn.alarm_html(
            st.alarms, faults, st.estop_latched, shown_kg, c.m.rated_payload_kg, warn=self._payload_warn
        )
        # the bar is always shown (its own place in the safety panel): nothing else moves
        c.ui.alarm.content = page_layout.alarm_bar(html)
        for a in new:
            for client in list(c.server.get_clients().values()):
                client.add_notification("ALARM", a + ": motion stopped", color="red", auto_close_seconds=8.0)

    def _freeze_last_test(self, now_s: float) -> None:
        """A vibration test just finished: its run goes to the frozen "last test" plots."""
        c = self.c
        results = c.scenarios.vib_results
        if len(results) == self._results_seen:
            return
        self._results_seen = len(results)
        shaper, r = results[-1]
        frozen = last_test(c.telemetry, c.scenarios.last_move_t0, c.scenarios.last_stop_after_s)
        if frozen is None:
            return
        (t, v), (omega, amp) = frozen
        c.ui.last_accel.data = plots.as_data(t, v)
        if len(omega) >= 2:
            c.ui.last_spectrum.data = plots.as_data(omega, amp)
        c.ui.last_text.content = (
            f"**vibration test, {ch.label(ch.SHAPER_LABELS, shaper)}**: residual peak "
            f"{r['peak_mps2']:.3f} m/s^2, RMS {r['rms_mps2']:.3f} m/s^2 (after the stop)"
        )

    def _push_spectrum(self, st) -> None:
        tel = self.c.telemetry
        _, v = tel.accel.ordered()
        v = v[~np.isnan(v).any(axis=1)] if len(v) else v
        omega, amp = plots.spectrum(v[:, 1:3] if len(v) else np.zeros((0, 2)), tel.acc_rate)
        keep = omega <= 40.0
        omega, amp = omega[keep], amp[keep]
        if len(omega) < 2:
            return
        top = float(amp.max()) if amp.size else 1.0
        top = top if top > 0 else 1.0
        on = st.shaper != "none"
        cols = np.column_stack(
            [
                amp,
                plots.marker(omega, st.omega_n.get("slew") if on else None, top),
                plots.marker(omega, st.omega_n.get("lift") if on else None, top),
            ]
        )
        self.c.ui.plot_spectrum.data = plots.as_data(omega, cols)


def last_test(tel, move_t0: float | None, stop_after_s: float):
    """((t, accel), (omega, amplitude)) of the test that started its move at ``move_t0``:
    the accelerometer from the move's start (t from it, s) and the spectrum after the stop."""
    if move_t0 is None or not np.isfinite(move_t0):
        return None
    t, v = tel.accel.ordered()
    keep = t >= move_t0
    t, v = t[keep] - move_t0, v[keep]
    if len(t) < 8:
        return None
    t, v = t[t <= plots.LAST_WINDOW_S], v[t <= plots.LAST_WINDOW_S]
    step = max(1, int(np.ceil(len(t) / plots.DISPLAY_POINTS)))
    after = v[t >= stop_after_s]
    omega, amp = plots.spectrum(after[:, 1:3] if len(after) else np.zeros((0, 2)), tel.acc_rate)
    keep = omega <= 40.0
    return (t[::step], v[::step]), (omega[keep], amp[keep])
