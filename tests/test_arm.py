"""RobotArm against theory: closed forms, Christoffel/momentum identities, finite differences.

The closed forms are those of the reference report's arm (planar 2R, vertical plane,
point masses at the link tips, q from the horizontal) and of a point-mass pendulum;
the properties Ṁ = C + Cᵀ and ṗ = Cᵀq̇ − g + τ (report eq. 34) are checked on the
Panda and the UR5 by finite differences along independently integrated motions.
"""

from __future__ import annotations

import os

import numpy as np
import pinocchio as pin
import pytest

import fjr_pin
from fjr_pin import ModelError, ParameterError, RobotArm, UnknownRobotError

# The report's arm (DESIGN.md, "The report's experiment") and the test pendulum.
M1, M2, L1, L2 = 5.0, 3.0, 0.5, 0.3  # [kg], [kg], [m], [m]
G0 = 9.81  # [m/s^2]
MP, LP = 1.0, 0.5  # pendulum point mass [kg] and length [m]

# The URDFs use zero rotational inertia for the point masses, so the model is exact.
TOL = 1e-10

N_RANDOM = 40  # random states per closed-form test


# ---------------------------------------------------------------------- closed forms
def mass_matrix_2r(q):
    c2 = np.cos(q[1])
    m11 = (M1 + M2) * L1**2 + M2 * L2**2 + 2 * M2 * L1 * L2 * c2
    m12 = M2 * L2**2 + M2 * L1 * L2 * c2
    return np.array([[m11, m12], [m12, M2 * L2**2]])


def gravity_2r(q):
    c1, c12 = np.cos(q[0]), np.cos(q[0] + q[1])
    return np.array([(M1 + M2) * G0 * L1 * c1 + M2 * G0 * L2 * c12, M2 * G0 * L2 * c12])


def coriolis_2r(q, dq):
    h = -M2 * L1 * L2 * np.sin(q[1])
    return np.array([[h * dq[1], h * (dq[0] + dq[1])], [-h * dq[0], 0.0]])


def mass_matrix_dot_2r(q, dq):
    """dM/dt = Σ ∂M/∂q_i q̇_i, differentiated by hand: only q2 appears."""
    s = -M2 * L1 * L2 * np.sin(q[1]) * dq[1]
    return np.array([[2 * s, s], [s, 0.0]])


def random_states(arm, rng, n):
    for _ in range(n):
        yield arm.random_configuration(rng), rng.normal(0.0, 1.0, arm.nv)


def test_planar_2r_is_the_reports_arm(planar_2r):
    assert planar_2r.nv == 2
    assert planar_2r.joint_names == ["joint1", "joint2"]
    assert planar_2r.joint_types == ["revolute", "revolute"]
    assert planar_2r.total_mass == pytest.approx(M1 + M2)
    np.testing.assert_allclose(planar_2r.gravity, [0.0, 0.0, -G0])
    assert {"base", "link1", "link2"} <= set(planar_2r.link_names)


def test_planar_2r_mass_matrix_and_gravity(planar_2r, rng):
    for q, _ in random_states(planar_2r, rng, N_RANDOM):
        np.testing.assert_allclose(planar_2r.mass_matrix(q), mass_matrix_2r(q), atol=TOL)
        np.testing.assert_allclose(planar_2r.gravity_torque(q), gravity_2r(q), atol=TOL)


def test_planar_2r_coriolis_is_christoffel(planar_2r, rng):
    for q, dq in random_states(planar_2r, rng, N_RANDOM):
        C = planar_2r.coriolis_matrix(q, dq)
        np.testing.assert_allclose(C, coriolis_2r(q, dq), atol=TOL)
        np.testing.assert_allclose(C + C.T, mass_matrix_dot_2r(q, dq), atol=TOL)
        # the closed form itself is Christoffel-consistent
        Cc = coriolis_2r(q, dq)
        np.testing.assert_allclose(Cc + Cc.T, mass_matrix_dot_2r(q, dq), atol=1e-14)


