"""Dynamic identification (issue 25): against theory, not against the code's own output.

The "real robot" is a *perturbed* panda (every body's mass, centre of mass and second
moments changed by 20–30 %, so it stays physically consistent) with the sigmoid
friction Gaz et al. (RA-L 2019, Table I of the supplement) identified on the Panda;
its joint torques are Pinocchio's RNEA on that model plus the friction, measured
with encoder noise 1e-5 rad, velocity noise 1e-4 rad/s, JTS noise 0.02 N·m, at 1 kHz
with timing jitter and a dropped-sample gap. The identification starts from the
unperturbed URDF.
"""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

import fjr_pin as fp
from fjr_pin.data.log import RobotLog
from fjr_pin.ident import dynamics as dyn
from fjr_pin.model.perturb import perturbed_model as _perturbed
from fjr_pin.physics.friction import GAZ_PANDA_SIGMOID, Sigmoid

#: Gaz et al. 2019, supplementary Table I: φ1 [N·m], φ2 [s/rad], φ3 [rad/s] per joint.
GAZ_PHI = np.array([GAZ_PANDA_SIGMOID[k] for k in ("phi1", "phi2", "phi3")])
TAU_NOISE = 0.02  # N·m
Q_NOISE = 1e-5  # rad
DQ_NOISE = 1e-4  # rad/s


def perturbed_model(arm, rng):
    """A copy of the arm's model with every body changed by 20–30 % (still physical)."""
    return _perturbed(arm.model, rng)


def fourier_trajectory(arm, t, rng, harmonics=5, f0=0.2):
    """q, q̇, q̈ (N, n): a random 5-harmonic Fourier series per joint within 60 % of its range."""
    n = arm.nv
    lo, hi = arm.lower_limits, arm.upper_limits
    q, dq, ddq = (np.zeros((t.size, n)) for _ in range(3))
    for j in range(n):
        for k in range(1, harmonics + 1):
            a, b = rng.normal(size=2) / k
            w = 2 * np.pi * f0 * k
            s, c = np.sin(w * t), np.cos(w * t)
            q[:, j] += a * s + b * c
            dq[:, j] += w * (a * c - b * s)
            ddq[:, j] -= w * w * (a * s + b * c)
        scale = min(0.3 * (hi[j] - lo[j]) / np.abs(q[:, j]).max(), 1.5 / np.abs(dq[:, j]).max())
        q[:, j] = 0.5 * (lo[j] + hi[j]) + scale * q[:, j]
        dq[:, j] *= scale
        ddq[:, j] *= scale
    return q, dq, ddq


def robot_log(arm, model, duration=6.0, seed=0, jitter=5e-5, gap=(3.0, 0.006)):
    """The perturbed robot's log: samples at jittered times with one gap (module doc)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1e-3)
    t = t + rng.uniform(-jitter, jitter, t.size)
    t[0] = 0.0
    t = t[(t < gap[0]) | (t > gap[0] + gap[1])]
    q, dq, ddq = fourier_trajectory(arm, t, np.random.default_rng(100 + seed))
    data = model.createData()
    tau = np.array([pin.rnea(model, data, q[k], dq[k], ddq[k]) for k in range(t.size)])
    tau += _sigmoid(dq)
    with pytest.warns(UserWarning, match="non-uniform sampling"):
        return RobotLog(
            t=t,
            q=q + Q_NOISE * rng.normal(size=q.shape),
            dq=dq + DQ_NOISE * rng.normal(size=q.shape),
            tau_J=tau + TAU_NOISE * rng.normal(size=q.shape),
            robot="panda",
            joint_names=tuple(arm.joint_names),
        )


def _sigmoid(dq):
    phi1, phi2, phi3 = GAZ_PHI
    return phi1 / (1 + np.exp(-phi2 * (dq + phi3))) - phi1 / (1 + np.exp(-phi2 * phi3))


@pytest.fixture(scope="module")
def panda():
    return fp.RobotArm.load("panda")


@pytest.fixture(scope="module")
def truth(panda):
    return perturbed_model(panda, np.random.default_rng(1))


@pytest.fixture(scope="module")
def identified(panda, truth):
    log = robot_log(panda, truth)
    return log, fp.identify_dynamics(log, panda, friction="sigmoid")


# ---------------------------------------------------------------------- regressor
@pytest.mark.parametrize("robot", ["panda", "planar_2r", "ur5"])
def test_regressor_times_parameters_is_rnea(robot):
    """Y(q, q̇, q̈) θ = RNEA and Y_b β = RNEA (the base reduction loses nothing), on a
    perturbed model too (the identity holds for any θ, not only the URDF's)."""
    arm = fp.RobotArm.load(robot)
    rng = np.random.default_rng(3)
    model = perturbed_model(arm, rng)
    theta = np.concatenate(
        [model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)]
    )
    bmap = dyn.base_parameters(arm)
    q = np.array([arm.random_configuration(rng) for _ in range(5)])
    dq, ddq = rng.normal(size=q.shape), rng.normal(size=q.shape)
    Y = dyn.regressor(arm, q, dq, ddq)
    data = model.createData()
    for k in range(q.shape[0]):
        tau = pin.rnea(model, data, q[k], dq[k], ddq[k])
        np.testing.assert_allclose(Y[k] @ theta, tau, atol=1e-9 * max(1, np.abs(tau).max()))
        np.testing.assert_allclose(
            Y[k][:, bmap.columns] @ (bmap.A @ theta), tau, atol=1e-8 * max(1, np.abs(tau).max())
        )
    assert bmap.A.shape[0] < bmap.A.shape[1]  # some parameters are never identifiable


