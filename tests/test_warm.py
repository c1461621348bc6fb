"""A cold first run compiles on two cores (fjr_pin.loop.warm, issue 24's cold start).

The child compiles the kinetics kernel while this process compiles the plant step; that
only pays if both compile exactly what the step kernel later asks numba for (else the
step compiles them again, correct but slow), and the child must never outlive its
parent. Both are checked here; that the results do not depend on it is
test_fast_path's cold/warm test and the compiled-vs-Python tests, which run with it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from helpers import process_gone

import fjr_pin as fp
from fjr_pin.loop import fast, simulation, warm
from fjr_pin.loop.simulation import run_spec
from fjr_pin.physics.friction import CoulombViscous, LuGre, Stribeck


def _plants():
    arm = fp.RobotArm.from_name("planar_2r")
    flex = fp.FlexibleJoints(2e3, 0.05)
    lugre = LuGre(fc=0.3, fs=0.4, vs=0.05, sigma0=1e3, sigma1=3.0, sigma2=0.1)
    return {
        "rigid": fp.RigidPlant(arm),
        "rigid-coulomb": fp.RigidPlant(arm, friction=CoulombViscous(np.array([0.5, 0.2]), 0.1)),
        "rigid-stribeck": fp.RigidPlant(arm, friction=Stribeck(0.3, 0.5, 0.1, 0.05)),
        "rigid-smooth": fp.RigidPlant(
            arm, friction=Stribeck(0.3, 0.5, 0.1, 0.05, smooth_velocity=0.01)
        ),
        "rigid-lugre": fp.RigidPlant(arm, friction=lugre),
        "flexible": fp.FlexibleJointPlant(arm, flex),
        "flexible-lugre": fp.FlexibleJointPlant(arm, fp.FlexibleJoints(2e3, 0.05, friction=lugre)),
    }


SENSORS = {"ideal": None, "noisy": fp.Sensors(noise={"q": 1e-5}, seed=1)}


@pytest.mark.parametrize("integrator", ["semi-implicit", "symplectic", "implicit"])
@pytest.mark.parametrize("sensors", list(SENSORS))
def test_the_variant_of_a_spec_is_the_variant_of_its_buffers(integrator, sensors, monkeypatch):
    """KernelVariant.of_spec (before any buffer exists) equals KernelVariant.of on the
    run's own int table and float buffer, for every plant kind, friction law,
    integrator and sensor setting."""
    seen = []
    monkeypatch.setattr(fast, "_step_kernel", lambda ctl, obs, variant, forms: seen.append(variant) or (None, "t"))  # fmt: skip
    for name, plant in _plants().items():
        ctl = fp.JointPDGravity(50.0, 5.0, [0.3, -0.2]) if not plant.flexible else fp.MotorPD(50.0, 5.0, [0.3, -0.2])  # fmt: skip
        spec = run_spec(plant, ctl, 0.01, 1e-3, integrator=integrator, sensors=SENSORS[sensors])
        sensing = (
            None if spec.sensors.ideal else spec.sensors.run(2, plant.flexible, spec.n_steps + 1)
        )
        simulation._bind_components(spec)
        x = plant.initial_state()
        step0, _, _ = simulation.measure_step(spec, x, 0, np.zeros(2), sensing)
        simulation._reset_components(spec, step0)
        run, why = fast.prepare(spec, sensing)
        assert why is None, (name, why)
        assert KernelVariant_of(run) == seen[-1] == fast.KernelVariant.of_spec(spec), name


def KernelVariant_of(run):
    return fast.KernelVariant.of(run.I, run.F)


PROBE = textwrap.dedent(
    """
    import json, numpy as np, fjr_pin as fp
    from fjr_pin.loop import fast, warm
    from fjr_pin.loop.simulation import run_spec
    from fjr_pin.model import kinetics
    from fjr_pin.physics.friction import CoulombViscous
    arm = fp.RobotArm.from_name("planar_2r")
    runs = [
        (fp.RigidPlant(arm, friction=CoulombViscous(np.array([0.5, 0.2]), 0.1)),
         fp.JointPDGravity(50.0, 5.0, [0.3, -0.2]), "semi-implicit", None),
        (fp.FlexibleJointPlant(arm, fp.FlexibleJoints(2e3, 0.05)),
         fp.MotorPD(50.0, 5.0, [0.3, -0.2]), "implicit", fp.Sensors(noise={"q": 1e-5}, seed=1)),
    ]
    expected, used = [], []
    for plant, ctl, integrator, sensors in runs:
        spec = run_spec(plant, ctl, 0.01, 1e-3, integrator=integrator, sensors=sensors)
        expected.append(str(warm.step_tail_signature(fast.KernelVariant.of_spec(spec))))
        res = fp.simulate(plant, ctl, 0.01, integrator=integrator, sensors=sensors)
        assert res.meta["compiled"]
    print(json.dumps({
        "tail": sorted(map(str, fast.step_tail.signatures)), "expected_tail": sorted(expected),
        "kinetics": list(map(str, kinetics.coriolis_gravity_into.signatures)),
        "expected_kinetics": [str(warm.kinetics_signature())],
        "matrix": list(map(str, kinetics.coriolis_matrix_after.signatures)),
        "expected_matrix": [str(warm.matrix_signature())],
        "mass": list(map(str, kinetics.mass_matrix_after.signatures)),
        "gravity": list(map(str, kinetics.gravity_rows_into.signatures)),
        "expected_gravity": [str(warm.gravity_signature())],
    }))
    """
)


@pytest.mark.slow
def test_the_signatures_warm_compiles_are_the_ones_the_step_kernel_asks_for(tmp_path):
    """With empty caches and the parallel compile off, the step kernels of a rigid
    Coulomb run and a flexible, implicit, sensed run ask numba for exactly the
    step_tail, kinetics and Coriolis-matrix signatures that fjr_pin.loop.warm compiles
    ahead (a mismatch would compile them twice)."""
    env = dict(
        os.environ, FJR_PIN_CACHE_DIR=str(tmp_path / "fjr"), NUMBA_CACHE_DIR=str(tmp_path / "nb"),
        FJR_PIN_PARALLEL_COMPILE="0",
    )  # fmt: skip
    out = subprocess.run(
        [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True
    ).stdout
    import json

    got = json.loads(out.strip().splitlines()[-1])
    assert got["tail"] == got["expected_tail"]
    assert got["kinetics"] == got["expected_kinetics"]
    assert got["matrix"] == got["expected_matrix"]
    assert got["gravity"] == got["expected_gravity"]  # the motor PD's g(q_d)
    assert got["mass"] == got["expected_matrix"]  # M: the same argument types


def test_is_cold_sees_compiled_and_cached_kernels():
    from fjr_pin.model import kinetics

    arm = fp.RobotArm.from_name("planar_2r")
    arm.terms(np.zeros(2), np.zeros(2))  # compiles or loads the kinetics kernel
    assert not warm.is_cold(kinetics.coriolis_gravity_into, warm.kinetics_signature())
    assert warm.is_cold(kinetics.coriolis_gravity_into, warm.matrix_signature())  # never asked


def test_the_child_exits_when_its_parent_closes_the_pipe(tmp_path, monkeypatch):
    """The lifeline: the child's stdin is the parent's pipe; closed, it exits at once
    (before its compile, into an empty cache, can finish)."""
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "nb"))
    child = warm._spawn(["kinetics"])
    assert child is not None
    time.sleep(0.5)
    child.stdin.close()
    assert child.wait(timeout=30) == 3


ORPHAN = textwrap.dedent(
    """
    import os, sys
    from fjr_pin.loop import warm
    child = warm._spawn(["kinetics"])
    print(child.pid, flush=True)
    os._exit(0)  # dies without closing anything: the OS closes the pipe
    """
)


def test_the_child_dies_with_its_parent(tmp_path):
    """A parent that dies abruptly (os._exit) leaves no compiling child behind."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "nb"))
    out = subprocess.run(
        [sys.executable, "-c", ORPHAN], env=env, capture_output=True, text=True, check=True
    ).stdout
    pid = int(out.split()[0])
    if process_gone(pid, 30):
        return
    os.kill(pid, signal.SIGKILL)
    pytest.fail(f"the compile child {pid} outlived its parent by 30 s")


