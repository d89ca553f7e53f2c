"""Faults an instructor injects into the twin: what breaks, as data, and where the plant applies it.

The plant keeps a :class:`PlantFaults` and consults it outside the compiled step (so the numba
path is unchanged): on the valve demands (:meth:`PlantFaults.valves`: a stuck spool), after each
batch of steps (:meth:`PlantFaults.after_steps`: a leaking valve's creep, a wind gust's modal
force) and on each sensor frame (:meth:`PlantFaults.frame`: the lift laser, the load cell, the
chassis tilt sensor). An overload changes the basket load itself. The machine then reacts with
its own checks (plausibility, stale sensors, overload and tilt alarms): nothing here tells the
controller that a fault was injected.

Faults and their parameters (SI units; each has defaults):

- ``lift_laser_failure``: the lift laser falls silent (its last reading, ageing: stale), or with
  ``value_m`` reads that (0 m: out of the cylinder's range).
- ``lift_laser_drift``: its reading drifts by ``rate_mps`` from the moment of injection.
- ``valve_stuck``: the spool of valve ``axis`` (0 slew, 1 lift, 2 tele, 3 yaw) stays at
  ``fraction`` of its travel (default: where it was when it stuck).
- ``valve_leak``: valve ``axis`` leaks past its spool: the actuator creeps at ``fraction`` of its
  top speed (negative: retracting, the boom sinks) while the valve's flow reading stays at its
  spool's.
- ``load_cell_failure``: the basket load cell reads ``value_kg`` (a broken wire: below zero).
- ``overload``: ``extra_kg`` more in the basket (the plant's 0 .. 120 % range holds).
- ``wind_gust``: a lateral force ``force_n`` on the basket, applied to the slew-plane mode
  with the basket and payload as its mass.
- ``chassis_tilt``: the chassis stands at ``tilt_deg`` (its tilt sensor reads it).
- ``can_loss`` is the CAN link's (awp_console/link/can_link.py), not the plant's.
"""

from __future__ import annotations

import dataclasses
import math

from awp_console.errors import InputError
from awp_console.signals import Reading, SensorFrame
from awp_console.sim import plant_layout as L

#: every fault's parameters and defaults (None: a default taken from the plant at injection)
FAULTS: dict[str, dict[str, float | None]] = {
    "lift_laser_failure": {"value_m": None},
    "lift_laser_drift": {"rate_mps": 0.02},
    "valve_stuck": {"axis": 1.0, "fraction": None},
    "valve_leak": {"axis": 1.0, "fraction": -0.4},
    "load_cell_failure": {"value_kg": -50.0},
    "overload": {"extra_kg": 45.0},
    "wind_gust": {"force_n": 600.0},
    "chassis_tilt": {"tilt_deg": 7.0},
    "can_loss": {},
}
PLANT_FAULTS = tuple(k for k in FAULTS if k != "can_loss")


def fault_params(name: str, params: dict[str, float]) -> dict[str, float | None]:
    """``params`` checked against fault ``name``'s (unknown names and keys, non-numbers refused)."""
    if name not in FAULTS:
        raise InputError(f"fault {name!r} is not one of {', '.join(FAULTS)}")
    known = FAULTS[name]
    out = dict(known)
    for k, v in params.items():
        if k not in known:
            raise InputError(f"fault {name}: unknown parameter {k!r} (expected {', '.join(known) or 'none'})")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise InputError(f"fault {name}: parameter {k} = {v!r} is not a finite number")
        out[k] = float(v)
    if "axis" in out and out["axis"] not in (0.0, 1.0, 2.0, 3.0):
        raise InputError(f"fault {name}: axis {out['axis']:g} is not 0 (slew), 1 (lift), 2 (tele) or 3 (yaw)")
    return out


@dataclasses.dataclass(frozen=True)
class Active:
    """One injected fault: its parameters and the plant time it started."""

    name: str
    params: dict[str, float | None]
    t0_s: float


