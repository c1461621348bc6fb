"""Disturbance observer (DOB) in momentum form, report sec. I, eqs. (1)-(8).

The DOB estimates the lumped disturbance d of a plant P against a nominal model
P_n and, in ``mode="compensate"``, cancels it:

    d̂ = Q (P_n⁻¹ y − u),   u = u_r − d̂                                   (eqs. 3, 5)

and the closed loop obeys eq. (6): y = (P P_n / X_Q) u_r + (P_n (1 − Q)/X_Q) d with
X_Q = P_n + (P − P_n) Q.

Momentum form (no acceleration needed). For a multi-DOF arm with p = M(q) q̇ the
nominal plant is (Ṁ = C + Cᵀ)::

    ṗ = u + n + d,   n = Cᵀ q̇ − g        (link side, u = the applied torque τ)
    ṗ = u + n + d,   n = −τ_j,  p = B_n θ̇  (motor side of a flexible joint, the
                                           friction DOB: d = τ_f + model error)

so P_n⁻¹ y − u = ṗ − n − u and d̂ = Q(s)[s p − n − u] = (sQ)(s) p − Q(s)(u + n).
s·Q is proper only if Q has relative degree >= 1 (the LPF, the 3-1 filter of eq. 9);
a Q of relative degree 0 raises :class:`~fjr_pin.errors.ParameterError`.

Discrete implementation and its one-sample alignment (h = dt). The loop holds the
torque u_{k−1} = ``step.tau_m_prev`` over [t_{k−1}, t_k]. Integrating the nominal
plant over that interval gives the exact identity

    p_k − p_{k−1} = h u_{k−1} + ∫ n dt + ∫ d dt,

so the DOB forms the *interval residual*

    r_k = (p_k − p_{k−1})/h − u_{k−1} − (n_{k−1} + n_k)/2               (1)

which is the mean of d over [t_{k−1}, t_k]: exact for the held torque, trapezoidal
(error h² n̈/12) for n. For a disturbance that is itself held over the interval
(the loop's loads are), r_k = d_{k−1} exactly. This is the operator s acting on p
through the backward difference, paired with the hold of u; it is why the DOB does
not run a discretised s·Q on p (a Tustin s·Q would average u over two intervals,
which misaligns the held torque by half a sample and rings at z = −1). Then

    d̂_k = Q_d(r)_k,                                                      (2)

with Q_d the filter's own discretisation (see :mod:`observers.filters`). With
``method="zoh"`` the filter state is advanced with r_k *before* the output is read,
so d̂_k is exactly the continuous Q applied to the held residual at t_k: for a held
disturbance d̂_k = (Q * d_zoh)(t_k), the only lag being the one interval of
measurement inherent in (1). With ``"backward_euler"`` (the report's discrete LPF)
and ``"tustin"`` the filter's feedthrough already uses r_k.

d̂_k is applied over [t_k, t_{k+1}] (τ_m = τ_c − tau_comp); it uses u_{k−1}, never
u_k, so there is no algebraic loop. At k = 0 (no interval yet) r_0 = 0 and the filter
starts at rest, so d̂ starts at zero whatever the initial momentum p(0).

Nominal models (``nominal`` argument):

* ``None`` — the link-side rigid-body model of the plant, read from the shared
  ``step.terms`` (p, Cᵀq̇, g at the measured state): no extra Pinocchio call.
  ``mass_scale`` = s multiplies M, C and g (all linear in the inertial parameters):
  the nominal arm is the plant's arm with every link mass and inertia scaled by s.
* a :class:`~fjr_pin.RobotArm` — a different nominal arm (same joint count); its
  terms are computed at the measured state every step, which costs one CRBA, one
  Coriolis-matrix and one gravity evaluation per step on top of the loop's own.
* a number or length-nv array J_n — a constant (diagonal) inertia [kg·m²]: link side
  P_n(s) = 1/(J_n s²) from torque to position (1/(J_n s) to velocity), n = 0; motor
  side: the nominal motor inertia B_n [kg·m²] (required for ``side="motor"``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.extending import register_jitable

from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import CompiledSpec, StepData, call_observer_kernel
from fjr_pin.model.arm import RobotArm
from fjr_pin.validation import joint_vector, positive_scalar

from .filters import DiscreteLTIFilter, lti_step_into

__all__ = ["DisturbanceObserver", "NominalMomentum", "MODES", "SIDES"]

#: ``mode`` values: apply the estimate (``tau_comp``) or only report it.
MODES = ("compensate", "estimate")
#: ``side`` values: the link-side rigid-body plant, or the motor side of a flexible joint.
SIDES = ("link", "motor")


def _check_choice(value, choices, name: str) -> str:
    if not isinstance(value, str) or value not in choices:
        raise ParameterError(
            f"{name}: expected one of {list(choices)}, got {value!r}. "
            f"Fix: pass {name}={choices[0]!r} or {name}={choices[1]!r}."
        )
    return value


def _check_name(name) -> str:
    if not isinstance(name, str) or not name:
        raise ParameterError(
            f"name: expected a non-empty str (it prefixes the outputs in SimResult), got "
            f"{name!r}. Fix: pass e.g. name='dob'."
        )
    return name


def _check_dt(dt) -> float:
    return positive_scalar(dt, "dt", "s")


class NominalMomentum:
    """The nominal plant ṗ = u + n + d in momentum form (report eqs. 18, 27-28, 34).

    Evaluates, at one step, the nominal momentum p and the known part n of ṗ from
    measurements only (see the module docstring for the choices):

    * link side: p = s·M q̇, n = s·(Cᵀq̇ − g) (``nominal`` None or a RobotArm), or
      p = J_n q̇, n = 0 (``nominal`` a constant inertia);
    * motor side: p = B_n θ̇, n = −τ_j (measured joint torque).

    Shared by :class:`DisturbanceObserver` and
    :class:`~observers.ric.RobustInternalLoopCompensator`.

    Parameters
    ----------
    nominal : None, RobotArm, float or array_like (nv,)
        The nominal model; a number/array is an inertia [kg·m²] (J_n or B_n).
    side : {"link", "motor"}
        Which dynamics the observer models.
    mass_scale : float
        Scale s > 0 of the rigid-body nominal model (only with ``nominal`` None or
        a RobotArm) [-].
    """

    def __init__(self, nominal=None, side: str = "link", mass_scale: float = 1.0):
        self.side = _check_choice(side, SIDES, "side")
        self.mass_scale = positive_scalar(mass_scale, "mass_scale", "-")
        self._arm = None
        self._inertia = None
        if nominal is None:
            if self.side == "motor":
                raise ParameterError(
                    "nominal: side='motor' needs the nominal motor inertia B_n [kg*m^2], got "
                    "None. Fix: pass nominal=B_n (a number or one value per joint)."
                )
            self.kind = "model"
        elif isinstance(nominal, RobotArm):
            if self.side == "motor":
                raise ParameterError(
                    "nominal: a RobotArm describes the link side; side='motor' needs the "
                    "nominal motor inertia B_n [kg*m^2]. Fix: pass nominal=B_n."
                )
            self._arm = nominal
            self.kind = "arm"
        else:
            arr = np.asarray(nominal, dtype=float) if _is_numeric(nominal) else None
            if arr is None or arr.ndim > 1:
                raise ParameterError(
                    "nominal: expected None (the plant's model terms), a fjr_pin.RobotArm, or "
                    f"an inertia [kg*m^2] (a number or one per joint), got {nominal!r}."
                )
            joint_vector(arr, max(arr.size, 1), "nominal inertia", "kg*m^2", positive=True)
            self._inertia = arr
            self.kind = "inertia"
        if self.kind == "inertia" and self.mass_scale != 1.0:
            raise ParameterError(
                f"mass_scale: applies to a rigid-body nominal model (nominal None or a "
                f"RobotArm), got mass_scale={self.mass_scale} with a constant inertia. "
                "Fix: scale the inertia you pass instead."
            )
        self.nv: int | None = None
        self._J = None

    def bind(self, step: StepData) -> None:
        """Check the model against the first step (joint count, sensors) and fix nv."""
        n = step.meas.q.shape[0]
        if self.side == "motor" and not step.flexible:
            raise ParameterError(
                "side='motor' models the motor of a flexible joint (p = B_n dtheta, n = -tau_j) "
                "but the plant is rigid (no theta, tau_j). Fix: use side='link' or a "
                "FlexibleJointPlant."
            )
        if self.kind == "arm" and self._arm.nv != n:
            raise ParameterError(
                f"nominal arm {self._arm.name!r} has {self._arm.nv} joints but the plant has "
                f"{n}. Fix: pass a nominal RobotArm with the plant's {n} joints."
            )
        if self.kind == "inertia":
            if self._inertia.size not in (1, n):
                raise ParameterError(
                    f"nominal inertia [kg*m^2]: expected a number or {n} values (one per "
                    f"joint), got {self._inertia.size} values {self._inertia}. Fix: pass "
                    f"{n} values in the model's joint order."
                )
            self._J = joint_vector(
                self._inertia.reshape(-1)[0] if self._inertia.size == 1 else self._inertia,
                n,
                "nominal inertia",
                "kg*m^2",
                positive=True,
            )
        self.nv = n

    def evaluate(self, step: StepData) -> tuple[np.ndarray, np.ndarray]:
        """(p, n) at this step [N·m·s], [N·m]: the nominal momentum and known ṗ part."""
        m = step.meas
        if self.kind == "inertia":
            if self.side == "motor":
                return self._J * m.dtheta, -np.asarray(m.tau_j, dtype=float)
            return self._J * m.dq, np.zeros(self.nv)
        terms = step.terms if self.kind == "model" else self._arm.terms(m.q, m.dq)
        s = self.mass_scale
        if s == 1.0:
            return terms.p.copy(), terms.CT_dq - terms.g
        return s * terms.p, s * (terms.CT_dq - terms.g)

    def describe(self) -> str:
        """One-line description of the nominal plant."""
        if self.kind == "model":
            extra = f" x {self.mass_scale}" if self.mass_scale != 1.0 else ""
            return f"plant model terms{extra}"
        if self.kind == "arm":
            extra = f" x {self.mass_scale}" if self.mass_scale != 1.0 else ""
            return f"nominal arm {self._arm.name!r}{extra}"
        what = "B_n" if self.side == "motor" else "J_n"
        return f"{what} = {self._inertia.tolist()}"


def _is_numeric(value) -> bool:
    try:
        np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return False
    return True


def check_q_filter(q_filter, dt: float, who: str) -> DiscreteLTIFilter:
    """Validate a Q-filter template for a momentum-form observer and return it.

    Requires a :class:`~observers.filters.DiscreteLTIFilter` built for ``dt``, with
    relative degree >= 1 (so s·Q, i.e. Q·P_n⁻¹ with P_n = 1/(J s), is proper) and
    unit DC gain (Q(0) = 1).
    """
    if not isinstance(q_filter, DiscreteLTIFilter):
        raise ParameterError(
            f"{who}.q_filter: expected a Q-filter from observers.filters (LowPassFilter, "
            f"BinomialFilter, binomial_31 or DiscreteLTIFilter), got {type(q_filter).__name__}. "
            "Fix: e.g. q_filter=LowPassFilter(tau=0.01, dt=dt, nv=1)."
        )
    if not math.isclose(q_filter.dt, dt, rel_tol=1e-9, abs_tol=0.0):
        raise ParameterError(
            f"{who}.q_filter was built for dt = {q_filter.dt} s but the observer for dt = {dt} s. "
            "Fix: build the filter with the observer's dt."
        )
    if q_filter.relative_degree < 1:
        raise ParameterError(
            f"{who}.q_filter: Q·P_n⁻¹ = s·Q(s)·J_n is improper for a Q of relative degree "
            f"{q_filter.relative_degree} (num {q_filter.num.tolist()}, den "
            f"{q_filter.den.tolist()}); the momentum-form DOB needs relative degree >= 1. "
            "Fix: use a strictly proper Q such as LowPassFilter or binomial_31."
        )
    poles = q_filter.poles
    if np.any(poles.real >= 0):
        raise ParameterError(
            f"{who}.q_filter: Q(s) = {q_filter.num.tolist()}/{q_filter.den.tolist()} has pole(s) "
            f"{[complex(np.round(p, 6)) for p in poles if p.real >= 0]} with real part >= 0; "
            "a Q-filter must be strictly stable (d_hat would drift or grow). Fix: e.g. "
            "LowPassFilter(tau, dt, nv) with tau > 0."
        )
    dc = q_filter.num[-1] / q_filter.den[-1]
    if not math.isclose(dc, 1.0, rel_tol=1e-9, abs_tol=1e-12):
        raise ParameterError(
            f"{who}.q_filter: expected unit DC gain Q(0) = 1 (else a constant disturbance "
            f"leaves (1 - Q(0))·d), got Q(0) = {dc:.6g}. Fix: normalise the numerator."
        )
    if q_filter.fastest_pole > q_filter.nyquist:
        raise ParameterError(
            f"{who}.q_filter: its fastest pole, {q_filter.fastest_pole:.4g} rad/s, is above the "
            f"loop's Nyquist frequency pi/dt = {q_filter.nyquist:.4g} rad/s (dt = {dt:g} s): the "
            "discrete filter cannot be the Q(s) asked for. Fix: a slower filter (for a "
            f"LowPassFilter tau >= dt/pi = {dt / math.pi:.3g} s; a few dt is usual) or a "
            "smaller dt."
        )
    return q_filter


#: Nominal-model codes of the DOB kernel's parameter vector.
KIND_MODEL, KIND_INERTIA = 0.0, 1.0


@register_jitable
def dob_state_layout(n, order):
    """Where each part of the DOB's state st starts, and its size.

    st = [fresh, p_{k−1}, n_{k−1}, X (order x n, the Q-filter state), scratch (order),
    n_k (n)]; returns (p, n, X, scratch, n_k, size) offsets, for ``reset`` and the kernel.
    """
    p = 1
    nprev = p + n
    X = nprev + n
    tmp = X + order * n
    nn = tmp + order
    return p, nprev, X, tmp, nn, nn + n


@njit(cache=True)
def nominal_momentum_into(kind, motor, s, J, M, Cv, g, dq, dtheta, tau_j, p, nn):
    """(p, n) of :meth:`NominalMomentum.evaluate` in place [N·m·s], [N·m].

    kind "inertia": link p = J_n q̇, n = 0; motor p = J_n θ̇, n = −τ_j. Kind "model":
    p = s M q̇, n = s (Cᵀq̇ − g) from the terms M, Cv = [C q̇; Cᵀq̇], g at the measured
    state.
    """
    n = dq.shape[0]
    for i in range(n):
        if kind == KIND_INERTIA:
            if motor:
                p[i], nn[i] = J[i] * dtheta[i], -tau_j[i]
            else:
                p[i], nn[i] = J[i] * dq[i], 0.0
        else:  # the rigid-body model: p = s M q̇, n = s (Cᵀq̇ − g)
            sp = 0.0
            for j in range(n):
                sp += M[i, j] * dq[j]
            p[i], nn[i] = sp, Cv[1, i] - g[i]
            if s != 1.0:
                p[i], nn[i] = s * p[i], s * nn[i]


@njit(cache=True)
def dob_kernel(k, dt, M, Cv, g, q, dq, theta, dtheta, tau_j, tau_m_prev, par, st, out):
    """One sample of the momentum-form DOB (module doc, eqs. 1-2), compiled-observer protocol.

    par = [kind, side, mass scale s, compensate, read after, order, D, J_n (n),
    Φ (order², row-major), B (order), C (order)]; st = [fresh, p_{k−1} (n), n_{k−1} (n),
    filter state X (order·n, row-major (order, n)), scratch (order + n)];
    out = [d̂, r, p] (+ [tau_comp = d̂] when compensating). M, C, g are the nominal
    model's terms at the measured state (kind "model"); J_n is the constant inertia
    (kind "inertia", link: p = J_n q̇, n = 0; motor: p = J_n θ̇, n = −τ_j).
    """
    n = q.shape[0]
    kind, motor, s = par[0], par[1] != 0.0, par[2]
    compensate, read_after, order = par[3] != 0.0, par[4] != 0.0, int(par[5])
    Dd = par[6]
    J = par[7 : 7 + n]
    a = 7 + n
    Phi = par[a : a + order * order].reshape((order, order))
    a += order * order
    B = par[a : a + order]
    Cd = par[a + order : a + 2 * order]
    a_p, a_n, a_x, a_tmp, a_nn, size = dob_state_layout(n, order)
    p_prev, n_prev = st[a_p : a_p + n], st[a_n : a_n + n]
    X = st[a_x : a_x + order * n].reshape((order, n))
    tmp = st[a_tmp : a_tmp + order]
    nn = st[a_nn:size]
    d_hat, r, p = out[0:n], out[n : 2 * n], out[2 * n : 3 * n]
    nominal_momentum_into(kind, motor, s, J, M, Cv, g, dq, dtheta, tau_j, p, nn)
    for i in range(n):
        if st[0] != 0.0:  # k = 0: no interval has elapsed
            r[i] = 0.0
        else:
            r[i] = (p[i] - p_prev[i]) / dt - tau_m_prev[i] - 0.5 * (nn[i] + n_prev[i])
    st[0] = 0.0
    lti_step_into(Phi, B, Cd, Dd, X, r, d_hat, tmp, read_after)
    for i in range(n):
        p_prev[i], n_prev[i] = p[i], nn[i]
        if compensate:
            out[3 * n + i] = d_hat[i]


class DisturbanceObserver:
    """Momentum-form disturbance observer d̂ = Q(P_n⁻¹y − u), report eqs. (1)-(8).

    Per step (module docstring, eqs. 1-2): r_k = (p_k − p_{k−1})/dt − u_{k−1} −
    (n_{k−1} + n_k)/2 and d̂_k = Q_d(r)_k; in ``mode="compensate"`` the loop applies
    τ_m = τ_c − d̂ (u = u_r − d̂, eq. 5), so ``tau_comp`` = +d̂.

    Parameters
    ----------
    dt : float
        Control period [s] (the loop refuses a different one).
    q_filter : observers.filters.DiscreteLTIFilter
        The Q-filter (its num/den and method are used; it serves as a template and is
        not modified; the observer builds its own copy for the plant's joint count).
        Must have relative degree >= 1 and Q(0) = 1; its dt must equal ``dt``.
    nominal : None, RobotArm, float or array_like
        The nominal plant P_n (see :class:`NominalMomentum`): None = the plant's own
        model terms; a RobotArm = a different nominal arm (extra Pinocchio calls); a
        number/array = a constant inertia J_n (link) or B_n (motor) [kg·m²].
    mode : {"compensate", "estimate"}
        Output ``tau_comp`` (compensate) or only the estimate.
    name : str
        Output prefix in :class:`~fjr_pin.SimResult`.
    side : {"link", "motor"}
        ``"link"``: ṗ = u + Cᵀq̇ − g + d with u the applied torque (for a flexible
        plant this lumps the joint dynamics into d); ``"motor"``: the motor of a
        flexible joint, B_n θ̈ = u − τ_j + d (the friction DOB).
    mass_scale : float
        Scale of a rigid-body nominal model (M, C, g) [-]; 1 = exact model.

    Outputs (per step): ``d_hat`` [N·m]; ``tau_comp`` [N·m] (compensate mode);
    ``residual`` r_k [N·m], the unfiltered P_n⁻¹y − u; ``p`` the nominal momentum
    [N·m·s].
    """

    def __init__(
        self,
        dt: float,
        q_filter: DiscreteLTIFilter,
        nominal=None,
        *,
        mode: str = "compensate",
        name: str = "dob",
        side: str = "link",
        mass_scale: float = 1.0,
    ):
        self.dt = _check_dt(dt)
        self.q_filter = check_q_filter(q_filter, self.dt, "DisturbanceObserver")
        self.mode = _check_choice(mode, MODES, "mode")
        self.name = _check_name(name)
        self.model = NominalMomentum(nominal, side, mass_scale)
        self.side = self.model.side
        self._par = None
        self._st = None
        self._names = ("d_hat", "residual", "p") + (("tau_comp",) if mode == "compensate" else ())

    def reset(self, step: StepData) -> None:
        """Start a run at ``step``: check the joint count, zero the filter (d̂_0 = 0)."""
        self.model.bind(step)
        n = self.model.nv
        f = DiscreteLTIFilter(
            self.q_filter.num, self.q_filter.den, self.dt, n, self.q_filter.method
        )
        order = f.Phi.shape[0]
        m = self.model
        J = m._J if m.kind == "inertia" else np.ones(n)
        self._par = np.concatenate(
            [
                [KIND_INERTIA if m.kind == "inertia" else KIND_MODEL, float(m.side == "motor")],
                [m.mass_scale, float(self.mode == "compensate"), float(f.method == "zoh")],
                [float(order), f.D],
                J,
                np.ascontiguousarray(f.Phi).ravel(),
                f.B,
                f.C,
            ]
        )
        self._st = np.zeros(dob_state_layout(n, order)[-1])
        self._st[0] = 1.0

    def _terms(self, step: StepData):
        """The model terms the kernel reads: the loop's, or the nominal arm's own."""
        if self.model.kind == "arm":
            return self.model._arm.terms(step.meas.q, step.meas.dq)
        return step.terms

    def update(self, step: StepData) -> dict[str, np.ndarray]:
        """Advance to t_k: residual (eq. 1 of the module doc), filter, outputs."""
        if self._st is None:
            raise ParameterError(
                f"{self.name}: update() before reset(). Fix: run it through fjr_pin.simulate "
                "or call reset(first_step) first."
            )
        return call_observer_kernel(
            dob_kernel,
            step,
            self._terms(step),
            self.dt,
            self._par,
            self._st,
            self._names,
            coriolis="transpose",
        )

    def compiled_spec(self):
        """(kernel, par, st, output names) for the compiled loop; None (the Python loop)
        for a separate nominal arm, whose terms need Pinocchio calls of their own."""
        if self._st is None or self.model.kind == "arm":
            return None
        return CompiledSpec(
            dob_kernel, self._par, self._st.copy(), tuple(self._names), coriolis="transpose"
        )

    def compiled_sync(self, st, out, k) -> None:
        """Take the state back from a compiled run that ended at step k (the outputs
        ``out`` are in the result; the DOB keeps none)."""
        self._st[:] = st

    def __repr__(self) -> str:
        return (
            f"DisturbanceObserver(dt={self.dt}, q_filter={self.q_filter!r}, "
            f"nominal={self.model.describe()}, mode={self.mode!r}, name={self.name!r}, "
            f"side={self.side!r})"
        )
