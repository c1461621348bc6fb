"""``integrator="implicit"``: the stiff joint coupling implicit, second order, one solve.

The flexible-joint plant, report eq. (21)/(23), is split into a stiff linear part and a
slow nonlinear part::

    B θ̈ = τ_m − τ_j − F(θ̇, z)                           (motor)
    M(q) q̈ = τ_j − b(q, q̇) + τ_ext,   b = C(q, q̇) q̇ + g(q)   (link)
    τ_j = K(θ − q) + D(θ̇ − q̇)

The stiff part is the spring K and damper D between motor and link (ω_max up to
several thousand rad/s on light wrists, so ω_max·h > 2 at 1 ms and the explicit
spring of ``"fast"``/``"symplectic"`` diverges) and the LuGre bristle (σ0 ~ 1e5). The
slow part is the variation of M(q) and the nonlinear effects b (gravity stiffness,
centripetal and Coriolis), with rates of tens of rad/s.

The scheme (a semi-implicit IMEX multistep method: Crank–Nicolson for the stiff
part, Adams–Bashforth 2 extrapolation for the slow part — "CNAB2", Ascher, Ruuth &
Wetton, SIAM J. Numer. Anal. 32 (1995) 797; the coefficient M(q) of the implicit
term extrapolated too, as in the semi-implicit multistep methods of Albi, Dimarco &
Pareschi, 2020). Over a step of length h from t_n, with v = q̇, w = θ̇, s = q̇⁺,
u = θ̇⁺ and an overbar for the mean of the start and end values::

    q⁺ = q + h (v + s)/2,            θ⁺ = θ + h (w + u)/2               (trapezoidal)
    M̃ (s − v) = h [τ̄_j − C̃ (v + s)/2 − g̃ + τ_ext]
    B (u − w) = h [τ_m − τ̄_j − F̄]
    τ̄_j = K (θ̄ − q̄) + D (w̄ − v̄)
        = Kδ + c (w − v) + c (u − s),   δ = θ − q,  c = hK/4 + D/2   (diagonal)
    X̃ = X_n + (X_n − X_{n−1})/2  for X = M, C, g   (≈ X at t_n + h/2, AB2-type)

M_n, C_n, g_n are the loop's one Pinocchio evaluation at the start of the step
(shared with the controller and the observers); M_{n−1}, C_{n−1}, g_{n−1} are the
previous step's, kept in a small history buffer. No second Pinocchio evaluation is
made. The Coriolis/centrifugal term is trapezoidal in the velocity with the
extrapolated matrix, C̃ (v + s)/2, rather than extrapolated as a whole (AB2 on
b = C q̇ + g): at the wrist speeds of a free panda (≈ 30 rad/s) the gyroscopic rates
are too fast for an explicit term — measured on the energy test below, AB2 on b gave
a 5 J (5 %) energy error over 10 s at 1 ms, the trapezoidal Coriolis term 0.07 J.
Re-measured for issue 24, with M̃ and g̃ as here and only C q̇ (from the O(n) recursion
of :mod:`fjr_pin.model.kinetics`) extrapolated by AB2: a secular trend of +5.04 J of
98 J over the same 10 s (the test allows 0.1 J). So this integrator keeps Pinocchio's
Coriolis matrix: it is the one part of a step that still needs C as a matrix.

Order. (s − v)/h = q̈(t_n + h/2) + O(h²), M̃ = M(t_n + h/2) + O(h²), C̃ and g̃
likewise, and τ̄_j and (v + s)/2 are trapezoidal means: every term of the link equation is its midpoint value
to O(h²), so the local error is O(h³) and the scheme is second order (the first step
of a run has no history and uses M_n, C_n, g_n: one O(h²) local error, which keeps
the global error O(h²)). Frozen M_n, C_n, g_n instead (no history) would be first
order: the local error h·(M q̈)˙·h/2 is O(h²). Measured (tests/test_implicit.py,
panda tracking a sine, error in q against Radau): 6.2e-5, 1.6e-5, 4.1e-6 rad at
dt = 1, 0.5, 0.25 ms, order 1.93 and 2.00 (the fast step: 8.5e-4 rad, order 1.0).

Stability. For constant M the stiff part is exactly the trapezoidal rule on the
linear system diag(M, B) ẍ + D' ẋ + K' x = 0, whose amplification factor
(1 + hλ/2)/(1 − hλ/2) has modulus 1 for every undamped mode and < 1 for every damped
one, for any h (A-stable): there is no ω h < 2 limit, and an undamped mode is neither
damped nor amplified (its frequency is warped, ω_h = (2/h) atan(ωh/2)). A physical
damping rate σ = ζω is reproduced as σ/(1 + (ωh/2)²) (less damping, never more).
Only the slow part is explicit (the extrapolated M̃, C̃, g̃; the |λ| h ≪ 1 of the
gravity stiffness at 1 ms).

One linear solve. The motor equation is diagonal, so it gives u affine in s per
joint::

    (B + hc + h f_b) u = B w + h [τ_m − Kδ − c (w − v) − f_a] + hc s  =>  u = a + β s,

with the friction over the step F̄ = f_a + f_b u (below). Substituted in the link
equation this leaves one n × n system for s, solved by LU (:func:`lu_factor_into`;
not symmetric because of C̃, but its symmetric part M̃ + hṀ/4 + diag(...) is positive
definite, so no pivoting is needed)::

    [M̃ + (h/2) C̃ + diag(hc (B + h f_b)/(B + hc + h f_b))] s
        = M̃ v − (h/2) C̃ v + h [Kδ + c (w − v) + c a − g̃ + τ_ext]

Friction (reusing the fast step's per-joint kernels of :mod:`fjr_pin.physics.friction`):

* LuGre: the bristle keeps the existing backward-Euler update with the nonlinear
  factor frozen at the start velocity (L-stable for the stiff relaxation
  σ0|w|/g(w)), driven by the mean velocity ū = (w + u)/2: z⁺ = (z + h ū)/d. Its force
  over the step is the discrete force of :func:`fjr_pin.physics.friction.lugre_linearize` at
  ū minus ½σ0 (z⁺ − z), i.e. σ0 (z + z⁺)/2 + σ1 (z⁺ − z)/h + σ2 ū: trapezoidal in the
  pre-sliding (stick) regime, where the bristle is a linear spring σ0, and the
  backward-Euler force where it slides (z on its slow manifold, z⁺ ≈ z).
* Smooth curves (Stribeck/Coulomb with ε > 0, viscous): the linearisation about w
  evaluated at ū, F0 + F1 ū (second order where the curve is smooth).
* Exact-sign Coulomb/Stribeck (set-valued at rest): the motor's stick/slip law of
  :func:`fjr_pin.physics.friction.friction_solve_joint` with the end velocity (first order at
  stick/slip transitions), the coupling to the links solved by a contracting
  fixed-point iteration (factor ≤ (hc)²/((B + hc)(M_jj + hc)) ≪ 1), one Cholesky each.

A rigid plant has no spring: ``implicit_step`` on a :class:`~fjr_pin.RigidPlant` is its
``fast_step`` (semi-implicit Euler, friction implicit: the stiff part of a rigid arm
is the friction, already implicit there), first order.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import register_jitable

from fjr_pin.model.arm import ModelTerms
from fjr_pin.physics.friction import (
    FRICTION_CUSTOM,
    FRICTION_LUGRE,
    FRICTION_NONE,
    friction_advance_into,
    friction_is_set_valued,
    friction_linearize_into,
    friction_solve_joint,
)
from fjr_pin.physics.plant import (
    StepOutput,
    back_substitute_into,
    flexible_state_layout,
    forward_substitute_into,
    joint_torque_into,
    spring_damper_torque,
    step_work_shape,
    symmetric_matvec_into,
)

__all__ = [
    "implicit_buffer_layout",
    "implicit_buffer_size",
    "implicit_flexible_step_into",
    "implicit_step",
    "lu_factor_into",
    "lu_solve_into",
]

#: Fixed-point tolerance and cap of the set-valued-friction coupling iteration.
SET_VALUED_TOL, SET_VALUED_MAX_ITERATIONS = 1e-13, 100


@register_jitable
def implicit_buffer_layout(n):
    """Offsets in the buffer of :func:`implicit_flexible_step_into`: (M_prev, C_prev,
    g_prev, Mt, A, vectors, end). buf[0] is the history flag; M_{n−1}, C_{n−1}, M̃, A
    are n × n, g_{n−1} n long, and the ten n-vectors rhs, a, beta, c, mv, fa, fb, gt,
    ubar, dens follow one another from ``vectors``."""
    nn = n * n
    o_M = 1
    o_C = o_M + nn
    o_g = o_C + nn
    o_Mt = o_g + n
    o_A = o_Mt + nn
    o_vec = o_A + nn
    return o_M, o_C, o_g, o_Mt, o_A, o_vec, o_vec + 10 * n


@register_jitable
def implicit_buffer_size(n: int) -> int:
    """Length of the history + scratch buffer of :func:`implicit_flexible_step_into`."""
    return implicit_buffer_layout(n)[6]


@njit(cache=True)
def lu_factor_into(A):
    """In-place LU factorisation without pivoting (unit lower L below, U on and above
    the diagonal; U's diagonal replaced by its reciprocal). Safe for the step's matrix,
    whose symmetric part M̃ + hṀ/4 + diag(shift) is positive definite; a zero pivot
    yields inf/NaN, which the loop's divergence check reports."""
    n = A.shape[0]
    for k in range(n):
        inv = 1.0 / A[k, k]
        A[k, k] = inv
        for i in range(k + 1, n):
            f = A[i, k] * inv
            A[i, k] = f
            for j in range(k + 1, n):
                A[i, j] -= f * A[k, j]


@njit(cache=True)
def lu_solve_into(A, b, x):
    """Solve with the factor of :func:`lu_factor_into`: x = A⁻¹ b (x may not alias b)."""
    forward_substitute_into(A, b, x, True)
    back_substitute_into(A, x)


@njit(cache=True)
def _link_matrix_into(M, C, g, h, have, v, M_prev, C_prev, g_prev, Mt, A, gt, mv):
    """M̃, C̃, g̃ at t_n + h/2 (AB2 from t_{n−1}, t_n; history ← t_n), A = M̃ + (h/2) C̃ and
    mv = −(h/2) C̃ v: the link system's matrix and the Coriolis part of its right side."""
    n = g.shape[0]
    for i in range(n):
        gi = g[i]
        gt[i] = gi + 0.5 * (gi - g_prev[i]) if have else gi
        g_prev[i] = gi
        s = 0.0
        for j in range(n):
            cij = C[i, j]
            ct = cij + 0.5 * (cij - C_prev[i, j]) if have else cij
            C_prev[i, j] = cij
            A[i, j] = 0.5 * h * ct
            s -= A[i, j] * v[j]
        mv[i] = s
        for j in range(i, n):
            m = M[i, j]
            Mt[i, j] = m + 0.5 * (m - M_prev[i, j]) if have else m
            M_prev[i, j] = m
        for j in range(n):  # M̃ of rows < i is complete, and of row i from j = i on
            A[i, j] += Mt[min(i, j), max(i, j)]


@njit(cache=True)
def _set_valued_solve_into(
    x, tau_m, tau_ext, K, B, D, fkind, ftable, h, A, mv, gt, c, rhs, s_old, s_new, u_new, tau_f,
    ubar,
):  # fmt: skip
    """q̇⁺, θ̇⁺ with set-valued motor friction: per-joint stick/slip, coupled by a fixed point."""
    n = K.shape[0]
    a_q, a_v, a_th, a_w, _ = flexible_state_layout(n)
    for i in range(n):
        c[i] = 0.25 * h * K[i] + 0.5 * D[i]
        A[i, i] += h * c[i]
        s_new[i] = x[a_v + i]
    lu_factor_into(A)
    converged = False
    # each pass solves the motors for the current q̇⁺; the last one (after convergence or
    # the cap) keeps their θ̇⁺ and friction, the others give the link system's rhs
    for it in range(SET_VALUED_MAX_ITERATIONS + 1):
        for i in range(n):
            w = x[a_w + i]
            jt = spring_damper_torque(K[i], c[i], x[a_q + i], x[a_v + i], x[a_th + i], w)
            r = B[i] * w + h * (tau_m[i] - jt + c[i] * s_new[i])
            ui, Fi = friction_solve_joint(fkind, ftable, i, B[i] + h * c[i], r, w, 0.0, h)
            rhs[i] = mv[i] + h * (jt + c[i] * ui - gt[i] + tau_ext[i])
            s_old[i] = s_new[i]
            u_new[i] = ui
            tau_f[i] = -Fi
            ubar[i] = ui
        if converged or it == SET_VALUED_MAX_ITERATIONS:
            return
        lu_solve_into(A, rhs, s_new)
        change, smax = 0.0, 0.0
        for i in range(n):
            change = max(change, abs(s_new[i] - s_old[i]))
            smax = max(smax, abs(s_new[i]))
        converged = change <= SET_VALUED_TOL * (1.0 + smax)


@njit(cache=True)
def _mean_friction_into(fkind, ftable, w, z, h, fa, fb, dens):
    """F0 + F1·θ̇⁺ about θ̇ (in fa, fb) -> F̄ = fa + fb·θ̇⁺, the friction over the step at ū
    (dens: LuGre's d at θ̇, from :func:`friction_linearize_into`)."""
    for i in range(w.shape[0]):
        f0, f1 = fa[i], fb[i]
        fa[i] = f0 + 0.5 * f1 * w[i]  # F0 + F1 ū
        fb[i] = 0.5 * f1
        if fkind == FRICTION_LUGRE:  # − ½σ0 (z⁺ − z), z⁺ = (z + h ū)/d
            s0, d = ftable[0, i], dens[i]
            fa[i] -= 0.5 * s0 * ((z[i] + 0.5 * h * w[i]) / d - z[i])
            fb[i] -= 0.25 * s0 * h / d


@njit(cache=True)
def _eliminate_motor_into(x, v, w, tau_m, tau_ext, K, B, D, h, A, mv, gt, fa, fb, a, beta, rhs):
    """θ̇⁺ = a + β q̇⁺ per joint from the motor equation, put into the link system A q̇⁺ = rhs."""
    n = K.shape[0]
    a_q, _, a_th, _, _ = flexible_state_layout(n)
    for i in range(n):
        ci = 0.25 * h * K[i] + 0.5 * D[i]
        jt = spring_damper_torque(K[i], ci, x[a_q + i], v[i], x[a_th + i], w[i])
        mu = B[i] + h * ci + h * fb[i]
        a[i] = (B[i] * w[i] + h * (tau_m[i] - jt - fa[i])) / mu
        beta[i] = h * ci / mu
        A[i, i] += h * ci * (B[i] + h * fb[i]) / mu
        rhs[i] = mv[i] + h * (jt + ci * a[i] - gt[i] + tau_ext[i])


@njit(cache=True)
def _motor_velocity_into(w, s_new, a, beta, fa, fb, u_new, tau_f, ubar):
    """θ̇⁺ = a + β q̇⁺, the friction −F̄ over the step and the mean velocity ū = (θ̇ + θ̇⁺)/2."""
    for i in range(w.shape[0]):
        ui = a[i] + beta[i] * s_new[i]
        u_new[i] = ui
        tau_f[i] = -(fa[i] + fb[i] * ui)
        ubar[i] = 0.5 * (w[i] + ui)


@njit(cache=True)
def implicit_flexible_step_into(
    x, tau_m, tau_ext, M, C, g, K, B, D, fkind, ftable, h, x_new, tau_f, tau_j, work, buf
):
    """One CNAB2 step of the flexible-joint plant (module doc), in place.

    Arguments as :func:`fjr_pin.physics.plant.flexible_step_into` (M [kg·m²] read from its
    upper triangle, C [kg·m²/s], g [N·m] at the start state; tau_f = −F̄ over the
    step [N·m]; tau_j at the start [N·m]; work: ``step_work_shape(n)``, with
    ``FRICTION_CUSTOM`` F0, F1 in work[0], work[1] and z⁺ left to the caller, who
    advances it with ū = (θ̇ + θ̇⁺)/2). buf: ``implicit_buffer_size(n)`` floats, zero
    before the first step of a run; buf[0] = 1 once it holds M, C, g of the previous
    step, which this step replaces with its own.
    """
    n = K.shape[0]
    o_M, o_C, o_g, o_Mt, o_A, o, _ = implicit_buffer_layout(n)
    M_prev = buf[o_M : o_M + n * n].reshape((n, n))
    C_prev = buf[o_C : o_C + n * n].reshape((n, n))
    Mt = buf[o_Mt : o_Mt + n * n].reshape((n, n))
    A = buf[o_A : o_A + n * n].reshape((n, n))
    g_prev = buf[o_g : o_g + n]
    rhs, a, beta = buf[o : o + n], buf[o + n : o + 2 * n], buf[o + 2 * n : o + 3 * n]
    c, mv, fa, fb = (
        buf[o + 3 * n : o + 4 * n], buf[o + 4 * n : o + 5 * n], buf[o + 5 * n : o + 6 * n],
        buf[o + 6 * n : o + 7 * n],
    )  # fmt: skip
    gt, ubar = buf[o + 7 * n : o + 8 * n], buf[o + 8 * n : o + 9 * n]
    dens = buf[o + 9 * n : o + 10 * n]  # LuGre's d at θ̇: one exp per joint and step
    a_q, a_v, a_th, a_w, a_z = flexible_state_layout(n)
    v, w, z = x[a_v : a_v + n], x[a_w : a_w + n], x[a_z:]
    s_new, u_new = x_new[a_v : a_v + n], x_new[a_w : a_w + n]
    # the slow part at t_n + h/2, extrapolated from t_{n-1} and t_n; A = M̃ + (h/2) C̃
    have = buf[0] != 0.0
    _link_matrix_into(M, C, g, h, have, v, M_prev, C_prev, g_prev, Mt, A, gt, mv)
    buf[0] = 1.0
    symmetric_matvec_into(Mt, v, rhs)
    for i in range(n):  # mv = M̃ v − (h/2) C̃ v
        mv[i] += rhs[i]
    joint_torque_into(x, K, D, tau_j)
    if fkind != FRICTION_CUSTOM and friction_is_set_valued(fkind, ftable):
        _set_valued_solve_into(
            x, tau_m, tau_ext, K, B, D, fkind, ftable, h, A, mv, gt, c, rhs, a, s_new, u_new,
            tau_f, ubar,
        )  # fmt: skip
    else:
        # F̄ = fa + fb·θ̇⁺: the friction over the step, affine in the end velocity
        if fkind == FRICTION_CUSTOM:
            fa[:], fb[:] = work[0, :n], work[1, :n]
        elif fkind == FRICTION_NONE:
            fa[:], fb[:] = 0.0, 0.0
        else:
            friction_linearize_into(fkind, ftable, w, z, h, fa, fb, True, dens)  # F0, F1 at w
        _mean_friction_into(fkind, ftable, w, z, h, fa, fb, dens)
        _eliminate_motor_into(x, v, w, tau_m, tau_ext, K, B, D, h, A, mv, gt, fa, fb, a, beta, rhs)
        lu_factor_into(A)
        lu_solve_into(A, rhs, s_new)
        _motor_velocity_into(w, s_new, a, beta, fa, fb, u_new, tau_f, ubar)
    for i in range(n):  # trapezoidal positions
        x_new[a_q + i] = x[a_q + i] + 0.5 * h * (v[i] + s_new[i])
        x_new[a_th + i] = x[a_th + i] + 0.5 * h * (w[i] + u_new[i])
    if fkind != FRICTION_CUSTOM:
        friction_advance_into(fkind, ftable, ubar, w, z, h, x_new[a_z:], dens)


class _History:
    """The previous step's M and b of one plant (Python path), and where it ended."""

    __slots__ = ("buf", "h", "x_end")

    def __init__(self, n: int):
        self.buf = np.zeros(implicit_buffer_size(n))
        self.h = None
        self.x_end = None


def implicit_step(plant, x, tau_m, tau_ext, terms: ModelTerms, h: float):
    """One step of ``integrator="implicit"`` (module doc); returns ``(x_new, StepOutput)``
    like the plant's ``fast_step``.

    Parameters
    ----------
    plant : FlexibleJointPlant or RigidPlant
        A rigid plant is advanced by its ``fast_step`` (no spring to treat implicitly).
    x : ndarray
        State at the start of the step (the plant's layout).
    tau_m, tau_ext : ndarray (nv,)
        Motor torque (held over the step) and external joint torque [N·m].
    terms : ModelTerms
        M, C, g at x (the loop's one Pinocchio evaluation of the step).
    h : float
        Step [s].

    The second-order extrapolation uses the previous call's M and b when this call
    continues it (x is exactly the state the previous call returned, same h); any
    other call (a new run, a jump in the state) starts afresh with M, b frozen.
    """
    if not plant.flexible:
        return plant.fast_step(x, tau_m, tau_ext, terms, h)
    n = plant.nv
    h = float(h)
    x = np.ascontiguousarray(x, dtype=float)
    hist = plant.__dict__.get("_implicit_history")
    if hist is None or hist.buf.shape[0] != implicit_buffer_size(n):
        hist = plant._implicit_history = _History(n)
    if hist.h != h or hist.x_end is None or not np.array_equal(hist.x_end, x):
        hist.buf[0] = 0.0
    _, v, _, w, z = plant.split(x)
    kind, table = plant._compiled_friction()
    work = np.zeros(step_work_shape(n))
    if kind == FRICTION_CUSTOM:
        work[0, :n], work[1, :n] = plant._friction_terms(w, z, h)
    x_new = np.empty_like(x)
    tau_f, tau_j = np.empty(n), np.empty(n)
    implicit_flexible_step_into(
        x,
        np.ascontiguousarray(tau_m, dtype=float),
        np.ascontiguousarray(tau_ext, dtype=float),
        terms.M,
        terms.C,
        terms.g,
        plant.K,
        plant.B,
        plant.D,
        kind,
        table,
        h,
        x_new,
        tau_f,
        tau_j,
        work,
        hist.buf,
    )
    if kind == FRICTION_CUSTOM:
        L = plant.layout
        ubar = 0.5 * (w + x_new[L["dtheta"]])
        x_new[L["z"]] = plant._friction_advance(ubar, w, z, h)
    hist.h, hist.x_end = h, x_new.copy()
    return x_new, StepOutput(tau_f=tau_f, tau_j=tau_j)
