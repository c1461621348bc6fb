"""Sensors and collision detection in the compiled loop (issue 11, part 1).

The Python loop is the reference: with the same seed, both loops draw the same noise
up front and call the same sensor and detector kernels, so every recorded signal must
be *equal* (not close). The new sensor models are held against their closed forms:
a delay of d samples is the true signal shifted by d samples, a bias shifts it by
exactly b.
"""

from __future__ import annotations

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin import FlexibleJointPlant, FlexibleJoints, LuGre, MotorPD, ParameterError, PointForce
from observers import CollisionDetector, FirstOrderFrictionObserver, MomentumObserver

QC = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])  # [rad]
TRAJ = fp.Sine(center=QC, amplitude=np.full(7, 0.2), frequency=1.0, phase=-np.pi / 2)
NOISE = {"q": 1e-5, "dq": 1e-3, "theta": 1e-5, "dtheta": 1e-3, "tau_j": 0.01}


def _plant(arm):
    fr = LuGre(sigma0=1e4, sigma1=30.0, sigma2=0.1, fc=0.5, fs=0.8, vs=0.01)
    return FlexibleJointPlant(arm, FlexibleJoints(1e4, 0.5, friction=fr))


def _run(arm, compiled, sensors, t_final=0.2, observers=None, loads=(), **kw):
    if observers is None:
        observers = [
            FirstOrderFrictionObserver(1e-3, 200.0, 0.5),
            MomentumObserver(arm, 1e-3, 50.0),
        ]
    return fp.simulate(
        _plant(arm), MotorPD(300.0, 30.0, TRAJ), t_final, q0=QC - 0.2,
        observers=observers, loads=loads, sensors=sensors, compiled=compiled, **kw,
    )  # fmt: skip


def _assert_equal(a, b):
    assert list(a.signals) == list(b.signals)
    for key in a.signals:
        np.testing.assert_array_equal(a.signals[key], b.signals[key], err_msg=key)


SENSOR_CASES = {
    "noise": fp.Sensors(noise=NOISE, seed=4),
    "quantisation": fp.Sensors(quantization={"q": 2 * np.pi / 2**19, "tau_j": 0.01}),
    "bias": fp.Sensors(bias={"tau_j": 0.3, "dq": [0.01 * i for i in range(7)]}),
    "delay": fp.Sensors(delay={"q": 2, "tau_j": 3}),
    "all": fp.Sensors(
        noise=NOISE, quantization={"theta": 1e-5}, bias={"q": -1e-3}, delay={"dtheta": 1}, seed=9
    ),
}


@pytest.mark.parametrize("case", sorted(SENSOR_CASES))
def test_compiled_sensors_match_the_python_loop_bit_for_bit(panda, case):
    sensors = SENSOR_CASES[case]
    fast, slow = _run(panda, True, sensors), _run(panda, False, sensors)
    assert fast.meta["compiled"] is True and slow.meta["compiled"] is False
    assert "meas.tau_j" in fast.signals
    _assert_equal(fast, slow)


@pytest.mark.parametrize("integrator", ["semi-implicit", "symplectic"])  # the default: implicit
def test_compiled_sensors_with_the_other_compiled_integrators(panda, integrator):
    sensors = SENSOR_CASES["all"]
    fast = _run(panda, True, sensors, t_final=0.05, integrator=integrator)
    slow = _run(panda, False, sensors, t_final=0.05, integrator=integrator)
    assert fast.meta["compiled"] is True
    _assert_equal(fast, slow)


def test_delay_is_the_true_signal_shifted_by_d_samples(panda):
    d = {"q": 3, "tau_j": 1, "dtheta": 5}
    r = _run(panda, True, fp.Sensors(delay=d))
    for key, k in d.items():
        true, meas = r.signals[key], r.signals[f"meas.{key}"]
        np.testing.assert_array_equal(meas[k:], true[:-k])
        np.testing.assert_array_equal(meas[:k], np.broadcast_to(true[0], meas[:k].shape))
    np.testing.assert_array_equal(r.signals["meas.dq"], r.dq)  # no delay configured


def test_bias_shifts_the_signal_exactly(panda):
    b = np.linspace(-0.5, 0.5, 7)  # [N*m]
    r = _run(panda, True, fp.Sensors(bias={"tau_j": b, "q": 1e-3}))
    np.testing.assert_array_equal(r.signals["meas.tau_j"], r.tau_j + b)
    np.testing.assert_array_equal(r.signals["meas.q"], r.q + 1e-3)
    # with noise on top, the mean error is the bias (5-sigma bound of the sample mean)
    sd = 0.01
    noisy = _run(panda, True, fp.Sensors(bias={"tau_j": b}, noise={"tau_j": sd}, seed=2))
    err = noisy.signals["meas.tau_j"] - noisy.tau_j
    assert np.all(np.abs(err.mean(axis=0) - b) < 5 * sd / np.sqrt(err.shape[0]))


