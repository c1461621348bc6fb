"""The generalized-momentum residual observer, report eqs. (34)-(42).

Link side of the plant with the generalized momentum p = M(q) q̇ (eq. 34; Ṁ = C + Cᵀ):

    ṗ = Cᵀ(q, q̇) q̇ − g(q) + τ + τ_ext,

with τ the torque that drives the links: the JTS torque τ_j on a flexible-joint
robot (``torque="joint"``), or the motor torque τ_m (``torque="motor"``, eq. 41: on a
rigid plant the joint friction then adds to τ_ext). The residual (eq. 40)

    r = K_O [p(t) − ∫₀ᵗ (Cᵀq̇ − g + τ + r) ds − p(0)]

obeys ṙ = K_O (τ_ext − r), i.e. r = K_O/(s + K_O) τ_ext (eq. 38); with τ = τ_m on a
plant with friction r = K_O/(s + K_O)(τ_f + τ_ext) (eq. 42). It needs neither q̈ nor
M⁻¹, and r(0) = 0 for any initial velocity (p̂(0) = p(0)).

Motor-torque variant on a flexible plant. Replacing τ_j by τ_m on a flexible plant
misses the motor's own momentum (τ_j = τ_m + τ_f − B θ̈). Pass ``motor_inertia=B``
and the observer uses the total momentum p = M q̇ + B θ̇, whose balance is
ṗ = Cᵀq̇ − g + τ_m + τ_f + τ_ext, so eq. (42) holds for the flexible plant too.
Without it, the residual also contains −B θ̈ (filtered).

Discretisation (h = dt; the terms of sample k are the shared ``step.terms``):

* ``"euler"`` (default, the report's form): p̂_k = p̂_{k−1} + h (Cᵀq̇ − g + τ + r)_{k−1}
  with the torque held over [t_{k−1}, t_k]; r_k = K_d (p_k − p̂_k) with
  K_d = (1 − e^{−K_O h})/h (pole at e^{−K_O h}, stable for any K_O > 0). Against a
  plant integrated exactly, the no-contact residual is O(h) (the rectangle rule on
  Cᵀq̇ − g), e.g. ~1e-3 N·m on a panda moving at ~1 rad/s with h = 1 ms.
* ``"matched"``: the exact discrete momentum balance of the semi-implicit step,
  p̂_k = p̂_{k−1} + h (τ − C q̇ − g + r)_{k−1} + (M_k − M_{k−1}) q̇_k
  (Cᵀq̇ replaced by its discrete counterpart (ΔM q̇_k)/h − C q̇). It uses the same data
  (M, C, g at the samples); against the plant's ``"fast"`` integrator (with D = 0)
  the no-contact residual is at round-off level, and for an external torque held
  over the sample r_k follows K_O/(s + K_O) τ_ext exactly at the samples.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numba import njit
from numba.extending import register_jitable

from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import (
    CompiledSpec,
    StepData,
    as_float,
    call_observer_kernel,
    observer_outputs,
)
from fjr_pin.model.arm import RobotArm
from fjr_pin.validation import joint_vector, positive_scalar

from .friction_observers import discrete_gain

__all__ = ["MomentumObserver", "momentum_into", "momentum_kernel"]

TORQUES = ("joint", "motor")
DISCRETIZATIONS = ("euler", "matched")


@njit(cache=True)
def momentum_into(M, dq, with_motor, B, dtheta, p):
    """p = M q̇ (+ B θ̇ with ``with_motor``) [N·m·s], eq. (34)."""
    n = dq.shape[0]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += M[i, j] * dq[j]
        p[i] = s + B[i] * dtheta[i] if with_motor else s


@register_jitable
def momentum_state_layout(n):
    """Where each part of the momentum observer's state st starts, and its size.

    st = [has previous, p̂, r, drift_{k−1}, g_{k−1}, M_{k−1} (n·n, row-major), τ_j,k−1];
    returns (p̂, r, drift, g, M, τ_j, size) offsets. ``reset`` and the kernel both use it.
    """
    p_hat = 1
    r = p_hat + n
    drift = r + n
    g = drift + n
    M = g + n
    tau_j = M + n * n
    return p_hat, r, drift, g, M, tau_j, tau_j + n


@njit(cache=True)
def momentum_kernel(k, dt, M, Cv, g, q, dq, theta, dtheta, tau_j, tau_m_prev, par, st, out):
    """One sample of the momentum residual, eq. (40), in place (compiled-observer protocol,
    ``coriolis="vectors"``: Cv = [C q̇; Cᵀ q̇]).

    par = [K_d, B, matched, motor torque, with motor momentum];
    st = [has previous, p̂, r, drift_{k−1}, g_{k−1}, M_{k−1} (n·n, row-major), τ_j,k−1];
    out = [r, p, p̂].
    """
    n = q.shape[0]
    Kd, B = par[0:n], par[n : 2 * n]
    matched = par[2 * n] != 0.0
    motor = par[2 * n + 1] != 0.0
    with_motor = par[2 * n + 2] != 0.0
    a_p, a_r, a_d, a_g, a_m, a_t, size = momentum_state_layout(n)
    p_hat, r = st[a_p : a_p + n], st[a_r : a_r + n]
    drift_prev, g_prev = st[a_d : a_d + n], st[a_g : a_g + n]
    M_prev = st[a_m : a_m + n * n]
    tj_prev = st[a_t:size]
    p = out[n : 2 * n]
    momentum_into(M, dq, with_motor, B, dtheta, p)
    if st[0] != 0.0:
        for i in range(n):
            # torque held over [t_{k−1}, t_k]: τ_m applied then, or the JTS sample at t_{k−1}
            tau = tau_m_prev[i] if motor else tj_prev[i]
            p_hat[i] = p_hat[i] + dt * (drift_prev[i] - g_prev[i] + tau + r[i])
        if matched:
            for i in range(n):
                s = 0.0
                for j in range(n):
                    s += (M[i, j] - M_prev[i * n + j]) * dq[j]
                p_hat[i] = p_hat[i] + s
        for i in range(n):
            r[i] = Kd[i] * (p[i] - p_hat[i])  # r = K_O (p − p̂), eq. (40)
    for i in range(n):
        drift_prev[i] = Cv[1, i] if not matched else -Cv[0, i]  # Cᵀq̇ (euler) or −C q̇
        g_prev[i] = g[i]
        if matched:  # only the matched form reads M_{k−1}
            for j in range(n):
                M_prev[i * n + j] = M[i, j]
        tj_prev[i] = tau_j[i] if tau_j.shape[0] == n else 0.0
        out[i] = r[i]
        out[2 * n + i] = p_hat[i]
    st[0] = 1.0


class MomentumObserver:
    """Momentum residual r ≈ K_O/(s + K_O) τ_ext, report eqs. (34)-(40).

    Parameters
    ----------
    arm : RobotArm
        The *nominal* model. When it is the plant's arm (the usual case) the observer
        uses the loop's shared ``step.terms`` and makes no Pinocchio call; when it is
        another model (e.g. to study a mass error; detected in :meth:`bind`), it
        computes the terms at the measured state with it.
    dt : float
        Control period [s].
    gain : float or array_like (nv,)
        Observer gain K_O [1/s] (> 0): the residual's bandwidth.
    torque : {"joint", "motor"}
        Torque on the link side: the JTS τ_j (motor friction does not leak in; needs
        a flexible plant) or the applied motor torque τ_m (eq. 41; friction leaks in,
        eq. 42; the only choice on a rigid plant).
    motor_inertia : float or array_like (nv,), optional
        Nominal B [kg·m²] for ``torque="motor"`` on a flexible plant: the momentum then
        includes B θ̇ (module doc). Ignored for a rigid plant.
    discretization : {"euler", "matched"}
        See the module doc.
    name : str
        Prefix of the outputs in the result.

    Outputs
    -------
    ``r`` (the residual, ≈ τ_ext) [N·m], ``p`` (momentum) and ``p_hat`` (the integral
    ∫(Cᵀq̇ − g + τ + r) + p(0)) [N·m·s].
    """

    def __init__(
        self,
        arm: RobotArm,
        dt: float,
        gain,
        torque: str = "joint",
        motor_inertia=None,
        discretization: str = "euler",
        name: str = "mo",
    ):
        if not isinstance(arm, RobotArm):
            raise ParameterError(
                f"MomentumObserver.arm: expected a fjr_pin.RobotArm, got {type(arm).__name__}."
            )
        if torque not in TORQUES:
            raise ParameterError(
                f"MomentumObserver.torque: expected one of {TORQUES}, got {torque!r}. 'joint' uses the "
                "joint torque sensor (flexible plant), 'motor' the applied motor torque (eq. 41)."
            )
        if discretization not in DISCRETIZATIONS:
            raise ParameterError(
                f"MomentumObserver.discretization: expected one of {DISCRETIZATIONS}, got {discretization!r}."
            )
        n = arm.nv
        self.arm = arm
        self.dt = positive_scalar(dt, "MomentumObserver.dt", "s")
        self.gain = joint_vector(gain, n, "MomentumObserver.gain", "1/s", positive=True)
        self.torque = torque
        self.motor_inertia = (
            None
            if motor_inertia is None
            else joint_vector(
                motor_inertia, n, "MomentumObserver.motor_inertia", "kg*m^2", positive=True
            )
        )
        self.discretization = discretization
        self.name = name
        self._Kd = discrete_gain(self.gain, self.dt)
        self._own_terms = False
        self._k = None
        self._out: dict[str, np.ndarray] = {}

    def __repr__(self) -> str:
        return (
            f"MomentumObserver({self.arm.name!r}, dt={self.dt}, gain={self.gain.tolist()}, "
            f"torque={self.torque!r}, discretization={self.discretization!r}, name={self.name!r})"
        )

    @property
    def nv(self) -> int:
        """Number of joints."""
        return self.arm.nv

    @property
    def _coriolis(self) -> str:
        """The kernel's C argument (:mod:`fjr_pin.loop.protocols`): the Euler form reads
        Cᵀq̇ alone, the matched form −C q̇."""
        return "vectors" if self.discretization == "matched" else "transpose"

    @property
    def last_step(self) -> int | None:
        """Index k of the last sample processed (None before reset)."""
        return self._k

    @property
    def last_output(self) -> Mapping[str, np.ndarray]:
        """The outputs of the last processed sample."""
        return self._out

    def bind(self, plant) -> None:
        """Use the loop's shared terms if the plant runs on this arm, else compute our own.

        Only the plant's *arm object* is compared (not its state): when the observer's
        nominal arm is a different model (e.g. with mass errors), the observer computes
        M, C, g at the measured state with it (one ``RobotArm.terms`` call per step).
        """
        self._own_terms = getattr(plant, "arm", self.arm) is not self.arm

    # ------------------------------------------------------------------ pieces
    def _terms(self, step: StepData):
        if self._own_terms:
            return self.arm.terms(step.meas.q, step.meas.dq)
        return step.terms

    def _momentum(self, step: StepData, terms) -> np.ndarray:
        n = self.nv
        p = np.empty(n)
        dth = step.meas.dtheta if self._with_motor else np.zeros(n)
        B = self.motor_inertia if self._with_motor else np.zeros(n)
        momentum_into(terms.M, as_float(terms.dq), self._with_motor, as_float(B), as_float(dth), p)
        return p

    def reset(self, step: StepData) -> None:
        """p̂(0) = p(0), r(0) = 0 (whatever the initial velocity)."""
        n = step.meas.q.shape[0]
        if n != self.nv:
            raise ParameterError(
                f"MomentumObserver {self.name!r} was built for an arm with nv = {self.nv}, the plant "
                f"has nv = {n}. Fix: build it with the plant's arm."
            )
        if self.torque == "joint" and step.meas.tau_j is None:
            raise ParameterError(
                f"MomentumObserver {self.name!r}: torque='joint' needs a joint torque sensor, but the "
                "plant measures no tau_j (a RigidPlant). Fix: use torque='motor' (eq. 41), which "
                "sees friction + external torque (eq. 42)."
            )
        self._with_motor = (
            self.torque == "motor"
            and self.motor_inertia is not None
            and step.meas.dtheta is not None
        )
        p = self._momentum(step, self._terms(step))
        B = self.motor_inertia if self._with_motor else np.zeros(n)
        flags = [
            float(self.discretization == "matched"),
            float(self.torque == "motor"),
            float(self._with_motor),
        ]
        self._par = np.concatenate([self._Kd, B, flags])
        # p̂(0) = p(0), r(0) = 0
        a_p, *_, size = momentum_state_layout(n)
        self._st = np.zeros(size)
        self._st[a_p : a_p + n] = p
        self._names = ("r", "p", "p_hat")
        self._k = step.k - 1

    def update(self, step: StepData) -> Mapping[str, np.ndarray]:
        """Integrate p̂ over [t_{k−1}, t_k] and return r_k (repeat calls at one k are free)."""
        if self._k is None:
            raise ParameterError(
                f"MomentumObserver {self.name!r}: call reset(step) before update()."
            )
        if step.k == self._k:
            return self._out
        if step.k != self._k + 1:
            raise ParameterError(
                f"MomentumObserver {self.name!r}: expected step k = {self._k + 1}, got {step.k}. "
                "Fix: call update() once per control step, in order (or reset())."
            )
        T = self._terms(step)
        dtheta = None if self._with_motor else np.zeros(self.nv)
        self._out = call_observer_kernel(
            momentum_kernel,
            step,
            T,
            self.dt,
            self._par,
            self._st,
            self._names,
            dtheta=dtheta,
            coriolis=self._coriolis,
        )
        self._k = step.k
        return self._out

    def hold_residual(self, step: StepData) -> Mapping[str, np.ndarray]:
        """:meth:`update` at a sample with no data of its own (inside a log's gap, where
        the signals are interpolated): the residual is held at its previous value,
        p̂_k = p_k − r_{k−1}/K_d. Integrating Cᵀq̇ − g + τ over a straight-line
        interpolation of a 0.1 s gap on a moving panda made a jump of several
        thresholds (a false collision); holding r carries an ongoing contact across."""
        if self._k is not None and step.k == self._k:
            return self._out
        n = self.nv
        a_p, a_r, *_ = momentum_state_layout(n)
        r_prev = self._st[a_r : a_r + n].copy() if self._k is not None else np.zeros(n)
        out = dict(self.update(step))
        p_hat = np.asarray(out["p"], dtype=float) - r_prev / self._Kd
        self._st[a_p : a_p + n] = p_hat
        self._st[a_r : a_r + n] = r_prev
        out["r"], out["p_hat"] = r_prev.copy(), p_hat.copy()
        self._out = out
        return out

    def compiled_spec(self):
        """(kernel, par, st, output names) for the compiled loop (:mod:`fjr_pin.loop.fast`).

        None when the observer computes its own terms (a nominal arm that is not the
        plant's): the compiled loop only has the plant's M, C, g.
        """
        if self._k is None or self._own_terms:
            return None
        return CompiledSpec(
            momentum_kernel, self._par, self._st.copy(), tuple(self._names),
            coriolis=self._coriolis,
        )  # fmt: skip

    def compiled_sync(self, st, out, k) -> None:
        """Take the state and last outputs back from a compiled run that ended at step k."""
        self._st[:] = st
        self._k = k
        self._out = observer_outputs(self._names, out)
