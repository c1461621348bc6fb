"""Detection campaigns: thousands of seeded collision runs, and the ROC of detection.

One collision run (``fjr-pin run collision``) shows that the momentum residual *can*
detect a contact. A campaign measures *how well*: ``campaign("collision", runs=N,
seed=S)`` draws N runs from the seed and runs them on Dask (:func:`fjr_pin.studies.sweep`),
each one a flexible-joint arm (LuGre motor friction, a compensating 1st-order friction
observer, eqs. 25-29, Tomei's motor PD, eq. 22) moving along a random joint sine. Each
run draws, from ``numpy.random.default_rng([seed, run])``:

* whether there is a contact at all (``no_contact_share`` of the runs, default 30 %,
  have none: they measure false alarms);
* the contact link (any moving link: the one each joint moves), a contact point on that
  link's collision geometry (a vertex of its mesh; near its centre of mass when it
  has none), the force direction (uniform on the sphere) and magnitude (20-100 % of a
  reference force scaled to the arm: the largest gravity torque at home over the
  arm's reach);
* the force profile: a step, a ramp (linear rise over 50-200 ms), or an impact pulse
  (raised cosine of 10-50 ms); the onset (30-70 % of the run);
* the arm motion (amplitude, frequency and phases of the sine), the sensor-noise seed,
  and the plant's friction per joint: the nominal LuGre levels (F_c, F_s, σ2) times a
  factor in 1 ± ``friction_mismatch`` (default ±30 %), while the thresholds are
  calibrated on the nominal friction (below).

The joints fit the arm: K, B and the motor PD gains not given are derived from its
link inertias at home as the scenarios derive them
(:func:`fjr_pin.control.defaults.flexible_joint_defaults`), and the nominal LuGre is
a B = 0.5 kg·m² motor's, scaled by B_i/0.5 (the collision scenario's rule);
summary.json's ``joints`` records the values every run used.

Three residual variants run side by side on the same data (report sec. V):

* ``link``: the link-side residual with the joint torque sensors, eq. (40):
  r ≈ K_O/(s + K_O) τ_ext (the motor friction never enters it);
* ``motor``: the motor-side residual with the applied motor torque τ_m and the total
  momentum M q̇ + B θ̇, eq. (41): r ≈ K_O/(s + K_O)(τ_f + τ_ext), eq. (42);
* ``motor_comp``: the same with the friction observer's estimate added to τ_m:
  r ≈ K_O/(s + K_O)(τ_f − τ̂_f + τ_ext).

Sensor noise, honestly. The closed loop (controller and friction compensation) runs in
the compiled loop on *ideal* sensors (today the compiled loop has no sensor model).
The residual observers are passive (they do not feed back), so they are run after the
simulation, through their own ``reset``/``update`` (the same kernels the loop calls),
on the recorded measurements with the seeded Gaussian noise of :data:`SENSOR_NOISE`
added (``fjr_pin.Sensors.measure``), and so is the friction observer whose estimate
``motor_comp`` uses (what ``observers.replay`` does, in one compiled loop). This is exactly what the observers would compute online from
noisy sensors. What it leaves out is the noise's effect on the *motion*: with noisy
feedback the PD would add a torque jitter of about K_d·σ(θ̇) ≈ 0.03 N·m; the residuals
would see that only as motion, which they model exactly (τ_j is measured, τ_m known).

Thresholds and the ROC. Each variant's base threshold per joint is ``margin`` × the
largest |r_i| over ``calibration_runs`` contact-free runs (nominal friction, their own
noise draws), floored at 1e-3 N·m; the detector flags a contact when some
|r_i| > s·c_i, for a threshold scale s (default 1). Detection is passive, so each run
stores what is needed to recompute the detector at every scale of
:data:`THRESHOLD_SCALES` without re-simulation: the peak of max_i |r_i|/c_i before the
onset, the number of alarms (up-crossings) during contact-free time, and the delay
of the first alarm after the onset and the isolated joint (the last joint over
threshold during that alarm, De Luca & Mattone 2005) at every scale. An alarm lasts
until every residual has stayed under its threshold for :data:`ALARM_HOLD_S` (50 ms):
noise around a threshold is one alarm, not one per sample. The
identified force F̂ = (J_cᵀ)⁺ r̄ (mean residual over the settled contact of a step or
ramp, at the known contact point) gives the force error.

Counted apart. A threshold set on the noise floor cannot see what stays under it: each
run also records, from the noise-free residual K_O/(s + K_O) τ_ext of its true
external torque (:func:`ideal_statistics`), whether the contact crosses some
threshold within the detection window (*detectable*) and whether it crosses the
threshold of its own joint at all (*isolable*: otherwise every threshold rule sees a
contact on a link further in). summary.json gives ``detectable_share``,
``detection_rate_detectable``, ``isolable_share`` and ``isolation_accuracy_isolable``
beside the plain rates.

Outputs of :func:`campaign` in ``out``: ``runs.parquet`` (one row per run and variant),
``summary.json`` (metrics per variant under ``variants``, the link-side ones at the
top level), ``roc.png``, ``delay_hist.png``, ``isolation.png``, and ``store/`` (the
sweep's Parquet store, one row per run, that ``resume=True`` continues).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import numpy as np
from numba import njit

import fjr_pin as fp
import observers
from fjr_pin.control.defaults import flexible_joint_defaults
from fjr_pin.errors import ParameterError
from fjr_pin.loop.jit import register_kernel_files
from fjr_pin.loop.protocols import Measurement, StepData
from fjr_pin.loop.simulation import DEFAULT_INTEGRATOR, INTEGRATORS
from fjr_pin.physics.friction import LuGre
from observers import FirstOrderFrictionObserver, MomentumObserver, joint_links
from observers._kernels import KERNEL_MODULES
from observers.collision import (
    CHANGE_SHARE,
    MERGE_S,
    ONSET_WINDOW,
    contact_change,
    onset_end,
    pre_event_baseline,
)
from observers.friction_observers import first_order_kernel
from observers.momentum import momentum_kernel

from ._common import SENSOR_NOISE, as_param, room_around_home
from .collision import REF_MOTOR_INERTIA

__all__ = [
    "CAMPAIGNS",
    "CampaignConfig",
    "THRESHOLD_SCALES",
    "VARIANTS",
    "campaign",
    "collision_run",
    "draw_run",
    "summarize",
]

#: Campaign kinds :func:`campaign` knows.
CAMPAIGNS = ("collision",)
#: Mixed into every run's store key: a store written by another version is not reused.
VERSION = "collision-campaign-3"
#: The residual variants, in the order of the report (eq. 40, eq. 41, eq. 41 + τ̂_f).
VARIANTS = ("link", "motor", "motor_comp")
VARIANT_LABELS = {
    "link": "link side, τ_j (eq. 40)",
    "motor": "motor side, τ_m (eq. 41)",
    "motor_comp": "motor side, τ_m + τ̂_f",
}
#: Threshold scales s (threshold = s × base threshold): 2^(k/4), 0.25 ... 64; 1 is the default.
THRESHOLD_SCALES = tuple(float(2.0 ** (k / 4)) for k in range(-8, 25))
DEFAULT_SCALE = 1.0
#: A contact counts as detected when the first crossing comes within this of the onset [s].
DETECTION_WINDOW_S = 0.05
#: An alarm ends once every residual has stayed under its threshold this long [s]: the
#: detector's event merge (observers.collision.MERGE_S), so the two count alike.
ALARM_HOLD_S = MERGE_S
# SENSOR_NOISE (the sensor noise at noise=1) is the collision scenario's, from _common.
#: Lower bound of a base threshold [N·m] (a joint whose residual is at round-off level).
THRESHOLD_FLOOR = 1e-3
#: The plant's nominal motor friction (LuGre, per joint) [N·m, N·m/rad, N·m·s/rad, rad/s].
NOMINAL_FRICTION = dict(sigma0=1e4, sigma1=30.0, sigma2=0.1, fc=0.5, fs=0.8, vs=0.01)
PROFILES = ("step", "ramp", "impact")


@dataclass(frozen=True)
class CampaignConfig:
    """The fixed settings of a collision campaign (what every run shares).

    Parameters
    ----------
    robot : str
        A name from :func:`fjr_pin.available_robots` or a URDF path.
    t_final : float
        Duration of each run [s].
    dt : float
        Control period [s].
    no_contact_share : float
        Share of the runs without any contact, in [0, 1) [-].
    stiffness, motor_inertia : float or tuple of float, optional
        Joint stiffness K [N·m/rad] and motor inertia B [kg·m²] (one value for every
        joint, or one per joint); default (None): derived from the arm at its home
        pose as the scenarios derive them (:func:`fjr_pin.control.defaults.flexible_joint_defaults`).
    kp, kd : float or tuple of float, optional
        Motor PD gains of eq. (22) [N·m/rad], [N·m·s/rad]; default (None): derived from
        the arm, K and B (a 10 rad/s loop, ζ 0.7).
    integrator : str
        :func:`fjr_pin.simulate`'s integrator of the closed loop.
    observer_gain : float
        Momentum observer gain K_O [1/s].
    friction_observer_gain : float
        Bandwidth L of the friction observer [1/s].
    friction_mismatch : float
        Plant friction = nominal × a factor drawn in [1 − m, 1 + m] per joint [-].
    noise : float
        Scale of :data:`SENSOR_NOISE` (0 = ideal sensors) [-].
    margin : float
        Base threshold = margin × the peak contact-free residual of the calibration [-].
    calibration_runs : int
        Contact-free runs (nominal friction) that set the base thresholds.
    """

    robot: str = "panda"
    t_final: float = 2.0
    dt: float = 1e-3
    no_contact_share: float = 0.3
    stiffness: float | tuple[float, ...] | None = None
    motor_inertia: float | tuple[float, ...] | None = None
    kp: float | tuple[float, ...] | None = None
    kd: float | tuple[float, ...] | None = None
    integrator: str = DEFAULT_INTEGRATOR
    observer_gain: float = 50.0
    friction_observer_gain: float = 200.0
    friction_mismatch: float = 0.3
    noise: float = 1.0
    margin: float = 1.5
    calibration_runs: int = 4

    def __post_init__(self):
        def need(ok, what, unit, fix):
            if not ok:
                raise ParameterError(
                    f"campaign: {what} = {getattr(self, what)!r} [{unit}] is out of range; "
                    f"expected {fix}."
                )

        need(isinstance(self.robot, str) and self.robot, "robot", "-", "a robot name or URDF path")
        need(self.dt > 0 and math.isfinite(self.dt), "dt", "s", "dt > 0, e.g. 1e-3")
        need(self.t_final >= 20 * self.dt, "t_final", "s", "at least 20 control periods")
        need(0 <= self.no_contact_share < 1, "no_contact_share", "-", "0 <= share < 1")
        for name, unit in (("observer_gain", "1/s"), ("friction_observer_gain", "1/s")):
            need(getattr(self, name) > 0, name, unit, "a positive number")
        for name, unit, low in (
            ("stiffness", "N*m/rad", "> 0"),
            ("motor_inertia", "kg*m^2", "> 0"),
            ("kp", "N*m/rad", "> 0"),
            ("kd", "N*m*s/rad", ">= 0"),
        ):
            value = getattr(self, name)
            if isinstance(value, list):  # lists (JSON, a user) hash as tuples
                object.__setattr__(self, name, value := tuple(value))
            need(_joint_values_ok(value, low), name, unit,
                 f"None (derived from the arm), or a number {low}, one or one per joint")  # fmt: skip
        need(self.integrator in INTEGRATORS, "integrator", "-", f"one of {list(INTEGRATORS)}")
        need(0 <= self.friction_mismatch < 1, "friction_mismatch", "-", "0 <= m < 1, e.g. 0.3")
        need(self.noise >= 0, "noise", "-", "noise >= 0 (0 = ideal sensors)")
        need(self.margin > 1, "margin", "-", "margin > 1 (thresholds above the noise)")
        need(
            isinstance(self.calibration_runs, int) and self.calibration_runs >= 1,
            "calibration_runs",
            "-",
            "an integer >= 1",
        )

    def key(self) -> str:
        """A hash of the settings (mixed into the store keys with :data:`VERSION`)."""
        text = json.dumps(asdict(self), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:12]


def _joint_values_ok(value, low: str) -> bool:
    """True for None or finite numbers (one, or a tuple) above 0 (``low`` "> 0") or >= 0."""
    if value is None:
        return True
    try:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        return False
    if arr.ndim != 1 or not arr.size or not np.all(np.isfinite(arr)):
        return False
    return bool(np.all(arr > 0) if low == "> 0" else np.all(arr >= 0))


# ---------------------------------------------------------------------- the arm
@functools.lru_cache(maxsize=8)
def joint_values(robot: str, stiffness=None, motor_inertia=None, kp=None, kd=None):
    """The campaign's K, B, kp, kd per joint (:class:`fjr_pin.control.defaults.JointDefaults`):
    each given one as given, the others derived from the arm at its home pose."""
    arm = fp.RobotArm.load(robot)  # no meshes needed (_arm_setup reads them)
    return flexible_joint_defaults(
        arm, arm.home(), stiffness=stiffness, motor_inertia=motor_inertia, kp=kp, kd=kd
    )


def config_joint_values(config: CampaignConfig):
    """:func:`joint_values` of ``config``."""
    return joint_values(config.robot, config.stiffness, config.motor_inertia, config.kp, config.kd)


def joint_summary(config: CampaignConfig) -> dict:
    """summary.json's record of the joint values every run used (per joint, or one
    number when all joints share it), which were derived from the arm, and how."""
    jv = config_joint_values(config)
    return {
        "stiffness": as_param(jv.stiffness),
        "motor_inertia": as_param(jv.motor_inertia),
        "kp": as_param(jv.kp),
        "kd": as_param(jv.kd),
        "integrator": config.integrator,
        "derived_from_arm": list(jv.derived),
        "note": jv.note + "; motor LuGre = the nominal one x B_i/0.5",
        "units": {
            "stiffness": "N*m/rad",
            "motor_inertia": "kg*m^2",
            "kp": "N*m/rad",
            "kd": "N*m*s/rad",
        },  # fmt: skip
    }


@functools.lru_cache(maxsize=4)
def _arm_setup(robot: str):
    """The arm and what the draws need from it (computed once per process)."""
    arm = fp.RobotArm.load(robot)
    links = joint_links(arm)
    home = arm.home()
    points = {link: arm.surface_points(link) for link in links}
    # reference force: the largest gravity torque at home over the arm's reach
    reach = max(float(np.linalg.norm(arm.point_position(home, link))) for link in links)
    g_max = float(np.abs(arm.gravity_torque(home)).max())
    f_ref = g_max / max(reach, 0.05) if g_max > 0 else 10.0
    return arm, links, home, points, f_ref


# ---------------------------------------------------------------------- one run
def draw_run(config: CampaignConfig, seed: int, run: int, *, contact: bool | None = None) -> dict:
    """The random setting of run ``run`` of the campaign ``seed`` (JSON-able).

    ``contact=False`` forces a contact-free run (the calibration runs).
    """
    arm, links, home, points, f_ref = _arm_setup(config.robot)
    rng = np.random.default_rng([int(seed), int(run)])
    n = arm.nv
    has_contact = bool(rng.random() >= config.no_contact_share)
    if contact is not None:
        has_contact = bool(contact)
    joint = int(rng.integers(n))
    pts = points[links[joint]]
    point = pts[int(rng.integers(len(pts)))]
    if len(pts) == 1:  # near the CoM: a few cm off it
        point = point + rng.normal(0.0, 0.02, 3)
    direction = rng.normal(size=3)
    direction /= np.linalg.norm(direction)
    magnitude = float(f_ref * rng.uniform(0.2, 1.0))
    profile = PROFILES[int(rng.integers(len(PROFILES)))]
    T = config.t_final
    onset = float(rng.uniform(0.3, 0.7) * T)
    if profile == "impact":
        duration = float(rng.uniform(0.01, 0.05))
        rise = duration / 2
    else:
        duration = float(rng.uniform(0.2, 0.6) * (T - onset))
        rise = 0.0 if profile == "step" else float(min(rng.uniform(0.05, 0.2), duration / 2))
    amplitude = np.minimum(rng.uniform(0.05, 0.25, n), room_around_home(arm))
    frequency = float(rng.uniform(0.2, 0.8))
    phase = rng.uniform(0.0, 2 * np.pi, n)
    m = config.friction_mismatch
    friction_scale = rng.uniform(1.0 - m, 1.0 + m, n) if contact is None else np.ones(n)
    noise_seed = int(rng.integers(2**31 - 1))
    return {
        "contact": has_contact,
        "joint": joint if has_contact else -1,
        "link": links[joint] if has_contact else "",
        "point": [float(x) for x in point],
        "force": [float(x) for x in magnitude * direction],
        "force_N": magnitude if has_contact else 0.0,
        "profile": profile if has_contact else "",
        "onset_s": onset if has_contact else T,
        "duration_s": duration if has_contact else 0.0,
        "rise_s": rise,
        "amplitude": amplitude.tolist(),
        "frequency": frequency,
        "phase": phase.tolist(),
        "friction_scale": friction_scale.tolist(),
        "noise_seed": noise_seed,
    }


def _load(setting: dict):
    """The run's contact as a :class:`fjr_pin.PointForce` (None without contact)."""
    if not setting["contact"]:
        return None
    t0, d, rise = setting["onset_s"], setting["duration_s"], setting["rise_s"]
    F = np.asarray(setting["force"], dtype=float)
    if setting["profile"] == "ramp":  # F · min(1, (t − t0)/rise): compiled (rise=)
        return fp.PointForce(setting["link"], F, setting["point"], t0, t0 + d, rise=rise)
    ramp = rise if setting["profile"] == "impact" else 0.0  # impact: a raised-cosine pulse
    return fp.PointForce(setting["link"], F, setting["point"], t0, t0 + d, ramp=ramp)


