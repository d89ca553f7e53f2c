"""The thesis's Tables 1-2 and the test bed's natural frequencies (fbtb-table1, fbtb-table2, fbtb-modes).

Each run: the base moves from 20 deg to 0 deg (planned move through the robust notch filter),
30 s, beam fixed at 4 or 2 m or mass-shifted 2 -> 4 / 4 -> 2 m from t = 0; figures by
:mod:`awp_console.experiments.metrics` on the actuator angle.

What the thesis leaves open, and our reading:
- TeleGRIP's trajectory planner: not described. We plan a step (machine file
  ``experiment.profile``; quintic, cubic are options) and the notch cascade shapes it;
- the notch filter's poles (``filter_for_2m_beam.c`` is not listed): low-pass pairs at
  ``pole_ratio`` times each notch frequency, ratios fitted so the tuned fixed-length cases rise
  as fast as the thesis's (4.5 s and 15.4 s): 0.525 (4m) and 0.048 (2m), refit for the
  consistent actuator (the code's model had 0.85 / 0.075 on its softer servo's modes);
- the notch frequencies: the first two modes of the beam held by that tuning's servo (the
  "resonant frequencies of the system"), the linearized closed loop with the consistent
  actuator (:func:`closed_loop_modes`), which holds the base almost clamped: 0.351 / 4.03 Hz at
  4 m, 1.061 / 12.84 Hz at 2 m (clamped: 0.351 / 4.10, 1.062 / 13.33);
- ``tail_amplitude_deg``: a run can be "settled" by the 5 % band (1 deg) and still oscillate
  inside it; the rows say by how much over the last 5 s;
- the 2 m mass layout: from the code's start values (2m, 2M, 2M, 0.01, 0.01, 0.01 kg);
- units of Jm, Bm, Cd*Dm*mu, Cv: see assets/machines/fbtb.yaml.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass

from awp_console.config import load_machine
from awp_console.config.fbtb import FbtbMachine
from awp_console.control.fbtb_controller import TUNINGS, FbtbControl, JointMove
from awp_console.errors import InputError
from awp_console.experiments.metrics import step_metrics

# Thesis Table 1: (case, tuning) -> (overshoot %, rise s, settling s or None for "> 30")
THESIS_TABLE1 = {
    ("fixed 4m", "2m"): (8.8, 12.9, None), ("fixed 4m", "4m"): (2.95, 4.5, 4.5),
    ("fixed 2m", "2m"): (0.45, 15.4, 15.9), ("fixed 2m", "4m"): (27.6, 4.6, 25.6),
    ("2m->4m", "2m"): (0.5, 15.4, 15.4), ("2m->4m", "4m"): (30.7, 4.8, None),
    ("4m->2m", "2m"): (7.7, 15.4, None), ("4m->2m", "4m"): (2.85, 4.5, 4.5),
}
# Thesis Table 2 (tuned for 2 m, 2 -> 4 m): translation time -> figures
THESIS_TABLE2 = {7.0: (0.5, 15.4, 15.4), 5.0: (0.75, 15.3, 15.3), 1.0: (2.6, 15.1, 16.7),
                 0.5: (2.6, 15.1, 16.7), 0.1: (2.6, 15.1, 16.7)}
CASES = {"fixed 4m": (4.0, 4.0), "fixed 2m": (2.0, 2.0), "2m->4m": (2.0, 4.0), "4m->2m": (4.0, 2.0)}


@dataclass(frozen=True)
class RunResult:
    overshoot_pct: float
    rise_s: float | None
    settling_s: float | None
    peak_torque_Nm: float
    rms_torque_Nm: float  # over the whole run: the effort the thesis's Fig. 8b compares
    # half the peak-to-peak base angle over the last 5 s: a run "settled" by the 5 % band can
    # still oscillate inside it (1 deg); this says how much
    tail_amplitude_deg: float = 0.0


def simulate(machine: FbtbMachine, start_m: float, end_m: float, tuning: str,
             translation_s: float | None = None, record: bool = False):
    """One 30 s move; returns RunResult (and the (t, theta, torque) record if asked)."""
    from sim.fbtb import FbtbPlant

    e = machine.experiment
    move = JointMove.from_experiment(e)
    plant = FbtbPlant(machine, start_m, move.start)
    ctl = FbtbControl(machine.controller, tuning, plant.dt, move.start, start_m)
    if end_m != start_m:
        plant.translate(end_m, translation_s or e.translation_time_s)
    n = round(e.duration_s / plant.dt)
    dt = plant.dt
    ts, ys, taus = [0.0], [move.start], [0.0]
    meas = (move.start, 0.0, 0.0)
    peak = sq = 0.0
    act = plant.actuator
    for k in range(n):
        xv = ctl.step(move.at(k * dt), meas, act.torque_Nm, plant.length_m, plant.inertia_length_m)
        t, th, w, a = plant.step(xv)
        meas = (th, w, a)
        ts.append(t)
        ys.append(th)
        tau = act.torque_Nm
        taus.append(tau)
        sq += tau * tau
        if abs(tau) > peak:
            peak = abs(tau)
    m = step_metrics(ts, ys, move.start, move.end, e.band)
    tail = ys[-round(min(5.0, e.duration_s) / dt):]
    res = RunResult(m.overshoot_pct, m.rise_s, m.settling_s, peak, math.sqrt(sq / n),
                    math.degrees(0.5 * (max(tail) - min(tail))))
    return (res, (ts, ys, taus)) if record else res


def _row(case: str, tuning: str, r: RunResult, thesis) -> dict:
    th = thesis or (None, None, None)
    return {"case": case, "tuning": tuning, "overshoot_pct": round(r.overshoot_pct, 2),
            "rise_s": None if r.rise_s is None else round(r.rise_s, 2),
            "settling_s": None if r.settling_s is None else round(r.settling_s, 2),
            "peak_torque_Nm": round(r.peak_torque_Nm, 1), "rms_torque_Nm": round(r.rms_torque_Nm, 1),
            "tail_amplitude_deg": round(r.tail_amplitude_deg, 4),
            "thesis_overshoot_pct": th[0], "thesis_rise_s": th[1], "thesis_settling_s": th[2]}


def table1(machine: FbtbMachine, tunings=TUNINGS) -> list[dict]:
    rows = []
    for case, (a, b) in CASES.items():
        for tuning in tunings:
            rows.append(_row(case, tuning, simulate(machine, a, b, tuning), THESIS_TABLE1.get((case, tuning))))
    return rows


def table2(machine: FbtbMachine, tunings=("2m", "scheduled")) -> list[dict]:
    rows = []
    for tuning in tunings:
        rows.append(_row("fixed 2m", tuning, simulate(machine, 2.0, 2.0, tuning),
                         THESIS_TABLE1[("fixed 2m", "2m")] if tuning == "2m" else None))
        for T in machine.experiment.table2_translation_times_s:
            r = simulate(machine, 2.0, 4.0, tuning, T)
            row = _row(f"2m->4m in {T:g} s", tuning, r, THESIS_TABLE2.get(T) if tuning == "2m" else None)
            row["translation_s"] = T
            rows.append(row)
        rows.append(_row("fixed 4m", tuning, simulate(machine, 4.0, 4.0, tuning),
                         THESIS_TABLE1[("fixed 4m", "2m")] if tuning == "2m" else None))
    return rows


def servo_support(machine: FbtbMachine, tuning: str, length_m: float) -> tuple[float, float, float]:
    """The base as the tuned servo holds it, linearized: (N m/rad, N m s/rad, kg m^2 added).
    For the code's model (``thesis_code_quirks``), where the actuator is a torque source.

    From the actuator model itself (torque per volt and per rad/s over one cycle, at rest) and
    eq. 8's PD gains; the pressure feedback acts as added inertia aux J Ka / Dm.
    """
    from sim.fbtb_hydraulics import Actuator

    h = machine.plant.hydraulics
    act = Actuator(h, machine.plant.step_s)
    w0 = 1e-4
    t0 = act.cycle(0.0, w0)
    ka = act.cycle(1.0, w0) - t0
    ba = -(act.cycle(0.0, 10 * w0) - t0) / (9 * w0)
    ctl = FbtbControl(machine.controller, tuning, machine.plant.step_s, 0.0, length_m)
    g = ctl.gains
    return ka * g.Kp, ka * g.Kd + ba, g.aux * g.inertia * ka / machine.controller.Dm_m3_rad


def closed_loop_modes(machine: FbtbMachine, tuning: str, length_m: float, count: int = 2):
    """Lowest oscillatory modes of the beam under the tuned servo, consistent actuator model:
    the chain with the motor on the base, the load pressure (eq. 11, flow gain Cv sqrt(Ps) at
    P = 0) and eq. 8's feedback (PD and the acceleration-based pressure term) linearized."""
    import numpy as np

    from sim import fbtb_beam

    beam, h = machine.plant.beam, machine.plant.hydraulics
    lay = fbtb_beam.layout(beam, (length_m - 2.0) / 2.0)
    M, C, K = fbtb_beam.motor_chain(beam, lay, h)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    c = 4.0 * h.bulk_modulus_Pa / h.total_volume_m3
    dm = h.displacement_m3_rad
    g = FbtbControl(machine.controller, tuning, machine.plant.step_s, 0.0, length_m).gains
    kq = h.Cv_m3_s_V_Pa05 * math.sqrt(h.supply_pressure_Pa)
    A = np.zeros((2 * n + 1, 2 * n + 1))
    A[:n, n:2 * n] = np.eye(n)
    A[n:2 * n, :n] = -Minv @ K
    A[n:2 * n, n:2 * n] = -Minv @ C
    A[n:2 * n, 2 * n] = Minv[:, 0] * dm
    xv = -g.aux * g.inertia / dm * A[n]
    xv[0] -= g.Kp
    xv[n] -= g.Kd
    A[2 * n] = c * kq * xv
    A[2 * n, n] -= c * dm
    A[2 * n, 2 * n] -= c * h.leakage_m3_s_Pa
    ev = sorted((x for x in np.linalg.eigvals(A) if x.imag > 1e-9 and -x.real / abs(x) < 0.9), key=abs)
    return tuple(fbtb_beam.Mode(float(abs(x)) / (2 * math.pi), float(-x.real / abs(x))) for x in ev[:count])


