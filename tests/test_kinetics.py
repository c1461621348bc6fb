"""The O(n) Coriolis/gravity recursion (fjr_pin.model.kinetics) against Pinocchio.

Independent references: ``computeCoriolisMatrix`` (its C satisfies Ṁ = C + Cᵀ, so
Cᵀq̇ is the same for every such C), ``rnea(q, q̇, 0)`` − g for C q̇, and
``computeGeneralizedGravity``; p = M q̇ from the recursion's own subtree momenta
(p_i = S_i · h_i, against ``crba``) and the arm's total momentum against
``computeCentroidalMomentum``; on every arm of ``available_robots()``, the panda
with its (prismatic) fingers free — a tree — and a URDF with unaligned revolute and
prismatic joints of every axis. And against theory: the report's 2R closed form,
and Cᵀq̇ = ∂T/∂q by central differences.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import fjr_pin as fp
from fjr_pin import RobotArm
from fjr_pin.model.kinetics import (
    _W_H,
    _W_S,
    _W_STRIDE,
    ArmKinetics,
    coriolis_matrix_after,
    coriolis_matrix_work_size,
)

N_STATES = 1000
REL = 1e-12

# Every joint type RobotArm accepts: RX, RY, RZ, PX, PY, PZ and both unaligned ones.
_JOINTS = [
    ("revolute", "1 0 0"),
    ("prismatic", "0 1 0"),
    ("revolute", "0 1 0"),
    ("revolute", "0.6 0 0.8"),
    ("prismatic", "0 0 1"),
    ("revolute", "0 0 1"),
    ("prismatic", "0.48 0.6 0.64"),
    ("prismatic", "1 0 0"),
]


def _mixed_urdf() -> str:
    links = []
    for i in range(len(_JOINTS) + 1):
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="0.03 {0.01 * i} 0.1" rpy="0.1 0.2 0.3"/>'
            f'<mass value="{1.0 + 0.3 * i}"/><inertia ixx="0.02" ixy="0.001" ixz="0.002" '
            'iyy="0.03" iyz="-0.001" izz="0.025"/></inertial></link>'
        )
    joints = []
    for i, (kind, axis) in enumerate(_JOINTS):
        joints.append(
            f'<joint name="j{i}" type="{kind}"><parent link="l{i}"/><child link="l{i + 1}"/>'
            f'<origin xyz="0.05 -0.02 0.2" rpy="0.3 -0.2 0.5"/><axis xyz="{axis}"/>'
            '<limit lower="-1" upper="1" effort="100" velocity="10"/></joint>'
        )
    return f'<robot name="mixed">{"".join(links)}{"".join(joints)}</robot>'


def _arms():
    arms = [(name, lambda name=name: RobotArm.from_name(name)) for name in fp.available_robots()]
    arms.append(("panda, fingers free (tree)", lambda: RobotArm.from_name("panda", ())))
    arms.append(("mixed joint types", lambda: RobotArm.from_urdf(_mixed_urdf())))
    return arms


def _rel(a, b, scale=None):
    """‖a − b‖ / ‖b‖, or / ``scale`` when given: for a product C q̇ whose entries cancel
    (sin q₂ ≈ 0 on the 2R arm) the attainable accuracy is eps·‖C‖‖q̇‖, not eps·‖C q̇‖."""
    return np.linalg.norm(a - b) / max(np.linalg.norm(b) if scale is None else scale, 1e-300)


@pytest.mark.parametrize("label, build", _arms(), ids=[a[0] for a in _arms()])
def test_matches_pinocchio_on_random_states(label, build):
    """C q̇, Cᵀq̇, g, the momenta of the recursion and the matrix C
    (:func:`coriolis_matrix_after`) against Pinocchio, 1,000 states.

    The momenta: Cᵀq̇ is built from h_i, the spatial momentum of joint i's subtree
    (world frame, world origin). Their projections on the joint axes are the
    generalized momentum, p_i = S_i · h_i = (M q̇)_i (row i of M q̇ = Σ_j S_iᵀ I_j v_j
    over the bodies j the joint carries), checked against ``crba``; and the momenta of
    the root subtrees add up to the arm's total momentum, checked against
    ``computeCentroidalMomentum`` (an independent pass: hg about the centre of mass,
    moved here to the world origin, h_ang = hg_ang + c × hg_lin).
    """
    arm = build()
    model, data = arm.model, arm.data
    n = arm.nv
    kin = ArmKinetics(model)
    rng = np.random.default_rng(24)
    kinds = {model.joints[i].shortname() for i in range(1, model.njoints)}
    roots = [i for i in range(n) if model.parents[i + 1] == 0]
    WC = np.empty(coriolis_matrix_work_size(n))
    worst = np.zeros(7)
    C_k = np.empty((n, n))
    for _ in range(N_STATES):
        q = arm.random_configuration(rng)
        v = rng.normal(0.0, 2.0, n)
        c_dq, ct_dq, g = kin(q, v)
        coriolis_matrix_after(kin.table, kin.work, WC, C_k)  # on the work of kin(q, v)
        work = kin.work.reshape(n, _W_STRIDE)  # the pass's rows, left by the call above
        S, h = work[:, _W_S : _W_S + 6], work[:, _W_H : _W_H + 6]
        C = pin.computeCoriolisMatrix(model, data, q, v)
        g_ref = pin.computeGeneralizedGravity(model, data, q).copy()
        nle = pin.rnea(model, data, q, v, np.zeros(n)).copy()
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        pin.computeCentroidalMomentum(model, data, q, v)
        hg, com = data.hg, data.com[0]
        h_total = np.r_[hg.linear, hg.angular + np.cross(com, hg.linear)]
        scale = np.linalg.norm(C, 2) * np.linalg.norm(v)
        worst = np.maximum(
            worst,
            [
                _rel(ct_dq, C.T @ v, scale),
                _rel(c_dq, C @ v, scale),
                _rel(c_dq + g, nle),
                _rel(g, g_ref),
                _rel(np.einsum("ij,ij->i", S, h), M @ v),
                _rel(h[roots].sum(axis=0), h_total),
                # C itself (a 1-DOF arm's C is 0: then to 1e-15 of ‖M‖‖q̇‖)
                _rel(
                    C_k,
                    C,
                    max(np.linalg.norm(C, 2), 1e-3 * np.linalg.norm(M, 2) * np.linalg.norm(v)),
                ),
            ],
        )
    print(f"{label}: worst relative errors Cᵀq̇, C q̇, C q̇ + g, g, p, h, C = {worst}")
    assert worst[0] < REL, f"{label} {sorted(kinds)}: Cᵀq̇ off by {worst[0]:.2e} (relative)"
    assert worst[1] < REL, f"{label}: C q̇ off by {worst[1]:.2e}"
    assert worst[2] < REL, f"{label}: C q̇ + g against rnea off by {worst[2]:.2e}"
    assert worst[3] < REL, f"{label}: g off by {worst[3]:.2e}"
    assert worst[4] < REL, f"{label}: p = S·h against crba(q) q̇ off by {worst[4]:.2e}"
    assert worst[5] < REL, f"{label}: total momentum against pinocchio's off by {worst[5]:.2e}"
    assert worst[6] < REL, f"{label}: the Coriolis matrix off by {worst[6]:.2e}"


def test_mixed_arm_has_every_accepted_joint_type():
    arm = RobotArm.from_urdf(_mixed_urdf())
    kinds = {arm.model.joints[i].shortname() for i in range(1, arm.model.njoints)}
    assert kinds == {
        "JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned",
        "JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned",
    }  # fmt: skip


def test_planar_2r_closed_form(planar_2r, rng):
    """The report's arm: C = h [[q̇2, q̇1 + q̇2], [−q̇1, 0]], h = −m2 l1 l2 sin q2."""
    m2, l1, l2 = 3.0, 0.5, 0.3
    kin = ArmKinetics(planar_2r.model)
    for _ in range(50):
        q, v = rng.uniform(-3, 3, 2), rng.normal(0, 2, 2)
        h = -m2 * l1 * l2 * np.sin(q[1])
        C = h * np.array([[v[1], v[0] + v[1]], [-v[0], 0.0]])
        c_dq, ct_dq, _ = kin(q, v)
        np.testing.assert_allclose(c_dq, C @ v, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(ct_dq, C.T @ v, rtol=1e-12, atol=1e-12)


def test_coriolis_transpose_is_the_kinetic_energy_gradient(panda, rng):
    """Cᵀq̇ = ∂T/∂q at fixed q̇ (T = ½ q̇ᵀ M q̇), by central differences of crba."""
    kin = ArmKinetics(panda.model)
    for _ in range(5):
        q, v = panda.random_configuration(rng), rng.normal(0, 1, panda.nv)
        grad = np.empty(panda.nv)
        eps = 1e-6
        for i in range(panda.nv):
            dq = np.zeros(panda.nv)
            dq[i] = eps
            grad[i] = (panda.kinetic_energy(q + dq, v) - panda.kinetic_energy(q - dq, v)) / (
                2 * eps
            )
        np.testing.assert_allclose(kin(q, v)[1], grad, rtol=1e-7, atol=1e-8)


def test_terms_rows_is_into_row_by_row(panda, rng):
    """The log driver (one compiled loop over the rows, what a replay uses) gives the
    per-state kernel's bits: the same arithmetic, only the loop moved."""
    kin = ArmKinetics(panda.model)
    N, n = 50, panda.nv
    Q = np.array([panda.random_configuration(rng) for _ in range(N)])
    V = rng.normal(0, 2, (N, n))
    cc, g, _ = kin.terms_rows(Q, V)
    for k in range(N):
        c_dq, ct_dq, g_k = kin(Q[k], V[k])
        assert np.array_equal(cc[k, 0], c_dq) and np.array_equal(cc[k, 1], ct_dq)
        assert np.array_equal(g[k], g_k)


def test_terms_rows_is_robotarm_terms_row_by_row(panda, rng):
    """The log driver of M, C q̇, Cᵀq̇ and g (what a campaign's replay uses) gives the
    bits of RobotArm.terms, the loop's terms, at every row."""
    N, n = 40, panda.nv
    Q = np.array([panda.random_configuration(rng) for _ in range(N)])
    V = rng.normal(0, 2, (N, n))
    cc, g, M = panda.kinetics.terms_rows(Q, V)
    for k in range(N):
        t = panda.terms(Q[k], V[k])
        assert np.array_equal(M[k], t.M) and np.array_equal(g[k], t.g)
        assert np.array_equal(cc[k, 0], t.C_dq) and np.array_equal(cc[k, 1], t.CT_dq)


@pytest.mark.parametrize("label, build", _arms(), ids=[a[0] for a in _arms()])
def test_mass_matrix_is_pinocchios_crba(label, build):
    """M from the recursion's work (:func:`mass_matrix_after`, composite rigid bodies in
    world axes) against Pinocchio's ``crba`` on 1,000 random states of every arm, a
    tree (the panda with free fingers) and every joint type: both triangles, symmetric
    exactly, within 1e-13 of ‖M‖; and what RobotArm.terms returns (what both loops use)."""
    arm = build()
    model, data = arm.model, arm.data
    n = arm.nv
    kin = ArmKinetics(model)
    rng = np.random.default_rng(11)
    M = np.empty((n, n), order="F")
    worst = 0.0
    for _ in range(N_STATES):
        q, v = arm.random_configuration(rng), rng.normal(0, 2, n)
        kin(q, v)
        kin.mass_matrix_after_into(M)
        P = pin.crba(model, data, q)
        P = np.triu(P) + np.triu(P, 1).T  # Pinocchio fills the upper triangle
        assert np.array_equal(M, M.T)
        worst = max(worst, np.abs(M - P).max() / np.abs(P).max())
    assert worst < 1e-13, worst
    terms = arm.terms(q, v)
    assert np.array_equal(terms.M, M) and terms.M.flags.c_contiguous
    assert np.array_equal(terms.p, terms.M @ v)


@pytest.mark.parametrize("label, build", _arms(), ids=[a[0] for a in _arms()])
def test_gravity_rows_is_the_recursions_g_and_pinocchios(label, build):
    """The gravity pass alone (what a controller's g(q_d) table uses) gives the bits of
    the full recursion's g at any velocity, and Pinocchio's computeGeneralizedGravity
    to round-off, on 1,000 random states of every arm, a tree and every joint type."""
    arm = build()
    kin = ArmKinetics(arm.model)
    rng = np.random.default_rng(7)
    Q = np.array([arm.random_configuration(rng) for _ in range(N_STATES)])
    G = kin.gravity_rows(Q)
    data = arm.model.createData()
    for k in range(N_STATES):
        assert np.array_equal(G[k], kin(Q[k], rng.normal(0, 2, arm.nv))[2])
        expected = pin.computeGeneralizedGravity(arm.model, data, Q[k])
        scale = max(np.linalg.norm(expected), 1.0)  # a zero g on a horizontal arm
        assert _rel(G[k], expected, scale) < 1e-12


@pytest.mark.parametrize("label, build", _arms(), ids=[a[0] for a in _arms()])
def test_point_jacobian_rows_are_pinocchios_frame_jacobian(label, build):
    """The point Jacobian from the kinetics' placements (what the collision detector
    identifies F̂ with) equals Pinocchio's frame Jacobian shifted to the point
    (``RobotArm.point_jacobian``: computeJointJacobians + getFrameJacobian,
    LOCAL_WORLD_ALIGNED) to round-off, for a point off every link of every arm, a tree
    and every joint type, 200 random states each; columns of joints that do not move
    the link are zero."""
    from fjr_pin.physics.loads import PointJacobian

    arm = build()
    rng = np.random.default_rng(11)
    point = (0.07, -0.04, 0.12)
    Q = np.array([arm.random_configuration(rng) for _ in range(200)])
    for link in arm.link_names:
        jac = PointJacobian(arm, link, point)
        J = jac.rows(Q)
        assert J.shape == (200, 6, arm.nv)
        assert np.all(J[:, :, jac.support == 0.0] == 0.0)
        for k in range(200):
            want = arm.point_jacobian(Q[k], link, point, angular=True)
            scale = max(np.abs(want).max(), 1.0)
            np.testing.assert_allclose(J[k], want, rtol=0, atol=1e-13 * scale, err_msg=link)


@pytest.mark.parametrize(
    "label, build", _arms()[2:3] + _arms()[-2:], ids=["panda", "tree", "mixed"]
)
def test_coriolis_matrix_gives_the_mass_matrix_rate(label, build, rng):
    """Ṁ = C + Cᵀ (so Ṁ − 2C is skew) with Ṁ = Σ_k ∂M/∂q_k q̇_k by central differences
    of crba along q̇: the property that defines C up to a skew part, from M alone."""
    arm = build()
    kin = ArmKinetics(arm.model)
    for _ in range(5):
        q, v = arm.random_configuration(rng), rng.normal(0, 1, arm.nv)
        eps = 1e-6
        M_dot = (arm.mass_matrix(q + eps * v) - arm.mass_matrix(q - eps * v)) / (2 * eps)
        C = kin.coriolis_matrix(q, v)
        scale = np.linalg.norm(M_dot)
        assert np.linalg.norm(C + C.T - M_dot) < 1e-7 * scale, label
        N = M_dot - 2 * C
        assert np.linalg.norm(N + N.T) < 1e-7 * scale, label


@pytest.mark.parametrize("label, build", _arms(), ids=[a[0] for a in _arms()])
def test_a_pass_without_c_dq_leaves_the_same_bits_of_everything_else(label, build, rng):
    """``with_c=False`` (a step in which nothing reads C q̇) skips the accelerations and
    forces: Cᵀq̇, g, M and the Coriolis matrix after it are the bits of the full pass,
    and C q̇ is NaN (a reader that should not read it sees it)."""
    from fjr_pin.model.kinetics import coriolis_gravity_into, mass_matrix_after

    arm = build()
    kin = ArmKinetics(arm.model)
    n = arm.nv
    for _ in range(20):
        q, v = arm.random_configuration(rng), rng.normal(0, 1, n)
        outs = []
        for with_c in (True, False):
            W = np.full_like(kin.work, 7.0)  # stale scratch, as in a running loop
            WC = np.zeros_like(kin.matrix_work)
            c, ct, g = np.empty(n), np.empty(n), np.empty(n)
            M, C = np.empty((n, n), order="F"), np.empty((n, n), order="F")
            coriolis_gravity_into(kin.table, kin.gravity, q, v, W, c, ct, g, with_c)
            mass_matrix_after(kin.table, W, WC, M)
            coriolis_matrix_after(kin.table, W, WC, C)
            outs.append((c, ct, g, M, C))
        (c1, *full), (c0, *lean) = outs
        assert np.all(np.isnan(c0)) and np.all(np.isfinite(c1)), label
        for a, b in zip(full, lean, strict=True):
            assert np.array_equal(a, b), label
