"""Sensors of the twin: sampled at their rate, seeded noise, quantization and latency.

A channel is sampled every ``every`` plant steps (its rate must divide the plant rate); a
sample measured at t becomes visible at t + latency, stamped with t (the ECU knows its age).
Noise comes from a per-channel ``random.Random`` so channels do not disturb each other's streams.
"""

from __future__ import annotations

import random
from collections import deque

from awp_console.errors import ConfigError
from awp_console.link.signals import AccelSample, Reading


def steps_per_sample(rate_hz: float, step_s: float, where: str) -> int:
    n = round(1.0 / (rate_hz * step_s))
    if n < 1 or abs(n * rate_hz * step_s - 1.0) > 1e-6:
        raise ConfigError("", where, f"rate {rate_hz} Hz is not a whole fraction of the plant "
                          f"rate {1.0 / step_s:g} Hz")
    return n


def quantize(v: float, lsb: float) -> float:
    return round(v / lsb) * lsb if lsb > 0.0 else v


class Channel:
    """One scalar sensor."""

    __slots__ = ("every", "noise", "lsb", "latency", "rng", "pending", "latest")

    def __init__(self, spec, step_s: float, seed: int, where: str, initial: float = 0.0):
        self.every = steps_per_sample(spec.rate_hz, step_s, where)
        self.noise = spec.noise_std
        self.lsb = spec.quantization
        self.latency = spec.latency_s
        self.rng = random.Random(seed)
        self.pending: deque = deque()
        self.latest = Reading(quantize(initial, self.lsb), 0.0)

    def sample(self, t: float, value: float) -> None:
        self.poll(t)  # keeps the queue short when nobody reads
        if self.noise > 0.0:
            value += self.rng.gauss(0.0, self.noise)
        self.pending.append((t + self.latency, quantize(value, self.lsb), t))

    def poll(self, now: float) -> Reading:
        p = self.pending
        while p and p[0][0] <= now + 1e-9:
            _, v, t = p.popleft()
            self.latest = Reading(v, t)
        return self.latest


class AccelChannel:
    """3-axis accelerometer: every sample that became visible since the last poll (at most the
    last ``MAX_BACKLOG`` samples are kept for a reader that never polls)."""

    MAX_BACKLOG = 4096

    __slots__ = ("every", "noise", "lsb", "latency", "rng", "pending")

    def __init__(self, spec, step_s: float, seed: int, where: str):
        self.every = steps_per_sample(spec.rate_hz, step_s, where)
        self.noise = spec.noise_std
        self.lsb = spec.quantization
        self.latency = spec.latency_s
        self.rng = random.Random(seed)
        self.pending: deque = deque(maxlen=self.MAX_BACKLOG)

    def sample(self, t: float, ax: float, ay: float, az: float) -> None:
        g, n, q = self.rng.gauss, self.noise, self.lsb
        if n > 0.0:
            ax += g(0.0, n)
            ay += g(0.0, n)
            az += g(0.0, n)
        self.pending.append((t + self.latency, AccelSample(t, quantize(ax, q), quantize(ay, q), quantize(az, q))))

    def poll(self, now: float) -> tuple[AccelSample, ...]:
        p = self.pending
        out = []
        while p and p[0][0] <= now + 1e-9:
            out.append(p.popleft()[1])
        return tuple(out)