def mode_rows(machine: FbtbMachine, lengths=(2.0, 2.5, 3.0, 3.5, 4.0)) -> list[dict]:
    from sim import fbtb_beam

    beam = machine.plant.beam
    quirks = machine.plant.hydraulics.thesis_code_quirks
    rows = []
    for L in lengths:
        lay = fbtb_beam.layout(beam, (L - 2.0) / 2.0)
        row = {"length_m": L, "rigid_inertia_kg_m2": round(fbtb_beam.rigid_inertia(beam, lay), 1),
               "clamped_hz": [round(m.freq_hz, 4) for m in fbtb_beam.modes(beam, lay)],
               "clamped_zeta": [round(m.zeta, 4) for m in fbtb_beam.modes(beam, lay)]}
        for tuning in TUNINGS:
            if quirks:
                ms = fbtb_beam.modes(beam, lay, servo_support(machine, tuning, L))
            else:
                ms = closed_loop_modes(machine, tuning, L)
            row[f"servo_{tuning}_hz"] = [round(m.freq_hz, 4) for m in ms]
            row[f"servo_{tuning}_zeta"] = [round(m.zeta, 4) for m in ms]
        rows.append(row)
    return rows


def _fmt(v, w=7, p=2) -> str:
    if v is None:
        return f"{'> 30':>{w}}"
    return f"{v:{w}.{p}f}"


