"""What the AWP console and the test-bed page share: URL, access panel wiring, roles text, and
the display thread. Subclasses set ``opts``, ``port``, ``arbiter``, ``clients``, ``lock``,
``jog``, ``display_hz``, ``_stop`` and define ``push_frame(n)``, ``_holder_md`` and
``_status_md`` (markdown handles) and ``_drop_inputs()`` (centre everything the holder moves)."""

from __future__ import annotations

import time


class ServedConsole:
    @property
    def url(self) -> str:
        host = self.opts.host
        return f"http://{'[' + host + ']' if ':' in host else host}:{self.port}"

    def arbitration_note(self) -> str:
        return self.arbiter.access.describe()

    def _drop_inputs(self) -> None:
        self.jog.clear()

    def _refresh_roles(self) -> None:
        name = self.arbiter.holder_name()
        self._holder_md.content = (f"**control**: {name or 'nobody'} ({len(self.arbiter.clients)} connected)"
                                   f"  \n{self.arbiter.access.describe()}")
        for cid, cp in list(self.clients.items()):
            cp.role.content = ("**you hold control**" if cid == self.arbiter.holder else
                               f"watching (read-only); control: {name or 'nobody'}")

    def _wire_access(self, client, cp) -> None:
        """Take / release control buttons of one browser."""
        cid = client.client_id

        @cp.take.on_click
        async def _(event) -> None:
            with self.lock:
                ok, msg = self.arbiter.request(cid, cp.pin.value if cp.pin is not None else None)
                if ok:
                    self.jog.clear()
            if not ok:
                client.add_notification("control refused", msg, color="red", auto_close_seconds=4.0)
            self._refresh_roles()

        @cp.release.on_click
        async def _(event) -> None:
            with self.lock:
                self.arbiter.release(cid)
                self._drop_inputs()
            self._refresh_roles()

    def _display_loop(self) -> None:
        period = 1.0 / self.display_hz
        next_t = time.perf_counter()
        n = 0
        while not self._stop.is_set():
            try:
                self.push_frame(n)
            except Exception as e:  # noqa: BLE001 - the display must not die; show why
                try:
                    self._status_md.content = f"display error: {type(e).__name__}: {e}"
                except Exception:  # noqa: BLE001
                    pass
            n += 1
            next_t += period
            delay = next_t - time.perf_counter()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_t = time.perf_counter()