class PlantFaults:
    """The faults active on one plant (empty: the plant runs as built)."""

    def __init__(self) -> None:
        self.active: dict[str, Active] = {}
        self._payload_before: float | None = None
        self._frozen: dict[str, Reading] = {}  # a silent sensor's last reading

    def __bool__(self) -> bool:
        return bool(self.active)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.active)

    def inject(self, plant, name: str, params: dict[str, float] | None = None) -> Active:
        """Start fault ``name`` on ``plant`` (replacing the same fault if active)."""
        if name == "can_loss":
            raise InputError("fault can_loss needs the CAN backend (serve --link can): the twin link has no bus")
        p = fault_params(name, params or {})
        if name == "valve_stuck" and p["fraction"] is None:
            p["fraction"] = plant.u[int(p["axis"])]
        if name == "valve_stuck" and not -1.0 <= p["fraction"] <= 1.0:
            raise InputError(f"fault valve_stuck: fraction {p['fraction']:g} is not in [-1, 1]")
        if name == "overload":
            base = self._payload_before if self._payload_before is not None else plant.payload_kg
            plant.set_payload(base + p["extra_kg"])  # out of the plant's range: one clear line
            self._payload_before = base
        a = Active(name, p, plant.t_s)
        self.active[name] = a
        if name == "valve_stuck":
            plant.u = self.valves(plant.u)
        return a

    def clear(self, plant, name: str | None = None) -> None:
        """End fault ``name`` (None: every fault)."""
        names = list(self.active) if name is None else [name]
        for n in names:
            self._frozen.pop(n, None)
            if self.active.pop(n, None) is not None and n == "overload" and self._payload_before is not None:
                plant.set_payload(self._payload_before)
                self._payload_before = None

    # -- where the plant applies them -----------------------------------------------------
    def valves(self, u: list[float]) -> list[float]:
        """The spool fractions the valves reach (a stuck spool ignores its demand)."""
        a = self.active.get("valve_stuck")
        if a is None:
            return u
        u = list(u)
        u[int(a.params["axis"])] = float(a.params["fraction"])
        return u

    def after_steps(self, plant, dt_s: float) -> None:
        """After ``dt_s`` of plant steps: a leak's creep (the joint history moves with it, so the
        boom feels no jump) and a gust's push on the slew-plane mode."""
        S = plant.S
        leak = self.active.get("valve_leak")
        if leak is not None:
            i = int(leak.params["axis"])
            lo, hi = plant.stops[i]
            top = plant.qmax[i] / plant.area[i][0 if leak.params["fraction"] > 0 else 1]
            x = S[L.POS + i]
            nx = min(hi, max(lo, x + leak.params["fraction"] * top * dt_s))
            S[L.POS + i] = nx
            if i == 0:
                S[L.H1A] += nx - x
                S[L.H1B] += nx - x
            elif i == 1:  # theta2 follows the lift cylinder: recomputed by the next step
                th2 = plant.geom.theta2(nx)
                d = th2 - S[L.TH2]
                S[L.TH2] = th2
                S[L.H2A] += d
                S[L.H2B] += d
        gust = self.active.get("wind_gust")
        if gust is not None:
            mass = plant.machine.plant.boom.basket_mass_kg + plant.payload_kg
            S[L.VS] += gust.params["force_n"] / mass * dt_s

    def frame(self, f: SensorFrame) -> SensorFrame:
        """What the sensors report with the faults (the lift laser, the load cell, the tilt)."""
        changes: dict = {}
        fail = self.active.get("lift_laser_failure")
        drift = self.active.get("lift_laser_drift")
        if fail is not None:
            v = fail.params["value_m"]
            if v is None:
                if fail.name not in self._frozen:
                    self._frozen[fail.name] = f.l_ab_m
                changes["l_ab_m"] = self._frozen[fail.name]
            else:
                changes["l_ab_m"] = Reading(float(v), f.l_ab_m.t_s)
        elif drift is not None:
            r = f.l_ab_m
            changes["l_ab_m"] = Reading(r.value + drift.params["rate_mps"] * max(0.0, r.t_s - drift.t0_s), r.t_s)
        cell = self.active.get("load_cell_failure")
        if cell is not None and f.load_kg is not None:
            changes["load_kg"] = Reading(float(cell.params["value_kg"]), f.load_kg.t_s)
        tilt = self.active.get("chassis_tilt")
        if tilt is not None:
            changes["tilt_deg"] = Reading(float(tilt.params["tilt_deg"]), f.t_s)
        return dataclasses.replace(f, **changes) if changes else f
