"""The experiments' shared output: tables, JSON, markdown report with PNG plots."""

import argparse
import json

import pytest

from awp_console.errors import InputError
from awp_console.experiments.report import Column, Figure, Report, finish, markdown_table, results_dir, text_table

CASES = [{"sdc": True, "max_error_m": 0.0412, "note": None}, {"sdc": False, "max_error_m": 0.6, "note": "x"}]
COLS = [Column("sdc", "SDC"), Column("max_error_m", "max m", ".3f"), Column("note", "note")]


def test_text_and_markdown_tables():
    t = text_table(CASES, COLS).splitlines()
    assert t[0].split() == ["SDC", "max", "m", "note"]
    assert t[2].split() == ["yes", "0.041", "-"] and t[3].split() == ["no", "0.600", "x"]
    md = markdown_table(CASES, COLS).splitlines()
    assert md[0] == "| SDC | max m | note |" and md[2] == "| yes | 0.041 | - |"


def _report():
    def draw(fig):
        fig.subplots().plot([0, 1], [0, 1])

    return Report("demo", "Demo", CASES, COLS, summary={"met": True}, figures=[Figure("line", "A line", draw)])


def test_finish_writes_report_png_and_json(tmp_path, capsys):
    args = argparse.Namespace(json=True, out=str(tmp_path / "r"), no_report=False)
    assert finish(args, _report()) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["cases"] == CASES and out["met"] is True and out["experiment"] == "demo"
    folder = tmp_path / "r"
    md = (folder / "report.md").read_text()
    assert "| SDC | max m | note |" in md and "![A line](line.png)" in md
    assert (folder / "line.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert json.loads((folder / "result.json").read_text())["cases"] == CASES


def test_no_report_prints_table_only(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    finish(argparse.Namespace(json=False, out=None, no_report=True), _report())
    text = capsys.readouterr().out
    assert "Demo" in text and "met: True" in text and "report:" not in text
    assert not (tmp_path / "results").exists()


def test_default_folder_is_named_after_the_experiment(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = results_dir(None, "shaping")
    assert p.parent.name == "results" and p.name.startswith("shaping-") and p.is_dir()


def test_unwritable_folder_is_a_clear_error(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(InputError, match="cannot create the results folder"):
        results_dir(str(f / "sub"), "x")
