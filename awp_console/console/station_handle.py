"""What the instructor page holds of one trainee station, wherever its console runs.

The page works through this interface only: ``.station`` (the classroom's
:class:`~awp_console.console.classroom.Station`), ``.url``, ``.do(action, *args, **kw)`` (an
:data:`~awp_console.console.instructor_actions.ACTIONS` name; returns the one-line result or
raises InputError), ``.live_text()`` (never raises), ``.holds()``, ``.holder_name()`` and
``.lost``. :class:`LocalStation` wraps a console of this process; a station in a worker process
is a :class:`~awp_console.console.classroom_processes.RemoteStation`.
"""

from __future__ import annotations

from awp_console.console import instructor_actions as act


class LocalStation:
    lost = False  # a console of this process goes when the process goes

    def __init__(self, console):
        self.console = console

    @property
    def station(self):
        return self.console.station

    @property
    def url(self) -> str:
        return self.console.url

    def do(self, action: str, *args, **kw) -> str:
        return act.run_action(self.console, action, *args, **kw)

    def live_text(self) -> str:
        return act.live_text(self.console)

    def holds(self) -> bool:
        return act.holds(self.console)

    def holder_name(self) -> str | None:
        return self.console.arbiter.holder_name()
