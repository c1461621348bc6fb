"""Cost of one 1 ms control step: fjr-pin's simulate() against the Pinocchio floor and MuJoCo.

Run:  python benchmarks/step_cost.py [--json] [--rounds N] [--quick]

All timings in one process, in interleaved rounds (floor, fjr-pin, MuJoCo, floor, ...),
reported as medians; the ratios are taken from the same run (the machine is shared
and noisy). Measured:

(a) floor: ``crba`` + ``computeCoriolisMatrix`` + ``computeGeneralizedGravity`` at one
    state, from Python — the Pinocchio work a step cannot avoid;
(b) step: the public ``fjr_pin.simulate`` (compiled loop) on the panda 7-DOF
    flexible-joint robot, K = 1e4 N·m/rad, B = 0.5 kg·m², LuGre σ0 = 1e5 N·m/rad on
    the motors, MotorPD tracking a sine, 1st-order friction observer (compensating)
    and momentum observer on; wall time of the whole call / number of steps;
(c) MuJoCo: the same arm built as MJCF from the Pinocchio model's inertias plus one
    rotor hinge per joint (armature B, on the parent body, same axis) coupled to the
    link joint by a fixed tendon θ_i − q_i with stiffness K (the series spring);
    LuGre from Python with the same implicit scheme (−F0 as a generalised force, F1
    as the rotor's implicit joint damping of MuJoCo's Euler integrator, z advanced
    after mj_step); the same MotorPD in a Python loop calling ``mj_step``, no
    observers (they would only add cost on the MuJoCo side).

(d) MuJoCo's native loop: ``mujoco.rollout`` (the whole horizon in C, no Python per
    step) on the same MJCF with MuJoCo's own ``position`` actuators (kp, kv) on the
    rotors as the motor PD, ``motor`` actuators carrying the g(q_d) feed-forward, and
    ``frictionloss`` = fc on the rotors as their Coulomb friction (MuJoCo has no LuGre);
    the control table (θ_d, g(q_d)) is built before the timed call.
(e) the collision setting: ``sims.collision.run()`` with its defaults (panda, sensor
    noise, LuGre, friction observer, momentum observer + CollisionDetector, MotorPD,
    a contact force): the wall time of its contact run's ``simulate()`` / steps, on
    whichever loop the scenario runs today (``meta["compiled"]`` is reported).

Also: the same step with ``integrator="symplectic"`` (momentum-form symplectic Euler,
compiled too: ~4-5 extra CRBA calls per step for its implicit drift) and with
``integrator="implicit"`` (CNAB2: spring, damper and bristle trapezoidal, one LU
solve, no extra Pinocchio call); ``cold_start_s``, the wall time of ``fjr-pin demo``
in a fresh process with empty numba and fjr-pin caches; cost per step
against the number of joints (planar 2R, UR5, panda, a generated
20-joint chain) and against the horizon; a batch of 64 runs with different gains through
``fjr_pin.studies.sweep`` (2 Dask worker processes, started and warmed up outside the timing), as
throughput per core; the first call's compile time in a fresh process with empty caches,
and with the caches warm. ``--quick`` skips MuJoCo (and runs without it installed), the
batch, the compile and cold-start timings.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import pinocchio as pin

import fjr_pin as fp
from fjr_pin import FlexibleJointPlant, FlexibleJoints, LuGre, MotorPD, RobotArm
from fjr_pin.physics.friction import lugre_advance, lugre_linearize
from observers import FirstOrderFrictionObserver, MomentumObserver

K, B, SIGMA0, DT = 1e4, 0.5, 1e5, 1e-3
LUGRE = dict(sigma0=SIGMA0, sigma1=2 * np.sqrt(SIGMA0 * B), sigma2=0.4, fc=1.0, fs=1.5, vs=0.001)
KP, KD = 1000.0, 50.0


# --------------------------------------------------------------------------- set-up
def chain_urdf(n: int = 20) -> str:
    """A serial chain of n revolute joints (axes alternating z, y), 0.1 m, 1 kg links (link inertia 0.02 kg·m², so ω_max·h < 2 with K = 1e4)."""
    links = ['<link name="base"/>']
    joints = []
    for i in range(n):
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="0 0 0.05"/><mass value="1.0"/>'
            '<inertia ixx="0.02" iyy="0.02" izz="0.02" ixy="0" ixz="0" iyz="0"/>'
            "</inertial></link>"
        )
        parent = "base" if i == 0 else f"l{i - 1}"
        axis = "0 0 1" if i % 2 == 0 else "0 1 0"
        z = 0.0 if i == 0 else 0.1
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/><child link="l{i}"/>'
            f'<origin xyz="0 0 {z}"/><axis xyz="{axis}"/>'
            '<limit lower="-3" upper="3" effort="100" velocity="10"/></joint>'
        )
    return f'<robot name="chain{n}">' + "".join(links + joints) + "</robot>"


def load_arm(name: str) -> RobotArm:
    if name == "chain20":
        return RobotArm.from_urdf(chain_urdf(20), name="chain20")
    return RobotArm.from_name(name)


def scenario(arm: RobotArm):
    """(plant, controller factory, observers factory, q0, reference) of benchmark (b)."""
    n = arm.nv
    plant = FlexibleJointPlant(arm, FlexibleJoints(K, B, friction=LuGre(**LUGRE)))
    lo, hi = arm.lower_limits, arm.upper_limits
    q_mid = np.where(np.isfinite(lo) & np.isfinite(hi) & (hi - lo < 20), 0.5 * (lo + hi), 0.0)
    traj = fp.Sine(center=q_mid, amplitude=np.full(n, 0.2), frequency=0.5, phase=-np.pi / 2)
    q0 = q_mid - 0.2

    def controller(kp=KP, kd=KD):
        return MotorPD(kp, kd, traj)

    def observers():
        return [FirstOrderFrictionObserver(DT, 100.0, B), MomentumObserver(arm, DT, 50.0)]

    return plant, controller, observers, q0, traj


def run_fjr(arm, t_final, kp=KP, kd=KD, compiled="auto", integrator="fast"):
    plant, ctl, obs, q0, _ = scenario(arm)
    return fp.simulate(plant, ctl(kp, kd), t_final, DT, q0=q0, observers=obs(), compiled=compiled,
                       integrator=integrator)  # fmt: skip


def time_fjr(arm, t_final, integrator="fast") -> float:
    """µs per step of one simulate() call (wall time of the whole call)."""
    plant, ctl, obs, q0, _ = scenario(arm)
    c, o = ctl(), obs()
    t0 = time.perf_counter()
    r = fp.simulate(plant, c, t_final, DT, q0=q0, observers=o, integrator=integrator)
    el = time.perf_counter() - t0
    assert r.meta["compiled"], "the benchmark scenario must run the compiled loop"
    return el / (len(r.t) - 1) * 1e6


def time_collision() -> tuple[float, bool, int]:
    """(µs per step, compiled?, substeps) of the contact run of ``sims.collision.run()``
    with its defaults: ``fjr_pin.simulate`` is wrapped to time each of its calls."""
    from sims import collision

    calls = []
    real = fp.simulate

    def timed(*args, **kwargs):
        t0 = time.perf_counter()
        r = real(*args, **kwargs)
        calls.append((time.perf_counter() - t0, r))
        return r

    fp.simulate = timed
    try:
        collision.run()
    finally:
        fp.simulate = real
    el, r = calls[-1]  # the contact run (the first is the threshold calibration)
    return el / (len(r.t) - 1) * 1e6, bool(r.meta["compiled"]), int(r.meta["substeps"])


def time_floor(arm, n_iter) -> float:
    """µs for crba + computeCoriolisMatrix + computeGeneralizedGravity at one state."""
    m, d = arm.model, arm.data
    _, _, _, q0, _ = scenario(arm)
    q = np.array(q0, dtype=float)
    v = np.full(arm.nv, 0.3)
    crba, cor, grav = pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity
    t0 = time.perf_counter()
    for _ in range(n_iter):
        crba(m, d, q)
        cor(m, d, q, v)
        grav(m, d, q)
    return (time.perf_counter() - t0) / n_iter * 1e6


def time_calls(arm, n_iter) -> dict:
    """µs per call from Python at one state: the floor's three Pinocchio calls, ``rnea``
    (C q̇ + g), ``computeCentroidalMomentum`` (the subtree momenta h_i of Cᵀq̇'s O(n)
    formula) and the O(n) recursion of :mod:`fjr_pin.model.kinetics` that the step now
    runs instead of the Coriolis matrix and the gravity pass (from Python, and inside
    compiled code, as the step kernel calls it: ``kinetics_in_kernel``)."""

    from fjr_pin.model.kinetics import coriolis_gravity_into

    m, d = arm.model, arm.data
    _, _, _, q0, _ = scenario(arm)
    q = np.array(q0, dtype=float)
    v = np.full(arm.nv, 0.3)
    z = np.zeros(arm.nv)
    kin = arm.kinetics
    out = np.empty((3, arm.nv))
    c, ct, g = out
    T, g0, W = kin.table, kin.gravity, kin.work
    calls = {
        "crba": lambda: pin.crba(m, d, q),
        "computeCoriolisMatrix": lambda: pin.computeCoriolisMatrix(m, d, q, v),
        "computeGeneralizedGravity": lambda: pin.computeGeneralizedGravity(m, d, q),
        "rnea": lambda: pin.rnea(m, d, q, v, z),
        "computeCentroidalMomentum": lambda: pin.computeCentroidalMomentum(m, d, q, v),
        "kinetics": lambda: coriolis_gravity_into(T, g0, q, v, W, c, ct, g, True),
    }
    res = {}
    for name, f in calls.items():
        f()
        t0 = time.perf_counter()
        for _ in range(n_iter):
            f()
        res[name] = (time.perf_counter() - t0) / n_iter * 1e6
    loop = _kinetics_loop()
    M = np.empty((arm.nv, arm.nv), order="F")
    for key, mass in (("kinetics_in_kernel", False), ("kinetics_and_mass_in_kernel", True)):
        loop(T, g0, q, v, W, c, ct, g, kin.matrix_work, M, mass, 1)
        t0 = time.perf_counter()
        loop(T, g0, q, v, W, c, ct, g, kin.matrix_work, M, mass, n_iter)
        res[key] = (time.perf_counter() - t0) / n_iter * 1e6
    res["crba_plus_kinetics"] = res["crba"] + res["kinetics_in_kernel"]
    # M as well, inside the kernel (mass_matrix_after): what a step computes since the
    # seventh session instead of calling crba from Python
    res["mass_in_kernel"] = res["kinetics_and_mass_in_kernel"] - res["kinetics_in_kernel"]
    return res


_LOOP = []


def _kinetics_loop():
    """A compiled loop over the kinetics kernel, with the mass matrix after it or not
    (their cost without the Python call)."""
    if not _LOOP:
        from numba import njit

        from fjr_pin.model.kinetics import coriolis_gravity_into, mass_matrix_after

        @njit(cache=False)
        def loop(T, g0, q, v, W, c, ct, g, WI, M, mass, n):
            for _ in range(n):
                coriolis_gravity_into(T, g0, q, v, W, c, ct, g, True)
                if mass:
                    mass_matrix_after(T, W, WI, M)

        _LOOP.append(loop)
    return _LOOP[0]


# --------------------------------------------------------------------------- MuJoCo
def mjcf_from_pinocchio(arm: RobotArm, actuators: bool = False) -> str:
    """MJCF of the arm's link tree (Pinocchio inertias) + a rotor hinge per joint with
    armature B, coupled to its link joint by a fixed tendon θ − q of stiffness K.

    ``actuators``: MuJoCo's own motor PD and friction for ``mujoco.rollout`` — per
    rotor a ``position`` actuator (kp = KP, kv = KD; ctrl = θ_d), then a ``motor``
    actuator (ctrl = the g(q_d) feed-forward [N·m]), and ``frictionloss`` = fc."""
    model = arm.model
    axes = {"JointModelRX": "1 0 0", "JointModelRY": "0 1 0", "JointModelRZ": "0 0 1"}
    children = {i: [] for i in range(model.njoints)}
    for i in range(1, model.njoints):
        children[model.parents[i]].append(i)

    def axis_of(i):
        jm = model.joints[i]
        short = jm.shortname()
        if short in axes:
            return axes[short]
        return " ".join(f"{a:.17g}" for a in np.asarray(jm.extract().axis).ravel())

    def body(i, indent):
        pl = model.jointPlacements[i]
        quat = pin.Quaternion(pl.rotation)
        I = model.inertias[i]
        Ic = I.inertia
        pos = " ".join(f"{x:.17g}" for x in pl.translation)
        qs = f"{quat.w:.17g} {quat.x:.17g} {quat.y:.17g} {quat.z:.17g}"
        com = " ".join(f"{x:.17g}" for x in I.lever)
        full = (
            f"{Ic[0, 0]:.17g} {Ic[1, 1]:.17g} {Ic[2, 2]:.17g} {Ic[0, 1]:.17g} "
            f"{Ic[0, 2]:.17g} {Ic[1, 2]:.17g}"
        )
        mass = max(I.mass, 1e-6)
        pad = " " * indent
        floss = f' frictionloss="{LUGRE["fc"]}"' if actuators else ""
        rotor = (
            f'{pad}<body name="rotor{i}" pos="{pos}" quat="{qs}">\n'
            f'{pad}  <inertial pos="0 0 0" mass="1e-6" diaginertia="1e-9 1e-9 1e-9"/>\n'
            f'{pad}  <joint name="m{i}" type="hinge" axis="{axis_of(i)}" armature="{B}"{floss}/>\n'
            f"{pad}</body>\n"
        )
        inner = "".join(body(c, indent + 2) for c in children[i])
        return (
            rotor
            + f'{pad}<body name="link{i}" pos="{pos}" quat="{qs}">\n'
            + f'{pad}  <inertial pos="{com}" mass="{mass:.17g}" fullinertia="{full}"/>\n'
            + f'{pad}  <joint name="q{i}" type="hinge" axis="{axis_of(i)}"/>\n'
            + inner
            + f"{pad}</body>\n"
        )

    g = " ".join(f"{x:.17g}" for x in model.gravity.linear)
    tendons = "".join(
        f'    <fixed name="spring{i}" stiffness="{K}" springlength="0">'
        f'<joint joint="m{i}" coef="1"/><joint joint="q{i}" coef="-1"/></fixed>\n'
        for i in range(1, model.njoints)
    )
    bodies = "".join(body(c, 4) for c in children[0])
    acts = ""
    if actuators:
        js = range(1, model.njoints)
        acts = "  <actuator>\n"
        acts += "".join(f'    <position joint="m{i}" kp="{KP}" kv="{KD}"/>\n' for i in js)
        acts += "".join(f'    <motor joint="m{i}"/>\n' for i in js)
        acts += "  </actuator>\n"
    return (
        f'<mujoco model="{arm.name}_fjr">\n'
        f'  <compiler angle="radian" balanceinertia="true" boundmass="1e-6" boundinertia="1e-9"/>\n'
        f'  <option timestep="{DT}" gravity="{g}" integrator="Euler">\n'
        '    <flag contact="disable"/>\n  </option>\n'
        f"  <worldbody>\n{bodies}  </worldbody>\n"
        f"  <tendon>\n{tendons}  </tendon>\n{acts}</mujoco>\n"
    )


def mujoco_setup(arm, actuators=False):
    import mujoco

    m = mujoco.MjModel.from_xml_string(mjcf_from_pinocchio(arm, actuators))
    d = mujoco.MjData(m)
    names_q = [f"q{i}" for i in range(1, arm.model.njoints)]
    names_m = [f"m{i}" for i in range(1, arm.model.njoints)]
    iq = np.array([m.joint(nm).qposadr[0] for nm in names_q])
    im = np.array([m.joint(nm).qposadr[0] for nm in names_m])
    dq = np.array([m.joint(nm).dofadr[0] for nm in names_q])
    dm = np.array([m.joint(nm).dofadr[0] for nm in names_m])
    return mujoco, m, d, iq, im, dq, dm


def time_mujoco(arm, t_final, ref_table=None, trace=False):
    """µs per step of the MuJoCo loop (reference table, PD, LuGre from Python, mj_step)."""
    mujoco, m, d, iq, im, dq_adr, dm_adr = mujoco_setup(arm)
    plant, ctl, _, q0, traj = scenario(arm)
    n, steps = arm.nv, int(round(t_final / DT))
    fr = plant.friction
    s0, s1, s2, fc, fs, vs = (np.asarray(getattr(fr, k), float) for k in LUGRE)
    t0 = time.perf_counter()
    # the reference as simulate() prepares it: q_d, q̇_d, θ_d = q_d + K⁻¹ g(q_d), g(q_d)
    t_axis = (np.arange(steps + 1) * DT)[:, None]
    qd, dqd = traj(t_axis)
    gd = np.empty_like(qd)
    md = arm.model.createData()
    for k in range(steps + 1):
        gd[k] = pin.computeGeneralizedGravity(arm.model, md, qd[k])
    thd = qd + gd / K
    x0 = plant.initial_state(q0=q0)
    d.qpos[iq], d.qpos[im] = x0[:n], x0[2 * n : 3 * n]
    d.qvel[:] = 0.0
    z = np.zeros(n)
    qvel, qpos, frc, damp = d.qvel, d.qpos, d.qfrc_applied, m.dof_damping
    trace_q = np.empty((steps + 1, n)) if trace else None
    for k in range(steps):
        th, w = qpos[im], qvel[dm_adr]
        if trace:
            trace_q[k] = qpos[iq]
        tau = KP * (thd[k] - th) + KD * (dqd[k] - w) + gd[k]
        f0, f1 = lugre_linearize(w, z, DT, s0, s1, s2, fc, fs, vs)
        frc[dm_adr] = tau - f0
        damp[dm_adr] = f1  # implicit in MuJoCo's Euler step: the same scheme as fjr-pin
        mujoco.mj_step(m, d)
        z = lugre_advance(qvel[dm_adr], w, z, DT, s0, fc, fs, vs)
    el = time.perf_counter() - t0
    if trace:
        trace_q[steps] = qpos[iq]
        return el / steps * 1e6, trace_q
    return el / steps * 1e6


def rollout_setup(arm, t_final):
    """(rollout, model, data, initial state, control table) of benchmark (d)."""
    from mujoco import rollout

    mujoco, m, d, iq, im, dq_adr, dm_adr = mujoco_setup(arm, actuators=True)
    plant, _, _, q0, traj = scenario(arm)
    n, steps = arm.nv, int(round(t_final / DT))
    qd, _ = traj((np.arange(steps) * DT)[:, None])
    gd = np.empty_like(qd)
    md = arm.model.createData()
    for k in range(steps):
        gd[k] = pin.computeGeneralizedGravity(arm.model, md, qd[k])
    control = np.concatenate([qd + gd / K, gd], axis=1)[None]  # θ_d (position), g(q_d)
    x0 = plant.initial_state(q0=q0)
    d.qpos[iq], d.qpos[im] = x0[:n], x0[2 * n : 3 * n]
    d.qvel[:] = 0.0
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    return rollout, m, d, state0[None], control, (iq, n)


def time_mujoco_rollout(arm, t_final, trace=False):
    """µs per step of ``mujoco.rollout`` over the horizon (the control table is built
    before the timed call)."""
    rollout, m, d, state0, control, (iq, n) = rollout_setup(arm, t_final)
    steps = control.shape[1]
    t0 = time.perf_counter()
    state, _ = rollout.rollout(m, d, state0, control)
    el = time.perf_counter() - t0
    if trace:  # FULLPHYSICS state = [time, qpos, qvel, ...]
        return el / steps * 1e6, state[0][:, 1 + iq]
    return el / steps * 1e6


def time_mj_step_only(arm, n_iter) -> float:
    mujoco, m, d, *_ = mujoco_setup(arm)
    t0 = time.perf_counter()
    for _ in range(n_iter):
        mujoco.mj_step(m, d)
    return (time.perf_counter() - t0) / n_iter * 1e6


# --------------------------------------------------------------------------- batch
def _batch_job(name, t_final, kp, kd):
    arm = _ARMS.setdefault(name, load_arm(name))
    r = run_fjr(arm, t_final, kp, kd)
    return float(np.abs(r.q[-1]).sum())


_ARMS: dict[str, RobotArm] = {}


def batch(name, n_runs, t_final, workers):
    """(wall s, steps per second per core) of n_runs independent runs with
    ``fjr_pin.studies.sweep`` over ``workers`` processes (1: a plain loop)."""
    points = [
        dict(name=name, t_final=t_final, kp=500.0 + 20.0 * i, kd=30.0 + 0.5 * i)
        for i in range(n_runs)
    ]
    if workers == 1:
        t0 = time.perf_counter()
        fp.sweep(_batch_job, points, workers=1, progress=False)
        el = time.perf_counter() - t0
    else:  # the Dask workers started and warmed up (imports, kernels) outside the timing
        with fp.cluster(workers=workers):
            fp.sweep(_batch_job, points[:workers], progress=False)
            t0 = time.perf_counter()
            fp.sweep(_batch_job, points, progress=False)
            el = time.perf_counter() - t0
    steps = n_runs * int(round(t_final / DT))
    return el, steps / el / workers


# --------------------------------------------------------------------------- compile
COMPILE_SNIPPET = """
import time, sys
sys.path.insert(0, {bench!r})
import step_cost as sc
arm = sc.load_arm("panda")
t0 = time.perf_counter()
sc.run_fjr(arm, 0.01)
print(time.perf_counter() - t0)
"""


#: CPU seconds (user + sys) of each cold-start process, for a loaded machine's reading.
COLD_START_CPU: list[float] = []


def _children_cpu_seconds() -> float:
    """CPU seconds of the last finished child process (difference of RUSAGE_CHILDREN)."""
    import resource

    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    total = ru.ru_utime + ru.ru_stime
    last = _children_cpu_seconds.__dict__.setdefault("seen", 0.0)
    _children_cpu_seconds.seen = total
    return total - last


def cold_start_seconds() -> float:
    """Wall time of ``fjr-pin demo`` in a fresh process with empty caches.

    NUMBA_CACHE_DIR and FJR_PIN_CACHE_DIR point at fresh temporary folders: numba's
    first cache locator is the user-provided one, so with NUMBA_CACHE_DIR set no
    kernel is loaded from (or written to) the source tree's ``__pycache__``. The demo
    writes its outputs into a temporary working directory.
    """
    exe = shutil.which("fjr-pin", path=os.path.dirname(sys.executable)) or shutil.which("fjr-pin")
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(
            os.environ,
            NUMBA_CACHE_DIR=os.path.join(tmp, "numba"),
            FJR_PIN_CACHE_DIR=os.path.join(tmp, "fjr"),
        )
        t0 = time.perf_counter()
        subprocess.run([exe, "demo", "--json"], env=env, cwd=tmp, capture_output=True,
                       check=True)  # fmt: skip
        el = time.perf_counter() - t0
        COLD_START_CPU.append(_children_cpu_seconds())
        cached = sum(len(files) for _, _, files in os.walk(env["NUMBA_CACHE_DIR"]))
        if cached == 0:
            raise RuntimeError("cold start: numba wrote no cache into NUMBA_CACHE_DIR")
    return el


def first_call_seconds(cache: str) -> float:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache, FJR_PIN_CACHE_DIR=cache)
    code = COMPILE_SNIPPET.format(bench=os.path.dirname(os.path.abspath(__file__)))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return float(out.stdout.strip().splitlines()[-1])


# --------------------------------------------------------------------------- main
def machine() -> dict:
    cpu = "unknown"
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import numba

    try:
        import mujoco

        mj_version = mujoco.__version__
    except ImportError:
        mj_version = None
    return {
        "nproc": os.cpu_count(),
        "cpu": cpu,
        "python": platform.python_version(),
        "pinocchio": pin.__version__,
        "numba": numba.__version__,
        "numpy": np.__version__,
        "mujoco": mj_version,
        "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE", ""),
    }


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print the results as JSON")
    ap.add_argument("--rounds", type=int, default=15, help="interleaved rounds (median)")
    ap.add_argument("--quick", action="store_true", help="fewer steps and no batch/compile")
    args = ap.parse_args(argv)
    T = 1.0 if args.quick else 5.0
    res: dict = {"machine": machine(), "rounds": args.rounds, "horizon_s": T}

    # compile time first (fresh processes, before this one warms anything)
    if not args.quick:
        with tempfile.TemporaryDirectory() as cache:
            res["compile_cold_s"] = first_call_seconds(cache)
            res["compile_warm_s"] = first_call_seconds(cache)
        _children_cpu_seconds()  # the compile-time children above are not the demo
        res["cold_start_s"] = cold_start_seconds()
        res["cold_start_cpu_s"] = COLD_START_CPU[-1]
    try:
        import mujoco  # noqa: F401
    except ImportError:
        mj = False
    else:
        mj = not args.quick
    if not mj:
        res["mujoco_note"] = (
            "MuJoCo rows skipped (--quick, or mujoco not installed: pip install -e .[bench])"
        )

    panda = load_arm("panda")
    run_fjr(panda, 0.01)  # warm: load the cached kernels in this process
    plant, ctl, obs, q0, _ = scenario(panda)
    for integrator in ("symplectic", "implicit"):
        fp.simulate(plant, ctl(), 0.01, DT, q0=q0, observers=obs(), integrator=integrator)
    if mj:
        time_mujoco(panda, 0.01)
        time_mujoco_rollout(panda, 0.01)
    rows = {k: [] for k in ("floor", "step", "symp", "impl", "mj", "mj_only", "mj_roll")}
    calls = []
    for _ in range(args.rounds):
        rows["floor"].append(time_floor(panda, 5000))
        calls.append(time_calls(panda, 3000))
        rows["step"].append(time_fjr(panda, T))
        rows["symp"].append(time_fjr(panda, T, integrator="symplectic"))
        rows["impl"].append(time_fjr(panda, T, integrator="implicit"))
        if mj:
            rows["mj"].append(time_mujoco(panda, T))
            rows["mj_only"].append(time_mj_step_only(panda, 5000))
            rows["mj_roll"].append(time_mujoco_rollout(panda, T))
    med = statistics.median
    res.update(
        floor_us=med(rows["floor"]),
        step_us=med(rows["step"]),
        symplectic_step_us=med(rows["symp"]),
        implicit_step_us=med(rows["impl"]),
    )
    res["calls_us"] = {key: med([c[key] for c in calls]) for key in calls[0]}
    res["ratio_to_floor"] = res["step_us"] / res["floor_us"]
    res["implicit_ratio_to_floor"] = res["implicit_step_us"] / res["floor_us"]
    res["realtime_factor"] = DT / (res["step_us"] * 1e-6)
    if mj:
        res.update(
            mujoco_us=med(rows["mj"]),
            mujoco_mj_step_only_us=med(rows["mj_only"]),
            mujoco_rollout_us=med(rows["mj_roll"]),
        )
        res["ratio_to_mujoco"] = res["step_us"] / res["mujoco_us"]
        res["ratio_to_mujoco_native"] = res["step_us"] / res["mujoco_rollout_us"]
        # the MuJoCo model is the same system: its trajectory is the fjr-pin one's
        _, q_mj = time_mujoco(panda, 0.5, trace=True)
        q_fj = run_fjr(panda, 0.5).q
        res["mujoco_vs_fjr_max_dq_rad"] = float(np.abs(q_mj - q_fj).max())
        # the native model has its own PD (kv on θ̇ alone) and Coulomb frictionloss
        _, q_roll = time_mujoco_rollout(panda, 0.5, trace=True)
        res["mujoco_native_vs_fjr_max_dq_rad"] = float(np.abs(q_roll - q_fj[1:]).max())
    # the collision setting (the scenario's own loop and defaults)
    time_collision()  # warm (compiles what it uses)
    coll = [time_collision() for _ in range(1 if args.quick else 3)]
    res["collision_step_us"] = med([c[0] for c in coll])
    res["collision_ratio_to_floor"] = res["collision_step_us"] / res["floor_us"]
    res["collision_compiled"], res["collision_substeps"] = coll[-1][1], coll[-1][2]

    # scaling with the number of joints
    dof = {}
    for name in ("planar_2r", "ur5", "panda", "chain20"):
        arm = load_arm(name)
        run_fjr(arm, 0.01)
        run_fjr(arm, 0.01, integrator="implicit")
        f, s, si, cl = [], [], [], []
        for _ in range(max(3, args.rounds // 3)):
            f.append(time_floor(arm, 3000))
            cl.append(time_calls(arm, 2000))
            s.append(time_fjr(arm, T / 2))
            si.append(time_fjr(arm, T / 2, integrator="implicit"))
        dof[name] = {"nv": arm.nv, "floor_us": med(f), "step_us": med(s)}
        dof[name]["ratio_to_floor"] = dof[name]["step_us"] / dof[name]["floor_us"]
        dof[name]["implicit_step_us"] = med(si)
        dof[name]["implicit_ratio_to_floor"] = med(si) / med(f)
        dof[name]["calls_us"] = {key: med([c[key] for c in cl]) for key in cl[0]}
    dof["panda (collision setting)"] = {
        "nv": panda.nv,
        "floor_us": res["floor_us"],
        "step_us": res["collision_step_us"],
        "ratio_to_floor": res["collision_ratio_to_floor"],
    }
    res["dof"] = dof
    # scaling with the horizon (per-call set-up amortised)
    hor = {}
    for Th in (0.1, 1.0, 10.0) if not args.quick else (0.1, 1.0):
        hor[str(Th)] = med([time_fjr(panda, Th) for _ in range(3)])
    res["horizon_us"] = hor
    # a batch of 64 gain settings
    if not args.quick:
        n_runs, Tb = 64, 1.0
        serial_s, serial_rate = batch("panda", n_runs, Tb, 1)
        pool_s, pool_rate = batch("panda", n_runs, Tb, 2)
        res["batch"] = {
            "runs": n_runs,
            "horizon_s": Tb,
            "serial_wall_s": serial_s,
            "serial_steps_per_s_per_core": serial_rate,
            "pool2_wall_s": pool_s,
            "pool2_steps_per_s_per_core": pool_rate,
        }

    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print_table(res)
    return res


def print_table(res) -> None:
    m = res["machine"]
    print(f"machine: {m['nproc']} cores, {m['cpu']}; python {m['python']}, pin {m['pinocchio']},")
    print(f"         numba {m['numba']}, numpy {m['numpy']}, mujoco {m['mujoco']}")
    print(
        f"panda FJR, 1 ms step, median of {res['rounds']} interleaved rounds, {res['horizon_s']} s runs"
    )

    def row(label, key, unit="us"):
        if key in res:
            print(f"  {label:58s} {res[key]:8.2f} {unit}")

    row("(a) Pinocchio floor (crba + Coriolis + gravity)", "floor_us")
    print("  per call: " + ", ".join(f"{k} {v:.2f}" for k, v in res["calls_us"].items()) + " us")
    row("(b) fjr-pin simulate(), full step", "step_us")
    row("(b) with integrator=symplectic (no energy drift)", "symplectic_step_us")
    row("(b) with integrator=implicit (CNAB2, no omega*h limit)", "implicit_step_us")
    row("(c) MuJoCo loop (PD + LuGre from Python + mj_step)", "mujoco_us")
    row("    of which mj_step alone", "mujoco_mj_step_only_us")
    row("(d) MuJoCo native mujoco.rollout (position actuators, frictionloss)", "mujoco_rollout_us")
    row("(e) collision setting (sims.collision defaults)", "collision_step_us")
    if "mujoco_note" in res:
        print(f"  note: {res['mujoco_note']}")
    print(f"  ratio_to_floor            {res['ratio_to_floor']:.2f}   (target <= 1.5)")
    print(f"  implicit_ratio_to_floor   {res['implicit_ratio_to_floor']:.2f}   (target <= 2.0)")
    print(
        f"  collision_ratio_to_floor  {res['collision_ratio_to_floor']:.2f}   (target <= 2.5; "
        f"compiled: {res['collision_compiled']}, substeps {res['collision_substeps']})"
    )
    if "ratio_to_mujoco" in res:
        print(
            f"  ratio_to_mujoco           {res['ratio_to_mujoco']:.2f}   (Python-driven MuJoCo loop)"
        )
        print(f"  ratio_to_mujoco_native    {res['ratio_to_mujoco_native']:.2f}   (target <= 1.5)")
    print(f"  realtime_factor           {res['realtime_factor']:.0f}")
    if "mujoco_vs_fjr_max_dq_rad" in res:
        print(
            f"  MuJoCo vs fjr-pin trajectory, 0.5 s: max |dq| = {res['mujoco_vs_fjr_max_dq_rad']:.2e}"
            f" rad (Python loop, same model), {res['mujoco_native_vs_fjr_max_dq_rad']:.2e} rad "
            "(native: MuJoCo's PD and Coulomb frictionloss)"
        )
    if "compile_cold_s" in res:
        print(
            f"  first call: {res['compile_cold_s']:.1f} s with empty caches, "
            f"{res['compile_warm_s']:.2f} s cached; cold_start_s (fjr-pin demo, empty caches) "
            f"{res['cold_start_s']:.1f} s wall, {res['cold_start_cpu_s']:.1f} s CPU (target <= 8)"
        )
    print("per-step cost against joints:")
    for name, d in res["dof"].items():
        impl = (
            f"  implicit {d['implicit_step_us']:7.2f} us ({d['implicit_ratio_to_floor']:.2f})"
            if "implicit_step_us" in d
            else ""
        )
        print(
            f"  {name:26s} nv={d['nv']:2d}  floor {d['floor_us']:7.2f} us  step {d['step_us']:7.2f} us"
            f"  ratio {d['ratio_to_floor']:.2f}{impl}"
        )
        if "calls_us" in d:
            c = d["calls_us"]
            print(
                f"  {'':26s} in the kernel: kinetics {c['kinetics_in_kernel']:.2f} + M "
                f"{c['mass_in_kernel']:.2f} us (crba {c['crba']:.2f}, Coriolis "
                f"{c['computeCoriolisMatrix']:.2f}, gravity "
                f"{c['computeGeneralizedGravity']:.2f}, rnea {c['rnea']:.2f} us)"
            )
    print(
        "per-step cost against horizon (panda): "
        + ", ".join(f"{k} s: {v:.2f} us" for k, v in res["horizon_us"].items())
    )
    if "batch" in res:
        b = res["batch"]
        print(
            f"batch of {b['runs']} gain settings x {b['horizon_s']} s: serial {b['serial_wall_s']:.2f} s "
            f"({b['serial_steps_per_s_per_core']:.0f} steps/s/core), 2 workers {b['pool2_wall_s']:.2f} s "
            f"({b['pool2_steps_per_s_per_core']:.0f} steps/s/core)"
        )


if __name__ == "__main__":
    main()
