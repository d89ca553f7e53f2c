"""Gaussian noise for the sensor channels the step samples: per channel, the deviates that
successive ``rng.gauss(0.0, 1.0)`` calls (and :func:`sim.sensors.refill_normals`) would give,
drawn ahead into a buffer the step reads with a cursor.

As Python, the uniform numbers come from ``rng.random()``. Compiled, every channel is refilled
in one call (:func:`refill`) from a copy of its generator's Mersenne Twister state, taken at the
start: :func:`word` is CPython's ``genrand_uint32`` (the words ``rng.random()`` takes, two a
number, in the same order), so the stream is ``rng.gauss``'s either way; the generators
themselves are not drawn from again. (The words from ``rng.getrandbits``, through a Python int,
and a compiled call per channel took a refill 1.8x as long: ~2 us of the twin's 10 ms tick.)
"""

from __future__ import annotations

import random
from math import cos, log, pi, sin, sqrt

import numpy as np

TWOPI = 2.0 * pi
BLOCK = 1024  # deviates drawn per refill (at least)
MT_N, MT_M = 624, 397  # the Mersenne Twister's state words, its shift
MT_UPPER, MT_LOWER, MT_MATRIX = 0x80000000, 0x7FFFFFFF, 0x9908B0DF


def _mix(a: int, b: int, c: int) -> int:
    """One word of the Mersenne Twister's next state: from a word, its successor and the word
    MT_M on."""
    y = (a & MT_UPPER) | (b & MT_LOWER)
    return c ^ (y >> 1) ^ (MT_MATRIX if y & 1 else 0)


def temper(y):
    """CPython's genrand_uint32 output of the state word ``y`` (its tempering)."""
    y = y ^ (y >> 11)
    y = y ^ ((y << 7) & 0x9D2C5680)
    y = y ^ ((y << 15) & 0xEFC60000)
    return y ^ (y >> 18)


def _twist(mt) -> None:
    """The next MT_N state words at once, in place (CPython's three loops: no index wraps)."""
    for kk in range(MT_N - MT_M):
        mt[kk] = _mix(mt[kk], mt[kk + 1], mt[kk + MT_M])
    for kk in range(MT_N - MT_M, MT_N - 1):
        mt[kk] = _mix(mt[kk], mt[kk + 1], mt[kk + MT_M - MT_N])
    mt[MT_N - 1] = _mix(mt[MT_N - 1], mt[0], mt[MT_M - 1])


def word(mt, i: int) -> tuple[int, int]:
    """Word ``i`` of the Mersenne Twister state ``mt`` (MT_N words, then the index, as
    ``random.Random.getstate()[1]`` holds them; int64) as CPython's genrand_uint32 gives it, and
    the index of the next (the state twisted first when ``i`` is past its end). The caller keeps
    the index and stores it back (mt[MT_N]) when done."""
    if i >= MT_N:
        _twist(mt)
        i = 0
    return temper(mt[i]), i + 1


def fraction(a: int, b: int) -> float:
    """random.random()'s number from two successive words: a 53-bit fraction."""
    return ((a >> 5) * 67108864.0 + (b >> 6)) * (1.0 / 9007199254740992.0)


