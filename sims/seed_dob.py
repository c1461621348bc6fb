"""seed-dob: the report's experiment (its sec. VI) done right, with and without a DOB.

A rigid planar 2R arm in a vertical plane (the report's point masses, DESIGN.md),
LuGre friction in every joint, joint PD with exact gravity compensation (Kp = 50,
Kd = 5) from q0 = (0.7854, −π/2) to q_d = (0.2, 0) rad, 20 s at 1 ms; once with the
PD alone (with the DOB only estimating, ``mode="estimate"``: it applies nothing, so
the arm moves exactly as under the PD alone, and its d̂ shows the friction that holds
the stuck arm) and once with a model-based disturbance observer (report eqs. 1-8) in
momentum form on the link side, so no acceleration is needed (on another
robot, ``--robot``, q0 and q_d default to its home pose and home + 0.3 rad, and the
other defaults are derived from it, see :func:`defaults`):

    r_k = (p_k − p_{k−1})/h − τ_{k−1} − (n_{k−1} + n_k)/2,  n = Cᵀq̇ − g,  d̂ = Q r,

and the loop applies τ = τ_PD+g − d̂. The DOB sees only the measured q, q̇, the torque
it applied and the arm model; never the simulated friction.

Physics. With friction opposing motion the PD arm comes to rest where the PD torque
is balanced by static friction: at rest M q̈ = 0, C q̇ = 0 and gravity is cancelled, so
K_p (q_d − q) = −τ_f joint by joint with |τ_f| <= F_s: |q_i − q_d,i| <= F_s/K_p
(0.03 rad here), generally nonzero. The DOB's Q(0) = 1 acts as integral action on
whatever constant friction holds the arm, and drives q to q_d.

Q-filter: a 1st-order LPF 1/(τs + 1) with τ = 0.01 s by default. Why: the inner DOB
loop must be faster than the PD loop it serves (PD modes √(K_p/M) ≈ 4.7 and 13.6
rad/s here; 1/τ = 100 rad/s is 7× the faster one), and τ must stay well above the
control period (τ = 10 h keeps the discrete Q and the one-sample measurement lag
of the momentum residual far from the Nyquist rate, which matters once the model
or the sensors are not exact). In this exact-model, noise-free setting every τ from
1e-4 to 0.2 s reaches < 1e-7 rad, so τ is a robustness choice, not a tuning knob for
the result.
"""

from __future__ import annotations

import numpy as np

import fjr_pin as fp
from fjr_pin.errors import ParameterError
from fjr_pin.physics.friction import LuGre
from fjr_pin.validation import joint_vector
from observers import DisturbanceObserver, LowPassFilter

from ._common import (
    AUTO,
    ScenarioOutput,
    as_param,
    choose_values,
    chosen,
    clipped_target,
    decay_time,
    error_timeline,
    final_error,
    given_only,
    link_inertias,
    nice_duration,
    peak_to_peak,
    rigid_pd_gains,
    rigid_pd_poles,
    settling_time,
)

NAME = "seed-dob"
SUMMARY = "the report's 2R + LuGre experiment done right: PD+g sticks, a model-based DOB fixes it"

#: Settling tolerance of ``settling_time_with_dob`` [rad].
SETTLE_TOL = 1e-3
#: The report's start and target on its planar 2R arm [rad].
REPORT_Q0 = (0.7854, -np.pi / 2)
REPORT_Q_DES = (0.2, 0.0)
#: Target offset from the home pose on other robots [rad].
TARGET_OFFSET = 0.3
#: The report's numbers (planar_2r): PD gains, LuGre, duration.
REPORT = dict(t_final=20.0, kp=50.0, kd=5.0, sigma0=100.0, sigma1=10.0, sigma2=0.4, fc=1.0, fs=1.5)
#: Other arms: PD bandwidth [rad/s] and damping ratio on each joint's M_ii(q_d).
BANDWIDTH = 10.0
ZETA = 0.7
#: Other arms: the default duration is the 2 s window of the at-rest checks plus the
#: time the slowest PD mode needs to decay by this factor [-].
DECAY_RATIO = 1e4