def print_table(rows: list[dict]) -> None:
    print(f"{'case':22s} {'tuning':9s} | {'OS %':>7s} {'rise s':>7s} {'settle':>7s} {'peak Nm':>8s} {'rms Nm':>7s} {'tail deg':>8s} |"
          f" {'thesis:':>7s} {'OS %':>6s} {'rise s':>7s} {'settle':>7s}")
    for r in rows:
        has = r["thesis_rise_s"] is not None
        thesis = (f"{'':7s} {_fmt(r['thesis_overshoot_pct'], 6)} {_fmt(r['thesis_rise_s'])} "
                  f"{_fmt(r['thesis_settling_s'])}") if has else ""
        print(f"{r['case']:22s} {r['tuning']:9s} | {_fmt(r['overshoot_pct'])} {_fmt(r['rise_s'])} "
              f"{_fmt(r['settling_s'])} {r['peak_torque_Nm']:8.0f} {r['rms_torque_Nm']:7.0f} "
              f"{r['tail_amplitude_deg']:8.4f} | {thesis}")


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    parser.add_argument("--machine", default="fbtb", help="machine name or YAML path (kind: fbtb)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    if name != "fbtb-modes":
        parser.add_argument("--tuning", nargs="+", choices=TUNINGS, default=None,
                            help="controller tunings to run (default: all of this table)")


def run(args: argparse.Namespace, name: str) -> int:
    machine = load_machine(args.machine)
    if not isinstance(machine, FbtbMachine):
        raise InputError(f"{name}: machine {args.machine!r} is not a flexible beam test bed (kind: fbtb)")
    if name == "fbtb-modes":
        rows = mode_rows(machine)
        if args.json:
            print(json.dumps({"rows": rows}, indent=2))
        else:
            print("length  rigid J  | clamped modes Hz (zeta) | with servo 2m / 4m / scheduled, Hz")
            for r in rows:
                cl = ", ".join(f"{f:.3f} ({z:.4f})" for f, z in zip(r["clamped_hz"], r["clamped_zeta"]))
                sv = " | ".join(", ".join(f"{f:.3f}" for f in r[f"servo_{t}_hz"]) for t in TUNINGS)
                print(f"{r['length_m']:5.1f} m {r['rigid_inertia_kg_m2']:8.0f} | {cl} | {sv}")
            print("thesis: first resonance at 4 m measured 0.3 Hz, Laura's formula 0.35 Hz")
        return 0
    if name == "fbtb-table1":
        rows = table1(machine, tuple(args.tuning or TUNINGS))
    else:
        rows = table2(machine, tuple(args.tuning or ("2m", "scheduled")))
    if args.json:
        print(json.dumps({"rows": rows}, indent=2))
    else:
        print_table(rows)
    return 0
