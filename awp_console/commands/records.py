"""``awp-console records list | show ID | export | report TRAINEE``: the trainees' records.

The records file is SQLite (``--db``, default the per-user records.sqlite; see
awp_console/training/records.py). ``export --csv FILE`` writes one row per attempt (id, trainee,
exercise, started_at, ended_at, duration_s, passed, score, ended_by, autopilot); ``export --json``
prints {"attempts": [...]}; ``report TRAINEE --html FILE`` writes a printable report with plots.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "records",
        help="trainee records: list, show, export (CSV, JSON), HTML report",
        description="The training records (SQLite): every attempt with its trainee, exercise, times, each "
        "criterion's measured value, pass/fail, score and the trace at the control rate.",
    )
    s = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    ls = s.add_parser("list", help="the attempts, oldest first")
    ls.add_argument("--trainee", default=None, help="only this trainee's")
    ls.add_argument("--exercise", default=None, help="only this exercise's")
    ls.add_argument("--json", action="store_true", help="print one JSON object")
    sh = s.add_parser("show", help="one attempt with its criteria and metrics")
    sh.add_argument("attempt_id", type=int, metavar="ID", help="attempt id (see `records list`)")
    sh.add_argument("--json", action="store_true", help="print one JSON object")
    ex = s.add_parser("export", help="every attempt as CSV (--csv FILE) or JSON (--json)")
    g = ex.add_mutually_exclusive_group(required=True)
    g.add_argument("--csv", metavar="FILE", help="write one row per attempt ('-': stdout)")
    g.add_argument("--json", action="store_true", help="print one JSON object")
    rp = s.add_parser("report", help="a printable HTML report of one trainee, plots as pictures")
    rp.add_argument("trainee", metavar="TRAINEE", help="the trainee's name")
    rp.add_argument("--html", required=True, metavar="FILE", help="the report file to write")
    for q, fn in ((ls, run_list), (sh, run_show), (ex, run_export), (rp, run_report)):
        q.add_argument("--db", default=None, help="records file (default: the per-user records.sqlite)")
        q.set_defaults(func=fn)


def _open(args):
    from awp_console.training.records import Records

    return Records(args.db, create=False)


def run_list(args: argparse.Namespace) -> int:
    with _open(args) as rec:
        rows = rec.attempts(trainee=args.trainee, exercise=args.exercise)
    if args.json:
        print(json.dumps({"attempts": rows}, indent=2))
        return 0
    if not rows:
        print("no attempts recorded")
    for r in rows:
        print(
            f"{r['id']:5d}  {r['started_at']}  {r['trainee']:20s} {r['exercise']:16s} "
            f"{'PASS' if r['passed'] else 'FAIL'}  {r['score']:5.1f}" + ("  (autopilot)" if r["autopilot"] else "")
        )
    return 0


def run_show(args: argparse.Namespace) -> int:
    with _open(args) as rec:
        d = rec.attempt(args.attempt_id)
    if args.json:
        print(json.dumps(d, indent=2))
        return 0
    print(f"attempt {d['id']}: {d['trainee']}, {d['exercise_title']} ({d['exercise']})")
    print(f"{d['started_at']} .. {d['ended_at']}, {d['duration_s']:.1f} s, ended by {d['ended_by']}")
    print(f"{'PASSED' if d['passed'] else 'FAILED'}, score {d['score']:.1f}; trace {d['trace_rows']} ticks")
    for c in d["criteria"]:
        v = "-" if c["value"] is None else f"{c['value']:.4g}"
        print(f"  {'pass' if c['passed'] else 'FAIL'}  {c['metric']} = {v} {c['unit']} ({c['op']} {c['threshold']:g})")
    for f in d["faults"]:
        print(
            f"  fault {f['fault']} at {f['at_s']:g} s"
            + (f", cleared at {f['cleared_s']:g} s" if f["cleared_s"] is not None else "")
        )
    return 0


def run_export(args: argparse.Namespace) -> int:
    from awp_console.errors import InputError
    from awp_console.training.records import EXPORT_COLUMNS

    with _open(args) as rec:
        rows = rec.attempts()
    if args.json:
        print(json.dumps({"attempts": rows}, indent=2))
        return 0
    try:
        f = sys.stdout if args.csv == "-" else open(args.csv, "w", newline="", encoding="utf-8")
    except OSError as e:
        raise InputError(f"records export: cannot write {args.csv}: {e.strerror}") from None
    try:
        w = csv.DictWriter(f, fieldnames=EXPORT_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    finally:
        if f is not sys.stdout:
            f.close()
    if args.csv != "-":
        print(f"records export: {len(rows)} attempts -> {args.csv}", file=sys.stderr)
    return 0


def run_report(args: argparse.Namespace) -> int:
    from awp_console.training.report import write_report

    with _open(args) as rec:
        plots = write_report(rec, args.trainee, args.html)
    if not plots:
        print(
            "records report: written without plots: they need matplotlib (pip install 'awp-console[report]')",
            file=sys.stderr,
        )
    print(f"records report: {args.html}", file=sys.stderr)
    return 0