def test_noise_stream_is_one_upfront_draw(panda):
    """The noise of sample k is row k of one (N, n·signals) draw of the seed's generator."""
    sd = {"q": 1e-4, "tau_j": 0.02}
    r = _run(panda, True, fp.Sensors(noise=sd, seed=11), t_final=0.05)
    w = np.random.default_rng(11).standard_normal((r.t.size, 14))
    np.testing.assert_allclose(r.signals["meas.q"] - r.q, 1e-4 * w[:, :7], rtol=0, atol=1e-15)
    np.testing.assert_allclose(r.signals["meas.tau_j"] - r.tau_j, 0.02 * w[:, 7:], atol=1e-13)


def test_bad_delay_and_bias_are_refused():
    with pytest.raises(ParameterError, match="integer >= 0"):
        fp.Sensors(delay={"q": 1.5})
    with pytest.raises(ParameterError, match="unknown signal"):
        fp.Sensors(bias={"p": 1.0})
    with pytest.raises(ParameterError, match="finite"):
        fp.Sensors(bias={"q": np.nan})


# ---------------------------------------------------------------------- collision detector
def _detector_run(arm, compiled, with_mo=True, fault_ratio=None, sensors=None, link=True):
    mo = MomentumObserver(arm, 1e-3, 50.0)
    cd = CollisionDetector(
        mo, thresholds=0.8, release=0.5, fault_ratio=fault_ratio,
        contact_link="panda_link6" if link else None, contact_point=(0.0, 0.08, 0.05),
    )  # fmt: skip
    fo = FirstOrderFrictionObserver(1e-3, 200.0, 0.5)
    obs = [fo, mo, cd] if with_mo else [cd, fo]
    force = PointForce("panda_link6", (10.0, -15.0, 20.0), (0.0, 0.08, 0.05), t_start=0.1,
                       t_end=0.3, ramp=0.01)  # fmt: skip
    sensors = sensors or fp.Sensors(noise=NOISE, seed=5)
    r = _run(arm, compiled, sensors, t_final=0.35, observers=obs, loads=[force])
    return r, cd, mo


def _assert_same_events(a, b):
    assert len(a) == len(b) and len(a) >= 1
    for x, y in zip(a, b, strict=True):
        for field in ("t_detect", "t_release", "joints_at_detection", "joints",
                      "isolated_joint", "link", "cond", "fault_joints"):  # fmt: skip
            assert getattr(x, field) == getattr(y, field), field
        np.testing.assert_array_equal(x.peak_residual, y.peak_residual)
        np.testing.assert_array_equal(x.F_hat, y.F_hat)


@pytest.mark.parametrize("with_mo", [True, False])
def test_compiled_detector_matches_the_python_loop_bit_for_bit(panda, with_mo):
    fast, cd_f, mo_f = _detector_run(panda, True, with_mo, fault_ratio=0.5)
    slow, cd_s, mo_s = _detector_run(panda, False, with_mo, fault_ratio=0.5)
    assert fast.meta["compiled"] is True and slow.meta["compiled"] is False
    _assert_equal(fast, slow)
    assert fast["cd.collision"].ndim == 1 and fast["cd.F_hat"].shape == (fast.t.size, 3)
    _assert_same_events(cd_f.events, cd_s.events)
    # the observers hold the last sample's state, as after the Python loop
    for key in ("r", "p_hat"):
        np.testing.assert_array_equal(mo_f.last_output[key], mo_s.last_output[key])


def test_compiled_detector_finds_the_contact(panda):
    """Against the applied force: detection inside the window, isolation to the joint
    that moves panda_link6 (index 5), F̂ ≈ F once r has settled (5/K_O after the ramp)."""
    r, cd, _ = _detector_run(panda, True, sensors=fp.Sensors(), link=True)
    first = cd.events[0]
    assert 0.1 <= first.t_detect < 0.3 and first.isolated_joint == 5
    settled = (r.t >= 0.1 + 0.01 + 5 / 50.0) & (r.t < 0.3)
    F_hat = r["cd.F_hat"][settled].mean(axis=0)
    np.testing.assert_allclose(F_hat, [10.0, -15.0, 20.0], atol=0.1 * 27.0)
    assert np.all(r["cd.collision"][r.t < 0.1] == 0.0)


# ---------------------------------------------------------------------- fallback
class _UserPD:
    """A user's Python controller (no compiled_spec)."""

    def reset(self, step):
        pass

    def command(self, step):
        return -30.0 * step.meas.dtheta


