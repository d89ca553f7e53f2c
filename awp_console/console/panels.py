"""GUI panels and the on-screen joystick, built once; the app wires their callbacks.

Shared (``server.gui``, one message for all browsers): the alarm banner, drive buttons, the
ground-control jog panel (hold-to-run buttons, the robust input path on any browser), machine
settings, scenario, status and plots. Per browser (``client.gui`` / ``client.scene``): the access panel (role, take
or release control, PIN) and the two joystick knobs, which float in front of that browser's
camera (a HUD frame that follows ``client.camera``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from viser import GuiMarkdownHandle

from awp_console.console import choices as ch
from awp_console.console import plots
from awp_console.console import viser_setters as send
from awp_console.console.joystick import JOG_LABELS, MODES, SPEED_RANGES
from awp_console.control.controller import SHAPER_KINDS
from awp_console.training.scenarios import SCENARIOS

SHAPER_LABELS = ch.SHAPER_LABELS
HUD_DISTANCE_M = 3.0
KNOB_TRAVEL = 0.09  # knob travel at full deflection, fraction of the HUD half-height
KNOB_RADIUS = 0.06
KNOB_SPOTS = {"left": (-0.62, 0.55), "right": (0.02, 0.55)}  # (x of half-width, y of half-height)


#: payload slider range: up to 120 % of rated, so overload can be trained (issue 3/4)
OVERLOAD_TRAINING_FACTOR = 1.2


@dataclass
class SharedPanels:
    alarm: object
    jog: dict  # (axis, sign) -> button
    jog_level: object
    mode: object
    speed: object
    enable: object
    estop: object
    reset: object
    shaper: object
    sdc: object
    payload: object
    track: object
    exaggeration: object
    scenario: object
    start_scenario: object
    scenario_text: object
    holder_text: object
    status: object
    plot_accel: object
    plot_spectrum: object
    plot_tracking: object
    plot_flows: object
    distances: object = None
    safety: object = None  # the floating safety panel (E-STOP, reset, alarm bar)
    safety_tab: object = None
    last_accel: object = None  # the frozen "last test" plots
    last_spectrum: object = None
    last_text: object = None

    @property
    def live_plots(self) -> tuple:
        return (self.plot_accel, self.plot_spectrum, self.plot_tracking, self.plot_flows)

    @property
    def last_plots(self) -> tuple:
        return (self.last_accel, self.last_spectrum)


GUIDE = (
    "1. **take control** (Access), then hold a **ground control** button: it runs while held.  \n"
    "2. **E-STOP** (Safety panel, top right of the view) stops everything; the holder resets it.  \n"
    "3. *Cartesian* mode drives the tip; the *View* buttons move your camera (basket eye = the "
    "operator's view).  \n"
    "4. Scenarios: *Building edge* scores the laser dot on the edge; the *Vibration test* drives "
    "the boom itself **while you hold ENABLE** (release aborts it)."
)


def build_shared(gui, machine, controller, access_text: str) -> SharedPanels:
    from awp_console.console import page_layout

    gui.configure_theme(control_width="medium", dark_mode=False, show_share_button=False)
    safety, safety_tab = page_layout.add_safety_panel(gui)
    with safety_tab:
        estop = gui.add_button("E-STOP", color="red", icon="alert-octagon")
        reset = gui.add_button("reset e-stop / faults", color="gray")
        alarm = gui.add_html(page_layout.ALARM_IDLE_HTML)  # always there: showing it moves nothing
    holder_text = gui.add_markdown(f"**control**: nobody  \n{access_text}")
    with gui.add_folder("First run: how to drive", expand_by_default=True):
        gui.add_markdown(GUIDE)
    with gui.add_folder("Drive"):
        distances = gui.add_markdown(DISTANCES_IDLE)
        mode = gui.add_dropdown(
            "mode", options=ch.labels(ch.MODE_LABELS, MODES), initial_value=ch.label(ch.MODE_LABELS, "open_loop")
        )
        speed = gui.add_dropdown("speed range", options=tuple(SPEED_RANGES), initial_value="normal")
    with gui.add_folder("Ground control (hold to run)"):
        gui.add_markdown(
            "Hold a button to run that function; release stops it (hold-to-run is the "
            "deadman). Works in any browser, touch included."
        )
        jog_level = gui.add_slider("jog level", min=0.1, max=1.0, step=0.05, initial_value=0.6)
        jog = {}
        for axis, labels in enumerate(JOG_LABELS["open_loop"]):
            for sign in (1, -1):
                jog[(axis, sign)] = gui.add_button(labels[1 if sign > 0 else 0], color="blue" if sign > 0 else "cyan")
    with gui.add_folder("Analog sticks (drag a knob)"):
        enable = gui.add_button("ENABLE (hold)", color="green", icon="hand-stop")
        gui.add_markdown(
            "Drag a knob with the mouse: the drag is the deadman, letting go stops. "
            "Left: slew/lift (x/y), right: yaw/tele (phi/z). Keyboard: WASD / arrows (held key "
            "= deadman). Gamepad: sticks, hold the right trigger or a shoulder button."
        )
    with gui.add_folder("Machine"):
        shaper = gui.add_dropdown(
            "shaper",
            options=ch.labels(ch.SHAPER_LABELS, SHAPER_KINDS),
            initial_value=ch.label(ch.SHAPER_LABELS, controller.shaper_kind),
        )
        sdc = gui.add_checkbox("deflection compensation", initial_value=controller.sdc)
        payload = gui.add_slider(
            f"payload (kg, rated {machine.rated_payload_kg:.0f})",
            min=0.0,
            max=round(OVERLOAD_TRAINING_FACTOR * machine.rated_payload_kg, 1),
            step=1.0,
            initial_value=float(controller.payload_kg),
        )
        rt = machine.geometry.chassis.rear_track_m
        track = gui.add_slider("rear axle track (m)", min=rt.min, max=rt.max, step=0.01, initial_value=rt.max)
        exaggeration = gui.add_slider("bending exaggeration", min=1.0, max=20.0, step=1.0, initial_value=5.0)
    with gui.add_folder("Scenario"):
        scenario = gui.add_dropdown(
            "scenario",
            options=ch.labels(ch.SCENARIO_LABELS, SCENARIOS),
            initial_value=ch.label(ch.SCENARIO_LABELS, "free"),
        )
        start_scenario = gui.add_button("start / restart scenario")
        scenario_text = gui.add_markdown("free operation")
    with gui.add_folder("Status"):
        status = gui.add_markdown("waiting for the machine ...")
    # the plots live in each browser's plot panel beside the 3D view (page_layout.PlotFan)
    return SharedPanels(
        alarm,
        jog,
        jog_level,
        mode,
        speed,
        enable,
        estop,
        reset,
        shaper,
        sdc,
        payload,
        track,
        exaggeration,
        scenario,
        start_scenario,
        scenario_text,
        holder_text,
        status,
        page_layout.PlotFan(plots.ACCEL),
        page_layout.PlotFan(plots.SPECTRUM),
        page_layout.PlotFan(plots.TRACKING),
        page_layout.PlotFan(plots.FLOWS),
        distances=distances,
        safety=safety,
        safety_tab=safety_tab,
        last_accel=page_layout.PlotFan(plots.LAST_ACCEL),
        last_spectrum=page_layout.PlotFan(plots.LAST_SPECTRUM),
        last_text=page_layout.TextFan(LAST_TEST_IDLE),
    )


DISTANCES_IDLE = "**laser dot**: not on the wall  \nbasket to wall: -"
LAST_TEST_IDLE = "no test finished yet: run the *Vibration test* (hold ENABLE) and its plots freeze here"


@dataclass
class ClientPanels:
    role: object
    pin: object | None
    take: object
    release: object
    hud: object
    knobs: dict
    bases: dict
    rests: dict
    travel: float = 0.1


def build_client(client, needs_pin: bool, knobs: bool = True) -> ClientPanels:
    """The per-browser access panel and (``knobs``) the HUD joystick knobs."""
    gui = client.gui
    with gui.add_folder("Access", order=-100):
        role = gui.add_markdown("you are watching (read-only)")
        pin = gui.add_text("operator PIN", initial_value="") if needs_pin else None
        take = gui.add_button("take control", color="blue")
        release = gui.add_button("release control", color="gray")
    if not knobs:
        return ClientPanels(role, pin, take, release, None, {}, {}, {})
    hud = client.scene.add_frame("/hud", show_axes=False)
    knob_h, bases, rests = {}, {}, {}
    for name in KNOB_SPOTS:
        # the disc's axis along the camera's view direction (HUD z)
        bases[name] = client.scene.add_cylinder(
            f"/hud/{name}_base", radius=1.0, height=0.01, color=(90, 90, 90), opacity=0.5
        )
        knob_h[name] = client.scene.add_icosphere(f"/hud/{name}_knob", radius=1.0, color=(30, 110, 220))
        rests[name] = (0.0, 0.0, HUD_DISTANCE_M)
    cp = ClientPanels(role, pin, take, release, hud, knob_h, bases, rests)
    place_hud(client, cp)
    return cp


def place_hud(client, cp: ClientPanels) -> None:
    """Put the HUD frame on the camera and the knobs in the lower part of the view."""
    cam = client.camera
    cp.hud.wxyz = tuple(cam.wxyz)
    cp.hud.position = tuple(cam.position)
    fov = cam.fov if cam.fov > 0 else math.radians(50.0)
    aspect = cam.image_width / cam.image_height if cam.image_height > 0 else 1.5
    half_h = HUD_DISTANCE_M * math.tan(fov / 2)
    half_w = half_h * aspect
    cp.travel = KNOB_TRAVEL * half_h
    for name, (fx, fy) in KNOB_SPOTS.items():
        rest = (fx * half_w, fy * half_h, HUD_DISTANCE_M)
        cp.rests[name] = rest
        cp.knobs[name].position = rest
        cp.knobs[name].scale = KNOB_RADIUS * half_h
        cp.bases[name].position = (rest[0], rest[1], rest[2] + 0.05)
        cp.bases[name].scale = (cp.travel + KNOB_RADIUS * half_h, cp.travel + KNOB_RADIUS * half_h, 1.0)


def show_text(handle, text: str) -> None:
    """``handle.content = text`` unless it shows that text already (viser parses the markdown
    on every assignment, then sends nothing for an unchanged one); a markdown element's through
    :func:`viser_setters.set_markdown`."""
    if handle.content != text:
        if isinstance(handle, GuiMarkdownHandle):
            send.set_markdown(handle, text)
        else:
            handle.content = text


def knob_position(
    rest: tuple[float, float, float], value: tuple[float, float], travel: float
) -> tuple[float, float, float]:
    """Knob position in the HUD (OpenCV camera frame: x right, y down) for a deflection."""
    return (rest[0] + value[0] * travel, rest[1] - value[1] * travel, rest[2])


def relabel_jog(jog: dict, mode: str) -> None:
    """Jog buttons say what they do in the current mode."""
    for (axis, sign), btn in jog.items():
        label = JOG_LABELS[mode][axis][1 if sign > 0 else 0]
        if btn.label != label:
            btn.label = label


#: the payload banner shows above this share of rated and goes below the lower one (hysteresis:
#: the filtered load cell wanders a few kg around rated at the default payload)
PAYLOAD_WARN_ON = 1.02
PAYLOAD_WARN_OFF = 1.0


def payload_warning(shown: bool, payload_kg: float, rated_kg: float) -> bool:
    """Whether the over-rated payload banner shows, given whether it shows now."""
    if not math.isfinite(payload_kg):
        return shown
    return payload_kg > rated_kg * (PAYLOAD_WARN_OFF if shown else PAYLOAD_WARN_ON)


def alarm_html(
    alarms: tuple[str, ...],
    faults: tuple[str, ...],
    estop: bool,
    payload_kg: float,
    rated_kg: float,
    warn: bool | None = None,
) -> str:
    """The red banner rows; empty when all is well. ``warn``: show the payload row (None: above
    rated)."""
    rows = []
    if estop:
        rows.append("E-STOP LATCHED: the holder resets it")
    rows += [f"ALARM: {a}" for a in alarms]
    rows += [f"FAULT: {f}" for f in faults]
    if warn is None:
        warn = payload_kg > rated_kg + 1e-9
    warn = warn and not any("overload" in a for a in alarms)
    if not rows and not warn:
        return ""
    out = "".join(
        f'<div style="background:#c92a2a;color:white;font-weight:700;padding:6px 8px;'
        f'margin:2px 8px;border-radius:4px">{_esc(r)}</div>'
        for r in rows
    )
    if warn:
        out += (
            f'<div style="background:#f08c00;color:black;font-weight:700;padding:6px 8px;margin:2px 8px;'
            f'border-radius:4px">payload {payload_kg:.0f} kg = {100 * payload_kg / rated_kg:.0f} % of rated '
            f"{rated_kg:.0f} kg</div>"
        )
    return out


def _num(v: float, fmt: str, unit: str = "") -> str:
    """A number for the page: "-" when there is none (never "nan")."""
    try:
        ok = math.isfinite(v)
    except TypeError:
        ok = False
    return f"{v:{fmt}}{unit}" if ok else "-"


def _esc(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def status_markdown(snap, arbiter_reason: str, kin) -> str:
    """The status panel text from a runtime snapshot."""
    st = snap.status
    if st is None:
        return "no controller status: " + ("; ".join(snap.faults) or "waiting")
    j, a = st.joints, st.actuators
    lines = [
        f"**{'MOVING ENABLED' if st.enabled else 'stopped'}**: {arbiter_reason}",
        f"theta1 {math.degrees(j.theta1):7.1f} deg, elevation {math.degrees(j.theta2) + 90:6.1f} deg, "
        f"l3 {j.l3:6.2f} m, theta5 {math.degrees(j.theta5):6.1f} deg",
        f"l_AB {a.l_ab:.3f} m, tip x {st.tip.x:.2f} y {st.tip.y:.2f} z {st.tip.z:.2f} m",
        "omega_n "
        + ", ".join(f"{k} {_num(v, '.2f', ' rad/s')}" for k, v in st.omega_n.items())
        + "; zeta "
        + ", ".join(f"{k} {_num(v, '.3f')}" for k, v in st.zeta.items()),
        f"shaper {ch.label(ch.SHAPER_LABELS, st.shaper)}, SDC {'on' if st.sdc else 'off'}, payload {st.payload_kg:.0f} kg"
        + (", X_d clamped at the envelope" if st.clamped else ""),
    ]
    if st.estop_latched:
        lines.append("**E-STOP LATCHED**")
    for x in st.alarms:
        lines.append(f"alarm: {x}")
    for x in st.faults + snap.faults:
        lines.append(f"fault: {x}")
    return "  \n".join(lines)