def test_planar_2r_kinematics_and_potential(planar_2r, rng):
    """q from the horizontal, positive q rotates from +x toward +z (upward)."""
    for q, _ in random_states(planar_2r, rng, N_RANDOM):
        s1, c1 = np.sin(q[0]), np.cos(q[0])
        s12, c12 = np.sin(q.sum()), np.cos(q.sum())
        elbow = np.array([L1 * c1, 0.0, L1 * s1])
        tip = elbow + np.array([L2 * c12, 0.0, L2 * s12])
        np.testing.assert_allclose(planar_2r.point_position(q, "link1_tip"), elbow, atol=TOL)
        np.testing.assert_allclose(planar_2r.point_position(q, "link2_tip"), tip, atol=TOL)
        np.testing.assert_allclose(planar_2r.point_position(q, "link2", (L2, 0, 0)), tip, atol=TOL)
        v = M1 * G0 * elbow[2] + M2 * G0 * tip[2]
        assert planar_2r.potential_energy(q) == pytest.approx(v, abs=TOL)
    np.testing.assert_allclose(planar_2r.point_position([0.0, 0.0], "link2_tip"), [L1 + L2, 0, 0])
    up = planar_2r.point_position([np.pi / 2, 0.0], "link2_tip")
    np.testing.assert_allclose(up, [0.0, 0.0, L1 + L2], atol=TOL)


def test_pendulum_closed_form(pendulum, rng):
    """q = 0 hangs down; the mass is at (l sin q, 0, −l cos q); g(q) = m g l sin q, M = m l²."""
    assert pendulum.nv == 1 and pendulum.total_mass == pytest.approx(MP)
    for _ in range(N_RANDOM):
        q = rng.uniform(-np.pi, np.pi, 1)
        dq = rng.normal(0.0, 2.0, 1)
        tau = rng.normal(0.0, 3.0, 1)
        np.testing.assert_allclose(pendulum.mass_matrix(q), [[MP * LP**2]], atol=TOL)
        np.testing.assert_allclose(pendulum.gravity_torque(q), MP * G0 * LP * np.sin(q), atol=TOL)
        np.testing.assert_allclose(pendulum.coriolis_matrix(q, dq), [[0.0]], atol=TOL)
        ddq = -(G0 / LP) * np.sin(q) + tau / (MP * LP**2)
        np.testing.assert_allclose(pendulum.forward_dynamics(q, dq, tau), ddq, atol=1e-9)
        tip = np.array([LP * np.sin(q[0]), 0.0, -LP * np.cos(q[0])])
        np.testing.assert_allclose(pendulum.point_position(q, "tip"), tip, atol=TOL)
        assert pendulum.potential_energy(q) == pytest.approx(-MP * G0 * LP * np.cos(q[0]), abs=TOL)


# ---------------------------------------------------------------------- general arms
ARMS = ["panda", "ur5", "planar_2r"]
N_STATES = 5


@pytest.fixture(params=ARMS)
def arm(request) -> RobotArm:
    return request.getfixturevalue(request.param)


def _state(arm, rng):
    q = arm.random_configuration(rng)
    dq = rng.normal(0.0, 1.0, arm.nv)
    tau = rng.normal(0.0, 1.0, arm.nv) * np.minimum(arm.effort_limits, 20.0) * 0.3
    return q, dq, tau


def _rk4_flow(arm, q, dq, tau, h):
    """One RK4 step of q̈ = FD(q, q̇, τ) with constant τ (h may be negative)."""

    def f(x):
        n = arm.nv
        return np.concatenate([x[n:], arm.forward_dynamics(x[:n], x[n:], tau)])

    x = np.concatenate([q, dq])
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[: arm.nv], x[arm.nv :]


def test_mass_matrix_symmetric_positive_definite(arm, rng):
    for _ in range(N_STATES):
        M = arm.mass_matrix(arm.random_configuration(rng))
        np.testing.assert_allclose(M, M.T, atol=1e-12)
        assert np.linalg.eigvalsh(M).min() > 0.0


