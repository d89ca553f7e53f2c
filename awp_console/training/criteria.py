"""The exercises' metrics as pure functions of a trace (:mod:`.trace`) and the exercise.

``metrics(exercise, trace, building)`` returns the task's metrics (the names and units of
``TASK_METRICS`` in awp_console/config/exercise.py); ``complete(exercise, trace, building)`` says
whether the task is done before its time limit (targets reached, edge followed). The edge task's
score is the console's own (:class:`awp_console.training.scenarios.EdgeFollow`), fed from the trace.
"""

from __future__ import annotations

import math

import numpy as np

from awp_console.config.exercise import TASK_METRICS, Exercise
from awp_console.training.scenarios import EdgeFollow
from awp_console.training.trace import Trace

NAN = float("nan")
RESIDUAL_DELAY_S = 0.5  # smooth: the residual window starts this long after the last lift input
RESIDUAL_WINDOW_S = 5.0  # and lasts this long


def _duration(t: np.ndarray) -> float:
    return float(t[-1] - t[0]) if len(t) else 0.0


def _tip(tr: Trace) -> np.ndarray:
    return np.column_stack([tr.col("tip_x_m"), tr.col("tip_y_m"), tr.col("tip_z_m")])


def _rising(flag: np.ndarray) -> np.ndarray:
    """Indices where a 0/1 column turns on."""
    on = flag > 0.5
    return np.flatnonzero(on & ~np.concatenate([[False], on[:-1]]))


def _first(mask: np.ndarray, start: int = 0) -> int | None:
    idx = np.flatnonzero(mask[start:])
    return None if len(idx) == 0 else int(idx[0]) + start


# -- per task ------------------------------------------------------------------------------
def familiarisation(ex: Exercise, tr: Trace) -> dict[str, float]:
    """Each function (slew, lift, tele, yaw) moved both ways by ``min_travel`` (rad or m) on
    its own stick, and the e-stop pressed then reset."""
    done = 0
    for stick, joint in (
        ("stick_1x", "theta1_rad"),
        ("stick_1y", "theta2_rad"),
        ("stick_2x", "l3_m"),
        ("stick_2y", "theta5_rad"),
    ):
        s, j = tr.col(stick), tr.col(joint)
        for sign in (1.0, -1.0):
            moved = 0.0
            for i in _rising((s * sign > 0.1).astype(float)):
                end = _first(~(s[i:] * sign > 0.1))
                k = i + (end if end is not None else len(s) - i) - 1
                moved = max(moved, abs(j[min(k + 50, len(j) - 1)] - j[i]))  # the motion runs on through the stop ramp
            done += moved >= ex.min_travel
    presses = _rising(tr.col("estop"))
    reset_after = len(presses) > 0 and bool(np.any(tr.col("reset")[presses[0] :] > 0.5))
    return {"directions_done": float(done), "estop_tested": float(reset_after), "time_s": _duration(tr.col("t_s"))}


def _target_visits(ex: Exercise, tr: Trace) -> tuple[int, float, float]:
    """Targets reached in order (tip inside ``tolerance_m`` for ``hold_s``), the worst error
    when each was taken (at the end of its hold), the time the last one was taken."""
    tip, t = _tip(tr), tr.col("t_s")
    k, start, worst, t_done = 0, 0, 0.0, NAN
    for target in ex.targets:
        p = np.array([target.x_m, target.y_m, target.z_m])
        err = np.linalg.norm(tip[start:] - p, axis=1)
        inside = err <= ex.tolerance_m
        found = None
        for i in _rising(inside.astype(float)):
            out = _first(~inside, i)
            j_end = len(err) if out is None else out
            if t[start + j_end - 1] - t[start + i] >= ex.hold_s - 1e-9:
                found = (i, j_end)
                break
        if found is None:
            break
        i, j_end = found
        hold_end = max(int(np.searchsorted(t, t[start + i] + ex.hold_s)) - start, i + 1)
        worst = max(worst, float(err[hold_end - 1]))  # where the basket was when the target was taken
        k += 1
        t_done = float(t[start + i] + ex.hold_s)
        start = start + hold_end
    return k, worst, t_done


