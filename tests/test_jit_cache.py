"""The compiled kernels' disk cache follows every file of a compile set: a function compiled with
a callee from another module runs the new callee after only that module changed (numba alone
checks the caller's own file and kept the old machine code)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("numba")

CALLER = """
def twice(x):
    return 2.0 * callee(x)
"""
RUN = """
import callee_mod, caller_mod
from awp_console.jit import compile_functions
inner = compile_functions(callee_mod.callee)
outer = compile_functions(caller_mod.twice, callee=inner["callee"])
print(outer["twice"](1.0))
"""


def _run(d) -> str:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(d), *sys.path])}
    out = subprocess.run([sys.executable, "-c", RUN], cwd=d, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_a_change_to_a_callee_s_file_alone_recompiles_its_caller(tmp_path):
    (tmp_path / "caller_mod.py").write_text(CALLER)
    callee = tmp_path / "callee_mod.py"
    callee.write_text(textwrap.dedent("def callee(x):\n    return x + 1.0\n"))
    assert _run(tmp_path) == "4.0"
    assert list((tmp_path / "__pycache__").glob("caller_mod.twice*.nbi"))  # it was cached
    callee.write_text(textwrap.dedent("def callee(x):\n    return x + 2.0\n"))
    assert _run(tmp_path) == "6.0"  # not the cached 4.0
