"""Motor-side friction observers of a flexible-joint robot with joint torque sensors.

Report sec. IV, eqs. (25)-(33). The motor side of the plant (eq. 25, DESIGN.md) is

    B θ̈ + τ_j = τ_m + τ_f,      τ_m = τ_c − τ̂_f   (eq. 26, compensation)

with τ_f the friction torque acting on the motor (it opposes motion) and τ_j the
joint torque sensor (JTS) reading. Both observers estimate τ_f from the motor
encoder, the JTS and the *applied* torque τ_m, never from the simulated friction.

Why the applied torque. The report writes the nominal model with the controller
torque, p̂' = τ_c − τ_j (eq. 28), which holds when this observer is the only one
that compensates (then τ_c = τ_m + τ̂_f). Here the nominal model is written with the
torque that was really applied plus the observer's own estimate,

    p̂' = τ_m − τ_j + τ̂_f        ( = τ_c − τ_j when only this observer compensates),

so the estimate is right whether it compensates or not, and whichever other
observers compensate (the loop's τ_m = τ_c − Σ tau_comp). Subtracting it from
p' = τ_m − τ_j + τ_f gives the report's (29) in every case.

Sign convention. ``tau_f_hat`` estimates the plant's τ_f (negative for a positive
motor velocity). The compensation output is ``tau_comp = τ̂_f`` (after the optional
dead zone), so the loop applies τ_m = τ_c − τ̂_f, eq. (26), and the motor sees
τ_c + (τ_f − τ̂_f) ≈ τ_c.

Discretisation (period h = dt; index k is the sample at t_k; u_k = τ_m,k − τ_j,k is
held over [t_k, t_{k+1}]):

* 1st order: p̂_k = p̂_{k−1} + h (u_{k−1} + τ̂_{f,k−1}),  τ̂_{f,k} = L_d (p_k − p̂_k),
  with the discrete gain L_d = (1 − e^{−L h})/h. With the plant's motor momentum
  balance B(θ̇_k − θ̇_{k−1}) = h (u_{k−1} + τ_{f,k−1}) this gives
  τ̂_{f,k} = e^{−Lh} τ̂_{f,k−1} + (1 − e^{−Lh}) τ_{f,k−1}: the exact zero-order-hold
  image of L/(s + L) (one sample of delay, pole e^{−Lh}); stable for every L > 0
  and deadbeat as L → ∞.
* 2nd order: the nominal motor and the estimate are advanced with backward Euler on
  the error dynamics (so it is stable for any gains); the discrete transfer function
  is H((1 − z⁻¹)/h)·z⁻¹, H(s) the continuous one (see
  :class:`SecondOrderFrictionObserver`).

With the plant's semi-implicit (``"fast"``) integrator and no spring damping (D = 0)
these relations are exact; with D > 0 the JTS sample differs from the torque the
integrator used by D(θ̇_{k+1} − θ̇_k), a small error. The default ``"implicit"`` step
(trapezoidal spring) drives the motor with the mean of the step's two JTS samples
(D = 0), so the relations hold exactly with τ_{f,k} replaced by
τ_{f,k} − (τ_{j,k+1} − τ_{j,k})/2: the held sample's h/2 lag, the observer's own O(h)
error, as against a continuous plant.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numba import njit
from numba.extending import register_jitable

from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import CompiledSpec, StepData, call_observer_kernel, observer_outputs
from fjr_pin.validation import joint_vector, positive_scalar

__all__ = [
    "FirstOrderFrictionObserver",
    "SecondOrderFrictionObserver",
    "dead_zone",
    "discrete_gain",
    "first_order_kernel",
    "second_order_kernel",
]


def discrete_gain(gain: np.ndarray, dt: float) -> np.ndarray:
    """L_d = (1 − e^{−L dt})/dt [1/s]: the gain that puts the discrete pole at e^{−L dt}.

    Used by the observers of the form x̂ = L_d (p − p̂) with p̂ integrated by forward
    Euler: their error then obeys e_k = e^{−L dt} e_{k−1} + ..., the exact image of
    the continuous pole −L. For L dt << 1, L_d ≈ L.
    """
    return -np.expm1(-np.asarray(gain, dtype=float) * dt) / dt


@register_jitable
def dead_zone(x: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Continuous dead zone: 0 for |x| <= width, sign(x)(|x| − width) outside [units of x].

    The report's ad-hoc remedy against the stick-slip limit cycle of the 1st-order
    friction compensation (sec. IV.C).
    """
    return np.sign(x) * np.maximum(np.abs(x) - width, 0.0)


