"""Loads and force identification in the compiled loop (issue 11).

The Python loop is the reference: the compiled loop sums τ_ext = Σ Jᵀ [F; moment] in
a kernel from the joint Jacobians Pinocchio's Coriolis pass leaves in ``arm.data``,
with the kernels the loads' own methods call, so every recorded signal must be
*equal*. The pieces are held against independent computations: the point Jacobian
against Pinocchio's frame Jacobian (``RobotArm.point_jacobian``), the least-squares
force against numpy's LAPACK solver, τ_ext against Jᵀ F and the ramp's closed form.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import fjr_pin as fp
from fjr_pin import (
    FlexibleJointPlant,
    FlexibleJoints,
    JointPDGravity,
    JointTorque,
    LuGre,
    MotorPD,
    PointForce,
    RigidPlant,
)
from fjr_pin.loop import fast
from fjr_pin.physics.loads import PointJacobian
from observers import FirstOrderFrictionObserver, MomentumObserver
from observers.collision import least_squares_force_into

QC = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])  # [rad]
TRAJ = fp.Sine(center=QC, amplitude=np.full(7, 0.2), frequency=1.0, phase=-np.pi / 2)
NOISE = {"q": 1e-5, "dq": 1e-3, "theta": 1e-5, "dtheta": 1e-3, "tau_j": 0.01}
POINT = (0.0, 0.08, 0.05)  # [m], in the link frame


class _Spring:
    """A user's own load type: a joint-space spring toward QC, active in [0.02, 0.06) s."""

    t_start, t_end = 0.02, 0.06

    def check(self, arm):
        pass

    def joint_torque(self, arm, q, t):
        if t < self.t_start or t >= self.t_end:
            return np.zeros(arm.nv)
        return -20.0 * (np.asarray(q) - QC)


LOAD_CASES = {
    "point-ramp-moment": [
        PointForce(
            "panda_link6",
            (10.0, -15.0, 20.0),
            POINT,
            t_start=0.01,
            t_end=0.06,
            ramp=0.01,
            moment=(0.5, -1.0, 0.2),
        ),
    ],  # fmt: skip
    "point-callable": [
        PointForce(
            "panda_link7",
            lambda t: np.array([5.0, 0.0, -8.0 * np.sin(60 * t)]),
            POINT,
            t_start=0.02,
            t_end=0.07,
        ),
    ],  # fmt: skip
    "joint-torques": [
        JointTorque(2.0, t_start=0.01, t_end=0.04),
        JointTorque(np.linspace(-1.0, 1.0, 7), t_start=0.03, t_end=0.05),
        JointTorque(lambda t: np.full(7, np.cos(40 * t)), t_start=0.05, t_end=0.08),
    ],
    "mixed-overlapping": [
        JointTorque(np.linspace(0.5, -0.5, 7), t_start=0.0, t_end=0.05),
        PointForce(
            "panda_link4", (0.0, 12.0, 0.0), (0.05, 0.0, 0.0), t_start=0.03, t_end=0.09, ramp=0.005
        ),
        _Spring(),
        PointForce("panda_link6", (-6.0, 3.0, 9.0), POINT, t_start=0.04, t_end=0.08),
    ],  # fmt: skip
}


def _plant(arm):
    fr = LuGre(sigma0=1e4, sigma1=30.0, sigma2=0.1, fc=0.5, fs=0.8, vs=0.01)
    return FlexibleJointPlant(arm, FlexibleJoints(1e4, 0.5, friction=fr))


def _run(arm, compiled, loads, sensors=None, t_final=0.1, **kw):
    obs = [FirstOrderFrictionObserver(1e-3, 200.0, 0.5), MomentumObserver(arm, 1e-3, 50.0)]
    return fp.simulate(
        _plant(arm), MotorPD(300.0, 30.0, TRAJ), t_final, q0=QC - 0.2, observers=obs,
        loads=loads, sensors=sensors, compiled=compiled, **kw,
    )  # fmt: skip


def _assert_equal(a, b):
    assert list(a.signals) == list(b.signals)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


@pytest.mark.parametrize("case", sorted(LOAD_CASES))
def test_compiled_loads_match_the_python_loop_bit_for_bit(panda, case):
    loads = LOAD_CASES[case]
    sensors = fp.Sensors(noise=NOISE, seed=3)
    fast_r, slow = _run(panda, True, loads, sensors), _run(panda, False, loads, sensors)
    assert fast_r.meta["compiled"] is True and slow.meta["compiled"] is False
    assert np.abs(fast_r.tau_ext).max() > 0.1  # the loads acted
    _assert_equal(fast_r, slow)


