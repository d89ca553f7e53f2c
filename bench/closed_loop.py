"""Closed-loop speed: simulated seconds per CPU second of the controller plus the twin at the
controller's rate (100 Hz), batch, through :class:`awp_console.runtime.MachineLoop` on the twin
link (sensor frame -> controller tick -> demands -> plant step -> truth), on one core.

The operator drives in Cartesian mode with both time-varying shapers and SDC on, the sticks
changing every 2 s (out, sideways, up, back) and re-sent every tick, so the controller works on every tick and the
plant's valves move. Timed with the calling thread's CPU time (see bench/twin.py).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine
    from awp_console.control.controller import OperatorCommand
    from awp_console.runtime import MachineLoop

STICKS = ((0.5, 0.0, 0.3, 0.0), (0.0, 0.4, 0.0, 0.3), (-0.4, 0.0, -0.3, 0.0), (0.0, -0.4, 0.2, -0.3))


def make_loop(machine: AwpMachine, seed: int = 1) -> MachineLoop:
    """One operator station: a twin link, a controller (tvzv shaper, SDC) and their loop."""
    from awp_console.control.controller import Controller
    from awp_console.link.twin import TwinLink
    from awp_console.runtime import MachineLoop

    return MachineLoop(machine, TwinLink(machine, seed=seed), Controller(machine, shaper="tvzv", sdc=True))


def command(k: int, phase: int = 0) -> OperatorCommand:
    """The operator command of tick k (the sticks change every 200 ticks)."""
    from awp_console.control.controller import OperatorCommand

    return OperatorCommand(mode="cartesian", sticks=STICKS[(k // 200 + phase) % len(STICKS)], enable=True)


def run(sim_s: float = 30.0) -> dict[str, float]:
    from awp_console.config import load_machine

    machine = load_machine("awp24")
    loop = make_loop(machine)
    cmds = [command(200 * i) for i in range(len(STICKS))]
    ticks = round(sim_s / loop.dt_s)
    loop.step()  # warm-up: first frame, the shapers' first design
    t0 = time.thread_time()
    for k in range(ticks):
        # re-stamped every tick, as the console's input does (a command held longer than the
        # dead-man timeout counts as stale and stops the machine)
        loop.set_command(cmds[(k // 200) % len(cmds)])
        loop.step()
    cpu = time.thread_time() - t0
    if loop.loop_faults:
        raise RuntimeError(f"bench.closed_loop: the loop reported faults: {loop.loop_faults[-1]}")
    return {"closed_loop_realtime_factor": sim_s / cpu}


if __name__ == "__main__":
    print(run())