def simulate_run(config: CampaignConfig, setting: dict):
    """(SimResult of the closed loop, residuals {variant: (N, nv)}, noisy τ̂_f (N, nv)).

    The closed loop runs compiled on ideal sensors; the residual observers and the
    friction observer of ``motor_comp`` are then run on the noisy measurements (see the
    module doc).
    """
    arm, *_ = _arm_setup(config.robot)
    jv = config_joint_values(config)
    scale = np.asarray(setting["friction_scale"], dtype=float)
    size = jv.motor_inertia / REF_MOTOR_INERTIA  # the nominal friction is a B = 0.5 motor's
    nf = NOMINAL_FRICTION
    friction = LuGre(
        sigma0=nf["sigma0"] * size,
        sigma1=nf["sigma1"] * size,
        sigma2=nf["sigma2"] * scale * size,
        fc=nf["fc"] * scale * size,
        fs=nf["fs"] * scale * size,
        vs=nf["vs"],
    )
    joints = fp.FlexibleJoints(jv.stiffness, jv.motor_inertia, 0.0, friction=friction)
    plant = fp.FlexibleJointPlant(arm, joints)
    home = arm.home()
    traj = fp.Sine(home, setting["amplitude"], setting["frequency"], setting["phase"])
    q0, dq0 = traj(0.0)
    fo = FirstOrderFrictionObserver(
        config.dt, config.friction_observer_gain, jv.motor_inertia, name="fo"
    )
    load = _load(setting)
    res = fp.simulate(
        plant,
        fp.MotorPD(jv.kp, jv.kd, traj),
        config.t_final,
        config.dt,
        q0=q0,
        dq0=dq0,
        observers=[fo],
        loads=[] if load is None else [load],
        integrator=config.integrator,
    )
    meas = Measurement(res.t, res.q, res.dq, res.theta, res.dtheta, res.tau_j)
    if config.noise > 0:
        sd = {k: config.noise * v for k, v in SENSOR_NOISE.items()}
        sensors = fp.Sensors(noise=sd, seed=setting["noise_seed"])
        meas = sensors.measure(meas, sensors.generator())
    residuals, tau_f_hat = _replay(arm, plant, config, meas, res.tau_m)
    return res, residuals, tau_f_hat


