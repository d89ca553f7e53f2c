"""The plant step written plainly: one axis, one mode at a time, no inlining, no unrolling.

:class:`ReferencePlant` is an :class:`sim.awp.AwpPlant` whose ``run_steps`` and modal refresh
are the readable versions of the production ones (the same model, the same order of operations
where it matters). It is slow on purpose; tests run it beside the production plant and demand
every state equal to 1e-12 (tests/test_sim_reference.py). Change the model here first, then
make the production step match.
"""

from __future__ import annotations

import math

from awp_console.sim.hydraulics import SpoolZoh, compensator_factor, stroke_increment
from awp_console.sim.plant_base import PlantBase
from awp_console.sim.plant_layout import G

LIFT, SLEW = 0, 1  # the two planes of the boom's modal model
SLEW_AXIS, LIFT_AXIS, TELE_AXIS, YAW_AXIS = 0, 1, 2, 3


def spool_step(sp, y: float, v: float, u: float) -> tuple[float, float]:
    """One exact (ZOH) step of the valve spool; an idle spool close to neutral snaps to it."""
    yn = sp.a11 * y + sp.a12 * v + sp.b1 * u
    vn = sp.a21 * y + sp.a22 * v + sp.b2 * u
    if u == 0.0 and abs(yn) < 1e-12 and abs(vn) < 1e-9:
        yn = vn = 0.0
    return yn, vn


def stroke_step(
    x: float, y0: float, y1: float, dt: float, gains: tuple[float, float], stops: tuple[float, float]
) -> tuple[float, bool]:
    """(new position, at a stop) of an actuator whose flow fraction went from y0 to y1."""
    lo, hi = stops
    xn = x + stroke_increment(y0, y1, dt, gains[0], gains[1])
    if lo < xn < hi:
        return xn, False
    if xn >= hi and y1 > 0.0:
        return hi, True
    if xn <= lo and y1 < 0.0:
        return lo, True
    return xn, False


def oscillator_step(
    zoh: tuple[float, float, float, float], q: float, v: float, equilibrium: float
) -> tuple[float, float]:
    """One exact step of x'' + 2 zeta w x' + w^2 (x - equilibrium) = 0."""
    z11, z12, z21, z22 = zoh
    d = q - equilibrium
    return equilibrium + z11 * d + z12 * v, z21 * d + z22 * v


def oscillator_zoh(w: float, zeta: float, dt: float) -> tuple[float, float, float, float]:
    """Transition matrix (row-major) of the damped oscillator over dt."""
    s = zeta * w
    wd = w * math.sqrt(1.0 - zeta * zeta)
    e = math.exp(-s * dt)
    c, sn = math.cos(wd * dt), math.sin(wd * dt)
    return (e * (c + s / wd * sn), e * sn / wd, -e * w * w / wd * sn, e * (c - s / wd * sn))


def holding_pressures(force: float, area_a: float, area_b: float) -> tuple[float, float]:
    """(p_a, p_b) that hold ``force`` (positive pushes out of side a)."""
    return (force / area_a, 0.0) if force >= 0.0 else (0.0, -force / area_b)