# --------------------------------------------------------------------------- kernels
# One implementation of each observer step, compiled by numba, with the signature of
# the compiled-observer protocol (fjr_pin.loop.fast): the classes' update() calls them, and
# so does the compiled simulation loop.


@register_jitable
def first_order_state_layout(n):
    """st of the 1st-order observer: [first, p̂, τ̂_f, τ_j,k−1]; (p̂, τ̂_f, τ_j, size)."""
    return 1, 1 + n, 1 + 2 * n, 1 + 3 * n


@register_jitable
def second_order_state_layout(n):
    """st of the 2nd-order observer: [first, θ_n, θ̇_n, τ̂_f, τ_j,k−1];
    (θ_n, θ̇_n, τ̂_f, τ_j, size)."""
    return 1, 1 + n, 1 + 2 * n, 1 + 3 * n, 1 + 4 * n


@njit(cache=True)
def first_order_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, tau_m_prev, par, st, out):
    """One sample of the 1st-order observer, eqs. (28)-(29), in place.

    par = [L_d, B, dead zone, compensate]; st = [first, p̂, τ̂_f, τ_j,k−1];
    out = [τ̂_f, p, p̂, (tau_comp)], each n long.
    """
    n = theta.shape[0]
    a_p, a_f, a_t, _ = first_order_state_layout(n)
    first = st[0] != 0.0
    for i in range(n):
        p = par[n + i] * dtheta[i]  # p = B θ̇
        if not first:
            # p̂_k = p̂_{k−1} + h (τ_m,k−1 − τ_j,k−1 + τ̂_f,k−1)   (eq. 28, applied-torque form)
            st[a_p + i] = st[a_p + i] + dt * (tau_m_prev[i] - st[a_t + i] + st[a_f + i])
            st[a_f + i] = par[i] * (p - st[a_p + i])  # τ̂_f = L (p − p̂), eq. (29)
        st[a_t + i] = tau_j[i]
        out[i] = st[a_f + i]
        out[n + i] = p
        out[2 * n + i] = st[a_p + i]
        if par[3 * n] != 0.0:
            out[3 * n + i] = dead_zone(st[a_f + i], par[2 * n + i])
    st[0] = 0.0


@njit(cache=True)
def second_order_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, tau_m_prev, par, st, out):
    """One sample of the 2nd-order observer, eqs. (31)-(33) (backward Euler), in place.

    par = [K_p, K_d, B, compensate]; st = [first, θ_n, θ̇_n, τ̂_f, τ_j,k−1];
    out = [τ̂_f, θ_n, e, (tau_comp)].
    """
    n = theta.shape[0]
    a_th, a_w, a_f, a_t, _ = second_order_state_layout(n)
    h = dt
    first = st[0] != 0.0
    for i in range(n):
        kp, kd, B = par[i], par[n + i], par[2 * n + i]
        if not first:
            u = tau_m_prev[i] - st[a_t + i]
            # ω⁺ = ω + (h/B)(u + τ̂⁺), θ⁺ = θ_n + h ω⁺, τ̂⁺ = −kp(θ⁺ − θ) − kd(ω⁺ − θ̇)
            a = h / B
            rhs = st[a_w + i] + a * (u - kp * (st[a_th + i] - theta[i]) + kd * dtheta[i])
            w_new = rhs / (1.0 + a * (kd + h * kp))
            st[a_th + i] = st[a_th + i] + h * w_new
            st[a_w + i] = w_new
            st[a_f + i] = -kp * (st[a_th + i] - theta[i]) - kd * (w_new - dtheta[i])
        st[a_t + i] = tau_j[i]
        out[i] = st[a_f + i]
        out[n + i] = st[a_th + i]
        out[2 * n + i] = st[a_th + i] - theta[i]
        if par[3 * n] != 0.0:
            out[3 * n + i] = st[a_f + i]
    st[0] = 0.0


