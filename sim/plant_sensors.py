"""The twin's sensor glue: true values recorded by the step -> the sensor channels -> frames.
(The reference plant's path; the production plant does the same arithmetic inside its step,
:mod:`sim.plant_step`, and uses these channels only for their generators and initial readings.)

The step records the accelerometer's noise-free samples and the other channels' readings (noise
and quantisation applied by the step, from the channels' own generators, :mod:`sim.noise_streams`);
:meth:`PlantSensors.take` hands them, in time order, to the channels of :mod:`sim.sensors`
(the accelerometer's adds its noise and quantisation) and queues them for their latency.
:meth:`PlantSensors.take_true` is the plain path for noise-free values (the reference step). The valve-status flows travel with the
port pressures (same latency), so their channels' own queues are not used; the pressure noise
comes from valve 0's stream, after its flow noise.
"""

from __future__ import annotations

from collections import deque

from awp_console.signals import Reading, SensorFrame, ValveStatus
from awp_console.sim.plant_layout import ACC_REC, SAMPLE_REC, TRUE_REC
from awp_console.sim.sensors import AccelChannel, Channel, refill_normals

TRIM = 16  # queued samples per channel before take() polls the queues itself


class PlantSensors:
    """The channels of one plant, seeded from the plant's seed."""

    def __init__(
        self, machine, dt: float, seed: int, l_ab: float, tele: float, slew: float, yaw: float, payload_kg: float
    ):
        s, seed = machine.sensors, seed * 1000
        self.s_lift = Channel(s.lift_laser, dt, seed + 1, "sensors.lift_laser", l_ab)
        self.s_tele = Channel(s.tele_laser, dt, seed + 2, "sensors.tele_laser", tele)
        self.s_slew = Channel(s.slew_encoder, dt, seed + 3, "sensors.slew_encoder", slew)
        self.s_yaw = Channel(s.yaw_encoder, dt, seed + 4, "sensors.yaw_encoder", yaw)
        self.s_acc = AccelChannel(s.tip_accelerometer, dt, seed + 5, "sensors.tip_accelerometer", slew + yaw)
        self.s_valve = [Channel(s.valve_status, dt, seed + 10 + i, "sensors.valve_status") for i in range(4)]
        ps = machine.plant.pressure_sensor
        self.p_noise, self.p_lsb = ps.noise_std, ps.quantization
        self.s_load = Channel(machine.plant.load_cell, dt, seed + 6, "plant.load_cell", payload_kg)
        self.tilt_deg = 0.0  # the chassis stands level (an injected fault tilts it, sim/faults.py)
        self.valve_latest: tuple[ValveStatus, ...] = tuple(ValveStatus(0.0, 0.0, 0.0) for _ in range(4))
        self.valve_pending: deque = deque()  # (due, t, 4 flows + 4 x (p_a, p_b)) per sample
        self._polled = (self.s_slew, self.s_lift, self.s_tele, self.s_yaw)
        self._queued = (self.s_lift, self.s_tele, self.s_slew, self.s_yaw)
        self._valve_lat = self.s_valve[0].latency
        self.every_sample = self.s_lift.every
        for ch in (self.s_tele, self.s_slew, self.s_yaw) + tuple(self.s_valve):
            if ch.every != self.every_sample or ch.latency != self._valve_lat and ch in self.s_valve:
                raise ValueError(
                    "the twin samples lasers, encoders and valve status at one rate "
                    f"(sensors.lift_laser: every {self.every_sample} steps)"
                )

    def noisy_channels(self) -> list:
        """The channels whose noise the step applies, in sim.plant_layout.CHANNELS order."""
        return [self.s_lift, self.s_tele, self.s_slew, self.s_yaw, *self.s_valve, self.s_load]

    def take(self, acc: list, samples: list) -> None:
        """Hand the step's records on (flat lists of floats, ACC_REC / SAMPLE_REC per record)."""
        s_acc = self.s_acc
        for o in range(0, len(acc), ACC_REC):
            s_acc.sample(acc[o], acc[o + 1], acc[o + 2], acc[o + 3], acc[o + 4], acc[o + 5])
        if not samples:
            return
        vp, vl = self.valve_pending, self._valve_lat
        lift, tele, slew, yaw = self._queued
        for o in range(0, len(samples), SAMPLE_REC):
            t = samples[o]
            # Channel.sample's queues, the values already readings; frame() polls them (the
            # latest due entry wins either way), here only a queue nobody reads is trimmed
            lift.pending.append((t + lift.latency, samples[o + 1], t))
            tele.pending.append((t + tele.latency, samples[o + 2], t))
            slew.pending.append((t + slew.latency, samples[o + 3], t))
            yaw.pending.append((t + yaw.latency, samples[o + 4], t))
            if samples[o + 5]:
                load = self.s_load
                load.pending.append((t + load.latency, samples[o + 6], t))
            vp.append((t + vl, t, samples[o + 7 : o + 19]))
            if len(vp) > TRIM:
                self._trim(t)

    def _trim(self, t: float) -> None:
        self._poll_valves(t)
        for ch in self._queued + (self.s_load,):
            ch.poll(t)

    def take_true(self, acc: list, samples: list, payload_kg: float) -> None:
        """As :meth:`take` for noise-free records (ACC_REC / TRUE_REC per record): the
        channels add their noise and quantisation."""
        s_acc = self.s_acc
        for o in range(0, len(acc), ACC_REC):
            s_acc.sample(acc[o], acc[o + 1], acc[o + 2], acc[o + 3], acc[o + 4], acc[o + 5])
        for o in range(0, len(samples), TRUE_REC):
            self._sample(samples[o : o + TRUE_REC], payload_kg)

    def _sample(self, r: list, payload_kg: float) -> None:
        t = r[0]
        self.s_lift.sample(t, r[1])
        self.s_tele.sample(t, r[2])
        self.s_slew.sample(t, r[3])
        self.s_yaw.sample(t, r[4])
        if int(r[17]) % self.s_load.every == 0:
            self.s_load.sample(t, payload_kg)
        if self.valve_pending:
            self._poll_valves(t)
        n, q = self.p_noise, self.p_lsb
        valves = self.s_valve
        z0 = valves[0].z
        flows, press = [], []
        for i in range(4):
            f = r[5 + i]
            ch = valves[i]
            if ch.noise > 0.0:
                z = ch.z
                if not z:
                    refill_normals(ch.rng, z)
                f += 0.0 + z.pop() * ch.noise
            lsb = ch.lsb
            if lsb > 0.0:
                f = round(f / lsb) * lsb
            pa, pb = r[9 + 2 * i], r[10 + 2 * i]
            if n > 0.0:
                if len(z0) < 2:
                    refill_normals(valves[0].rng, z0)
                pa += 0.0 + z0.pop() * n  # rng.gauss(0.0, n)
                pb += 0.0 + z0.pop() * n
            flows.append(f)
            press += [round(pa / q) * q if q else pa, round(pb / q) * q if q else pb]
        self.valve_pending.append((t + self._valve_lat, t, flows + press))

    def frame(self, now: float) -> SensorFrame:
        """What the ECU sees now: latest visible readings, accel samples since the last call."""
        vp = self.valve_pending
        if vp and vp[0][0] <= now + 1e-9:
            self._poll_valves(now)
        lim = now + 1e-9
        for ch in self._polled:  # Channel.poll(now), inlined
            p = ch.pending
            while p and p[0][0] <= lim:
                _, v, t = p.popleft()
                ch.latest = Reading(v, t)
        return SensorFrame(
            now,
            self.s_slew.latest,
            self.s_lift.latest,
            self.s_tele.latest,
            self.s_yaw.latest,
            self.s_acc.poll(now),
            self.valve_latest,
            load_kg=self.s_load.poll(now),
            tilt_deg=Reading(self.tilt_deg, now),
        )

    def _poll_valves(self, now: float) -> None:
        """The valve-status sample due by ``now`` (one queue entry per sample event, in time order)."""
        p = self.valve_pending
        lim = now + 1e-9
        last = None
        while p and p[0][0] <= lim:
            last = p.popleft()
        if last is not None:
            _, ts, r = last
            self.valve_latest = (
                ValveStatus(r[0], r[4], r[5], 0, ts),
                ValveStatus(r[1], r[6], r[7], 0, ts),
                ValveStatus(r[2], r[8], r[9], 0, ts),
                ValveStatus(r[3], r[10], r[11], 0, ts),
            )