def test_mdot_equals_c_plus_ct(arm, rng):
    """Ṁ = C + Cᵀ, Ṁ by central differences of M along q̇."""
    eps = 1e-6
    for _ in range(N_STATES):
        q, dq, _ = _state(arm, rng)
        mdot = (arm.mass_matrix(q + eps * dq) - arm.mass_matrix(q - eps * dq)) / (2 * eps)
        C = arm.coriolis_matrix(q, dq)
        scale = max(1.0, np.abs(mdot).max())
        np.testing.assert_allclose(C + C.T, mdot, atol=1e-7 * scale)


def _rate_along_motion(arm, q, dq, tau, fun, h=1e-4):
    """d/dt fun(q(t), q̇(t)) at t = 0 along the motion from (q, q̇) under constant τ.

    Fourth-order central difference (error O(h⁴)) over RK4 flows to t = ±h, ±2h.
    """
    f = {k: fun(*_rk4_flow(arm, q, dq, tau, k * h)) for k in (-2, -1, 1, 2)}
    return (f[-2] - 8 * f[-1] + 8 * f[1] - f[2]) / (12 * h)


def test_momentum_rate(arm, rng):
    """ṗ = Cᵀq̇ − g + τ (report eq. 34) along the motion integrated from (q, q̇)."""
    for _ in range(N_STATES):
        q, dq, tau = _state(arm, rng)
        p_dot = _rate_along_motion(arm, q, dq, tau, arm.generalized_momentum)
        expected = arm.coriolis_transpose_dq(q, dq) - arm.gravity_torque(q) + tau
        scale = max(1.0, np.abs(expected).max())
        np.testing.assert_allclose(p_dot, expected, atol=1e-8 * scale)


def test_power_balance(arm, rng):
    """d(T + V)/dt = q̇ᵀτ along the motion (energy conservation with input power)."""
    for _ in range(N_STATES):
        q, dq, tau = _state(arm, rng)

        def energy(qq, vv):
            return arm.kinetic_energy(qq, vv) + arm.potential_energy(qq)

        e_dot = _rate_along_motion(arm, q, dq, tau, energy)
        assert e_dot == pytest.approx(dq @ tau, abs=1e-8 * max(1.0, abs(dq @ tau)))


def test_nonlinear_effects_and_dynamics_roundtrip(arm, rng):
    for _ in range(N_STATES):
        q, dq, tau = _state(arm, rng)
        M, C, g = arm.mass_matrix(q), arm.coriolis_matrix(q, dq), arm.gravity_torque(q)
        nle = arm.nonlinear_effects(q, dq)
        np.testing.assert_allclose(nle, C @ dq + g, atol=1e-9)
        np.testing.assert_allclose(arm.inverse_dynamics(q, dq, np.zeros(arm.nv)), nle, atol=1e-9)
        ddq = arm.forward_dynamics(q, dq, tau)
        np.testing.assert_allclose(M @ ddq + nle, tau, atol=1e-8)  # ABA against CRBA + RNEA
        np.testing.assert_allclose(arm.inverse_dynamics(q, dq, ddq), tau, atol=1e-8)
        ddq2 = rng.normal(0.0, 1.0, arm.nv)
        np.testing.assert_allclose(
            arm.forward_dynamics(q, dq, arm.inverse_dynamics(q, dq, ddq2)), ddq2, atol=1e-7
        )


def test_terms_match_individual_methods(arm, rng):
    for _ in range(N_STATES):
        q, dq, _ = _state(arm, rng)
        t = arm.terms(q, dq)
        M, C = arm.mass_matrix(q), arm.coriolis_matrix(q, dq)
        np.testing.assert_allclose(t.M, M, atol=1e-12)
        np.testing.assert_allclose(t.C, C, atol=1e-12)
        np.testing.assert_allclose(t.g, arm.gravity_torque(q), atol=1e-12)
        np.testing.assert_allclose(t.CT_dq, C.T @ dq, atol=1e-12)
        np.testing.assert_allclose(t.CT_dq, arm.coriolis_transpose_dq(q, dq), atol=1e-12)
        np.testing.assert_allclose(t.p, arm.generalized_momentum(q, dq), atol=1e-12)
        np.testing.assert_allclose(t.nle, arm.nonlinear_effects(q, dq), atol=1e-9)
        np.testing.assert_array_equal(t.q, q)
        np.testing.assert_array_equal(t.dq, dq)


