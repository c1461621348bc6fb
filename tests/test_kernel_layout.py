"""The compiled kernels' state and buffer layouts, and their linear solves, against
the Python side and an independent solver (numpy)."""

from __future__ import annotations

import numpy as np
import pytest

from fjr_pin import FlexibleJointPlant, FlexibleJoints, LuGre, RigidPlant, RobotArm
from fjr_pin.physics.implicit import (
    implicit_buffer_layout,
    implicit_buffer_size,
    lu_factor_into,
    lu_solve_into,
)
from fjr_pin.physics.plant import (
    flexible_state_layout,
    joint_torque_into,
    rigid_state_layout,
    spd_solve_into,
)

LUGRE = LuGre(sigma0=1e5, sigma1=300.0, sigma2=0.4, fc=1.0, fs=1.5, vs=1e-3)


@pytest.fixture(scope="module")
def arm():
    return RobotArm.from_name("panda")


@pytest.mark.parametrize("friction", [None, LUGRE])
def test_plant_layout_is_the_layout_function(arm, friction):
    """Plant.layout starts each part at the offset the kernels use and tiles [0, nx)."""
    n = arm.nv
    for plant, offsets in (
        (RigidPlant(arm, friction=friction), rigid_state_layout(n)),
        (FlexibleJointPlant(arm, FlexibleJoints(1e4, 0.5, friction=friction)), flexible_state_layout(n)),
    ):  # fmt: skip
        parts = list(plant.layout.values())
        assert [s.start for s in parts] == list(offsets)
        assert parts[0].start == 0 and parts[-1].stop == plant.nx
        assert all(a.stop == b.start for a, b in zip(parts, parts[1:], strict=False))
        assert parts[-1].stop - parts[-1].start == plant.nz


def test_kernel_joint_torque_reads_the_parts_split_gives(arm):
    """joint_torque_into (offsets) = K(θ − q) + D(θ̇ − q̇) from plant.split (slices), on
    a state whose five parts all differ."""
    K, D = np.linspace(1e3, 2e3, arm.nv), np.linspace(1.0, 3.0, arm.nv)
    plant = FlexibleJointPlant(arm, FlexibleJoints(K, 0.5, damping=D, friction=LUGRE))
    x = np.random.default_rng(3).normal(size=plant.nx)
    q, v, th, w, _ = plant.split(x)
    tau_j = np.empty(arm.nv)
    joint_torque_into(x, plant.K, plant.D, tau_j)
    np.testing.assert_allclose(tau_j, K * (th - q) + D * (w - v), rtol=1e-14)


@pytest.mark.parametrize("n", [1, 2, 7, 20])
def test_implicit_buffer_layout_tiles_the_buffer(n):
    """History flag, four n × n matrices, g_{n−1} and ten n-vectors (the tenth LuGre's
    denominators): 1 + 4n² + 11n floats, the parts one after another."""
    o_M, o_C, o_g, o_Mt, o_A, o_vec, end = implicit_buffer_layout(n)
    assert (o_M, o_C - o_M, o_g - o_C, o_Mt - o_g, o_A - o_Mt, o_vec - o_A) == (
        1, n * n, n * n, n, n * n, n * n,
    )  # fmt: skip
    assert end - o_vec == 10 * n
    assert implicit_buffer_size(n) == end == 1 + 4 * n * n + 11 * n


@pytest.mark.parametrize("n", [1, 3, 7, 20])
def test_spd_and_lu_solves_match_numpy(n):
    """The Cholesky solve (A + diag(shift)) x = b, A read from its upper triangle, and the
    pivot-free LU solve of A + (h/2)C (symmetric part positive definite), against
    numpy.linalg.solve."""
    rng = np.random.default_rng(n)
    R = rng.normal(size=(n, n))
    A = R @ R.T + n * np.eye(n)
    shift, b = rng.uniform(0.0, 1.0, n), rng.normal(size=n)
    A_upper = np.triu(A) + np.tril(rng.normal(size=(n, n)), -1)  # garbage below: unread
    x, L = np.empty(n), np.empty((n, n))
    spd_solve_into(A_upper, shift, b, x, L)
    np.testing.assert_allclose(x, np.linalg.solve(A + np.diag(shift), b), rtol=1e-10)

    S = rng.normal(size=(n, n))
    G = A + 0.3 * (S - S.T)  # nonsymmetric, its symmetric part A positive definite
    factor, y = G.copy(), np.empty(n)
    lu_factor_into(factor)
    lu_solve_into(factor, b, y)
    np.testing.assert_allclose(y, np.linalg.solve(G, b), rtol=1e-10)
