"""Small helpers shared by several test files (imported as ``from helpers import ...``)."""

from __future__ import annotations

import os
import time

import numpy as np
from numba import njit

import fjr_pin as _fp
from fjr_pin.loop.protocols import CompiledSpec as _CompiledSpec


def process_gone(pid: int, timeout: float) -> bool:
    """True once process ``pid`` no longer runs (gone, or a zombie awaiting its reaper)
    within ``timeout`` seconds; False if it still runs then."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        try:
            with open(f"/proc/{pid}/stat") as f:
                if f.read().split(") ", 1)[1].startswith("Z"):
                    return True
        except OSError:  # no /proc (not Linux), or gone meanwhile
            pass
        time.sleep(0.05)
    return False


class OpenLoop:
    """A feedforward torque u(t) (no feedback), for runs where u must not depend on y."""

    def __init__(self, fn):
        self.fn = fn

    def reset(self, step):
        pass

    def command(self, step):
        return np.atleast_1d(np.asarray(self.fn(step.t), dtype=float))


class Zero:
    """A controller that commands no torque (free motion)."""

    def reset(self, step):
        pass

    def command(self, step):
        return np.zeros(step.meas.q.shape[0])


# A compiled controller whose kernel raises at one step (the compiled loops must raise it
# as the Python loop does: tests/test_compiled_loop.py).
RAISE_AT_STEP = 5


@njit(cache=True)
def raising_pd_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, ref, par, st, tau_c):
    """A joint PD (τ = −10 q − q̇) that raises ValueError at step RAISE_AT_STEP."""
    if k == RAISE_AT_STEP:
        raise ValueError("raising_pd_kernel: step 5")
    for i in range(tau_c.shape[0]):
        tau_c[i] = -10.0 * q[i] - dq[i]


class RaisingPD(_fp.JointPDGravity):
    """JointPDGravity's Python law, and in the compiled loop a kernel that raises."""

    def compiled_spec(self, plant, dt, n_steps):
        n = self._kp.shape[0]
        return _CompiledSpec(
            raising_pd_kernel, np.zeros(1), np.zeros(n), ("tau_c",), np.zeros((1, 3 * n)),
            coriolis="vectors",
        )  # fmt: skip


@njit(cache=True)
def coriolis_probe_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, tau_m_prev, par, st, out):
    """Outputs the (2, n) C argument it is given: rows C[0] ("c") and C[1] ("ct")."""
    n = q.shape[0]
    for i in range(n):
        out[i], out[n + i] = C[0, i], C[1, i]


class CoriolisProbe:
    """An observer whose outputs are its kernel's C argument, for a ``coriolis`` form
    ("vectors" or "transpose"), in both loops."""

    def __init__(self, dt, form, name="probe"):
        self.dt, self.form, self.name = dt, form, name
        self._names = ("c", "ct")

    def reset(self, step):
        self._k = step.k - 1

    def update(self, step):
        from fjr_pin.loop.protocols import call_observer_kernel

        self._k = step.k
        return call_observer_kernel(
            coriolis_probe_kernel, step, step.terms, self.dt, np.zeros(1), np.zeros(1),
            self._names, coriolis=self.form,
        )  # fmt: skip

    def compiled_spec(self):
        return _CompiledSpec(
            coriolis_probe_kernel, np.zeros(1), np.zeros(1), self._names, coriolis=self.form
        )

    def compiled_sync(self, st, out, k):
        self._k = k
