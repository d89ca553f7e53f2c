"""The test bed's segmented beam: mass layout, mass shifting, linear chain dynamics, modes.

Generalized coordinates ``q = (theta, phi1..phi5)``: the base (actuator) angle and the relative
angles of the five torsional joints, all in the horizontal plane (no gravity). The chain is
linearized about the straight beam (small phi); velocity-squared terms are dropped (at the move's
0.1-0.2 rad/s they are below 0.5 % of the spring torques). Then the mass matrix does not depend on
theta, and ``M q'' + C q' + K q = e0 tau``.

Variable length (thesis section 2.4.2) is mass shifting, described by the extension fraction
``lam`` (0: the 2 m layout, 1: the 4 m layout). Going 2 -> 4 m, mass leaves the base-side
sections in order (1, 2, 3) and fills the tip-side sections in order (4, 5, 6) at one constant
rate: the windows of the thesis's code (section 1 over s in [0, 0.2], 2 over [0.2, 0.6], ...). The
code's formulas restart their ramps at each window (its masses jump and the total is not kept);
we keep its windows and conserve the mass. 4 -> 2 m is the reverse, as the text says (the tip
section empties first into section 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from awp_console.config.fbtb import Beam


def section_masses(beam: Beam, lam: float) -> tuple[float, ...]:
    """Section masses at extension fraction ``lam`` in [0, 1]; the total is the same for all lam."""
    lam = min(1.0, max(0.0, lam))
    m2, m4 = beam.mass_2m_kg, beam.mass_4m_kg
    gains = [max(0.0, b - a) for a, b in zip(m2, m4)]  # sections that fill going 2 -> 4 m
    losses = [max(0.0, a - b) for a, b in zip(m2, m4)]
    total = sum(gains)
    scale = total / sum(losses)
    moved_in = moved_out = lam * total
    out = []
    for a, g, lo in zip(m2, gains, losses):
        take_in = min(g, moved_in)
        moved_in -= take_in
        take_out = min(lo * scale, moved_out)
        moved_out -= take_out
        out.append(a + take_in - take_out)
    return tuple(out)


def platform_fraction(profile: str, s: float) -> float:
    """Travel fraction of the platform centroid at translation-time fraction ``s``.

    ``code``: the thesis's code, ``-2000 + 2175/35 t`` on t in [0, 1.4] s, ``/21`` on [1.4, 4.2],
    ``/7`` on [4.2, 7] (for its 7 s translation), i.e. g = s/5, s/3, s: it jumps at s = 0.2, 0.6.
    """
    s = min(1.0, max(0.0, s))
    if profile == "linear":
        return s
    return s / 5.0 if s < 0.2 else s / 3.0 if s < 0.6 else s


@dataclass(frozen=True)
class Layout:
    """Mass distribution at one instant: section masses and the platform's radius."""

    masses_kg: tuple[float, ...]
    platform_radius_m: float

    @property
    def total_kg(self) -> float:
        return sum(self.masses_kg)


def layout(beam: Beam, lam: float, platform_s: float | None = None, extending: bool = True) -> Layout:
    """Layout at extension ``lam``; the platform follows ``platform_fraction`` of the move time
    fraction ``platform_s`` (default: as far as ``lam``), from the start length of the move."""
    r2, r4 = beam.platform_radius_2m_m, beam.platform_radius_4m_m
    if platform_s is None:
        r = r2 + (r4 - r2) * lam
    else:
        g = platform_fraction(beam.platform_profile, platform_s)
        r = r2 + (r4 - r2) * g if extending else r4 - (r4 - r2) * g
    return Layout(section_masses(beam, lam), r)


def joint_radii(beam: Beam) -> tuple[float, ...]:
    """Radius of the base joint (0) and of each spring joint: a_0 = 0, a_k = sum of lengths < k."""
    a, out = 0.0, []
    for L in beam.section_length_m:
        out.append(a)
        a += L
    return tuple(out)


def _point_row(radii, k: int, r: float) -> np.ndarray:
    """Lateral velocity of a point at radius r carried by section k, per q' (linearized)."""
    row = np.zeros(len(radii))
    for i in range(k + 1):
        row[i] = r - radii[i]
    return row


def mass_matrix(beam: Beam, lay: Layout) -> np.ndarray:
    radii = joint_radii(beam)
    n = len(radii)
    M = np.zeros((n, n))
    for k, (m, L) in enumerate(zip(lay.masses_kg, beam.section_length_m)):
        v = _point_row(radii, k, radii[k] + 0.5 * L)
        w = np.zeros(n)
        w[: k + 1] = 1.0  # absolute angular rate of section k
        M += m * np.outer(v, v) + (m * L * L / 12.0) * np.outer(w, w)  # slender bar
    k_p = max(k for k in range(n) if radii[k] <= lay.platform_radius_m)
    v = _point_row(radii, k_p, lay.platform_radius_m)
    M += beam.platform_mass_kg * np.outer(v, v)
    return M


def stiffness_damping(beam: Beam) -> tuple[np.ndarray, np.ndarray]:
    n = len(beam.section_length_m)
    K = np.diag([0.0] + [beam.joint_stiffness_Nm_rad] * (n - 1))
    C = np.diag([0.0] + [beam.joint_damping_Nms_rad] * (n - 1))
    return K, C


def rigid_inertia(beam: Beam, lay: Layout) -> float:
    """Inertia about the base of the straight (rigid) beam, kg m^2."""
    return float(mass_matrix(beam, lay)[0, 0])


@dataclass(frozen=True)
class Mode:
    freq_hz: float  # undamped natural frequency
    zeta: float


