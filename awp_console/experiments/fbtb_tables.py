"""The thesis's Tables 1-2 and the test bed's natural frequencies (fbtb-table1, fbtb-table2, fbtb-modes).

Each run: the base moves from 20 deg to 0 deg (planned move through the robust notch filter),
30 s, beam fixed at 4 or 2 m or mass-shifted 2 -> 4 / 4 -> 2 m from t = 0; figures by
:mod:`awp_console.experiments.metrics` on the actuator angle.

Two actuator models, both first-class (``--model``): ``thesis-code`` (default), the thesis's C
code as run (``hydraulic_model``: pressure restarted at every 1 ms call, torque-source actuator,
the Coulomb term pushing with the motion); the thesis's Tables 1-2 were produced by that code, so
reproducing them uses it. ``consistent``: the thesis's equations, physically consistent (pressure
a state, motor rotor = base shaft, friction against motion, relief at 1000 N m); what the test
bed's physics gives. ``both`` runs the two. The gain sets are the thesis's in both; the notches,
pole ratios and the scheduled variant's table are fitted per model (machine file
``controller.fits``).

What the thesis leaves open, and our reading:
- TeleGRIP's trajectory planner: not described. We plan a step (machine file
  ``experiment.profile``; quintic, cubic are options) and the notch cascade shapes it;
- the notch filter's poles (``filter_for_2m_beam.c`` is not listed): low-pass pairs at
  ``pole_ratio`` times each notch frequency, ratios fitted so the tuned fixed-length cases rise
  as fast as the thesis's (4.5 s and 15.4 s): 0.85 (4m) and 0.075 (2m) with the code's model,
  0.86 and 0.0775 with the consistent one;
- the notch frequencies: the first two modes of the beam held by that tuning's servo (the
  "resonant frequencies of the system"). The code's torque-source actuator holds the base
  softly (:func:`servo_support`, a spring/damper/inertia at the base): 0.195 / 2.94 Hz at 4 m,
  0.654 / 9.35 Hz at 2 m; the consistent actuator's linearized closed loop
  (:func:`closed_loop_modes`): 0.196 / 3.09 Hz at 4 m, 0.655 / 10.24 Hz at 2 m (clamped:
  0.351 / 4.10, 1.062 / 13.33). With eq. 7's P_act the rigid estimate J th''/Dm (the code) this
  loop held the base almost clamped (0.351 / 4.03, 1.061 / 12.84 Hz) and the beam rang on its
  joint dampers alone; the consistent fit feeds back the measured load pressure instead
  (machine file ``controller.fits.consistent``), which holds the base as the code's actuator does;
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
    ("fixed 4m", "2m"): (8.8, 12.9, None),
    ("fixed 4m", "4m"): (2.95, 4.5, 4.5),
    ("fixed 2m", "2m"): (0.45, 15.4, 15.9),
    ("fixed 2m", "4m"): (27.6, 4.6, 25.6),
    ("2m->4m", "2m"): (0.5, 15.4, 15.4),
    ("2m->4m", "4m"): (30.7, 4.8, None),
    ("4m->2m", "2m"): (7.7, 15.4, None),
    ("4m->2m", "4m"): (2.85, 4.5, 4.5),
}
# Thesis Table 2 (tuned for 2 m, 2 -> 4 m): translation time -> figures
THESIS_TABLE2 = {
    7.0: (0.5, 15.4, 15.4),
    5.0: (0.75, 15.3, 15.3),
    1.0: (2.6, 15.1, 16.7),
    0.5: (2.6, 15.1, 16.7),
    0.1: (2.6, 15.1, 16.7),
}
CASES = {"fixed 4m": (4.0, 4.0), "fixed 2m": (2.0, 2.0), "2m->4m": (2.0, 4.0), "4m->2m": (4.0, 2.0)}
TIP_BAND_MM = 5.0  # the tip's settling band (the console's moves; the test bed's "settled")


def step_figures(t, theta, start: float, target: float, band: float):
    """A move's overshoot, rise and settling as the tables report them (the thesis's section 4.1
    definitions, :func:`awp_console.experiments.metrics.step_metrics`): the one place the console
    and the experiments take them from."""
    return step_metrics(t, theta, start, target, band)


def tip_settling_s(t, deflection_mm, band_mm: float = TIP_BAND_MM) -> float | None:
    """Time after which the tip's deflection stays within +-band_mm to the end of the record;
    None if it is outside at the end (like the settling time of the base angle)."""
    if abs(deflection_mm[-1]) > band_mm:
        return None
    for i in range(len(deflection_mm) - 1, -1, -1):
        if abs(deflection_mm[i]) > band_mm:
            return t[i + 1] - t[0]
    return 0.0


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


def simulate(
    machine: FbtbMachine,
    start_m: float,
    end_m: float,
    tuning: str,
    translation_s: float | None = None,
    record: bool = False,
):
    """One 30 s move; returns RunResult (and the (t, theta, torque) record if asked)."""
    from awp_console.sim.fbtb import FbtbPlant

    e = machine.experiment
    move = JointMove.from_experiment(e)
    plant = FbtbPlant(machine, start_m, move.start)
    ctl = FbtbControl(machine.controller, tuning, plant.dt, move.start, start_m, machine.model)
    if end_m != start_m:
        plant.translate(end_m, translation_s or e.translation_time_s)
    n = round(e.duration_s / plant.dt)
    dt = plant.dt
    ts, ys, taus = [0.0], [move.start], [0.0]
    meas = (move.start, 0.0, 0.0)
    peak = sq = 0.0
    act = plant.actuator
    for k in range(n):
        xv = ctl.step(move.at(k * dt), meas, act.torque_Nm, plant.length_m, plant.inertia_length_m, act.pressure_Pa)
        t, th, w, a = plant.step(xv)
        meas = (th, w, a)
        ts.append(t)
        ys.append(th)
        tau = act.torque_Nm
        taus.append(tau)
        sq += tau * tau
        if abs(tau) > peak:
            peak = abs(tau)
    m = step_figures(ts, ys, move.start, move.end, e.band)
    tail = ys[-round(min(5.0, e.duration_s) / dt) :]
    res = RunResult(
        m.overshoot_pct, m.rise_s, m.settling_s, peak, math.sqrt(sq / n), math.degrees(0.5 * (max(tail) - min(tail)))
    )
    return (res, (ts, ys, taus)) if record else res


def _row(case: str, tuning: str, r: RunResult, thesis) -> dict:
    th = thesis or (None, None, None)
    return {
        "case": case,
        "tuning": tuning,
        "overshoot_pct": round(r.overshoot_pct, 2),
        "rise_s": None if r.rise_s is None else round(r.rise_s, 2),
        "settling_s": None if r.settling_s is None else round(r.settling_s, 2),
        "peak_torque_Nm": round(r.peak_torque_Nm, 1),
        "rms_torque_Nm": round(r.rms_torque_Nm, 1),
        "tail_amplitude_deg": round(r.tail_amplitude_deg, 4),
        "thesis_overshoot_pct": th[0],
        "thesis_rise_s": th[1],
        "thesis_settling_s": th[2],
    }


def model_name(model: str) -> str:
    """The command line's spelling of an actuator model (``thesis_code`` -> ``thesis-code``)."""
    return model.replace("_", "-")


