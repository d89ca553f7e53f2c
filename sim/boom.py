"""Flexible telescoping boom: Euler-Bernoulli finite elements of the telescoped sections.

One plane at a time (lift plane or slew plane): transverse displacement w(x) and slope along the
boom axis x in [0, l3], a rotational spring k_root at the pivot (oil column in series with the
structure, see :mod:`sim.hydraulics`), a lumped tip mass (basket + payload). Where sections
overlap the bending stiffness is the outer section's EI and the masses per length add
(docs/design.md section 4.1). numpy/scipy only here: this is start-up precomputation, never the step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from awp_console.errors import ConfigError


@dataclass(frozen=True)
class Section:
    length: float
    EI: float
    rho: float  # mass per length, kg/m


@dataclass(frozen=True)
class Layout:
    """Where each section starts along the boom for a given l3 (outer section starts at 0)."""

    sections: tuple[Section, ...]
    l3_retracted: float

    def starts(self, l3: float) -> tuple[float, ...]:
        """Stage k extends by k*e, e = (l3 - l3_ret)/(n-1): all stages move together.

        Retracted, the inner sections' starts are spread evenly between 0 and the tip section's
        start (l3_ret - L_tip), so every overlap shrinks by the same amount.
        """
        n = len(self.sections)
        if n == 1:
            return (0.0,)
        tip0 = self.l3_retracted - self.sections[-1].length
        e = (l3 - self.l3_retracted) / (n - 1)
        return tuple(k * tip0 / (n - 1) + k * e for k in range(n))

    def overlaps(self, l3: float) -> tuple[float, ...]:
        s = self.starts(l3)
        return tuple(s[k] + self.sections[k].length - s[k + 1] for k in range(len(s) - 1))

    def properties_at(self, x: float, l3: float, starts: tuple[float, ...] | None = None) -> tuple[float, float]:
        """(EI of the outermost section covering x, sum of masses per length covering x);
        ``starts``: ``self.starts(l3)`` when the caller has it."""
        ei, rho = None, 0.0
        for s0, sec in zip(self.starts(l3) if starts is None else starts, self.sections):
            if s0 <= x <= s0 + sec.length:
                if ei is None:
                    ei = sec.EI
                rho += sec.rho
        if ei is None:
            raise ValueError(f"x = {x} m is not covered by any section at l3 = {l3} m")
        return ei, rho


def layout_from_machine(machine, plane: str) -> Layout:
    boom = machine.plant.boom
    key = "EI_lift_Nm2" if plane == "lift" else "EI_slew_Nm2"
    secs = tuple(Section(s.length_m, getattr(s, key), s.mass_per_length_kg_m) for s in boom.sections)
    lay = Layout(secs, machine.geometry.l3_retracted_m)
    l3_max = machine.limits.joints.l3_m.max
    for i, ov in enumerate(lay.overlaps(l3_max)):
        if ov < boom.min_overlap_m - 1e-9:
            raise ConfigError(
                machine.source,
                f"plant.boom.sections[{i + 1}]",
                f"overlap {ov:.3f} m at l3 = {l3_max} m is below min_overlap_m {boom.min_overlap_m} m",
            )
    return lay


@dataclass(frozen=True)
class BeamMatrices:
    x: np.ndarray  # node positions, m
    K: np.ndarray  # free DOFs: (w, slope) per node; the root w is fixed, the root slope free
    M: np.ndarray
    f_trans: np.ndarray  # inertial load of a unit uniform transverse acceleration (root included)


def assemble(layout: Layout, l3: float, k_root: float, tip_mass: float, elements: int = 24) -> BeamMatrices:
    """Stiffness and consistent mass matrices; nodes also at every section end and start."""
    cuts = {0.0, l3}
    for s0, sec in zip(layout.starts(l3), layout.sections):
        for c in (s0, s0 + sec.length):
            if 0.0 < c < l3:
                cuts.add(c)
    cuts = sorted(cuts)
    xs = [0.0]
    for a, b in zip(cuts[:-1], cuts[1:]):
        n = max(1, math.ceil((b - a) / l3 * elements))
        xs.extend(a + (b - a) * (i + 1) / n for i in range(n))
    x = np.array(xs)
    ndof = 2 * len(x)
    h = x[1:] - x[:-1]
    starts = layout.starts(l3)
    props = [layout.properties_at(0.5 * (x[e] + x[e + 1]), l3, starts) for e in range(len(x) - 1)]
    # the element matrices of all elements at once (entry by entry the same arithmetic)
    ke_f = np.array([p[0] / he**3 for p, he in zip(props, h)])
    me_f = np.array([p[1] * he / 420 for p, he in zip(props, h)])
    z = np.zeros_like(h)
    ke = ke_f[:, None, None] * np.array(
        [
            [12 + z, 6 * h, -12 + z, 6 * h],
            [6 * h, 4 * h * h, -6 * h, 2 * h * h],
            [-12 + z, -6 * h, 12 + z, -6 * h],
            [6 * h, 2 * h * h, -6 * h, 4 * h * h],
        ]
    ).transpose(2, 0, 1)
    me = me_f[:, None, None] * np.array(
        [
            [156 + z, 22 * h, 54 + z, -13 * h],
            [22 * h, 4 * h * h, 13 * h, -3 * h * h],
            [54 + z, 13 * h, 156 + z, -22 * h],
            [-13 * h, -3 * h * h, -22 * h, 4 * h * h],
        ]
    ).transpose(2, 0, 1)
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    # every entry gets at most two element contributions (a shared node), so adding the even
    # elements, then the odd ones gives the element loop's sums exactly
    for first in (0, 1):
        for e in range(first, len(h), 2):
            i = 2 * e
            K[i : i + 4, i : i + 4] += ke[e]
            M[i : i + 4, i : i + 4] += me[e]
    M[-2, -2] += tip_mass
    if math.isinf(k_root):
        keep = np.arange(2, ndof)  # clamped: root displacement and slope fixed
    else:
        K[1, 1] += k_root
        keep = np.arange(1, ndof)  # drop the root displacement (pinned on its spring)
    t = np.zeros(ndof)
    t[0::2] = 1.0  # the support moves too: its consistent load couples into the free DOFs
    return BeamMatrices(x, K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], (M @ t)[keep])


def _offset(bm: BeamMatrices) -> int:
    """1 if the root slope is a DOF (index 0), 0 when clamped."""
    return bm.K.shape[0] - 2 * (len(bm.x) - 1)


def _rotation(bm: BeamMatrices) -> np.ndarray:
    o = _offset(bm)
    r = np.zeros(bm.K.shape[0])
    r[0] = 1.0  # root slope (or node 1's w when clamped, overwritten below)
    r[o::2] = bm.x[1:]
    r[o + 1 :: 2] = 1.0
    return r


@dataclass(frozen=True)
class Mode:
    """Dominant mode, shape normalised to unit tip displacement."""

    omega: float  # rad/s
    gamma_rot: float  # participation of a root angular acceleration, m per rad
    gamma_trans: float  # participation of a uniform transverse acceleration (gravity), -
    root_per_tip: float  # root-spring rotation per metre of tip displacement, rad/m


def first_mode(layout: Layout, l3: float, k_root: float, tip_mass: float, elements: int = 24) -> Mode:
    return mode_of(assemble(layout, l3, k_root, tip_mass, elements))


def mode_of(bm: BeamMatrices) -> Mode:
    """The dominant mode of assembled matrices (:func:`first_mode` without the assembly)."""
    w, v = scipy.linalg.eigh(bm.K, bm.M, subset_by_index=[0, 0])
    phi = v[:, 0] / v[-2, 0]
    mstar = phi @ bm.M @ phi
    root = float(phi[0]) if _offset(bm) else 0.0
    return Mode(
        float(math.sqrt(w[0])), float(phi @ bm.M @ _rotation(bm) / mstar), float(phi @ bm.f_trans / mstar), root
    )


def static_tip(
    layout: Layout, l3: float, k_root: float, tip_mass: float, accel: float = 1.0, elements: int = 24
) -> tuple[float, float]:
    """(tip displacement, root rotation) under a uniform transverse acceleration ``accel``."""
    return static_of(assemble(layout, l3, k_root, tip_mass, elements), accel)


def static_of(bm: BeamMatrices, accel: float = 1.0) -> tuple[float, float]:
    """:func:`static_tip` of assembled matrices."""
    u = np.linalg.solve(bm.K, bm.f_trans * accel)
    return float(u[-2]), float(u[0]) if _offset(bm) else 0.0