def defaults(arm, q_des, given_values: dict) -> tuple[dict, str]:
    """Every option of :func:`run` chosen from the arm that ``given_values`` leaves AUTO.

    On the report's planar_2r: the report's numbers (:data:`REPORT`). On any other arm:
    K_p,i = M_ii ω², K_d,i = 2 ζ M_ii ω (ω = 10 rad/s, ζ = 0.7, M at q_d), and the
    report's LuGre scaled joint by joint by K_p,i/(50 N·m/rad), so that F_s/K_p = 0.03
    rad and every friction-to-PD ratio is the report's; t_final = 2 s + the time the
    slowest PD mode needs to decay by 1e4. Returns (values, note).
    """
    report = arm.name == "planar_2r" and arm.nv == 2
    v = given_only(given_values)
    if report:
        out = {**REPORT, **v}
        return out, "defaults: the report's numbers (its planar 2R arm)"
    m = link_inertias(arm, q_des)
    kp0, kd0 = rigid_pd_gains(m, BANDWIDTH, ZETA)
    kp, kd = chosen(v.get("kp"), kp0, m.shape, "kp"), chosen(v.get("kd"), kd0, m.shape, "kd")
    scale = kp / REPORT["kp"]
    out = {k: v.get(k, REPORT[k] * scale) for k in ("sigma0", "sigma1", "sigma2", "fc", "fs")}
    out.update(kp=kp, kd=kd)
    t_decay = decay_time(rigid_pd_poles(arm, q_des, kp, kd), DECAY_RATIO)
    out["t_final"] = v.get("t_final", nice_duration(2.0 + 1.5 * t_decay, 3.0, 40.0))
    note = (
        f"defaults from {arm.name} at q_d: PD K_p,i = M_ii w^2, K_d,i = 2 zeta M_ii w "
        f"(w = {BANDWIDTH:g} rad/s, zeta = {ZETA:g}); LuGre = the report's (sigma0 100, "
        "sigma1 10, sigma2 0.4, Fc 1, Fs 1.5 at K_p = 50) x K_p,i/50, so F_s/K_p = 0.03 rad "
        f"on every joint; t_final = 2 s + 1.5 x {t_decay:.3g} s (slowest PD mode / 1e4); "
        "options given explicitly are used as given"
    )
    return out, note


UNITS = {
    "final_error_without_dob": "rad",
    "final_error_with_dob": "rad",
    "settling_time_with_dob": "s",
    "oscillation_pp_with_dob": "rad",
    "oscillation_pp_without_dob": "rad",
    "max_joint_error_without_dob": "rad",
    "stiction_bound_fs_over_kp": "rad",
    "final_speed_with_dob": "rad/s",
    "dob_estimate_error_final": "N*m",
    "pd_damping_ratio_min": "",
}