def _last_link(arm):
    """A body frame moved by the last joint (so every column of its Jacobian is nonzero)."""
    return next(n for n in reversed(arm.link_names) if arm.link_parent_joint(n) == arm.nv - 1)


def test_point_jacobian_against_finite_differences(arm, rng):
    eps = 1e-6
    links = [_last_link(arm), arm.link_names[len(arm.link_names) // 2]]
    for _ in range(3):
        q = arm.random_configuration(rng)
        for link in links:
            point = rng.normal(0.0, 0.1, 3)
            J6 = arm.point_jacobian(q, link, point, angular=True)
            np.testing.assert_allclose(arm.point_jacobian(q, link, point), J6[:3], atol=1e-14)
            R0 = arm.frame_placement(q, link).rotation
            for i in range(arm.nv):
                e = np.zeros(arm.nv)
                e[i] = eps
                dp = arm.point_position(q + e, link, point) - arm.point_position(q - e, link, point)
                np.testing.assert_allclose(J6[:3, i], dp / (2 * eps), atol=1e-7)
                Rp = arm.frame_placement(q + e, link).rotation
                Rm = arm.frame_placement(q - e, link).rotation
                omega = (pin.log3(Rp @ R0.T) - pin.log3(Rm @ R0.T)) / (2 * eps)
                np.testing.assert_allclose(J6[3:, i], omega, atol=1e-7)


def test_gravity_is_gradient_of_potential_and_kinetic_energy(arm, rng):
    eps = 1e-6
    data = arm.model.createData()
    for _ in range(N_STATES):
        q, dq, _ = _state(arm, rng)
        grad = np.array(
            [
                (arm.potential_energy(q + eps * e) - arm.potential_energy(q - eps * e)) / (2 * eps)
                for e in np.eye(arm.nv)
            ]
        )
        np.testing.assert_allclose(arm.gravity_torque(q), grad, atol=1e-6)
        # ½ q̇ᵀMq̇ against Pinocchio's sum of body kinetic energies (an independent algorithm)
        t_bodies = pin.computeKineticEnergy(arm.model, data, q, dq)
        assert arm.kinetic_energy(q, dq) == pytest.approx(t_bodies, rel=1e-10, abs=1e-12)


# ---------------------------------------------------------------------- locked joints
PANDA_ARM = [f"panda_joint{i}" for i in range(1, 8)]
PANDA_FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
UR5_JOINTS = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
]


def test_panda_default_locks_fingers(panda):
    assert panda.nv == 7
    assert panda.joint_names == PANDA_ARM
    assert panda.locked_joint_names == PANDA_FINGERS


def test_panda_unlocked_and_9dof():
    full = RobotArm.from_name("panda", locked_joints=())
    nine = RobotArm.from_name("panda_9dof")
    for arm in (full, nine):
        assert arm.nv == 9
        assert arm.joint_names == PANDA_ARM + PANDA_FINGERS
        assert arm.locked_joint_names == []


def test_ur5_lock_wrist_3(ur5):
    arm = RobotArm.from_urdf(ur5.urdf_path, locked_joints=["wrist_3_joint"])
    assert ur5.joint_names == UR5_JOINTS
    assert arm.nv == 5
    assert arm.joint_names == UR5_JOINTS[:5]
    assert arm.locked_joint_names == ["wrist_3_joint"]
    # a single name is accepted as well as a sequence
    assert RobotArm.from_urdf(ur5.urdf_path, locked_joints="wrist_3_joint").nv == 5


def test_locked_model_is_the_full_model_welded(ur5, rng):
    """Locking welds a joint: M and g of the reduced arm are the full arm's rows/columns."""
    q_lock = ur5.random_configuration(rng)
    locked = ["elbow_joint", "wrist_2_joint"]
    arm = RobotArm.from_urdf(ur5.urdf_path, locked_joints=locked, lock_configuration=q_lock)
    keep = [i for i, n in enumerate(UR5_JOINTS) if n not in locked]
    assert arm.joint_names == [UR5_JOINTS[i] for i in keep]
    for _ in range(N_STATES):
        q_full = ur5.random_configuration(rng)
        q_full[[UR5_JOINTS.index(n) for n in locked]] = q_lock[
            [UR5_JOINTS.index(n) for n in locked]
        ]
        q = q_full[keep]
        np.testing.assert_allclose(
            arm.mass_matrix(q), ur5.mass_matrix(q_full)[np.ix_(keep, keep)], atol=1e-10
        )
        np.testing.assert_allclose(
            arm.gravity_torque(q), ur5.gravity_torque(q_full)[keep], atol=1e-10
        )


# ---------------------------------------------------------------------- bad inputs
def _urdf_one_joint(joint_type, joint_name="j_bad", extra=""):
    limit = '<limit lower="-1" upper="1" effort="10" velocity="1"/>'
    if joint_type not in ("revolute", "prismatic"):
        limit = ""
    inertial = (
        '<inertial><origin xyz="0.1 0 0"/><mass value="1"/>'
        '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
    )
    return f"""<?xml version="1.0"?>
<robot name="tiny">
  <link name="base"/>
  <joint name="j_ok" type="revolute">
    <parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="1"/>
  </joint>
  <link name="l1">{inertial}</link>
  <joint name="{joint_name}" type="{joint_type}">
    <parent link="l1"/><child link="l2"/><axis xyz="0 1 0"/>{limit}
  </joint>
  <link name="l2">{inertial}</link>{extra}
</robot>"""


def test_missing_file(tmp_path):
    path = tmp_path / "nope.urdf"
    with pytest.raises(ModelError, match="does not exist") as info:
        RobotArm.from_urdf(path)
    assert str(path) in str(info.value)
    with pytest.raises(ModelError, match="folder"):
        RobotArm.from_urdf(tmp_path)


def test_malformed_urdf_string():
    with pytest.raises(ModelError, match="could not parse the URDF string"):
        RobotArm.from_urdf("<robot name='x'><link name='a'></robot>")


def test_malformed_urdf_file(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(ModelError, match="could not parse") as info:
        RobotArm.from_urdf(path)
    assert "broken.urdf" in str(info.value)


@pytest.mark.parametrize("loader", [RobotArm.from_name, RobotArm.load])
def test_unknown_robot_name(loader):
    with pytest.raises(UnknownRobotError) as info:
        loader("pandaa")
    msg = str(info.value)
    assert "'pandaa'" in msg
    for name in fjr_pin.available_robots():
        assert name in msg
    assert isinstance(info.value, KeyError) and isinstance(info.value, ModelError)


def test_unknown_locked_joint(ur5):
    with pytest.raises(ModelError, match="wrist_4_joint") as info:
        RobotArm.from_urdf(ur5.urdf_path, locked_joints=["wrist_4_joint"])
    for name in UR5_JOINTS:
        assert name in str(info.value)
    with pytest.raises(ModelError, match="finger"):
        RobotArm.from_name("panda", locked_joints=["finger"])


def test_wrong_length_and_nonfinite_vectors(ur5):
    z = np.zeros(6)
    with pytest.raises(ParameterError, match=r"q .*shape \(6,\).*got shape \(5,\)"):
        ur5.mass_matrix(np.zeros(5))
    with pytest.raises(ParameterError, match=r"dq .*shape \(6,\)"):
        ur5.coriolis_matrix(z, np.zeros(7))
    with pytest.raises(ParameterError, match=r"tau .*shape \(6,\)"):
        ur5.forward_dynamics(z, z, np.zeros(2))
    with pytest.raises(ParameterError, match=r"ddq .*shape \(6,\)"):
        ur5.inverse_dynamics(z, z, np.zeros(3))
    with pytest.raises(ParameterError, match=r"q .*length-6 array.*scalar"):
        ur5.gravity_torque(0.0)
    for bad in (np.nan, np.inf, -np.inf):
        q = z.copy()
        q[2] = bad
        with pytest.raises(ParameterError, match=r"q .*finite"):
            ur5.gravity_torque(q)
        with pytest.raises(ParameterError, match=r"dq .*finite"):
            ur5.terms(z, q)
    with pytest.raises(ParameterError, match="number"):
        ur5.mass_matrix(["a"] * 6)


def test_unknown_frame(planar_2r):
    with pytest.raises(ParameterError, match="'hand'") as info:
        planar_2r.point_position([0.0, 0.0], "hand")
    assert "link2" in str(info.value)


def test_bad_gravity(ur5):
    with pytest.raises(ParameterError, match="gravity"):
        RobotArm.from_urdf(ur5.urdf_path, gravity=(0.0, -9.81))
    with pytest.raises(ParameterError, match="finite"):
        RobotArm.from_urdf(ur5.urdf_path, gravity=(0.0, 0.0, np.nan))


@pytest.mark.parametrize(
    ("joint_type", "kind"),
    [("floating", "free-flyer"), ("planar", "planar"), ("continuous", "continuous")],
)
def test_refused_joint_types(joint_type, kind):
    xml = _urdf_one_joint(joint_type, joint_name=f"my_{joint_type}_joint")
    with pytest.raises(ModelError) as info:
        RobotArm.from_urdf(xml)
    msg = str(info.value)
    assert f"'my_{joint_type}_joint'" in msg
    assert kind in msg
    assert f"locked_joints=['my_{joint_type}_joint']" in msg
    # the suggested fix works
    arm = RobotArm.from_urdf(xml, locked_joints=[f"my_{joint_type}_joint"])
    assert arm.joint_names == ["j_ok"]


def test_accepted_prismatic_joint():
    arm = RobotArm.from_urdf(_urdf_one_joint("prismatic", joint_name="slide"))
    assert arm.joint_names == ["j_ok", "slide"]
    assert arm.joint_types == ["revolute", "prismatic"]


def test_locking_every_joint_is_refused(pendulum):
    with pytest.raises(ModelError, match="no moving joint"):
        RobotArm.from_urdf(pendulum.urdf_path, locked_joints=["joint1"])


# ---------------------------------------------------------------------- every robot
@pytest.mark.slow
@pytest.mark.parametrize("name", fjr_pin.available_robots())
def test_every_robot_loads_with_its_meshes(name, rng):
    arm = RobotArm.from_name(name)
    assert arm.nv >= 1 and arm.total_mass > 0
    assert arm.urdf_path is not None and arm.urdf_path.is_file()
    M = arm.mass_matrix(arm.random_configuration(rng))
    assert np.linalg.eigvalsh(M).min() > 0
    vis, col = arm.geometry_models()
    assert vis.ngeoms > 0, f"{name}: no visual geometry"
    for geom in list(vis.geometryObjects) + list(col.geometryObjects):
        assert geom.parentJoint < arm.model.njoints
        if "BVH" in type(geom.geometry).__name__:  # a mesh, not a primitive shape
            assert os.path.isfile(geom.meshPath), f"{name}: mesh {geom.meshPath} missing"


def test_unset_urdf_limits_read_as_none():
    """double_pendulum.urdf writes lower = upper = 0, effort = velocity = 0 (a CAD
    exporter's "not set"): no range, so ±inf; a real range stays as written."""
    dp = RobotArm.from_name("double_pendulum")
    assert np.all(dp.lower_limits == -np.inf) and np.all(dp.upper_limits == np.inf)
    assert np.all(dp.effort_limits == np.inf) and np.all(dp.velocity_limits == np.inf)
    panda = RobotArm.from_name("panda")
    assert np.all(np.isfinite(panda.lower_limits)) and np.all(
        panda.lower_limits < panda.upper_limits
    )
    np.testing.assert_array_equal(panda.upper_limits, panda.model.upperPositionLimit)
