"""Plants: the rigid arm with joint friction (eq. 20) and the flexible-joint arm (eq. 21/23).

A plant owns the equations of motion and three ways to advance them:

* :meth:`fast_step` — one semi-implicit Euler step of length h that reuses the
  model terms M, C, g the loop already computed at the current state (no Pinocchio
  call of its own), M q̇⁺ = M q̇ + h(τ − C q̇ − g). Its energy error is not only an
  O(h) oscillation: the explicit gyroscopic term makes a free, undamped arm drift
  at a rate first order in h (+0.76 J/s on a panda whose stiff spring modes are
  strongly excited, ω_max·h ≈ 1.25; +0.35 J/s at h/2). With any damping, friction or
  control this is negligible; for energy studies use :meth:`symplectic_step`
  (``integrator="symplectic"``) or the reference solver. Friction is implicit in
  the end-of-step velocity: through the
  model's ``linearize``/``advance`` pair (a stiff LuGre bristle, σ0 ~ 1e5, is stable
  at h = 1 ms), and as a set-valued stick/slip law for exact-sign Coulomb/Stribeck
  (:func:`fjr_pin.physics.friction.friction_solve_joint`), so a joint held below the static
  level really stays put. The spring is explicit (symplectic Euler): the scheme is
  stable while ω_max·h < 2, with ω_max the highest natural frequency of the
  linearised spring-inertia system (:meth:`max_frequency`); for the panda with
  K = 1e4 N·m/rad, B = 0.5 kg·m² that is ≈ 1.4 at 1 ms.
  The step itself is one compiled kernel (:func:`flexible_step_into`,
  :func:`rigid_step_into`, numba ``njit(cache=True)``) on float arrays; the compiled
  simulation loop (:mod:`fjr_pin.loop.fast`) calls the very same kernels.
* :meth:`derivative` — the continuous right-hand side ẋ = f(x, τ, τ_ext) (for RK4 and
  ``solve_ivp``), with :meth:`jacobian` the analytic ∂f/∂x (Pinocchio's ABA
  derivatives for the link side).

The state is one flat vector; :attr:`layout` names its slices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import scipy.linalg as sla
from numba import njit
from numba.extending import register_jitable

from fjr_pin.errors import ParameterError
from fjr_pin.model.arm import ModelTerms, RobotArm
from fjr_pin.physics.friction import (
    FRICTION_CUSTOM,
    friction_advance_into,
    friction_is_set_valued,
    friction_linearize_into,
    friction_solve_joint,
    friction_table,
)
from fjr_pin.physics.joints import FlexibleJoints
from fjr_pin.validation import friction_spec, joint_vector

# --------------------------------------------------------------------------- kernels
# One implementation of each step, on float arrays, compiled by numba; the Python
# methods below and the compiled loop of fjr_pin.loop.fast both call these.


@register_jitable
def rigid_state_layout(n):
    """Offsets of the parts of the rigid plant's state x = [q, q̇, z]: (q, q̇, z)."""
    return 0, n, 2 * n


@register_jitable
def flexible_state_layout(n):
    """Offsets of the parts of the flexible plant's state x = [q, q̇, θ, θ̇, z]:
    (q, q̇, θ, θ̇, z). The kernels and :attr:`Plant.layout` both follow it."""
    return 0, n, 2 * n, 3 * n, 4 * n


@register_jitable
def spring_damper_torque(k, d, q, v, th, w):
    """k(θ − q) + d(θ̇ − q̇) [N·m]: one joint's τ_j of eq. (21) for stiffness k [N·m/rad],
    damping d [N·m·s/rad], link q, q̇ and motor θ, θ̇ [rad, rad/s]."""
    return k * (th - q) + d * (w - v)


@njit(cache=True)
def joint_torque_into(x, K, D, tau_j):
    """τ_j = K(θ − q) + D(θ̇ − q̇) [N·m] from x = [q, q̇, θ, θ̇, ...], what a JTS measures."""
    n = K.shape[0]
    a_q, a_v, a_th, a_w, _ = flexible_state_layout(n)
    for i in range(n):
        tau_j[i] = spring_damper_torque(K[i], D[i], x[a_q + i], x[a_v + i], x[a_th + i], x[a_w + i])


@njit(cache=True)
def state_is_valid(x, n, flexible, max_velocity):
    """True when every entry of the state x = [q, q̇, (θ, θ̇,) z] is finite and no link
    (or motor) velocity exceeds ``max_velocity`` [rad/s]: the loops' divergence test."""
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    a_v = rigid_state_layout(n)[1]
    for i in range(a_v, a_v + n):  # link velocities
        if abs(x[i]) > max_velocity:
            return False
    if flexible:
        a_w = flexible_state_layout(n)[3]
        for i in range(a_w, a_w + n):  # motor velocities
            if abs(x[i]) > max_velocity:
                return False
    return True


@register_jitable
def step_work_shape(n: int) -> tuple[int, int]:
    """Shape of the scratch array the step kernels take for n joints: rows 0-5 the
    steps' vectors, rows 6 to 6 + n the Cholesky factor, row 6 + n LuGre's denominators
    (one exp per joint and step, shared by the friction's linearization and advance)."""
    return (7 + n, n)