class _MotorObserver:
    """Shared bookkeeping: dt, gains, the per-step state machine (k, k+1, repeat k)."""

    name: str
    dt: float

    def _setup(self, dt, motor_inertia):
        self.dt = positive_scalar(dt, "dt", "s")
        self._B_given = motor_inertia
        self._k = None
        self._out: dict[str, np.ndarray] = {}

    def _vec(self, value, n, name, unit, **kw):
        return joint_vector(value, n, f"{type(self).__name__}.{name}", unit, **kw)

    def _check_step(self, step: StepData):
        if not step.flexible or step.meas.tau_j is None or step.meas.dtheta is None:
            raise ParameterError(
                f"{type(self).__name__} {self.name!r} needs a flexible-joint plant with motor "
                "encoders and joint torque sensors (theta, dtheta, tau_j measured); this step has "
                "none. Fix: use fjr_pin.FlexibleJointPlant, or a MomentumObserver(torque='motor') "
                "for a rigid plant."
            )

    def _run_kernel(self, step: StepData) -> Mapping[str, np.ndarray]:
        self._out = call_observer_kernel(
            self._kernel,
            step,
            step.terms,
            self.dt,
            self._par,
            self._st,
            self._names,
            coriolis="transpose",
        )
        self._k = step.k
        return self._out

    def compiled_spec(self):
        """(kernel, par, st, output names) for the compiled loop (:mod:`fjr_pin.loop.fast`)."""
        if self._k is None:
            return None
        return CompiledSpec(  # the kernels read neither C nor its products
            self._kernel, self._par, self._st.copy(), tuple(self._names), coriolis="transpose"
        )

    def compiled_sync(self, st, out, k) -> None:
        """Take the state and last outputs back from a compiled run that ended at step k."""
        self._st[:] = st
        self._k = k
        self._out = observer_outputs(self._names, out)

    def _advance(self, step: StepData) -> bool:
        """True when ``step`` is the next sample (integrate); False when it repeats one."""
        if self._k is None:
            raise ParameterError(
                f"{type(self).__name__} {self.name!r}: call reset(step) before update()."
            )
        if step.k == self._k:
            return False
        if step.k != self._k + 1:
            raise ParameterError(
                f"{type(self).__name__} {self.name!r}: expected step k = {self._k + 1}, got {step.k}. "
                "Fix: call update() once per control step, in order (or reset())."
            )
        return True