def targets(ex: Exercise, tr: Trace) -> dict[str, float]:
    k, worst, t_done = _target_visits(ex, tr)
    t = tr.col("t_s")
    return {
        "targets_reached": float(k),
        "max_target_error_m": worst if k else NAN,
        "time_s": float(t_done - t[0]) if k == len(ex.targets) else _duration(t),
    }


def edge_follow(tr: Trace, building) -> EdgeFollow:
    """The console's edge scenario fed with the trace's laser dot and acceleration."""
    ef = EdgeFollow(building)
    dots = np.column_stack([tr.col("dot_x_m"), tr.col("dot_y_m"), tr.col("dot_z_m")])
    acc = np.nan_to_num(tr.col("accel_mps2"))
    for t, d, a in zip(tr.col("t_s"), dots, acc):
        ef.update(float(t), None if math.isnan(d[0]) else d, float(a))
        if ef.state == "done":
            break
    return ef


def edge(ex: Exercise, tr: Trace, building) -> dict[str, float]:
    ef = edge_follow(tr, building)
    s = ef.score
    if s is None:
        e = np.array(ef.errors) if ef.errors else np.array([NAN])
        return {
            "max_error_m": float(np.max(e)),
            "rms_error_m": float(np.sqrt(np.mean(e**2))),
            "time_s": _duration(tr.col("t_s")),
            "residual_rms_mps2": NAN,
        }
    return {
        "max_error_m": s.max_error_m,
        "rms_error_m": s.rms_error_m,
        "time_s": s.time_s,
        "residual_rms_mps2": s.residual_rms_mps2,
    }


def box_distance(p: np.ndarray, box) -> np.ndarray:
    """Distance (n,) from points (n, 3) to an axis-aligned box (0 inside)."""
    lo = np.array([box.x_min, box.y_min, box.z_min])
    hi = np.array([box.x_max, box.y_max, box.z_max])
    d = np.maximum(np.maximum(lo - p, p - hi), 0.0)
    return np.linalg.norm(d, axis=1)


def precision_stop(ex: Exercise, tr: Trace) -> dict[str, float]:
    """Clearance of the basket (tip +- ``basket_half_m``) to the obstacle: the least over the
    attempt (contact below 0), the final one, and how far the basket came closer than it ended."""
    gap = box_distance(_tip(tr), ex.obstacle) - ex.basket_half_m
    final = float(gap[-1])
    least = float(np.min(gap))
    return {
        "min_clearance_m": least,
        "final_gap_m": final,
        "overshoot_m": final - least,
        "time_s": _duration(tr.col("t_s")),
    }


def smooth(ex: Exercise, tr: Trace) -> dict[str, float]:
    """Lift travel and the residual vibration after the last lift input: |a| over
    ``RESIDUAL_WINDOW_S`` from ``RESIDUAL_DELAY_S`` after the stick came back to neutral."""
    t, lift = tr.col("t_s"), tr.col("stick_1y")
    th2 = tr.col("theta2_rad")
    moving = np.flatnonzero(np.abs(lift) > 0.0)
    travel = math.degrees(float(np.nanmax(th2) - np.nanmin(th2))) if len(th2) else 0.0
    if len(moving) == 0:
        return {"lift_travel_deg": travel, "residual_rms_mps2": NAN, "residual_peak_mps2": NAN, "time_s": _duration(t)}
    t0 = t[moving[-1]] + RESIDUAL_DELAY_S
    w = (t >= t0) & (t < t0 + RESIDUAL_WINDOW_S)
    a = tr.col("accel_mps2")[w]
    a = a[~np.isnan(a)]
    full = t[-1] >= t0 + RESIDUAL_WINDOW_S - 0.05
    rms = float(np.sqrt(np.mean(a**2))) if len(a) and full else NAN
    peak = float(np.max(a)) if len(a) and full else NAN
    return {"lift_travel_deg": travel, "residual_rms_mps2": rms, "residual_peak_mps2": peak, "time_s": _duration(t)}


def _active_input(tr: Trace) -> np.ndarray:
    s = np.abs(np.column_stack([tr.col(c) for c in ("stick_1x", "stick_1y", "stick_2x", "stick_2y")])).max(axis=1)
    return (tr.col("enable") > 0.5) & (s > 0.0)


