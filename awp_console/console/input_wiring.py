"""viser GUI callbacks of the AWP page: drive buttons, settings, scenario start, the knobs'
drag fallback and the per-browser panels. Each handler takes the console lock, updates the pure
input logic (arbiter, jog, sticks) and has the console recompute its command at once.

When a browser's page input channel is live (:mod:`input_channel`), that channel carries its
holds and drags; viser's hold and drag events of that browser are then ignored (releases still
count), so one slow stream can never mark a press lost that the other keeps alive.
"""

from __future__ import annotations

import contextlib
import time

from awp_console.console import cameras
from awp_console.console import choices as ch
from awp_console.console import panels as pn


def wire_shared(c) -> None:
    ui, ctl = c.ui, c.loop.controller
    for (axis, sign), btn in ui.jog.items():
        _wire_jog(c, btn, axis, sign)

    @ui.enable.on_hold(callback_hz=20.0)
    async def _(event) -> None:
        now = time.monotonic()
        with c.lock:
            if not c.page.live(event.client_id, now):
                c.arbiter.enable_hold(event.client_id, now)

    @ui.enable.on_click
    async def _(event) -> None:
        with c.lock:
            c.arbiter.enable_release(event.client_id, time.monotonic())

    @ui.estop.on_click
    async def _(event) -> None:
        with c.lock:
            c.arbiter.estop(event.client_id)
            c.scenarios.estop()  # the loop's next pull carries the latch

    @ui.reset.on_click
    async def _(event) -> None:
        # between ticks, and no command computed before the reset may follow it
        with c.between_ticks():
            ok, msg = c.arbiter.reset(event.client_id)
            if ok:
                ctl.reset_estop()
                c.clear_input_faults()
        if not ok and event.client is not None:
            event.client.add_notification("reset refused", msg, color="red", auto_close_seconds=4.0)

    def setting(handle, apply, machine: bool):
        """``apply`` the handle's new value: a ``machine`` setting (the controller's, the plant's)
        between ticks; the console's own take its input state themselves (never inside the
        loop's lock: the order is input state, then loop)."""
        state = {"value": handle.value, "reverting": False}

        @handle.on_update
        async def _(event) -> None:
            if state["reverting"]:
                state["reverting"] = False
                return
            server_side = event.client_id is None  # set by the console itself (scenario, tests)
            if not server_side and (c.arbiter.access.read_only or event.client_id != c.arbiter.holder):
                state["reverting"] = True
                handle.value = state["value"]
                if event.client is not None:
                    event.client.add_notification(
                        "read-only", "take control to change settings", color="yellow", auto_close_seconds=3.0
                    )
                return
            state["value"] = handle.value
            with c.loop.locked() if machine else contextlib.nullcontext():
                apply(handle.value)

    setting(ui.shaper, lambda v: ctl.set_shaper(ch.internal(ch.SHAPER_LABELS, v, "shaper")), machine=True)
    setting(ui.sdc, ctl.set_sdc, machine=True)
    setting(ui.payload, c.set_payload, machine=True)
    setting(ui.mode, c.set_mode, machine=False)
    setting(ui.jog_level, c.set_jog_level, machine=False)
    setting(ui.speed, c.set_speed, machine=False)

    @ui.track.on_update
    async def _(event) -> None:
        c.scene.set_track(ui.track.value)

    @ui.exaggeration.on_update
    async def _(event) -> None:
        c.scene.exaggeration = ui.exaggeration.value

    @ui.start_scenario.on_click
    async def _(event) -> None:
        if event.client_id == c.arbiter.holder:
            c.start_scenario(ui.scenario.value)  # its label: start_scenario maps it


def _wire_jog(c, btn, axis: int, sign: int) -> None:
    """A hold-to-run button: its hold stream runs the function and is the heartbeat (the page
    channel's snapshots replace that stream where the script runs)."""

    @btn.on_hold(callback_hz=20.0)
    async def _(event) -> None:
        now = time.monotonic()
        cid = event.client_id
        with c.lock:
            if cid != c.arbiter.holder or c.arbiter.access.read_only or c.page.live(cid, now):
                return
            res = c.jog.hold(cid, axis, sign, now)
            if res == "lost":
                return  # a stream that resumes after a stall never restarts the boom
            others = all(s.value == (0.0, 0.0) for s in c.sticks.values()) and c.jog.running(now) == [(axis, sign)]
            c.arbiter.jog_hold(cid, now, fresh=res == "fresh", others_neutral=others)
            c.note_input(cid, now, fresh=res == "fresh")

    @btn.on_click
    async def _(event) -> None:
        cid = event.client_id
        with c.lock:
            mine = cid == c.arbiter.holder
            if mine:
                c.page.released.append((time.monotonic(), cid, f"GUI click: {(axis, sign)} released"))
                c.jog.release(cid, axis, sign)
                c.arbiter.jog_release(cid, time.monotonic(), any_left=c.jog.pressed())
        if not mine and event.client is not None:
            event.client.add_notification("read-only", "take control to drive", color="yellow", auto_close_seconds=3.0)


def wire_client(c, client, cp: pn.ClientPanels) -> None:
    c._wire_access(client, cp)

    @client.camera.on_update
    async def _(camera) -> None:
        pn.place_hud(client, cp)

    for name, knob in cp.knobs.items():
        _wire_knob(c, client, cp, name, knob)


def _wire_knob(c, client, cp: pn.ClientPanels, name: str, knob) -> None:
    """viser's drag on a knob (browsers without the page script): a plain drag is the deadman."""
    cid = client.client_id
    stick = c.sticks[name]

    async def on_drag(event) -> None:
        now = time.monotonic()
        with c.lock:
            if cid != c.arbiter.holder or c.page.live(cid, now):
                return
            stick.drag(event.phase, cid, event.end_screen_pos, now, trigger=event.phase != "end")
            c.arbiter.stick_event(
                cid,
                now,
                any(s.trigger for s in c.sticks.values()),
                all(s.value == (0.0, 0.0) for s in c.sticks.values()),
            )
            c.note_input(cid, now)

    knob.on_drag("left")(on_drag)
    knob.on_drag("left", modifier="shift")(on_drag)


def wire_views(c, client, buttons: dict) -> None:
    """The camera buttons of one browser: a preset moves that browser's camera only; the
    basket eye then rides with the basket (the display moves it)."""
    cid = client.client_id
    for name, btn in buttons.items():

        def on_click(event, name=name) -> None:
            if name == "basket":
                c.eye_clients.add(cid)
                c.follow_basket(client)
                return
            c.eye_clients.discard(cid)
            cameras.apply(client, cameras.preset(name))

        btn.on_click(on_click)