class ReferencePlant(PlantBase):
    """The twin with the plain step and refresh, state in plain attributes."""

    def __init__(self, machine, *, initial=None, payload_kg: float | None = None, seed: int | None = None):
        super().__init__(machine, initial=initial, payload_kg=payload_kg, seed=seed)
        v = machine.plant.valves
        self.spool = SpoolZoh.build(v.bandwidth_hz, v.damping, self.dt)
        self.ps, self.margin = v.supply_pressure_Pa, v.compensator_margin_Pa
        self._stop_band = tuple((lo + 1e-12, hi - 1e-12) for lo, hi in self.stops)  # at a stop
        (self._area00, _), (self._area10, self._area11), (self._area20, self._area21), _ = self.area
        prm = self.params
        self.tele_mass_moment, self.tele_tip_stage, self.basket_kg = (
            prm.tele_mass_moment,
            prm.tele_tip_stage,
            prm.basket_kg,
        )
        self.refresh_every, self.accel_every, self.sample_every = prm.every
        self._acc_lag = prm.acc_h
        self._acc_k = 1.0 / (prm.acc_h * prm.acc_h)
        self.last_accel = (0.0, 0.0, 0.0)
        self.reset(initial, self._payload0)

    def _make_sensors(self) -> None:
        super()._make_sensors()
        self.sensors.take_true([], self._sample_record(), self.payload_kg)

    def _invalidate_modal(self) -> None:
        self._modal_l3 = self._modal_th2 = None

    # -- the modal refresh ----------------------------------------------------------------
    def _refresh(self) -> None:
        l3 = self.l3_ret + self.tele_ratio * self.pos[2]
        th2 = self.th2
        if l3 != self._modal_l3 or th2 != self._modal_th2:
            self._refresh_modal(l3, th2)
        ps = self.ps
        dynamic = [
            holding_pressures(self._mS * self.qS / self._area00, 1.0, 1.0),
            holding_pressures(
                self.f_static_lift - self._mL * (self.qL - self.qsL) / self.lever, self._area10, self._area11
            ),
            self._static[2],
            (0.0, 0.0),
        ]
        comp = list(self._comp_free)
        press = []
        for i in range(4):
            x, (lo, hi) = self.pos[i], self._stop_band[i]
            da, db = dynamic[i]
            hit_hi = x >= hi and self.y[i] > 0.0
            hit_lo = x <= lo and self.y[i] < 0.0
            if hit_hi or hit_lo:
                pa, pb = self._static[i]
                if hit_hi:
                    pa = da = ps
                if hit_lo:
                    pb = db = ps
                comp[i] = (compensator_factor(ps - pa, self.margin), compensator_factor(ps - pb, self.margin))
            press.append((min(da, ps), min(db, ps)))
        self.press = press
        self.comp = comp

    def _refresh_modal(self, l3: float, th2: float) -> None:
        sl = self.slice
        wL, zL, gL, qsg, jL, mL = sl.lookup(sl.lift, l3, th2)
        wS, zS, gS, _, jS, mS = sl.lookup(sl.slew, l3, th2)
        self.mode = (wL, zL, wS, zS)
        self.gamL, self.gamS = gL / (wL * wL), gS / (wS * wS)
        self.qsL = qsg * G * math.sin(th2)
        self.jL, self.jS = jL, jS
        self._mL, self._mS = mL, mS
        self.lever = self.geom.dl_ab_dtheta2(th2)
        self.zohL = oscillator_zoh(wL, zL, self.dt)
        self.zohS = oscillator_zoh(wS, zS, self.dt)
        ft = G * math.cos(th2) * (self.tele_mass_moment + self.tele_tip_stage * (self.basket_kg + self.payload_kg))
        # statics: the weight moment about the pivot over the cylinder's lever arm
        m0, m1 = self.params.boom_moment
        reach_per_l = -math.sin(th2)  # horizontal distance per metre along the boom
        weight_moment = G * reach_per_l * (m0 + m1 * l3 + (self.basket_kg + self.payload_kg) * l3)
        self.f_static_lift = weight_moment / self.lever
        s1 = holding_pressures(self.f_static_lift, self._area10, self._area11)
        s2 = holding_pressures(ft, self._area20, self._area21)
        self._static = ((0.0, 0.0), s1, s2, (0.0, 0.0))
        ps, m = self.ps, self.margin
        self._press2 = (min(s2[0], ps), min(s2[1], ps))
        free = compensator_factor(ps, m)
        self._comp_free = (
            (free, free),
            (compensator_factor(ps - s1[0], m), compensator_factor(ps - s1[1], m)),
            (compensator_factor(ps - s2[0], m), compensator_factor(ps - s2[1], m)),
            (free, free),
        )
        self._modal_l3, self._modal_th2 = l3, th2

    # -- the step -------------------------------------------------------------------------
    def _one_step(self) -> None:
        dt = self.dt
        for i in range(4):
            u, y, v = self.u[i], self.y[i], self.yv[i]
            if u == 0.0 and y == 0.0 and v == 0.0:
                continue  # an idle valve at neutral stays there
            yn, self.yv[i] = spool_step(self.spool, y, v, u)
            if y != 0.0 or yn != 0.0:
                gains = (self.gains[i][0] * self.comp[i][0], self.gains[i][1] * self.comp[i][1])
                self.pos[i], self.at_stop[i] = stroke_step(self.pos[i], y, yn, dt, gains, self.stops[i])
            self.y[i] = yn
        self.th2 = self.geom.theta2(self.pos[LIFT_AXIS])
        # rigid angular accelerations of the two planes: second differences of the joint angles
        h2a, h2b = self.th2_hist
        h1a, h1b = self.th1_hist
        acc_lift = (self.th2 - 2.0 * h2a + h2b) / (dt * dt)
        acc_slew = (self.pos[SLEW_AXIS] - 2.0 * h1a + h1b) / (dt * dt)
        self.th2_hist = (self.th2, h2a)
        self.th1_hist = (self.pos[SLEW_AXIS], h1a)
        self.qL, self.vL = oscillator_step(self.zohL, self.qL, self.vL, self.qsL - self.gamL * acc_lift)
        self.qS, self.vS = oscillator_step(self.zohS, self.qS, self.vS, -self.gamS * acc_slew)
        self.n += 1

    def _sample_accel(self) -> None:
        tip = self._tip_world()
        (x2, y2, z2), (x1, y1, z1) = self.acc_hist
        k = self._acc_k
        ax, ay, az = (tip[0] - 2 * x1 + x2) * k, (tip[1] - 2 * y1 + y2) * k, (tip[2] - 2 * z1 + z2) * k
        s1, c1 = math.sin(self.pos[SLEW_AXIS]), math.cos(self.pos[SLEW_AXIS])
        a = (c1 * ax + s1 * ay, -s1 * ax + c1 * ay, az)  # into the turntable frame
        self.acc_hist = [self.acc_hist[1], tip]
        # the difference is centred one period back
        pose = (self.pos[SLEW_AXIS], self.pos[3])  # theta1, theta5: the channel turns into the basket frame
        self.sensors.take_true([self.t_s - self._acc_lag, *a, *pose], [], self.payload_kg)
        self.last_accel = a

    def run_steps(self, n: int) -> None:
        for _ in range(max(0, n)):
            self._one_step()
            k = self.n
            if k % self.refresh_every == 0:
                self._refresh()
            if k % self.accel_every == 0:
                self._sample_accel()
            if k % self.sample_every == 0:
                self.sensors.take_true([], self._sample_record(), self.payload_kg)
