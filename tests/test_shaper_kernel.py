"""The shaper's tick compiled (numba) and as Python on lists give the same bits: one random walk
of commands, lengths, loads and boom angles (NaN and None among them), kind switches with and
without new (omega, zeta), e-stop bypasses and the valve deadband, on both shaped axes."""

from __future__ import annotations

import math
import random

import pytest

from awp_console.config import load_machine
from awp_console.control.axis_shaper import AxisShaper
from awp_console.control.shaper_jit import compiled
from awp_console.errors import InputError

pytestmark = pytest.mark.skipif(compiled() is None, reason="numba not installed")


def _walk(shaper: AxisShaper, seed: int, n: int) -> list[tuple]:
    rnd = random.Random(seed)
    out: list[tuple] = []
    u, l3, p, th = 0.0, 12.0, 100.0, -1.0
    for _ in range(n):
        r = rnd.random()
        if r < 0.002:
            kind = rnd.choice(["none", "zv", "zvd", "ei", "tvzv"])
            fixed = (rnd.uniform(0.8, 3.0), rnd.uniform(0.0, 0.2)) if rnd.random() < 0.5 else None
            try:
                shaper.set_kind(kind, fixed=fixed)
            except InputError as e:
                out.append(("refused", str(e)))
        elif r < 0.003:
            out.append(("bypass", shaper.bypass(rnd.choice([0.0, 1e-4]))))
            continue
        if rnd.random() < 0.05:
            u = rnd.choice([0.0, 0.0, rnd.uniform(-3e-3, 3e-3)])
        l3 = min(max(l3 + rnd.gauss(0, 0.002), 7.0), 25.0)
        if rnd.random() < 0.001:
            l3 = rnd.uniform(7.0, 25.0)  # a jump (a sensor step)
        p = min(max(p + rnd.gauss(0, 0.5), 0.0), 300.0)
        th = min(max(th + rnd.gauss(0, 0.001), -1.7), -0.2)
        pa = None if rnd.random() < 0.1 else (math.nan if rnd.random() < 0.05 else p)
        ta = None if rnd.random() < 0.1 else th
        la = math.nan if rnd.random() < 0.01 else l3
        y = shaper.step(u, la, pa, ta)
        out.append((y, shaper.shown(), shaper.kind, shaper.amplitudes, shaper.times_s, shaper.payload_kg))
    return out


def _same(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return a == b or (a != a and b != b)
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return a == b


@pytest.mark.parametrize("axis", ["slew", "lift"])
@pytest.mark.parametrize("deadband_m3s", [0.0, 2e-5])
def test_the_compiled_shaper_tick_is_the_python_tick(monkeypatch, axis, deadband_m3s):
    c = load_machine("awp24").controller

    def make() -> AxisShaper:
        return AxisShaper(
            "tvzv", c.rate_hz, table=getattr(c.shaper, axis), fixed=(1.7, 0.05), deadband_m3s=deadband_m3s
        )

    fast = make()
    monkeypatch.setenv("AWP_CONTROL_JIT", "0")
    plain = make()
    assert fast._kern.compiled and not plain._kern.compiled
    a, b = _walk(fast, 7, 20000), _walk(plain, 7, 20000)
    bad = [i for i, (x, y) in enumerate(zip(a, b)) if not _same(x, y)]
    assert not bad, f"{len(bad)} ticks differ, the first at {bad[0]}: {a[bad[0]]} != {b[bad[0]]}"
    assert sum(1 for x in a if x[0] == "refused") < 40 and len({x[2] for x in a if len(x) == 6}) >= 3


def test_tvzv_without_a_measured_length_is_refused_in_both():
    c = load_machine("awp24").controller
    s = AxisShaper("tvzv", c.rate_hz, table=c.shaper.lift)
    with pytest.raises(InputError, match="tvzv needs a measured l3"):
        s.step(0.0, math.nan)
    assert s.step(1e-4, 12.0) == s.step(1e-4, math.nan)  # a later NaN holds the last length


def test_without_a_writable_cache_the_kernels_still_compile(monkeypatch, caplog):
    """numba raises RuntimeError when it finds no writable cache location (a read-only install
    and no writable home): the kernels compile without the cache, and say so once."""
    import numba
    import numpy as np

    from awp_console.control import shaper_kernel as sk
    from awp_console.jit import compile_functions

    real = numba.njit

    def njit(*a, **kw):
        if kw.get("cache"):
            raise RuntimeError("cannot cache function 'x': no locator available for file 'x.py'")
        return real(*a, **kw)

    monkeypatch.setattr(numba, "njit", njit)
    with caplog.at_level("WARNING", logger="awp_console.jit"):
        f = compile_functions(sk._bisect_right)
    assert f["_bisect_right"](np.array([0.0, 1.0, 2.0]), 0, 3, 1.5) == 2  # compiled, and right
    assert hasattr(f["_bisect_right"], "compile")
    assert "cannot cache _bisect_right" in caplog.text
