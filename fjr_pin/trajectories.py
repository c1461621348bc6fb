"""Reference trajectories q_d(t), q̇_d(t) for the controllers."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .validation import compact_repr


@dataclass(frozen=True, repr=False)
class Sine:
    """q_d(t) = center + amplitude · sin(2π f t + phase) (per joint).

    Parameters
    ----------
    center, amplitude : array_like (nv,) [rad]
    frequency : float or array_like [Hz]
    phase : float or array_like [rad]
    """

    center: Any
    amplitude: Any
    frequency: Any = 0.5
    phase: Any = 0.0

    def __call__(self, t: float):
        w = 2 * np.pi * np.asarray(self.frequency, dtype=float)
        arg = w * t + np.asarray(self.phase, dtype=float)
        a = np.asarray(self.amplitude, dtype=float)
        return np.asarray(self.center, dtype=float) + a * np.sin(arg), a * w * np.cos(arg)

    __repr__ = compact_repr


@dataclass(frozen=True, repr=False)
class SmoothStep:
    """A minimum-jerk move from ``start`` to ``goal`` over [t0, t0 + duration] [rad, s]."""

    start: Any
    goal: Any
    duration: float = 1.0
    t0: float = 0.0

    def __call__(self, t: float):
        s = np.clip((t - self.t0) / self.duration, 0.0, 1.0)
        shape = 10 * s**3 - 15 * s**4 + 6 * s**5
        dshape = (30 * s**2 - 60 * s**3 + 30 * s**4) / self.duration
        if s <= 0.0 or s >= 1.0:
            dshape = 0.0
        a = np.asarray(self.start, dtype=float)
        b = np.asarray(self.goal, dtype=float)
        return a + (b - a) * shape, (b - a) * dshape

    __repr__ = compact_repr


def reference(q_des, t: float, n: int):
    """(q_d, q̇_d) at t from a constant, a callable returning q_d, or one returning both."""
    if callable(q_des):
        out = q_des(t)
        if isinstance(out, tuple):
            qd, dqd = out
            return np.asarray(qd, dtype=float), np.asarray(dqd, dtype=float)
        return np.asarray(out, dtype=float), np.zeros(n)
    return np.asarray(q_des, dtype=float), np.zeros(n)
