"""A cold first run compiles on two cores (fjr_pin.loop.warm, issue 24's cold start).

A forked child compiles the run's tail kernel (the plant step) while this process
compiles the kinetics, the terms and the components; that only pays if the child
compiles exactly what the run later asks numba for (else it is compiled again, correct
but slow), and the child must never outlive its parent. Both are checked here; that
the results do not depend on it is test_fast_path's cold/warm test and the
compiled-vs-Python tests, which run with it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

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
    same, tails = [], []
    for plant, ctl, integrator, sensors in runs:
        spec = run_spec(plant, ctl, 0.01, 1e-3, integrator=integrator, sensors=sensors)
        tail = fast._tail_kernel(fast.KernelVariant.of_spec(spec))
        res = fp.simulate(plant, ctl, 0.01, integrator=integrator, sensors=sensors)
        assert res.meta["compiled"]
        (kernels,) = [k for k in fast._KERNEL_CACHE.values() if k.tail is tail]
        tails.append(list(map(str, tail.signatures)))
    print(json.dumps({
        "tails": tails, "expected_tail": str(warm.step_signature()),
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
    """With empty caches and the parallel compile off, a rigid Coulomb run and a
    flexible, implicit, sensed run use the tail kernel that fjr_pin.loop.warm hands its
    child (of the spec's KernelVariant, before any buffer exists), for the one
    signature the child compiles, and ask numba for exactly the kinetics, mass-matrix
    and Coriolis-matrix signatures that warm checks and compiles ahead (a mismatch would
    compile them twice)."""
    out = _fresh_process(PROBE, tmp_path, parallel="0")
    import json

    got = json.loads(out.strip().splitlines()[-1])
    assert got["tails"] == [[got["expected_tail"]]] * 2
    assert got["kinetics"] == got["expected_kinetics"]
    assert got["matrix"] == got["expected_matrix"]
    assert got["gravity"] == got["expected_gravity"]  # the motor PD's g(q_d)
    assert got["mass"] == got["expected_matrix"]  # M: the same argument types


CHILD_COMPILES = textwrap.dedent(
    """
    import json, fjr_pin as fp
    from fjr_pin.loop import fast, warm
    arm = fp.RobotArm.from_name("planar_2r")
    res = fp.simulate(fp.RigidPlant(arm), fp.JointPDGravity(50.0, 5.0, [0.3, -0.2]), 0.01)
    assert res.meta["compiled"]
    (kernels,) = fast._KERNEL_CACHE.values()
    def counts(d):
        return [sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())]
    print(json.dumps({"tail": counts(kernels.tail), "front": counts(kernels.front),
                      "pending": len(warm._PENDING)}))
    """
)


@pytest.mark.slow
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="the parallel compile needs two cores")
def test_a_cold_run_loads_the_tail_its_child_compiled(tmp_path):
    """With empty caches and two cores, the run's tail kernel is compiled by the child
    and only loaded here (a cache hit, no compile), the front is compiled here, and no
    child is left pending after the run."""
    out = _fresh_process(CHILD_COMPILES, tmp_path, parallel="1")
    import json

    got = json.loads(out.strip().splitlines()[-1])
    assert got == {"tail": [1, 0], "front": [0, 1], "pending": 0}


def test_is_cold_sees_compiled_and_cached_kernels():
    from fjr_pin.model import kinetics

    arm = fp.RobotArm.from_name("planar_2r")
    arm.terms(np.zeros(2), np.zeros(2))  # compiles or loads the kinetics kernel
    assert not warm.is_cold(kinetics.coriolis_gravity_into, warm.kinetics_signature())
    assert warm.is_cold(kinetics.coriolis_gravity_into, warm.matrix_signature())  # never asked


def _fresh_process(script: str, tmp_path, *args: str, parallel: str | None = None) -> str:
    """stdout of ``script`` run in a fresh interpreter (numba reads NUMBA_CACHE_DIR when
    it is imported) with empty caches under ``tmp_path`` and this folder importable."""
    env = dict(
        os.environ, FJR_PIN_CACHE_DIR=str(tmp_path / "fjr"), NUMBA_CACHE_DIR=str(tmp_path / "nb")
    )
    if parallel is not None:
        env["FJR_PIN_PARALLEL_COMPILE"] = parallel
    here = os.path.dirname(os.path.abspath(__file__))
    return subprocess.run(
        [sys.executable, "-c", script, *args, here], env=env, capture_output=True, text=True,
        check=True,
    ).stdout  # fmt: skip


def _tail_job() -> str:
    """The child's job of compiling a (fresh) tail kernel: ~5 s into an empty cache."""
    arm = fp.RobotArm.from_name("planar_2r")
    spec = run_spec(fp.RigidPlant(arm), fp.JointPDGravity(50.0, 5.0, [0.3, -0.2]), 0.01, 1e-3)
    tail = fast._tail_kernel(fast.KernelVariant.of_spec(spec))
    return f"tail={tail.py_func.__module__}={tail.py_func.__code__.co_filename}"


