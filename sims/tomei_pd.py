"""tomei-pd: elastic-joint regulation with motor PD + gravity compensation (report eq. 22).

Tomei's controller τ_m = K_p(θ_d − θ) − K_d θ̇ + g(q_d), θ_d = q_d + K⁻¹g(q_d), drives
the links of a flexible-joint arm to q_d exactly. The plain motor PD that sets
θ_d = q_d ignores the spring deflection that holds the links against gravity and
stops short by about K⁻¹g(q_d) (exactly: the root of g(q) = K(θ − q),
K_p(q_d − θ) + g(q_d) = K(θ − q)).
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import fsolve

import fjr_pin as fp

from ._common import (
    ScenarioOutput,
    clipped_target,
    final_error,
    kp_for_stability,
    motor_pd_stability_margin,
    stable_substeps,
)

NAME = "tomei-pd"
SUMMARY = "elastic-joint regulation: Tomei's motor PD (eq. 22) against plain motor PD"


def run(
    robot: str = "panda",
    t_final: float = 4.0,
    stiffness: float = 1e4,
    motor_inertia: float = 0.5,
    kp: float = 300.0,
    kd: float = 30.0,
    offset: float = 0.3,
    dt: float = 1e-3,
    progress: bool = False,
) -> ScenarioOutput:
    """Regulate ``robot`` from its home pose to home + ``offset`` on every joint.

    Parameters
    ----------
    robot : str
        A name from :func:`fjr_pin.available_robots` or a URDF path.
    t_final : float
        Duration of each run [s].
    stiffness : float
        Joint stiffness K [N·m/rad].
    motor_inertia : float
        Motor inertia B [kg·m²].
    kp, kd : float
        Motor PD gains [N·m/rad], [N·m·s/rad].
    offset : float
        Target q_d = home + offset, clipped into the joint limits [rad].
    dt : float
        Control period [s].
    """
    arm = fp.RobotArm.load(robot)
    plant = fp.FlexibleJointPlant(arm, fp.FlexibleJoints(stiffness, motor_inertia))
    q0 = arm.home()
    q_des = clipped_target(arm, offset)
    # light links on stiff springs (e.g. the double pendulum) need fast-integrator substeps
    substeps = stable_substeps(plant, plant.initial_state(q0=q0), dt)
    results = {}
    for variant, ff in (("tomei", "tomei"), ("plain", "gravity")):
        ctl = fp.MotorPD(kp=kp, kd=kd, q_des=q_des, feedforward=ff)
        results[variant] = fp.simulate(
            plant, ctl, t_final, dt, q0=q0, substeps=substeps, progress=progress
        )

    K = plant.K

    def equilibrium(v):  # plain PD: unknowns (q, θ)
        q, th = v[: arm.nv], v[arm.nv :]
        spring = K * (th - q)
        return np.concatenate(
            [arm.gravity_torque(q) - spring, kp * (q_des - th) + arm.gravity_torque(q_des) - spring]
        )

    sol = fsolve(equilibrium, np.concatenate([q_des, q_des]), xtol=1e-10)
    predicted = float(np.linalg.norm(sol[: arm.nv] - q_des))
    metrics = {
        "final_error_motor_pd": final_error(results["tomei"], q_des),
        "final_error_plain_pd": final_error(results["plain"], q_des),
        "predicted_plain_offset": predicted,
        "first_order_offset": float(np.linalg.norm(arm.gravity_torque(q_des) / K)),
        "target_stability_margin": motor_pd_stability_margin(arm, q_des, K, kp),
    }
    units = {k: "rad" for k in metrics}
    units["target_stability_margin"] = "N*m/rad"
    params = dict(
        robot=arm.name,
        t_final=t_final,
        stiffness=stiffness,
        motor_inertia=motor_inertia,
        kp=kp,
        kd=kd,
        offset=offset,
        dt=dt,
        substeps=substeps,
        q0=q0.tolist(),
        q_des=q_des.tolist(),
    )
    notes = [
        "final errors are ||q - q_d|| at t_final [rad]",
        "predicted_plain_offset solves the plain-PD equilibrium exactly; first_order_offset "
        "is ||K^-1 g(q_d)||; target_stability_margin = min eig(dg/dq + (K^-1 + K_p^-1)^-1) "
        "at q_d [N*m/rad] (> 0: q_d is a stable rest point of eq. 22)",
        *_result_notes(metrics, arm, q_des, K, kp),
    ]

    def plot(out, folder):
        from fjr_pin import plots

        return [
            plots.joint_errors(
                {
                    "Tomei motor PD (eq. 22)": out.results["tomei"],
                    "plain motor PD (θ_d = q_d)": out.results["plain"],
                },
                q_des,
                folder / "joint_errors.png",
                title=f"{arm.name}: link error under motor PD, K = {stiffness:g} N·m/rad",
                log=True,
            )
        ]

    return ScenarioOutput(
        NAME, results, metrics, params, arm, "tomei", plot=plot, notes=notes, units=units
    )


def _result_notes(m: dict, arm, q_des, K, kp) -> list[str]:
    """What this run shows, from its metrics (warnings where it does not behave)."""
    notes = []
    margin = m["target_stability_margin"]
    if margin <= 0:
        need = kp_for_stability(arm, q_des, K, kp)
        notes.append(
            f"WARNING: q_d is not a stable rest point with kp = {kp:g} (margin {margin:.3g} "
            "N*m/rad < 0: the gravity stiffness beats the spring and the PD in series)"
            + (f"; raise --kp to about {need:.3g}" if np.isfinite(need) else "; stiffer joints")
        )
    e_t, e_p, pred = (
        m["final_error_motor_pd"],
        m["final_error_plain_pd"],
        m["predicted_plain_offset"],
    )
    if e_t < 0.1 * max(pred, 1e-12) or e_t < 1e-6:
        notes.append(
            f"Tomei's PD regulates: error {e_t:.2g} rad at t_final, against {e_p:.3g} rad for the "
            f"plain motor PD (its exact equilibrium predicts {pred:.3g} rad)"
        )
    else:
        notes.append(
            f"WARNING: Tomei's PD has not regulated here ({e_t:.3g} rad at t_final, not << the "
            f"plain PD's predicted offset {pred:.3g} rad): a longer --t-final, more --kd, or a "
            "larger --kp"
        )
    if pred > 0 and abs(e_p - pred) > 0.1 * pred:
        notes.append(
            f"WARNING: the plain PD ended {e_p:.3g} rad from q_d, not at its predicted "
            f"equilibrium offset {pred:.3g} rad: it has not settled (or settled elsewhere)"
        )
    return notes
