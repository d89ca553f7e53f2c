"""Output shared by the section IV experiments: a text table, --json, a markdown report with PNGs.

Each experiment builds a list of case dicts (its JSON "cases"), picks the columns to show, and
hands them with its figures to :func:`finish`, which prints the table (or the JSON with
``--json``) and writes ``report.md`` plus the PNGs into the results folder:
``--out DIR``, else ``results/<experiment>-<YYYYmmdd-HHMMSS>/`` (the only wall-clock read: a
folder name). ``--no-report`` skips the folder (tests, quick looks).

Plots use matplotlib's Agg backend (no display needed), imported only when a report is written;
matplotlib is the ``report`` extra (``pip install 'awp-console[report]'``).

Long runs show a progress bar (:func:`track`, rich) on stderr, only when stderr is a terminal and
the output is not ``--json`` (:func:`set_progress`): stdout keeps the table or the one JSON document.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from awp_console.errors import InputError


@dataclass(frozen=True)
class Column:
    """One table column: the case key, its header, and a format for numbers."""

    key: str
    header: str
    fmt: str = ".3f"

    def cell(self, case: dict) -> str:
        v = case.get(self.key)
        if v is None:
            return "-"
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else format(v, self.fmt)
        return str(v)


@dataclass
class Figure:
    """A plot for the report: ``draw(fig)`` fills a matplotlib figure; saved as ``name``.png."""

    name: str
    caption: str
    draw: Callable[[Any], None]
    size: tuple[float, float] = (9.0, 5.0)


@dataclass
class Report:
    """What an experiment hands to :func:`finish`."""

    experiment: str
    title: str
    cases: list[dict]
    columns: Sequence[Column]
    summary: dict = field(default_factory=dict)  # extra JSON keys (targets met, settings, fits)
    notes: list[str] = field(default_factory=list)  # markdown paragraphs under the table
    figures: list[Figure] = field(default_factory=list)
    extra_tables: list[tuple[str, list[dict], Sequence[Column]]] = field(default_factory=list)


T = TypeVar("T")
_progress = {"enabled": True}


def set_progress(enabled: bool) -> None:
    """Allow (True) or silence (False, e.g. with ``--json``) the progress bars of :func:`track`."""
    _progress["enabled"] = enabled


def progress_shown() -> bool:
    return _progress["enabled"] and sys.stderr.isatty()


def track(items: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
    """Yield ``items``; meanwhile a progress bar with elapsed and remaining time on stderr (only
    when :func:`progress_shown`; otherwise nothing is printed)."""
    if not progress_shown():
        yield from items
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    if total is None and hasattr(items, "__len__"):
        total = len(items)  # type: ignore[arg-type]
    columns = (
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        TextColumn("left"),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=True) as bar:
        task = bar.add_task(description, total=total)
        for item in items:
            yield item
            bar.advance(task)


def require_matplotlib() -> Any:
    """``matplotlib.pyplot`` on the Agg backend, or one clear line naming the extra to install."""
    try:
        import matplotlib
    except ModuleNotFoundError as e:
        if e.name != "matplotlib":
            raise
        raise InputError(
            "the markdown report's plots need matplotlib: pip install 'awp-console[report]' (or pass --no-report)"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def check_output_file(option: str, path: str) -> None:
    """Before a long run: ``path`` can be written (its folder exists and is writable)."""
    import os

    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    if target.is_dir():
        raise InputError(f"{option} {path}: is a folder, expected a file name")
    if not folder.is_dir():
        raise InputError(f"{option} {path}: folder {folder} does not exist")
    if not os.access(folder, os.W_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise InputError(f"{option} {path}: not writable")


def check_outputs(args: argparse.Namespace) -> None:
    """Refuse, before the run, what :func:`finish` (or a ``--csv``) could only refuse after it."""
    import os

    for option in ("csv", "write"):
        if getattr(args, option, None):
            check_output_file(f"--{option}", getattr(args, option))
    if hasattr(args, "no_report") and not args.no_report:
        require_matplotlib()
        if getattr(args, "out", None):
            results_dir(args.out, "")
        elif not os.access(".", os.W_OK):
            raise InputError(
                "the results folder ./results cannot be created here (not writable): pass --out DIR or --no-report"
            )


def add_output_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print the result as JSON instead of a table")
    p.add_argument("--out", metavar="DIR", help="results folder (default results/<experiment>-<timestamp>/)")
    p.add_argument("--no-report", action="store_true", help="do not write the markdown report and plots")


def text_table(cases: list[dict], columns: Sequence[Column]) -> str:
    rows = [[c.header for c in columns]] + [[c.cell(k) for c in columns] for k in cases]
    widths = [max(len(r[i]) for r in rows) for i in range(len(columns))]
    lines = ["  ".join(cell.rjust(w) for cell, w in zip(r, widths)) for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def markdown_table(cases: list[dict], columns: Sequence[Column]) -> str:
    head = "| " + " | ".join(c.header for c in columns) + " |"
    rule = "|" + "|".join("---:" for _ in columns) + "|"
    body = ["| " + " | ".join(c.cell(k) for c in columns) + " |" for k in cases]
    return "\n".join([head, rule, *body])


def results_dir(out: str | None, experiment: str) -> Path:
    path = Path(out) if out else Path("results") / f"{experiment}-{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"--out {path}: cannot create the results folder ({e.strerror})") from None
    return path


def write_report(rep: Report, folder: Path) -> Path:
    plt = require_matplotlib()

    md = [f"# {rep.title}", "", markdown_table(rep.cases, rep.columns), ""]
    for title, cases, cols in rep.extra_tables:
        md += [f"## {title}", "", markdown_table(cases, cols), ""]
    md += [n + "\n" for n in rep.notes]
    for f in rep.figures:
        fig = plt.figure(figsize=f.size)
        try:
            f.draw(fig)
            fig.tight_layout()
            fig.savefig(folder / f"{f.name}.png", dpi=90)
        finally:
            plt.close(fig)
        md += [f"## {f.caption}", "", f"![{f.caption}]({f.name}.png)", ""]
    (folder / "report.md").write_text("\n".join(md))
    (folder / "result.json").write_text(json.dumps(_payload(rep), indent=2))
    return folder / "report.md"


def _payload(rep: Report) -> dict:
    return {"experiment": rep.experiment, **rep.summary, "cases": rep.cases}


def finish(args: argparse.Namespace, rep: Report) -> int:
    """Print the table or JSON; write the report unless ``--no-report``. Returns the exit code."""
    folder = None
    if not getattr(args, "no_report", False):
        folder = results_dir(getattr(args, "out", None), rep.experiment)
        write_report(rep, folder)
    if getattr(args, "json", False):
        payload = _payload(rep)
        if folder is not None:
            payload["report"] = str(folder / "report.md")
        print(json.dumps(payload, indent=2))
    else:
        print(rep.title)
        print(text_table(rep.cases, rep.columns))
        for title, cases, cols in rep.extra_tables:
            print(f"\n{title}")
            print(text_table(cases, cols))
        for key, value in rep.summary.items():
            if isinstance(value, (bool, int, float, str)):
                print(f"{key}: {value}")
        if folder is not None:
            print(f"report: {folder / 'report.md'}")
    return 0


def positive(name: str, v: float) -> float:
    """Argument check: a finite number > 0, else an InputError naming the option."""
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
        raise InputError(f"{name} {v!r} must be a number > 0")
    return float(v)