def run(
    robot: str = "planar_2r",
    t_final: float = AUTO,
    kp: float = AUTO,
    kd: float = AUTO,
    q0: tuple = (),
    q_des: tuple = (),
    sigma0: float = AUTO,
    sigma1: float = AUTO,
    sigma2: float = AUTO,
    fc: float = AUTO,
    fs: float = AUTO,
    vs: float = 0.001,
    dob_tau: float = 0.01,
    mass_scale: float = 1.0,
    dt: float = 1e-3,
    progress: bool = False,
) -> ScenarioOutput:
    """Run the report's experiment without and with a momentum-form DOB.

    Parameters
    ----------
    robot : str
        Arm name or URDF path (default the report's planar 2R arm); q0 and q_des,
        if given, must have one value per joint.
    t_final : float
        Duration of each run [s]; default 20 s on planar_2r, else 2 s + the time
        the slowest PD mode needs to decay by 1e4.
    kp, kd : float
        Joint PD gains, every joint [N·m/rad], [N·m·s/rad]; default the report's 50
        and 5 on planar_2r, else M_ii ω² and 2 ζ M_ii ω (ω = 10 rad/s, ζ = 0.7).
    q0 : tuple of float
        Initial configuration [rad] (at rest); empty = chosen from the robot: the
        report's (0.7854, −π/2) on planar_2r, else the robot's home pose.
    q_des : tuple of float
        Target joint angles [rad]; empty = chosen from the robot: the report's (0.2, 0)
        on planar_2r, else home + :data:`TARGET_OFFSET` on every joint, clipped inside
        the joint limits.
    sigma0, sigma1, sigma2 : float
        LuGre bristle stiffness [N·m/rad], bristle damping [N·m·s/rad], viscous
        coefficient [N·m·s/rad], every joint; default the report's 100, 10, 0.4 (× K_p,i/50
        on another arm).
    fc, fs : float
        Coulomb and static friction levels [N·m] (fs >= fc); default the report's 1 and
        1.5 (× K_p,i/50 on another arm).
    vs : float
        Stribeck velocity [rad/s].
    dob_tau : float
        Time constant τ of the DOB's Q = 1/(τs + 1) [s] (see the module doc).
    mass_scale : float
        Nominal model = the arm with every mass and inertia × this [-] (1 = exact;
        e.g. 0.8 shows a 20 % model error). The DOB makes the arm behave like this
        nominal model, so the PD's gravity compensation uses it too (compensating
        the true g on top of it would leave K_p e = (1 − s) g).
    dt : float
        Control period [s].
    progress : bool
        Progress bars.
    """
    arm = fp.RobotArm.load(robot)
    q0v, qd = _start_and_target(arm, q0, q_des)
    options = dict(t_final=t_final, kp=kp, kd=kd, sigma0=sigma0, sigma1=sigma1, sigma2=sigma2,
                   fc=fc, fs=fs)  # fmt: skip
    fixed = dict(vs=vs, dob_tau=dob_tau, mass_scale=mass_scale, dt=dt)
    c, how = choose_values(defaults, arm, qd, options, fixed)
    results = _simulate(arm, q0v, qd, c, progress)
    metrics, zeta = _metrics(arm, qd, c, results)
    bound = metrics["stiction_bound_fs_over_kp"]
    notes = [how, *_notes(metrics, results["without_dob"], bound, zeta, c["kd"])]

    def plot(out, folder):
        return _plot(out, folder, arm, qd, bound)

    return ScenarioOutput(
        NAME, results, metrics, _params(arm, q0v, qd, c), arm, "with_dob", plot=plot, notes=notes,
        units={k: UNITS[k] for k in metrics},
        timeline=error_timeline({"with DOB": "with_dob", "PD + g only": "without_dob"}, qd),
    )  # fmt: skip


def _params(arm, q0, qd, c: dict) -> dict:
    """The values used (summary.json ``parameters``)."""
    return dict(
        robot=arm.name,
        t_final=c["t_final"],
        kp=as_param(c["kp"]),
        kd=as_param(c["kd"]),
        q0=q0.tolist(),
        q_des=qd.tolist(),
        lugre={
            **{k: as_param(c[k]) for k in ("sigma0", "sigma1", "sigma2", "fc", "fs")},
            "vs": c["vs"],
        },
        dob=dict(
            q_filter=f"LPF 1/({c['dob_tau']:g} s + 1)", side="link", mass_scale=c["mass_scale"]
        ),
        dt=c["dt"],
        settle_tol=SETTLE_TOL,
    )


def _simulate(arm, q0, qd, c: dict, progress: bool) -> dict:
    """The PD + g run and the PD + g + DOB run.

    The PD + g run carries the same DOB in ``mode="estimate"``: it estimates (recorded
    as ``dob.d_hat``, what holds the stuck arm) and applies nothing, so the arm moves
    bit for bit as under the PD alone, and the two runs differ only in whether d̂ is
    applied. (Both runs then have the same compiled kernels: a cold first run compiles
    them once.)
    """
    friction = LuGre(**{k: c[k] for k in ("sigma0", "sigma1", "sigma2", "fc", "fs", "vs")})
    plant = fp.RigidPlant(arm, friction)
    kp, kd, scale, dt = c["kp"], c["kd"], c["mass_scale"], c["dt"]
    ctl = fp.JointPDGravity(kp, kd, qd) if scale == 1.0 else _NominalGravityPD(kp, kd, qd, scale)

    def dob(mode):
        q_filter = LowPassFilter(c["dob_tau"], dt, arm.nv)
        return DisturbanceObserver(dt, q_filter, mass_scale=scale, mode=mode)

    def run(mode):
        return fp.simulate(
            plant, ctl, c["t_final"], dt, q0=q0, observers=[dob(mode)], progress=progress
        )

    return {"without_dob": run("estimate"), "with_dob": run("compensate")}


