"""Rough edges a new user hit (issue 21), each as a class.

* A reference trajectory given as an object costs what a lambda costs per step: the
  check of its output formats nothing unless it fails (its ``repr`` may print long
  arrays), counted through ``__repr__`` calls, not timed.
* ``RobotArm.from_name`` takes a URDF path, as its unknown-name error offers.
"""

from __future__ import annotations

import numpy as np
import pytest

import fjr_pin as fp
from fjr_pin.control.trajectories import reference
from fjr_pin.errors import DivergenceError, ParameterError


class CountingTrajectory:
    """A trajectory object whose repr is expensive in real life (an Excitation's
    42k x 7 tables); here it counts its calls."""

    def __init__(self, q_of_t, n):
        self.q_of_t, self.n, self.reprs = q_of_t, n, 0

    def __call__(self, t):
        return self.q_of_t(t)

    def __repr__(self):
        self.reprs += 1
        return f"CountingTrajectory(n={self.n})"


@pytest.mark.parametrize(
    "shape",
    ["q only", "q and dq", "scalar dq"],
)
def test_a_trajectory_object_is_not_formatted_per_step(shape):
    n = 3
    outs = {
        "q only": lambda t: np.full(n, np.sin(t)),
        "q and dq": lambda t: (np.full(n, np.sin(t)), np.full(n, np.cos(t))),
        "scalar dq": lambda t: (np.full(n, np.sin(t)), np.cos(t)),
    }
    traj = CountingTrajectory(outs[shape], n)
    for t in np.linspace(0.0, 1.0, 200):
        qd, dqd = reference(traj, float(t), n)
        assert qd.shape == (n,) and dqd.shape == (n,)
    assert traj.reprs == 0


@pytest.mark.parametrize(
    ("bad", "error"),
    [
        (lambda t: np.zeros(2), ParameterError),
        (lambda t: np.full(3, np.nan), DivergenceError),
        (lambda t: (np.zeros(3), np.full(3, np.inf)), DivergenceError),
    ],
    ids=["wrong length", "nan q", "inf dq"],
)
def test_a_failing_trajectory_object_is_still_named(bad, error):
    traj = CountingTrajectory(bad, 3)
    with pytest.raises(error, match=r"CountingTrajectory\(n=3\)"):
        reference(traj, 0.5, 3)
    assert traj.reprs == 1


def test_a_trajectory_object_in_a_run_is_formatted_once_not_per_step(panda):
    """The whole loop (the controller's reference each step) on the 7-DOF panda: the
    only repr is the controller's, once, in the result's meta, for 50 or 200 steps."""
    plant = fp.FlexibleJointPlant(panda, fp.FlexibleJoints(1e4, 0.5))
    q0 = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
    counts = []
    for t_final in (0.05, 0.2):
        traj = CountingTrajectory(lambda t: q0 + 0.05 * np.sin(t), 7)
        r = fp.simulate(plant, fp.MotorPD(1000.0, 50.0, traj), t_final, q0=q0)
        assert r.t.size == round(t_final / 1e-3) + 1
        assert "CountingTrajectory" in r.meta["controller"]
        counts.append(traj.reprs)
    assert counts == [1, 1]


# ---------------------------------------------------------------------- from_name(path)
def test_from_name_accepts_a_urdf_path_like_load(tmp_path):
    """Every spelling of a URDF file the error offers: str path, Path, a bare file name."""
    import os
    from pathlib import Path

    from fjr_pin.model import robots

    src = robots.robot_urdf_path("planar_2r")
    ref = fp.RobotArm.from_urdf(src)
    (tmp_path / "mine.urdf").write_text(src.read_text())
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path)
        for given in (str(src), Path(src), "mine.urdf", tmp_path / "mine.urdf"):
            arm = fp.RobotArm.from_name(given)
            assert arm.joint_names == ref.joint_names, given
            assert np.allclose(arm.mass_matrix(arm.neutral()), ref.mass_matrix(ref.neutral()))
    finally:
        os.chdir(cwd)


def test_from_name_still_refuses_an_unknown_name_with_the_offer():
    with pytest.raises(fp.UnknownRobotError, match="path to a URDF file"):
        fp.RobotArm.from_name("pandaa")


def test_from_name_of_a_missing_urdf_says_the_file(tmp_path):
    with pytest.raises(fp.FjrPinError, match="nope.urdf"):
        fp.RobotArm.from_name(str(tmp_path / "nope.urdf"))


# ---------------------------------------------------------------------- a result as a log
@pytest.fixture(scope="module")
def contact_result(tmp_path_factory):
    """A flexible-joint 2R run with a joint-torque contact from t = 0.1 s, saved."""
    arm = fp.RobotArm.from_name("planar_2r")
    plant = fp.FlexibleJointPlant(arm, fp.FlexibleJoints(1e3, 0.1))
    q0 = np.array([0.3, -0.5])
    push = fp.JointTorque(lambda t: np.array([0.0, 2.0 if t > 0.1 else 0.0]))
    r = fp.simulate(plant, fp.MotorPD(100.0, 10.0, q0), 0.3, q0=q0, loads=[push])
    return r, r.save(tmp_path_factory.mktemp("result") / "result.npz")