def test_sigmoid_friction_closed_form():
    """F(0) = 0, the limits φ1(1 − σ(φ2φ3)) and −φ1σ(φ2φ3), the tangent of linearize."""
    f = Sigmoid(phi1=GAZ_PHI[0], phi2=GAZ_PHI[1], phi3=GAZ_PHI[2])
    n = 7
    np.testing.assert_allclose(f.steady_state(np.zeros(n)), 0.0, atol=1e-15)
    s0 = 1 / (1 + np.exp(-GAZ_PHI[1] * GAZ_PHI[2]))
    np.testing.assert_allclose(f.steady_state(np.full(n, 50.0)), GAZ_PHI[0] * (1 - s0), rtol=1e-9)
    np.testing.assert_allclose(f.steady_state(np.full(n, -50.0)), -GAZ_PHI[0] * s0, rtol=1e-9)
    v = np.full(n, 0.1)
    F0, F1 = f.linearize(v, np.zeros(0), 1e-3)
    h = 1e-6
    slope = (f.steady_state(v + h) - f.steady_state(v - h)) / (2 * h)
    np.testing.assert_allclose(F1, slope, rtol=1e-6)
    np.testing.assert_allclose(F0 + F1 * v, f.steady_state(v), rtol=1e-12)
    assert np.all(F1 >= 0)


# ---------------------------------------------------------------------- accuracy
def test_held_out_rms_within_the_sensor_noise(identified):
    """The issue's target: test RMS <= 1.2 × the JTS noise on every joint, and far below
    the URDF model's."""
    _, ident = identified
    assert np.all(ident.rms_test <= 1.2 * TAU_NOISE), ident.rms_test
    assert np.all(ident.rms_test < 0.5 * ident.rms_test_urdf)


def test_base_parameters_within_3_sigma(identified, truth):
    _, ident = identified
    true_beta = ident.base.A @ np.concatenate(
        [truth.inertias[j].toDynamicParameters() for j in range(1, truth.njoints)]
    )
    z = (ident.base_values - true_beta) / ident.base_stderr
    assert np.all(np.abs(z) <= 3.0), np.round(z, 2)
    for body in ident.theta.reshape(-1, 10):  # mass > 0, pseudo-inertia PSD (to rounding)
        w = np.linalg.eigvalsh(dyn.pseudo_inertia(body))
        assert body[0] > 0 and w[0] >= -1e-12 * w[-1], w