def _for_model(machine: FbtbMachine, model: str | None) -> FbtbMachine:
    """``machine`` with actuator model ``model`` (``thesis-code`` / ``thesis_code`` /
    ``consistent``); None: the machine file's own twin model."""
    return machine if model is None else machine.with_model(model.replace("-", "_"))


def table1(machine: FbtbMachine, tunings=TUNINGS, model: str | None = "thesis_code") -> list[dict]:
    """Table 1 with actuator model ``model`` (default the code's, as the thesis ran it)."""
    machine = _for_model(machine, model)
    from awp_console.experiments.report import track

    rows = []
    for case, (a, b) in track(list(CASES.items()), "Table 1 cases"):
        for tuning in tunings:
            rows.append(_row(case, tuning, simulate(machine, a, b, tuning), THESIS_TABLE1.get((case, tuning))))
    return rows


def table2(machine: FbtbMachine, tunings=("2m", "scheduled"), model: str | None = "thesis_code") -> list[dict]:
    """Table 2 with actuator model ``model`` (default the code's, as the thesis ran it)."""
    machine = _for_model(machine, model)
    from awp_console.experiments.report import track

    rows = []
    for tuning in track(list(tunings), "Table 2 tunings"):
        rows.append(
            _row(
                "fixed 2m",
                tuning,
                simulate(machine, 2.0, 2.0, tuning),
                THESIS_TABLE1[("fixed 2m", "2m")] if tuning == "2m" else None,
            )
        )
        for T in machine.experiment.table2_translation_times_s:
            r = simulate(machine, 2.0, 4.0, tuning, T)
            row = _row(f"2m->4m in {T:g} s", tuning, r, THESIS_TABLE2.get(T) if tuning == "2m" else None)
            row["translation_s"] = T
            rows.append(row)
        rows.append(
            _row(
                "fixed 4m",
                tuning,
                simulate(machine, 4.0, 4.0, tuning),
                THESIS_TABLE1[("fixed 4m", "2m")] if tuning == "2m" else None,
            )
        )
    return rows