@njit(cache=True)
def spd_solve_into(A, shift, b, x, L):
    """Solve (A + diag(shift)) x = b by Cholesky, reading A's upper triangle only.

    A (n, n) symmetric positive definite (e.g. M(q) [kg·m²]); L (n, n) scratch for
    the factor (its diagonal left holding 1/L_jj). A factor that is not positive definite yields NaN in x (the loop's
    divergence check then stops the run).
    """
    n = b.shape[0]
    # L's diagonal holds 1/L_jj: the solve then multiplies instead of dividing.
    for j in range(n):
        s = A[j, j] + shift[j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        inv = 1.0 / np.sqrt(s) if s > 0.0 else np.nan
        L[j, j] = inv
        for i in range(j + 1, n):
            s = A[j, i]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s * inv
    forward_substitute_into(L, b, x, False)
    back_substitute_into(L.T, x)


@njit(cache=True)
def forward_substitute_into(L, b, x, unit_diagonal):
    """x = L⁻¹ b for the lower triangle of L, whose diagonal holds 1/L_ii (or, with
    ``unit_diagonal``, L_ii = 1 and the diagonal is not read); x may not alias b."""
    for i in range(b.shape[0]):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s if unit_diagonal else s * L[i, i]


@njit(cache=True)
def back_substitute_into(U, x):
    """x ← U⁻¹ x in place for the upper triangle of U, whose diagonal holds 1/U_ii
    (a Cholesky factor passes L.T: U_ik = L_ki)."""
    n = x.shape[0]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= U[i, k] * x[k]
        x[i] = s * U[i, i]


@njit(cache=True)
def symmetric_row_dot(M, v, i):
    """(M v)_i for a symmetric M read from its upper triangle."""
    s = 0.0
    for j in range(v.shape[0]):
        s += M[min(i, j), max(i, j)] * v[j]
    return s


@njit(cache=True)
def symmetric_matvec_into(M, v, out):
    """out = M v for a symmetric M read from its upper triangle (e.g. p = M q̇)."""
    for i in range(v.shape[0]):
        out[i] = symmetric_row_dot(M, v, i)


@njit(cache=True)
def kick_torque_into(ct_dq, tau_ext, out):
    """out = τ_ext + Cᵀ q̇: the symplectic kick's momentum rate, eq. (34), enters the
    fast step as an external torque (with C q̇ = 0 there)."""
    for i in range(ct_dq.shape[0]):
        out[i] = tau_ext[i] + ct_dq[i]


@njit(cache=True)
def held_joints_into(fkind, ftable, flexible, v_kick, held):
    """held_i = 1 where the kick left a link joint stuck by set-valued friction.

    Exact-sign Coulomb/Stribeck friction on a rigid arm sticks a joint with q̇⁺ = 0
    exactly (:func:`fjr_pin.physics.friction.friction_solve_joint`); the drift must keep it
    there. A flexible plant's friction acts on the motors, never on the link joints the
    drift moves.
    """
    sticky = (not flexible) and friction_is_set_valued(fkind, ftable)
    for i in range(held.shape[0]):
        held[i] = 1.0 if sticky and ftable[5, i] == 0.0 and v_kick[i] == 0.0 else 0.0


@njit(cache=True)
def drift_iteration_into(M, p, q, h, q_new, v_new, zero, L, tol, held, A, rhs):
    """One fixed-point iteration of the symplectic drift q⁺ = q + h M(q⁺)⁻¹ p.

    M is M(q_new) [kg·m²]; v_new and q_new are updated in place. Joints with held_i = 1
    (stuck in the kick, :func:`held_joints_into`) keep q̇⁺ = 0: the free ones solve
    M_ff(q⁺) q̇_f⁺ = p_f, the held ones' momentum being taken by the friction (A, rhs:
    scratch (n, n) and (n,)). True when q_new moved by at most tol·(1 + max|q|) [rad].
    """
    n = q.shape[0]
    any_held = False
    for i in range(n):
        if held[i] != 0.0:
            any_held = True
    if any_held:
        for i in range(n):
            rhs[i] = 0.0 if held[i] != 0.0 else p[i]
            for j in range(i, n):
                if i == j:
                    A[i, i] = 1.0 if held[i] != 0.0 else M[i, i]
                else:
                    A[i, j] = 0.0 if held[i] != 0.0 or held[j] != 0.0 else M[i, j]
        spd_solve_into(A, zero, rhs, v_new, L)
    else:
        spd_solve_into(M, zero, p, v_new, L)
    change, qmax = 0.0, 0.0
    for i in range(q.shape[0]):
        q_next = q[i] + h * v_new[i]
        change = max(change, abs(q_next - q_new[i]))
        qmax = max(qmax, abs(q[i]))
        q_new[i] = q_next
    return change <= tol * (1.0 + qmax)


@njit(cache=True)
def hold_check_into(M, p, v_new, h, held, tau_f_kick, ftable, tau_f):
    """After the drift: the friction that held each held joint, or its release.

    Keeping q̇_i⁺ = 0 while the drift moves the other joints takes, beyond the kick's
    friction F_kick = −tau_f_kick, the momentum p_i − (M(q⁺) q̇⁺)_i: the joint's
    friction over the step is F_i = F_kick,i + (p_i − (M(q⁺) q̇⁺)_i)/h [N·m]. Where
    |F_i| <= F_s,i it sticks and tau_f_i = −F_i; where not, the friction cannot hold
    it and it is released (held_i = 0, tau_f_i = the kick's). True if any was released.
    """
    released = False
    n = p.shape[0]
    for i in range(n):
        tau_f[i] = tau_f_kick[i]
        if held[i] == 0.0:
            continue
        F = -tau_f_kick[i] + (p[i] - symmetric_row_dot(M, v_new, i)) / h
        if abs(F) <= ftable[1, i]:
            tau_f[i] = -F
        else:
            held[i] = 0.0
            released = True
    return released


@njit(cache=True)
def drift_finish_into(q, q_new, h, v_new):
    """q̇⁺ = (q⁺ − q)/h [rad/s]: the symplectic step's velocity after the drift."""
    for i in range(q.shape[0]):
        v_new[i] = (q_new[i] - q[i]) / h


#: Fixed-point tolerance (relative, on q [rad]) and iteration cap of the symplectic drift.
DRIFT_TOL, DRIFT_MAX_ITERATIONS = 1e-13, 30


def drift_sequence(mass_at_q_new, iterate, hold=None, max_iterations=DRIFT_MAX_ITERATIONS):
    """The symplectic step after its kick: drift to the fixed point, then the hold check.

    The one copy of this sequence, run by :meth:`Plant.symplectic_step` and by the
    compiled loop (:mod:`fjr_pin.loop.fast`). ``mass_at_q_new()`` computes M(q⁺) (one
    CRBA) where ``iterate()`` reads it; ``iterate()`` is one
    :func:`drift_iteration_into`, True when converged; ``hold()`` the
    :func:`hold_check_into` of joints held by set-valued friction, True when one was
    released (the drift then runs again without it), or None when no joint can be held.
    The caller then finishes with :func:`drift_finish_into`.
    """
    while True:
        for _ in range(max_iterations):
            mass_at_q_new()
            if iterate():
                break
        if hold is None or not hold():
            return


@njit(cache=True)
def _momentum_minus_coriolis_into(M, c_dq, v, h, mv):
    """mv = M v − h C q̇ (M read from its upper triangle; c_dq = C(q, q̇) q̇, the O(n)
    product of :mod:`fjr_pin.model.kinetics`, not the matrix)."""
    n = v.shape[0]
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += M[min(i, j), max(i, j)] * v[j]
        mv[i] = s - h * c_dq[i]


@njit(cache=True)
def flexible_step_into(
    x, tau_m, tau_ext, M, c_dq, g, K, B, D, fkind, ftable, h, x_new, tau_f, tau_j, work
):
    """One semi-implicit step of the flexible-joint plant (see ``fast_step``), in place.

    x = [q, q̇, θ, θ̇, z] -> x_new (must not alias x); tau_f = −F over the step [N·m];
    tau_j = K(θ − q) + D(θ̇ − q̇) at the start [N·m]. work: ``step_work_shape(n)``
    scratch; with ``fkind == FRICTION_CUSTOM`` work[0, :n], work[1, :n] must hold F0,
    F1 on entry and x_new's z part is left to the caller.
    """
    n = K.shape[0]
    F0, F1, rhs, mv, zero = work[0, :n], work[1, :n], work[2, :n], work[3, :n], work[4, :n]
    L, dens = work[6 : 6 + n, :n], work[6 + n, :n]
    a_q, a_v, a_th, a_w, a_z = flexible_state_layout(n)
    for i in range(n):
        zero[i] = 0.0
        q, v, th, w = x[a_q + i], x[a_v + i], x[a_th + i], x[a_w + i]
        spring = K[i] * (th - q)
        # Motor: (B + hD) θ̇⁺ = B θ̇ + h(τ_m − K(θ − q) + D q̇) − h F(θ̇⁺), friction implicit
        m = B[i] + h * D[i]
        r = B[i] * w + h * (tau_m[i] - spring + D[i] * v)
        if fkind == FRICTION_CUSTOM:
            w_new = (r - h * F0[i]) / (m + h * F1[i])
            F = F0[i] + F1[i] * w_new
        else:
            zi = x[a_z + i] if x.shape[0] > a_z else 0.0  # no state without friction
            w_new, F = friction_solve_joint(fkind, ftable, i, m, r, w, zi, h, dens)
        x_new[a_w + i] = w_new
        tau_f[i] = -F
        rhs[i] = h * (spring_damper_torque(K[i], D[i], q, v, th, w_new) - g[i] + tau_ext[i])
    # Link: M q̇⁺ = M q̇ + h(τ_j⁺ − C q̇ − g + τ_ext)
    _momentum_minus_coriolis_into(M, c_dq, x[a_v : a_v + n], h, mv)
    for i in range(n):
        rhs[i] += mv[i]
    joint_torque_into(x, K, D, tau_j)
    spd_solve_into(M, zero, rhs, x_new[a_v : a_v + n], L)
    for i in range(n):
        x_new[a_q + i] = x[a_q + i] + h * x_new[a_v + i]
        x_new[a_th + i] = x[a_th + i] + h * x_new[a_w + i]
    if fkind != FRICTION_CUSTOM:
        w, z = x[a_w : a_w + n], x[a_z:]
        friction_advance_into(fkind, ftable, x_new[a_w : a_w + n], w, z, h, x_new[a_z:], dens)


@njit(cache=True)
def rigid_step_into(
    x, tau, tau_ext, M, c_dq, g, fkind, ftable, h, x_new, tau_f, work, set_valued=True, curves=True
):
    """One semi-implicit step of the rigid plant with implicit friction, in place.

    M q̇⁺ = M q̇ + h(τ + τ_ext − C q̇ − g) − h F(q̇⁺),  q⁺ = q + h q̇⁺; x = [q, q̇, z].
    F affine in q̇⁺ (LuGre, smooth curves) is one linear solve; set-valued Coulomb /
    Stribeck friction (exact sign) couples the joints' stick/slip through M and is
    solved by projected Gauss–Seidel with the per-joint law of
    :func:`fjr_pin.physics.friction.friction_solve_joint`. work: ``step_work_shape(n)``;
    ``FRICTION_CUSTOM`` as in :func:`flexible_step_into`. ``set_valued``, ``curves``: None
    when the friction is known not to be set-valued / a curve (the compiled loop's
    :class:`fjr_pin.loop.fast.KernelVariant`): numba then prunes those laws from the kernel.
    """
    n = tau.shape[0]
    F0, F1, rhs, mv, F = work[0, :n], work[1, :n], work[2, :n], work[3, :n], work[4, :n]
    shift, dens = work[5, :n], work[6 + n, :n]
    L = work[6 : 6 + n, :n]
    a_q, a_v, a_z = rigid_state_layout(n)
    v, z, v_new = x[a_v : a_v + n], x[a_z:], x_new[a_v : a_v + n]
    _momentum_minus_coriolis_into(M, c_dq, v, h, mv)
    for i in range(n):
        rhs[i] = mv[i] + h * (tau[i] + tau_ext[i] - g[i])
    if (
        set_valued is not None
        and fkind != FRICTION_CUSTOM
        and friction_is_set_valued(fkind, ftable)
    ):
        for i in range(n):
            v_new[i] = v[i]
        for _sweep in range(200):
            change = 0.0
            for i in range(n):
                r = rhs[i]
                for j in range(n):
                    if j != i:
                        r -= M[min(i, j), max(i, j)] * v_new[j]
                vi, Fi = friction_solve_joint(fkind, ftable, i, M[i, i], r, v[i], 0.0, h)
                change = max(change, abs(vi - v_new[i]))
                v_new[i] = vi
                F[i] = Fi
            if change <= 1e-13 * (1.0 + np.max(np.abs(v_new))):
                break
    else:
        if fkind != FRICTION_CUSTOM:
            friction_linearize_into(fkind, ftable, v, z, h, F0, F1, curves, dens)
        for i in range(n):
            rhs[i] -= h * F0[i]
            shift[i] = h * F1[i]
        spd_solve_into(M, shift, rhs, v_new, L)
        for i in range(n):
            F[i] = F0[i] + F1[i] * v_new[i]
    for i in range(n):
        x_new[a_q + i] = x[a_q + i] + h * v_new[i]
        tau_f[i] = -F[i]
    if fkind != FRICTION_CUSTOM:  # LuGre is never set-valued: dens is filled above
        friction_advance_into(fkind, ftable, v_new, v, z, h, x_new[a_z:], dens)


def _layout(keys, offsets, n, nz) -> dict[str, slice]:
    """Plant.layout from a state-layout function's offsets (z last, nz long)."""
    return {k: slice(a, a + (nz if k == "z" else n)) for k, a in zip(keys, offsets, strict=True)}


@dataclass(frozen=True)
class StepOutput:
    """What a plant step reports besides the new state.

    tau_f : friction torque acting on the joint (rigid) or motor (flexible) [N·m],
        averaged over the step in the discrete sense (−F(v⁺)).
    tau_j : joint torque K(θ − q) + D(θ̇ − q̇) at the start of the step [N·m]
        (``None`` for a rigid plant).
    """

    tau_f: np.ndarray
    tau_j: np.ndarray | None


class Plant:
    """Base class of the plants :func:`fjr_pin.simulate` integrates (its contract).

    Like scipy's ``OdeSolver``, the base class holds what every plant shares and a
    subclass provides the equations. A subclass sets in ``__init__``:

    * ``arm`` (:class:`~fjr_pin.RobotArm`), ``friction`` (a friction model broadcast to
      the joints, or None) and the class attribute ``flexible`` (bool);
    * ``layout``: state key -> slice of the flat state x (keys ``"q"``, ``"dq"``,
      ``"z"``, and ``"theta"``, ``"dtheta"`` when flexible, in that order), ``nx``;

    and implements ``initial_state(q0, dq0, theta0, dtheta0, z0) -> x``,
    ``split(x)`` (views in layout order), ``positions(x) -> (q, q̇)``,
    ``joint_torque(x)`` (τ_j [N·m], None without a JTS), ``fast_step(x, tau, tau_ext,
    terms, h) -> (x_new, StepOutput)`` (the semi-implicit step on the shared model
    terms, no Pinocchio call), ``derivative(x, tau, tau_ext)`` and ``jacobian`` (for
    RK4 and ``solve_ivp``), ``energy(x)`` [J] and ``max_frequency(x)`` [rad/s] (for
    the divergence message). The base class adds :meth:`symplectic_step` on top of
    ``fast_step``. The compiled loop runs only the two built-in plants; any other
    subclass runs in the Python loop.
    """

    arm: RobotArm
    friction: object | None
    flexible: bool

    @property
    def nv(self) -> int:
        """Number of joints."""
        return self.arm.nv

    @property
    def nz(self) -> int:
        """Number of friction states (0 without friction or for stateless models)."""
        return 0 if self.friction is None else self.friction.n_states * self.nv

    def symplectic_step(
        self,
        x,
        tau,
        tau_ext,
        terms: ModelTerms,
        h: float,
        *,
        tol=DRIFT_TOL,
        max_iterations=DRIFT_MAX_ITERATIONS,
    ):
        """One symplectic Euler step in momentum form (energy error bounded, no drift).

        Symplectic Euler, variant B, for H(q, p) = ½ pᵀM(q)⁻¹p + V(q) (link side;
        motor side and friction as in :meth:`fast_step`)::

            kick:   p = M(q) q̇ + h(Cᵀ(q, q̇) q̇ − g(q) + τ + τ_ext) [− h F]
            drift:  q⁺ = q + h M(q⁺)⁻¹ p   (fixed point, one CRBA per iteration)
            q̇⁺ = (q⁺ − q)/h,  so that M(q⁺) q̇⁺ = p to ``tol``

        (Cᵀq̇ = ½ q̇ᵀ ∂M/∂q q̇ = −∂T/∂q, report eq. 34.) The kick is the fast step with
        C q̇ replaced by −Cᵀq̇, i.e. with the momentum rate of eq. (34); the drift's
        implicit M(q⁺) is what makes the map symplectic — with M(q) instead, a free
        panda's energy drifts by ≈ −2 J/s. Costs one CRBA per iteration (about 4–5
        for |M⁻¹| ~ 150 on the panda's wrist). With this step the report's momentum
        observer (Euler form) is the exact discrete momentum balance. A link joint
        the kick left stuck by set-valued (exact-sign Coulomb/Stribeck) friction stays
        at q̇ = 0 through the drift while the friction it then needs is within F_s, and
        that friction is what tau_f reports; beyond F_s it is released (it slips).
        """
        n = self.nv
        q = np.array(self.positions(x)[0], dtype=float)
        kick_terms = ModelTerms(
            q=terms.q, dq=terms.dq, M=terms.M, C=np.zeros((n, n)), g=terms.g,
            CT_dq=terms.CT_dq, p=terms.p, C_dq=np.zeros(n),
        )  # fmt: skip
        ext = np.empty(n)
        kick_torque_into(terms.CT_dq, np.ascontiguousarray(tau_ext, dtype=float), ext)
        x_new, out = self.fast_step(x, tau, ext, kick_terms, h)
        L = self.layout
        p = np.empty(n)  # the momentum after the kick (fast_step solved M v = p)
        symmetric_matvec_into(terms.M, np.ascontiguousarray(x_new[L["dq"]]), p)
        q_new = np.array(x_new[L["q"]], dtype=float)
        model, data = self.arm.model, self.arm.data
        zero, v_new, factor = np.zeros(n), np.empty(n), np.empty((n, n))
        held, A, rhs = np.empty(n), np.empty((n, n)), np.empty(n)
        fkind, ftable = self._compiled_friction()
        held_joints_into(fkind, ftable, self.flexible, np.ascontiguousarray(x_new[L["dq"]]), held)
        tau_f = np.array(out.tau_f, dtype=float)  # the kick's, unless a held joint's
        tau_f_kick = tau_f.copy()

        def iterate():
            return drift_iteration_into(
                data.M, p, q, h, q_new, v_new, zero, factor, tol, held, A, rhs
            )

        def hold():
            return hold_check_into(data.M, p, v_new, h, held, tau_f_kick, ftable, tau_f)

        drift_sequence(
            lambda: pin.crba(model, data, q_new), iterate,
            hold if self._may_hold() else None, max_iterations,
        )  # fmt: skip
        x_new[L["q"]] = q_new
        drift_finish_into(q, q_new, h, v_new)
        x_new[L["dq"]] = v_new
        return x_new, StepOutput(tau_f=tau_f, tau_j=out.tau_j)

    def _may_hold(self) -> bool:
        """True when the drift can hold a joint: set-valued friction on a rigid arm (a
        flexible plant's friction acts on the motors, not on the joints the drift moves)."""
        return not self.flexible and friction_is_set_valued(*self._compiled_friction())

    def _compiled_friction(self):
        """(kind, table) of the friction model for the compiled step (cached)."""
        info = getattr(self, "_fric_info", None)
        if info is None:
            info = friction_table(self.friction, self.nv)
            self._fric_info = info
        return info

    def _step_buffers(self, x, tau, tau_ext, v, z, h):
        n = self.nv
        x = np.ascontiguousarray(x, dtype=float)
        kind, table = self._compiled_friction()
        work = np.zeros(step_work_shape(n))
        if kind == FRICTION_CUSTOM:
            work[0, :n], work[1, :n] = self._friction_terms(v, z, h)
        x_new = np.empty_like(x)
        tau = np.ascontiguousarray(tau, dtype=float)
        tau_ext = np.ascontiguousarray(tau_ext, dtype=float)
        return x, tau, tau_ext, kind, table, work, x_new

    def _friction_terms(self, v, z, h):
        if self.friction is None:
            zero = np.zeros(self.nv)
            return zero, zero
        return self.friction.linearize(v, z, h)

    def _friction_advance(self, v_new, v, z, h):
        if self.friction is None or self.nz == 0:
            return z
        return self.friction.advance(v_new, v, z, h)

    def _friction_force(self, v, z):
        if self.friction is None:
            return np.zeros(self.nv)
        return self.friction.force(v, z)

    def _friction_zdot(self, v, z):
        if self.friction is None or self.nz == 0:
            return np.zeros(0)
        return self.friction.zdot(v, z)

    def _friction_partials(self, v, z):
        """Elementwise ∂F/∂v, ∂F/∂z, ∂ż/∂v, ∂ż/∂z by central differences.

        Friction is diagonal (joint i's force depends on joint i only), so two
        evaluations per partial give the whole diagonal.
        """
        n = self.nv
        if self.friction is None:
            zero = np.zeros(n)
            return zero, zero, zero, zero
        ev = 1e-7 * np.maximum(1.0, np.abs(v))
        dF_dv = (self.friction.force(v + ev, z) - self.friction.force(v - ev, z)) / (2 * ev)
        if self.nz == 0:
            zero = np.zeros(n)
            return dF_dv, zero, zero, zero
        ez = 1e-9 * np.maximum(1e-3, np.abs(z))
        dF_dz = (self.friction.force(v, z + ez) - self.friction.force(v, z - ez)) / (2 * ez)
        dzd_dv = (self.friction.zdot(v + ev, z) - self.friction.zdot(v - ev, z)) / (2 * ev)
        dzd_dz = (self.friction.zdot(v, z + ez) - self.friction.zdot(v, z - ez)) / (2 * ez)
        return dF_dv, dF_dz, dzd_dv, dzd_dz


class RigidPlant(Plant):
    """The rigid arm, report eq. (20), with optional joint friction::

        M(q) q̈ + C(q, q̇) q̇ + g(q) = τ + τ_f + τ_ext,   τ_f = −F(q̇, z)

    State x = [q, q̇, z].

    Parameters
    ----------
    arm : RobotArm
    friction : friction model or None
        Joint friction (e.g. :class:`fjr_pin.physics.friction.LuGre`), broadcast to every joint.
    """

    flexible = False

    def __repr__(self) -> str:
        from fjr_pin.validation import show_value

        return (
            f"RigidPlant(arm={self.arm.name!r} ({self.arm.nv} DOF), "
            f"friction={show_value(self.friction)})"
        )

    def __init__(self, arm: RobotArm, friction=None):
        if not isinstance(arm, RobotArm):
            raise ParameterError(f"arm: expected a fjr_pin.RobotArm, got {type(arm).__name__}.")
        self.arm = arm
        friction = friction_spec(friction, "RigidPlant(friction=...)")
        self.friction = friction.broadcast(arm.nv) if friction is not None else None
        self.layout = _layout(("q", "dq", "z"), rigid_state_layout(arm.nv), arm.nv, self.nz)
        self.nx = self.layout["z"].stop

    def initial_state(self, q0=None, dq0=None, theta0=None, dtheta0=None, z0=None) -> np.ndarray:
        """Flat initial state; q0 defaults to the neutral configuration, the rest to zero."""
        n = self.nv
        if theta0 is not None or dtheta0 is not None:
            raise ParameterError(
                "theta0/dtheta0 given for a rigid plant, which has no motor state. "
                "Fix: drop them or use FlexibleJointPlant."
            )
        q0 = self.arm.neutral() if q0 is None else joint_vector(q0, n, "q0", "rad", broadcast=False)
        dq0 = np.zeros(n) if dq0 is None else joint_vector(dq0, n, "dq0", "rad/s", broadcast=False)
        z = (
            np.zeros(self.nz)
            if z0 is None
            else joint_vector(z0, self.nz, "z0", "", broadcast=False)
        )
        return np.concatenate([q0, dq0, z])

    def split(self, x):
        """(q, q̇, z) views of a state vector."""
        L = self.layout
        return x[L["q"]], x[L["dq"]], x[L["z"]]

    def positions(self, x):
        """Link positions and velocities (q, q̇)."""
        return x[self.layout["q"]], x[self.layout["dq"]]

    def joint_torque(self, x):
        """No joint torque sensor on a rigid plant."""
        return None

    def fast_step(self, x, tau, tau_ext, terms: ModelTerms, h: float):
        """One semi-implicit Euler step with implicit friction.

        M q̇⁺ = M q̇ + h(τ + τ_ext − C q̇ − g) − h F(q̇⁺),  q⁺ = q + h q̇⁺,
        with F(q̇⁺) ≈ F0 + F1 q̇⁺ from the friction model over the step, or the
        set-valued stick/slip law for exact-sign Coulomb/Stribeck friction.
        """
        q, v, z = self.split(x)
        x, tau, tau_ext, kind, table, work, x_new = self._step_buffers(x, tau, tau_ext, v, z, h)
        tau_f = np.empty(self.nv)
        rigid_step_into(
            x, tau, tau_ext, terms.M, terms.C_dq, terms.g, kind, table, float(h), x_new, tau_f, work
        )
        if kind == FRICTION_CUSTOM:
            x_new[self.layout["z"]] = self._friction_advance(x_new[self.layout["dq"]], v, z, h)
        return x_new, StepOutput(tau_f=tau_f, tau_j=None)

    def derivative(self, x, tau, tau_ext) -> np.ndarray:
        """ẋ = [q̇, ABA(q, q̇, τ + τ_ext − F), ż]."""
        q, v, z = self.split(x)
        F = self._friction_force(v, z)
        a = pin.aba(self.arm.model, self.arm.data, q, v, tau + tau_ext - F)
        return np.concatenate([v, a, self._friction_zdot(v, z)])

    def jacobian(self, x, tau, tau_ext) -> np.ndarray:
        """Analytic ∂ẋ/∂x (ABA derivatives; friction partials elementwise)."""
        n, nz = self.nv, self.nz
        q, v, z = self.split(x)
        F = self._friction_force(v, z)
        m, d = self.arm.model, self.arm.data
        pin.computeABADerivatives(m, d, q, v, tau + tau_ext - F)
        Minv = np.triu(d.Minv) + np.triu(d.Minv, 1).T
        dF_dv, dF_dz, dzd_dv, dzd_dz = self._friction_partials(v, z)
        iq, iv, iz = (self.layout[k] for k in ("q", "dq", "z"))
        J = np.zeros((self.nx, self.nx))
        J[iq, iv] = np.eye(n)
        J[iv, iq] = d.ddq_dq
        J[iv, iv] = d.ddq_dv - Minv * dF_dv[None, :]
        if nz:
            J[iv, iz] = -Minv * dF_dz[None, :]
            J[iz, iv] = np.diag(dzd_dv)
            J[iz, iz] = np.diag(dzd_dz)
        return J

    def energy(self, x) -> dict[str, float]:
        """Kinetic and potential energy of the links [J]."""
        q, v, _ = self.split(x)
        kin = self.arm.kinetic_energy(q, v)
        pot = self.arm.potential_energy(q)
        return {"kinetic": kin, "potential": pot, "total": kin + pot}

    def max_frequency(self, x) -> float:
        """Highest natural frequency of the stiff parts [rad/s] (friction pre-sliding).

        For LuGre the bristles act as a spring σ0 in pre-sliding: ω² = eig(σ0 M⁻¹).
        """
        if self.friction is None or not hasattr(self.friction, "sigma0"):
            return 0.0
        q, _, _ = self.split(x)
        M = self.arm.mass_matrix(q)
        S = np.diag(np.asarray(self.friction.sigma0, dtype=float))
        return float(np.sqrt(np.max(np.abs(sla.eigh(S, M, eigvals_only=True)))))


class FlexibleJointPlant(Plant):
    """The flexible-joint arm, report eq. (21)/(23)::

        B θ̈ + τ_j = τ_m + τ_f,                 τ_f = −F(θ̇, z)
        M(q) q̈ + C(q, q̇) q̇ + g(q) = τ_j + τ_ext,  τ_j = K(θ − q) + D(θ̇ − q̇)

    State x = [q, q̇, θ, θ̇, z]; θ is the motor position reflected through the gear.

    Parameters
    ----------
    arm : RobotArm
    joints : FlexibleJoints
        K, B, D and motor friction (broadcast to the arm's joints).
    """

    flexible = True

    def __repr__(self) -> str:
        from fjr_pin.validation import show_value

        j = self.joints
        return (
            f"FlexibleJointPlant(arm={self.arm.name!r} ({self.arm.nv} DOF), "
            f"stiffness={show_value(j.K)}, motor_inertia={show_value(j.B)}, "
            f"damping={show_value(j.D)}, friction={show_value(self.friction)})"
        )

    def __init__(self, arm: RobotArm, joints: FlexibleJoints):
        if not isinstance(arm, RobotArm):
            raise ParameterError(f"arm: expected a fjr_pin.RobotArm, got {type(arm).__name__}.")
        if not isinstance(joints, FlexibleJoints):
            raise ParameterError(
                f"joints: expected fjr_pin.FlexibleJoints(stiffness, motor_inertia, ...), got "
                f"{type(joints).__name__}."
            )
        self.arm = arm
        self.joints = joints.broadcast(arm.nv)
        self.friction = self.joints.friction
        self.K, self.B, self.D = self.joints.K, self.joints.B, self.joints.D
        keys = ("q", "dq", "theta", "dtheta", "z")
        self.layout = _layout(keys, flexible_state_layout(arm.nv), arm.nv, self.nz)
        self.nx = self.layout["z"].stop

    def initial_state(self, q0=None, dq0=None, theta0=None, dtheta0=None, z0=None) -> np.ndarray:
        """Flat initial state.

        q0 defaults to neutral; θ0 to q0 + K⁻¹ g(q0), the spring deflection that holds
        the links still against gravity (so a run does not start with a spring jolt);
        velocities and friction states to zero.
        """
        n = self.nv
        q0 = self.arm.neutral() if q0 is None else joint_vector(q0, n, "q0", "rad", broadcast=False)
        dq0 = np.zeros(n) if dq0 is None else joint_vector(dq0, n, "dq0", "rad/s", broadcast=False)
        if theta0 is None:
            theta0 = q0 + self.arm.gravity_torque(q0) / self.K
        theta0 = joint_vector(theta0, n, "theta0", "rad", broadcast=False)
        dtheta0 = (
            dq0
            if dtheta0 is None
            else joint_vector(dtheta0, n, "dtheta0", "rad/s", broadcast=False)
        )
        z = (
            np.zeros(self.nz)
            if z0 is None
            else joint_vector(z0, self.nz, "z0", "", broadcast=False)
        )
        return np.concatenate([q0, dq0, theta0, dtheta0, z])

    def split(self, x):
        """(q, q̇, θ, θ̇, z) views of a state vector."""
        L = self.layout
        return x[L["q"]], x[L["dq"]], x[L["theta"]], x[L["dtheta"]], x[L["z"]]

    def positions(self, x):
        """Link positions and velocities (q, q̇)."""
        return x[self.layout["q"]], x[self.layout["dq"]]

    def joint_torque(self, x) -> np.ndarray:
        """τ_j = K(θ − q) + D(θ̇ − q̇) [N·m], what a joint torque sensor measures."""
        tau_j = np.empty(self.nv)
        joint_torque_into(np.ascontiguousarray(x, dtype=float), self.K, self.D, tau_j)
        return tau_j

    def fast_step(self, x, tau_m, tau_ext, terms: ModelTerms, h: float):
        """One semi-implicit Euler step; friction and spring damping implicit on the motor.

        Motor:  (B + hD) θ̇⁺ = B θ̇ + h(τ_m − K(θ − q) + D q̇) − h F(θ̇⁺)
        Link:   M q̇⁺ = M q̇ + h(τ_j⁺ − C q̇ − g + τ_ext),  τ_j⁺ = K(θ − q) + D(θ̇⁺ − q̇)
        then q⁺ = q + h q̇⁺, θ⁺ = θ + h θ̇⁺ (symplectic Euler for the spring).
        F(θ̇⁺) is affine (F0 + F1 θ̇⁺, LuGre and smooth curves) or the set-valued
        stick/slip law (exact-sign Coulomb/Stribeck), per joint since B is diagonal.
        """
        q, v, th, w, z = self.split(x)
        x, tau_m, tau_ext, kind, table, work, x_new = self._step_buffers(x, tau_m, tau_ext, w, z, h)
        n = self.nv
        tau_f, tau_j = np.empty(n), np.empty(n)
        flexible_step_into(
            x,
            tau_m,
            tau_ext,
            terms.M,
            terms.C_dq,
            terms.g,
            self.K,
            self.B,
            self.D,
            kind,
            table,
            float(h),
            x_new,
            tau_f,
            tau_j,
            work,
        )
        if kind == FRICTION_CUSTOM:
            x_new[self.layout["z"]] = self._friction_advance(x_new[self.layout["dtheta"]], w, z, h)
        return x_new, StepOutput(tau_f=tau_f, tau_j=tau_j)

    def derivative(self, x, tau_m, tau_ext) -> np.ndarray:
        """ẋ = [q̇, ABA(q, q̇, τ_j + τ_ext), θ̇, (τ_m − τ_j − F)/B, ż]."""
        q, v, th, w, z = self.split(x)
        tau_j = self.joint_torque(x)
        a = pin.aba(self.arm.model, self.arm.data, q, v, tau_j + tau_ext)
        F = self._friction_force(w, z)
        return np.concatenate([v, a, w, (tau_m - tau_j - F) / self.B, self._friction_zdot(w, z)])

    def jacobian(self, x, tau_m, tau_ext) -> np.ndarray:
        """Analytic ∂ẋ/∂x: ABA derivatives for the links, closed form for the motors."""
        n, nz = self.nv, self.nz
        q, v, th, w, z = self.split(x)
        K, B, D = self.K, self.B, self.D
        tau_j = self.joint_torque(x)
        m, d = self.arm.model, self.arm.data
        pin.computeABADerivatives(m, d, q, v, tau_j + tau_ext)
        Minv = np.triu(d.Minv) + np.triu(d.Minv, 1).T
        dF_dv, dF_dz, dzd_dv, dzd_dz = self._friction_partials(w, z)
        iq, iv, it, iw, iz = (self.layout[k] for k in ("q", "dq", "theta", "dtheta", "z"))
        J = np.zeros((self.nx, self.nx))
        J[iq, iv] = np.eye(n)
        J[iv, iq] = d.ddq_dq - Minv * K[None, :]
        J[iv, iv] = d.ddq_dv - Minv * D[None, :]
        J[iv, it] = Minv * K[None, :]
        J[iv, iw] = Minv * D[None, :]
        J[it, iw] = np.eye(n)
        J[iw, iq] = np.diag(K / B)
        J[iw, iv] = np.diag(D / B)
        J[iw, it] = np.diag(-K / B)
        J[iw, iw] = np.diag(-(D + dF_dv) / B)
        if nz:
            J[iw, iz] = np.diag(-dF_dz / B)
            J[iz, iw] = np.diag(dzd_dv)
            J[iz, iz] = np.diag(dzd_dz)
        return J

    def energy(self, x) -> dict[str, float]:
        """Link kinetic + potential, motor kinetic, spring energy [J]."""
        q, v, th, w, _ = self.split(x)
        kin = self.arm.kinetic_energy(q, v)
        pot = self.arm.potential_energy(q)
        motor = 0.5 * float(np.sum(self.B * w * w))
        spring = 0.5 * float(np.sum(self.K * (th - q) ** 2))
        return {
            "kinetic": kin,
            "potential": pot,
            "motor": motor,
            "spring": spring,
            "total": kin + pot + motor + spring,
        }

    def max_frequency(self, x) -> float:
        """ω_max [rad/s]: highest mode of diag(M, B) ẍ + [[K, −K], [−K, K + σ0]] x = 0.

        The explicit-spring fast step is stable for ω_max·h < 2.
        """
        n = self.nv
        q = self.split(x)[0]
        M = self.arm.mass_matrix(q)
        K = np.diag(self.K)
        S = np.zeros((n, n))
        if self.friction is not None and hasattr(self.friction, "sigma0"):
            S = np.diag(np.asarray(self.friction.sigma0, dtype=float))
        mass = sla.block_diag(M, np.diag(self.B))
        stiff = np.block([[K, -K], [-K, K + S]])
        return float(np.sqrt(np.max(np.abs(sla.eigh(stiff, mass, eigvals_only=True)))))


_PlantBase = Plant  # the former private name (kept for one release)
