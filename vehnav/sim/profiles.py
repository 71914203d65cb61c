"""Smooth scalar schedules used to script a drive: speed, heading, road grade, bank, friction.

A `Schedule` is ``v(x) = v0 + sum_i dv_i S5((x - x_i) / L_i)`` with the quintic smoothstep
``S5(u) = 10u^3 - 15u^4 + 6u^5`` (C^2: value, slope and curvature continuous), so every
scheduled quantity, its first two derivatives and its integral are analytic. ``x`` is time
for speed and heading, distance travelled for road and surface properties.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def smoothstep5(u):
    """Quintic smoothstep and its derivatives: returns (S, dS/du, d2S/du2, integral_0^u S)."""
    u = np.asarray(u, dtype=float)
    c = np.clip(u, 0.0, 1.0)
    s = c**3 * (10.0 - 15.0 * c + 6.0 * c * c)
    ds = 30.0 * c * c * (1.0 - c) ** 2
    dds = 60.0 * c * (1.0 - c) * (1.0 - 2.0 * c)
    # integral of S from 0 to u: c^4 (2.5 - 3c + c^2) inside [0, 1], then 0.5 + (u - 1)
    integ = np.where(u <= 0.0, 0.0, np.where(u >= 1.0, 0.5 + (u - 1.0), c**4 * (2.5 - 3.0 * c + c * c)))
    inside = (u > 0.0) & (u < 1.0)
    return s, np.where(inside, ds, 0.0), np.where(inside, dds, 0.0), integ


@dataclass
class Schedule:
    """Piecewise-smooth schedule: ``v0`` plus smooth steps ``(x_start, length, delta)``."""

    v0: float = 0.0
    steps: list[tuple[float, float, float]] = field(default_factory=list)

    def add(self, x_start: float, length: float, delta: float) -> None:
        if delta != 0.0:
            if not length > 0.0:
                raise ValueError(f"a smooth step needs a positive length, got {length}")
            self.steps.append((float(x_start), float(length), float(delta)))

    def value(self, x):
        x = np.asarray(x, dtype=float)
        out = np.full(x.shape, float(self.v0))
        for x0, L, d in self.steps:
            past = x >= x0 + L
            out[past] += d
            inside = (x > x0) & ~past
            if inside.any():
                out[inside] += d * smoothstep5((x[inside] - x0) / L)[0]
        return out

    def derivative(self, x, order: int = 1):
        x = np.asarray(x, dtype=float)
        out = np.zeros(x.shape)
        for x0, L, d in self.steps:
            inside = (x > x0) & (x < x0 + L)
            if inside.any():
                out[inside] += d * smoothstep5((x[inside] - x0) / L)[order] / L**order
        return out

    def integral(self, x, x_from: float = 0.0):
        """Integral of the schedule from ``x_from`` to ``x`` (analytic)."""
        x = np.asarray(x, dtype=float)

        def prim(xx):
            out = self.v0 * xx
            for x0, L, d in self.steps:
                out = out + d * L * smoothstep5((xx - x0) / L)[3]
            return out

        return prim(x) - prim(np.asarray(x_from, dtype=float))


@dataclass
class Bumps:
    """Sum of Gaussian bumps ``a_j exp(-(x - c_j)^2 / (2 w_j^2))`` with analytic derivatives."""

    centers: np.ndarray = field(default_factory=lambda: np.zeros(0))
    amplitudes: np.ndarray = field(default_factory=lambda: np.zeros(0))
    widths: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def _terms(self, x):
        x = np.asarray(x, dtype=float)[..., None]
        z = (x - self.centers) / self.widths
        return z, self.amplitudes * np.exp(-0.5 * z * z)

    def value(self, x):
        if self.centers.size == 0:
            return np.zeros(np.shape(x))
        return self._terms(x)[1].sum(axis=-1)

    def derivative(self, x):
        if self.centers.size == 0:
            return np.zeros(np.shape(x))
        z, g = self._terms(x)
        return (-z / self.widths * g).sum(axis=-1)