def test_a_python_component_falls_back_with_one_warning_and_the_reason(panda):
    with pytest.warns(fp.CompiledFallbackWarning) as caught:
        r = fp.simulate(_plant(panda), _UserPD(), 0.01, q0=QC)
    assert len(caught) == 1
    msg = str(caught[0].message)
    assert "\n" not in msg and "_UserPD" in msg and "compiled_spec" in msg
    assert r.meta["compiled"] is False and "_UserPD" in r.meta["fallback_reason"]
    ok = _run(panda, "auto", fp.Sensors(noise=NOISE), t_final=0.01)
    assert ok.meta["compiled"] is True and ok.meta["fallback_reason"] is None


@pytest.mark.slow
def test_collision_scenario_runs_compiled_with_defaults(tmp_path):
    from fjr_pin.studies.scenarios import write_run
    from sims import collision

    out = collision.run(t_final=0.3, t_contact=0.1, duration=0.1)
    for res in out.results.values():
        assert res.meta["compiled"] is True, res.meta["fallback_reason"]
    summary = write_run(out, tmp_path, playback=False)
    assert summary["compiled"] == {"contact": True, "no_contact": True}
    assert "simulation loop: contact: compiled; no_contact: compiled" in summary["notes"]


# ---------------------------------------------------------------------- RIC
@pytest.mark.parametrize(
    "kw",
    [
        dict(compensator=50.0, nominal=0.5, side="motor", mode="compensate"),
        dict(compensator="pid", nominal=None, side="link", mode="estimate"),
    ],
    ids=["motor-compensate", "link-pid-estimate"],
)
def test_compiled_ric_matches_the_python_loop_bit_for_bit(panda, kw):
    from observers import Compensator, RobustInternalLoopCompensator

    kw = dict(kw)
    if kw["compensator"] == "pid":
        tau = 0.02  # binomial Q_32 of time constant tau [s]
        kw["compensator"] = Compensator.pid(kp=3 / tau**2, ki=1 / tau**3, kd=3 / tau)

    def run(compiled):
        ric = RobustInternalLoopCompensator(1e-3, **kw)
        return _run(panda, compiled, fp.Sensors(noise=NOISE, seed=3), t_final=0.1,
                    observers=[ric, MomentumObserver(panda, 1e-3, 50.0)])  # fmt: skip

    fast, slow = run(True), run(False)
    assert fast.meta["compiled"] is True
    _assert_equal(fast, slow)


@pytest.mark.parametrize("driver", ["compiled", "python"])
def test_an_exception_in_a_kernel_is_raised_as_in_the_python_loop(planar_2r, monkeypatch, driver):
    """A component kernel that raises (here at step 5) stops the run with its exception,
    whether the steps run in the compiled driver (which calls the step kernel through
    its C wrapper, where numba cannot propagate it) or in the Python one, and a run
    after it works."""
    from helpers import RaisingPD

    from fjr_pin.loop import fast

    monkeypatch.setattr(fast, "COMPILED_DRIVER", driver == "compiled")
    calls, real = [], fast.drive_steps
    monkeypatch.setattr(fast, "drive_steps", lambda *a: calls.append(a[4:6]) or real(*a))
    import sys

    plant, hook = fp.RigidPlant(planar_2r), sys.unraisablehook
    with pytest.raises(ValueError, match="raising_pd_kernel: step 5"):
        fp.simulate(plant, RaisingPD(10.0, 1.0, [0.1, 0.2]), 0.02, 1e-3, compiled=True)
    assert calls == ([(0, 21)] if driver == "compiled" else [])
    assert sys.unraisablehook is hook  # put back
    ctl = fp.JointPDGravity(10.0, 1.0, [0.1, 0.2])
    fast_r = fp.simulate(plant, ctl, 0.02, 1e-3, compiled=True)
    slow = fp.simulate(plant, ctl, 0.02, 1e-3, compiled=False)
    assert fast_r.meta["compiled"] and np.array_equal(fast_r.q, slow.q)