# The drivers below are cached numba code that inlines the observers' kernels: their
# caches must go when those sources change (fjr_pin.loop.jit), not only when this does.
register_kernel_files(
    "sims",
    [Path(__file__).resolve()]
    + [Path(observers.__file__).resolve().parent / f"{m}.py" for m in KERNEL_MODULES],
)


# One compiled driver per observer kernel (a kernel passed as an argument would be
# typed by its object and recompiled in every process; a global one is cached).
@njit(cache=True)
def _replay_momentum(dt, Ms, Cs, gs, q, dq, theta, dtheta, tau_j, tau_prev, par, st, out):
    """observers.momentum.momentum_kernel over a recorded log (row k = sample k)."""
    for k in range(q.shape[0]):
        momentum_kernel(k, dt, Ms[k], Cs[k], gs[k], q[k], dq[k], theta[k], dtheta[k],
                        tau_j[k], tau_prev[k], par, st, out[k])  # fmt: skip


@njit(cache=True)
def _replay_friction(dt, Ms, Cs, gs, q, dq, theta, dtheta, tau_j, tau_prev, par, st, out):
    """The 1st-order friction observer's kernel over a recorded log."""
    for k in range(q.shape[0]):
        first_order_kernel(k, dt, Ms[k], Cs[k], gs[k], q[k], dq[k], theta[k], dtheta[k],
                           tau_j[k], tau_prev[k], par, st, out[k])  # fmt: skip


_DRIVERS = {momentum_kernel: _replay_momentum, first_order_kernel: _replay_friction}