def _metrics(arm, qd, c: dict, results: dict) -> tuple[dict, np.ndarray]:
    """The metrics, and the PD damping ratio of each joint at q_d."""
    without, with_dob = results["without_dob"], results["with_dob"]
    kp, kd = np.asarray(c["kp"], float), np.asarray(c["kd"], float)
    zeta = kd / (2.0 * np.sqrt(kp * np.diag(arm.mass_matrix(qd))))
    metrics = {
        "final_error_without_dob": final_error(without, qd),
        "final_error_with_dob": final_error(with_dob, qd),
        "settling_time_with_dob": settling_time(with_dob, qd, SETTLE_TOL),
        "oscillation_pp_with_dob": peak_to_peak(with_dob, 2.0),
        "oscillation_pp_without_dob": peak_to_peak(without, 2.0),
        "max_joint_error_without_dob": float(np.abs(without.q[-1] - qd).max()),
        "stiction_bound_fs_over_kp": float(np.max(np.asarray(c["fs"]) / kp)),
        "final_speed_with_dob": float(np.linalg.norm(with_dob.dq[-1])),
        "dob_estimate_error_final": float(
            np.linalg.norm(with_dob["dob.d_hat"][-1] - with_dob.tau_f[-1])
        ),
        "pd_damping_ratio_min": float(zeta.min()),
    }
    return metrics, zeta


def _plot(out, folder, arm, qd, bound: float) -> list:
    """joint_errors.png, dob_estimate.png and its zoom on the first 1.5 s."""
    from fjr_pin.viz import plots

    w, d = out.results["without_dob"], out.results["with_dob"]
    paths = [
        plots.joint_errors(
            {"PD + gravity comp.": w, "PD + gravity comp. + DOB": d},
            qd,
            folder / "joint_errors.png",
            title=f"{arm.name} with LuGre joint friction: |q − q_d| (log)",
            log=True,
            hlines={
                f"stiction bound F_s/K_p = {bound:g} rad": bound,
                f"settling tolerance {SETTLE_TOL:g} rad": SETTLE_TOL,
            },
        )
    ]
    pairs = [("dob.d_hat", "tau_f", "DOB estimate d̂ (from q, q̇, τ only)")]
    for name, what, xlim in (
        ("dob_estimate.png", "whole run", None),
        ("dob_estimate_zoom.png", "first 1.5 s", (0.0, min(1.5, float(d.t[-1])))),
    ):
        paths.append(
            plots.estimate_vs_truth(
                d,
                pairs,
                folder / name,
                title=f"DOB estimate d̂ against the true friction torque τ_f ({what})",
                xlim=xlim,
                truth_label="true friction τ_f (simulated)",
            )
        )
    return paths


