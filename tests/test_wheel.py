"""The built wheel, installed in a fresh virtual environment, works from any folder.

The wheel is built from a copy of the source tree (``python -m build --no-isolation``: the test
environment's setuptools, no download) and installed with ``--no-deps`` into a new venv under
tmp; that venv sees the test environment's third-party packages through one ``.pth`` line (so the
test downloads nothing), never the repository: ``PYTHONPATH`` is cleared and every command runs in
an empty folder. ``pip check`` then holds the wheel's declared dependencies against them.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "README.md", "LICENSE", "awp_console", "sim", "bench", "assets")


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout, stdin=subprocess.DEVNULL
    )


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:
        p = REPO / name
        if p.is_dir():
            shutil.copytree(p, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(p, src / name)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PIP_NO_CACHE_DIR"] = "1"
    env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
    r = _run(
        [sys.executable, "-m", "build", "--wheel", "--no-isolation", "--outdir", str(tmp / "dist"), str(src)], tmp, env
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "BuildBackendWarning" not in r.stderr and "deprecated" not in r.stderr.lower(), r.stderr[-3000:]
    (wheel,) = (tmp / "dist").glob("awp_console-*.whl")
    venv = tmp / "venv"
    r = _run([sys.executable, "-m", "venv", str(venv)], tmp, env)
    assert r.returncode == 0, r.stderr
    py = venv / "bin" / "python"
    purelib = _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp, env)
    deps = sysconfig.get_paths()["purelib"]  # the test environment's third-party packages
    Path(purelib.stdout.strip(), "zz_test_deps.pth").write_text(deps + "\n")
    r = _run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)], tmp, env)
    assert r.returncode == 0, r.stderr
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    return {"wheel": wheel, "venv": venv, "py": py, "bin": venv / "bin", "env": env, "cwd": elsewhere}


def test_wheel_holds_one_top_level_package_and_every_source_and_asset(installed):
    names = zipfile.ZipFile(installed["wheel"]).namelist()
    tops = {n.split("/", 1)[0] for n in names}
    assert tops == {"awp_console", installed["wheel"].name.split("-py3")[0] + ".dist-info"}, tops
    want = {
        f"awp_console/_assets/{p.relative_to(REPO / 'assets')}" for p in (REPO / "assets").rglob("*") if p.is_file()
    }
    for pkg, prefix in (("awp_console", "awp_console"), ("sim", "awp_console/sim"), ("bench", "awp_console/bench")):
        want |= {f"{prefix}/{p.relative_to(REPO / pkg)}" for p in (REPO / pkg).rglob("*.py")}
    assert not want - set(names), sorted(want - set(names))
    meta = zipfile.ZipFile(installed["wheel"]).read(next(n for n in names if n.endswith("/METADATA"))).decode()
    assert "License-Expression: MIT" in meta and "License-File: LICENSE" in meta
    assert "Requires-Dist: viser<1.2,>=1.1.1" in meta
    assert 'Requires-Dist: matplotlib>=3.8; extra == "report"' in meta


def test_installed_package_is_the_wheel_and_its_dependencies_are_met(installed):
    code = (
        "import awp_console, awp_console.sim.awp, awp_console.bench.twin, json; "
        "from awp_console.resources import ASSETS_DIR; "
        "print(json.dumps([awp_console.__file__, awp_console.sim.awp.__file__, str(ASSETS_DIR)]))"
    )
    r = _run([str(installed["py"]), "-c", code], installed["cwd"], installed["env"])
    assert r.returncode == 0, r.stderr
    for path in json.loads(r.stdout):
        assert Path(path).is_relative_to(installed["venv"]), path
    r = _run([str(installed["py"]), "-c", "import sim"], installed["cwd"], installed["env"])
    assert r.returncode != 0  # no generic top-level name installed
    r = _run([str(installed["py"]), "-m", "pip", "check"], installed["cwd"], installed["env"])
    assert r.returncode == 0, r.stdout + r.stderr


def test_commands_work_from_another_folder(installed):
    exe, cwd, env = str(installed["bin"] / "awp-console"), installed["cwd"], installed["env"]
    r = _run([exe, "--version"], cwd, env)
    assert r.returncode == 0 and r.stdout.strip() == "awp-console 0.1.0", r.stdout + r.stderr
    r = _run([exe, "kinematics", "--fk", "0", "-45", "15", "0", "--json"], cwd, env)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["tip"]["z_m"] > 10
    r = _run([exe, "shaper", "--kind", "tvzv", "--l3", "15", "--json"], cwd, env)  # machine + calibration file
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["omega_rad_s"] > 0
    r = _run([exe, "experiment", "fbtb-modes", "--json"], cwd, env)  # the test bed's machine file, sim
    assert r.returncode == 0, r.stderr
    r = _run([exe, "record", "--seconds", "0.5", "--log", "run.log"], cwd, env)  # DBC, vehicle node, controller
    assert r.returncode == 0, r.stderr
    r = _run([exe, "replay", "run.log", "--no-console", "--json"], cwd, env)
    assert r.returncode == 0, r.stderr
    r = _run([exe, "export", "urdf", "-o", "awp24.urdf"], cwd, env)
    assert r.returncode == 0 and (cwd / "awp24.urdf").stat().st_size > 1000, r.stderr
    r = _run([exe, "bench", "--only", "controller_tick", "--json"], cwd, env)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["controller_tick_us_median"] > 0 and doc["machine_ref_loop_ns_end"] > 0  # bench/machine.py ships
    assert sorted(p.name for p in cwd.iterdir()) == ["awp24.urdf", "run.log"]  # nothing else written here


def test_code_imports_sim_and_bench_under_the_package_name():
    """sim/ and bench/ install as awp_console.sim / awp_console.bench (pyproject's package-dir): a
    top-level ``import sim`` works in a checkout but not in the wheel, and would load a second copy."""
    import re

    pattern = re.compile(r"^\s*(from|import)\s+(sim|bench)(\.|\s|$)", re.M)
    offenders = [
        f"{p.relative_to(REPO)}:{text[: m.start()].count(chr(10)) + 1}"
        for d in ("awp_console", "sim", "bench", "tests")
        for p in (REPO / d).rglob("*.py")
        for text in [p.read_text()]
        for m in pattern.finditer(text)
    ]
    assert not offenders, "import awp_console.sim / awp_console.bench instead: " + ", ".join(offenders)


def test_assets_are_found_only_through_the_resolver():
    import re

    pattern = re.compile(r"""parents\[\d\]\s*/\s*["']assets["']|["']assets["']\s*/""")
    offenders = [
        str(p.relative_to(REPO))
        for d in ("awp_console", "sim", "bench")
        for p in (REPO / d).rglob("*.py")
        if p.name != "resources.py" and pattern.search(p.read_text())
    ]
    assert not offenders, "use awp_console.resources.asset_path: " + ", ".join(offenders)
