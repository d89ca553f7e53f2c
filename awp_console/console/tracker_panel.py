"""The mode tracker on the AWP page: identified omega and zeta beside the shaper table's, the
"recalibrate" notice, and the "Calibrate" button; the basket load from the lift pressures
beside the load cell's reading (:mod:`awp_console.control.payload_estimate`).

The tracker itself (:class:`awp_console.control.mode_tracker.ModeTracker`) is fed by the loop
thread (:class:`~awp_console.console.telemetry.Telemetry`); this panel runs its fits in the
display thread and shows the result. "Calibrate" (the control holder only) runs the calibrate
routine at the current pose as a scripted scenario: the operator holds ENABLE, the shaper is off
meanwhile (a shaped stop leaves too little to identify) and is put back afterwards. The same
routine goes through the machine loop, so it runs on the twin and over CAN alike.
"""

from __future__ import annotations

from awp_console.console import panels as pn
from awp_console.control.mode_tracker import CalibrationScript
from awp_console.control.payload_estimate import describe as describe_load

CALIBRATE = "calibrate"  # the scenario kind (console/scenario_run.py)


class TrackerPanel:
    def __init__(self, console):
        self.c = console
        gui = console.server.gui
        with gui.add_folder("Mode tracker and load"):
            self.text = gui.add_markdown("no stop identified yet")
            self.load = gui.add_markdown("basket load: waiting for the machine")
            self.button = gui.add_button("Calibrate (hold ENABLE)", color="orange", icon="wave-sine")
        self._notice = ""
        self._restore_shaper: str | None = None
        self.button.on_click(self._on_click)

    async def _on_click(self, event) -> None:
        c = self.c
        arb = c.arbiter
        if event.client_id is not None and (arb.access.read_only or event.client_id != arb.holder):
            if event.client is not None:
                event.client.add_notification(
                    "read-only", "take control to calibrate", color="yellow", auto_close_seconds=3.0
                )
            return
        self.start()

    def start(self) -> None:
        """Start the calibrate routine (shaper off until it ends)."""
        c = self.c
        if self._restore_shaper is None:
            self._restore_shaper = c.loop.controller.shaper_kind
        c.ui.shaper.value = "none"  # through the shaper setting's own callback (server side)
        c.start_scenario(CALIBRATE)

    def update(self) -> None:
        """Display thread: fit completed ring-downs, refresh the text, raise the notice."""
        c = self.c
        tracker = c.telemetry.tracker
        tracker.process()
        calibrating = isinstance(c.scenarios.active, CalibrationScript)
        if not calibrating and self._restore_shaper is not None:
            c.ui.shaper.value, self._restore_shaper = self._restore_shaper, None
        notice = tracker.notice()
        head = "**calibrating**: hold ENABLE  \n" if calibrating else ""
        text = head + tracker.describe() + (f"  \n**{notice}**" if notice else "")
        pn.show_text(self.text, text)
        est = c.telemetry.payload
        if est is not None:
            load = describe_load(est.value, c.telemetry.load_cell_kg, est.why)
            pn.show_text(self.load, load)
        if notice and notice != self._notice:
            for client in list(c.server.get_clients().values()):
                client.add_notification("mode drift", notice, color="yellow", auto_close_seconds=10.0)
        self._notice = notice
