"""Small helpers shared by several test files (imported as ``from helpers import ...``)."""

from __future__ import annotations

import os
import time

import numpy as np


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
