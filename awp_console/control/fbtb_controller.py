"""The thesis's base-actuator controller (eq. 8) and our gain-scheduled variant.

``x_v = Kp (th_fd - th) + Kd (th_fd' - th') + x_vd + aux (P_d - P_act)`` (eq. 8) with
- the velocity feedforward ``x_vd = Dm th_fd' / (Cv sqrt(Ps - tau/Dm))`` (eq. 5, scaled by the
  code's ``aux1`` = 1; ``tau`` is the previous cycle's actuator torque, as in the code);
- the pressure feedback ``P_d = J th_fd''/Dm`` (eq. 6) and ``P_act`` (eq. 7) as the actuator
  model's fit reads it: ``J th''/Dm`` as the code computes it (``pressure_signal:
  rigid_estimate``), or the measured load pressure (``measured``, with the fit's own gain
  ``pressure_gain_V_Pa`` in place of aux). The rigid estimate cannot see the beam's elastic torque
  at the base, so on the consistent actuator (a velocity source, the base held clamped) it adds no
  damping; the measured pressure carries that torque, and feeding it back lets the base yield to
  the beam's swing (README, "The test bed");
- ``th_fd`` etc. the planned trajectory through a cascade of two robust notches (one cascade per
  channel: position, velocity, acceleration, as the code's ``digital_filters``).

Tunings: ``"2m"`` and ``"4m"`` (thesis section 2.3): fixed gains and notches; ``J`` as the code,
``Mbeam l_beam^2 / 3`` with ``l_beam`` updated to the nearest of 2, 3, 4 m as the length changes
(it omits most of the platform's inertia: about 43 % of the rigid value at 4 m).
The notches and pole ratios are fitted per actuator model (machine file ``controller.fits``:
``thesis_code``, the code as run; ``consistent``, the thesis's equations); the gains are the
thesis's in both.
``"scheduled"`` (ours): Kp, Kd and aux interpolated linearly with length between the two tunings
(the code's commented-out lines); notch frequencies, the planned-trajectory pole and the inertia
(the code's formula) from the model's table. It schedules on the nominal length
(``schedule_on: nominal``, the thesis-code fit) or on the inertia-equivalent length of the
commanded layout (``inertia_equivalent``, the consistent fit; ``schedule_length_m``: the fixed
length whose rigid inertia equals the present layout's; during mass shifting the 240 kg
platform lags the shifted beam mass, e.g. 2.56 m when the nominal length is 3.14 m, 4 s into a
7 s 2 -> 4 m translation). The layout is commanded, so the controller may know it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from awp_console.config.fbtb import Experiment
from awp_console.config.fbtb import FbtbController as ControllerParams
from awp_console.control.notch import NotchCascade
from awp_console.errors import InputError

TUNINGS = ("2m", "4m", "scheduled")


def _interp(x: float, xs: tuple[float, ...], ys: tuple[float, ...]) -> float:
    if x <= xs[0]:
        return ys[0]
    for i in range(1, len(xs)):
        if x <= xs[i]:
            f = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
            return ys[i - 1] + f * (ys[i] - ys[i - 1])
    return ys[-1]


@dataclass(frozen=True)
class JointMove:
    """The planned joint move (TeleGRIP's planner is undocumented: quintic, cubic or a step)."""

    start: float
    end: float
    duration_s: float
    profile: str = "quintic"

    @classmethod
    def from_experiment(cls, e: Experiment) -> JointMove:
        return cls(math.radians(e.start_deg), math.radians(e.target_deg), e.move_time_s, e.profile)

    def at(self, t: float) -> tuple[float, float, float]:
        """(position, velocity, acceleration) at time t from the start of the move."""
        d, T = self.end - self.start, self.duration_s
        if self.profile == "step" or T <= 0.0:
            return (self.end if t >= 0.0 else self.start), 0.0, 0.0
        if t <= 0.0:
            return self.start, 0.0, 0.0
        if t >= T:
            return self.end, 0.0, 0.0
        s = t / T
        if self.profile == "cubic":
            return (self.start + d * (3 * s * s - 2 * s**3), d * (6 * s - 6 * s * s) / T, d * (6 - 12 * s) / (T * T))
        return (
            self.start + d * (10 * s**3 - 15 * s**4 + 6 * s**5),
            d * (30 * s * s - 60 * s**3 + 30 * s**4) / T,
            d * (60 * s - 180 * s * s + 120 * s**3) / (T * T),
        )


@dataclass(frozen=True)
class Gains:
    Kp: float
    Kd: float
    aux: float
    notch_hz: tuple[float, float]
    pole_ratio: float
    inertia: float


class FbtbControl:
    """One controller instance per run: ``step(plan, measured, torque, length_m) -> x_v`` (volts).

    ``model``: the actuator model whose fitted notches, pole ratios and schedule the controller
    uses (``FbtbMachine.model``, the twin's; ``"consistent"``, the machine file's default twin,
    when not given). The gain sets are the thesis's in both."""

    def __init__(
        self,
        params: ControllerParams,
        tuning: str,
        dt: float,
        theta0: float,
        length_m: float,
        model: str = "consistent",
    ):
        if tuning not in TUNINGS:
            raise InputError(f"fbtb controller: unknown tuning {tuning!r}: expected one of {', '.join(TUNINGS)}")
        self.p = params
        self.model = model
        self.fit = params.fit(model)
        self._measured_p = self.fit.pressure_signal == "measured"
        self.tuning = tuning
        self.dt = dt
        self._length = length_m
        self.gains = self.gains_at(length_m)
        g = self.gains
        self._f = [NotchCascade(g.notch_hz, g.pole_ratio, dt, x0) for x0 in (theta0, 0.0, 0.0)]
        self.filtered = (theta0, 0.0, 0.0)

    def gains_at(self, length_m: float) -> Gains:
        p = self.p
        if self.tuning != "scheduled":
            t, nf = p.tunings[self.tuning], self.fit.tunings[self.tuning]
            l_beam = min(p.inertia_lengths_m, key=lambda v: abs(v - length_m))
            J = p.inertia_mass_kg * l_beam * l_beam / 3.0  # the code's Jbeam
            notch = (nf.notch_hz[0], nf.notch_hz[1])  # the file holds exactly two (schema: length=2)
            return Gains(t.Kp_V_rad, t.Kd_V_s_rad, self._aux(t.aux_V_m2_N), notch, nf.pole_ratio, J)
        t2, t4 = p.tunings["2m"], p.tunings["4m"]
        f = min(1.0, max(0.0, (length_m - t2.length_m) / (t4.length_m - t2.length_m)))

        def mix(a: float, b: float) -> float:
            return a + f * (b - a)

        s = self.fit.scheduled
        notch = (_interp(length_m, s.length_m, s.notch1_hz), _interp(length_m, s.length_m, s.notch2_hz))
        ratio = _interp(length_m, s.length_m, s.pole_hz) / notch[0]
        return Gains(
            mix(t2.Kp_V_rad, t4.Kp_V_rad),
            mix(t2.Kd_V_s_rad, t4.Kd_V_s_rad),
            self._aux(mix(t2.aux_V_m2_N, t4.aux_V_m2_N)),
            notch,
            ratio,
            _interp(length_m, s.length_m, s.inertia_kg_m2),
        )

    def _aux(self, thesis_aux: float) -> float:
        """The pressure-feedback gain: the fit's when it gives one, else the tuning's (thesis)."""
        return self.fit.pressure_gain_V_Pa or thesis_aux

    @property
    def needs_pressure(self) -> bool:
        """True when eq. 7's P_act is the measured load pressure (``step(..., pressure_Pa=)``)."""
        return self._measured_p

    def step(
        self,
        plan: tuple[float, float, float],
        measured: tuple[float, float, float],
        torque_Nm: float,
        length_m: float,
        schedule_length_m: float | None = None,
        pressure_Pa: float | None = None,
    ) -> float:
        """``length_m``: the nominal length (2 + 2 * extension fraction; the code's l_beam update
        uses it); ``schedule_length_m``: the inertia-equivalent length of the commanded layout
        (``FbtbPlant.inertia_length_m``), which the scheduled variant schedules on when its
        model's fit says ``schedule_on: inertia_equivalent``; otherwise (and when not given) it
        schedules on ``length_m``. ``pressure_Pa``: the measured load pressure, eq. 7's P_act
        when the fit says ``pressure_signal: measured`` (required then)."""
        if (
            self.tuning == "scheduled"
            and schedule_length_m is not None
            and self.fit.schedule_on == "inertia_equivalent"
        ):
            length_m = schedule_length_m
        if abs(length_m - self._length) > 1e-4:
            self._length = length_m
            self.gains = self.gains_at(length_m)
            if self.tuning == "scheduled":
                for f in self._f:
                    f.retune(self.gains.notch_hz, self.gains.pole_ratio)
        g, p = self.gains, self.p
        fx, fv, fa = (f.step(u) for f, u in zip(self._f, plan))
        self.filtered = (fx, fv, fa)
        th, thd, thdd = measured
        dm = p.Dm_m3_rad
        head = p.supply_pressure_Pa - torque_Nm / dm
        xvd = (
            p.feedforward_gain * dm * fv / (p.Cv_m3_s_V_Pa05 * math.sqrt(head if head > 0.0 else 0.0) + 1e-30)
        )  # eq. 5
        if self._measured_p:
            if pressure_Pa is None:
                raise InputError(
                    "fbtb controller: the fit's pressure_signal is 'measured' but no load "
                    "pressure was given (step(..., pressure_Pa=...))"
                )
            dp = g.inertia * fa / dm - pressure_Pa  # eqs. 6-7: P_d - P_act, P_act measured
        else:
            dp = g.inertia * (fa - thdd) / dm  # eqs. 6-7: P_d - P_act, P_act = J th''/Dm
        return g.Kp * (fx - th) + g.Kd * (fv - thd) + xvd + g.aux * dp  # eq. 8