def servo_support(machine: FbtbMachine, tuning: str, length_m: float) -> tuple[float, float, float]:
    """The base as the tuned servo holds it, linearized: (N m/rad, N m s/rad, kg m^2 added).
    For the code's model (``thesis_code_quirks``), where the actuator is a torque source.

    From the actuator model itself (torque per volt and per rad/s over one cycle, at rest) and
    eq. 8's PD gains; the pressure feedback acts as added inertia aux J Ka / Dm.
    """
    from awp_console.sim.fbtb_hydraulics import Actuator

    h = machine.plant.hydraulics
    act = Actuator(h, machine.plant.step_s)
    w0 = 1e-4
    t0 = act.cycle(0.0, w0)
    ka = act.cycle(1.0, w0) - t0
    ba = -(act.cycle(0.0, 10 * w0) - t0) / (9 * w0)
    ctl = FbtbControl(machine.controller, tuning, machine.plant.step_s, 0.0, length_m, "thesis_code")
    g = ctl.gains
    return ka * g.Kp, ka * g.Kd + ba, g.aux * g.inertia * ka / machine.controller.Dm_m3_rad


def closed_loop_modes(machine: FbtbMachine, tuning: str, length_m: float, count: int = 2):
    """Lowest oscillatory modes of the beam under the tuned servo, consistent actuator model:
    the chain with the motor on the base, the load pressure (eq. 11, flow gain Cv sqrt(Ps) at
    P = 0) and eq. 8's feedback (PD and the pressure term, eq. 7's P_act as the model's fit
    reads it: the measured load pressure or the rigid estimate J th''/Dm) linearized."""
    import numpy as np

    from awp_console.sim import fbtb_beam

    beam, h = machine.plant.beam, machine.plant.hydraulics
    lay = fbtb_beam.layout(beam, (length_m - 2.0) / 2.0)
    M, C, K = fbtb_beam.motor_chain(beam, lay, h)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    c = 4.0 * h.bulk_modulus_Pa / h.total_volume_m3
    dm = h.displacement_m3_rad
    ctl = FbtbControl(machine.controller, tuning, machine.plant.step_s, 0.0, length_m, "consistent")
    g = ctl.gains
    kq = h.Cv_m3_s_V_Pa05 * math.sqrt(h.supply_pressure_Pa)
    A = np.zeros((2 * n + 1, 2 * n + 1))
    A[:n, n : 2 * n] = np.eye(n)
    A[n : 2 * n, :n] = -Minv @ K
    A[n : 2 * n, n : 2 * n] = -Minv @ C
    A[n : 2 * n, 2 * n] = Minv[:, 0] * dm
    if ctl.needs_pressure:
        xv = np.zeros(2 * n + 1)
        xv[2 * n] = -g.aux
    else:
        xv = -g.aux * g.inertia / dm * A[n]
    xv[0] -= g.Kp
    xv[n] -= g.Kd
    A[2 * n] = c * kq * xv
    A[2 * n, n] -= c * dm
    A[2 * n, 2 * n] -= c * h.leakage_m3_s_Pa
    ev = sorted((x for x in np.linalg.eigvals(A) if x.imag > 1e-9 and -x.real / abs(x) < 0.9), key=abs)
    return tuple(fbtb_beam.Mode(float(abs(x)) / (2 * math.pi), float(-x.real / abs(x))) for x in ev[:count])


def mode_rows(machine: FbtbMachine, lengths=(2.0, 2.5, 3.0, 3.5, 4.0), model: str | None = "thesis_code") -> list[dict]:
    """Clamped modes and the modes under each tuning's servo, by the model's notch rule."""
    from awp_console.sim import fbtb_beam

    machine = _for_model(machine, model)
    beam = machine.plant.beam
    rule = machine.controller.fit(machine.model).notch_rule
    rows = []
    from awp_console.experiments.report import track

    for L in track(list(lengths), "lengths"):
        lay = fbtb_beam.layout(beam, (L - 2.0) / 2.0)
        row = {
            "length_m": L,
            "rigid_inertia_kg_m2": round(fbtb_beam.rigid_inertia(beam, lay), 1),
            "clamped_hz": [round(m.freq_hz, 4) for m in fbtb_beam.modes(beam, lay)],
            "clamped_zeta": [round(m.zeta, 4) for m in fbtb_beam.modes(beam, lay)],
        }
        for tuning in TUNINGS:
            if rule == "servo_held":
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
    print(
        f"{'case':22s} {'tuning':9s} | {'OS %':>7s} {'rise s':>7s} {'settle':>7s} {'peak Nm':>8s} {'rms Nm':>7s} {'tail deg':>8s} |"
        f" {'thesis:':>7s} {'OS %':>6s} {'rise s':>7s} {'settle':>7s}"
    )
    for r in rows:
        has = r["thesis_rise_s"] is not None
        thesis = (
            (f"{'':7s} {_fmt(r['thesis_overshoot_pct'], 6)} {_fmt(r['thesis_rise_s'])} {_fmt(r['thesis_settling_s'])}")
            if has
            else ""
        )
        print(
            f"{r['case']:22s} {r['tuning']:9s} | {_fmt(r['overshoot_pct'])} {_fmt(r['rise_s'])} "
            f"{_fmt(r['settling_s'])} {r['peak_torque_Nm']:8.0f} {r['rms_torque_Nm']:7.0f} "
            f"{r['tail_amplitude_deg']:8.4f} | {thesis}"
        )