def _notes(m: dict, without, bound: float, zeta, kd: float) -> list[str]:
    """Definitions, then what this run shows (from its metrics)."""
    notes = [
        "errors are ||q - q_d|| at t_final [rad]; settling time to 1e-3 rad; "
        "oscillation_pp = peak-to-peak of q over the last 2 s (max over joints) [rad]",
    ]
    err = m["max_joint_error_without_dob"]
    at_rest = (
        float(np.max(np.abs(without.dq[-1]))) < 1e-6 and m["oscillation_pp_without_dob"] < 1e-6
    )
    if at_rest and err <= bound * (1 + 1e-6):
        notes.append(
            "without the DOB the arm sticks: friction opposes motion, so PD+g stops where "
            f"K_p|q_i - q_d,i| = |tau_f,i| <= F_s, i.e. |q_i - q_d,i| <= F_s/K_p = {bound:g} rad "
            f"(here max {err:.3g} rad)"
        )
        held = np.abs(without.tau_f[-2]).max()
        miss = np.abs(without["dob.d_hat"][-1] - without.tau_f[-2]).max()
        notes.append(
            "in that run the same DOB only estimates (mode='estimate': it applies nothing): "
            f"at rest its d-hat is the friction that holds the arm, max |tau_f| {held:.3g} N*m, "
            f"to {miss:.2g} N*m"
        )
    else:
        notes.append(
            f"WARNING: without the DOB the arm is {'at rest' if at_rest else 'still moving'} "
            f"at t_final with a max joint error of {err:.3g} rad (stiction band F_s/K_p = "
            f"{bound:g} rad): {'not' if at_rest else 'not yet'} the stuck equilibrium of the "
            "default run; a longer --t-final or a larger --kd lets it settle"
        )
    e = m["final_error_with_dob"]
    if e <= SETTLE_TOL:
        notes.append(
            f"with the DOB (momentum form, link side, Q = LPF) the error goes to {e:.2g} rad: "
            "Q(0) = 1 cancels the constant friction that holds the arm; the DOB uses only q, "
            "dq, the applied torque and the model, never the simulated friction"
        )
    else:
        notes.append(
            f"WARNING: with the DOB the error is still {e:.3g} rad at t_final (> {SETTLE_TOL:g}):"
            " it has not converged; a longer --t-final, a larger --kd or a nominal model "
            "closer to the arm (--mass-scale) helps"
        )
    ts = m["settling_time_with_dob"]
    if np.isfinite(ts):
        notes.append(
            f"the DOB settles in {ts:.3g} s: it cancels the friction's damping too, so the arm "
            "rings down like the frictionless arm under PD, whose damping ratio "
            f"K_d/(2 sqrt(K_p M_ii)) is as low as {zeta.min():.2f} here"
            + ("; a larger kd settles faster" if zeta.min() < 0.5 else "")
        )
    notes.append(
        "where the report is wrong: its Fig. 3 'oscillation without DOB' comes from friction "
        "added with the wrong sign (it injects energy), and its 'DOB' filters the simulated "
        "friction itself; physically PD+g with friction does not oscillate, it sticks"
    )
    return notes


def _start_and_target(arm, q0, q_des) -> tuple[np.ndarray, np.ndarray]:
    """q0 and q_d [rad]: the given ones, or (empty) the defaults for this robot."""
    report = arm.name == "planar_2r" and arm.nv == 2
    if len(q0) == 0:
        q0 = REPORT_Q0 if report else arm.home()
    if len(q_des) == 0:
        q_des = REPORT_Q_DES if report else clipped_target(arm, TARGET_OFFSET)
    try:
        return _vector(q0, arm, "q0"), _vector(q_des, arm, "q_des")
    except ParameterError as exc:
        raise ParameterError(
            f"{exc} {arm.name} has {arm.nv} joints: pass --q0 and --q-des with {arm.nv} "
            "values each (q0=..., q_des=... in Python), or leave both out to use the "
            "robot's defaults."
        ) from None


class _NominalGravityPD:
    """τ = K_p(q_d − q) − K_d q̇ + s·g(q): PD with the nominal (scaled) gravity model."""

    def __init__(self, kp, kd, q_des, scale):
        self.pd = fp.JointPDGravity(kp, kd, q_des, gravity_compensation=False)
        self.scale = scale

    def reset(self, step):
        self.pd.reset(step)

    def command(self, step):
        return self.pd.command(step) + self.scale * step.terms.g

    def __repr__(self):
        return f"NominalGravityPD({self.pd!r}, gravity x {self.scale})"


def _vector(value, arm, name) -> np.ndarray:
    return joint_vector(np.asarray(value, dtype=float), arm.nv, name, "rad", broadcast=False)
