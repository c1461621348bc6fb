"""A "real robot" for tests and benchmarks: a model whose bodies differ from the URDF's.

Real arms miss their URDF's inertias by tens of per cent (cables, motors, grippers,
CAD simplifications). :func:`perturbed_model` changes every body's mass, centre of
mass and second moments by 20-30 % while keeping it physically consistent (positive
mass, second moments about the COM kept non-negative, so the inertia satisfies the
triangle inequalities), which is what an identification must recover and what the
observers' thresholds must stand.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

__all__ = ["perturbed_model"]


def perturbed_model(model: pin.Model, rng, low: float = 0.2, high: float = 0.3) -> pin.Model:
    """A copy of ``model`` with every body changed by ``low``-``high`` (relative),
    each factor's sign drawn from ``rng`` (a :class:`numpy.random.Generator`)."""

    def factor(k):
        return 1 + rng.choice([-1, 1], k) * rng.uniform(low, high, k)

    out = model.copy()
    for j in range(1, out.njoints):
        body = out.inertias[j]
        c0 = np.asarray(body.lever)
        c = c0 * factor(3) + (factor(3) - 1) * 0.1 * np.linalg.norm(c0)
        Ic = np.asarray(body.inertia)
        sigma = 0.5 * np.trace(Ic) * np.eye(3) - Ic  # second moments about the COM (>= 0)
        S = np.diag(factor(3))
        sigma = S @ sigma @ S
        out.inertias[j] = pin.Inertia(
            body.mass * factor(1)[0], c, np.trace(sigma) * np.eye(3) - sigma
        )
    return out