MODEL_CHOICES = ("thesis-code", "consistent", "both")
MODEL_HELP = {
    "thesis-code": "the thesis's C code as run (hydraulic_model: pressure restarted every 1 ms call, "
    "torque-source actuator, Coulomb term pushing with the motion); the thesis's tables "
    "were produced by it, so this reproduces them",
    "consistent": "the thesis's equations, physically consistent (pressure a state, motor rotor = "
    "base shaft, friction against motion, relief at 1000 N m)",
}


def add_arguments(parser: argparse.ArgumentParser, name: str) -> None:
    what = {
        "fbtb-table1": "The thesis's Table 1 (20 -> 0 deg, 30 s; fixed 4 m, fixed 2 m, 2 -> 4 m, "
        "4 -> 2 m; tunings 2m, 4m and our scheduled variant)",
        "fbtb-table2": "The thesis's Table 2 (2 -> 4 m at translation times 7 to 0.1 s; tuning 2m "
        "and our scheduled variant)",
        "fbtb-modes": "The test bed's natural frequencies: clamped and as each tuning's servo holds the base",
    }[name]
    parser.description = (
        what + ". By default with the thesis's C code as run (--model thesis-code): "
        "the thesis's tables were produced by that code, so reproducing them uses "
        "it; --model consistent gives what the thesis's equations, physically "
        "consistent, give; --model both runs the two."
    )
    parser.add_argument("--machine", default="fbtb", help="machine name or YAML path (kind: fbtb)")
    parser.add_argument("--json", action="store_true", help="print JSON")
    parser.add_argument(
        "--model",
        choices=MODEL_CHOICES,
        default="thesis-code",
        help="actuator model (default thesis-code: "
        + MODEL_HELP["thesis-code"]
        + "; consistent: "
        + MODEL_HELP["consistent"]
        + "; both: the two, rows "
        'carry "model"). Gains are the thesis\'s in both; notches and pole '
        "ratios are fitted per model",
    )
    if name != "fbtb-modes":
        parser.add_argument(
            "--tuning",
            nargs="+",
            choices=TUNINGS,
            default=None,
            help="controller tunings to run (default: all of this table)",
        )


def _models(choice: str) -> tuple[str, ...]:
    return ("thesis-code", "consistent") if choice == "both" else (choice,)


def _header(model: str) -> str:
    return f"actuator model: {model}: {MODEL_HELP[model]}"


def run(args: argparse.Namespace, name: str) -> int:
    machine = load_machine(args.machine)
    if not isinstance(machine, FbtbMachine):
        raise InputError(f"{name}: machine {args.machine!r} is not a flexible beam test bed (kind: fbtb)")
    models = _models(getattr(args, "model", "thesis-code"))
    both = len(models) > 1
    per_model = {}
    for model in models:
        if name == "fbtb-modes":
            rows = mode_rows(machine, model=model)
        elif name == "fbtb-table1":
            rows = table1(machine, tuple(args.tuning or TUNINGS), model=model)
        else:
            rows = table2(machine, tuple(args.tuning or ("2m", "scheduled")), model=model)
        per_model[model] = rows
    if args.json:
        rows = [{"model": m, **r} for m, rs in per_model.items() for r in rs] if both else per_model[models[0]]
        print(json.dumps({"model": "both" if both else models[0], "rows": rows}, indent=2))
        return 0
    for k, (model, rows) in enumerate(per_model.items()):
        if k:
            print()
        print(_header(model))
        if name == "fbtb-modes":
            print("length  rigid J  | clamped modes Hz (zeta) | with servo 2m / 4m / scheduled, Hz")
            for r in rows:
                cl = ", ".join(f"{f:.3f} ({z:.4f})" for f, z in zip(r["clamped_hz"], r["clamped_zeta"]))
                sv = " | ".join(", ".join(f"{f:.3f}" for f in r[f"servo_{t}_hz"]) for t in TUNINGS)
                print(f"{r['length_m']:5.1f} m {r['rigid_inertia_kg_m2']:8.0f} | {cl} | {sv}")
        else:
            print_table(rows)
    if name == "fbtb-modes":
        print("thesis: first resonance at 4 m measured 0.3 Hz, Laura's formula 0.35 Hz")
    return 0