def _replay(arm, plant, config: CampaignConfig, meas: Measurement, tau_m: np.ndarray):
    """The residual variants and a (non-compensating) friction observer on a recorded
    log: each observer is reset on the first sample, then its compiled kernel (the
    compiled-observer protocol of :mod:`fjr_pin.loop.fast`, the kernel the loop runs) is
    driven over the log by one compiled loop; M, [C q̇; Cᵀ q̇] and g (the kernels'
    ``coriolis="vectors"``) come from what ``arm.terms`` computes at the measured state
    of every sample. ``observers.replay`` runs the same kernels sample
    by sample from Python (the reference; tests/test_campaign.py holds the two equal);
    this compiled drive is what makes a campaign of 1,000 runs take a minute.
    """
    n, dt = arm.nv, config.dt
    N = len(meas.t)
    # M, C q̇, Cᵀq̇, g of arm.terms at each measured state: the O(n) recursion
    # (fjr_pin.model.kinetics) row after row, as the loop computes them
    Cs, gs, Ms = arm.kinetics.terms_rows(meas.q, meas.dq)
    T0 = arm.terms_unchecked(meas.q[0], meas.dq[0])
    m0 = Measurement(
        float(meas.t[0]), meas.q[0], meas.dq[0], meas.theta[0], meas.dtheta[0], meas.tau_j[0]
    )
    signals = [np.ascontiguousarray(x, dtype=float) for x in
               (meas.q, meas.dq, meas.theta, meas.dtheta, meas.tau_j)]  # fmt: skip
    # the torque held over [t_{k-1}, t_k] (zero at k = 0)
    tau_prev = np.zeros((N, n))
    tau_prev[1:] = tau_m[:-1]

    def run(observer, held):
        if hasattr(observer, "bind"):
            observer.bind(plant)
        observer.reset(StepData(0, m0.t, dt, m0, T0, held[0], True))
        kernel, par, st, names = observer.compiled_spec()
        out = np.empty((N, len(names) * n))
        _DRIVERS[kernel](dt, Ms, Cs, gs, *signals, held, par, st, out)
        return {name: out[:, i * n : (i + 1) * n] for i, name in enumerate(names)}

    B = config_joint_values(config).motor_inertia
    fo = FirstOrderFrictionObserver(
        dt, config.friction_observer_gain, B, compensate=False, name="fo"
    )
    tau_f_hat = run(fo, tau_prev)["tau_f_hat"]
    # motor_comp: the torque held over [t_{k-1}, t_k] plus the estimate made at t_{k-1}
    held_comp = tau_prev.copy()
    held_comp[1:] += tau_f_hat[:-1]
    gain = config.observer_gain
    R = {
        "link": run(MomentumObserver(arm, dt, gain, torque="joint"), tau_prev)["r"],
        "motor": run(MomentumObserver(arm, dt, gain, torque="motor", motor_inertia=B), tau_prev)[
            "r"
        ],
        "motor_comp": run(
            MomentumObserver(arm, dt, gain, torque="motor", motor_inertia=B), held_comp
        )["r"],
    }
    return R, tau_f_hat


#: The contact (lower) level isolation counts, as a share of the detection threshold:
#: 1, the detector without hysteresis the statistics reproduce
#: (tests/test_campaign.py); a lower level of 0.5 let sensor noise on distal joints
#: isolate too far out (47 of 116 detected contacts of `campaign collision --runs 200
#: --seed 1` over the whole alarm, 25 in the onset window).
ISOLATION_LOWER = 1.0


def _events(over: np.ndarray, hold: int) -> tuple[np.ndarray, np.ndarray]:
    """(first, last) sample of each alarm in a boolean series: samples over threshold
    separated by fewer than ``hold`` samples under it belong to one alarm."""
    idx = np.flatnonzero(over)
    if not len(idx):
        return idx, idx
    gap = np.diff(idx) > hold
    return idx[np.r_[True, gap]], idx[np.r_[gap, True]]


def _alarm_starts(over: np.ndarray, hold: int) -> np.ndarray:
    """Per row of a boolean (S, N) matrix, the samples where an alarm of :func:`_events`
    starts: over, with no sample over in the ``hold`` samples before it."""
    S, N = over.shape
    count = np.zeros((S, N + 1), dtype=np.int64)
    np.cumsum(over, axis=1, out=count[:, 1:])
    k = np.arange(N)
    return over & (count[:, k] == count[:, np.maximum(k - hold, 0)])


def _first_alarms(over: np.ndarray, hold: int) -> tuple[np.ndarray, np.ndarray]:
    """Per row of a boolean (S, N) matrix, (first, last) sample of its first alarm
    (:func:`_events`' first event; −1, −1 for a row never over)."""
    S, N = over.shape
    first, last = np.full(S, -1, dtype=np.int64), np.full(S, -1, dtype=np.int64)
    if N == 0:
        return first, last
    rows = over.any(axis=1)
    in_first = over & (np.cumsum(_alarm_starts(over, hold), axis=1) == 1)
    first[rows] = over[rows].argmax(axis=1)
    last[rows] = N - 1 - in_first[rows, ::-1].argmax(axis=1)
    return first, last


def residual_statistics(
    r: np.ndarray,
    thresholds: np.ndarray,
    t: np.ndarray,
    onset_s: float,
    scales=THRESHOLD_SCALES,
    hold_s: float = ALARM_HOLD_S,
) -> dict:
    """What a threshold detector on ``r`` gives at every threshold scale (vectorised).

    The detector raises an alarm when some |r_i| > s·c_i; the alarm lasts until every
    |r_i| has stayed under s·c_i for ``hold_s`` (so that noise around the threshold is
    one alarm, not hundreds), and isolates the last joint over threshold in its onset
    window (:func:`observers.collision.onset_end`: a release transient does not count) (De
    Luca & Mattone 2005). Returns, with u = max_i |r_i|/c_i:

    * ``peak_before``: max u before the onset (the whole run without contact) [-];
    * ``false_alarms``: per scale, the alarms that start before the onset;
    * ``delay_s``: per scale, start of the first alarm from the onset on − onset [s]
      (NaN: none);
    * ``isolated_joint``: per scale, the isolated joint of that alarm (−1: none);
    * ``peak_after``: max u from the onset on [-].
    """
    scales = np.asarray(scales, dtype=float)
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    hold = max(1, int(round(hold_s / dt)))
    A = np.abs(r) / thresholds  # (N, n)
    u = A.max(axis=1)
    k_on = int(np.searchsorted(t, onset_s - 1e-12))
    pre, post, A_post = u[:k_on], u[k_on:], A[k_on:]
    # the detector at every scale at once: rows = scales (the same comparisons, the same
    # alarms as _events on each row, tests/test_campaign.py)
    alarms = _alarm_starts(pre[None, :] > scales[:, None], hold).sum(axis=1).astype(np.int64)
    delay = np.full(len(scales), np.nan)
    iso = np.full(len(scales), -1, dtype=np.int64)
    first, last = _first_alarms(post[None, :] > scales[:, None], hold)
    windows = {}  # (k0, k1) -> the onset window's scale-free part: one per first alarm
    bases = {}  # k0 -> the residual's pre-alarm baseline
    for i in np.flatnonzero(first >= 0):
        k0, k1 = int(first[i]), int(last[i])
        delay[i] = t[k_on + k0] - onset_s
        if (k0, k1) not in windows:
            windows[k0, k1] = _onset_window(t, r, A_post, k_on, k0, k1, bases)
        window = windows[k0, k1]
        if window is None:  # an empty onset window: no joint
            continue
        # in contact (observers.collision.contact_joints at this scale): over the lower
        # level (ISOLATION_LOWER x the threshold) at some sample of the onset window,
        # and moved from the pre-alarm baseline by more than CHANGE_SHARE x that level
        a_max, peak, shaped = window
        lower = ISOLATION_LOWER * scales[i] * thresholds
        keep = (a_max > ISOLATION_LOWER * scales[i]) & shaped & (peak > CHANGE_SHARE * lower)
        joints = np.flatnonzero(keep)
        iso[i] = int(joints.max()) if joints.size else -1
    return {
        "peak_before": float(pre.max()) if len(pre) else 0.0,
        "peak_after": float(post.max()) if len(post) else 0.0,
        "false_alarms": alarms.tolist(),
        "delay_s": delay.tolist(),
        "isolated_joint": iso.tolist(),
    }