@pytest.mark.parametrize("integrator", ["semi-implicit", "symplectic"])  # the default: implicit
def test_compiled_loads_with_the_other_compiled_integrators(panda, integrator):
    loads = LOAD_CASES["mixed-overlapping"]
    fast_r = _run(panda, True, loads, t_final=0.09, integrator=integrator)
    slow = _run(panda, False, loads, t_final=0.09, integrator=integrator)
    _assert_equal(fast_r, slow)


def test_loads_make_no_pinocchio_call(panda, monkeypatch):
    """The point loads' Jacobians come from the kinetics' placements (in the loads
    kernel, and in PointJacobian for the Python loop): with Pinocchio's Jacobian and
    placement calls made to fail, both loops still run, and agree bit for bit."""

    def refuse(*args):
        raise AssertionError("a Pinocchio Jacobian call during the run")

    loads = LOAD_CASES["mixed-overlapping"]
    _run(panda, True, loads), _run(panda, False, loads)  # compile / load first
    for name in ("computeJointJacobians", "forwardKinematics", "framesForwardKinematics"):
        monkeypatch.setattr(pin, name, refuse)
    _assert_equal(_run(panda, True, loads), _run(panda, False, loads))


def test_compiled_tau_ext_is_the_transposed_jacobian_times_the_ramped_force(panda):
    """τ_ext(t_k) = s(t_k) J(q_k)ᵀ [F; moment] with Pinocchio's own frame Jacobian and
    the cosine ramp s = (1 − cos(π·min(1, (t − t0)/T, (t1 − t)/T)))/2; a JointTorque
    adds its torque exactly inside [t0, t1) and nothing outside."""
    F, M, T = np.array([10.0, -15.0, 20.0]), np.array([0.5, -1.0, 0.2]), 0.01
    t0, t1 = 0.01, 0.06
    tq = np.linspace(-1.0, 1.0, 7)
    loads = [
        PointForce("panda_link6", F, POINT, t_start=t0, t_end=t1, ramp=T, moment=M),
        JointTorque(tq, t_start=0.03, t_end=0.05),
    ]
    r = _run(panda, True, loads, t_final=0.08)
    for k, t in enumerate(r.t):
        s = 0.0
        if t0 <= t < t1:
            s = 0.5 - 0.5 * np.cos(np.pi * min(1.0, (t - t0) / T, (t1 - t) / T))
        J = panda.point_jacobian(r.q[k], "panda_link6", POINT, angular=True)
        want = s * J.T @ np.r_[F, M] + (tq if 0.03 <= t < 0.05 else 0.0)
        np.testing.assert_allclose(r.tau_ext[k], want, rtol=1e-12, atol=1e-12, err_msg=f"t={t}")


def test_compiled_loads_on_a_one_joint_arm(pendulum):
    """nv = 1 (Pinocchio hands data.J over without its column axis): equal to the Python
    loop and to τ = (r × F)·axis from the geometry."""
    arm = pendulum
    F, point = np.array([0.0, 0.0, -4.0]), (0.1, 0.0, 0.0)
    loads = [PointForce(arm.link_names[-1], F, point, t_start=0.0, t_end=0.05)]

    def run(compiled):
        return fp.simulate(
            RigidPlant(arm), JointPDGravity(5.0, 0.5, [0.4]), 0.05, q0=[0.3], loads=loads,
            compiled=compiled,
        )  # fmt: skip

    fast_r, slow = run(True), run(False)
    assert fast_r.meta["compiled"] is True
    _assert_equal(fast_r, slow)
    J = arm.point_jacobian(fast_r.q[10], arm.link_names[-1], point)
    np.testing.assert_allclose(fast_r.tau_ext[10], J.T @ F, rtol=1e-12)


# ---------------------------------------------------------------------- the pieces
@pytest.mark.parametrize("name", ["panda", "ur5", "planar_2r", "pendulum_1dof"])
def test_point_jacobian_equals_pinocchios_frame_jacobian(name):
    arm = fp.RobotArm.from_name(name)
    rng = np.random.default_rng(7)
    for link in arm.link_names:
        jac = PointJacobian(arm, link, (0.03, -0.02, 0.07))
        for _ in range(3):
            q = arm.home() + 0.5 * rng.standard_normal(arm.nv)
            want = arm.point_jacobian(q, link, (0.03, -0.02, 0.07), angular=True)
            np.testing.assert_allclose(jac.at(q), want, rtol=0, atol=1e-13, err_msg=link)


