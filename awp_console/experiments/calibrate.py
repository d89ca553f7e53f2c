"""Shaper calibration from the tip accelerometer (paper Figs. 5-6), and the static sag survey.

Modal calibration (the default): a ring-down at every point of a grid of boom length
(``--l3``, default 8 lengths over the telescope's range), boom elevation (``--elevation-deg``,
default -10 .. 75 deg in 15 deg steps) and basket load (``--payload-kg``, default empty,
half and rated), per plane: full valve flow on the axis for ``--move-s`` and the controller's stop ramp
(open loop, straight to the valves: a lift ring-down is placed so the boom stops at the grid's
elevation), then ``--record-s`` of free decay. omega_n and zeta are identified from the
accelerometer samples alone (:func:`awp_console.control.identify.fit_damped`, a damped-sinusoid
least-squares fit, unbiased where half-power bandwidth is not), on the record's dominant
direction, after :func:`awp_console.control.accel.tip_accel_world_array` has turned the
sensor's specific force (basket frame, gravity in) into the tip's motion with the measured
basket yaw. Smooth fits over l3 (eq. 14's f_omega, f_zeta), one per payload and elevation:

    log omega = c0 + c1 log l3 + c2 (log l3)^2 + c3 (log l3)^3    log zeta = d0 + d1 log l3

(the cubic term with 6 lengths or more, the quadratic with 4 or more).

``--write PATH`` writes them, sampled at ``--table-points`` lengths, as the controller's
calibration file (``shaper:`` with ``lift`` and ``slew`` tables) that the machine file points to
with ``controller.shaper_calibration_file``: with several payloads and elevations each table
has a payload axis and an elevation axis (``payload_kg: [...]``, ``elevation_deg: [...]``; one
block of rows per payload, one row per elevation), interpolated trilinearly by the controller
with its measured l3 and theta2 and its load-cell payload. The twin's modal truth is shown
beside each point (the check; a real machine has none).

Ring-downs are independent: they run in worker processes, one per CPU.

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
from typing import TYPE_CHECKING, Any, TypeAlias

from awp_console.errors import InputError
from awp_console.experiments.pool import add_jobs_argument, check_jobs, pool_map
from awp_console.experiments.report import Column, Figure, Report, add_output_arguments, finish, positive
from awp_console.experiments.shaping import kinematics_of, lift_sweep_rad, start_joints

if TYPE_CHECKING:
    import numpy as np

    from awp_console.config.awp import AwpMachine

DEFAULT_POINTS = 8  # ring-down lengths
DEFAULT_TABLE_POINTS = 24  # lengths in the written table: linear between them is within 0.15 % of the curve
DEFAULT_ELEVATIONS_DEG = (-10.0, 0.0, 15.0, 30.0, 45.0, 60.0, 75.0)
SETTLE_BEFORE_FIT_S = 0.3  # after the valve demand is zero: spool closed
REST_S = 0.2  # at rest before the move
READ_S = 0.01  # the ECU's read period
LIFT_READING, YAW_READING = 1, 3  # the twin's reading groups (AwpPlant.reading_value): lift laser, yaw encoder


@dataclass(frozen=True)
class RingDown:
    """One ring-down: full flow on ``axis`` for ``move_s``, the stop ramp, ``record_s`` of decay."""

    axis: str  # "lift" | "slew"
    l3_m: float
    elevation_deg: float  # where the boom stops (a lift ring-down starts below it)
    payload_kg: float
    move_s: float = 0.5
    record_s: float = 4.0
    theta5_deg: float = 0.0  # the basket's yaw on the boom (the sensor turns with it)


@dataclass
class RingDownRecord:
    t: np.ndarray  # accelerometer sample times, s
    accel: np.ndarray  # (n, 3) what the sensor reports: specific force, basket frame, m/s^2
    theta5: np.ndarray  # the measured basket yaw at each sample, rad
    t_zero: float  # valve demand zero from here
    elevation_stop_deg: float  # measured (lift laser) at the start of the fit
    omega_true: float  # the twin's mode of the plane at the start of the fit (the check)
    zeta_true: float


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
    elevation_deg: float = 0.0
    elevation_stop_deg: float = 0.0


def ring_down_start(machine: AwpMachine, rd: RingDown):
    """Start joints: the lift ring-down begins its sweep below ``rd.elevation_deg``."""
    el = math.radians(rd.elevation_deg)
    if rd.axis == "lift":
        ramp = machine.controller.safety.stop_ramp_s
        t = rd.move_s + 0.5 * ramp
        sweep = lift_sweep_rad(machine, el - lift_sweep_rad(machine, el, t), t)
        el -= sweep
    return start_joints(machine, rd.l3_m, el)._replace(theta5=math.radians(rd.theta5_deg))


def sample_rows(samples: list) -> np.ndarray:
    """The (n, 4) array of n accelerometer samples (t_s, ax, ay, az): ``np.asarray(samples)``'s
    values, from the flat run of floats (numpy reads a list of tuples several times slower)."""
    import itertools

    import numpy as np

    flat = np.fromiter(itertools.chain.from_iterable(samples), dtype=float, count=4 * len(samples))
    return flat.reshape(-1, 4)


def run_ring_down(job) -> RingDownRecord:
    """One ring-down on a fresh twin, open loop through the valve demands (a worker's job)."""
    import numpy as np

    from awp_console.link.twin import TwinLink
    from awp_console.signals import ValveDemands

    machine, rd = job
    kin = kinematics_of(machine)
    link = TwinLink(machine, initial=ring_down_start(machine, rd), payload_kg=rd.payload_kg)
    plant = link.plant
    hw = machine.hardware.valves
    q = hw.lift.max_flow_m3s if rd.axis == "lift" else hw.slew.max_flow_m3s
    c = machine.controller
    n_ramp = max(1, round(c.safety.stop_ramp_s / READ_S))
    n_rest, n_move = round(REST_S / READ_S), round(rd.move_s / READ_S)
    n_all = n_rest + n_move + n_ramp + round(rd.record_s / READ_S)
    samples: list = []  # the AccelSamples (t_s, ax, ay, az) as they arrive
    th5: list[float] = []
    t_zero = math.nan
    fit_from = math.inf
    el_stop = w_true = z_true = math.nan
    f_sent = None  # the plant holds its demands: sent again only when they change (same flows)
    for k in range(n_all):
        if k < n_rest:
            f = 0.0
        elif k < n_rest + n_move:
            f = 1.0
        else:
            f = max(0.0, 1.0 - (k - n_rest - n_move + 1) / n_ramp)  # the controller's stop ramp
        if f == 0.0 and k >= n_rest and t_zero != t_zero:
            t_zero = link.time_s
            fit_from = t_zero + SETTLE_BEFORE_FIT_S
        if f != f_sent:
            link.send_demands(ValveDemands(lift_m3s=q * f) if rd.axis == "lift" else ValveDemands(slew_m3s=q * f))
            f_sent = f
        link.advance(READ_S)
        # what read_sensors() would show of the frame (no faults on a fresh twin), not the frame
        acc = plant.accel_due()
        if acc:
            samples.extend(acc)
            th5.extend([plant.reading_value(YAW_READING)] * len(acc))
        if el_stop != el_stop and link.time_s >= fit_from:
            tr = link.truth()
            el_stop = math.degrees(kin.theta2_from_l_ab(plant.reading_value(LIFT_READING), clip=True)) + 90.0
            w_true, z_true = (tr.omega_lift, tr.zeta_lift) if rd.axis == "lift" else (tr.omega_slew, tr.zeta_slew)
    rows = sample_rows(samples)
    return RingDownRecord(rows[:, 0].copy(), rows[:, 1:].copy(), np.asarray(th5), t_zero, el_stop, w_true, z_true)


def identify_point(rd: RingDown, rec: RingDownRecord) -> ModalPoint:
    """omega, zeta from the accelerometer record of one ring-down (sensor data only)."""

    from awp_console.control.mode_tracker import fit_plane  # the console's live tracker fits the same way

    if rec.t_zero != rec.t_zero:
        raise InputError("calibrate: the ring-down's flow never reached zero")
    keep = rec.t >= rec.t_zero + SETTLE_BEFORE_FIT_S
    fit = fit_plane(rec.t[keep], rec.accel[keep], rec.theta5[keep], rd.axis)
    return ModalPoint(
        rd.axis,
        rd.l3_m,
        fit.omega_rad_s,
        fit.zeta,
        rec.omega_true,
        rec.zeta_true,
        fit.residual_rms,
        rd.payload_kg,
        rd.elevation_deg,
        rec.elevation_stop_deg,
    )


def warm_ring_down(machine: AwpMachine) -> None:
    """What every ring-down and its fit read, built once before the workers start (the pool's
    ``warm``): the modal table, the compiled step loaded for a twin's arrays (one twin made),
    the fit's scipy modules. No shaper: a ring-down runs open loop."""
    from awp_console.control import mode_tracker  # noqa: F401  (imports scipy's optimize and signal, ~1 s)
    from awp_console.link.twin import TwinLink
    from awp_console.sim.modal_table import modal_table

    modal_table(machine)
    TwinLink(machine)


def run_ring_downs(machine: AwpMachine, cases: list[RingDown], jobs: int | None = None) -> list[RingDownRecord]:
    """Every ring-down, in order, in worker processes (identical to a serial run)."""
    return pool_map(run_ring_down, [(machine, rd) for rd in cases], machine, jobs, warm_ring_down)


def ring_down_point(job) -> ModalPoint:
    """One ring-down and its identification (a worker's job: the record stays in the worker)."""
    return identify_point(job[1], run_ring_down(job))


def identify_ring_downs(machine: AwpMachine, cases: list[RingDown], jobs: int | None = None) -> list[ModalPoint]:
    """Every ring-down identified, in order, in worker processes (identical to a serial run of
    :func:`run_ring_down` and :func:`identify_point`): the fits run in the workers, too."""
    return pool_map(ring_down_point, [(machine, rd) for rd in cases], machine, jobs, warm_ring_down)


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
    deg_w = 3 if len(points) >= 6 else 2 if len(points) >= 4 else 1  # cubic: 0.14 % at 8 lengths, quadratic 0.54 %
    cw = np.polyfit(x, np.log([p.omega_id for p in points]), deg_w)
    cz = np.polyfit(x, np.log([p.zeta_id for p in points]), 1)
    return LengthFit(tuple(float(c) for c in cw), tuple(float(c) for c in cz))


def table_lengths(machine: AwpMachine, n: int) -> list[float]:
    lim = machine.limits.joints.l3_m
    return [lim.min + (lim.max - lim.min) * i / (n - 1) for i in range(n)]


Fits: TypeAlias = "LengthFit | dict[float, LengthFit] | dict[float, dict[float, LengthFit]]"


def _one_fit(f: LengthFit | dict[float, LengthFit]) -> LengthFit:
    if not isinstance(f, LengthFit):
        raise InputError("calibrate: payload rows mix l3 fits with per-elevation fits")
    return f


def _per_elevation(f: LengthFit | dict[float, LengthFit]) -> dict[float, LengthFit]:
    if isinstance(f, LengthFit):
        raise InputError("calibrate: payload rows mix per-elevation fits with l3 fits")
    return f


def calibration_yaml(fits: dict[str, Fits], lengths: list[float], note: str) -> str:
    """The calibration file's text (the machine file's ``controller.shaper_calibration_file``).
    ``fits[axis]``: one :class:`LengthFit` (a table over l3 alone), ``{payload_kg: LengthFit}``
    (a payload axis, one row per payload) or ``{payload_kg: {elevation_deg: LengthFit}}`` (a
    payload and an elevation axis: one block of rows per payload, one row per elevation; every
    payload with the same elevations). Axes in increasing order."""
    lines = [
        "# Shaper calibration (eq. 14), written by `awp-console experiment calibrate --write`.",
        f"# {note}",
        "shaper:",
    ]

    def row(f: LengthFit, name: str) -> str:
        if name == "omega":
            return "[" + ", ".join(f"{f.omega(v):.4f}" for v in lengths) + "]"
        return "[" + ", ".join(f"{f.zeta(v):.5f}" for v in lengths) + "]"

    for axis, f in fits.items():
        lines.append(f"  {axis}:")
        lines.append("    l3_m:          [" + ", ".join(f"{v:.3f}" for v in lengths) + "]")
        if isinstance(f, LengthFit):
            lines.append("    omega_rad_s:   " + row(f, "omega"))
            lines.append("    zeta:          " + row(f, "zeta"))
            continue
        kgs = sorted(f)
        lines.append("    payload_kg:    [" + ", ".join(f"{kg:.1f}" for kg in kgs) + "]")
        first = f[kgs[0]]
        if isinstance(first, LengthFit):
            for key, name in (("omega_rad_s", "omega"), ("zeta", "zeta")):
                lines.append(f"    {key}:" + " " * (14 - len(key)) + "# one row per payload_kg")
                lines.extend(f"      - {row(_one_fit(f[kg]), name)}  # {kg:g} kg" for kg in kgs)
            continue
        per_kg = {kg: _per_elevation(f[kg]) for kg in kgs}
        els = sorted(first)
        for kg in kgs:
            if sorted(per_kg[kg]) != els:
                raise InputError(f"calibrate: payload {kg:g} kg has other elevations than {kgs[0]:g} kg")
        lines.append("    elevation_deg: [" + ", ".join(f"{e:.1f}" for e in els) + "]")
        for key, name in (("omega_rad_s", "omega"), ("zeta", "zeta")):
            lines.append(f"    {key}:" + " " * (14 - len(key)) + "# per payload_kg, one row per elevation_deg")
            for kg in kgs:
                lines.append(f"      - # {kg:g} kg")
                lines.extend(f"        - {row(per_kg[kg][e], name)}  # {e:g} deg" for e in els)
    return "\n".join(lines) + "\n"


# -- static deflection survey ----------------------------------------------------------------
@dataclass(frozen=True)
class SagPoint:
    l3_m: float
    elevation_deg: float
    payload_kg: float
    delta_theta2: float  # surveyed sag angle: tip vs FK of the sensor readings, rad
    tip_error_m: float  # |true tip - rigid FK of the readings|


def survey_point(
    machine: AwpMachine, l3: float, elevation_rad: float, payload_kg: float, seconds: float = 0.5
) -> SagPoint:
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
        rows.append((m * l3 * l3 / 3.0 * s, l3**3 / 8.0 * s, m * l3 * s, 0.5 * l3 * l3 * s))
        y.append(p.delta_theta2)
    A, Y = np.asarray(rows), np.asarray(y)
    best = None
    for rho in np.linspace(20.0, 400.0, 381):
        X = np.column_stack([A[:, 0] + rho * A[:, 1], A[:, 2] + rho * A[:, 3]])
        coef, *_ = np.linalg.lstsq(X, Y, rcond=None)
        if coef[0] <= 0 or coef[1] <= 0:
            continue
        res = float(np.sum((X @ coef - Y) ** 2))
        if best is None or res < best[0]:
            best = (res, rho, 1.0 / coef[0], 1.0 / coef[1])
    if best is None:
        raise InputError("calibrate --deflection: no positive EI and root stiffness fit the survey")
    _, rho, ei, k = best
    return float(ei), float(rho), float(k)


def run_deflection(args: argparse.Namespace, machine: AwpMachine) -> int:
    from dataclasses import replace

    from awp_console.control.deflection import G, delta_theta2

    lim = machine.limits.joints.l3_m
    l3s = [lim.min + (lim.max - lim.min) * i / 5 for i in range(6)]
    elevations = [math.radians(e) for e in (-10.0, 0.0, 20.0, 40.0, 60.0)]
    pts = [
        survey_point(machine, l3, el, kg) for kg in (0.0, machine.rated_payload_kg) for l3 in l3s for el in elevations
    ]
    est0 = machine.controller.deflection
    ei, rho, k = fit_deflection(pts, est0.tip_mass_kg, G)
    est = replace(est0, EI_Nm2=ei, rho_kg_m=rho, root_stiffness_Nm_rad=k)
    cases = []
    for p in pts:
        th2 = math.radians(p.elevation_deg) - 0.5 * math.pi
        model = delta_theta2(p.l3_m, th2, est, p.payload_kg)
        old = delta_theta2(p.l3_m, th2, est0, p.payload_kg)
        cases.append(
            {
                "l3_m": p.l3_m,
                "elevation_deg": p.elevation_deg,
                "payload_kg": p.payload_kg,
                "sag_m": -p.delta_theta2 * p.l3_m,
                "tip_error_m": p.tip_error_m,
                "fit_residual_m": (model - p.delta_theta2) * p.l3_m,
                "old_estimate_residual_m": (old - p.delta_theta2) * p.l3_m,
            }
        )
    summary = {
        "fit": {"EI_Nm2": ei, "rho_kg_m": rho, "tip_mass_kg": est0.tip_mass_kg, "root_stiffness_Nm_rad": k},
        "max_fit_residual_m": max(abs(c["fit_residual_m"]) for c in cases),
        "max_old_estimate_residual_m": max(abs(c["old_estimate_residual_m"]) for c in cases),
    }
    cols = [
        Column("l3_m", "l3 m", ".2f"),
        Column("elevation_deg", "elev deg", ".0f"),
        Column("payload_kg", "load kg", ".0f"),
        Column("sag_m", "sag m", ".4f"),
        Column("fit_residual_m", "fit res m", ".4f"),
        Column("old_estimate_residual_m", "old res m", ".4f"),
    ]
    rep = Report(
        "calibrate-deflection",
        "Static sag survey: tip vs the controller's rigid FK, fit of eqs. 9-10 + root",
        cases,
        cols,
        summary=summary,
        notes=[
            f"Fitted controller.deflection: EI_Nm2 {ei:.4g}, rho_kg_m {rho:.4g}, "
            f"tip_mass_kg {est0.tip_mass_kg:g} (data sheet), root_stiffness_Nm_rad {k:.4g}."
        ],
        figures=[_sag_figure(cases)],
    )
    return finish(args, rep)


def _sag_figure(cases) -> Figure:
    def draw(fig):
        ax = fig.subplots()
        for kg in sorted({c["payload_kg"] for c in cases}):
            for el in sorted({c["elevation_deg"] for c in cases}):
                cs = [c for c in cases if c["payload_kg"] == kg and c["elevation_deg"] == el]
                (line,) = ax.plot(
                    [c["l3_m"] for c in cs], [c["sag_m"] for c in cs], "o", ms=4, label=f"{kg:g} kg, {el:g} deg"
                )
                ax.plot(
                    [c["l3_m"] for c in cs],
                    [c["sag_m"] + c["fit_residual_m"] for c in cs],
                    "-",
                    color=line.get_color(),
                    lw=0.8,
                )
        ax.set_xlabel("l3 (m)")
        ax.set_ylabel("surveyed sag (m): points; fitted model: lines")
        ax.legend(fontsize=7, ncol=2)

    return Figure("sag_fit", "Surveyed tip sag and the fitted deflection model", draw)


# -- the experiment ----------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--machine", default="awp24", help="machine name or YAML path (default awp24)")
    p.add_argument(
        "--l3",
        type=float,
        nargs="+",
        default=None,
        metavar="M",
        help=f"ring-down lengths, m (default {DEFAULT_POINTS} over the telescope's range)",
    )
    p.add_argument(
        "--elevation-deg",
        type=float,
        nargs="+",
        default=None,
        metavar="A",
        help="elevations where the boom stops, deg (default "
        + " ".join(f"{e:g}" for e in DEFAULT_ELEVATIONS_DEG)
        + "); two or more give the table an elevation axis",
    )
    p.add_argument("--axis", choices=("lift", "slew", "both"), default="both", help="planes (default both)")
    p.add_argument(
        "--payload-kg",
        type=float,
        nargs="+",
        default=None,
        metavar="KG",
        help="basket loads, kg (default: 0, half and the rated load); several loads give the "
        "table a payload axis (one block of rows per load)",
    )
    p.add_argument("--move-s", type=float, default=0.5, help="full flow before the stop ramp, s (default 0.5)")
    p.add_argument("--record-s", type=float, default=4.0, help="ring-down record after the stop, s (default 4)")
    p.add_argument(
        "--table-points",
        type=int,
        default=DEFAULT_TABLE_POINTS,
        help=f"lengths in the written table (default {DEFAULT_TABLE_POINTS})",
    )
    p.add_argument("--write", metavar="PATH", help="write the calibration table (YAML) here")
    p.add_argument(
        "--deflection", action="store_true", help="instead: the static sag survey and the fit of controller.deflection"
    )
    add_jobs_argument(p)
    add_output_arguments(p)


def plan(args, machine: AwpMachine) -> list[RingDown]:
    """The ring-downs of the grid, every argument checked before any run."""
    positive("--record-s", args.record_s)
    positive("--move-s", args.move_s)
    if args.record_s < 2.0:
        raise InputError(f"--record-s {args.record_s:g} must be >= 2 s (the fit needs a few periods)")
    if args.table_points < 2:
        raise InputError(f"--table-points {args.table_points} must be >= 2")
    check_jobs(args.jobs)
    payloads = default_payloads(machine) if args.payload_kg is None else sorted(set(args.payload_kg))
    for kg in payloads:
        if not 0.0 <= kg <= 1.2 * machine.rated_payload_kg:
            raise InputError(f"--payload-kg {kg:g} outside 0 .. {1.2 * machine.rated_payload_kg:g} kg")
    elevations = list(DEFAULT_ELEVATIONS_DEG) if args.elevation_deg is None else sorted(set(args.elevation_deg))
    lim = machine.limits.joints.theta2_deg
    for e in elevations:
        if not (math.isfinite(e) and lim.min + 90.0 <= e <= lim.max + 90.0):
            raise InputError(
                f"--elevation-deg {e:g} outside the boom's elevation range {lim.min + 90.0:g} .. {lim.max + 90.0:g} deg"
            )
    l3s = sorted(set(args.l3)) if args.l3 else table_lengths(machine, DEFAULT_POINTS)
    if len(l3s) < 2:
        raise InputError(f"--l3: need ring-downs at >= 2 lengths, got {len(l3s)}")
    axes = ("lift", "slew") if args.axis == "both" else (args.axis,)
    cases = [
        RingDown(axis, l3, e, kg, args.move_s, args.record_s)
        for axis in axes
        for kg in payloads
        for e in elevations
        for l3 in l3s
    ]
    for rd in cases:
        try:
            ring_down_start(machine, rd)
        except InputError as err:
            raise InputError(
                f"calibrate: {rd.axis} ring-down at --elevation-deg {rd.elevation_deg:g}: "
                f"the boom would start outside its range ({err})"
            ) from None
    return cases


def run(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine

    machine = load_machine(args.machine)
    if args.deflection:
        return run_deflection(args, machine)
    grid = plan(args, machine)
    points = identify_ring_downs(machine, grid, args.jobs)
    axes = sorted({p.axis for p in points}, key=("lift", "slew").index)
    payloads = sorted({p.payload_kg for p in points})
    elevations = sorted({p.elevation_deg for p in points})
    fits = {
        a: {
            kg: {
                e: fit_lengths([p for p in points if (p.axis, p.payload_kg, p.elevation_deg) == (a, kg, e)])
                for e in elevations
            }
            for kg in payloads
        }
        for a in axes
    }
    cases: list[dict[str, Any]] = []
    for p in points:
        f = fits[p.axis][p.payload_kg][p.elevation_deg]
        cases.append(
            {
                "axis": p.axis,
                "l3_m": p.l3_m,
                "elevation_deg": p.elevation_deg,
                "elevation_stop_deg": p.elevation_stop_deg,
                "payload_kg": p.payload_kg,
                "omega_id_rad_s": p.omega_id,
                "zeta_id": p.zeta_id,
                "omega_true_rad_s": p.omega_true,
                "zeta_true": p.zeta_true,
                "omega_err_pct": 100.0 * (p.omega_id / p.omega_true - 1.0),
                "zeta_err_pct": 100.0 * (p.zeta_id / p.zeta_true - 1.0),
                "omega_fit_rad_s": f.omega(p.l3_m),
                "zeta_fit": f.zeta(p.l3_m),
                "fit_omega_err_pct": 100.0 * (f.omega(p.l3_m) / p.omega_true - 1.0),
                "fit_zeta_err_pct": 100.0 * (f.zeta(p.l3_m) / p.zeta_true - 1.0),
                "fit_residual_mps2": p.fit_residual_mps2,
            }
        )
    w_err = max(abs(c["omega_err_pct"]) for c in cases)
    z_err = max(abs(c["zeta_err_pct"]) for c in cases)
    by_payload: dict[str, dict[str, float]] = {}
    for kg in payloads:
        cs = [c for c in cases if c["payload_kg"] == kg]
        by_payload[f"{kg:g}"] = {
            "max_omega_err_pct": max(abs(c["omega_err_pct"]) for c in cs),
            "max_zeta_err_pct": max(abs(c["zeta_err_pct"]) for c in cs),
        }
    by_elevation: dict[str, dict[str, float]] = {}
    for e in elevations:
        cs = [c for c in cases if c["elevation_deg"] == e]
        by_elevation[f"{e:g}"] = {
            "max_omega_err_pct": max(abs(c["omega_err_pct"]) for c in cs),
            "max_fit_omega_err_pct": max(abs(c["fit_omega_err_pct"]) for c in cs),
        }
    l3s = sorted({p.l3_m for p in points})
    mid = 0.5 * (l3s[0] + l3s[-1])
    e0 = min(elevations, key=abs)
    shift = (
        {a: 100.0 * (1.0 - fits[a][payloads[-1]][e0].omega(mid) / fits[a][payloads[0]][e0].omega(mid)) for a in axes}
        if len(payloads) > 1
        else {}
    )
    el_shift = {
        a: 100.0
        * (1.0 - fits[a][payloads[-1]][elevations[-1]].omega(mid) / fits[a][payloads[-1]][elevations[0]].omega(mid))
        for a in axes
    }
    summary = {
        "payload_kg": payloads,
        "elevation_deg": elevations,
        "ring_downs": len(points),
        "max_omega_err_pct": w_err,
        "max_zeta_err_pct": z_err,
        "max_fit_omega_err_pct": max(abs(c["fit_omega_err_pct"]) for c in cases),
        "omega_within_3pct": w_err <= 3.0,
        "zeta_within_20pct": z_err <= 20.0,
        "fits": {
            a: {
                "payload_kg": payloads,
                "elevation_deg": e0,  # the slice nearest horizontal
                "log_omega_coef": [fits[a][kg][e0].omega_coef for kg in payloads],
                "log_zeta_coef": [fits[a][kg][e0].zeta_coef for kg in payloads],
                "log_omega_coef_by_elevation": [[fits[a][kg][e].omega_coef for e in elevations] for kg in payloads],
                "log_zeta_coef_by_elevation": [[fits[a][kg][e].zeta_coef for e in elevations] for kg in payloads],
            }
            for a in axes
        },
        "by_payload": by_payload,
        "by_elevation": by_elevation,
        "omega_payload_shift_pct": shift,
        "omega_payload_shift_at_l3_m": mid,
        "omega_elevation_shift_pct": el_shift,
        "omega_elevation_shift_between_deg": [elevations[0], elevations[-1]],
    }
    lengths = table_lengths(machine, args.table_points)
    if args.write:
        table_fits = {a: _table_fits(fits[a], payloads, elevations) for a in axes}
        loads = ", ".join(f"{kg:g}" for kg in payloads)
        els = ", ".join(f"{e:g}" for e in elevations)
        text = calibration_yaml(
            table_fits,
            lengths,
            f"machine {machine.name}, ring-downs at {len(l3s)} lengths, elevations {els} deg, payload {loads} kg",
        )
        try:
            with open(args.write, "w") as fh:
                fh.write(text)
        except OSError as e:
            raise InputError(f"--write {args.write}: {e.strerror}") from None
        summary["written"] = args.write
    cols = [
        Column("axis", "axis"),
        Column("l3_m", "l3 m", ".2f"),
        Column("elevation_deg", "elev", ".0f"),
        Column("payload_kg", "load kg", ".0f"),
        Column("omega_id_rad_s", "omega id", ".3f"),
        Column("omega_true_rad_s", "omega twin", ".3f"),
        Column("omega_err_pct", "err %", "+.2f"),
        Column("zeta_id", "zeta id", ".4f"),
        Column("zeta_true", "zeta twin", ".4f"),
        Column("zeta_err_pct", "err %", "+.1f"),
        Column("fit_omega_err_pct", "fit w %", "+.2f"),
        Column("fit_zeta_err_pct", "fit z %", "+.1f"),
    ]
    rep = Report(
        "calibrate",
        "Shaper calibration from the tip accelerometer (paper Figs. 5-6)",
        cases,
        cols,
        summary=summary,
        figures=[_fit_figure(points, fits, machine)],
        notes=[
            "omega, zeta identified from the accelerometer samples alone (specific force in the "
            "basket frame, gravity removed and turned by the measured basket yaw; damped-sinusoid "
            "least squares on the record's dominant direction); 'twin' is the plant's modal "
            "truth at the same pose, shown only as the check. fit: the smooth f(l3) per "
            "payload and elevation written to the calibration table."
        ],
    )
    return finish(args, rep)


def _table_fits(fits_axis, payloads, elevations):
    """The shape calibration_yaml wants: axes of one point are dropped."""
    if len(elevations) == 1:
        by_kg = {kg: fits_axis[kg][elevations[0]] for kg in payloads}
        return by_kg[payloads[0]] if len(payloads) == 1 else by_kg
    if len(payloads) == 1:
        raise InputError(
            "calibrate --write: a table with an elevation axis needs a payload axis too "
            "(give --payload-kg two loads or more, or one --elevation-deg)"
        )
    return {kg: fits_axis[kg] for kg in payloads}


def default_payloads(machine: AwpMachine) -> list[float]:
    """The default calibration loads: an empty, a half-rated and a rated basket (omega is
    curved in the load, about 1/sqrt(m0 + m): with only the two ends, linear interpolation is
    1.3-1.6 % off at half load)."""
    rated = float(machine.rated_payload_kg)
    return [0.0, 0.5 * rated, rated]


def _fit_figure(points, fits, machine: AwpMachine) -> Figure:
    """omega and zeta over l3 per plane (panels) for each payload and elevation (lines)."""

    def draw(fig):
        import numpy as np

        axes = fig.subplots(2, 2, squeeze=False)
        lim = machine.limits.joints.l3_m
        xs = np.linspace(lim.min, lim.max, 100)
        for col, (axis, by_kg) in enumerate(fits.items()):
            ax_w, ax_z = axes[0][col % 2], axes[1][col % 2]
            for kg, by_el in by_kg.items():
                for el, f in by_el.items():
                    ps = [p for p in points if (p.axis, p.payload_kg, p.elevation_deg) == (axis, kg, el)]
                    (line,) = ax_w.plot(
                        [p.l3_m for p in ps], [p.omega_id for p in ps], "o", ms=3, label=f"{kg:g} kg, {el:g} deg"
                    )
                    ax_w.plot([p.l3_m for p in ps], [p.omega_true for p in ps], "x", ms=3, color=line.get_color())
                    ax_w.plot(xs, [f.omega(x) for x in xs], "-", color=line.get_color(), lw=0.8)
                    ax_z.plot([p.l3_m for p in ps], [p.zeta_id for p in ps], "o", ms=3, color=line.get_color())
                    ax_z.plot(xs, [f.zeta(x) for x in xs], "-", color=line.get_color(), lw=0.8)
            ax_w.set_title(f"{axis} plane: o identified, x twin, - fit")
            ax_w.set_ylabel("omega_n (rad/s)")
            ax_z.set_xlabel("l3 (m)")
            ax_z.set_ylabel("zeta")
            ax_w.legend(fontsize=6, ncol=2)

    return Figure(
        "calibration",
        "Calibration points and the fitted f_omega(l3), f_zeta(l3) per payload and elevation",
        draw,
        size=(12, 8),
    )
