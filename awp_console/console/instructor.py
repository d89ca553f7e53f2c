"""The instructor's page: its own viser server (the port after the trainees'), its own PIN.

Access: with an instructor PIN (``AWP_INSTRUCTOR_PIN`` or ``--instructor-pin-file``) each browser
unlocks the page with it (the operator's :class:`~awp_console.console.access.PinGate`: back-off
and lockout per address); without one the page is open on a loopback host and read-only
elsewhere. Every action checks the browser's unlock on the server (a disabled button is a hint,
not the guard). The page's websocket passes the same Origin gate and message checks as the
trainee's (:mod:`.web`).

Per station: the trainee's inputs and machine state live (4 Hz), take over / hand back, E-STOP,
pause / resume and reset of the twin, the exercise (from ``assets/exercises/*.yaml``; disabled
when there are none) and fault injection (disabled, with the reason, when the twin has no
injector). Actions are :mod:`.instructor_actions`, run through each station's handle
(:mod:`.station_handle`: a console in this process or in a station process of the classroom).
"""

from __future__ import annotations

import logging
import os
import threading
import time
from dataclasses import dataclass, field

from awp_console.console import instructor_actions as act
from awp_console.console.access import LOOPBACK_NAMES, PinGate, check_pin_text
from awp_console.errors import InputError

log = logging.getLogger(__name__)

PIN_ENV = "AWP_INSTRUCTOR_PIN"
UPDATE_HZ = 4.0
NO_EXERCISE = "(none)"


def load_instructor_pin(pin_file: str | None, environ=os.environ) -> str | None:
    """The instructor PIN from ``--instructor-pin-file``, else ``AWP_INSTRUCTOR_PIN``, else None."""
    if pin_file and environ.get(PIN_ENV):
        raise InputError(f"the instructor PIN is given twice (--instructor-pin-file and {PIN_ENV}): give it once")
    if pin_file:
        try:
            with open(pin_file, "rb") as f:
                raw = f.read(200)
        except OSError as e:
            raise InputError(f"--instructor-pin-file {pin_file}: {e.strerror}") from None
        try:
            text = raw.decode("ascii")
        except UnicodeDecodeError:
            raise InputError(f"--instructor-pin-file {pin_file}: the PIN must be printable ASCII") from None
        return check_pin_text(text, f"--instructor-pin-file {pin_file}")
    if environ.get(PIN_ENV):
        return check_pin_text(environ[PIN_ENV], PIN_ENV)
    return None


@dataclass
class _Client:
    unlocked: bool
    live: dict = field(default_factory=dict)  # station index -> markdown handle
    shown: dict = field(default_factory=dict)  # station index -> text shown
    pin: object = None  # the PIN field and unlock button while locked
    unlock: object = None


