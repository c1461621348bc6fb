"""Robust internal-loop compensator (RIC), report sec. II, eqs. (10)-(19), momentum form.

A copy of the nominal plant runs beside the real one; a compensator C(s) acts on
their difference. In momentum form (eq. 18), with the known part n of ṗ (see
:mod:`observers.dob`: n = Cᵀq̇ − g on the link side, −τ_j on the motor side):

    plant:  ṗ  = u_r + n + d − f_ric        copy:  ṗ̂ = u_r + n
    ṗ − ṗ̂ = d − f_ric,                       f_ric = C(s) E,   Ė = p − p̂,

where E = ∫(p − p̂) dt is the position-like error of eq. (17) (E = M(q − q̂) for a
constant inertia) and

    C(s) = k_D s + k_P + k_I / s                                           (eq. 17)

acting on E. Hence s² E = d − C E and the compensation force is

    f_ric = C/(s² + C·1) d = (k_D s² + k_P s + k_I)/(s³ + k_D s² + k_P s + k_I) d,

the RIC's "Q-filter" (eqs. 10-11, 14). C = L s ("gain L": f_ric = L (p − p̂),
eq. 18) gives f_ric = L/(s + L) d, the first-order LPF of eq. (12): the RIC is then
the first-order DOB. C = k_P + k_D s (PD) gives a 2-1 filter, PID a 3-2 filter
(k_D = 3/τ, k_P = 3/τ², k_I = 1/τ³ is the binomial Q_32 of time constant τ).

Two forms (``mode``), both exact discrete implementations at h = dt:

* ``"compensate"`` — eq. (18). f_ric is applied (``tau_comp`` = +f_ric, so the loop
  applies u = u_r − f_ric) and held over [t_k, t_{k+1}]. The copy is driven by the
  control input u_r = u_{k−1} + f_{k−1} (the applied torque ``step.tau_m_prev`` plus
  this observer's own held compensation, i.e. τ_c minus any *other* observer's
  compensation). Over the interval ṗ̂ is constant, p is linear in t between the
  measured samples, so p̂, E and ∫E are integrated in closed form (a matrix
  exponential of the copy's chain of integrators). The loop f → plant → f is a
  genuine sampled-data loop: for C = L, f_k = (1 − hL) f_{k−1} + hL r_k, with
  r_k the interval residual of :mod:`observers.dob`; stable for hL < 2.
* ``"estimate"`` — eq. (19), sec. II.C. u_ric = f_ric is fed to the copy only
  (ṗ̂ = u + n + f_ric, u the applied torque), never to the plant. The copy and the
  compensator are a closed loop in software, so they are integrated *continuously*
  within the interval by a matrix exponential, with p(t) the linear interpolation of
  the measured momentum (exact when ṗ is constant over the interval, i.e. for a
  held disturbance and n evaluated by the trapezoid rule like the DOB). The result
  is exactly the zero-order-hold discretisation of C/(s² + C) applied to the
  interval residual r_k: the same as a :class:`~observers.dob.DisturbanceObserver`
  with Q = C/(s² + C) discretised with ``method="zoh"`` (for C = L: the ZOH LPF
  with τ = 1/L), sample by sample.

At k = 0 the copy starts at the measured momentum, p̂(0) = p(0), and E = ∫E = 0,
so f_ric starts at zero whatever p(0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from numba.extending import register_jitable
from scipy import linalg

from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import CompiledSpec, StepData, call_observer_kernel
from fjr_pin.validation import joint_vector

from .dob import (
    KIND_INERTIA,
    KIND_MODEL,
    MODES,
    NominalMomentum,
    _check_choice,
    _check_dt,
    _check_name,
    nominal_momentum_into,
)

__all__ = ["Compensator", "RobustInternalLoopCompensator", "ric_kernel"]


@register_jitable
def ric_par_layout(n):
    """Offsets in the RIC kernel's par, and its size: (J_n, k_D, k_P, k_I, Φ, size);
    par = [kind, side, mass scale, compensate, J_n (n), k_D (n), k_P (n), k_I (n),
    Φ (n × 3 × 6, row-major: rows p̂, E, I of each joint's transition)]."""
    J = 4
    return J, J + n, J + 2 * n, J + 3 * n, J + 4 * n, J + 4 * n + 18 * n


@register_jitable
def ric_state_layout(n):
    """Offsets in the RIC kernel's st: (p_{k−1}, n_{k−1}, p̂, E, ∫E, f, scratch, size);
    st = [fresh, the six vectors of n, scratch (6)]."""
    return 1, 1 + n, 1 + 2 * n, 1 + 3 * n, 1 + 4 * n, 1 + 5 * n, 1 + 6 * n, 7 + 6 * n


@njit(cache=True)
def ric_kernel(k, dt, M, Cv, g, q, dq, theta, dtheta, tau_j, tau_m_prev, par, st, out):
    """One sample of the RIC (module doc, eqs. 17-19), compiled-observer protocol.

    Over [t_{k−1}, t_k] the copy's augmented state z = [p̂, E, ∫E, p_{k−1}, w, σ] of
    each joint advances by its transition Φ (``_transition``), with w the held input
    u + (n_{k−1} + n_k)/2 (+ f in compensate mode) and σ = (p_k − p_{k−1})/dt; then
    f = k_D (p − p̂) + k_P E + k_I ∫E. out = [f_ric, p, p̂, p − p̂] (+ [tau_comp = f]).
    """
    n = q.shape[0]
    a_j, a_kd, a_kp, a_ki, a_phi, _ = ric_par_layout(n)
    kind, motor, s, compensate = par[0], par[1] != 0.0, par[2], par[3] != 0.0
    s_p, s_n, s_ph, s_e, s_i, s_f, s_z, size = ric_state_layout(n)
    p = out[n : 2 * n]
    f_ric, p_hat_out, err = out[0:n], out[2 * n : 3 * n], out[3 * n : 4 * n]
    nn = out[3 * n : 4 * n]  # n_k lives in the error slot until the error is written
    nominal_momentum_into(kind, motor, s, par[a_j : a_j + n], M, Cv, g, dq, dtheta, tau_j, p, nn)
    z = st[s_z:size]
    fresh = st[0] != 0.0
    for i in range(n):
        if fresh:  # k = 0: p̂(0) = p(0), E = ∫E = 0 (st is zero there)
            st[s_ph + i] = p[i]
        else:
            w = tau_m_prev[i] + 0.5 * (nn[i] + st[s_n + i])
            if compensate:
                w = w + st[s_f + i]
            z[0], z[1], z[2] = st[s_ph + i], st[s_e + i], st[s_i + i]
            z[3], z[4], z[5] = st[s_p + i], w, (p[i] - st[s_p + i]) / dt
            b = a_phi + 18 * i
            for a in range(3):
                acc = 0.0
                for c in range(6):
                    acc += par[b + 6 * a + c] * z[c]
                if a == 0:
                    st[s_ph + i] = acc
                elif a == 1:
                    st[s_e + i] = acc
                else:
                    st[s_i + i] = acc
        st[s_p + i], st[s_n + i] = p[i], nn[i]
        e = p[i] - st[s_ph + i]
        f = par[a_kd + i] * e + par[a_kp + i] * st[s_e + i] + par[a_ki + i] * st[s_i + i]
        st[s_f + i] = f
        f_ric[i], p_hat_out[i], err[i] = f, st[s_ph + i], e
        if compensate:
            out[4 * n + i] = f
    st[0] = 0.0


@dataclass(frozen=True)
class Compensator:
    """The RIC compensator C(s) = k_D s + k_P + k_I/s on E = ∫(p − p̂) dt (eq. 17).

    Build it with :meth:`gain` (eq. 18), :meth:`pd` or :meth:`pid`. Gains are
    per joint (a scalar broadcasts). The error dynamics s³ + k_D s² + k_P s + k_I
    must be stable (checked): k_D > 0, and with k_I > 0 also k_D k_P > k_I.

    Attributes
    ----------
    kd : float or array_like
        Gain on p − p̂ = Ė (the L of eq. 18) [1/s].
    kp : float or array_like
        Gain on E [1/s²].
    ki : float or array_like
        Gain on ∫E [1/s³].
    """

    kd: Any
    kp: Any = 0.0
    ki: Any = 0.0

    def __post_init__(self):
        for name, unit in (("kd", "1/s"), ("kp", "1/s^2"), ("ki", "1/s^3")):
            value = getattr(self, name)
            joint_vector(
                value, max(np.size(value), 1), f"Compensator.{name}", unit, nonnegative=True
            )
        kd = np.atleast_1d(np.asarray(self.kd, dtype=float))
        if np.any(kd <= 0):
            raise ParameterError(
                f"Compensator.kd [1/s]: expected > 0 (the gain L on p - p_hat; without it "
                f"the error dynamics s^3 + kd s^2 + kp s + ki are not stable), got {kd}. "
                "Fix: pass a positive gain, e.g. Compensator.gain(L=100)."
            )
        shape = np.broadcast_shapes(*(np.shape(g) for g in (self.kd, self.kp, self.ki)))
        for j in range(int(np.prod(shape))):
            den = self.disturbance_tf(j)[1]
            poles = np.roots(den)
            if np.any(poles.real >= 0):
                raise ParameterError(
                    f"Compensator: the error dynamics {den.tolist()} (descending powers of s) "
                    f"are unstable, poles {np.round(poles, 6)}. Fix: with ki > 0 use kp > 0 "
                    "and kd*kp > ki."
                )

    @classmethod
    def gain(cls, L) -> Compensator:
        """C(s) = L s on E, i.e. f_ric = L (p − p̂) (eq. 18); f_ric = L/(s + L) d (eq. 12).

        L [1/s] > 0: the bandwidth of the equivalent LPF.
        """
        return cls(kd=L)

    @classmethod
    def pd(cls, kp, kd) -> Compensator:
        """C(s) = kp + kd s on E (PD, eq. 17): f_ric = (kd s + kp)/(s² + kd s + kp) d."""
        return cls(kd=kd, kp=kp)

    @classmethod
    def pid(cls, kp, ki, kd) -> Compensator:
        """C(s) = kp + ki/s + kd s on E (PID, eq. 17)."""
        return cls(kd=kd, kp=kp, ki=ki)

    def disturbance_tf(self, joint: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(num, den) of f_ric/d = C/(s² + C) for one joint, descending powers of s."""
        gains = (self.kd, self.kp, self.ki)
        shape = np.broadcast_shapes(*(np.shape(g) for g in gains))
        kd, kp, ki = (
            float(np.broadcast_to(np.asarray(g, dtype=float), shape).flat[joint]) for g in gains
        )
        if ki > 0:
            return np.array([kd, kp, ki]), np.array([1.0, kd, kp, ki])
        if kp > 0:
            return np.array([kd, kp]), np.array([1.0, kd, kp])
        return np.array([kd]), np.array([1.0, kd])


def _transition(kd: float, kp: float, ki: float, h: float, closed: bool) -> np.ndarray:
    """expm(A h) of the copy over one interval, augmented state z = [p̂, E, I, c, w, σ].

    c(t) = p(t) (linear: ċ = σ), w the held input of the copy, σ the slope of p.
    ``closed``: the copy is driven by w + f, f = kd (c − p̂) + kp E + ki I (eq. 19);
    otherwise by w alone (eq. 18, f held inside w).
    """
    A = np.zeros((6, 6))
    A[0, 4] = 1.0  # ṗ̂ = w (+ f)
    if closed:
        A[0, :4] += [-kd, kp, ki, kd]
    A[1, 0], A[1, 3] = -1.0, 1.0  # Ė = c − p̂
    A[2, 1] = 1.0  # İ = E
    A[3, 5] = 1.0  # ċ = σ
    return linalg.expm(A * h)


class RobustInternalLoopCompensator:
    """RIC in momentum form, report eqs. (10)-(19): f_ric = C(s) E, Ė = p − p̂.

    See the module docstring for the two exact discrete forms (``mode``).

    Parameters
    ----------
    dt : float
        Control period [s].
    compensator : Compensator or float
        C(s); a number L [1/s] means :meth:`Compensator.gain` (f_ric = L(p − p̂)).
    nominal : None, RobotArm, float or array_like
        The nominal plant copied by the RIC (see
        :class:`~observers.dob.NominalMomentum`).
    mode : {"compensate", "estimate"}
        Eq. (18): apply f_ric (``tau_comp``); eq. (19): feed it to the copy only.
    name : str
        Output prefix.
    side : {"link", "motor"}
        Link side (u the applied torque) or the motor of a flexible joint.
    mass_scale : float
        Scale of a rigid-body nominal model [-].

    Outputs: ``f_ric`` [N·m] (the estimate of d), ``tau_comp`` (compensate mode),
    ``p``, ``p_hat`` [N·m·s], ``error`` p − p̂ [N·m·s].

    Raises
    ------
    ParameterError
        For a bad gain, dt, mode, nominal model, or (compensate mode) a sampled
        loop that is unstable at this dt (e.g. L·dt >= 2 for C = L).
    """

    def __init__(
        self,
        dt: float,
        compensator,
        nominal=None,
        *,
        mode: str = "compensate",
        name: str = "ric",
        side: str = "link",
        mass_scale: float = 1.0,
    ):
        self.dt = _check_dt(dt)
        if not isinstance(compensator, Compensator):
            try:
                compensator = Compensator.gain(compensator)
            except ParameterError:
                raise
            except Exception:
                raise ParameterError(
                    "compensator: expected a Compensator (Compensator.gain(L), .pd, .pid) or "
                    f"a gain L [1/s] > 0, got {compensator!r}."
                ) from None
        self.compensator = compensator
        self.mode = _check_choice(mode, MODES, "mode")
        self.name = _check_name(name)
        self.model = NominalMomentum(nominal, side, mass_scale)
        self.side = self.model.side
        if self.mode == "compensate":
            self._check_sampled_loop()
        self._Phi = None

    def _gains(self, n: int):
        c = self.compensator
        return (
            joint_vector(c.kd, n, "Compensator.kd", "1/s"),
            joint_vector(c.kp, n, "Compensator.kp", "1/s^2"),
            joint_vector(c.ki, n, "Compensator.ki", "1/s^3"),
        )

    def _check_sampled_loop(self) -> None:
        """Raise if the eq. (18) sampled loop (P = P_n, d = 0) is unstable at dt.

        The error state [e, E, I] (e = p − p̂) maps linearly from one sample to the
        next; it is built by applying one step of the copy to the unit vectors.
        """
        n = max(
            np.size(self.compensator.kd), np.size(self.compensator.kp), np.size(self.compensator.ki)
        )
        for kd, kp, ki in zip(*self._gains(n), strict=True):
            Phi = _transition(kd, kp, ki, self.dt, closed=False)
            T = np.zeros((3, 3))
            for i in range(3):
                e, E, I = np.eye(3)[i]
                f = kd * e + kp * E + ki * I
                # plant: ṗ = u_r − f (d = 0, n = 0, u_r = 0); copy: ṗ̂ = u_r = 0
                z = Phi @ np.array([0.0, E, I, e, 0.0, -f])
                T[:, i] = [z[3] - z[0], z[1], z[2]]
            # E (I) do not feed back when kp = ki = 0 (ki = 0): their integrators are
            # uncoupled modes at z = 1 that f_ric never sees; keep the coupled block.
            m = 3 if ki > 0 else (2 if kp > 0 else 1)
            rho = float(np.max(np.abs(np.linalg.eigvals(T[:m, :m]))))
            if rho >= 1.0:
                raise ParameterError(
                    f"RobustInternalLoopCompensator: the sampled compensation loop (eq. 18) is "
                    f"unstable at dt = {self.dt} s with kd={kd}, kp={kp}, ki={ki} (spectral "
                    f"radius {rho:.4f} >= 1; for C = L it needs L*dt < 2). Fix: lower the "
                    "gains or dt, or use mode='estimate'."
                )

    def reset(self, step: StepData) -> None:
        """Start at ``step``: p̂(0) = p(0), E = ∫E = 0, f_ric = 0."""
        self.model.bind(step)
        n = self.model.nv
        kd, kp, ki = self._gains(n)
        closed = self.mode == "estimate"
        self._Phi = np.stack([_transition(kd[j], kp[j], ki[j], self.dt, closed) for j in range(n)])
        self._kd, self._kp, self._ki = kd, kp, ki
        m = self.model
        J = m._J if m.kind == "inertia" else np.ones(n)
        head = [KIND_INERTIA if m.kind == "inertia" else KIND_MODEL, float(m.side == "motor")]
        head += [m.mass_scale, float(self.mode == "compensate")]
        Phi = np.ascontiguousarray(self._Phi[:, :3, :]).ravel()
        self._par = np.concatenate([head, J, kd, kp, ki, Phi])
        # p̂(0) = p(0), E = ∫E = 0, f = 0: the kernel's first sample sets them (fresh)
        self._st = np.zeros(ric_state_layout(n)[-1])
        self._st[0] = 1.0
        self._names = ("f_ric", "p", "p_hat", "error") + (
            ("tau_comp",) if self.mode == "compensate" else ()
        )

    def update(self, step: StepData) -> dict[str, np.ndarray]:
        """Advance the copy over [t_{k−1}, t_k] and return f_ric(t_k)."""
        if self._Phi is None:
            raise ParameterError(
                f"{self.name}: update() before reset(). Fix: run it through fjr_pin.simulate "
                "or call reset(first_step) first."
            )
        terms = (
            self.model._arm.terms(step.meas.q, step.meas.dq)
            if self.model.kind == "arm"
            else step.terms
        )
        return call_observer_kernel(
            ric_kernel,
            step,
            terms,
            self.dt,
            self._par,
            self._st,
            self._names,
            coriolis="transpose",
        )

    def compiled_spec(self):
        """(kernel, par, st, output names) for the compiled loop; None (the Python loop)
        for a separate nominal arm, whose terms need Pinocchio calls of their own."""
        if self._Phi is None or self.model.kind == "arm":
            return None
        return CompiledSpec(
            ric_kernel, self._par, self._st.copy(), tuple(self._names), coriolis="transpose"
        )

    def compiled_sync(self, st, out, k) -> None:
        """Take the state back from a compiled run that ended at step k."""
        self._st[:] = st

    def __repr__(self) -> str:
        c = self.compensator
        return (
            f"RobustInternalLoopCompensator(dt={self.dt}, compensator=Compensator(kd={c.kd}, "
            f"kp={c.kp}, ki={c.ki}), nominal={self.model.describe()}, mode={self.mode!r}, "
            f"name={self.name!r}, side={self.side!r})"
        )
