"""Gaussian noise for the sensor channels the step samples: per channel, the deviates that
successive ``rng.gauss(0.0, 1.0)`` calls (and :func:`sim.sensors.refill_normals`) would give,
drawn ahead into a buffer the step reads with a cursor.

Compiled, the uniform numbers come in bulk from ``rng.getrandbits`` (the same Mersenne Twister
words ``rng.random()`` uses, in the same order) and the Box-Muller pairs are made by
:func:`box_muller`; as Python, from ``rng.random()``. Either way the stream is ``rng.gauss``'s.
"""

from __future__ import annotations

import random
from math import cos, log, pi, sin, sqrt

import numpy as np

TWOPI = 2.0 * pi
BLOCK = 1024  # deviates drawn per refill (at least)


def box_muller(words, out, o: int) -> None:
    """Deviates from 32-bit words (4 per pair, as random.random() takes two words per
    number): out[o], out[o + 1], ... = the rng.gauss stream (random.gauss's arithmetic)."""
    for i in range(len(words) // 4):
        w = 4 * i
        r1 = ((words[w] >> 5) * 67108864.0 + (words[w + 1] >> 6)) * (1.0 / 9007199254740992.0)
        r2 = ((words[w + 2] >> 5) * 67108864.0 + (words[w + 3] >> 6)) * (1.0 / 9007199254740992.0)
        x2pi = r1 * TWOPI
        g2rad = sqrt(-2.0 * log(1.0 - r2))
        out[o + 2 * i] = cos(x2pi) * g2rad
        out[o + 2 * i + 1] = sin(x2pi) * g2rad


class NoiseStreams:
    """Deviate buffers ``Z[c]`` with cursors ``H[c]`` for the channels' generators (None: no
    noise). ``ensure(samples, accels)`` makes room for that many more sample and accelerometer
    events; the step takes at most ``per_sample[c]`` deviates per sample event and
    ``per_accel[c]`` per accelerometer event from channel c (``used(samples, accels)`` after)."""

    def __init__(
        self,
        rngs: list[random.Random | None],
        per_sample: list[int],
        compiled_bm=None,
        per_accel: list[int] | None = None,
    ):
        for r in rngs:
            if r is not None and r.gauss_next is not None:
                raise ValueError("noise stream: the generator holds a pending gauss() deviate")
        self.rngs, self.per_sample = rngs, per_sample
        self.per_accel = per_accel or [0] * len(rngs)
        self.bm = compiled_bm  # the compiled box_muller, or None: Python lists
        n = len(rngs)
        self.fill = [0] * n  # deviates in each buffer
        if self.bm is None:
            self.Z: list | np.ndarray = [[] for _ in range(n)]
            self.H: list | np.ndarray = [0] * n
        else:
            self.Z = np.zeros((n, 4 * BLOCK))
            self.H = np.zeros(n, dtype=np.int64)
        self.budget = 0  # sample events covered
        self.budget_accel = 0  # accelerometer events covered

    def ensure(self, samples: int, accels: int = 0) -> None:
        if samples <= self.budget and accels <= self.budget_accel:
            return
        want, want_a = max(samples, BLOCK // 4), max(accels, BLOCK // 4)
        for c, rng in enumerate(self.rngs):
            need = want * self.per_sample[c] + want_a * self.per_accel[c]
            if rng is None or need == 0:
                continue
            h = int(self.H[c])
            left = self.fill[c] - h
            # draw a block more than needed, in pairs; none if the buffer holds that already (the
            # load cell's channel, read on one sample event in ten, keeps a long rest after a long step)
            k = max(0, need - left + BLOCK)
            k += k % 2
            if self.bm is None:
                z = self.Z[c][h : self.fill[c]]
                random_ = rng.random
                for _ in range(k // 2):
                    x2pi = random_() * TWOPI
                    g2rad = sqrt(-2.0 * log(1.0 - random_()))
                    z.append(cos(x2pi) * g2rad)
                    z.append(sin(x2pi) * g2rad)
                self.Z[c] = z
            else:
                Z = self.Z
                if left + k > Z.shape[1]:
                    Z = np.zeros((Z.shape[0], 2 * (left + k)))
                    Z[:, : self.Z.shape[1]] = self.Z
                    self.Z = Z
                Z[c, :left] = Z[c, h : self.fill[c]].copy()
                words = np.frombuffer(rng.getrandbits(64 * k).to_bytes(8 * k, "little"), dtype="<u4")
                self.bm(words, Z[c], left)
            self.H[c] = 0
            self.fill[c] = left + k
        self.budget, self.budget_accel = want, want_a

    def used(self, samples: int, accels: int = 0) -> None:
        self.budget -= samples
        self.budget_accel -= accels