def test_off_switch_and_single_core(monkeypatch):
    monkeypatch.setenv("FJR_PIN_PARALLEL_COMPILE", "0")
    assert not warm.enabled()
    monkeypatch.setenv("FJR_PIN_PARALLEL_COMPILE", "1")
    monkeypatch.setattr(os, "cpu_count", lambda: 1)
    assert not warm.enabled()


def test_a_variant_is_looked_at_once_per_process(monkeypatch):
    """The checks (the on-disk cache index of step_tail among them) run on a variant's
    first run only: a second spec of the same variant returns at once, another variant
    is checked."""
    calls = []
    monkeypatch.setattr(warm, "_LOOKED_AT", set())
    monkeypatch.setattr(warm, "is_cold", lambda d, s: calls.append(d) or False)
    monkeypatch.setattr(warm, "enabled", lambda: True)
    plants = _plants()

    def spec(plant):
        ctl = fp.MotorPD(50.0, 5.0, [0.3, -0.2]) if plant.flexible else fp.JointPDGravity(50.0, 5.0, [0.3, -0.2])  # fmt: skip
        return run_spec(plant, ctl, 0.01, 1e-3, integrator="semi-implicit")

    assert not warm.compile_cold_kernels(spec(plants["rigid"]))
    first = len(calls)
    assert first > 0
    assert not warm.compile_cold_kernels(spec(plants["rigid"]))
    assert len(calls) == first  # the same variant: nothing checked again
    assert not warm.compile_cold_kernels(spec(plants["flexible"]))
    assert len(calls) > first  # another variant: checked


class _RecordingCompile:
    """A stand-in dispatcher that records numba's optimisation level at each compile."""

    def __init__(self, seen, name):
        self.overloads, self.seen, self.name = {}, seen, name

    def compile(self, sig):
        from numba.core import config as numba_config

        self.seen.append((self.name, int(numba_config.OPT)))


def test_the_coriolis_matrix_compiles_at_numbas_level_before_the_step(monkeypatch):
    """The step kernel compiles at STEP_OPT_LEVEL, but the Coriolis matrix it calls
    (0.91 µs at level 1, 0.62 at 3 on the panda) is compiled first at numba's own level,
    and only for a step that computes the matrix."""
    from numba.core import config as numba_config

    monkeypatch.delenv("NUMBA_OPT", raising=False)
    default = int(numba_config.OPT)
    assert default != fast.STEP_OPT_LEVEL  # else this test could not tell them apart
    seen = []
    monkeypatch.setattr(fast, "coriolis_matrix_after", _RecordingCompile(seen, "matrix"))
    variant = fast.KernelVariant._from(True, False, True, False, 2, np.zeros((6, 2)))
    fast._compile_step(_RecordingCompile(seen, "step"), "t1", variant, matrix=True)
    assert seen == [("matrix", default), ("step", fast.STEP_OPT_LEVEL)]
    assert int(numba_config.OPT) == default  # put back
    seen.clear()
    fast._compile_step(_RecordingCompile(seen, "step"), "t2", variant, matrix=False)
    assert seen == [("step", fast.STEP_OPT_LEVEL)]