def test_kernel_exceptions_go_to_their_own_thread(planar_2r):
    """Two threads run the compiled driver at once: the one whose kernel raises gets
    its exception, the other finishes with the Python loop's result, and the process's
    unraisable hook is the one it had before."""
    import sys
    import threading

    from helpers import RaisingPD

    plant = fp.RigidPlant(planar_2r)
    ctl = fp.JointPDGravity(10.0, 1.0, [0.1, 0.2])
    want = fp.simulate(plant, ctl, 0.5, 1e-3, compiled=False)
    before = sys.unraisablehook
    got: dict = {}

    def raising():
        try:
            fp.simulate(fp.RigidPlant(planar_2r), RaisingPD(10.0, 1.0, [0.1, 0.2]), 0.5, 1e-3,
                        compiled=True)  # fmt: skip
        except ValueError as e:
            got["raised"] = str(e)

    def fine():
        got["result"] = fp.simulate(fp.RigidPlant(planar_2r), ctl, 0.5, 1e-3, compiled=True)

    threads = [threading.Thread(target=f) for f in (raising, fine, raising, fine)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert got["raised"] == "raising_pd_kernel: step 5"
    assert np.array_equal(got["result"].q, want.q)
    assert sys.unraisablehook is before


@pytest.mark.parametrize("integrator", ["implicit", "semi-implicit"])
@pytest.mark.parametrize("noisy", [False, True])
def test_a_transpose_component_gets_ct_dq_and_nan_and_c_dq_is_skipped(integrator, noisy):
    """coriolis="transpose": row 1 is Cᵀq̇ (the same bits in both loops) and row 0 is
    undefined (NaN in the Python loop, and in the compiled one where no reader needs C q̇);
    "vectors": both rows. The compiled step skips C q̇ at a state where no reader needs it
    (the implicit step uses the matrix; the semi-implicit step reads C q̇ at the true
    state), and Cᵀq̇ and C q̇ are RobotArm.terms' at the state the observers see."""
    _check_coriolis_forms(fp.RobotArm.from_name("panda"), integrator, noisy)


def _check_coriolis_forms(arm, integrator, noisy):
    """The assertions of the test above on one arm (a probe of each form, both loops)."""
    from helpers import CoriolisProbe

    from fjr_pin.loop import fast

    plant = fp.FlexibleJointPlant(arm, fp.FlexibleJoints(3e3, 0.3))
    sensors = fp.Sensors(noise={"q": 1e-4, "dq": 1e-3}, seed=2) if noisy else None
    seen = []
    real = fast.CompiledRun.__init__

    def spy(self, *args, **kwargs):
        real(self, *args, **kwargs)
        seen.append((self.cdq_true, self.cdq_meas))

    runs = {}
    for form in ("transpose", "vectors"):
        for compiled in (True, False):
            probe = CoriolisProbe(1e-3, form)
            ctl = fp.MotorPD(200.0, 20.0, fp.Sine(arm.home(), 0.3, 1.0))
            fast.CompiledRun.__init__ = spy
            try:
                runs[form, compiled] = r = fp.simulate(
                    plant, ctl, 0.05, 1e-3, q0=arm.home(), observers=[probe],
                    integrator=integrator, sensors=sensors, compiled=compiled,
                )  # fmt: skip
            finally:
                fast.CompiledRun.__init__ = real
            assert r.meta["compiled"] == compiled
    for form in ("transpose", "vectors"):
        a, b = runs[form, True], runs[form, False]
        assert np.array_equal(a["probe.ct"], b["probe.ct"])
    assert np.all(np.isnan(runs["transpose", False]["probe.c"]))
    r, v = runs["transpose", True], runs["vectors", True]
    assert np.all(np.isfinite(r["probe.ct"]))
    semi = integrator == "semi-implicit"
    if semi and not noisy:  # the plant step's C q̇ at the true state, which it sees
        assert np.array_equal(r["probe.c"], v["probe.c"])
    else:
        assert np.all(np.isnan(r["probe.c"]))
    assert np.array_equal(v["probe.c"], runs["vectors", False]["probe.c"])
    q, dq = (v["meas.q"], v["meas.dq"]) if noisy else (v.q, v.dq)
    for k in (0, 17, len(v.t) - 1):
        terms = arm.terms(q[k], dq[k])
        assert np.array_equal(v["probe.ct"][k], terms.CT_dq)
        assert np.array_equal(v["probe.c"][k], terms.C_dq)
    assert seen == [(semi, False), (True, False) if not noisy else (semi, True)]


def _form_arms():
    from test_kinetics import _mixed_urdf

    arms = [(name, lambda name=name: fp.RobotArm.from_name(name)) for name in fp.available_robots()]
    return arms + [("mixed joint types", lambda: fp.RobotArm.from_urdf(_mixed_urdf()))]


@pytest.mark.parametrize("label, build", _form_arms(), ids=[a[0] for a in _form_arms()])
def test_the_coriolis_forms_on_every_arm(label, build):
    """The same on every arm of available_robots() and a URDF with every joint type, in
    the collision setting's combination (implicit step, sensors: both kinetics passes
    without C q̇ for "transpose")."""
    _check_coriolis_forms(build(), "implicit", True)
