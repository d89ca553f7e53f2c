"""The trainee page's layout on viser 1.1.1: tab title, lighting, the floating safety panel, the
plot panel beside the 3D view and the per-browser camera views.

- The control panel is docked right of the 3D view (it never covers the view).
- The safety panel (E-STOP, reset, the alarm bar) floats at the top right of the 3D view: it is
  not part of the scrolling control panel, so opening folders or scrolling never moves it, and
  an alarm row appearing below E-STOP moves no other control (the alarm bar is always there,
  empty when all is well).
- Each browser gets its own plot panel (live plots and the frozen "last test"), docked left of
  the 3D view on a wide screen and minimised on a narrow one (where it would leave no room for
  the view); :class:`Fan` sends one plot's data to every browser's copy.
- The tab title is the product's name (viser's page says "Viser"): a one-line script, kept in
  viser's message buffer so every browser that connects later runs it too.
- No environment map: the default one is decoded in the browser after load (seconds of a
  washed-out, ghost-white scene with a software renderer); ambient and hemisphere lights light
  the scene from the first frame instead.
"""

from __future__ import annotations

import json
import threading

from awp_console.console import cameras, plots
from awp_console.console import viser_setters as send

PRODUCT_NAME = "AWP console: 24 m boom lift trainer"
#: a screen at least this wide docks the plot panel beside the 3D view (CSS px)
WIDE_SCREEN_PX = 1100
PLOT_PANEL_PX = 420
SAFETY_PANEL_PX = 250
#: the attribute that marks the safety panel's alarm bar; the boot style raises the floating panel
#: that holds it above everything else on the page (viser's notifications sit at z-index 400 and,
#: on a narrow screen, would cover E-STOP: "Software WebGL rendering detected" does on every
#: GPU-less PC)
SAFETY_MARK = "data-awp-safety"
SAFETY_Z_INDEX = 1000
ALARM_IDLE = '<div style="color:#2b8a3e;font-weight:600;padding:4px 8px;margin:2px 8px">no alarm</div>'


def alarm_bar(html: str) -> str:
    """The alarm bar's content: ``html``, or "no alarm", inside the safety mark."""
    return f"<div {SAFETY_MARK}>{html or ALARM_IDLE}</div>"


ALARM_IDLE_HTML = alarm_bar("")


def safety_style() -> str:
    """CSS: the floating panel holding the alarm bar stays on top of every notification."""
    return f".mantine-Paper-root:has([{SAFETY_MARK}]) {{ z-index: {SAFETY_Z_INDEX} !important; }}"


#: the icons of the tabs each browser's page adds as it connects (:func:`build_client_page`)
CLIENT_PAGE_ICONS = ("chart-line", "snowflake")


def warm_page_icons() -> None:
    """Read the per-browser tabs' icons into viser's icon cache now, at start. Read on the first
    connection instead, ten browsers connecting at once ran ten reads of viser's 1.9 MB icon zip
    in ten threads (its cache is not locked), and the machine loops waited 100-170 ms for the
    interpreter meanwhile. Viser's icon reader is private: if it moves, the page only loses this
    warm-up."""
    try:
        from viser._icons import svg_from_icon
    except ImportError:
        return
    for name in CLIENT_PAGE_ICONS:
        svg_from_icon(name)


def install_page(server) -> None:
    """Title and lighting for every browser of ``server`` (once, at start)."""
    from viser import _messages

    warm_page_icons()

    script = f"document.title = {json.dumps(PRODUCT_NAME)};"
    server._websock_server.queue_message(_messages.RunJavascriptMessage(source=script))
    server.gui.main_panel.dock_right()  # the controls beside the view, never over it
    scene = server.scene
    scene.configure_environment_map(hdri=None)
    scene.add_light_ambient("/light/ambient", intensity=0.9)
    scene.add_light_hemisphere("/light/sky", intensity=0.8)


def add_safety_panel(gui):
    """The floating safety panel and its tab (use the tab as a context to fill it)."""
    panel = gui.add_panel(order=-1000.0)
    tab = panel.add_tab("Safety", icon="alert-octagon")
    # top right of the 3D view: viser's notifications stack at its top left
    panel.float(x=-10, y=10, width=SAFETY_PANEL_PX)
    return panel, tab


class Fan:
    """One GUI element shown in each browser's own panel: setting ``attr`` (``data`` of a plot,
    ``content`` of a markdown) sends it to every copy with ``assign(handle, value)``; a browser
    connecting later gets the last value. Copies are made by ``make(gui)``."""

    def __init__(self, make, attr: str, initial, assign):
        self._make, self._attr, self._assign = make, attr, assign
        self._value = initial
        self._copies: dict[int, object] = {}
        self._lock = threading.Lock()

    def attach(self, client_id: int, gui) -> object:
        handle = self._make(gui)
        with self._lock:
            setattr(handle, self._attr, self._value)
            self._copies[client_id] = handle
        return handle

    def detach(self, client_id: int) -> None:
        with self._lock:
            self._copies.pop(client_id, None)

    def _get(self):
        return self._value

    def _set(self, value) -> None:
        with self._lock:
            self._value = value
            copies = list(self._copies.values())
        for h in copies:
            self._assign(h, value)


class PlotFan(Fan):
    def __init__(self, spec: plots.PlotSpec):
        self.spec = spec
        super().__init__(lambda gui: plots.add_uplot(gui, spec), "data", plots.empty_data(spec), send.set_plot_data)

    data = property(Fan._get, Fan._set)


class TextFan(Fan):
    def __init__(self, initial: str):
        super().__init__(lambda gui: gui.add_markdown(initial), "content", initial, send.set_markdown)

    content = property(Fan._get, Fan._set)


def build_client_page(client, ui, wide: bool) -> dict:
    """A browser's plot panel and camera buttons; returns the camera buttons by view name."""
    gui = client.gui
    panel = gui.add_panel()
    with panel.add_tab("Live plots", icon=CLIENT_PAGE_ICONS[0]):
        for fan in ui.live_plots:
            fan.attach(client.client_id, gui)
    with panel.add_tab("Last test (frozen)", icon=CLIENT_PAGE_ICONS[1]):
        ui.last_text.attach(client.client_id, gui)
        for fan in ui.last_plots:
            fan.attach(client.client_id, gui)
    if wide:
        panel.dock_left()
        panel.set_width(PLOT_PANEL_PX)
    else:  # no room beside the view: a bar at its bottom right, opened on demand
        panel.float(x=-10, y=-10, width=360, height=320)
        panel.minimize()
    buttons = {}
    with gui.add_folder("View (your camera)", order=-99):
        for name in cameras.VIEWS:
            buttons[name] = gui.add_button(cameras.VIEW_LABELS[name], color="gray")
    return buttons


def detach_client(ui, client_id: int) -> None:
    for fan in ui.live_plots + ui.last_plots + (ui.last_text,):
        fan.detach(client_id)
