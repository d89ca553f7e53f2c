"""Sensors of the twin: sampled at their rate, seeded noise, quantization and latency.

A channel is sampled every ``every`` plant steps (its rate must divide the plant rate); a
sample measured at t becomes visible at t + latency, stamped with t (the ECU knows its age).
Noise comes from a per-channel ``random.Random`` so channels do not disturb each other's streams;
its Gaussian deviates are drawn in blocks (:func:`refill_normals`, the same stream as
``rng.gauss``) into the channel's ``z`` list, the only place they may be taken from.
"""

from __future__ import annotations

import random
from collections import deque
from math import cos, log, sin, sqrt

from awp_console.errors import ConfigError
from awp_console.signals import AccelSample, Reading

G_MPS2 = 9.80665  # standard gravity (the plant's G)


def steps_per_sample(rate_hz: float, step_s: float, where: str) -> int:
    n = round(1.0 / (rate_hz * step_s))
    if n < 1 or abs(n * rate_hz * step_s - 1.0) > 1e-6:
        raise ConfigError("", where, f"rate {rate_hz} Hz is not a whole fraction of the plant rate {1.0 / step_s:g} Hz")
    return n


def quantize(v: float, lsb: float) -> float:
    return round(v / lsb) * lsb if lsb > 0.0 else v


TWOPI = 2.0 * 3.141592653589793  # random.TWOPI
GAUSS_BLOCK = 64  # unit deviates drawn per refill


def refill_normals(rng: random.Random, z: list, k: int = GAUSS_BLOCK) -> None:
    """Put the next ``k`` (even) unit normal deviates of ``rng`` in front of ``z``, the next one
    last, so that ``z.pop()`` yields them in order: the stream of successive
    ``rng.gauss(0.0, 1.0)`` calls, by the same arithmetic (``gauss(mu, sigma)`` is
    ``mu + z * sigma``). One call per block instead of a Python call per deviate."""
    random_ = rng.random
    out = []
    nxt = rng.gauss_next
    if nxt is not None:  # a deviate left over by an earlier rng.gauss() call comes first
        rng.gauss_next = None
        out.append(nxt)
    for _ in range(k // 2):
        x2pi = random_() * TWOPI
        g2rad = sqrt(-2.0 * log(1.0 - random_()))
        out.append(cos(x2pi) * g2rad)
        out.append(sin(x2pi) * g2rad)
    out.reverse()
    z[0:0] = out


class Channel:
    """One scalar sensor."""

    __slots__ = ("every", "noise", "lsb", "latency", "rng", "pending", "latest", "z")

    def __init__(self, spec, step_s: float, seed: int, where: str, initial: float = 0.0):
        self.every = steps_per_sample(spec.rate_hz, step_s, where)
        self.noise = spec.noise_std
        self.lsb = spec.quantization
        self.latency = spec.latency_s
        self.rng = random.Random(seed)
        self.pending: deque = deque()
        self.latest = Reading(quantize(initial, self.lsb), 0.0)
        self.z: list = []  # unit deviates of rng, next last (refill_normals); draw only from here

    def sample(self, t: float, value: float) -> None:
        p = self.pending
        if p:  # poll(t), inlined: keeps the queue short when nobody reads
            lim = t + 1e-9
            while p and p[0][0] <= lim:
                _, v, ts = p.popleft()
                self.latest = Reading(v, ts)
        if self.noise > 0.0:
            z = self.z
            if not z:
                refill_normals(self.rng, z)
            value += 0.0 + z.pop() * self.noise  # rng.gauss(0.0, noise)
        lsb = self.lsb
        p.append((t + self.latency, round(value / lsb) * lsb if lsb > 0.0 else value, t))

    def poll(self, now: float) -> Reading:
        p = self.pending
        if p:
            lim = now + 1e-9
            while p and p[0][0] <= lim:
                _, v, t = p.popleft()
                self.latest = Reading(v, t)
        return self.latest


class AccelChannel:
    """The tip accelerometer as fitted: a 3-axis MEMS unit on the basket, at ``mount_offset_m``
    (basket frame) from the tip point, reporting specific force (gravity included: about
    (0, 0, +9.81) m/s^2 at rest) in the basket frame (x along the basket's heading
    theta1 + theta5, y to its left, z up; the twin's leveller keeps the basket level, so there
    is no tilt to add).

    :meth:`sample` takes the tip point's acceleration in the turntable frame (x along the boom,
    as the plant computes it, gravity not in); the channel turns it by theta5 into the basket
    frame, adds the offset's share of the basket's yaw motion (angular acceleration and
    centripetal, from second differences of the yaw at the sample rate) and gravity, then noise
    and quantization. Each sample comes with the basket's pose at its time (theta1, theta5);
    ``yaw0_rad`` is the basket heading theta1 + theta5 at the start.

    Every sample that became visible since the last poll is returned (at most the last
    ``MAX_BACKLOG`` samples are kept for a reader that never polls).
    """

    MAX_BACKLOG = 4096

    __slots__ = ("every", "noise", "lsb", "latency", "rng", "pending", "z", "offset", "h", "yaw_hist")

    def __init__(self, spec, step_s: float, seed: int, where: str, yaw0_rad: float = 0.0):
        self.every = steps_per_sample(spec.rate_hz, step_s, where)
        self.noise = spec.noise_std
        self.lsb = spec.quantization
        self.latency = spec.latency_s
        self.rng = random.Random(seed)
        self.pending: deque = deque(maxlen=self.MAX_BACKLOG)
        self.z: list = []  # unit deviates of rng, next last (refill_normals)
        off = tuple(float(v) for v in getattr(spec, "mount_offset_m", (0.0, 0.0, 0.0)))
        self.offset = off if any(off) else None
        self.h = self.every * step_s
        self.yaw_hist = (yaw0_rad, yaw0_rad)  # basket heading theta1 + theta5 two and one samples back

    def sample(self, t: float, ax: float, ay: float, az: float, theta1: float = 0.0, theta5: float = 0.0) -> None:
        """One sample of the tip's acceleration (turntable frame, gravity not in) at the basket
        pose (theta1, theta5) of its time."""
        if theta5:  # turntable frame -> basket frame: turn by -theta5
            c, s = cos(theta5), sin(theta5)
            ax, ay = c * ax + s * ay, -s * ax + c * ay
        if self.offset is not None:  # the mount's share of the basket's yaw motion
            y2, y1 = self.yaw_hist
            y0 = theta1 + theta5
            self.yaw_hist = (y1, y0)
            h = self.h
            alpha = (y0 - 2.0 * y1 + y2) / (h * h)  # centred one sample back, as the tip's
            rate = (y0 - y2) / (2.0 * h)
            rx, ry, _ = self.offset
            ax += -alpha * ry - rate * rate * rx
            ay += alpha * rx - rate * rate * ry
        az += G_MPS2  # specific force: the sensor feels the support holding it up
        n, q = self.noise, self.lsb
        if n > 0.0:
            z = self.z
            if len(z) < 3:
                refill_normals(self.rng, z)
            ax += 0.0 + z.pop() * n
            ay += 0.0 + z.pop() * n
            az += 0.0 + z.pop() * n
        if q > 0.0:
            ax, ay, az = round(ax / q) * q, round(ay / q) * q, round(az / q) * q
        self.pending.append((t + self.latency, AccelSample(t, ax, ay, az)))

    def poll(self, now: float) -> tuple[AccelSample, ...]:
        p = self.pending
        if not p:
            return ()
        lim = now + 1e-9
        out = []
        while p and p[0][0] <= lim:
            out.append(p.popleft()[1])
        return tuple(out)