def modes(beam: Beam, lay: Layout, base: tuple[float, float, float] | None = None, count: int = 2) -> tuple[Mode, ...]:
    """Lowest oscillatory modes. ``base=None``: base clamped (actuator locked); otherwise the base
    is held by a servo acting as (stiffness N m/rad, damping N m s/rad, added inertia kg m^2)."""
    M = mass_matrix(beam, lay)
    K, C = stiffness_damping(beam)
    if base is None:
        M, K, C = M[1:, 1:], K[1:, 1:], C[1:, 1:]
    else:
        K[0, 0] += base[0]
        C[0, 0] += base[1]
        M[0, 0] += base[2]
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ K, -Minv @ C]])
    lam = np.linalg.eigvals(A)
    osc = sorted((x for x in lam if x.imag > 1e-9), key=abs)
    return tuple(Mode(float(abs(x)) / (2 * math.pi), float(-x.real / abs(x))) for x in osc[:count])


def discretize(beam: Beam, lay: Layout, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization over ``dt`` (torque held): x+ = Ad x + Bd tau.

    Exact for the linear chain, so it stays stable with the 0.01 kg sections of the 2 m layout,
    whose explicit-RK4 limit is about 4 us (docs/design.md section 4.2).
    """
    M = mass_matrix(beam, lay)
    K, C = stiffness_damping(beam)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    aug = np.zeros((2 * n + 1, 2 * n + 1))
    aug[:n, n : 2 * n] = np.eye(n)
    aug[n : 2 * n, :n] = -Minv @ K
    aug[n : 2 * n, n : 2 * n] = -Minv @ C
    aug[n : 2 * n, 2 * n] = Minv[:, 0]
    E = expm(aug * dt)
    return E[: 2 * n, : 2 * n].copy(), E[: 2 * n, 2 * n].copy()


def accel_row(beam: Beam, lay: Layout) -> tuple[np.ndarray, np.ndarray]:
    """(row over x, gain on tau) giving the base's angular acceleration theta''."""
    M = mass_matrix(beam, lay)
    K, C = stiffness_damping(beam)
    Minv0 = np.linalg.inv(M)[0]
    return np.concatenate([-Minv0 @ K, -Minv0 @ C]), float(Minv0[0])


def motor_chain(beam: Beam, lay: Layout, hyd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, C, K) of the chain with the motor on the base joint: the rotor is the beam's base
    shaft, so eq. 12's Jm adds to the base inertia and Bm + Cd Dm mu to the base damping."""
    M = mass_matrix(beam, lay)
    K, C = stiffness_damping(beam)
    M[0, 0] += hyd.motor_inertia_kg_m2
    C[0, 0] += hyd.motor_damping_Nms_rad + hyd.motor_extra_damping_Nms_rad
    return M, C, K


def discretize_coupled(
    beam: Beam, lay: Layout, hyd, dt: float, coupled: bool = True, leak_m3_s_Pa: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH over ``dt`` of the beam + motor chain with the load pressure as a state.

    State ``z = (q, q', P_L)``; inputs ``u = (Q, tau_extra)`` held over the cycle: the valve's load
    flow (eq. 9 at the cycle's start pressure) and a torque on the base (friction, or the relief's
    limit torque when ``coupled`` is False). ``dP/dt = 4 beta/Vt (Q - Dm theta' - C_leak P)``
    (eq. 11, the motor velocity being the base's), ``M q'' + C q' + K q = e0 (Dm P [coupled] +
    tau_extra)`` (eq. 12 with the beam as the motor's load, eq. 22). ``coupled=False``: the
    pressure does not drive the beam (inside the 8 N m deadband, or the relief open).
    Returns (Phi 13x13, Gamma 13x2).
    """
    M, C, K = motor_chain(beam, lay, hyd)
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    c = 4.0 * hyd.bulk_modulus_Pa / hyd.total_volume_m3
    dm = hyd.displacement_m3_rad
    m = 2 * n + 1
    aug = np.zeros((m + 2, m + 2))
    aug[:n, n : 2 * n] = np.eye(n)
    aug[n : 2 * n, :n] = -Minv @ K
    aug[n : 2 * n, n : 2 * n] = -Minv @ C
    if coupled:
        aug[n : 2 * n, 2 * n] = Minv[:, 0] * dm
    aug[2 * n, n] = -c * dm
    aug[2 * n, 2 * n] = -c * leak_m3_s_Pa
    aug[2 * n, m] = c
    aug[n : 2 * n, m + 1] = Minv[:, 0]
    E = expm(aug * dt)
    return E[:m, :m].copy(), E[:m, m:].copy()


def motor_accel_row(beam: Beam, lay: Layout, hyd) -> tuple[np.ndarray, float]:
    """(row over (q, q'), gain on the base torque) giving theta'' with the motor on the base."""
    M, C, K = motor_chain(beam, lay, hyd)
    Minv0 = np.linalg.inv(M)[0]
    return np.concatenate([-Minv0 @ K, -Minv0 @ C]), float(Minv0[0])


def inertia_length(beam: Beam, lay: Layout) -> float:
    """The length (2..4 m) whose fixed layout has the rigid inertia of ``lay``: what a length
    schedule should use during mass shifting, when the platform lags the shifted beam mass."""
    J = rigid_inertia(beam, lay)
    ls = [2.0 + 0.05 * i for i in range(41)]
    Js = [rigid_inertia(beam, layout(beam, (L - 2.0) / 2.0)) for L in ls]
    if J <= Js[0]:
        return 2.0
    for i in range(1, len(ls)):
        if J <= Js[i]:
            return ls[i - 1] + (J - Js[i - 1]) / (Js[i] - Js[i - 1]) * (ls[i] - ls[i - 1])
    return 4.0
