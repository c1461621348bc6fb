"""Collision reaction on a flexible-joint arm: a detector and five strategies.

The last phase of the collision pipeline (Haddadin, De Luca, Albu-Schäffer, "Robot
Collisions: A Survey on Detection, Isolation, and Identification", IEEE T-RO
33(6):1292–1312, 2017). A reaction wraps a nominal controller
(:class:`~fjr_pin.control.controllers.MotorPD` or
:class:`~fjr_pin.control.controllers.JointPDGravity`): until its
:class:`CollisionDetector` triggers, the nominal law runs; from then on, the
strategy's law. The five strategies are those of De Luca, Albu-Schäffer, Haddadin,
Hirzinger, "Collision detection and safe reaction with the DLR-III lightweight
manipulator arm", IROS 2006, pp. 1623–1630 (labels as in Haddadin et al., "Collision
Detection and Reaction: A Contribution to Safe Physical Human-Robot Interaction",
IROS 2008). The equations below are written in the form commonly cited for these
papers, on the motor side of the elastic joint (θ motor, q link, τ_J = K(θ − q) the
joint torque, r the momentum residual ≈ τ_ext):

* :class:`NoReaction` — strategy 0: the nominal controller goes on.
* :class:`Stop` — strategy 1: hold the motor position of the instant of detection,
  τ_m = K_p(θ_det − θ) − K_d θ̇ + g(q).
* :class:`ZeroGravity` — strategy 2: joint-torque control to τ_J,d = g(q); the arm
  floats.
* :class:`ReflexTorque` — strategy 3: τ_J,d = g(q) + K_R r − D_v q̇; the arm is driven
  along the estimated external torque, away from the contact, and the damping D_v q̇
  (our addition, stated) brings it to rest once r has decayed.
* :class:`Admittance` — strategy 4: a motor velocity reference θ̇_d = K_A r integrated
  from θ_det into the motor PD, τ_m = K_p(θ_d − θ) + K_d(θ̇_d − θ̇) + g(q): the arm
  retreats while the contact lasts.

Torque-level laws (2, 3) on an elastic joint go through a joint-torque loop on the
motor side (Albu-Schäffer, Ott, Hirzinger, "A Unified Passivity-based Control
Framework for Position, Torque and Impedance Control of Flexible Joint Robots", IJRR
26(1):23–39, 2007; the form commonly cited):

    τ_m = τ_J,d + K_T (τ_J,d − τ_J) − K_S τ̇_J,    τ̇_J = K(θ̇ − q̇),

which, with the link held, makes the motor obey B/(1 + K_T) θ̈ + τ_J + ... = τ_J,d:
the motor inertia is scaled down to B_θ = B/(1 + K_T) (a faster torque loop) and K_S
damps it. :func:`torque_loop_gains` derives K_T and K_S from the arm (B, K, dt).

The detector (:class:`CollisionDetector`) runs inside the controller on the
generalized-momentum residual with the joint torque sensors (De Luca et al. 2006;
the same discrete law as :class:`observers.MomentumObserver` with ``torque="joint"``,
``discretization="euler"``; fjr_pin does not import observers):

    r = K_O [p − ∫(Cᵀq̇ − g + τ_J + r) ds − p(0)],   p = M(q) q̇.

Latched, two thresholds as libfranka's: ``contact`` raises a flag, ``collision``
triggers the reaction. Every law is one compiled kernel (:func:`reaction_kernel`),
run by both loops; after a run, :meth:`Reaction.result_meta` (also in the result's
``meta["reaction"]``) gives the strategy and the times.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from fjr_pin.control.controllers import (
    JointPDGravity,
    MotorPD,
    joint_pd_kernel,
    motor_pd_kernel,
)
from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import CompiledSpec, StepData, as_float, coriolis_argument
from fjr_pin.validation import joint_vector

__all__ = [
    "STRATEGIES",
    "Admittance",
    "CollisionDetector",
    "NoReaction",
    "Reaction",
    "ReflexTorque",
    "Stop",
    "ZeroGravity",
    "reaction_kernel",
    "torque_loop_gains",
]

#: Strategy codes of the kernel, by the names the ``reaction`` scenario uses.
STRATEGIES = {"none": 0, "stop": 1, "zero-gravity": 2, "reflex": 3, "admittance": 4}
_NOMINAL = {MotorPD: 0, JointPDGravity: 1}
#: Vectors of n in par after the nominal's par and two codes, in this order.
_PAR_VECTORS = ("contact", "collision", "kd_res", "kp", "kd", "gain", "K", "KT", "KS", "Dv")
#: Detector scalars in st after the nominal's st (n) and the residual (1 + 5n).
_FLAGS = 4  # [contact flag, collision flag, t_contact, t_trigger]


@dataclass(frozen=True)
class CollisionDetector:
    """Latched two-threshold detector on the momentum residual (libfranka-style).

    Parameters
    ----------
    contact : float or array_like (nv,)
        Threshold on |r_i| that raises the contact flag [N·m].
    collision : float or array_like (nv,)
        Threshold on |r_i| that triggers the reaction [N·m] (>= contact). Both
        compare |r_i| >= threshold, so 0 triggers at the first step (a strategy from
        the start).
    gain : float
        Momentum-observer gain K_O [1/s] (> 0).
    """

    contact: Any
    collision: Any
    gain: float = 100.0

    def __post_init__(self):
        for key in ("contact", "collision"):
            v = getattr(self, key)
            joint_vector(v, max(np.size(v), 1), f"CollisionDetector.{key}", "N*m", nonnegative=True)
        if not (isinstance(self.gain, int | float) and math.isfinite(self.gain) and self.gain > 0):
            raise ParameterError(
                f"CollisionDetector.gain [1/s]: expected a finite number > 0, got {self.gain!r}."
            )

    def thresholds(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """(contact, collision) per joint [N·m], checked: collision >= contact."""
        c = joint_vector(self.contact, n, "CollisionDetector.contact", "N*m", nonnegative=True)
        h = joint_vector(self.collision, n, "CollisionDetector.collision", "N*m", nonnegative=True)
        if np.any(h < c):
            raise ParameterError(
                f"CollisionDetector: expected collision >= contact on every joint, got "
                f"contact={c.tolist()}, collision={h.tolist()}."
            )
        return c, h


def torque_loop_gains(B, K, dt: float, speedup: float = 3.0, zeta: float = 0.7):
    """(K_T, K_S) of the joint-torque loop, derived from the arm [-], [s].

    K_T = speedup² − 1 makes the torque loop (link held) ``speedup`` times faster than
    the joint's own motor-spring frequency √(K/B), capped so that its frequency ω_T
    times dt stays <= 0.3; K_S = 2 ζ √(B (1 + K_T) / K) gives it the damping ratio ζ.
    B [kg·m²], K [N·m/rad] per joint; dt [s].
    """
    B, K = np.asarray(B, dtype=float), np.asarray(K, dtype=float)
    w = speedup * np.sqrt(K / B)
    w = np.minimum(w, 0.3 / dt)
    KT = np.maximum(w * w * B / K - 1.0, 0.0)
    KS = 2.0 * zeta * np.sqrt(B * (1.0 + KT) / K)
    return KT, KS


@njit(cache=True)
def residual_into(dt, M, Cv, g, dq, tau_j, kd, st, a):
    """The momentum residual r (euler form, joint torque) in st[a:], in place; Cv[1] is
    Cᵀq̇ (the ``coriolis="transpose"`` argument of the compiled-component protocol).

    st[a:] = [has previous, p̂ (n), r (n), Cᵀq̇_{k−1} (n), g_{k−1} (n), τ_J,k−1 (n)];
    p̂_k = p̂_{k−1} + dt (Cᵀq̇ − g + τ_J + r)_{k−1}, r_k = K_d (M q̇ − p̂)_k."""
    n = dq.shape[0]
    ph, r, dr, gp, tp = a + 1, a + 1 + n, a + 1 + 2 * n, a + 1 + 3 * n, a + 1 + 4 * n
    for i in range(n):
        p = 0.0
        for j in range(n):
            p += M[i, j] * dq[j]
        if st[a] != 0.0:
            st[ph + i] = st[ph + i] + dt * (st[dr + i] - st[gp + i] + st[tp + i] + st[r + i])
            st[r + i] = kd[i] * (p - st[ph + i])
        else:
            st[ph + i] = p
    for i in range(n):
        st[dr + i] = Cv[1, i]
        st[gp + i] = g[i]
        st[tp + i] = tau_j[i] if tau_j.shape[0] == n else 0.0
    st[a] = 1.0


@njit(cache=True)
def reaction_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, ref, par, st, tau_c):
    """The compiled-component kernel of a :class:`Reaction` (fjr_pin.loop.protocols).

    par = [nominal par (3n + 3), nominal code, strategy code, then the vectors
    contact, collision, K_d (residual), K_p, K_d (hold), gain, K, K_T, K_S, D_v];
    st = [nominal st (n), residual (1 + 5n), flags (4), θ_d (n)]. C is the
    ``coriolis="transpose"`` argument (row 1 Cᵀq̇; the nominal laws read no C).
    """
    n = tau_c.shape[0]
    a = 3 * n + 3
    nominal, strategy = int(par[a]), int(par[a + 1])
    v = a + 2
    thr_c, thr_h, kres = par[v : v + n], par[v + n : v + 2 * n], par[v + 2 * n : v + 3 * n]
    kp, kd, gain = (
        par[v + 3 * n : v + 4 * n],
        par[v + 4 * n : v + 5 * n],
        par[v + 5 * n : v + 6 * n],
    )
    K, KT, KS = par[v + 6 * n : v + 7 * n], par[v + 7 * n : v + 8 * n], par[v + 8 * n : v + 9 * n]
    Dv = par[v + 9 * n : v + 10 * n]
    residual_into(dt, M, C, g, dq, tau_j, kres, st, n)
    r = st[2 * n + 1 : 3 * n + 1]
    f = 6 * n + 1  # the flags
    theta_d = st[f + _FLAGS : f + _FLAGS + n]
    t = k * dt
    contact, collision = False, False
    for i in range(n):
        if abs(r[i]) >= thr_c[i]:
            contact = True
        if abs(r[i]) >= thr_h[i]:
            collision = True
    if contact and st[f] == 0.0:
        st[f], st[f + 2] = 1.0, t
    if collision and st[f + 1] == 0.0:
        st[f + 1], st[f + 3] = 1.0, t
        for i in range(n):
            theta_d[i] = theta[i]
    if st[f + 1] == 0.0 or strategy == 0:
        pn, sn = par[0:a], st[0:n]  # the nominal's own par and st
        if nominal == 0:
            motor_pd_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, ref, pn, sn, tau_c)
        else:
            joint_pd_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, ref, pn, sn, tau_c)
    elif strategy == 1 or strategy == 4:  # stop; admittance: θ̇_d = K_A r
        for i in range(n):
            vd = gain[i] * r[i] if strategy == 4 else 0.0
            tau_c[i] = kp[i] * (theta_d[i] - theta[i]) + kd[i] * (vd - dtheta[i]) + g[i]
            theta_d[i] = theta_d[i] + dt * vd
    else:  # the joint-torque loop to τ_J,d = g (+ K_R r − D_v q̇)
        for i in range(n):
            tjd = g[i]
            if strategy == 3:
                tjd += gain[i] * r[i] - Dv[i] * dq[i]
            dtj = K[i] * (dtheta[i] - dq[i])
            tau_c[i] = tjd + KT[i] * (tjd - tau_j[i]) - KS[i] * dtj


@dataclass(frozen=True, repr=False)
class Reaction:
    """A reaction strategy around a nominal controller (see the module doc).

    Use the strategies' classes (:class:`NoReaction`, :class:`Stop`,
    :class:`ZeroGravity`, :class:`ReflexTorque`, :class:`Admittance`); ``nominal``
    and ``detector`` are keywords, or set later with :meth:`around`.

    Parameters
    ----------
    gain : float or array_like (nv,)
        K_R [-] (reflex) or K_A [rad/(N·m·s)] (admittance); unused otherwise.
    nominal : MotorPD or JointPDGravity
        The controller that runs until the detector triggers.
    detector : CollisionDetector
    damping : float or array_like (nv,), optional
        D_v [N·m·s/rad] of the reflex (default: the nominal's kd).
    torque_loop : (K_T, K_S), optional
        Gains of the joint-torque loop (default :func:`torque_loop_gains` of the plant).
    """

    gain: Any = 0.0
    nominal: Any = None
    detector: Any = None
    damping: Any = None
    torque_loop: Any = None
    strategy = "none"

    def __post_init__(self):
        if self.nominal is not None and type(self.nominal) not in _NOMINAL:
            raise ParameterError(
                f"{type(self).__name__}.nominal: expected fjr_pin.MotorPD or "
                f"fjr_pin.JointPDGravity, got {type(self.nominal).__name__}."
            )
        if self.detector is not None and not isinstance(self.detector, CollisionDetector):
            raise ParameterError(
                f"{type(self).__name__}.detector: expected fjr_pin.reactions.CollisionDetector, "
                f"got {type(self.detector).__name__}."
            )
        g = self.gain
        joint_vector(g, max(np.size(g), 1), f"{type(self).__name__}.gain", "", nonnegative=True)
        object.__setattr__(self, "_run", {})

    def __repr__(self) -> str:
        return f"{type(self).__name__}(gain={self.gain!r}, nominal={self.nominal!r}, detector={self.detector!r})"

    def around(self, nominal, detector) -> Reaction:
        """This strategy around ``nominal`` with ``detector`` (a new object)."""
        return dataclasses.replace(self, nominal=nominal, detector=detector)

    def bind(self, plant) -> None:
        """Take the plant (a flexible-joint plant: the laws act on the motor side)."""
        if self.nominal is None or self.detector is None:
            raise ParameterError(
                f"{type(self).__name__}: no nominal controller or detector. Fix: "
                f"{type(self).__name__}(..., nominal=fp.MotorPD(...), detector="
                "fp.reactions.CollisionDetector(...)) or .around(nominal, detector)."
            )
        if not getattr(plant, "flexible", False):
            raise ParameterError(
                f"{type(self).__name__}: the reactions act on the motor side of elastic "
                "joints and detect with the joint torque sensors; expected a "
                "FlexibleJointPlant, got a rigid plant."
            )
        bind = getattr(self.nominal, "bind", None)
        if callable(bind):
            bind(plant)
        self._run["plant"] = plant

    def reset(self, step: StepData) -> None:
        """Reset the nominal, the residual, the flags; build the kernel's par and st."""
        plant = self._run.get("plant")
        if plant is None:
            raise ParameterError(
                f"{type(self).__name__}: bind(plant) before use (simulate does it)."
            )
        self.nominal.reset(step)
        n, dt = step.meas.q.shape[0], step.dt
        nom = self._nominal_spec(plant, dt)
        c, h = self.detector.thresholds(n)
        kres = -np.expm1(-self.detector.gain * dt) / dt * np.ones(n)
        kp, kd = self.nominal._kp, self.nominal._kd
        gain = joint_vector(self.gain, n, f"{type(self).__name__}.gain", "", nonnegative=True)
        dv = kd if self.damping is None else joint_vector(self.damping, n, "damping", "N*m*s/rad")
        KT, KS = (
            self.torque_loop
            if self.torque_loop is not None
            else torque_loop_gains(plant.B, plant.K, dt)
        )
        vectors = [c, h, kres, kp, kd, gain, plant.K, KT, KS, dv]
        par = np.concatenate([nom.par, [_NOMINAL[type(self.nominal)], STRATEGIES[self.strategy]]]
                             + [np.broadcast_to(np.asarray(x, float), (n,)) for x in vectors])  # fmt: skip
        st = np.zeros(n + 1 + 5 * n + _FLAGS + n)
        st[:n] = nom.st
        self._run.update(par=as_float(par), st=st, n=n)

    def _nominal_spec(self, plant, dt):
        return self.nominal.compiled_spec(plant, dt, 0)

    def command(self, step: StepData) -> np.ndarray:
        """τ_c [N·m]: the same kernel as the compiled loop, on this step's data."""
        run, m = self._run, step.meas
        n = run["n"]
        tau = np.empty(n)
        reaction_kernel(step.k, step.dt, step.terms.M, coriolis_argument(step.terms, "transpose"),
                        step.terms.g,
                        as_float(m.q), as_float(m.dq), as_float(m.theta), as_float(m.dtheta),
                        as_float(m.tau_j), self._ref_row(step.t, n), run["par"], run["st"], tau)  # fmt: skip
        return tau

    def _ref_row(self, t, n) -> np.ndarray:
        """[q_d, q̇_d, g(q_d)] at t as the nominal computes them on its own path."""
        nom = self.nominal
        qd, dqd = nom._ref(t, n)
        row = np.zeros(3 * n)
        row[:n], row[n : 2 * n] = qd, np.broadcast_to(dqd, (n,))
        if type(nom) is MotorPD and nom.feedforward != "none":
            row[2 * n :] = nom._gravity_ref(row[:n])
        return row

    def compiled_spec(self, plant, dt, n_steps):
        """The :class:`~fjr_pin.loop.protocols.CompiledSpec`; after reset()."""
        nom = self.nominal.compiled_spec(plant, dt, n_steps)
        run = self._run
        return CompiledSpec(reaction_kernel, run["par"], run["st"].copy(), ("tau_c",), nom.inputs,
                            coriolis="transpose")  # fmt: skip

    def compiled_sync(self, st: np.ndarray) -> None:
        """Take back the kernel's final state (the compiled loop calls it)."""
        self._run["st"] = np.array(st, dtype=float)

    def result_meta(self) -> dict:
        """{strategy, t_contact, t_trigger} [s] of the last run (None: never)."""
        st, n = self._run.get("st"), self._run.get("n")
        if st is None:
            return {"strategy": self.strategy, "t_contact": None, "t_trigger": None}
        f = 6 * n + 1
        return {
            "strategy": self.strategy,
            "t_contact": float(st[f + 2]) if st[f] != 0.0 else None,
            "t_trigger": float(st[f + 3]) if st[f + 1] != 0.0 else None,
        }


@dataclass(frozen=True, repr=False)
class NoReaction(Reaction):
    """Strategy 0: the nominal controller goes on (the detector only records)."""

    strategy = "none"


@dataclass(frozen=True, repr=False)
class Stop(Reaction):
    """Strategy 1: hold the motor position of the instant of detection,
    τ_m = K_p(θ_det − θ) − K_d θ̇ + g(q), with the nominal's K_p, K_d."""

    strategy = "stop"


@dataclass(frozen=True, repr=False)
class ZeroGravity(Reaction):
    """Strategy 2: joint-torque control to τ_J,d = g(q) (the arm floats)."""

    strategy = "zero-gravity"


@dataclass(frozen=True, repr=False)
class ReflexTorque(Reaction):
    """Strategy 3: τ_J,d = g(q) + K_R r − D_v q̇ through the joint-torque loop.

    Parameters
    ----------
    gain : float or array_like (nv,)
        K_R [-] (r is in N·m).
    """

    gain: Any = 1.0
    strategy = "reflex"


@dataclass(frozen=True, repr=False)
class Admittance(Reaction):
    """Strategy 4: θ̇_d = K_A r integrated from θ_det into the motor PD.

    Parameters
    ----------
    gain : float or array_like (nv,)
        K_A [rad/(N·m·s)].
    """

    gain: Any = 0.0
    strategy = "admittance"