class FirstOrderFrictionObserver(_MotorObserver):
    """1st-order friction observer, report eqs. (25)-(29): τ̂_f = L/(s + L) τ_f.

        p = B θ̇,   p̂' = τ_m − τ_j + τ̂_f,   τ̂_f = L (p − p̂),   p̂(0) = p(0)

    (see the module doc for why τ_m + τ̂_f stands for the report's τ_c).

    Parameters
    ----------
    dt : float
        Control period [s].
    gain : float or array_like (nv,)
        Observer bandwidth L [1/s] (> 0); the estimate lags τ_f with time constant 1/L.
    motor_inertia : float or array_like (nv,)
        Nominal motor inertia B [kg·m²] (> 0).
    compensate : bool
        Output ``tau_comp`` (so the loop applies τ_m = τ_c − τ̂_f, eq. 26).
    dead_zone : float or array_like (nv,)
        Dead-zone width on the *compensation* [N·m] (>= 0; sec. IV.C's ad-hoc remedy):
        tau_comp = dead_zone(τ̂_f). The estimate itself is not affected.
    name : str
        Prefix of the outputs in the result.

    Outputs
    -------
    ``tau_f_hat`` [N·m], ``p``, ``p_hat`` [N·m·s], and ``tau_comp`` [N·m] when compensating.
    """

    def __init__(self, dt, gain, motor_inertia, compensate=True, dead_zone=0.0, name="fo1"):
        self._setup(dt, motor_inertia)
        self.name = name
        self.gain = gain
        self.compensate = bool(compensate)
        self.dead_zone = dead_zone
        # Validate what can be validated before nv is known.
        for value, pname, unit, kw in (
            (gain, "gain", "1/s", {"positive": True}),
            (motor_inertia, "motor_inertia", "kg*m^2", {"positive": True}),
            (dead_zone, "dead_zone", "N*m", {"nonnegative": True}),
        ):
            self._vec(value, max(np.size(value), 1), pname, unit, **kw)

    def __repr__(self) -> str:
        return (
            f"FirstOrderFrictionObserver(dt={self.dt}, gain={self.gain!r}, "
            f"motor_inertia={self._B_given!r}, compensate={self.compensate}, "
            f"dead_zone={self.dead_zone!r}, name={self.name!r})"
        )

    def reset(self, step: StepData) -> None:
        """p̂(0) = p(0) = B θ̇(0), τ̂_f(0) = 0."""
        self._check_step(step)
        n = step.meas.q.shape[0]
        self._L = self._vec(self.gain, n, "gain", "1/s", positive=True)
        self._B = self._vec(self._B_given, n, "motor_inertia", "kg*m^2", positive=True)
        self._dz = self._vec(self.dead_zone, n, "dead_zone", "N*m", nonnegative=True)
        self._Ld = discrete_gain(self._L, self.dt)
        m = step.meas
        self._par = np.concatenate([self._Ld, self._B, self._dz, [float(self.compensate)]])
        # p̂(0) = B θ̇(0), τ̂_f(0) = 0
        a_p, _, _, size = first_order_state_layout(n)
        self._st = np.zeros(size)
        self._st[0] = 1.0
        self._st[a_p : a_p + n] = self._B * m.dtheta
        self._kernel = first_order_kernel
        self._names = ("tau_f_hat", "p", "p_hat") + (("tau_comp",) if self.compensate else ())
        self._k = step.k - 1  # so that update(step) at this k is "the next sample"

    def update(self, step: StepData) -> Mapping[str, np.ndarray]:
        """Advance p̂ over [t_{k−1}, t_k] and return the estimate at t_k."""
        if not self._advance(step):
            return self._out
        return self._run_kernel(step)


