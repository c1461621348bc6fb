"""Controllers against theory: control laws, Tomei's regulation, the static offsets.

* ``JointPDGravity`` and ``MotorPD`` compute their laws (report eq. 22 for MotorPD)
  from the step's data, checked against formulas written here;
* MotorPD with θ_d = q_d + K⁻¹g(q_d) (Tomei 1991) regulates the panda's elastic
  joints to q_d; the plain motor PD leaves the static offset that solving the
  equilibrium equations independently (fsolve) predicts, ≈ −K⁻¹g(q_d) to first order;
* the report's experiment (planar 2R, LuGre, PD + gravity compensation): it sticks
  near the target with an error that static friction allows, |e_i| <= Fs/Kp, and
  does not oscillate; without friction the same loop converges to q_d.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import fsolve

import fjr_pin as fp
from fjr_pin import (
    FlexibleJointPlant,
    FlexibleJoints,
    JointPDGravity,
    Measurement,
    MotorPD,
    ParameterError,
    RigidPlant,
    StepData,
)
from fjr_pin.control.controllers import gravity_table
from fjr_pin.physics.friction import LuGre

K_PANDA = 1e4  # [N*m/rad]
B_PANDA = 0.5  # [kg*m^2]
QD_PANDA = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])  # regulation target [rad]
KP, KD = 1000.0, 50.0  # motor PD gains [N*m/rad], [N*m*s/rad]

# The report's experiment (DESIGN.md, "The report's experiment").
REPORT_LUGRE = dict(sigma0=100.0, sigma1=10.0, sigma2=0.4, fc=1.0, fs=1.5, vs=0.001)
REPORT_KP, REPORT_KD = 50.0, 5.0
REPORT_Q0 = np.array([0.7854, -np.pi / 2])
REPORT_QD = np.array([0.2, 0.0])


@pytest.fixture(scope="module")
def panda_fjr(panda) -> FlexibleJointPlant:
    return FlexibleJointPlant(panda, FlexibleJoints(K_PANDA, B_PANDA))


def _step(arm, rng, t=0.3, flexible=True):
    n = arm.nv
    q, dq = arm.random_configuration(rng), rng.normal(size=n)
    meas = Measurement(
        t=t,
        q=q,
        dq=dq,
        theta=q + rng.normal(0, 1e-3, n) if flexible else None,
        dtheta=rng.normal(size=n) if flexible else None,
        tau_j=rng.normal(size=n) if flexible else None,
    )
    return StepData(0, t, 1e-3, meas, arm.terms(q, dq), np.zeros(n), flexible)


# ---------------------------------------------------------------------- control laws
def test_joint_pd_gravity_law(panda, rng):
    traj = fp.Sine(center=QD_PANDA, amplitude=0.1, frequency=0.7, phase=0.3)
    step = _step(panda, rng, flexible=False)
    kp = rng.uniform(10, 100, panda.nv)
    ctrl = JointPDGravity(kp, 4.0, traj)
    ctrl.reset(step)
    qd, dqd = traj(step.t)
    m = step.meas
    expected = kp * (qd - m.q) + 4.0 * (dqd - m.dq) + panda.gravity_torque(m.q)
    np.testing.assert_allclose(ctrl.command(step), expected, rtol=1e-12, atol=1e-12)
    no_g = JointPDGravity(kp, 4.0, QD_PANDA, gravity_compensation=False)
    no_g.reset(step)
    np.testing.assert_allclose(no_g.command(step), kp * (QD_PANDA - m.q) - 4.0 * m.dq, rtol=1e-12)


@pytest.mark.parametrize("feedforward", ["tomei", "gravity", "none"])
def test_motor_pd_law_eq22(panda, panda_fjr, rng, feedforward):
    """τ_m = Kp(θ_d − θ) + Kd(θ̇_d − θ̇) + g_ff with θ_d = q_d + K⁻¹g(q_d) (Tomei), q_d, q_d."""
    step = _step(panda, rng)
    ctrl = MotorPD(KP, KD, QD_PANDA, feedforward=feedforward)
    ctrl.bind(panda_fjr)
    ctrl.reset(step)
    gd = panda.gravity_torque(QD_PANDA)
    theta_d = {"tomei": QD_PANDA + gd / K_PANDA, "gravity": QD_PANDA, "none": QD_PANDA}[feedforward]
    g_ff = np.zeros(panda.nv) if feedforward == "none" else gd
    m = step.meas
    expected = KP * (theta_d - m.theta) - KD * m.dtheta + g_ff
    np.testing.assert_allclose(ctrl.command(step), expected, rtol=1e-12, atol=1e-10)


def test_motor_pd_moving_reference(panda, panda_fjr, rng):
    traj = fp.Sine(center=QD_PANDA, amplitude=0.2, frequency=1.0)
    step = _step(panda, rng)
    ctrl = MotorPD(KP, KD, traj)
    ctrl.bind(panda_fjr)
    ctrl.reset(step)
    qd, dqd = traj(step.t)
    gd = panda.gravity_torque(qd)
    m = step.meas
    expected = KP * (qd + gd / K_PANDA - m.theta) + KD * (dqd - m.dtheta) + gd
    np.testing.assert_allclose(ctrl.command(step), expected, rtol=1e-12, atol=1e-10)


def test_motor_pd_input_checks(panda):
    with pytest.raises(ParameterError, match="feedforward"):
        MotorPD(KP, KD, QD_PANDA, feedforward="magic")
    with pytest.raises(ParameterError, match="FlexibleJointPlant"):
        MotorPD(KP, KD, QD_PANDA).bind(RigidPlant(panda))
    plant = FlexibleJointPlant(panda, FlexibleJoints(K_PANDA, B_PANDA))
    with pytest.raises(ParameterError, match="kp"):
        fp.simulate(plant, MotorPD(-1.0, KD, QD_PANDA), 0.01, q0=QD_PANDA)
    with pytest.raises(ParameterError, match="q_des"):
        fp.simulate(plant, MotorPD(KP, KD, QD_PANDA[:3]), 0.01, q0=QD_PANDA)


@pytest.mark.parametrize(
    "traj",
    [
        fp.Sine(center=[0.1, -0.2], amplitude=[0.3, 0.1], frequency=[0.5, 2.0], phase=[0.0, 1.0]),
        fp.SmoothStep(start=[0.0, 1.0], goal=[1.0, -1.0], duration=2.0, t0=0.5),
    ],
)
def test_reference_velocity_is_the_derivative(traj):
    """q̇_d returned by a trajectory is dq_d/dt (central differences)."""
    eps = 1e-6
    for t in np.linspace(0.0, 3.0, 31):
        q, dq = traj(t)
        fd = (traj(t + eps)[0] - traj(t - eps)[0]) / (2 * eps)
        np.testing.assert_allclose(dq, fd, rtol=1e-6, atol=1e-6)


def test_smooth_step_endpoints():
    s = fp.SmoothStep(start=[0.0, 1.0], goal=[1.0, -1.0], duration=2.0, t0=0.5)
    np.testing.assert_allclose(s(0.0)[0], [0.0, 1.0])
    np.testing.assert_allclose(s(2.5)[0], [1.0, -1.0])
    np.testing.assert_allclose(s(1.5)[0], [0.5, 0.0])  # minimum jerk is symmetric
    np.testing.assert_allclose(s(3.0)[1], [0.0, 0.0])


# ---------------------------------------------------------------------- regulation
def test_tomei_motor_pd_regulates_panda_to_q_des(panda, panda_fjr):
    """Eq. (22) regulates the elastic panda (no friction, no damping) to q_d exactly.

    From q0 = q_d + 0.1 rad: within 1e-4 rad after 0.8 s (measured), max error
    over [4, 5] s below 1e-4 rad (measured ~1e-5, residual undamped link vibration).
    At the equilibrium θ = θ_d = q_d + K⁻¹g(q_d) and τ_j = g(q_d).
    """
    r = fp.simulate(panda_fjr, MotorPD(KP, KD, QD_PANDA), 5.0, q0=QD_PANDA + 0.1)
    last = r.t >= 4.0
    assert np.abs(r.q[last] - QD_PANDA).max() < 1e-4
    gd = panda.gravity_torque(QD_PANDA)
    np.testing.assert_allclose(r.theta[last].mean(axis=0), QD_PANDA + gd / K_PANDA, atol=1e-4)
    np.testing.assert_allclose(r.tau_j[last].mean(axis=0), gd, atol=0.5)


def test_plain_motor_pd_leaves_the_predicted_static_offset(panda, panda_fjr):
    """Plain motor PD (θ_d = q_d, + g(q_d)): the links settle where

        g(q) = K(θ − q)                     (link at rest)
        Kp(q_d − θ) + g(q_d) = K(θ − q)     (motor at rest),

    solved here with fsolve. The simulated offset (mean over the last second)
    matches it to 1e-5 rad (measured 5e-6; offsets are ~2e-3 rad). To first order in
    1/K it is −K⁻¹g(q_d): relative difference below 5 % (measured 2.8 %, the size of
    ‖∂g/∂q‖/Kp); the linearised formula δ = −(K + G + K Kp⁻¹ G)⁻¹ g(q_d),
    G = ∂g/∂q(q_d), matches to second order (1e-3 relative; measured 1e-4).
    """
    K = panda_fjr.K
    gd = panda.gravity_torque(QD_PANDA)
    r = fp.simulate(
        panda_fjr, MotorPD(KP, KD, QD_PANDA, feedforward="gravity"), 5.0, q0=QD_PANDA + 0.1
    )
    last = r.t >= 4.0
    offset_sim = r.q[last].mean(axis=0) - QD_PANDA

    def equilibrium(x):
        q, th = x[:7], x[7:]
        return np.concatenate(
            [panda.gravity_torque(q) - K * (th - q), KP * (QD_PANDA - th) + gd - K * (th - q)]
        )

    sol, info, ok, msg = fsolve(equilibrium, np.concatenate([QD_PANDA, QD_PANDA]), full_output=True)
    assert ok == 1, msg
    assert np.abs(equilibrium(sol)).max() < 1e-9
    offset_eq, theta_eq = sol[:7] - QD_PANDA, sol[7:]
    assert np.abs(offset_eq).max() > 1e-3  # a real offset, well above the tolerances
    np.testing.assert_allclose(offset_sim, offset_eq, rtol=0, atol=1e-5)
    np.testing.assert_allclose(r.theta[last].mean(axis=0), theta_eq, rtol=0, atol=1e-5)
    first_order = -gd / K
    rel = np.linalg.norm(offset_eq - first_order) / np.linalg.norm(first_order)
    assert rel < 0.05
    eps = 1e-6
    G = np.column_stack(
        [
            (panda.gravity_torque(QD_PANDA + eps * e) - panda.gravity_torque(QD_PANDA - eps * e))
            / (2 * eps)
            for e in np.eye(7)
        ]
    )
    Kmat = np.diag(K)
    linear = -np.linalg.solve(Kmat + G + Kmat @ G / KP, gd)
    assert np.linalg.norm(linear - offset_eq) < 1e-3 * np.linalg.norm(offset_eq)
    # and the Tomei variant removes it (previous test): the offset is the missing K⁻¹g(q_d)


# ---------------------------------------------------------------------- the report's experiment
def _report_run(planar_2r, friction):
    plant = RigidPlant(planar_2r, friction)
    ctrl = JointPDGravity(REPORT_KP, REPORT_KD, REPORT_QD)
    return fp.simulate(plant, ctrl, 20.0, dt=1e-3, q0=REPORT_Q0)


@pytest.mark.slow
def test_report_experiment_sticks_within_static_friction(planar_2r):
    """The report's setup with friction opposing motion (DESIGN.md): no oscillation.

    At rest the gravity term is compensated exactly, so joint i's balance is
    Kp e_i = F_i = σ0 z_i (LuGre at v = 0), and |σ0 z| <= Fs in pre-sliding: hence
    |e_i| <= Fs/Kp = 0.03 rad. Measured: e = (−0.0056, 0.0105) rad, at rest from
    t ≈ 6.2 s, peak-to-peak 0 over the last 2 s. Without friction the same loop
    reaches q_d (error < 1e-6 rad at 20 s).
    """
    fs, s0 = REPORT_LUGRE["fs"], REPORT_LUGRE["sigma0"]
    r = _report_run(planar_2r, LuGre(**REPORT_LUGRE))
    assert r.t[-1] == pytest.approx(20.0)
    last = r.t >= 18.0
    assert np.ptp(r.q[last], axis=0).max() < 1e-9  # does not oscillate
    assert np.abs(r.dq[last]).max() < 1e-9
    e = REPORT_QD - r.q[-1]
    assert np.abs(e).max() > 1e-3  # a real, nonzero steady error ...
    assert np.all(np.abs(e) <= fs / REPORT_KP * (1 + 1e-9))  # ... that static friction allows
    # the force balance behind the bound: Kp e = σ0 z, and |σ0 z| <= Fs
    np.testing.assert_allclose(REPORT_KP * e, s0 * r.z[-1], rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(s0 * r.z) <= fs * (1 + 1e-9))

    r0 = _report_run(planar_2r, None)
    assert np.abs(REPORT_QD - r0.q[-1]).max() < 1e-6


# --------------------------------------------------------------------------- g(q_d) table
@pytest.mark.parametrize("rows", [1, 2, 50])
@pytest.mark.parametrize("name", ["panda", "ur5", "pendulum_1dof"])
def test_gravity_table_equals_pinocchio_gravity_per_row(name, rows, rng):
    """The batched g(q_d) of a moving reference is Pinocchio's computeGeneralizedGravity
    of every row to round-off, also for one joint and one row (where a (1, N) array is
    both C and F ordered), and a row alone gives the bits it gives in a table (the
    per-step path of MotorPD and the compiled loop's table agree)."""
    arm = fp.RobotArm.from_name(name)
    q = rng.uniform(-1.5, 1.5, (rows, arm.nv))
    table = gravity_table(arm, q)
    data = arm.model.createData()
    expected = np.array([pin.computeGeneralizedGravity(arm.model, data, row) for row in q])
    assert table.shape == (rows, arm.nv)
    np.testing.assert_allclose(table, expected, rtol=0, atol=1e-12)
    for k in range(rows):
        assert np.array_equal(gravity_table(arm, q[k]), table[k : k + 1])


def test_gravity_table_leaves_fork_usable(panda, rng):
    """No OpenMP worker pool is left behind: a process forked afterwards runs Pinocchio
    and returns (after rneaInParallel on 2 threads such a child hangs)."""
    import multiprocessing as mp

    gravity_table(panda, rng.uniform(-1, 1, (20, panda.nv)))
    ctx = mp.get_context("fork")
    with ctx.Pool(1) as pool:
        result = pool.apply_async(_gravity_of_zero, (panda.nv,))
        g = result.get(timeout=60)
    np.testing.assert_allclose(g, panda.gravity_torque(np.zeros(panda.nv)), atol=1e-12)


def _gravity_of_zero(n):
    arm = fp.RobotArm.from_name("panda")
    return gravity_table(arm, np.zeros((3, n)))[1]


def test_reprs_are_compact_and_exact():
    """Metadata reprs: uniform arrays as [v]*n, short arrays with exact floats."""
    traj = fp.Sine(center=np.array([0.1, -1.5707963267948966, 0.0]), amplitude=np.full(3, 0.2))
    text = repr(fp.MotorPD(np.array([100.0, 200.0, 300.0]), 5.0, traj))
    assert "center=[0.1, -1.5707963267948966, 0.0]" in text
    assert "amplitude=[0.2]*3" in text and "kp=[100.0, 200.0, 300.0]" in text
    assert text.startswith("MotorPD(") and "feedforward='tomei'" in text


@pytest.mark.parametrize("kp", ["200", ["1", "2"], "abc"])
def test_gains_given_as_text_are_refused(kp):
    """numpy would read "200" as 200.0; a gain typed as text is a mistake to report."""
    with pytest.raises(ParameterError, match=r"kp \[N\*m/rad\]: expected a number .* of type"):
        MotorPD(kp, 1.0, [0.1])


def test_reference_tables_are_kept_per_task_and_equal_a_fresh_one(panda, panda_fjr):
    """A second run with the same Sine / SmoothStep, dt, length and arm gets the kept
    (read-only) table: the numbers a fresh computation gives; any change of the
    trajectory's values, dt, length or feedforward computes a new one."""
    from fjr_pin.control import controllers as cc

    def pd(traj, kp=100.0):
        c = fp.MotorPD(kp, 10.0, traj)
        c._setup_gains(panda.nv)  # what reset() does first
        return c

    home = panda.home()
    sine = fp.Sine(home, 0.2, 0.5, 0.3)
    first = cc._reference_table(pd(kp=100.0, traj=sine), panda_fjr, 1e-3, 500, True)
    again = cc._reference_table(
        pd(kp=50.0, traj=fp.Sine(home.copy(), 0.2, 0.5, 0.3)), panda_fjr, 1e-3, 500, True
    )
    assert again is first and not first.flags.writeable
    fresh = cc._new_reference_table(pd(kp=1.0, traj=sine), panda_fjr, 1e-3, 500, True, 7)
    assert np.array_equal(first, fresh)
    others = [
        (fp.Sine(home, 0.2, 0.5, 0.30001), 1e-3, 500, True),
        (sine, 2e-3, 500, True),
        (sine, 1e-3, 499, True),
        (sine, 1e-3, 500, False),
    ]
    for traj, dt, steps, grav in others:
        t = cc._reference_table(pd(kp=100.0, traj=traj), panda_fjr, dt, steps, grav)
        assert t is not first
        assert np.array_equal(t, cc._new_reference_table(
            pd(kp=100.0, traj=traj), panda_fjr, dt, steps, grav, 7))  # fmt: skip
    step = fp.SmoothStep(home, home + 0.1, 0.2)
    a = cc._reference_table(pd(kp=100.0, traj=step), panda_fjr, 1e-3, 300, True)
    assert cc._reference_table(pd(kp=9.0, traj=step), panda_fjr, 1e-3, 300, True) is a
    assert len(cc._TABLES[panda.kinetics]) <= cc._TABLES_PER_ARM
    steps = cc._TABLE_MAX_BYTES // (3 * 7 * 8)  # one row more than the largest kept
    big = [cc._reference_table(pd(traj=sine), panda_fjr, 1e-3, steps, True) for _ in range(2)]
    assert big[0] is not big[1] and big[0].flags.writeable

    def wave(t):  # an arbitrary callable: never kept (it may change between runs)
        return home + 0.1 * np.sin(t)

    w1 = cc._reference_table(pd(kp=100.0, traj=wave), panda_fjr, 1e-3, 50, True)
    w2 = cc._reference_table(pd(kp=100.0, traj=wave), panda_fjr, 1e-3, 50, True)
    assert w1 is not w2 and np.array_equal(w1, w2)