def test_friction_parameters(identified):
    """φ1, φ2 within 5 %; φ3 (a velocity offset of a few mrad/s) within 5 % of the
    sigmoid's width 1/φ2 — a relative 5 % of φ3 = 0.0036 rad/s (joint 7) would need
    far more samples near zero velocity than a 6 s log has."""
    _, ident = identified
    got = np.array([[p["phi1"], p["phi2"], p["phi3"]] for p in ident.friction_params]).T
    np.testing.assert_allclose(got[:2], GAZ_PHI[:2], rtol=0.05)
    assert np.all(np.abs(got[2] - GAZ_PHI[2]) <= 0.05 / GAZ_PHI[1]), got[2] - GAZ_PHI[2]


def test_log_notes_the_gap(identified):
    log, ident = identified
    assert len(log.meta["gaps"]) == 1 and abs(log.meta["gaps"][0][0] - 3.0) < 2e-3
    assert any("gap" in n for n in log.notes)
    assert any("gap" in n for n in ident.notes)


# ---------------------------------------------------------------------- outputs
def test_outputs_round_trip(identified, tmp_path):
    """identified.urdf loads with 7 joints and gives the identified base parameters, M and g;
    friction.json loads into the friction classes; summary.json has the contract's keys."""
    _, ident = identified
    summary = ident.save(tmp_path)
    arm2 = fp.RobotArm.load(tmp_path / "identified.urdf")
    assert arm2.joint_names == list(ident.joint_names)
    beta2 = ident.base.A @ dyn.inertial_parameters(arm2)
    np.testing.assert_allclose(beta2, ident.base_values, atol=1e-12, rtol=1e-10)
    model = ident.arm.model.copy()
    for j in range(1, model.njoints):
        model.inertias[j] = pin.Inertia.FromDynamicParameters(ident.theta[10 * (j - 1) : 10 * j])
    data = model.createData()
    for q in (arm2.random_configuration(s) for s in range(3)):
        np.testing.assert_allclose(arm2.mass_matrix(q), pin.crba(model, data, q), atol=1e-10)
        np.testing.assert_allclose(
            arm2.gravity_torque(q), pin.computeGeneralizedGravity(model, data, q), atol=1e-10
        )
    models, offsets = fp.load_friction(tmp_path / "friction.json", with_offset=True)
    v = np.linspace(-1, 1, 11)
    for j, m in enumerate(models):
        np.testing.assert_allclose(m.steady_state(v), ident.friction[j].steady_state(v))
    np.testing.assert_allclose(offsets, ident.offset)
    for key in ("rms_train", "rms_test", "rms_test_urdf", "condition_number"):
        assert key in summary
    assert set(summary["base_parameters"]) == {"names", "values", "stderr"}
    assert "fixed_to_urdf" in summary
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["rms_test"] == pytest.approx(list(ident.rms_test))


def test_replay_with_identified_friction_sees_no_collision(identified, tmp_path):
    """On free motion the residual of the identified model, friction taken out, stays at
    the noise level (theory: r -> tau_ext = 0); the URDF model's does not."""
    import observers as ob

    log, ident = identified
    ident.save(tmp_path)
    arm2 = fp.RobotArm.load(tmp_path / "identified.urdf")
    short = log.window(0.0, 1.2)
    mo = ob.MomentumObserver(arm2, log.dt, 50.0, torque="joint")
    res = ob.replay(short, arm2, [mo], friction=ident.friction, offset=ident.offset)
    r = res["mo.r"][200:]
    assert np.max(np.abs(r)) < 0.3, np.max(np.abs(r), axis=0)
    mo0 = ob.MomentumObserver(ident.arm, log.dt, 50.0, torque="joint")
    r0 = ob.replay(short, ident.arm, [mo0])["mo.r"][200:]
    assert np.max(np.abs(r0)) > 3 * np.max(np.abs(r))


# ---------------------------------------------------------------------- logs
def test_tau_j_only_log_is_complete(tmp_path):
    """t, q, dq, tau_J is a log; CSV round trip; a log with no torque says what is missing."""
    t = np.arange(0, 0.1, 1e-3)
    q = np.column_stack([np.sin(t), np.cos(t)])
    log = RobotLog(t=t, q=q, dq=q, tau_J=q)
    assert log.tau_m is None and log.torque is log.tau_J
    path = log.save(tmp_path / "log.csv")
    header = path.read_text().splitlines()[1]
    assert header == "t,q_0,q_1,dq_0,dq_1,tau_J_0,tau_J_1"
    back = RobotLog.load(path)
    np.testing.assert_allclose(back.tau_J, q)
    bare = RobotLog(t=t, q=q, dq=q)  # loads (a JointState bag without declared effort)
    with pytest.raises(fp.ParameterError, match="no torque: expected tau_J .* or tau_m"):
        bare.torque  # noqa: B018  (the tool that needs a torque says so, with the fix)
    with pytest.raises(fp.ParameterError, match="tau_m"):
        log.require_flexible("identify(side='motor')")