class SecondOrderFrictionObserver(_MotorObserver):
    """2nd-order (PD-type) friction observer, report eqs. (30)-(33) (Le Tien et al. 2008).

    A nominal motor driven by the same torques,

        B θ̈_n = τ_m − τ_j + τ̂_f     (eq. 31; = τ_c − τ_j when only this observer compensates)
        e = θ_n − θ,   τ̂_f = −K_p e − K_d ė = K_p (θ − θ_n) + K_d (θ̇ − θ̇_n)   (eq. 33)

    With B θ̈ = τ_m − τ_j + τ_f the error obeys B ë + K_d ė + K_p e = −τ_f (eq. 32), so

        τ̂_f = (K_d s + K_p) / (B s² + K_d s + K_p) · τ_f,

    unit DC gain (a constant friction is estimated exactly). θ_n(0) = θ(0),
    θ̇_n(0) = θ̇(0).

    Discretisation: backward Euler on the error dynamics (the new estimate enters the
    step that produces it), solved in closed form per joint::

        ω_n,k = ω_n,k−1 + (h/B)(u_{k−1} + τ̂_{f,k}),  θ_n,k = θ_n,k−1 + h ω_n,k,
        τ̂_{f,k} = −K_p (θ_n,k − θ_k) − K_d (ω_n,k − θ̇_k),

    which is H(s) at s = (1 − z⁻¹)/h times z⁻¹ (the friction of [t_{k−1}, t_k] is seen at
    t_k): stable for any K_p, K_d > 0.

    Parameters
    ----------
    dt : float
        Control period [s].
    kp : float or array_like (nv,)
        K_p [N·m/rad] (> 0).
    kd : float or array_like (nv,)
        K_d [N·m·s/rad] (> 0). ω = √(K_p/B) and ζ = K_d/(2√(K_p B)) set the response.
    motor_inertia : float or array_like (nv,)
        Nominal motor inertia B [kg·m²] (> 0).
    compensate : bool
        Output ``tau_comp`` = τ̂_f (eq. 26).
    name : str

    Outputs
    -------
    ``tau_f_hat`` [N·m], ``theta_n`` [rad], ``e`` = θ_n − θ [rad], ``tau_comp`` [N·m].
    """

    def __init__(self, dt, kp, kd, motor_inertia, compensate=True, name="fo2"):
        self._setup(dt, motor_inertia)
        self.name = name
        self.kp, self.kd = kp, kd
        self.compensate = bool(compensate)
        for value, pname, unit in (
            (kp, "kp", "N*m/rad"),
            (kd, "kd", "N*m*s/rad"),
            (motor_inertia, "motor_inertia", "kg*m^2"),
        ):
            self._vec(value, max(np.size(value), 1), pname, unit, positive=True)

    def __repr__(self) -> str:
        return (
            f"SecondOrderFrictionObserver(dt={self.dt}, kp={self.kp!r}, kd={self.kd!r}, "
            f"motor_inertia={self._B_given!r}, compensate={self.compensate}, name={self.name!r})"
        )

    def transfer_function(self, joint: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of the continuous τ_f → τ̂_f, (K_d s + K_p)/(B s² + K_d s + K_p)."""

        def pick(value):
            arr = np.atleast_1d(np.asarray(value, dtype=float))
            return float(arr[joint if arr.size > 1 else 0])

        kp, kd, B = pick(self.kp), pick(self.kd), pick(self._B_given)
        return np.array([kd, kp]), np.array([B, kd, kp])

    def reset(self, step: StepData) -> None:
        """θ_n(0) = θ(0), θ̇_n(0) = θ̇(0), τ̂_f(0) = 0."""
        self._check_step(step)
        n = step.meas.q.shape[0]
        self._kp = self._vec(self.kp, n, "kp", "N*m/rad", positive=True)
        self._kd = self._vec(self.kd, n, "kd", "N*m*s/rad", positive=True)
        self._B = self._vec(self._B_given, n, "motor_inertia", "kg*m^2", positive=True)
        m = step.meas
        # θ_n(0) = θ(0), θ̇_n(0) = θ̇(0)
        a_th, a_w, _, _, size = second_order_state_layout(n)
        self._st = np.zeros(size)
        self._st[0] = 1.0
        self._st[a_th : a_th + n], self._st[a_w : a_w + n] = m.theta, m.dtheta
        self._par = np.concatenate([self._kp, self._kd, self._B, [float(self.compensate)]])
        self._kernel = second_order_kernel
        self._names = ("tau_f_hat", "theta_n", "e") + (("tau_comp",) if self.compensate else ())
        self._k = step.k - 1

    def update(self, step: StepData) -> Mapping[str, np.ndarray]:
        """Advance the nominal motor over [t_{k−1}, t_k] and return the estimate at t_k."""
        if not self._advance(step):
            return self._out
        return self._run_kernel(step)