def fractions(mt, out, o: int, k: int) -> None:
    """out[o : o + k] = the next k random() numbers of ``mt``'s stream: a loop over the words
    left before each twist, without the twist's test a word, and no libm call beside it (draw's
    transform comes after: a deviate 51 -> 34 ns); a number whose two words lie either side of a
    twist word by word."""
    i, j, end = mt[MT_N], o, o + k
    while j < end:
        if i >= MT_N - 1:
            a, i = word(mt, i)
            b, i = word(mt, i)
            out[j] = fraction(a, b)
            j += 1
            continue
        m = min((MT_N - i) // 2, end - j)
        for q in range(m):
            out[j + q] = fraction(temper(mt[i + 2 * q]), temper(mt[i + 2 * q + 1]))
        i += 2 * m
        j += m
    mt[MT_N] = i


def draw(mt, out, o: int, k: int) -> None:
    """out[o : o + k] = the next k (even) deviates of ``mt``'s stream (random.gauss's arithmetic,
    each pair from two random() numbers): the numbers first, then the pairs from them in place."""
    fractions(mt, out, o, k)
    for n in range(o, o + k, 2):
        x2pi = out[n] * TWOPI
        g2rad = sqrt(-2.0 * log(1.0 - out[n + 1]))
        out[n] = cos(x2pi) * g2rad
        out[n + 1] = sin(x2pi) * g2rad


def refill(Z, H, fill, MT, k) -> None:
    """Every channel c with k[c] >= 0: its unread deviates moved to the front of Z[c], then k[c]
    more drawn from MT[c] after them, the cursor H[c] back at 0."""
    for c in range(len(k)):
        if k[c] < 0:
            continue
        h, left = H[c], fill[c] - H[c]
        for j in range(left):  # forward: the source is never behind the destination
            Z[c, j] = Z[c, h + j]
        draw(MT[c], Z[c], left, k[c])
        H[c], fill[c] = 0, left + k[c]


class NoiseStreams:
    """Deviate buffers ``Z[c]`` with cursors ``H[c]`` for the channels' generators (None: no
    noise). ``ensure(samples, accels)`` makes room for that many more sample and accelerometer
    events; the step takes at most ``per_sample[c]`` deviates per sample event and
    ``per_accel[c]`` per accelerometer event from channel c (``used(samples, accels)`` after)."""

    def __init__(
        self,
        rngs: list[random.Random | None],
        per_sample: list[int],
        compiled_refill=None,
        per_accel: list[int] | None = None,
    ):
        for r in rngs:
            if r is not None and r.gauss_next is not None:
                raise ValueError("noise stream: the generator holds a pending gauss() deviate")
        self.rngs, self.per_sample = rngs, per_sample
        self.per_accel = per_accel or [0] * len(rngs)
        self.refill = compiled_refill  # the compiled refill, or None: Python lists
        n = len(rngs)
        if self.refill is None:
            self.fill: list | np.ndarray = [0] * n  # deviates in each buffer
            self.Z: list | np.ndarray = [[] for _ in range(n)]
            self.H: list | np.ndarray = [0] * n
        else:
            self.fill = np.zeros(n, dtype=np.int64)
            self.Z = np.zeros((n, 4 * BLOCK))
            self.H = np.zeros(n, dtype=np.int64)
            none = (0,) * (MT_N + 1)
            self.MT = np.array([none if r is None else r.getstate()[1] for r in rngs], dtype=np.int64)
        self.budget = 0  # sample events covered
        self.budget_accel = 0  # accelerometer events covered

    def ensure(self, samples: int, accels: int = 0) -> None:
        if samples <= self.budget and accels <= self.budget_accel:
            return
        want, want_a = max(samples, BLOCK // 4), max(accels, BLOCK // 4)
        rest = (
            [int(f) - int(h) for f, h in zip(self.fill, self.H)]
            if self.refill is None
            else (self.fill - self.H).tolist()
        )
        k = self._counts(want, want_a, rest)
        if self.refill is None:
            self._draw_python(k)
        else:
            self._draw_compiled(k, rest)
        self.budget, self.budget_accel = want, want_a

    def _counts(self, want: int, want_a: int, rest: list[int]) -> list[int]:
        """Deviates to draw per channel for ``want`` sample and ``want_a`` accelerometer events
        (-1: the channel takes none), its buffer holding ``rest`` unread: a block more than they
        need, in pairs; none if the buffer holds that already (the load cell's channel, read on one
        sample event in ten, keeps a long rest after a long step)."""
        out = []
        for c, rng in enumerate(self.rngs):
            need = want * self.per_sample[c] + want_a * self.per_accel[c]
            if rng is None or need == 0:
                out.append(-1)
                continue
            k = max(0, need - rest[c] + BLOCK)
            out.append(k + k % 2)
        return out

    def _draw_python(self, k: list[int]) -> None:
        for c, rng in enumerate(self.rngs):
            if k[c] < 0:
                continue
            z = self.Z[c][self.H[c] : self.fill[c]]
            random_ = rng.random
            for _ in range(k[c] // 2):
                x2pi = random_() * TWOPI
                g2rad = sqrt(-2.0 * log(1.0 - random_()))
                z.append(cos(x2pi) * g2rad)
                z.append(sin(x2pi) * g2rad)
            self.Z[c], self.H[c], self.fill[c] = z, 0, len(z)

    def _draw_compiled(self, k: list[int], rest: list[int]) -> None:
        width = max(r + n for r, n in zip(rest, k))
        if width > self.Z.shape[1]:  # a larger buffer (the plant's arena follows: sim.awp)
            Z = np.zeros((self.Z.shape[0], 2 * width))
            Z[:, : self.Z.shape[1]] = self.Z
            self.Z = Z
        self.refill(self.Z, self.H, self.fill, self.MT, np.array(k, dtype=np.int64))

    def used(self, samples: int, accels: int = 0) -> None:
        self.budget -= samples
        self.budget_accel -= accels
