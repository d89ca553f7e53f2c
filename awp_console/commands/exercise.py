"""``awp-console exercise list | show ID | run ID --trainee NAME --autopilot``: the training exercises.

``list --json`` prints {"exercises": [{"id", "title", "task", "time_limit_s", "criteria": [...]}]};
``show ID`` the guidance, start pose and criteria; ``run ID --trainee NAME --autopilot`` runs the
exercise on the twin with its scripted driver, in batch (faster than real time), stores the
attempt in the records file (``--db``, default the per-user file) and prints
{"id", "trainee", "passed", "score", "metrics": {...}, "record_id"} with ``--json``.
Without ``--autopilot`` an exercise is driven by a trainee in the browser console.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from awp_console.config.awp import AwpMachine


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "exercise",
        help="training exercises: list, show, run with the scripted driver",
        description="The training centre's exercises (assets/exercises/*.yaml, modelled on ISO 18878 / "
        "ANSI/SAIA A92.24 practical training): list them, show one, or run one on the twin with its "
        "built-in scripted driver (--autopilot) and record the attempt.",
    )
    s = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    ls = s.add_parser("list", help="the exercises and their pass criteria")
    ls.add_argument("--json", action="store_true", help="print one JSON object")
    ls.set_defaults(func=run_list)
    sh = s.add_parser("show", help="one exercise: guidance, start pose, criteria")
    sh.add_argument("id", metavar="ID", help="exercise id (see `exercise list`) or a YAML path")
    sh.add_argument("--json", action="store_true", help="print one JSON object")
    sh.set_defaults(func=run_show)
    r = s.add_parser("run", help="run an exercise on the twin with the scripted driver and record it")
    r.add_argument("id", metavar="ID", help="exercise id (see `exercise list`) or a YAML path")
    r.add_argument("--trainee", required=True, help="the trainee's name (the record is filed under it)")
    r.add_argument("--autopilot", action="store_true", help="drive with the built-in scripted driver (required here)")
    r.add_argument("--db", default=None, help="records file (default: the per-user records.sqlite)")
    r.add_argument("--no-record", action="store_true", help="do not store the attempt")
    r.add_argument("--seed", type=int, default=None, help="the twin's noise seed (default the machine file's)")
    r.add_argument("--machine", default="awp24", help="machine name or YAML path (default awp24)")
    r.add_argument("--json", action="store_true", help="print one JSON object")
    r.set_defaults(func=run_run)


def _entry(ex) -> dict:
    return {
        "id": ex.id,
        "title": ex.title,
        "task": ex.task,
        "mode": ex.mode,
        "time_limit_s": ex.time_limit_s,
        "criteria": ex.criteria_json(),
    }


def run_list(args: argparse.Namespace) -> int:
    from awp_console.config.exercise import load_exercises

    exs = load_exercises()
    if args.json:
        print(json.dumps({"exercises": [_entry(e) for e in exs]}, indent=2))
        return 0
    for e in exs:
        print(f"{e.id:16s} {e.title}  ({e.mode}, {e.time_limit_s:g} s)")
        for c in e.criteria:
            print(f"{'':16s}   {c.metric} {c.op} {c.threshold:g} {c.unit}" + (f"  ({c.label})" if c.label else ""))
    return 0


def run_show(args: argparse.Namespace) -> int:
    from awp_console.config.exercise import load_exercise

    ex = load_exercise(args.id)
    d = _entry(ex) | {
        "reference": ex.reference,
        "guidance": ex.guidance,
        "start": {
            "theta1_deg": ex.start.theta1_deg,
            "theta2_deg": ex.start.theta2_deg,
            "l3_m": ex.start.l3_m,
            "theta5_deg": ex.start.theta5_deg,
            "payload_kg": ex.start.payload_kg,
        },
        "faults": [
            {"fault": f.fault, "at_s": f.at_s, "clear_after_s": f.clear_after_s, "params": f.params} for f in ex.faults
        ],
    }
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    print(f"{ex.title} ({ex.id})\n{ex.reference}\n\n{ex.guidance}\n")
    print(f"mode {ex.mode}, shaper {ex.shaper}, time limit {ex.time_limit_s:g} s")
    print("pass when:")
    for c in ex.criteria:
        print(f"  {c.metric} {c.op} {c.threshold:g} {c.unit}" + (f"  ({c.label})" if c.label else ""))
    return 0


def run_run(args: argparse.Namespace) -> int:
    from awp_console.config import load_machine
    from awp_console.config.exercise import load_exercise
    from awp_console.errors import InputError

    if not args.autopilot:
        raise InputError(
            "exercise run: a trainee drives exercises in the browser console (awp-console serve); "
            "pass --autopilot to run the built-in scripted driver"
        )
    if not args.trainee.strip():
        raise InputError("exercise run: --trainee needs a name")
    ex = load_exercise(args.id)
    machine: AwpMachine = load_machine(args.machine)
    from awp_console.training.attempt import run_batch
    from awp_console.training.autopilot import autopilot

    result = run_batch(ex, machine, autopilot(ex, machine), args.trainee, seed=args.seed)
    record_id = None
    if not args.no_record:
        from awp_console.training.records import Records

        with Records(args.db) as rec:
            record_id = rec.save(result, machine.controller.rate_hz)
    out = result.summary() | {"record_id": record_id}
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"{ex.title}: {'PASSED' if result.passed else 'FAILED'}, score {result.score:.1f} ({result.ended_by}, {result.duration_s:.1f} s)"
    )
    for c in result.criteria:
        v = "-" if math.isnan(c.value) else f"{c.value:.4g}"
        print(f"  {'pass' if c.passed else 'FAIL'}  {c.metric} = {v} {c.unit} ({c.op} {c.threshold:g})")
    if record_id is not None:
        print(f"recorded as attempt {record_id}")
    return 0