@pytest.mark.parametrize("suffix", [".csv", ".npz", ".parquet"])
def test_fjr_pin_log_writes_the_runs_log(contact_result, tmp_path, capsys, suffix):
    from fjr_pin.cli import main

    result, path = contact_result
    out = tmp_path / f"log{suffix}"
    assert main(["log", str(path), "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    log = fp.RobotLog.load(out)
    np.testing.assert_array_equal(log.t, result.t)
    np.testing.assert_array_equal(log.q, result["q"])  # ideal sensors: measured = true
    np.testing.assert_array_equal(log.tau_m, result["tau_m"])
    np.testing.assert_array_equal(log.tau_J, result["tau_j"])
    np.testing.assert_array_equal(log.tau_ext, result["tau_ext"])
    assert log.tau_ext[result.t > 0.1, 1].min() == 2.0  # the contact is in the log
    assert log.robot == "planar_2r"


def test_fjr_pin_log_refuses_an_unknown_format_with_a_valid_fix(contact_result, tmp_path, capsys):
    from fjr_pin.cli import main

    _, path = contact_result
    assert main(["log", str(path), "--out", str(tmp_path / "log.txt")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Fix: e.g. --out" in err
    fix = err.split("Fix: e.g. ")[1].rstrip(".\n").split()
    assert main(["log", str(path), *fix]) == 0


def test_robotlog_load_reads_a_result_file(contact_result):
    result, path = contact_result
    log = fp.RobotLog.load(path)
    np.testing.assert_array_equal(log.theta, result["theta"])
    np.testing.assert_array_equal(log.tau_ext, result["tau_ext"])
    assert any("result file" in n for n in log.notes)


@pytest.mark.slow
def test_observe_reads_a_result_file(contact_result, tmp_path, capsys):
    """``fjr-pin observe result.npz``: the residual of the run sees the 2 N*m contact."""
    import json

    from fjr_pin.cli import main

    _, path = contact_result
    out = tmp_path / "obs"
    args = ["observe", str(path), "--robot", "planar_2r", "--out", str(out), "--no-playback"]
    assert main([*args, "--upper", "1.0"]) == 0, capsys.readouterr().err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["metrics"]["events"] >= 1
    assert abs(summary["peak_residuals"][1] - 2.0) < 0.2


# ---------------------------------------------------------------------- Ctrl-C
def _square(x):
    return {"y": x * x}


@pytest.mark.parametrize("stored", [0, 2])
def test_ctrl_c_in_a_campaign_says_what_was_kept(tmp_path, monkeypatch, capsys, stored):
    """Nothing finished: it says so (no claim about a store that does not exist); N runs
    finished: it says N and where."""
    import sims
    from fjr_pin.cli import main

    out = tmp_path / "camp"
    if stored:
        fp.sweep(_square, fp.grid(x=list(range(stored))), workers=1, store=out / "store")

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sims, "campaign", interrupted)
    assert main(["campaign", "collision", "--out", str(out), "--resume"]) == 130
    err = capsys.readouterr().err.strip()
    if stored:
        assert f"{stored} finished runs are kept in {out / 'store'}" in err
    else:
        assert "before any run finished; nothing was kept" in err and "store" not in err


# ---------------------------------------------------------------------- notices
def test_a_python_component_falls_back_once_with_the_reason_without_loading_the_compiled_loop():
    """A user's own controller and observer: one CompiledFallbackWarning naming the
    controller and why, and the compiled loop's kernels are not even loaded."""
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent(
        """
        import sys, warnings
        import numpy as np
        import fjr_pin as fp

        class MyPD:
            def reset(self, step): pass
            def command(self, step): return 5.0 * (0.2 - step.meas.q) - 1.0 * step.meas.dq

        class MyObserver:
            name, dt = "mine", 1e-3
            def reset(self, step): pass
            def update(self, step): return {"e": step.meas.q.copy()}

        plant = fp.RigidPlant(fp.RobotArm.from_name("pendulum_1dof"))
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            r = fp.simulate(plant, MyPD(), 0.01, observers=[MyObserver()])
        fallbacks = [w for w in caught if w.category is fp.CompiledFallbackWarning]
        print(len(fallbacks), "MyPD has no compiled_spec" in str(fallbacks[0].message))
        print(r.meta["fallback_reason"] == str(fallbacks[0].message).split(": ", 2)[-1][:-1])
        print("fjr_pin.loop.fast" in sys.modules)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=True
    )
    assert out.stdout.split() == ["1", "True", "True", "False"], out.stdout + out.stderr


def test_slow_notice_prints_once_and_only_when_slow(capsys):
    import time

    from fjr_pin.loop import jit

    with jit.slow_notice("quick block", after=60.0):
        pass
    with jit.slow_notice("slow block", after=0.0):
        deadline = time.monotonic() + 60
        while "slow block" not in jit._NOTICED and time.monotonic() < deadline:
            time.sleep(0.01)
    with jit.slow_notice("slow block", after=0.0):  # said already: not again
        time.sleep(0.05)
    assert capsys.readouterr().err == "slow block\n"


def test_slow_notices_share_one_thread():
    """Every notice block of a process is watched by one daemon thread (a timer thread
    per block cost ~0.15 ms of every run); a block that ends in time prints nothing."""
    import threading

    from fjr_pin.loop import jit

    for i in range(50):
        with jit.slow_notice(f"never printed {i}", after=30.0):
            pass
    watchers = [t for t in threading.enumerate() if t.name == "fjr-pin notices"]
    assert len(watchers) == 1 and watchers[0].daemon
    assert not any(m.startswith("never printed") for m in jit._NOTICED)


def test_dob_frequency_runs_compiled_and_agrees_with_eq_6(recwarn):
    """Its default integrator is a compiled one (no fallback warning) and the measured
    |y/d| still matches the sampled eq. (6) within the scenario's MATCH_DB."""
    from sims import dob_frequency

    out = dob_frequency.run(taus=(0.01,), t_settle=0.5)
    assert all(r.meta["compiled"] for r in out.results.values())
    assert not [w for w in recwarn if w.category is fp.CompiledFallbackWarning]
    assert out.metrics["max_mismatch_db"] < dob_frequency.MATCH_DB
