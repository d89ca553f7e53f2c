"""Shaper calibration from the tip accelerometer (paper Figs. 5-6), and the static sag survey.

Modal calibration (the default): at each boom length (``--l3``, default 8 lengths over the
telescope's range) and each basket load (``--payload-kg``, default empty and rated) a ring-down: the shaping experiment's full-speed stick move and stop, unshaped
(:func:`awp_console.experiments.shaping.run_move`); then omega_n and zeta are identified from the
accelerometer samples alone (:func:`awp_console.experiments.identify.fit_damped`, a damped-sinusoid
least-squares fit, unbiased where half-power bandwidth is not), on the record's dominant
direction. Smooth fits over l3 (eq. 14's f_omega, f_zeta), one per payload:

    log omega = c0 + c1 log l3 + c2 (log l3)^2        log zeta = d0 + d1 log l3

``--write PATH`` writes them, sampled at ``--table-points`` lengths, as the controller's
calibration file (``shaper:`` with ``lift`` and ``slew`` tables) that the machine file points to
with ``controller.shaper_calibration_file``. With several payloads each table has a payload axis
(``payload_kg: [...]``, one row of omega and zeta per payload: eq. 14 extended to
f(l3, m_payload), interpolated bilinearly by the controller with its load-cell payload); with one
payload it is the paper's table over l3 alone. The twin's modal truth is shown beside each point
(the check; a real machine has none).

Static survey (``--deflection``): the boom parked at a grid of lengths and elevations with an
empty and a rated basket; the tip surveyed (the twin's true tip standing in for a total station)
and compared with the controller's rigid forward kinematics of its own sensor readings. The
sag angles are fitted with the model of eqs. 9-10 plus the root term
(:func:`awp_console.control.deflection.delta_theta2`): EI, rho and the root stiffness, with the
basket mass from the data sheet. The result is the ``controller.deflection`` section to use.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from awp_console.errors import InputError
from awp_console.experiments.report import Column, Figure, Report, add_output_arguments, finish, positive
from awp_console.experiments.shaping import Move, default_elevation, run_all, start_joints

DEFAULT_POINTS = 8
SETTLE_BEFORE_FIT_S = 0.3  # after the shaped flow is zero: valve spool closed


@dataclass(frozen=True)
class ModalPoint:
    axis: str
    l3_m: float
    omega_id: float
    zeta_id: float
    omega_true: float
    zeta_true: float
    fit_residual_mps2: float
    payload_kg: float = 0.0


def ring_down_moves(machine, axes, l3s, payload_kg: float, record_s: float) -> list[Move]:
    moves = []
    for axis in axes:
        el = default_elevation(axis)  # as in the shaping experiment
        for l3 in l3s:
            start_joints(machine, l3, el)
            moves.append(Move(axis, l3, el, 3.0, payload_kg, "none", after_s=record_s, max_settle_s=0.0))
    return moves


def identify_point(mv: Move, rec) -> ModalPoint:
    """omega, zeta from the accelerometer record of one ring-down (sensor data only)."""
    import numpy as np

    from awp_console.experiments.identify import dominant_component, fit_damped

    t_u = np.asarray(rec.t)
    us = np.abs(np.asarray(rec.u_s))
    after = np.nonzero((t_u >= rec.t_stop) & (us == 0.0))[0]
    if len(after) == 0:
        raise InputError("calibrate: the ring-down's flow never reached zero")
    t0 = t_u[after[0]] + SETTLE_BEFORE_FIT_S
    acc = np.asarray(rec.accel)
    keep = acc[:, 0] >= t0
    fit = fit_damped(acc[keep, 0], dominant_component(acc[keep, 1:]))
    i = min(int(np.searchsorted(t_u, t0)), len(t_u) - 1)
    w, z = (rec.w_lift[i], rec.z_lift[i]) if mv.axis == "lift" else (rec.w_slew[i], rec.z_slew[i])
    return ModalPoint(mv.axis, mv.l3_m, fit.omega_rad_s, fit.zeta, w, z, fit.residual_rms, mv.payload_kg)


@dataclass(frozen=True)
class LengthFit:
    """f_omega(l3), f_zeta(l3): polynomial coefficients in log l3 (highest power first)."""

    omega_coef: tuple[float, ...]
    zeta_coef: tuple[float, ...]

    def omega(self, l3: float) -> float:
        import numpy as np

        return float(np.exp(np.polyval(self.omega_coef, math.log(l3))))

    def zeta(self, l3: float) -> float:
        import numpy as np

        return float(np.exp(np.polyval(self.zeta_coef, math.log(l3))))


def fit_lengths(points: list[ModalPoint]) -> LengthFit:
    import numpy as np

    if len(points) < 2:
        raise InputError(f"calibrate: need ring-downs at >= 2 lengths, got {len(points)}")
    x = np.log([p.l3_m for p in points])
    deg_w = 2 if len(points) >= 4 else 1
    cw = np.polyfit(x, np.log([p.omega_id for p in points]), deg_w)
    cz = np.polyfit(x, np.log([p.zeta_id for p in points]), 1)
    return LengthFit(tuple(float(c) for c in cw), tuple(float(c) for c in cz))


def table_lengths(machine, n: int) -> list[float]:
    lim = machine.limits.joints.l3_m
    return [lim.min + (lim.max - lim.min) * i / (n - 1) for i in range(n)]


def calibration_yaml(fits: dict[str, "LengthFit | dict[float, LengthFit]"], lengths: list[float],
                     note: str) -> str:
    """The calibration file's text (the machine file's ``controller.shaper_calibration_file``).
    ``fits[axis]``: one :class:`LengthFit` (a table over l3 alone) or ``{payload_kg: LengthFit}``
    (a table with a payload axis, one row per payload, payloads in increasing order)."""
    lines = ["# Shaper calibration (eq. 14), written by `awp-console experiment calibrate --write`.",
             f"# {note}", "shaper:"]

    def row(f: LengthFit, name: str) -> str:
        if name == "omega":
            return "[" + ", ".join(f"{f.omega(v):.4f}" for v in lengths) + "]"
        return "[" + ", ".join(f"{f.zeta(v):.5f}" for v in lengths) + "]"

    for axis, f in fits.items():
        lines.append(f"  {axis}:")
        lines.append("    l3_m:        [" + ", ".join(f"{v:.3f}" for v in lengths) + "]")
        if isinstance(f, LengthFit):
            lines.append("    omega_rad_s: " + row(f, "omega"))
            lines.append("    zeta:        " + row(f, "zeta"))
            continue
        kgs = sorted(f)
        lines.append("    payload_kg:  [" + ", ".join(f"{kg:.1f}" for kg in kgs) + "]")
        for key, name, width in (("omega_rad_s", "omega", 13), ("zeta", "zeta", 13)):
            lines.append(f"    {key}:" + " " * (width - len(key) - 1) + "# one row per payload_kg")
            lines.extend(f"      - {row(f[kg], name)}  # {kg:g} kg" for kg in kgs)
    return "\n".join(lines) + "\n"


# -- static deflection survey ----------------------------------------------------------------
@dataclass(frozen=True)
class SagPoint:
    l3_m: float
    elevation_deg: float
    payload_kg: float
    delta_theta2: float  # surveyed sag angle: tip vs FK of the sensor readings, rad
    tip_error_m: float  # |true tip - rigid FK of the readings|


def survey_point(machine, l3: float, elevation_rad: float, payload_kg: float, seconds: float = 0.5) -> SagPoint:
    """Park the twin, average the sensor readings for ``seconds``, survey the tip."""
    from awp_console.control.controller import Controller
    from awp_console.link.twin import TwinLink

    link = TwinLink(machine, initial=start_joints(machine, l3, elevation_rad), payload_kg=payload_kg)
    ctrl = Controller(machine)
    n = max(1, int(seconds * ctrl.rate_hz))
    sums = [0.0, 0.0, 0.0, 0.0]
    for _ in range(n):
        link.advance(ctrl.dt_s)
        _, j = ctrl.measured(link.read_sensors())
        for i, v in enumerate(j):
            sums[i] += v / n
    from awp_console.control.kinematics import Joints

    j = Joints(*sums)
    rigid = ctrl.kin.fk(j)
    tip = link.truth().tip
    # the sag angle: rotate the rigid boom about O1 in its vertical plane onto the true tip
    r_rig = math.hypot(rigid.x, rigid.y) - machine.geometry.L_O0O1_m
    r_tru = math.hypot(tip[0], tip[1]) - machine.geometry.L_O0O1_m
    d = math.atan2(r_rig, rigid.z) - math.atan2(r_tru, tip[2])  # theta2 = -atan2(r, z)
    err = math.dist((rigid.x, rigid.y, rigid.z), tip)
    return SagPoint(l3, math.degrees(elevation_rad), payload_kg, d, err)


def fit_deflection(points: list[SagPoint], tip_mass_kg: float, g: float):
    """(EI, rho, root stiffness) of eq. 10 + root term, least squares on the sag angles.

    delta / (g sin theta2) = m l3^2 / (3 EI) + rho l3^3 / (8 EI) + (m l3 + rho l3^2 / 2) / k
    is linear in p = (1/EI, rho/EI, 1/k, rho/k); solved with the constraint (rho/k) = rho (1/k)
    by a one-parameter search over rho (a few hundred values; the rest is linear)."""
    import numpy as np

    rows, y = [], []
    for p in points:
        s = g * math.sin(math.radians(p.elevation_deg) - 0.5 * math.pi)
        m, l3 = tip_mass_kg + p.payload_kg, p.l3_m
        rows.append((m * l3 * l3 / 3.0 * s, l3 ** 3 / 8.0 * s, m * l3 * s, 0.5 * l3 * l3 * s))
        y.append(p.delta_theta2)
    A, y = np.asarray(rows), np.asarray(y)
    best = None
    for rho in np.linspace(20.0, 400.0, 381):
        X = np.column_stack([A[:, 0] + rho * A[:, 1], A[:, 2] + rho * A[:, 3]])
        coef, *_ = np.linalg.lstsq(X, y, rcond=None)
        if coef[0] <= 0 or coef[1] <= 0:
            continue
        res = float(np.sum((X @ coef - y) ** 2))
        if best is None or res < best[0]:
            best = (res, rho, 1.0 / coef[0], 1.0 / coef[1])
    if best is None:
        raise InputError("calibrate --deflection: no positive EI and root stiffness fit the survey")
    _, rho, ei, k = best
    return float(ei), float(rho), float(k)


def run_deflection(args, machine) -> int:
    from dataclasses import replace

    from awp_console.control.deflection import G, delta_theta2

    lim = machine.limits.joints.l3_m
    l3s = [lim.min + (lim.max - lim.min) * i / 5 for i in range(6)]
    elevations = [math.radians(e) for e in (-10.0, 0.0, 20.0, 40.0, 60.0)]
    pts = [survey_point(machine, l3, el, kg) for kg in (0.0, machine.rated_payload_kg)
           for l3 in l3s for el in elevations]
    est0 = machine.controller.deflection
    ei, rho, k = fit_deflection(pts, est0.tip_mass_kg, G)
    est = replace(est0, EI_Nm2=ei, rho_kg_m=rho, root_stiffness_Nm_rad=k)
    cases = []
    for p in pts:
        th2 = math.radians(p.elevation_deg) - 0.5 * math.pi
        model = delta_theta2(p.l3_m, th2, est, p.payload_kg)
        old = delta_theta2(p.l3_m, th2, est0, p.payload_kg)
        cases.append({"l3_m": p.l3_m, "elevation_deg": p.elevation_deg, "payload_kg": p.payload_kg,
                      "sag_m": -p.delta_theta2 * p.l3_m, "tip_error_m": p.tip_error_m,
                      "fit_residual_m": (model - p.delta_theta2) * p.l3_m,
                      "old_estimate_residual_m": (old - p.delta_theta2) * p.l3_m})
    summary = {"fit": {"EI_Nm2": ei, "rho_kg_m": rho, "tip_mass_kg": est0.tip_mass_kg, "root_stiffness_Nm_rad": k},
               "max_fit_residual_m": max(abs(c["fit_residual_m"]) for c in cases),
               "max_old_estimate_residual_m": max(abs(c["old_estimate_residual_m"]) for c in cases)}
    cols = [Column("l3_m", "l3 m", ".2f"), Column("elevation_deg", "elev deg", ".0f"),
            Column("payload_kg", "load kg", ".0f"), Column("sag_m", "sag m", ".4f"),
            Column("fit_residual_m", "fit res m", ".4f"), Column("old_estimate_residual_m", "old res m", ".4f")]
    rep = Report("calibrate-deflection", "Static sag survey: tip vs the controller's rigid FK, fit of eqs. 9-10 + root",
                 cases, cols, summary=summary,
                 notes=[f"Fitted controller.deflection: EI_Nm2 {ei:.4g}, rho_kg_m {rho:.4g}, "
                        f"tip_mass_kg {est0.tip_mass_kg:g} (data sheet), root_stiffness_Nm_rad {k:.4g}."],
                 figures=[_sag_figure(cases)])
    return finish(args, rep)


def _sag_figure(cases) -> Figure:
    def draw(fig):
        ax = fig.subplots()
        for kg in sorted({c["payload_kg"] for c in cases}):
            for el in sorted({c["elevation_deg"] for c in cases}):
                cs = [c for c in cases if c["payload_kg"] == kg and c["elevation_deg"] == el]
                line, = ax.plot([c["l3_m"] for c in cs], [c["sag_m"] for c in cs], "o", ms=4,
                                label=f"{kg:g} kg, {el:g} deg")
                ax.plot([c["l3_m"] for c in cs], [c["sag_m"] + c["fit_residual_m"] for c in cs], "-",
                        color=line.get_color(), lw=0.8)
        ax.set_xlabel("l3 (m)")
        ax.set_ylabel("surveyed sag (m): points; fitted model: lines")
        ax.legend(fontsize=7, ncol=2)

    return Figure("sag_fit", "Surveyed tip sag and the fitted deflection model", draw)


# -- the experiment ----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--machine", default="awp24", help="machine name or YAML path (default awp24)")
    p.add_argument("--l3", type=float, nargs="+", default=None, metavar="M",
                   help=f"ring-down lengths, m (default {DEFAULT_POINTS} over the telescope's range)")
    p.add_argument("--axis", choices=("lift", "slew", "both"), default="both", help="planes (default both)")
    p.add_argument("--payload-kg", type=float, nargs="+", default=None, metavar="KG",
                   help="basket loads, kg (default: 0 and the rated load); several loads give the "
                        "table a payload axis (one row per load)")
    p.add_argument("--record-s", type=float, default=12.0, help="ring-down record after the stop, s (default 12)")
    p.add_argument("--table-points", type=int, default=DEFAULT_POINTS, help="lengths in the written table (default 8)")
    p.add_argument("--write", metavar="PATH", help="write the calibration table (YAML) here")
    p.add_argument("--deflection", action="store_true",
                   help="instead: the static sag survey and the fit of controller.deflection")
    p.add_argument("--jobs", type=int, default=None, help="worker processes (default: CPU count)")
    add_output_arguments(p)


def run(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine

    machine = load_machine(args.machine)
    if args.deflection:
        return run_deflection(args, machine)
    positive("--record-s", args.record_s)
    if args.table_points < 2:
        raise InputError(f"--table-points {args.table_points} must be >= 2")
    payloads = default_payloads(machine) if args.payload_kg is None else sorted(set(args.payload_kg))
    for kg in payloads:
        if not 0.0 <= kg <= 1.2 * machine.rated_payload_kg:
            raise InputError(f"--payload-kg {kg:g} outside 0 .. {1.2 * machine.rated_payload_kg:g} kg")
    l3s = args.l3 or table_lengths(machine, DEFAULT_POINTS)
    axes = ("lift", "slew") if args.axis == "both" else (args.axis,)
    moves = [mv for kg in payloads for mv in ring_down_moves(machine, axes, l3s, kg, args.record_s)]
    results = run_all(machine, moves, 1.0, args.jobs)
    points = [identify_point(mv, rec) for mv, (rec, _) in zip(moves, results)]
    fits = {axis: {kg: fit_lengths([p for p in points if p.axis == axis and p.payload_kg == kg])
                   for kg in payloads} for axis in axes}
    cases = []
    for p in points:
        f = fits[p.axis][p.payload_kg]
        cases.append({"axis": p.axis, "l3_m": p.l3_m, "payload_kg": p.payload_kg,
                      "omega_id_rad_s": p.omega_id, "zeta_id": p.zeta_id,
                      "omega_true_rad_s": p.omega_true, "zeta_true": p.zeta_true,
                      "omega_err_pct": 100.0 * (p.omega_id / p.omega_true - 1.0),
                      "zeta_err_pct": 100.0 * (p.zeta_id / p.zeta_true - 1.0),
                      "omega_fit_rad_s": f.omega(p.l3_m), "zeta_fit": f.zeta(p.l3_m),
                      "fit_omega_err_pct": 100.0 * (f.omega(p.l3_m) / p.omega_true - 1.0),
                      "fit_zeta_err_pct": 100.0 * (f.zeta(p.l3_m) / p.zeta_true - 1.0),
                      "fit_residual_mps2": p.fit_residual_mps2})
    w_err = max(abs(c["omega_err_pct"]) for c in cases)
    z_err = max(abs(c["zeta_err_pct"]) for c in cases)
    by_payload = {}
    for kg in payloads:
        cs = [c for c in cases if c["payload_kg"] == kg]
        by_payload[f"{kg:g}"] = {"max_omega_err_pct": max(abs(c["omega_err_pct"]) for c in cs),
                                 "max_zeta_err_pct": max(abs(c["zeta_err_pct"]) for c in cs)}
    mid = 0.5 * (l3s[0] + l3s[-1]) if len(l3s) > 1 else l3s[0]
    shift = {a: 100.0 * (1.0 - fits[a][payloads[-1]].omega(mid) / fits[a][payloads[0]].omega(mid))
             for a in axes} if len(payloads) > 1 else {}
    summary = {"payload_kg": payloads,
               "max_omega_err_pct": w_err, "max_zeta_err_pct": z_err,
               "omega_within_3pct": w_err <= 3.0, "zeta_within_20pct": z_err <= 20.0,
               "fits": {a: {"payload_kg": payloads,
                            "log_omega_coef": [fits[a][kg].omega_coef for kg in payloads],
                            "log_zeta_coef": [fits[a][kg].zeta_coef for kg in payloads]} for a in axes},
               "by_payload": by_payload,
               "omega_payload_shift_pct": shift, "omega_payload_shift_at_l3_m": mid}
    lengths = table_lengths(machine, args.table_points)
    if args.write:
        table_fits = {a: (fits[a] if len(payloads) > 1 else fits[a][payloads[0]]) for a in axes}
        loads = ", ".join(f"{kg:g}" for kg in payloads)
        text = calibration_yaml(table_fits, lengths, f"machine {machine.name}, ring-downs at {len(l3s)} lengths, "
                                                     f"payload {loads} kg, boom about horizontal")
        try:
            with open(args.write, "w") as fh:
                fh.write(text)
        except OSError as e:
            raise InputError(f"--write {args.write}: {e.strerror}") from None
        summary["written"] = args.write
    cols = [Column("axis", "axis"), Column("l3_m", "l3 m", ".2f"), Column("payload_kg", "load kg", ".0f"),
            Column("omega_id_rad_s", "omega id", ".3f"),
            Column("omega_true_rad_s", "omega twin", ".3f"), Column("omega_err_pct", "err %", "+.2f"),
            Column("zeta_id", "zeta id", ".4f"), Column("zeta_true", "zeta twin", ".4f"),
            Column("zeta_err_pct", "err %", "+.1f"), Column("fit_omega_err_pct", "fit w %", "+.2f"),
            Column("fit_zeta_err_pct", "fit z %", "+.1f")]
    rep = Report("calibrate", "Shaper calibration from the tip accelerometer (paper Figs. 5-6)", cases, cols,
                 summary=summary, figures=[_fit_figure(points, fits, machine)],
                 notes=["omega, zeta identified from the accelerometer samples alone (damped-sinusoid "
                        "least squares on the record's dominant direction); 'twin' is the plant's modal "
                        "truth at the same pose, shown only as the check. fit: the smooth f(l3) per "
                        "payload written to the calibration table (one row per payload)."])
    return finish(args, rep)


def default_payloads(machine) -> list[float]:
    """The default calibration loads: an empty and a rated basket."""
    return [0.0, float(machine.rated_payload_kg)]


def _fit_figure(points, fits, machine) -> Figure:
    def draw(fig):
        import numpy as np

        ax_w, ax_z = fig.subplots(1, 2)
        lim = machine.limits.joints.l3_m
        xs = np.linspace(lim.min, lim.max, 100)
        for axis, kg, f in ((a, kg, f) for a, by_kg in fits.items() for kg, f in by_kg.items()):
            ps = [p for p in points if p.axis == axis and p.payload_kg == kg]
            name = f"{axis} {kg:g} kg"
            line, = ax_w.plot([p.l3_m for p in ps], [p.omega_id for p in ps], "o", label=f"{name}: identified")
            ax_w.plot([p.l3_m for p in ps], [p.omega_true for p in ps], "x", color=line.get_color(), label=f"{name}: twin")
            ax_w.plot(xs, [f.omega(x) for x in xs], "-", color=line.get_color(), lw=1, label=f"{name}: fit")
            ax_z.plot([p.l3_m for p in ps], [p.zeta_id for p in ps], "o", color=line.get_color())
            ax_z.plot([p.l3_m for p in ps], [p.zeta_true for p in ps], "x", color=line.get_color())
            ax_z.plot(xs, [f.zeta(x) for x in xs], "-", color=line.get_color(), lw=1)
        ax_w.set_xlabel("l3 (m)")
        ax_w.set_ylabel("omega_n (rad/s)")
        ax_z.set_xlabel("l3 (m)")
        ax_z.set_ylabel("zeta")
        ax_w.legend(fontsize=7)

    return Figure("calibration", "Calibration points and the fitted f_omega(l3), f_zeta(l3) per payload", draw,
                  size=(10, 4.5))