def _onset_window(t, r, A_post, k_on: int, k0: int, k1: int, bases: dict):
    """The threshold-free part of an alarm's isolation, for every scale whose first alarm
    spans samples k0..k1 after the onset: (max over the onset window of A = |r|/c per
    joint, the change's peak and shape of :func:`observers.collision.contact_change`), or
    None for an empty window. The onset window (:func:`observers.collision.onset_end`),
    not the alarm's whole span: a release transient must not move the isolation (issue
    21); the baseline (:func:`observers.collision.pre_event_baseline`) once per k0."""
    seg = slice(k_on + k0, k_on + k1 + 1)
    e = onset_end(t[seg], r[seg], ONSET_WINDOW)
    if e <= 0:
        return None
    if k0 not in bases:
        bases[k0] = pre_event_baseline(t, r, k_on + k0)
    peak, shaped = contact_change(r[seg][:e], bases[k0])
    # "some sample over the level" is "the window's max over it" (fmax: NaN-blind, as a
    # comparison per sample is)
    return np.fmax.reduce(A_post[k0 : k0 + e], axis=0), peak, shaped


def ideal_residual(tau_ext: np.ndarray, gain: float, dt: float) -> np.ndarray:
    """The residual an exact observer would show without noise or model error: the
    first-order response K_O/(s + K_O) of the external torque held over each period
    (row k responds to the torque of rows < k), r_k = a r_{k-1} + (1 - a) τ_{k-1},
    a = exp(-K_O dt) [N·m]."""
    from scipy.signal import lfilter

    a = math.exp(-gain * dt)
    return lfilter([0.0, 1.0 - a], [1.0, -a], np.asarray(tau_ext, dtype=float), axis=0)


def ideal_statistics(
    ideal: np.ndarray,
    thresholds: np.ndarray,
    t: np.ndarray,
    onset_s: float,
    joint: int,
    window_s: float = DETECTION_WINDOW_S,
) -> dict:
    """What the contact itself makes visible, against the thresholds (the noise floor
    they were calibrated on), from the noise-free residual :func:`ideal_residual`:

    * ``ideal_peak_window``: max over the detection window [onset, onset + window_s]
      of max_i |r̃_i|/c_i: at threshold scale s, a contact with this <= s cannot be
      detected in time by any threshold on that residual (it is under the noise floor
      the thresholds stand for) [-];
    * ``ideal_peak_own``: max from the onset on of |r̃_j|/c_j at the contact's own
      joint j: <= s, joint j never crosses on its own, so no threshold rule can
      isolate the contact to its link (it looks like a contact one link in) [-].

    Both 0 for a run without contact (``joint`` < 0)."""
    if joint < 0:
        return {"ideal_peak_window": 0.0, "ideal_peak_own": 0.0}
    A = np.abs(ideal) / thresholds
    k_on = int(np.searchsorted(t, onset_s - 1e-12))
    k_end = int(np.searchsorted(t, onset_s + window_s + 1e-12, side="right"))
    win = A[k_on:k_end]
    return {
        "ideal_peak_window": float(win.max()) if win.size else 0.0,
        "ideal_peak_own": float(A[k_on:, joint].max()) if k_on < len(t) else 0.0,
    }