def test_least_squares_force_against_lapack():
    """The Jacobi-SVD least squares equals numpy's gelsd (its error within a few
    rounding errors times cond), on full-rank and rank-2 problems of 3 to 9 joints."""
    rng = np.random.default_rng(1)
    for trial in range(300):
        n = int(rng.integers(3, 10))
        J = rng.standard_normal((3, n)) * 10.0 ** rng.uniform(-2, 2, size=(3, 1))
        rank2 = trial % 4 == 0
        if rank2:
            J[2] = 0.7 * J[0] - 1.3 * J[1]
        r = rng.standard_normal(n)
        F = np.empty(3)
        cond = least_squares_force_into(J, r, F)
        want = np.linalg.lstsq(J.T, r, rcond=1e-12)[0]
        s = np.linalg.svd(J, compute_uv=False)
        if rank2:
            assert cond == np.inf
            scale = np.linalg.norm(want)
            np.testing.assert_allclose(F, want, rtol=0, atol=1e-9 * scale)
        else:
            assert cond == pytest.approx(s[0] / s[-1], rel=1e-10)
            tol = 50 * np.finfo(float).eps * cond * np.linalg.norm(want)
            np.testing.assert_allclose(F, want, rtol=0, atol=tol)


def test_a_load_that_reallocates_arm_data_jacobians_cannot_disturb_the_run(panda):
    """No Pinocchio pass of the compiled loop leaves joint Jacobians in arm.data (its
    Coriolis matrix is the kernel's, issue 24), so the point loads' kernel reads those
    of a Data of its own: a Python load that replaces arm.data.J changes nothing (the
    run equals the same run with a load that does not), and nothing stays registered.
    (CompiledLoads' address check of the Jacobians it does read stays in place.)"""

    class Reallocating(JointTorque):
        def joint_torque(self, arm, q, t):
            n = arm.nv  # resizing makes Eigen reallocate
            arm.data.J = np.zeros((6, n + 3))
            arm.data.J = np.zeros((6, n))
            return super().joint_torque(arm, q, t)

    point = PointForce("panda_link6", (1.0, 2.0, 3.0), POINT)
    try:
        moved = _run(panda, True, [point, Reallocating(np.zeros(7), 0.005)], t_final=0.02)
        assert not fast._LOAD_BUFFERS  # nothing left registered
    finally:
        panda.data = panda.model.createData()
    plain = _run(panda, True, [point, JointTorque(np.zeros(7), 0.005)], t_final=0.02)
    assert moved.meta["compiled"] is True
    assert np.abs(moved.tau_ext).max() > 0.1  # the point load acted
    _assert_equal(moved, plain)


def test_a_linear_rise_is_compiled_and_is_the_callable_it_replaces(panda):
    """PointForce(rise=): F · min(1, (t − t0)/rise) in the window, as the callable
    ``lambda t: F * min(1, (t - t0)/rise)`` gives it (bit for bit) — but as a constant
    load of the compiled loads kernel (no Python per step); both loops agree."""
    from fjr_pin.loop import fast

    F, P, t0, t1, rise = np.array([3.0, -20.0, 8.0]), (0.0, 0.01, 0.05), 0.02, 0.09, 0.03
    lin = fp.PointForce("panda_link5", F, P, t0, t1, rise=rise)
    closure = fp.PointForce(
        "panda_link5", lambda t: F * min(1.0, (t - t0) / rise), P, t0, t1
    )  # fmt: skip
    kind, _, _ = fast._load_parameters(lin, panda)
    assert kind == fast.LOAD_POINT  # a constant load: the compiled kernel alone
    assert fast._load_parameters(closure, panda)[0] == fast.LOAD_POINT_WRENCH
    for t in (0.0, t0, t0 + 0.01, t0 + rise, 0.08, t1):
        assert np.array_equal(lin.wrench(t), closure.wrench(t))
    assert lin.scale(t0 + rise / 3) == pytest.approx(1 / 3)
    runs = {}
    for name, load in (("lin", lin), ("closure", closure)):
        for compiled in (True, False):
            runs[name, compiled] = _run(panda, compiled, [load], t_final=0.12)
    for key in ("tau_ext", "q", "dq"):
        ref = runs["lin", True].signals[key]
        for other in (("lin", False), ("closure", True), ("closure", False)):
            np.testing.assert_array_equal(runs[other].signals[key], ref, err_msg=f"{key} {other}")
    assert np.abs(runs["lin", True].tau_ext).max() > 1.0


@pytest.mark.parametrize("rise", [-0.1, float("nan"), "fast"])
def test_a_bad_rise_is_refused(rise):
    from fjr_pin.errors import ParameterError

    with pytest.raises(ParameterError, match=r"PointForce.rise \[s\]: expected a finite number"):
        fp.PointForce("panda_link5", (1.0, 0, 0), rise=rise)