LIFELINE = textwrap.dedent(
    """
    import sys, time
    from fjr_pin.loop import warm
    sys.path.insert(0, sys.argv[-1])
    from test_warm import _tail_job
    child = warm._spawn([_tail_job()], fork=sys.argv[1] == "fork")
    time.sleep(0.5)
    running = child.poll() is None
    child.stdin.close()
    print(running, child.wait(timeout=30), flush=True)
    """
)


@pytest.mark.parametrize("fork", [True, False], ids=["forked", "spawned"])
def test_the_child_exits_when_its_parent_closes_the_pipe(tmp_path, fork):
    """The lifeline: the child's pipe from the parent (stdin of a spawned child);
    closed, it exits at once (before its compile, into an empty cache, can finish).
    In a fresh process: numba reads NUMBA_CACHE_DIR when it is imported."""
    if fork and not hasattr(os, "fork"):
        pytest.skip("no fork on this platform")
    out = _fresh_process(LIFELINE, tmp_path, "fork" if fork else "spawn")
    assert out.split() == ["True", "3"]  # compiling when the pipe closed; then gone


def test_only_a_script_or_the_cli_forks(monkeypatch):
    """A fork copies only the calling thread: from a thread that is not the main one, or
    beside a thread that is not fjr-pin's own (a Jupyter kernel's, a Dask worker's), the
    child is a fresh interpreter."""
    import threading

    if not (sys.platform.startswith("linux") and hasattr(os, "fork")):
        assert not warm.can_fork()
        return
    monkeypatch.setattr(threading, "enumerate", lambda: [threading.main_thread()])
    assert warm.can_fork()
    seen = []
    worker = threading.Thread(target=lambda: seen.append(warm.can_fork()))
    worker.start(), worker.join()
    assert seen == [False]
    stranger = threading.Thread(name="some kernel's heartbeat")
    monkeypatch.setattr(threading, "enumerate", lambda: [threading.main_thread(), stranger])
    assert not warm.can_fork()
    own = threading.Thread(name="fjr-pin notices")
    monkeypatch.setattr(threading, "enumerate", lambda: [threading.main_thread(), own])
    assert warm.can_fork()


def test_a_bad_job_fails_the_child():
    child = warm._spawn(["no-such-job"], fork=hasattr(os, "fork"))
    assert child.wait(timeout=60) == 2


ORPHAN = textwrap.dedent(
    """
    import os, sys
    from fjr_pin.loop import warm
    sys.path.insert(0, sys.argv[-1])
    from test_warm import _tail_job
    child = warm._spawn([_tail_job()], fork=sys.argv[1] == "fork")
    print(child.pid, flush=True)
    os._exit(0)  # dies without closing anything: the OS closes the pipe
    """
)


@pytest.mark.parametrize("fork", [True, False], ids=["forked", "spawned"])
def test_the_child_dies_with_its_parent(tmp_path, fork):
    """A parent that dies abruptly (os._exit) leaves no compiling child behind: it goes
    at once, long before its compile could end."""
    if fork and not hasattr(os, "fork"):
        pytest.skip("no fork on this platform")
    pid = int(_fresh_process(ORPHAN, tmp_path, "fork" if fork else "spawn").split()[0])
    # its compile (into an empty cache) takes >= 5 s: gone within 3 s is the lifeline
    if process_gone(pid, 3):
        return
    os.kill(pid, signal.SIGKILL)
    pytest.fail(f"the compile child {pid} outlived its parent by 3 s")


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
    """The step's kernels compile at STEP_OPT_LEVEL, but the Coriolis matrix the terms
    kernel calls (0.91 µs at level 1, 0.62 at 3 on the panda) is compiled first at
    numba's own level, and only for a step whose terms kernel computes the matrix."""
    from numba.core import config as numba_config

    monkeypatch.delenv("NUMBA_OPT", raising=False)
    default = int(numba_config.OPT)
    assert default != fast.STEP_OPT_LEVEL  # else this test could not tell them apart
    seen = []
    monkeypatch.setattr(fast, "coriolis_matrix_after", _RecordingCompile(seen, "matrix"))
    monkeypatch.setattr(fast, "terms_matrix_kernel", _RecordingCompile(seen, "terms"))
    variant = fast.KernelVariant._from(True, False, True, False, 2, np.zeros((6, 2)))
    front, tail = _RecordingCompile(seen, "front"), _RecordingCompile(seen, "tail")
    fast._compile_step(fast.StepKernels(fast.terms_matrix_kernel, front, tail), "t1", variant)
    level = fast.STEP_OPT_LEVEL
    assert seen == [("matrix", default), ("terms", level), ("front", level), ("tail", level)]
    assert int(numba_config.OPT) == default  # put back
    seen.clear()
    lean = _RecordingCompile(seen, "lean")
    fast._compile_step(fast.StepKernels(lean, front, tail), "t2", variant)
    assert seen == [("lean", level), ("front", level), ("tail", level)]