def _lowered_after(tr: Trace, i: int | None) -> float:
    if i is None:
        return 0.0
    z = tr.col("tip_z_m")[i:]
    return float(z[0] - np.min(z)) if len(z) else 0.0


def overload(ex: Exercise, tr: Trace) -> dict[str, float]:
    """The overload alarm seen, the time from it to the operator letting go (enable released or
    sticks centred), enable presses with a stick while it lasts, lowering once it is cleared."""
    alarm = tr.col("alarm") > 0.5
    t = tr.col("t_s")
    a0 = _first(alarm)
    if a0 is None:
        return {"alarm_seen": 0.0, "reaction_s": NAN, "retries_during_alarm": 0.0, "lowered_m": 0.0}
    active = _active_input(tr)
    r = _first(~active, a0)
    reaction = NAN if r is None else float(t[r] - t[a0])
    a_end = _first(~alarm, a0)
    span = slice(r if r is not None else a0, a_end if a_end is not None else len(t))
    retries = float(len(_rising(active[span].astype(float))))
    return {
        "alarm_seen": 1.0,
        "reaction_s": reaction,
        "retries_during_alarm": retries,
        "lowered_m": _lowered_after(tr, a_end),
    }


def fault(ex: Exercise, tr: Trace) -> dict[str, float]:
    """The machine's stop on the fault seen, the time from it to the e-stop, the descent after
    the reset (its depth and its fastest speed, over 0.2 s)."""
    t = tr.col("t_s")
    stopped = tr.col("fault") > 0.5
    f0 = _first(stopped)
    if f0 is None:
        return {"stop_seen": 0.0, "estop_reaction_s": NAN, "lowered_m": 0.0, "max_descent_mps": NAN}
    e = _first(tr.col("estop") > 0.5, f0)
    reaction = NAN if e is None else float(t[e] - t[f0])
    rs = _first(tr.col("reset") > 0.5, f0)
    lowered = _lowered_after(tr, rs)
    speed = NAN
    if rs is not None and len(t) - rs > 21:
        z, tt = tr.col("tip_z_m")[rs:], t[rs:]
        speed = float(np.max(-(z[20:] - z[:-20]) / (tt[20:] - tt[:-20])))
    return {"stop_seen": 1.0, "estop_reaction_s": reaction, "lowered_m": lowered, "max_descent_mps": max(speed, 0.0)}


def cartesian(ex: Exercise, tr: Trace) -> dict[str, float]:
    """Reach gained (horizontal distance from the slew axis), the worst height change and the
    basket heading's worst drift while the tip moved out."""
    tip = _tip(tr)
    reach = np.hypot(tip[:, 0], tip[:, 1])
    head = tr.col("heading_rad")
    ok = ~np.isnan(reach)
    reach, z, head = reach[ok], tip[ok, 2], head[ok]
    return {
        "reach_gained_m": float(reach.max() - reach[0]),
        "height_deviation_m": float(np.max(np.abs(z - z[0]))),
        "heading_drift_deg": math.degrees(float(np.nanmax(np.abs(head - head[0])))),
        "time_s": _duration(tr.col("t_s")),
    }


_TASKS = {
    "familiarisation": familiarisation,
    "targets": targets,
    "precision_stop": precision_stop,
    "smooth": smooth,
    "overload": overload,
    "fault": fault,
    "cartesian": cartesian,
}


def metrics(ex: Exercise, tr: Trace, building=None) -> dict[str, float]:
    """The exercise's metrics over the trace (``building`` for the edge task)."""
    if len(tr) == 0:
        return {k: NAN for k in _metric_names(ex)}
    if ex.task == "edge":
        return edge(ex, tr, building)
    return _TASKS[ex.task](ex, tr)


def _metric_names(ex: Exercise) -> list[str]:
    return list(TASK_METRICS[ex.task])


def complete(ex: Exercise, tr: Trace, building=None) -> bool:
    """The task is done before its time limit (targets: all reached; edge: scored)."""
    if len(tr) == 0:
        return False
    if ex.task == "targets":
        return _target_visits(ex, tr)[0] == len(ex.targets)
    if ex.task == "edge":
        return edge_follow(tr, building).state == "done"
    return False
