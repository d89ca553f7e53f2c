"""The modal table's disk cache (sim/modal_cache.py): what a later process reads is exactly what
the FE model gives, keyed by the machine and the code, and a bad file or directory costs only
the build."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from awp_console.config import load_machine
from awp_console.sim import modal_cache, modal_table

MACHINE = load_machine("awp24")


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(modal_cache.ENV, str(tmp_path / "cache"))
    modal_table._build.cache_clear()
    yield tmp_path / "cache"
    modal_table._build.cache_clear()


def _arrays(t):
    return (t.l3, t.theta2, t.payload, t.lift, t.slew)


def _same(a, b) -> bool:
    return all(np.array_equal(x, y) for x, y in zip(_arrays(a), _arrays(b)))


def test_a_later_process_reads_exactly_the_built_table(cache):
    built = modal_table._compute(modal_table._key(MACHINE))
    first = modal_table.modal_table(MACHINE)  # built and stored
    files = list(cache.glob("modal-*.npz"))
    assert len(files) == 1 and _same(first, built)
    modal_table._build.cache_clear()  # as a new process
    again = modal_table.modal_table(MACHINE)
    assert again is not first and _same(again, built)
    assert list(cache.glob(".modal-*")) == []  # no temporary file left


def test_another_machine_gets_its_own_file(cache):
    boom = MACHINE.plant.boom
    heavier = dataclasses.replace(
        MACHINE,
        plant=dataclasses.replace(
            MACHINE.plant, boom=dataclasses.replace(boom, basket_mass_kg=boom.basket_mass_kg + 40.0)
        ),
    )
    a = modal_table.modal_table(MACHINE)
    b = modal_table.modal_table(heavier)
    assert len(list(cache.glob("modal-*.npz"))) == 2
    assert not np.array_equal(a.lift, b.lift)  # the heavier basket lowers omega
    assert modal_cache.path_for(modal_table._key(MACHINE)) != modal_cache.path_for(modal_table._key(heavier))


def test_a_torn_file_is_built_again_and_replaced(cache):
    built = modal_table.modal_table(MACHINE)
    (path,) = cache.glob("modal-*.npz")
    path.write_bytes(path.read_bytes()[:100])  # a write cut short
    modal_table._build.cache_clear()
    again = modal_table.modal_table(MACHINE)
    assert _same(again, built)
    modal_table._build.cache_clear()
    assert modal_cache.load(path, tuple(a.shape for a in _arrays(built))) is not None  # written anew


def test_a_file_with_other_shapes_is_not_used(cache):
    built = modal_table.modal_table(MACHINE)
    (path,) = cache.glob("modal-*.npz")
    np.savez(path, l3=built.l3[:3], theta2=built.theta2, payload=built.payload, lift=built.lift, slew=built.slew)
    modal_table._build.cache_clear()
    assert _same(modal_table.modal_table(MACHINE), built)


def test_an_unwritable_directory_only_costs_the_build(tmp_path, monkeypatch):
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("a file where the directory should be")
    monkeypatch.setenv(modal_cache.ENV, str(blocker / "cache"))
    modal_table._build.cache_clear()
    try:
        t = modal_table.modal_table(MACHINE)
        assert _same(t, modal_table._compute(modal_table._key(MACHINE)))
    finally:
        modal_table._build.cache_clear()


def test_off_turns_the_cache_off(tmp_path, monkeypatch):
    monkeypatch.setenv(modal_cache.ENV, modal_cache.OFF)
    assert modal_cache.cache_dir() is None and modal_cache.path_for(("any",)) is None
    monkeypatch.delenv(modal_cache.ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert modal_cache.cache_dir() == tmp_path / "awp-console"
