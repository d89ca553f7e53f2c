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


def test_entry_points_are_looked_up_by_every_part_of_numba_s_type():
    """entry_point's lookup table gives, for each kind of argument, the entry point numba's own
    typing picks: a strided, a read-only, a Fortran-ordered or an int array is not the C-ordered
    float array's; floats, bools and ints are not each other's; a tuple is typed each time."""
    import numba
    import numpy as np

    from awp_console.jit import entry_point

    @numba.njit
    def first(a, x):
        return a[0] + x

    c = np.arange(6.0)
    ro = np.arange(6.0)
    ro.flags.writeable = False
    c2 = np.arange(6.0).reshape(2, 3)
    cases = [c, c[::2], ro, c2, np.asfortranarray(c2), np.arange(6), (1.0, 2.0), (1.0, 2.0, 3.0)]
    for a in cases:
        for x in (1.0, True, 3):
            want = first.compile((numba.typeof(a), numba.typeof(x)))
            assert entry_point(first, a, x) is want
            assert entry_point(first, a, x) is want  # again: from the table
    assert len({entry_point(first, a, 1.0) for a in cases}) == len(cases)