# ---------------------------------------------------------------------- CLI
def test_cli_identify_dynamics_then_observe(identified, tmp_path, capsys):
    """fjr-pin identify --dynamics writes the five files with the contract's summary keys;
    fjr-pin observe on identified.urdf with --friction finds no collision on free motion
    at a 3 N*m threshold."""
    from fjr_pin.cli import main

    log, _ = identified
    path = log.save(tmp_path / "log.npz")
    out = tmp_path / "id"
    argv = ["identify", str(path), "--robot", "panda", "--dynamics", "--out", str(out)]
    assert main([*argv, "--friction", "sigmoid", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert {"rms_train", "rms_test", "rms_test_urdf", "condition_number"} <= set(summary)
    assert {"base_parameters", "fixed_to_urdf"} <= set(summary)
    assert any("last third" in n for n in summary["notes"])
    for name in ("identified.urdf", "friction.json", "summary.json", "torques.png", "residual.png"):
        assert (out / name).stat().st_size > 0, name
    short = log.window(0.0, 1.5).save(tmp_path / "short.npz")
    obs = tmp_path / "obs"
    argv = ["observe", str(short), "--robot", str(out / "identified.urdf"), "--upper", "3"]
    argv += ["--friction", str(out / "friction.json"), "--no-playback", "--out", str(obs)]
    assert main([*argv, "--json"]) == 0
    observed = json.loads(capsys.readouterr().out)
    assert observed["torque"] == "joint" and observed["metrics"]["events"] == 0
    assert main(["identify", str(path), "--robot", "panda"]) == 2  # neither --model nor --dynamics
    assert "--dynamics" in capsys.readouterr().err


def test_fourier_excitation_is_periodic_within_limits_and_better_conditioned(tmp_path):
    """q(t + T) = q(t) (a Fourier series), q̇ = dq/dt, limits kept, and the optimiser
    does not make the condition number worse than its random start."""
    from fjr_pin.cli import main
    from fjr_pin.ident.excitation import fourier_excitation

    arm = fp.RobotArm.load("planar_2r")
    ex = fourier_excitation(arm, harmonics=3, base_frequency=0.5, periods=2, iterations=5)
    half = ex.t.size // 2
    np.testing.assert_allclose(ex.q[:half], ex.q[half : 2 * half], atol=1e-9)
    np.testing.assert_allclose(np.gradient(ex.q, ex.dt, axis=0)[1:-1], ex.dq[1:-1], atol=1e-4)
    assert np.all(np.abs(ex.dq) <= 0.9 * arm.velocity_limits + 1e-12)
    assert np.all(np.abs(ex.ddq) <= 3.0 + 1e-9)
    assert ex.condition_number <= ex.condition_start
    out = tmp_path / "traj.csv"
    argv = ["excite", "--robot", "planar_2r", "--fourier", "--harmonics", "2", "--out", str(out)]
    assert main([*argv, "--iterations", "2"]) == 0
    assert json.loads(out.with_suffix(".json").read_text())["condition_number"] >= 1.0


def test_test_log_and_spans(panda, truth):
    """A second log as the test (another trajectory of the same robot): the held-out RMS
    is still at the noise level; a span outside the log is refused with the log's extent."""
    train_log = robot_log(panda, truth, duration=4.0, seed=3)
    test_log = robot_log(panda, truth, duration=2.0, seed=4)
    ident = fp.identify_dynamics(train_log, panda, friction="sigmoid", test_log=test_log)
    assert any("second log" in n for n in ident.notes)
    assert np.all(ident.rms_test <= 1.5 * TAU_NOISE), ident.rms_test
    with pytest.raises(fp.ParameterError, match="the log covers"):
        fp.identify_dynamics(train_log, panda, train=(0, 3), test=(10, 12))