def _force_error(arm, res, r: np.ndarray, setting: dict, config: CampaignConfig) -> float:
    """||F̂ − F̄|| / ||F|| over the settled part of a step or ramp contact (NaN for an
    impact, a contact too short to settle, or a contact Jacobian of rank < 3)."""
    if not setting["contact"] or setting["profile"] == "impact":
        return float("nan")
    t0 = setting["onset_s"] + setting["rise_s"] + 5.0 / config.observer_gain
    t1 = setting["onset_s"] + setting["duration_s"]
    sel = (res.t >= t0) & (res.t < t1)
    if sel.sum() < 5:
        return float("nan")
    k_mid = int(np.nonzero(sel)[0][sel.sum() // 2])
    J = arm.point_jacobian(res.q[k_mid], setting["link"], setting["point"])
    if np.linalg.matrix_rank(J, tol=1e-6) < 3:
        return float("nan")
    F_hat, *_ = np.linalg.lstsq(J.T, r[sel].mean(axis=0), rcond=None)
    load = _load(setting)
    F_applied = np.array([load.wrench(tt)[:3] for tt in res.t[sel]]).mean(axis=0)
    return float(np.linalg.norm(F_hat - F_applied) / np.linalg.norm(setting["force"]))


def collision_run(run: int, seed: int, *, config: dict, thresholds: dict) -> dict:
    """One run of a collision campaign: its setting and, per variant, the statistics
    that recompute the detector at any threshold scale (columns ``<variant>.<name>``).

    ``config`` is a :class:`CampaignConfig` as a dict; ``thresholds`` the base
    thresholds per variant [N·m] (from the calibration).
    """
    cfg = CampaignConfig(**config)
    setting = draw_run(cfg, seed, run)
    arm, *_ = _arm_setup(cfg.robot)
    res, residuals, _ = simulate_run(cfg, setting)
    row = {
        k: setting[k]
        for k in ("contact", "joint", "link", "profile", "force_N", "onset_s", "duration_s")
    }
    row["friction_scale_mean"] = float(np.mean(setting["friction_scale"]))
    row["contact_free_s"] = float(min(setting["onset_s"], cfg.t_final))
    ideal = ideal_residual(res.tau_ext, cfg.observer_gain, cfg.dt)
    for v in VARIANTS:
        c = np.asarray(thresholds[v], dtype=float)
        stats = residual_statistics(residuals[v], c, res.t, setting["onset_s"])
        stats.update(ideal_statistics(ideal, c, res.t, setting["onset_s"], setting["joint"]))
        stats["force_rel_error"] = _force_error(arm, res, residuals[v], setting, cfg)
        row.update({f"{v}.{k}": val for k, val in stats.items()})
    return row


def calibration_run(run: int, seed: int, *, config: dict) -> dict:
    """A contact-free run at nominal friction: max_t |r_i| per variant [N·m]."""
    cfg = CampaignConfig(**config)
    setting = draw_run(cfg, seed, run, contact=False)
    _, residuals, _ = simulate_run(cfg, setting)
    return {f"{v}.peak": np.abs(residuals[v]).max(axis=0).tolist() for v in VARIANTS}


# ---------------------------------------------------------------------- the campaign
def campaign(
    name: str = "collision",
    *,
    runs: int = 100,
    seed: int = 0,
    workers: int | None = None,
    scheduler: str | None = None,
    out=None,
    resume: bool = False,
    progress: bool = True,
    plots: bool = True,
    **settings,
) -> dict:
    """Run a detection campaign and write its folder; returns summary.json's content.

    Parameters
    ----------
    name : {"collision"}
        The campaign kind.
    runs : int
        Number of runs (>= 1).
    seed : int
        Campaign seed: run i draws from ``default_rng([seed, i])``.
    workers : int, optional
        Dask worker processes on this machine (default: one per CPU; 1: in this
        process, no Dask).
    scheduler : str, optional
        Address of a running Dask scheduler (``"tcp://host:port"``) instead.
    out : str or Path, optional
        Output folder (default: ``./fjr-out/campaign-<name>``).
    resume : bool
        Continue the campaign in ``out``: runs already in ``out/store`` are reused and
        only the missing ones computed (same seed and settings required).
    progress : bool
        Progress bar.
    plots : bool
        Write roc.png, delay_hist.png and isolation.png.
    **settings
        Fields of :class:`CampaignConfig` (robot, t_final, no_contact_share, noise, ...).
    """
    config = _checked_config(name, runs, seed, settings)
    out = campaign_folder(name, out)
    _prepare_folder(out, resume)
    _claim_folder(out, config, seed, resume)
    t0 = time.perf_counter()
    thresholds, table = _run_all(config, runs, seed, out, resume, workers, scheduler, progress)
    return _write_results(config, seed, thresholds, table, out, plots, time.perf_counter() - t0)


def campaign_folder(name: str, out=None) -> Path:
    """The output folder of campaign ``name``: ``out``, else ``./fjr-out/campaign-<name>``."""
    return Path(out) if out is not None else Path("fjr-out") / f"campaign-{name}"


def _checked_config(name: str, runs, seed, settings: dict) -> CampaignConfig:
    """The campaign's settings, checked (and its robot loaded) before any run or cluster."""
    if name not in CAMPAIGNS:
        raise ParameterError(
            f"campaign: unknown campaign {name!r}; expected one of {list(CAMPAIGNS)}."
        )
    if not isinstance(runs, int) or isinstance(runs, bool) or runs < 1:
        raise ParameterError(f"campaign: runs must be an integer >= 1, got {runs!r}.")
    if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
        raise ParameterError(f"campaign: seed must be an integer >= 0, got {seed!r}.")
    known = {f.name for f in fields(CampaignConfig)}
    unknown = sorted(set(settings) - known)
    if unknown:
        raise ParameterError(
            f"campaign: unknown settings {unknown}; expected among {sorted(known)}."
        )
    config = CampaignConfig(**settings)
    _arm_setup(config.robot)  # a bad robot name fails here, before any cluster starts
    return config


def _prepare_folder(out: Path, resume: bool) -> None:
    """Check that ``out`` can be written (now, not after the runs); a new campaign
    (``resume=False``) starts with an empty store."""
    from fjr_pin.data.files import check_output_dir

    check_output_dir(out)
    store = out / "store"
    if not resume and store.exists():
        import shutil

        shutil.rmtree(store)


def _claim_folder(out: Path, config: CampaignConfig, seed: int, resume: bool) -> None:
    """Record the campaign that owns ``out`` (campaign.json: version, seed, settings);
    with ``resume``, refuse a folder written by another campaign, saying what differs.

    A folder of an older campaign without campaign.json is checked against its
    summary.json when it has one. The number of runs may change (a resume extends it).
    """
    from fjr_pin.data.files import write_json

    path = out / "campaign.json"
    mine = {"version": VERSION, "seed": seed, "settings": asdict(config)}
    mine = json.loads(json.dumps(mine))  # as read back (tuples are lists)
    if resume:
        theirs = None
        for candidate in (path, out / "summary.json"):
            if candidate.exists():
                try:
                    theirs = json.loads(candidate.read_text())
                except (OSError, ValueError):
                    continue
                break
        if theirs is not None:
            diffs = _campaign_differences(theirs, mine)
            if diffs:
                raise ParameterError(
                    f"campaign: --resume refused: {out} holds another campaign ("
                    + "; ".join(diffs)
                    + "). Fix: resume with the same settings, or choose a new --out "
                    "folder (or leave --resume out to start this folder over)."
                )
    write_json(path, mine)


def _campaign_differences(theirs: dict, mine: dict) -> list[str]:
    """What differs between a saved campaign's record and this one, in words."""
    diffs = []
    if "version" in theirs and theirs["version"] != mine["version"]:
        diffs.append(f"written by {theirs['version']}, this is {mine['version']}")
    if "seed" in theirs and theirs["seed"] != mine["seed"]:
        diffs.append(f"seed {theirs['seed']} there, seed {mine['seed']} now")
    saved = theirs.get("settings", {})
    for key, value in mine["settings"].items():
        if key in saved and saved[key] != value:
            diffs.append(f"{key} {saved[key]!r} there, {value!r} now")
    return diffs


def _run_all(config: CampaignConfig, runs, seed, out: Path, resume, workers, scheduler, progress):
    """Calibrate the thresholds, then sweep the runs (in this process, on a running Dask
    client, or on a local cluster); returns (thresholds, the sweep's table)."""
    from fjr_pin.studies.cluster import active_client, cluster

    cfg = asdict(config)

    def work(client_given: bool):
        thresholds = _calibrate(config, cfg, seed, out, resume, workers, progress)
        fn = functools.partial(collision_run, config=cfg, thresholds=thresholds)
        table = fp.sweep(
            fn,
            [{"run": i, "seed": seed} for i in range(runs)],
            workers=workers,
            scheduler=None if client_given else scheduler,
            store=out / "store",
            resume=resume,
            progress=progress,
            errors="record",
            version=f"{VERSION}-{config.key()}",
            desc="campaign collision",
        )
        return thresholds, table

    serial = workers == 1 or (workers is None and runs == 1 and scheduler is None)
    if serial or active_client() is not None:
        return work(active_client() is not None and not serial)
    with cluster(workers, scheduler=scheduler):
        return work(True)


def _write_results(config, seed, thresholds, table, out: Path, plots: bool, elapsed: float):
    """runs.parquet, the figures and summary.json in ``out``; returns the summary."""
    from fjr_pin.data.files import atomic_open, write_json

    long = long_table(table)
    with atomic_open(out / "runs.parquet", "wb") as fh:
        long.to_parquet(fh, index=False)
    summary = summarize(long, config)
    summary.update(
        computed_runs=int(table.attrs["computed"]),
        reused_runs=int(table.attrs["reused"]),
        workers_lost=int(table.attrs.get("workers_lost", 0)),
        elapsed_s=round(elapsed, 3),
        seed=seed,
        settings=asdict(config),
        joints=joint_summary(config),
        thresholds={v: list(map(float, thresholds[v])) for v in VARIANTS},
        threshold_scales=list(THRESHOLD_SCALES),
        default_threshold_scale=DEFAULT_SCALE,
        files={"runs": "runs.parquet", "store": "store/"},
    )
    if plots:
        summary["files"].update(write_plots(long, summary, out))
    summary["notes"] = _notes(summary)
    write_json(out / "summary.json", summary)
    return summary


def _calibrate(config, cfg, seed, out: Path, resume: bool, workers, progress) -> dict:
    """Base thresholds per variant: margin × the peak contact-free residual per joint
    over the calibration runs (their seeds are disjoint from the campaign's runs)."""
    path = out / "calibration.json"
    key = f"{VERSION}-{config.key()}-{seed}"
    if resume and path.exists():
        saved = json.loads(path.read_text())
        if saved.get("key") == key:
            return saved["thresholds"]
    fn = functools.partial(calibration_run, config=cfg)
    # seeds [seed, 10**9 + j]: far from the runs' [seed, i]
    pts = [{"run": 10**9 + j, "seed": seed} for j in range(config.calibration_runs)]
    table = fp.sweep(fn, pts, workers=workers, progress=False, desc="calibration")
    thresholds = {}
    for v in VARIANTS:
        peaks = np.vstack([np.asarray(x, dtype=float) for x in table[f"{v}.peak"]])
        thresholds[v] = np.maximum(config.margin * peaks.max(axis=0), THRESHOLD_FLOOR).tolist()
    from fjr_pin.data.files import write_json

    write_json(path, {"key": key, "thresholds": thresholds})
    return thresholds


def long_table(table):
    """The sweep's one-row-per-run table as one row per run and variant."""
    import pandas as pd

    base = [c for c in table.columns if "." not in c]
    frames = []
    for v in VARIANTS:
        cols = {c: c.split(".", 1)[1] for c in table.columns if c.startswith(f"{v}.")}
        part = table[base + list(cols)].rename(columns=cols)
        part.insert(base.index("key") + 1 if "key" in base else 0, "variant", v)
        frames.append(part)
    long = pd.concat(frames, ignore_index=True)
    order = {v: i for i, v in enumerate(VARIANTS)}
    long = long.sort_values(
        ["run", "variant"], key=lambda s: s.map(order) if s.name == "variant" else s
    )
    return long.reset_index(drop=True)


# ---------------------------------------------------------------------- metrics
def _per_scale(series) -> np.ndarray:
    """A column of per-scale lists as a (rows, scales) float array."""
    if len(series) == 0:
        return np.zeros((0, len(THRESHOLD_SCALES)))
    return np.vstack([np.asarray(x, dtype=float) for x in series])


def variant_metrics(rows, scale_index: int, window_s: float = DETECTION_WINDOW_S) -> dict:
    """The metrics of one variant at threshold scale ``THRESHOLD_SCALES[scale_index]``,
    from its rows of runs.parquet (ok runs only)."""
    contact = rows[rows["contact"].astype(bool)]
    free_time_h = float(rows["contact_free_s"].sum()) / 3600.0
    alarms = _per_scale(rows["false_alarms"])[:, scale_index].sum() if len(rows) else 0.0
    delay = _per_scale(contact["delay_s"])[:, scale_index]
    iso = _per_scale(contact["isolated_joint"])[:, scale_index]
    detected = np.isfinite(delay) & (delay <= window_s + 1e-12)
    any_detect = np.isfinite(delay)
    right = iso[detected] == contact["joint"].to_numpy(dtype=float)[detected]
    s = THRESHOLD_SCALES[scale_index]
    known = "ideal_peak_window" in contact and "ideal_peak_own" in contact

    def seen(col):  # a table of an older version has no ideal_* columns
        return contact[col].to_numpy(dtype=float) > s if known else np.zeros(len(contact), bool)

    visible, own = seen("ideal_peak_window"), seen("ideal_peak_own")
    force = contact["force_rel_error"].to_numpy(dtype=float)
    force = force[np.isfinite(force)]
    return {
        "runs": int(len(rows)),
        "contact_runs": int(len(contact)),
        "contact_free_runs": int(len(rows) - len(contact)),
        "detection_rate": float(detected.mean()) if len(contact) else None,
        "false_alarm_rate_per_hour": float(alarms / free_time_h) if free_time_h > 0 else None,
        "detection_delay_median_s": float(np.median(delay[any_detect]))
        if any_detect.any()
        else None,
        "detection_delay_p95_s": float(np.percentile(delay[any_detect], 95))
        if any_detect.any()
        else None,
        "isolation_accuracy": float(right.mean()) if detected.any() else None,
        # counted apart: what the contact leaves under the thresholds (ideal_statistics)
        "detectable_share": float(visible.mean()) if known and len(contact) else None,
        "detection_rate_detectable": float(detected[visible].mean())
        if known and visible.any()
        else None,
        "isolable_share": float(own[detected].mean()) if known and detected.any() else None,
        "isolation_accuracy_isolable": float(right[own[detected]].mean())
        if known and (own & detected).any()
        else None,
        "force_rel_error_median": float(np.median(force)) if len(force) else None,
    }


def roc_curve(rows, window_s: float = DETECTION_WINDOW_S) -> dict:
    """Per threshold scale: detection rate, false alarms per hour, and the share of
    contact-free runs with at least one alarm (the false-positive rate of the AUC)."""
    contact = rows[rows["contact"].astype(bool)]
    free = rows[~rows["contact"].astype(bool)]
    delay = _per_scale(contact["delay_s"])
    detected = np.isfinite(delay) & (delay <= window_s + 1e-12)
    alarms = _per_scale(rows["false_alarms"])
    hours = float(rows["contact_free_s"].sum()) / 3600.0
    fpr = (_per_scale(free["false_alarms"]) > 0).mean(axis=0) if len(free) else None
    return {
        "scales": list(THRESHOLD_SCALES),
        "detection_rate": detected.mean(axis=0).tolist() if len(contact) else None,
        "false_alarm_rate_per_hour": (alarms.sum(axis=0) / hours).tolist() if hours > 0 else None,
        "false_positive_rate": None if fpr is None else fpr.tolist(),
    }


def auc(roc: dict) -> float | None:
    """Area under detection rate vs false-positive rate (share of contact-free runs
    with an alarm) over the threshold scales, closed at (0, 0) and (1, 1)."""
    if roc["detection_rate"] is None or roc["false_positive_rate"] is None:
        return None
    x = np.concatenate([[1.0], roc["false_positive_rate"], [0.0]])
    y = np.concatenate([[1.0], roc["detection_rate"], [0.0]])
    order = np.lexsort((y, x))
    return float(np.trapezoid(y[order], x[order]))


def summarize(long, config: CampaignConfig) -> dict:
    """summary.json's metrics from runs.parquet's table (one row per run and variant)."""
    k = THRESHOLD_SCALES.index(DEFAULT_SCALE)
    ok = long[long["status"] == "ok"]
    variants = {}
    rocs = {}
    for v in VARIANTS:
        rows = ok[ok["variant"] == v]
        m = variant_metrics(rows, k)
        rocs[v] = roc_curve(rows)
        m["auc"] = auc(rocs[v])
        variants[v] = m
    n_runs = int(long["run"].nunique())
    failed = int(long[long["status"] != "ok"]["run"].nunique())
    top = dict(variants["link"])
    top["runs"] = n_runs
    return {
        "campaign": "collision",
        **top,
        "failed_runs": failed,
        "variants": variants,
        "roc": rocs,
        "detection_window_s": DETECTION_WINDOW_S,
        "units": {
            "detection_rate": "",
            "false_alarm_rate_per_hour": "1/h",
            "detection_delay_median_s": "s",
            "detection_delay_p95_s": "s",
            "isolation_accuracy": "",
            "detectable_share": "",
            "detection_rate_detectable": "",
            "isolable_share": "",
            "isolation_accuracy_isolable": "",
            "force_rel_error_median": "",
            "auc": "",
        },
    }


def _notes(s: dict) -> list[str]:
    v = s["variants"]

    def pct(x):
        return "n/a" if x is None else f"{100 * x:.3g} %"

    def rate(x):
        return "n/a" if x is None else f"{x:.3g}/h"

    lines = [
        f"{s['runs']} runs ({v['link']['contact_runs']} with a contact), "
        f"{s['computed_runs']} computed now, {s['reused_runs']} reused from the store"
        + (f", {s['failed_runs']} failed (see runs.parquet)" if s["failed_runs"] else "")
        + _lost_note(s.get("workers_lost", 0)),
        "detection_rate = contact runs whose first threshold crossing after the onset "
        f"comes within {1e3 * DETECTION_WINDOW_S:g} ms; false_alarm_rate_per_hour = alarms "
        "during contact-free time (contact-free runs, and before the onset) per hour of it; "
        "delays over every contact run detected after its onset; auc over the threshold "
        "scales, detection rate against the share of contact-free runs with an alarm",
        "thresholds = margin x the peak contact-free residual of the calibration runs "
        "(nominal friction); the plant's friction differs from it by the drawn mismatch",
        "sensor noise is added to the recorded measurements the (passive) observers see; "
        "the controller ran on ideal sensors (sims/campaigns.py docstring)",
        "counted apart: a contact is detectable when its noise-free residual "
        "K_O/(s+K_O) tau_ext crosses some threshold within the detection window, "
        "isolable when it crosses the threshold of the contact's own joint (else no "
        "threshold rule can isolate it: it looks like a contact one link in); "
        "detection_rate_detectable and isolation_accuracy_isolable are over those",
    ]
    for name in VARIANTS:
        m = v[name]
        lines.append(
            f"{name} ({VARIANT_LABELS[name]}): detection {pct(m['detection_rate'])}, "
            f"false alarms {rate(m['false_alarm_rate_per_hour'])}, isolation "
            f"{pct(m['isolation_accuracy'])} ({pct(m.get('isolation_accuracy_isolable'))} of "
            f"the {pct(m.get('isolable_share'))} isolable; detection "
            f"{pct(m.get('detection_rate_detectable'))} of the "
            f"{pct(m.get('detectable_share'))} detectable), AUC "
            + ("n/a" if m["auc"] is None else f"{m['auc']:.3g}")
        )
    return lines


def _lost_note(lost: int) -> str:
    """The notes' words for Dask workers lost during the campaign ('' for none)."""
    if not lost:
        return ""
    return (
        f"; {lost} Dask worker{'s were' if lost > 1 else ' was'} lost (killed or crashed): "
        "their runs were computed again on the others, each stored once"
    )


# ---------------------------------------------------------------------- plots
#: The colour of each residual variant in the figures.
COLORS = {"link": "tab:blue", "motor": "tab:red", "motor_comp": "tab:orange"}


def write_plots(long, summary: dict, out: Path) -> dict:
    """roc.png, delay_hist.png, isolation.png in ``out``; returns their names."""
    from fjr_pin.viz.plots import save_figure

    ok = long[long["status"] == "ok"]
    k = THRESHOLD_SCALES.index(DEFAULT_SCALE)
    files = {}
    for name, draw in (("roc", _roc_figure), ("delay_hist", _delay_figure),
                       ("isolation", _isolation_figure)):  # fmt: skip
        save_figure(draw(ok, summary, k), out / f"{name}.png")
        files[name] = f"{name}.png"
    return files


def _figure(figsize):
    """A figure and its one axes, without pyplot (a notebook's backend is left alone)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    return fig, fig.subplots()


def _roc_figure(ok, summary: dict, k: int):
    """Detection rate against false alarms per hour, per variant, over the threshold scales."""
    fig, ax = _figure((6.4, 4.6))
    drawn = [v for v in VARIANTS if summary["roc"][v]["detection_rate"] is not None
             and summary["roc"][v]["false_alarm_rate_per_hour"] is not None]  # fmt: skip
    floor = None
    for v in drawn:
        far = np.asarray(summary["roc"][v]["false_alarm_rate_per_hour"])
        positive = far[far > 0]
        floor = positive.min() / 3 if len(positive) and floor is None else floor
    floor = floor or 1.0
    for v in drawn:
        roc = summary["roc"][v]
        far = np.maximum(np.asarray(roc["false_alarm_rate_per_hour"]), floor)
        det = np.asarray(roc["detection_rate"])
        auc_v = summary["variants"][v]["auc"]
        label = f"{VARIANT_LABELS[v]}" + ("" if auc_v is None else f", AUC {auc_v:.3f}")
        # below the scale of most alarms the alarms merge into one per run (the
        # threshold is under the contact-free level): drawn dotted
        top = int(np.argmax(far))
        ax.plot(far[top:], 100 * det[top:], "-", color=COLORS[v], lw=1.6, label=label)
        ax.plot(far[: top + 1], 100 * det[: top + 1], ":", color=COLORS[v], lw=1.0)
        ax.plot(far[k], 100 * det[k], "o", color=COLORS[v], ms=7, mec="k")
    ax.plot([], [], "o", color="0.6", mec="k", label="default threshold (scale 1)")
    ax.plot([], [], ":", color="0.4", label="lower thresholds: alarms merge")
    ax.set_xscale("log")
    ax.set_xlabel(f"false alarms per hour of contact-free motion (0 drawn at {floor:.2g})")
    ax.set_ylabel(f"contacts detected within {1e3 * DETECTION_WINDOW_S:g} ms [%]")
    ax.set_ylim(-2, 102)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(
        f"ROC of collision detection, {summary['runs']} runs "
        f"({summary['settings']['robot']}); threshold scale "
        f"{THRESHOLD_SCALES[0]:g}-{THRESHOLD_SCALES[-1]:g}",
        fontsize=10,
    )
    ax.legend(fontsize=8, loc="lower right")
    return fig


def _delay_figure(ok, summary: dict, k: int):
    """Histogram of the detection delays at the default threshold, per variant."""
    fig, ax = _figure((6.4, 4.0))
    all_delays = []
    for v in VARIANTS:
        rows = ok[(ok["variant"] == v) & ok["contact"].astype(bool)]
        d = _per_scale(rows["delay_s"])[:, k] if len(rows) else np.zeros(0)
        all_delays.append(d[np.isfinite(d)])
    finite = np.concatenate(all_delays) if all_delays else np.zeros(0)
    top = max(0.1, float(np.percentile(finite, 98))) if len(finite) else 0.1
    bins = np.linspace(0, 1e3 * top, 40)
    for v, d in zip(VARIANTS, all_delays, strict=True):
        ax.hist(
            1e3 * np.minimum(d, top), bins=bins, histtype="step", lw=1.6, color=COLORS[v],
            label=f"{VARIANT_LABELS[v]} ({len(d)} detected)",
        )  # fmt: skip
    ax.axvline(1e3 * DETECTION_WINDOW_S, color="k", ls="--", lw=1, label="detection window")
    ax.set_xlabel("delay from contact onset to first threshold crossing [ms] (last bin: ≥)")
    ax.set_ylabel("contact runs")
    ax.set_title("Detection delay at the default threshold", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _isolation_figure(ok, summary: dict, k: int):
    """Confusion matrix of the isolated link (link-side residual, default threshold)."""
    arm, links, *_ = _arm_setup(summary["settings"]["robot"])
    rows = ok[(ok["variant"] == "link") & ok["contact"].astype(bool)]
    n = len(links)
    cm = np.zeros((n, n + 1), dtype=int)  # last column: not detected in the window
    if len(rows):
        delay = _per_scale(rows["delay_s"])[:, k]
        iso = _per_scale(rows["isolated_joint"])[:, k]
        for j, d, i in zip(rows["joint"].to_numpy(), delay, iso, strict=True):
            detected = np.isfinite(d) and d <= DETECTION_WINDOW_S + 1e-12
            cm[int(j), int(i) if detected and i >= 0 else n] += 1
    fig, ax = _figure((1.0 * n + 2.6, 0.8 * n + 1.8))
    share = cm / np.maximum(cm.sum(axis=1, keepdims=True), 1)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1, aspect="auto")
    for a in range(n):
        for b in range(n + 1):
            if cm[a, b]:
                ax.text(b, a, str(cm[a, b]), ha="center", va="center", fontsize=8,
                        color="white" if share[a, b] > 0.6 else "black")  # fmt: skip
    ax.set_xticks(range(n + 1), [*links, "missed"], rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(n), links, fontsize=8)
    ax.set_xlabel("isolated link")
    ax.set_ylabel("true contact link")
    m = summary["variants"]["link"]
    acc, own, share = (m.get(k) for k in
                       ("isolation_accuracy", "isolation_accuracy_isolable", "isolable_share"))  # fmt: skip
    apart = (
        ""
        if own is None or share is None
        else f"\n{100 * own:.1f} % of the {100 * share:.1f} % isolable (own joint over its threshold)"
    )
    ax.set_title(
        "Isolation (link-side residual, default threshold)"
        + ("" if acc is None else f": {100 * acc:.1f} % right{apart}"),
        fontsize=10,
    )
    return fig
