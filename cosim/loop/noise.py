"""Sensor noise as one process whatever the step (:class:`SensorNoise`)."""
from __future__ import annotations

import numpy as np


from pendulab.cosim.loop.loopconfig import NOISE_SAMPLE_S

#: samples (floats) a noise process draws ahead of need, for all its variants together
AHEAD_FLOATS = 1 << 18


class SensorNoise:
    """Seeded sensor noise as one process, whatever the step: per variant, an independent Gaussian
    sample per sensor (alpha pot [V], tachometer [V], beta [deg]) every ``NOISE_SAMPLE_S``
    (1 ms, the lock-step exchange period), held over it; white to about 1/(2 * 1 ms) = 500 Hz.

    ``next()`` gives the mean of the process over the next step of ``h`` (its exact average, so
    a 20 ms step sees the mean of 20 samples and a 0.1 ms step one sample held for 10 steps):
    ``(na, nt, nb)``, floats for one variant or arrays (n,). The samples come from
    ``numpy.random.default_rng(seed)``, three standard normals per sample, in the order that
    :func:`sensor_voltages` draws them, so a 1 ms step sees exactly its sequence.
    """

    def __init__(self, seeds, std, h: float, chunk_steps: int = 256):
        self.gens = [np.random.default_rng(s) for s in seeds]
        self.std = np.asarray(std, dtype=float).reshape(len(self.gens), 3)
        self.h = float(h)
        self.scalar = len(self.gens) == 1
        self.chunk = max(1, int(chunk_steps))
        self.step = 0                      # first step not yet handed out
        self.first_slot = 0                # slot of self.buf[:, 0]
        self.buf = np.zeros((len(self.gens), 0, 3))
        self.means = np.zeros((len(self.gens), 0, 3))   # the current chunk's means
        self.pos = 0
        self.ahead = np.zeros((len(self.gens), 0, 3))   # samples drawn, not yet in buf

    def _slot(self, t):
        return np.floor(np.asarray(t) / NOISE_SAMPLE_S + 1e-9).astype(int)

    def _fill(self):
        tau = NOISE_SAMPLE_S
        edges = (self.step + np.arange(self.chunk + 1)) * self.h
        first, last = int(self._slot(edges[0])), int(self._slot(edges[-1]))
        keep = self.buf[:, max(0, first - self.first_slot):]
        have = self.first_slot + self.buf.shape[1]
        fresh = self._draw(last + 1 - have) if last >= have else np.zeros((len(self.gens), 0, 3))
        self.buf = np.concatenate([keep, fresh], axis=1)
        self.first_slot = first
        draws = self.buf * self.std[:, None, :]                       # (n, slots, 3)
        C = np.concatenate([np.zeros((len(self.gens), 1, 3)), np.cumsum(draws, axis=1) * tau], axis=1)
        j = self._slot(edges) - first                                  # slot of each edge
        frac = np.maximum(edges - (first + j) * tau, 0.0)
        integral = C[:, j, :] + frac[None, :, None] * draws[:, j, :]    # (n, chunk + 1, 3)
        self.means = np.diff(integral, axis=1) / self.h              # (n, chunk, 3)
        self.pos = 0
        self.step += self.chunk

    def _draw(self, m: int) -> np.ndarray:
        """Each variant's next ``m`` samples (n, m, 3), drawn from its generator ahead of need, up
        to :data:`AHEAD_FLOATS` at once: one call a generator per many chunks instead of one per
        chunk (a batch of 300 noisy runs made 47,000 calls). The numbers are the same: a
        generator's normals are one sequence however many are drawn at a time (a test holds it)."""
        have = self.ahead.shape[1]
        if have < m:
            k = max(m - have, min(32 * m, AHEAD_FLOATS // (3 * len(self.gens))))
            more = np.stack([g.standard_normal((k, 3)) for g in self.gens])
            self.ahead = np.concatenate([self.ahead, more], axis=1) if have else more
        out, self.ahead = self.ahead[:, :m], self.ahead[:, m:]
        return out

    def __iter__(self):
        return self

    def __next__(self):
        if self.pos >= self.means.shape[1]:
            self._fill()
        m = self.means[:, self.pos]
        self.pos += 1
        if self.scalar:
            return tuple(m[0].tolist())
        return m[:, 0], m[:, 1], m[:, 2]

    def take(self, steps: int) -> np.ndarray:
        """The next ``steps`` means at once, as an array (n, steps, 3): the rows ``next()``
        would give, in the same chunks (so the same numbers)."""
        out = np.empty((len(self.gens), int(steps), 3))
        j = 0
        while j < steps:
            if self.pos >= self.means.shape[1]:
                self._fill()
            c = min(steps - j, self.means.shape[1] - self.pos)
            out[:, j:j + c] = self.means[:, self.pos:self.pos + c]
            self.pos += c
            j += c
        return out


def _noise_source(P):
    """The plan's noise: None without noise, else its :class:`SensorNoise` (one variant a row)."""
    if not P["noise"]:
        return None
    return SensorNoise(P["seeds"], P["noise_std"], P["h"])