class InstructorPage:
    def __init__(self, room, host: str, port: int, pin: str | None):
        import viser

        from awp_console.console import page_layout
        from awp_console.console.access import OriginPolicy
        from awp_console.console.web import Site

        self.room, self.host = room, host
        self.pin = pin
        self.gate = PinGate(pin) if pin else None
        self.remote = host not in LOOPBACK_NAMES
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.port = self.server.get_port()
        self.server.gui.configure_theme(control_width="large", show_share_button=False)
        page_layout.install_page(self.server)
        self.server.gui.add_markdown(f"**Instructor** - {page_layout.PRODUCT_NAME}  \n{self.access_note()}")
        policy = OriginPolicy.for_console(host, self.port, tuple(getattr(room.opts, "allow_origins", ())))
        self.web = Site(self.server, policy, self.state, self._on_refused, self._on_fault)
        self.clients: dict[int, _Client] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._update_loop, name="instructor-page", daemon=True)
        self.server.on_client_connect(self._on_connect)
        self.server.on_client_disconnect(self._on_disconnect)

    @property
    def url(self) -> str:
        return f"http://{'[' + self.host + ']' if ':' in self.host else self.host}:{self.port}"

    def access_note(self) -> str:
        if self.pin:
            return "the instructor PIN unlocks this page"
        if self.remote:
            return f"remote host without an instructor PIN ({PIN_ENV}): read-only"
        return "local: open without a PIN"

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self.web.close()
        self.server.stop()

    def state(self) -> dict:
        return {
            "instructor": True,
            "stations": [
                {
                    "index": h.station.index,
                    "name": h.station.name,
                    "url": h.url,
                    "holder": h.holder_name(),
                    "lost": h.lost,
                }
                for h in self.room.handles
            ],
        }

    def _on_refused(self, client_id, element: str, reason: str) -> None:
        log.warning("instructor page, browser %s: input to %r refused: %s", client_id, element, reason)

    def _on_fault(self, client_id, where: str, tb: str) -> None:
        log.error("instructor page, browser %s: exception in %s\n%s", client_id, where, tb)

    # -- clients --------------------------------------------------------------------------
    async def _on_connect(self, client) -> None:
        open_page = not self.pin and not self.remote
        st = _Client(unlocked=open_page)
        # built first, then listed: a listed client always has its widgets (no await here, so
        # the disconnect handler cannot run in between)
        if self.pin:
            self._build_unlock(client, st)
        else:
            self._build_stations(client, st)
        with self._lock:
            self.clients[client.client_id] = st

    async def _on_disconnect(self, client) -> None:
        with self._lock:
            self.clients.pop(client.client_id, None)

    def _build_unlock(self, client, st: _Client) -> None:
        gui = client.gui
        with gui.add_folder("Unlock") as folder:
            pin = gui.add_text("instructor PIN", initial_value="")
            unlock = gui.add_button("unlock", color="blue")
        st.pin, st.unlock = pin, unlock
        from awp_console.console.served import PIN_MASK_CSS

        gui.add_html(PIN_MASK_CSS.format(uuid=pin._impl.uuid))

        @unlock.on_click
        async def _(event) -> None:
            ok, msg = self.gate.attempt(self.web.address(client.client_id), pin.value, time.monotonic())
            pin.value = ""
            if not ok:
                client.add_notification("instructor PIN refused", msg, color="red", auto_close_seconds=5.0)
                return
            st.unlocked = True
            folder.remove()
            self._build_stations(client, st)

    def _build_stations(self, client, st: _Client) -> None:
        gui = client.gui
        exercises = act.exercise_ids()
        faults = act.fault_names()
        if not st.unlocked:
            gui.add_markdown(f"read-only: {self.access_note()}")
        for h in self.room.handles:
            station = h.station
            with gui.add_folder(f"Station {station.index}: {station.name}"):
                gui.add_markdown(f"trainee page: [{h.url}]({h.url})")
                st.live[station.index] = gui.add_markdown("...")
                locked = not st.unlocked
                row = [
                    ("take over", "blue", "take_over"),
                    ("hand back", "gray", "hand_back"),
                    ("E-STOP station", "red", "estop"),
                    ("pause twin", "yellow", "pause"),
                    ("resume twin", "green", "resume"),
                    ("reset twin", "gray", "reset_twin"),
                ]
                for label, color, action in row:
                    b = gui.add_button(label, color=color, disabled=locked)
                    self._wire(client, st, b, lambda action=action, h=h: h.do(action))
                ex = gui.add_dropdown(
                    "exercise",
                    options=(NO_EXERCISE,) + exercises,
                    initial_value=NO_EXERCISE,
                    disabled=locked or not exercises,
                    hint=None if exercises else "no exercises installed (assets/exercises/*.yaml)",
                )
                go = gui.add_button("set exercise", disabled=locked or not exercises)
                self._wire(
                    client,
                    st,
                    go,
                    lambda h=h, ex=ex: h.do("set_exercise", None if ex.value == NO_EXERCISE else ex.value),
                )
                fd = gui.add_dropdown("fault", options=faults, initial_value=faults[0], disabled=locked)
                inj = gui.add_button("inject fault", color="orange", disabled=locked)
                clr = gui.add_button("clear injected faults", disabled=locked)
                self._wire(client, st, inj, lambda h=h, fd=fd: h.do("inject", fd.value))
                self._wire(client, st, clr, lambda h=h: h.do("clear_faults"))

    def _wire(self, client, st: _Client, button, run) -> None:
        @button.on_click
        def _(event) -> None:  # sync: viser runs it in its thread pool (a pause joins a thread)
            if not st.unlocked:
                client.add_notification("read-only", self.access_note(), color="yellow", auto_close_seconds=4.0)
                return
            try:
                msg = run()
            except InputError as e:
                client.add_notification("refused", str(e), color="red", auto_close_seconds=5.0)
                return
            client.add_notification(button.label, msg, color="green", auto_close_seconds=2.0)

    # -- live view ------------------------------------------------------------------------
    def _update_loop(self) -> None:
        period = 1.0 / UPDATE_HZ
        while not self._stop.wait(period):
            try:
                # a station in an unreachable process says so at once (station_handle.py)
                texts = {h.station.index: h.live_text() for h in self.room.handles}
                with self._lock:
                    clients = list(self.clients.values())
                for st in clients:
                    for idx, handle in list(st.live.items()):
                        if st.shown.get(idx) != texts[idx]:
                            st.shown[idx] = texts[idx]
                            handle.content = texts[idx]
            except Exception:  # noqa: BLE001 - the live view must not die
                log.exception("instructor live view")
