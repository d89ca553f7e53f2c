"""CAN rigs the tests and benches share: a socketcand-protocol hub with the vehicle node as its own
process (``awp-console vehicle``), started and stopped in one place.

``with hub_and_vehicle() as (hub, proc):`` a :class:`~awp_console.link.can_hub.CanHub` on a free
port and the vehicle process on it (``--step 0.002``); both are stopped on exit. The in-process,
lockstep rig is :func:`awp_console.link.vehicle_node.virtual_rig`.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the hub itself is imported where it is started
    from awp_console.link.can_hub import CanHub


def vehicle_command(
    port: int, *, seconds: float | None = None, step_s: float = 0.002, machine: str | None = None
) -> list[str]:
    """The command line of a vehicle node process on the hub at ``port``."""
    cmd = [sys.executable, "-m", "awp_console", "vehicle", "--interface", "socketcand", "--port", str(port)]
    if machine is not None:
        cmd += ["--machine", str(machine)]
    if seconds is not None:
        cmd += ["--seconds", f"{seconds:g}"]
    return cmd + ["--step", f"{step_s:g}"]


def start_vehicle(
    port: int,
    *,
    seconds: float | None = None,
    step_s: float = 0.002,
    machine: str | None = None,
    output: bool = False,
) -> subprocess.Popen[str]:
    """The vehicle node as its own process; ``output=True`` pipes its stdout and stderr (text)."""
    out, err = (subprocess.PIPE, subprocess.STDOUT) if output else (subprocess.DEVNULL, subprocess.DEVNULL)
    return subprocess.Popen(
        vehicle_command(port, seconds=seconds, step_s=step_s, machine=machine),
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
        stdout=out,
        stderr=err,
        text=output,
    )


def stop_process(proc: subprocess.Popen[str] | subprocess.Popen[bytes], timeout_s: float = 10.0) -> None:
    """Terminate ``proc`` and wait for it (killed if it does not stop within ``timeout_s``)."""
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=timeout_s)


@contextlib.contextmanager
def hub_and_vehicle(
    *, seconds: float | None = 120.0, step_s: float = 0.002, machine: str | None = None, output: bool = False
) -> Iterator[tuple[CanHub, subprocess.Popen[str]]]:
    """A hub on a free port and the vehicle process on it: ``(hub, proc)``; both stopped on exit."""
    from awp_console.link.can_hub import CanHub

    hub = CanHub(port=0).start()
    proc = None
    try:
        proc = start_vehicle(hub.port, seconds=seconds, step_s=step_s, machine=machine, output=output)
        yield hub, proc
    finally:
        if proc is not None:
            stop_process(proc)
        hub.stop()
