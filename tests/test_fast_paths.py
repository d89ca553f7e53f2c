"""The per-tick fast paths give what the plain paths give: the twin's truth read later is the
truth of the tick it was taken at, the shaper table's remembered cell looks up as segment()."""

import dataclasses
import pickle
import random

import pytest

from awp_console.config import load_machine
from awp_console.control.shaper_table import TableGrid, _bilerp, segment
from awp_console.link import ValveDemands, open_link


@pytest.fixture(scope="module")
def machine():
    return load_machine("awp24")


def test_truth_read_later_is_the_truth_of_its_tick(machine):
    v = machine.hardware.valves
    link = open_link("twin", machine)
    link.send_demands(ValveDemands(0.5 * v.slew.max_flow_m3s, 0.4 * v.lift.max_flow_m3s, 0.3 * v.tele.max_flow_m3s))
    link.advance(0.5)
    later, now = link.truth(), link.plant.truth()
    link.advance(0.5)  # the plant moves on; `later` keeps the state it was taken at
    assert dataclasses.astuple(later) == dataclasses.astuple(now)
    assert later.t_s == 0.5 and later.tip != link.plant.truth().tip
    copy = pickle.loads(pickle.dumps(link.truth()))
    assert dataclasses.astuple(copy) == dataclasses.astuple(link.plant.truth())
    with pytest.raises(AttributeError):
        link.truth().no_such_field  # noqa: B018


def _reference(g: TableGrid, l3: float, p: float, e: float) -> tuple[float, float]:
    i, f = segment(g.xs, l3)
    j, gg = segment(g.ps, p)
    k, h = segment(g.es, e)
    o, z = _bilerp(g.w[j], k, h, i, f), _bilerp(g.z[j], k, h, i, f)
    if gg != 0.0:
        o += gg * (_bilerp(g.w[j + 1], k, h, i, f) - o)
        z += gg * (_bilerp(g.z[j + 1], k, h, i, f) - z)
    return o, z


@pytest.mark.parametrize("axis", ["slew", "lift"])
def test_table_lookup_with_its_cell_is_bit_identical_to_segment(machine, axis):
    g = TableGrid(getattr(machine.controller.shaper, axis))
    rnd = random.Random(3)
    x, p, e = 12.0, 100.0, 0.3
    for _ in range(20000):  # a random walk with jumps onto grid points, edges and beyond
        x = min(max(x + rnd.gauss(0.0, 0.05), g.xs[0] - 1.0), g.xs[-1] + 1.0)
        p = min(max(p + rnd.gauss(0.0, 2.0), -50.0), 500.0)
        e = min(max(e + rnd.gauss(0.0, 0.01), -1.0), 2.0)
        if rnd.random() < 0.02:
            x = rnd.choice(g.xs)
        if rnd.random() < 0.02:
            p = rnd.choice(g.ps)
        if rnd.random() < 0.02:
            e = rnd.choice(g.es)
        assert g.at(x, p, e) == _reference(g, x, p, e)
