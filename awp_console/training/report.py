"""A printable HTML report of one trainee's attempts, plots embedded as PNG pictures.

``write_report(records, trainee, path)``: a summary table (exercise, date, pass/fail, score),
then per attempt its criteria (measured value against threshold) and two plots from its trace:
the basket's path (side and top view) and the operator's input over time. The plots need
matplotlib (the ``report`` extra); without it the report is written without pictures and says
so (``plots`` in the return value is False).
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np

from awp_console.errors import InputError

_CSS = """
body { font-family: sans-serif; margin: 2em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 2em; page-break-before: auto; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { border: 1px solid #999; padding: 0.25em 0.6em; }
th { background: #eee; } .pass { color: #060; font-weight: bold; } .fail { color: #a00; font-weight: bold; }
.attempt { page-break-inside: avoid; } img { max-width: 100%; } .note { color: #a60; }
"""


def _matplotlib():
    try:
        import matplotlib
    except ModuleNotFoundError as e:
        if e.name != "matplotlib":
            raise
        return None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(plt, fig) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _plots(plt, trace) -> list[tuple[str, str]]:
    t = trace.col("t_s")
    x, y, z = trace.col("tip_x_m"), trace.col("tip_y_m"), trace.col("tip_z_m")
    fig, (a, b) = plt.subplots(1, 2, figsize=(9.0, 3.6))
    a.plot(np.hypot(x, y), z, lw=1.2)
    a.set_xlabel("reach from the slew axis (m)")
    a.set_ylabel("height above the boom pivot (m)")
    a.set_title("basket path, side view")
    a.set_aspect("equal", adjustable="datalim")
    b.plot(x, y, lw=1.2)
    b.set_xlabel("x (m)")
    b.set_ylabel("y (m)")
    b.set_title("basket path, top view")
    b.set_aspect("equal", adjustable="datalim")
    path = _png(plt, fig)
    fig, ax = plt.subplots(figsize=(9.0, 2.8))
    for name, label in (
        ("stick_1x", "stick 1 x"),
        ("stick_1y", "stick 1 y"),
        ("stick_2x", "stick 2 x"),
        ("stick_2y", "stick 2 y"),
    ):
        ax.plot(t, trace.col(name), lw=1.0, label=label)
    ax.plot(t, trace.col("estop"), "k--", lw=1.0, label="e-stop")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("input (fraction)")
    ax.set_ylim(-1.1, 1.1)
    ax.legend(loc="upper right", ncol=5, fontsize="small")
    ax.set_title("operator input")
    return [("basket path", path), ("operator input", _png(plt, fig))]


def _fmt(v) -> str:
    return "-" if v is None else f"{v:.3g}" if isinstance(v, float) else html.escape(str(v))


def write_report(records, trainee: str, path: str | Path) -> bool:
    """Write ``trainee``'s report to ``path``; True when it has plots."""
    attempts = records.attempts(trainee=trainee)
    if not attempts:
        known = ", ".join(records.trainees()) or "none yet"
        raise InputError(f"records report: no attempts by trainee {trainee!r} (trainees: {known})")
    plt = _matplotlib()
    e = html.escape
    out = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>Training record: {e(trainee)}</title><style>{_CSS}</style></head><body>",
        f"<h1>Training record: {e(trainee)}</h1>",
        f"<p>{len(attempts)} attempts, {sum(a['passed'] for a in attempts)} passed. Records file: {e(str(records.path))}</p>",
    ]
    if plt is None:
        out.append("<p class='note'>Plots left out: they need matplotlib (pip install 'awp-console[report]').</p>")
    out.append(
        "<table><tr><th>#</th><th>exercise</th><th>started (UTC)</th><th>result</th><th>score</th><th>driver</th></tr>"
    )
    for a in attempts:
        verdict = "<span class='pass'>PASS</span>" if a["passed"] else "<span class='fail'>FAIL</span>"
        out.append(
            f"<tr><td>{a['id']}</td><td>{e(a['exercise_title'])}</td><td>{e(a['started_at'])}</td>"
            f"<td>{verdict}</td><td>{a['score']:.1f}</td><td>{'autopilot' if a['autopilot'] else 'trainee'}</td></tr>"
        )
    out.append("</table>")
    for a in attempts:
        d = records.attempt(a["id"])
        verdict = "PASS" if d["passed"] else "FAIL"
        out.append(
            f"<div class='attempt'><h2>#{d['id']} {e(d['exercise_title'])}: {verdict}, score {d['score']:.1f}</h2>"
        )
        out.append(
            f"<p>{e(d['started_at'])} to {e(d['ended_at'])}, {d['duration_s']:.1f} s, ended by {e(d['ended_by'])}."
            + (
                " Faults injected: " + ", ".join(e(f["fault"]) + f" at {f['at_s']:g} s" for f in d["faults"])
                if d["faults"]
                else ""
            )
            + "</p>"
        )
        out.append("<table><tr><th>criterion</th><th>measured</th><th>required</th><th>result</th></tr>")
        for c in d["criteria"]:
            ok = "<span class='pass'>pass</span>" if c["passed"] else "<span class='fail'>fail</span>"
            out.append(
                f"<tr><td>{e(c['label'] or c['metric'])}</td><td>{_fmt(c['value'])} {e(c['unit'])}</td>"
                f"<td>{e(c['op'])} {c['threshold']:g} {e(c['unit'])}</td><td>{ok}</td></tr>"
            )
        out.append("</table>")
        if plt is not None:
            for caption, png in _plots(plt, records.trace(d["id"])):
                out.append(
                    f"<figure><img alt='{e(caption)}' src='data:image/png;base64,{png}'><figcaption>{e(caption)}</figcaption></figure>"
                )
        out.append("</div>")
    out.append("</body></html>")
    try:
        Path(path).write_text("\n".join(out), encoding="utf-8")
    except OSError as err:
        raise InputError(f"records report: cannot write {path}: {err.strerror}") from None
    return plt is not None
