"""Precomputed modal/static table of the boom over (l3, theta2, payload), per plane.

At start-up the finite-element model (:mod:`sim.boom`) is solved on a grid; the plant then
interpolates in plain Python. Per plane and grid point the table holds (see :data:`FIELDS`):

- ``omega``: dominant natural frequency, rad/s, of the beam on its root compliance (oil column
  of the lift cylinder or slew motor, lever arm and stroke from theta2, in series with the
  structure);
- ``zeta``: modal damping, zeta_ref (l3_ref/l3)^exponent (machine file);
- ``gamma``: modal participation of the joint's angular acceleration, m/(rad/s^2) -> m/s^2;
- ``q_static_per_g``: static tip deflection per unit transverse acceleration (gravity), s^2;
- ``joint_per_tip``: rotation seen by the joint sensor (oil compression only) per metre of tip
  deflection, rad/m;
- ``moment_per_tip``: root moment per metre of tip deflection, N m/m (port pressures).

Slew plane: a turntable rotation phi moves the boom laterally by x cos(elevation) phi, so the
slew root spring seen by the lateral bending is k / cos^2(elevation) and the drive couples with
cos(elevation) (+ the pivot offset L_O0O1 as a translation).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from awp_console.sim import modal_cache
from awp_console.sim.boom import assemble, first_mode, layout_from_machine, mode_of, static_of
from awp_console.sim.hydraulics import cylinder_stiffness, motor_stiffness, series
from awp_console.sim.lift_geometry import LiftGeometry

FIELDS = ("omega", "zeta", "gamma", "q_static_per_g", "joint_per_tip", "moment_per_tip")
N_L3, N_TH, N_PAY = 12, 9, 4
COS_ELEV_MIN = 0.05  # slew plane: boom within 3 deg of vertical is treated as 3 deg


def lift_root_stiffness(machine, theta2: float) -> tuple[float, float]:
    """(series root stiffness, oil-column stiffness) of the lift plane at theta2, N m/rad."""
    g = LiftGeometry.from_machine(machine)
    c = machine.hardware.lift_cylinder
    r = machine.plant.root
    x = min(max(g.l_ab(theta2) - c.closed_length_m, 0.0), c.stroke_m)
    k_oil = (
        cylinder_stiffness(
            r.oil_bulk_modulus_Pa, c.area_piston_m2, c.area_annulus_m2, x, c.stroke_m, r.lift_line_volume_m3
        )
        * g.dl_ab_dtheta2(theta2) ** 2
    )
    return series(k_oil, r.lift_structure_Nm_rad), k_oil


def slew_root_stiffness(machine) -> tuple[float, float]:
    """(series root stiffness, oil stiffness) of the slew drive at the turntable, N m/rad."""
    r = machine.plant.root
    k_oil = motor_stiffness(r.oil_bulk_modulus_Pa, machine.hardware.slew_drive.flow_per_rad_m3, r.slew_motor_volume_m3)
    return series(k_oil, r.slew_structure_Nm_rad), k_oil


def modal_damping(d, l3: float) -> float:
    return d.zeta_ref * (d.l3_ref_m / l3) ** d.exponent


def point(machine, plane: str, l3: float, theta2: float, payload: float) -> tuple[float, ...]:
    """The FIELDS values at one condition (one FE solve)."""
    boom = machine.plant.boom
    lay = layout_from_machine(machine, plane)
    tip = boom.basket_mass_kg + payload
    if plane == "lift":
        k, k_oil = lift_root_stiffness(machine, theta2)
        bm = assemble(lay, l3, k, tip)  # one assembly for the mode and the static sag
        mode = mode_of(bm)
        gamma = mode.gamma_rot
        joint = mode.root_per_tip * k / k_oil  # share of the root rotation in the oil
        moment = mode.root_per_tip * k
        zeta = modal_damping(boom.damping_lift, l3)
    else:
        c = max(abs(math.cos(theta2 + 0.5 * math.pi)), COS_ELEV_MIN)
        k0, k_oil = slew_root_stiffness(machine)
        k = k0 / (c * c)
        mode = first_mode(lay, l3, k, tip)
        gamma = mode.gamma_rot * c + mode.gamma_trans * machine.geometry.L_O0O1_m
        joint = mode.root_per_tip / c * k0 / k_oil
        moment = mode.root_per_tip / c * k0
        zeta = modal_damping(boom.damping_slew, l3)
    qs = static_of(bm)[0] if plane == "lift" else 0.0
    return (mode.omega, zeta, gamma, qs, joint, moment)


def grid(machine) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lim = machine.limits.joints.l3_m
    g = LiftGeometry.from_machine(machine)
    c = machine.hardware.lift_cylinder
    th_lo = g.theta2(c.closed_length_m)
    th_hi = g.theta2(c.closed_length_m + c.stroke_m)
    pay_max = 1.2 * machine.rated_payload_kg
    return (np.linspace(lim.min, lim.max, N_L3), np.linspace(th_lo, th_hi, N_TH), np.linspace(0.0, pay_max, N_PAY))


@dataclass(frozen=True)
class ModalTable:
    l3: np.ndarray
    theta2: np.ndarray
    payload: np.ndarray
    lift: np.ndarray  # (N_L3, N_TH, N_PAY, len(FIELDS))
    slew: np.ndarray

    def at_payload(self, payload: float) -> PayloadSlice:
        """Interpolate in payload once (set_payload), leaving a 2-D table for the step."""
        p = min(max(payload, self.payload[0]), self.payload[-1])
        i = min(int(np.searchsorted(self.payload, p, side="right")) - 1, len(self.payload) - 2)
        f = (p - self.payload[i]) / (self.payload[i + 1] - self.payload[i])
        lift = (1 - f) * self.lift[:, :, i] + f * self.lift[:, :, i + 1]
        slew = (1 - f) * self.slew[:, :, i] + f * self.slew[:, :, i + 1]
        return PayloadSlice(
            float(self.l3[0]),
            float(self.l3[1] - self.l3[0]),
            len(self.l3),
            float(self.theta2[0]),
            float(self.theta2[1] - self.theta2[0]),
            len(self.theta2),
            lift.tolist(),
            slew.tolist(),
        )


@dataclass(frozen=True)
class PayloadSlice:
    """2-D (l3, theta2) tables as nested lists of plain floats, uniform grids."""

    l3_0: float
    dl3: float
    n_l3: int
    th_0: float
    dth: float
    n_th: int
    lift: list
    slew: list

    def lookup(self, plane_table: list, l3: float, theta2: float) -> list[float]:
        """Bilinear interpolation (clamped to the grid) of every field."""
        i, j, w00, w01, w10, w11 = self.cell(l3, theta2)
        a, b = plane_table[i][j], plane_table[i][j + 1]
        c, d = plane_table[i + 1][j], plane_table[i + 1][j + 1]
        return [w00 * a[k] + w01 * b[k] + w10 * c[k] + w11 * d[k] for k in range(len(a))]

    def cell(self, l3: float, theta2: float) -> tuple[int, int, float, float, float, float]:
        """(i, j, w00, w01, w10, w11): the grid cell (clamped) and bilinear weights of corners
        [i][j], [i][j+1], [i+1][j], [i+1][j+1] (the plant interpolates its fields inline)."""
        u = (l3 - self.l3_0) / self.dl3
        i = int(u)
        i = 0 if i < 0 else self.n_l3 - 2 if i > self.n_l3 - 2 else i
        fu = u - i
        fu = 0.0 if fu < 0.0 else 1.0 if fu > 1.0 else fu
        w = (theta2 - self.th_0) / self.dth
        j = int(w)
        j = 0 if j < 0 else self.n_th - 2 if j > self.n_th - 2 else j
        fw = w - j
        fw = 0.0 if fw < 0.0 else 1.0 if fw > 1.0 else fw
        return i, j, (1 - fu) * (1 - fw), (1 - fu) * fw, fu * (1 - fw), fu * fw


def _key(machine):
    return (machine.plant, machine.geometry, machine.hardware, machine.limits, machine.rated_payload_kg)


@functools.lru_cache(maxsize=8)
def _build(key) -> ModalTable:
    """The table for ``key``: from the disk cache (:mod:`sim.modal_cache`) or computed (and stored)."""
    path = modal_cache.path_for(key)
    if path is not None:
        l3s, ths, pays = grid(_machine_of(key))
        n = (len(l3s), len(ths), len(pays), len(FIELDS))
        got = modal_cache.load(path, ((len(l3s),), (len(ths),), (len(pays),), n, n))
        if got is not None and all(np.array_equal(a, b) for a, b in zip(got, (l3s, ths, pays))):
            return ModalTable(*got)
    table = _compute(key)
    if path is not None:
        modal_cache.store(path, (table.l3, table.theta2, table.payload, table.lift, table.slew))
    return table


def _machine_of(key):
    plant, geometry, hardware, limits, rated = key

    class _M:  # the parts of a machine the table reads
        pass

    m = _M()
    m.plant, m.geometry, m.hardware, m.limits, m.rated_payload_kg = plant, geometry, hardware, limits, rated
    m.source = ""
    return m


def _compute(key) -> ModalTable:
    """One FE solve per grid point and plane."""
    m = _machine_of(key)
    l3s, ths, pays = grid(m)
    out = {}
    for plane in ("lift", "slew"):
        arr = np.empty((len(l3s), len(ths), len(pays), len(FIELDS)))
        for a, l3 in enumerate(l3s):
            for b, th in enumerate(ths):
                for c, p in enumerate(pays):
                    arr[a, b, c] = point(m, plane, float(l3), float(th), float(p))
        out[plane] = arr
    return ModalTable(l3s, ths, pays, out["lift"], out["slew"])


def modal_table(machine) -> ModalTable:
    """The table for ``machine`` (built once per distinct plant/geometry, then cached)."""
    return _build(_key(machine))
