"""The compiled loop of ``simulate`` (fjr_pin.loop.fast) against the Python loop and Radau.

Both loops call the same compiled equations (plant step, control laws, observer
kernels), so on the same run they must agree to round-off — here bit for bit, the
test allows 1e-12. The compiled kernels must also agree with their uncompiled
Python source (``NUMBA_DISABLE_JIT=1``, run in a subprocess). A component without
``compiled_spec`` makes ``compiled="auto"`` fall back to the Python loop with the
same results. Accuracy against the independent solver is the fast scheme's own:
first order, 1e-3 rad over the 0.5 s panda tracking run of tests/test_simulation.py
(measured there 3.1e-4 rad at 1 ms). No timing assertions (speed lives in
benchmarks/step_cost.py).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin import (
    CoulombViscous,
    DivergenceError,
    FlexibleJointPlant,
    FlexibleJoints,
    JointPDGravity,
    JointTorque,
    LuGre,
    MotorPD,
    ParameterError,
    PointForce,
    RigidPlant,
    Stribeck,
)
from observers import FirstOrderFrictionObserver, MomentumObserver, SecondOrderFrictionObserver

K_PANDA = 1e4  # [N*m/rad]
B_PANDA = 0.5  # [kg*m^2]
SIGMA0 = 1e5  # [N*m/rad]
QC = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])  # [rad]
AMP = np.full(7, 0.2)  # [rad]
TRAJ = fp.Sine(center=QC, amplitude=AMP, frequency=1.0, phase=-np.pi / 2)
TOL = 1e-12


def _lugre_plant(arm):
    fr = LuGre(sigma0=SIGMA0, sigma1=2 * np.sqrt(SIGMA0 * B_PANDA), sigma2=0.4, fc=1.0, fs=1.5)
    return FlexibleJointPlant(arm, FlexibleJoints(K_PANDA, B_PANDA, friction=fr))


def _observers(arm, matched=False):
    return [
        FirstOrderFrictionObserver(1e-3, 100.0, B_PANDA),
        MomentumObserver(arm, 1e-3, 50.0, discretization="matched" if matched else "euler"),
    ]


def _run(arm, compiled, t_final=0.5, **kw):
    kw.setdefault("observers", _observers(arm))
    plant = kw.pop("plant", None) or _lugre_plant(arm)
    ctrl = kw.pop("controller", None) or MotorPD(1000.0, 50.0, TRAJ)
    kw.setdefault("q0", QC - AMP)
    return fp.simulate(plant, ctrl, t_final, compiled=compiled, **kw)


def _assert_same(a, b, tol=TOL):
    assert list(a.signals) == list(b.signals)
    np.testing.assert_array_equal(a.t, b.t)
    for key in a.signals:
        x, y = a.signals[key], b.signals[key]
        assert x.shape == y.shape, key
        scale = max(1.0, float(np.abs(y).max()))
        err = float(np.abs(x - y).max())
        assert err <= tol * scale, f"{key}: compiled and Python paths differ by {err:.3g}"


# ---------------------------------------------------------------------- the two loops
def test_compiled_matches_python_path_on_panda(panda):
    """MotorPD on a sine + LuGre σ0 = 1e5 + 1st-order friction observer (compensating)
    + momentum observer, 0.5 s: every signal and observer output agrees."""
    fast = _run(panda, "auto")
    slow = _run(panda, False)
    assert fast.meta["compiled"] is True and slow.meta["compiled"] is False
    # not vacuous: friction, its compensation and the residual are all active
    assert np.abs(fast.signals["fo1.tau_comp"]).max() > 0.1
    assert np.abs(fast.tau_f).max() > 1.0 and np.abs(fast.z).max() > 0.0
    assert np.abs(fast.signals["mo.r"]).max() > 0.0
    _assert_same(fast, slow)


@pytest.mark.parametrize(
    "case", ["second_order_matched", "joint_pd_stribeck_limit", "rigid_coulomb", "loads"]
)
def test_compiled_matches_python_path_variants(panda, planar_2r, case):
    """Other supported combinations: 2nd-order observer + matched momentum residual,
    JointPDGravity with Stribeck friction and a torque limit, a rigid plant with
    Coulomb friction and the motor-torque residual (the report's 2R arm and gains),
    external loads (PointForce with a
    ramp, JointTorque with a window)."""
    kw = {}
    if case == "second_order_matched":
        kw["observers"] = [
            SecondOrderFrictionObserver(1e-3, 400.0, 40.0, B_PANDA),
            MomentumObserver(panda, 1e-3, 50.0, discretization="matched"),
        ]
    elif case == "joint_pd_stribeck_limit":
        fr = Stribeck(fc=0.5, fs=0.8, vs=0.01, fv=0.1)
        kw["plant"] = FlexibleJointPlant(panda, FlexibleJoints(K_PANDA, B_PANDA, 0.5, fr))
        kw["controller"] = JointPDGravity(400.0, 40.0, TRAJ)
        kw["torque_limit"] = 30.0
    elif case == "rigid_coulomb":
        kw["plant"] = RigidPlant(planar_2r, CoulombViscous(fc=1.0, fv=0.4))
        kw["controller"] = JointPDGravity(50.0, 5.0, [0.2, 0.0])
        kw["observers"] = [MomentumObserver(planar_2r, 1e-3, 50.0, torque="motor")]
        kw["q0"] = [0.7854, -np.pi / 2]
    else:
        kw["loads"] = [
            PointForce("panda_link7", [0.0, 0.0, -20.0], t_start=0.1, t_end=0.3, ramp=0.02),
            JointTorque(np.linspace(-1.0, 1.0, 7), t_start=0.2, t_end=0.25),
        ]
    fast = _run(panda, "auto", 0.4, **kw)
    slow = _run(panda, False, 0.4, **{k: v for k, v in kw.items()})
    assert fast.meta["compiled"] is True
    _assert_same(fast, slow)
    if case == "loads":
        assert np.abs(fast.tau_ext).max() > 1.0
        assert np.abs(fast.signals["mo.r"]).max() > 1.0  # the residual sees the contact


def test_observer_state_is_handed_back(panda):
    """After a compiled run the observers hold their last sample, as after the Python loop."""
    obs = _observers(panda)
    r = _run(panda, True, 0.1, observers=obs)
    mo = obs[1]
    assert mo.last_step == len(r.t) - 1
    for key, value in mo.last_output.items():
        np.testing.assert_array_equal(value, r.signals[f"mo.{key}"][-1])


# ---------------------------------------------------------------------- fallback
class UserMotorPD:
    """A user-written controller (no compiled_spec) computing MotorPD's law."""

    def __init__(self, *args):
        self._inner = MotorPD(*args)

    def bind(self, plant):
        self._inner.bind(plant)

    def reset(self, step):
        self._inner.reset(step)

    def command(self, step):
        return np.array(self._inner.command(step))


def test_user_controller_falls_back_with_identical_results(panda):
    user = _run(panda, "auto", 0.3, controller=UserMotorPD(1000.0, 50.0, TRAJ))
    ref = _run(panda, "auto", 0.3)
    assert user.meta["compiled"] is False and ref.meta["compiled"] is True
    _assert_same(user, ref)
    with pytest.raises(ParameterError, match="has no compiled_spec"):
        _run(panda, True, 0.01, controller=UserMotorPD(1000.0, 50.0, TRAJ))


def test_declining_observer_falls_back(panda):
    """A momentum observer on another nominal arm computes its own terms: Python loop."""
    other = fp.RobotArm.from_name("panda")
    obs = [MomentumObserver(other, 1e-3, 50.0)]
    r = _run(panda, "auto", 0.05, observers=obs)
    assert r.meta["compiled"] is False
    _assert_same(r, _run(panda, "auto", 0.05, observers=[MomentumObserver(panda, 1e-3, 50.0)]))


def test_unsupported_settings_fall_back(panda):
    assert _run(panda, "auto", 0.02, substeps=2).meta["compiled"] is False
    with pytest.raises(ParameterError, match="compiled"):
        _run(panda, "yes", 0.02)


def test_divergence_is_reported_like_the_python_path(panda):
    """K = 1e7: ω_max·h ≈ 40, the semi-implicit step (explicit spring) blows up; both
    loops raise the same error."""
    plant = FlexibleJointPlant(panda, FlexibleJoints(1e7, B_PANDA))
    errors = []
    for compiled in ("auto", False):
        with pytest.raises(DivergenceError) as info:
            _run(panda, compiled, 0.5, plant=plant, observers=[], integrator="semi-implicit")
        errors.append((str(info.value), info.value.time, info.value.signal))
    assert errors[0] == errors[1]


# ---------------------------------------------------------------------- uncompiled source
@pytest.mark.parametrize("integrator", ["fast", "symplectic"])
def test_compiled_kernels_match_their_python_source(panda, tmp_path, integrator):
    """The same short run with NUMBA_DISABLE_JIT=1 (every kernel interpreted as plain
    Python on numpy floats) in a subprocess agrees to 1e-12."""
    out = tmp_path / "nojit.npz"
    script = textwrap.dedent(
        f"""
        import numpy as np, fjr_pin as fp, tests.test_fast_path as t
        arm = fp.RobotArm.from_name("panda")
        r = t._run(arm, True, 0.03, observers=t._observers(arm, matched=True),
                   integrator={integrator!r})
        np.savez({str(out)!r}, **r.signals)
        """
    )
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    subprocess.run([sys.executable, "-c", script], check=True, env=env, cwd=root, timeout=300)
    ref = np.load(out)
    r = _run(panda, True, 0.03, observers=_observers(panda, matched=True), integrator=integrator)
    for key in r.signals:
        np.testing.assert_allclose(r.signals[key], ref[key], rtol=TOL, atol=TOL, err_msg=key)


@pytest.mark.parametrize("case", ["panda_lugre", "rigid_2r_coulomb", "pendulum_rigid"])
def test_compiled_symplectic_matches_the_python_symplectic_step(case, panda, planar_2r, pendulum):
    """integrator="symplectic" in the compiled loop (kick in the kernel, the drift's
    fixed point on M(q⁺) driven from Python) equals the Python loop's symplectic_step:
    a flexible panda with LuGre and both observers, a rigid 2R arm with set-valued
    Coulomb friction, a rigid pendulum."""
    if case == "panda_lugre":
        kw = dict(plant=_lugre_plant(panda), t_final=0.3)
        arm = panda
    elif case == "rigid_2r_coulomb":
        arm = planar_2r
        kw = dict(
            plant=RigidPlant(arm, friction=CoulombViscous(1.0, 0.4)), observers=[],
            controller=JointPDGravity(50.0, 5.0, [0.2, 0.0]), q0=[0.7854, -np.pi / 2],
            t_final=0.5,
        )  # fmt: skip
    else:
        arm = pendulum
        kw = dict(
            plant=RigidPlant(arm), observers=[MomentumObserver(arm, 1e-3, 50.0, torque="motor")],
            controller=JointPDGravity(5.0, 0.5, [0.4]), q0=[0.0], t_final=0.5,
        )  # fmt: skip
    t_final = kw.pop("t_final")
    fast = _run(arm, True, t_final, integrator="symplectic", **dict(kw))
    slow = _run(arm, False, t_final, integrator="symplectic", **dict(kw))
    assert fast.meta["compiled"] and not slow.meta["compiled"]
    _assert_same(fast, slow)
    assert np.abs(fast.q - fast.q[0]).max() > 1e-2  # it moved


# ---------------------------------------------------------------------- accuracy
@pytest.mark.slow
def test_compiled_path_matches_radau_on_tracking(panda):
    """MotorPD on the 1 Hz, 0.2 rad sine, frictionless, 0.5 s: compiled fast scheme vs
    Radau (rtol 1e-9) within 1e-3 rad — the first-order scheme's tolerance at 1 ms
    stated by tests/test_simulation.py (measured 3.1e-4 rad)."""
    plant = FlexibleJointPlant(panda, FlexibleJoints(K_PANDA, B_PANDA))
    fast = _run(panda, True, 0.5, plant=plant, observers=[])
    ref = fp.simulate(
        plant, MotorPD(1000.0, 50.0, TRAJ), 0.5, q0=QC - AMP, integrator="radau", rtol=1e-9,
        atol=1e-11,
    )  # fmt: skip
    q_des = np.array([TRAJ(t)[0] for t in ref.t])
    assert np.abs(ref.q - q_des).max() > 1e-2  # a real tracking error to resolve
    assert np.abs(fast.q - ref.q).max() < 1e-3


def test_address_table_refuses_a_layout_the_kernel_would_misread():
    """The kernel reads M and C column-major from raw addresses: anything else is refused
    before the run with what came and what was expected."""
    from fjr_pin.loop.fast import _address

    m = np.zeros((3, 3))  # C order
    mf = np.asfortranarray(m)
    assert _address(mf, "M", np.float64, (3, 3), "F") == mf.ctypes.data
    with pytest.raises(RuntimeError, match=r"M is float64\(3, 3\) .*expected float64\(3, 3\), F"):
        _address(m + np.eye(3)[:, ::-1], "M", np.float64, (3, 3), "F")
    with pytest.raises(RuntimeError, match="expected float64"):
        _address(np.zeros(4, dtype=np.float32), "g", np.float64, (4,), "C")


def test_a_load_that_reallocates_the_model_buffers_is_stopped(panda):
    """The compiled step reads data.M/C/g by address: a load that replaces those arrays
    stops the run at once, naming the cause, instead of letting the kernel read freed
    memory (the Python path has no such constraint and runs it)."""

    class Reallocating(JointTorque):
        def joint_torque(self, arm, q, t):
            n = arm.nv  # resizing makes Eigen reallocate
            arm.data.M = np.zeros((n + 3, n + 3))
            arm.data.M = np.zeros((n, n))
            return super().joint_torque(arm, q, t)

    load = Reallocating(np.zeros(panda.nv), t_start=0.005)
    with pytest.raises(RuntimeError, match=r"reallocated during the run \(by a load.*t = 0.0050"):
        _run(panda, True, 0.02, loads=[load], observers=[])
    assert not fp.loop.fast._BUFFERS  # nothing left registered
    panda.data = panda.model.createData()
    slow = _run(panda, False, 0.02, loads=[Reallocating(np.zeros(panda.nv))], observers=[])
    assert np.isfinite(slow.q).all()
    panda.data = panda.model.createData()


@pytest.mark.slow
def test_kernels_stay_in_bounds_under_numba_boundscheck(tmp_path):
    """NUMBA_BOUNDSCHECK=1 (fresh cache): every index of the compiled loop and of the
    Python path's kernels is checked on rigid/flexible plants with and without a
    friction state; both paths still agree."""
    script = textwrap.dedent(
        """
        import numpy as np, fjr_pin as fp
        from fjr_pin import CoulombViscous, LuGre
        arm = fp.RobotArm.from_name("planar_2r")
        plants = [
            fp.FlexibleJointPlant(arm, fp.FlexibleJoints(2e3, 0.05)),
            fp.FlexibleJointPlant(arm, fp.FlexibleJoints(2e3, 0.05, friction=LuGre())),
            fp.RigidPlant(arm, friction=CoulombViscous(0.5, 0.1)),
        ]
        for plant in plants:
            ctl = fp.MotorPD(50.0, 5.0, [0.3, -0.2]) if plant.flexible else fp.JointPDGravity(
                50.0, 5.0, [0.3, -0.2])
            runs = [fp.simulate(plant, ctl, 0.05, compiled=c) for c in (True, False)]
            assert runs[0].meta["compiled"] and not runs[1].meta["compiled"]
            for key in runs[0].signals:
                np.testing.assert_allclose(runs[0][key], runs[1][key], atol=1e-12, err_msg=key)
        print("ok")
        """
    )
    env = dict(
        os.environ,
        NUMBA_BOUNDSCHECK="1",
        NUMBA_CACHE_DIR=str(tmp_path / "numba"),
        FJR_PIN_CACHE_DIR=str(tmp_path / "fjr"),
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run(
        [sys.executable, "-c", script], env=env, cwd=root, timeout=600, capture_output=True,
        text=True,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().endswith("ok")


# ---------------------------------------------------------------------- the compiled DOB
def _dob_case(case, planar_2r, panda):
    from observers import DisturbanceObserver, LowPassFilter, binomial_31

    lugre2 = LuGre(sigma0=100.0, sigma1=10.0, sigma2=0.4, fc=1.0, fs=1.5, vs=0.001)
    if case.startswith("2r"):
        arm = planar_2r
        plant = RigidPlant(arm, friction=lugre2)
        q_filter = {
            "2r_lpf_tustin": LowPassFilter(0.01, 1e-3, 1),
            "2r_q31_zoh": binomial_31(0.01, 1e-3, 1, method="zoh"),
            "2r_lpf_be_scaled": LowPassFilter(0.01, 1e-3, 1, method="backward_euler"),
        }[case]
        dob = DisturbanceObserver(1e-3, q_filter, mass_scale=0.9 if "scaled" in case else 1.0)
        ctl = JointPDGravity(50.0, 5.0, [0.2, 0.0])
        return arm, dict(plant=plant, controller=ctl, observers=[dob], q0=[0.7854, -np.pi / 2])
    arm = panda  # the friction DOB on the motors of a flexible arm (side="motor", B_n)
    dob = DisturbanceObserver(1e-3, LowPassFilter(0.005, 1e-3, 1), nominal=B_PANDA, side="motor")
    return arm, dict(
        plant=_lugre_plant(panda), observers=[dob, MomentumObserver(panda, 1e-3, 50.0)]
    )


@pytest.mark.parametrize("case", ["2r_lpf_tustin", "2r_q31_zoh", "2r_lpf_be_scaled", "panda_motor"])
def test_compiled_dob_matches_the_python_dob(case, planar_2r, panda):
    """The DOB runs in the compiled loop (one kernel, also what its update() calls):
    link side with the plant's terms (exact or mass-scaled), 1st/3rd-order Q with each
    discretisation, and the motor-side friction DOB; bit-identical to the Python loop,
    with a compensation that really acts (|tau_comp| > 0.1 N·m)."""
    arm, kw = _dob_case(case, planar_2r, panda)
    fast = _run(arm, True, 1.0, **dict(kw))
    slow = _run(arm, False, 1.0, **dict(kw))
    assert fast.meta["compiled"] and not slow.meta["compiled"]
    _assert_same(fast, slow)
    assert np.abs(fast.signals["dob.tau_comp"]).max() > 0.1


def test_dob_with_a_separate_nominal_arm_stays_on_the_python_loop(planar_2r):
    """A nominal RobotArm needs its own Pinocchio calls: compiled='auto' runs the Python
    loop, compiled=True says why."""
    from observers import DisturbanceObserver, LowPassFilter

    def run(compiled):
        dob = DisturbanceObserver(1e-3, LowPassFilter(0.01, 1e-3, 1), nominal=planar_2r)
        ctl = JointPDGravity(50.0, 5.0, [0.2, 0.0])
        return fp.simulate(RigidPlant(planar_2r), ctl, 0.05, observers=[dob], compiled=compiled)

    assert run("auto").meta["compiled"] is False
    with pytest.raises(ParameterError, match="declined"):
        run(True)


def test_observer_state_after_a_divergence_is_the_python_loops(planar_2r):
    """A run stopped by divergence leaves each observer where the Python loop leaves it
    (its state at the step that diverged), so inspecting it after the error agrees."""
    from observers import DisturbanceObserver, LowPassFilter

    q0 = np.array([0.3, -0.5])
    states = []
    for compiled in (True, False):
        dob = DisturbanceObserver(1e-3, LowPassFilter(0.01, 1e-3, 2))
        mo = MomentumObserver(planar_2r, 1e-3, 50.0, torque="motor")
        with pytest.raises(DivergenceError) as info:
            fp.simulate(RigidPlant(planar_2r), JointPDGravity(1e5, 5e2, q0 * 0.5), 0.3, q0=q0,
                        observers=[dob, mo], compiled=compiled)  # fmt: skip
        states.append((info.value.time, dob._st.copy(), mo._st.copy()))
    (t1, d1, m1), (t2, d2, m2) = states
    assert t1 == t2 and t1 < 0.3
    assert d1[0] == 0.0 and np.abs(d1).max() > 1.0  # the DOB had run, not its reset state
    np.testing.assert_array_equal(d1, d2)
    np.testing.assert_array_equal(m1, m2)


@pytest.mark.parametrize("compiled", [True, False])
def test_a_joint_held_by_coulomb_friction_stays_put_under_symplectic(planar_2r, compiled):
    """Exact-sign Coulomb friction far above every coupling torque holds joint 1 while
    joint 2 swings: the kick sticks it at q̇ = 0 exactly, and the implicit drift must
    keep it there (solving only the free joints' M_ff(q⁺) q̇_f = p_f), as the fast step
    does; before, M(q⁺) ≠ M(q) gave it mrad of creep."""
    q0 = np.array([0.3, -0.5])
    plant = RigidPlant(planar_2r, friction=CoulombViscous(np.array([1e3, 0.0]), 0.0))
    r = fp.simulate(plant, JointPDGravity(1e-12, 0.0, q0), 1.0, q0=q0, dq0=[0.0, 3.0],
                    integrator="symplectic", compiled=compiled)  # fmt: skip
    assert r.meta["compiled"] is compiled
    assert np.ptp(r.q[:, 1]) > 1.0  # joint 2 really swings, pulling on joint 1
    assert np.all(r.q[:, 0] == q0[0]) and np.all(r.dq[:, 0] == 0.0)
    # the friction that holds it is the one the fast step needs for the same job
    ref = fp.simulate(plant, JointPDGravity(1e-12, 0.0, q0), 1.0, q0=q0, dq0=[0.0, 3.0])
    assert np.abs(r.tau_f[:-1, 0]).max() > 1.0
    np.testing.assert_allclose(r.tau_f[:-1, 0], ref.tau_f[:-1, 0], atol=0.05)


@pytest.mark.parametrize("compiled", [True, False])
def test_symplectic_stick_slip_follows_the_fast_step(planar_2r, compiled):
    """F_s = 2 N·m on joint 1 cannot hold it against the swinging joint 2 all the time:
    it sticks and slips. The symplectic step releases a held joint when the friction it
    needs exceeds F_s, so its stick fraction and motion match the fast step's to O(h)."""
    q0 = np.array([0.3, -0.5])
    plant = RigidPlant(planar_2r, friction=CoulombViscous(np.array([2.0, 0.0]), 0.0))
    ctl = JointPDGravity(1e-12, 0.0, q0)
    kw = dict(q0=q0, dq0=[0.0, 3.0])
    sym = fp.simulate(plant, ctl, 1.0, integrator="symplectic", compiled=compiled, **kw)
    ref = fp.simulate(plant, ctl, 1.0, **kw)
    stuck, stuck_ref = np.mean(sym.dq[:, 0] == 0.0), np.mean(ref.dq[:, 0] == 0.0)
    assert 0.1 < stuck_ref < 0.9  # really stick-slip
    assert abs(stuck - stuck_ref) < 0.02
    np.testing.assert_allclose(sym.q[:, 0], ref.q[:, 0], atol=5e-3)
    assert np.abs(sym.tau_f[:-1, 0]).max() <= 2.0 + 1e-12  # never beyond F_s


WARM_COLD = """
import json, numpy as np, fjr_pin as fp
from fjr_pin.loop import fast
arm = fp.RobotArm.from_name("planar_2r")
plant = fp.FlexibleJointPlant(arm, fp.FlexibleJoints(2e3, 0.05))
res = fp.simulate(plant, fp.MotorPD(50.0, 5.0, [0.3, -0.2]), 0.02)
assert res.meta["compiled"]
def counts(d):
    return [sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())]
print(json.dumps({t: {"front": counts(k.front), "tail": counts(k.tail), "terms": counts(k.terms)}
                  for t, k in fast._KERNEL_CACHE.items()}))
"""


@pytest.mark.slow
def test_a_cold_run_compiles_once_and_a_warm_run_loads_the_cache(tmp_path):
    """The generated step kernel's cache key and numba's cache files hold across
    processes: a fresh cache compiles (misses), the next process loads it (hits only),
    under the same key, and writes no new kernel module."""
    env = dict(
        os.environ, FJR_PIN_CACHE_DIR=str(tmp_path / "fjr"), NUMBA_CACHE_DIR=str(tmp_path / "nb")
    )
    runs = []
    for _ in range(2):
        out = subprocess.run(
            [sys.executable, "-c", WARM_COLD], env=env, capture_output=True, text=True, check=True
        ).stdout
        runs.append(
            (json.loads(out.strip().splitlines()[-1]), sorted((tmp_path / "fjr").iterdir()))
        )
    (cold, cold_files), (warm, warm_files) = runs
    assert list(cold) == list(warm) and len(cold) == 1  # one step, the same key
    ((cold,), (warm,)) = cold.values(), warm.values()
    assert cold["front"][1] == 1 and cold["front"][0] == 0  # compiled here
    assert cold["terms"][1] == 1 and cold["terms"][0] == 0
    assert sum(cold["tail"]) == 1  # compiled here, or loaded from a child's compile
    for kernel in ("front", "tail", "terms"):
        assert warm[kernel] == [1, 0], kernel  # loaded, never compiled
    assert warm_files == cold_files
