"""C(q, q̇) q̇, Cᵀ(q, q̇) q̇ and g(q) in O(n), without the Coriolis matrix.

The step needs the Coriolis/centrifugal matrix only through two products: the plant
needs C q̇ (the nonlinear effects b = C q̇ + g), the momentum residual Cᵀq̇ (report
eq. 34). Pinocchio's ``computeCoriolisMatrix`` writes every entry of C, O(n²); both
products have O(n) recursions (issue 24). With everything expressed in the world
frame at the world origin (spatial vectors [linear; angular], Pinocchio's order), for
joint i with motion subspace S_i, subtree ``sub(i)`` and body velocities v_j:

    v_i = v_parent + S_i q̇_i
    h_i = Σ_{j ∈ sub(i)} I_j v_j                    (the subtree's momentum)
    (Cᵀq̇)_i = (v_i × S_i) · h_i                     (× motion cross product)
    a_i = a_parent + v_i × S_i q̇_i                   (RNEA, q̈ = 0, no gravity)
    (C q̇)_i = S_i · Σ_{j ∈ sub(i)} (I_j a_j + v_j ×* I_j v_j)
    g_i = −S_i · [m_sub g₀ ; (m c)_sub × g₀]         (the subtree's weight)

The Cᵀq̇ identity: for any C with Ṁ = C + Cᵀ, Cᵀq̇ = ∂T/∂q (T = ½ q̇ᵀ M q̇); moving
joint i alone changes the kinetic energy of its subtree at the rate (v_i × S_i)·h_i
(H. Wang, ASME J. Dyn. Sys. Meas. Control 2012; the "Hamiltonian dynamics" of
spatial_v2_extended). Pinocchio's own ``computeCentroidalMomentum`` leaves the same
h_i in ``data.h``; here the whole pass is one numba kernel on the model's constants
(:class:`ArmKinetics`), so the compiled loop calls it without leaving compiled code.

The matrix itself (:func:`coriolis_matrix_after`, for code that needs C, e.g. the
trapezoidal Coriolis term of ``integrator="implicit"``) follows Pinocchio's
``computeCoriolisMatrix`` (the same C, Ṁ = C + Cᵀ, to round-off) on the quantities the
pass above leaves: with Y_i the composite inertia of joint i's subtree, J_i = S_i,
J̇_i = v_i × S_i and B_i = ½ Ẏ_i + ½ (· ×* h_i) (Pinocchio's ``B = Y.variation(½ v) +
(½ h)×*`` summed over the subtree; Ẏ = v ×* Y − Y v× is the time derivative of a
body's inertia in the world frame, an inertia of zero mass: first moment m ċ,
rotational part İ_O), with F_j = Y_j J̇_j + B_j J_j,

    C_ij = J_i · F_j                           for j in the subtree of i,
    C_ij = (Y_i J_i) · J̇_j + (B_iᵀ J_i) · J_j   for j an ancestor of i,
    C_ij = 0                                   otherwise,

O(n²) in all (n² entries) but O(n) work per joint, without 6×6 matrices.

The same placements give the joint Jacobians and a point's world-aligned Jacobian
(:func:`jacobian_sources_into`, :func:`point_jacobian_rows_into`): the loads and the
collision detector's F̂ use them in both loops, without a Pinocchio call.

Only the joints :class:`~fjr_pin.RobotArm` accepts: 1-DOF revolute or prismatic,
aligned or not (one velocity coordinate each, nq = nv).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import register_jitable

__all__ = [
    "ArmKinetics",
    "KIN_STRIDE",
    "coriolis_gravity_into",
    "coriolis_matrix_after",
    "coriolis_matrix_work_size",
    "gravity_rows_into",
    "kinetics_work_size",
    "mass_matrix_after",
    "jacobian_sources_into",
    "point_jacobian_into",
    "point_jacobian_rows_into",
    "terms_rows_into",
]

#: Per joint in the constants table: parent row (−1: the world), kind (0 revolute,
#: 1 prismatic), placement rotation (9, row-major) and translation (3) in the parent
#: joint's frame, axis (3) in the joint frame, mass, centre of mass (3) and rotational
#: inertia about it (9, row-major) in the joint frame.
KIN_STRIDE = 30
(_K_PARENT, _K_KIND, _K_R, _K_P, _K_AXIS, _K_MASS, _K_COM, _K_INERTIA) = (
    0, 1, 2, 11, 14, 17, 18, 21,
)  # fmt: skip
#: Per joint in the work table: world rotation (9), joint origin (3), S (6), v (6),
#: a (6), v × S (6), centre of mass (3), I_c in world axes (9), momentum h (6), force
#: f (6), first moment m c (3), mass (1).
_W_R, _W_P, _W_S, _W_V, _W_A, _W_X, _W_C, _W_I, _W_H, _W_F, _W_MC, _W_M = (
    0, 9, 12, 18, 24, 30, 36, 39, 48, 54, 60, 63,
)  # fmt: skip
_W_STRIDE = 64

_REVOLUTE = {"JointModelRX": (1.0, 0, 0), "JointModelRY": (0, 1.0, 0), "JointModelRZ": (0, 0, 1.0)}
_PRISMATIC = {"JointModelPX": (1.0, 0, 0), "JointModelPY": (0, 1.0, 0), "JointModelPZ": (0, 0, 1.0)}


@register_jitable
def kinetics_work_size(n: int) -> int:
    """Length of the scratch buffer of :func:`coriolis_gravity_into` for n joints."""
    return _W_STRIDE * n


#: Per joint in the Coriolis-matrix work table: the subtree's rotational inertia about
#: the world origin I_O (9), first-moment rate m ċ (3) and İ_O (9), F (6), last joint
#: of the subtree (1).
_C_IO, _C_DMC, _C_DIO, _C_F, _C_END = 0, 9, 12, 21, 27
_C_STRIDE = 28


@register_jitable
def coriolis_matrix_work_size(n: int) -> int:
    """Length of the scratch buffer of :func:`coriolis_matrix_after` for n joints."""
    return _C_STRIDE * n


class ArmKinetics:
    """The constants of an arm's O(n) Coriolis/gravity recursion, extracted once.

    Parameters
    ----------
    model : pinocchio.Model
        A fixed-base model whose joints are all 1-DOF revolute or prismatic (what
        :class:`~fjr_pin.RobotArm` accepts).

    Attributes
    ----------
    table : ndarray (n, KIN_STRIDE)
        The per-joint constants (see ``KIN_STRIDE``).
    gravity : ndarray (3,)
        g₀, the gravity vector in the world frame [m/s²].
    work : ndarray
        Scratch for :meth:`into` (one per instance: not thread-safe).
    matrix_work : ndarray
        Scratch for :func:`coriolis_matrix_after` after :meth:`into` (idem).
    """

    def __init__(self, model):
        n = model.nv
        if model.nq != n or model.njoints != n + 1:
            raise ValueError(f"ArmKinetics: expected n 1-DOF joints, got nq={model.nq}, nv={n}.")
        self.n = n
        self.table = table = np.zeros((n, KIN_STRIDE))
        for i in range(1, model.njoints):
            row, joint = table[i - 1], model.joints[i]
            short = joint.shortname()
            if short in _REVOLUTE or short in _PRISMATIC:
                kind = 0.0 if short in _REVOLUTE else 1.0
                axis = np.array({**_REVOLUTE, **_PRISMATIC}[short], dtype=float)
            elif short in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
                kind = 0.0 if short == "JointModelRevoluteUnaligned" else 1.0
                axis = np.asarray(joint.extract().axis, dtype=float).reshape(3)
            else:
                raise ValueError(f"ArmKinetics: joint {model.names[i]!r} is a {short} joint.")
            if joint.idx_v != i - 1:
                raise ValueError("ArmKinetics: expected joint i to own velocity i - 1.")
            placement, inertia = model.jointPlacements[i], model.inertias[i]
            row[_K_PARENT] = model.parents[i] - 1
            row[_K_KIND] = kind
            row[_K_R : _K_R + 9] = np.asarray(placement.rotation).ravel()
            row[_K_P : _K_P + 3] = np.asarray(placement.translation)
            row[_K_AXIS : _K_AXIS + 3] = axis
            row[_K_MASS] = inertia.mass
            row[_K_COM : _K_COM + 3] = np.asarray(inertia.lever)
            row[_K_INERTIA : _K_INERTIA + 9] = np.asarray(inertia.inertia).ravel()
        self.gravity = np.array(model.gravity.linear, dtype=float)
        self.work = np.zeros(kinetics_work_size(n))
        self.matrix_work = np.zeros(coriolis_matrix_work_size(n))

    def into(self, q, v, c_dq, ct_dq, g) -> None:
        """C q̇, Cᵀq̇, g at (q, q̇) into the three n-vectors (float64, contiguous)."""
        coriolis_gravity_into(self.table, self.gravity, q, v, self.work, c_dq, ct_dq, g, True)

    def mass_matrix_after_into(self, M) -> None:
        """M(q) into M (n, n, Fortran-ordered float64, like Pinocchio's data.M) after
        :meth:`into` at q: :func:`mass_matrix_after` on this instance's work."""
        mass_matrix_after(self.table, self.work, self.matrix_work, M)

    def coriolis_matrix(self, q, v) -> np.ndarray:
        """C(q, q̇) [kg·m²/s], Pinocchio's (``computeCoriolisMatrix``) to round-off, as a
        new (n, n) array: :func:`coriolis_gravity_into` then :func:`coriolis_matrix_after`."""
        n = self.n
        out = np.empty((3, n))
        q = np.ascontiguousarray(q, dtype=float)
        v = np.ascontiguousarray(v, dtype=float)
        self.into(q, v, out[0], out[1], out[2])
        C = np.empty((n, n))
        coriolis_matrix_after(self.table, self.work, self.matrix_work, C)
        return C

    def terms_rows(self, q, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """([C q̇; Cᵀq̇] (N, 2, n), g (N, n), M (N, n, n)) at every row of q, q̇ (N, n),
        in one compiled loop (:func:`terms_rows_into`): what :meth:`into` and
        :meth:`mass_matrix_after_into` give row by row, bit for bit."""
        q = np.require(q, dtype=float, requirements=("C", "W")).reshape(-1, self.n)
        v = np.require(v, dtype=float, requirements=("C", "W")).reshape(q.shape)
        N, n = q.shape
        cc, g, M = np.empty((N, 2, n)), np.empty((N, n)), np.empty((N, n, n))
        terms_rows_into(self.table, self.gravity, q, v, self.work, self.matrix_work, cc, g, M)
        return cc, g, M

    def gravity_rows(self, q) -> np.ndarray:
        """g [N·m] at every row of q (N, n) as a new (N, n) array, in one compiled loop
        (:func:`gravity_rows_into`: the g of :meth:`into`, bit for bit)."""
        q = np.require(q, dtype=float, requirements=("C", "W")).reshape(-1, self.n)
        g = np.empty_like(q)  # writeable q too: a read-only one would compile once more
        gravity_rows_into(self.table, self.gravity, q, self.work, g)
        return g

    def __call__(self, q, v) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(C q̇ [N·m], Cᵀq̇ [N·m], g [N·m]) at (q [rad or m], q̇ [rad/s or m/s]), new arrays."""
        n = self.n
        out = np.empty((3, n))
        q = np.ascontiguousarray(q, dtype=float)
        v = np.ascontiguousarray(v, dtype=float)
        self.into(q, v, out[0], out[1], out[2])
        return out[0], out[1], out[2]


# Every kernel below indexes flat arrays with offsets: no slice (a view costs numba a
# reference-count pair) and no allocation per call.


@njit(cache=True, inline="always")
def _local_rotation_into(T, i, q, W, b):
    """W[b : b + 9] = Rp Rq(q) (row-major): the joint's rotation in its parent's frame."""
    ax, ay, az = T[i, _K_AXIS], T[i, _K_AXIS + 1], T[i, _K_AXIS + 2]
    if T[i, _K_KIND] == 0.0:  # Rodrigues: Rq = cI + s[a]× + (1 − c) a aᵀ
        s, c = np.sin(q), np.cos(q)
        t = 1.0 - c
        r0, r1, r2 = c + t * ax * ax, t * ax * ay - s * az, t * ax * az + s * ay
        r3, r4, r5 = t * ax * ay + s * az, c + t * ay * ay, t * ay * az - s * ax
        r6, r7, r8 = t * ax * az - s * ay, t * ay * az + s * ax, c + t * az * az
    else:
        r0, r1, r2, r3, r4, r5, r6, r7, r8 = 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
    for r in range(3):
        p0, p1, p2 = T[i, _K_R + 3 * r], T[i, _K_R + 3 * r + 1], T[i, _K_R + 3 * r + 2]
        W[b + 3 * r] = p0 * r0 + p1 * r3 + p2 * r6
        W[b + 3 * r + 1] = p0 * r1 + p1 * r4 + p2 * r7
        W[b + 3 * r + 2] = p0 * r2 + p1 * r5 + p2 * r8


@njit(cache=True, inline="always")
def _placement_into(T, i, q, W, b, pb):
    """World rotation (W[b + _W_R]) and origin (W[b + _W_P]) of joint i (parent row at pb,
    or pb < 0: the world). The local rotation is staged in the row's I_c slot."""
    loc = b + _W_I
    _local_rotation_into(T, i, q, W, loc)
    tx, ty, tz = T[i, _K_P], T[i, _K_P + 1], T[i, _K_P + 2]
    if T[i, _K_KIND] != 0.0:  # prismatic: + Rp a q
        ax, ay, az = T[i, _K_AXIS], T[i, _K_AXIS + 1], T[i, _K_AXIS + 2]
        tx += (T[i, _K_R] * ax + T[i, _K_R + 1] * ay + T[i, _K_R + 2] * az) * q
        ty += (T[i, _K_R + 3] * ax + T[i, _K_R + 4] * ay + T[i, _K_R + 5] * az) * q
        tz += (T[i, _K_R + 6] * ax + T[i, _K_R + 7] * ay + T[i, _K_R + 8] * az) * q
    if pb < 0:
        for k in range(9):
            W[b + _W_R + k] = W[loc + k]
        W[b + _W_P], W[b + _W_P + 1], W[b + _W_P + 2] = tx, ty, tz
        return
    for r in range(3):
        a0, a1, a2 = W[pb + _W_R + 3 * r], W[pb + _W_R + 3 * r + 1], W[pb + _W_R + 3 * r + 2]
        W[b + _W_P + r] = W[pb + _W_P + r] + a0 * tx + a1 * ty + a2 * tz
        for c in range(3):
            W[b + _W_R + 3 * r + c] = a0 * W[loc + c] + a1 * W[loc + 3 + c] + a2 * W[loc + 6 + c]


@njit(cache=True, inline="always")
def _subspace_into(T, i, W, b):
    """S of joint i in world axes into its row, returned as (linear, angular) parts."""
    R, P = b + _W_R, b + _W_P
    ax, ay, az = T[i, _K_AXIS], T[i, _K_AXIS + 1], T[i, _K_AXIS + 2]
    wx = W[R] * ax + W[R + 1] * ay + W[R + 2] * az  # the axis in world axes
    wy = W[R + 3] * ax + W[R + 4] * ay + W[R + 5] * az
    wz = W[R + 6] * ax + W[R + 7] * ay + W[R + 8] * az
    if T[i, _K_KIND] == 0.0:  # revolute about the axis through p: S = [p × a; a]
        px, py, pz = W[P], W[P + 1], W[P + 2]
        sl = (py * wz - pz * wy, pz * wx - px * wz, px * wy - py * wx)
        sa = (wx, wy, wz)
    else:  # prismatic along the axis: S = [a; 0]
        sl, sa = (wx, wy, wz), (0.0, 0.0, 0.0)
    S = b + _W_S
    for k in range(3):
        W[S + k], W[S + 3 + k] = sl[k], sa[k]
    return sl, sa


@njit(cache=True, inline="always")
def _motion_into(T, i, vi, W, b, pb, with_c):
    """S, v = v_parent + S q̇, v × S and (``with_c``) a = a_parent + (v × S) q̇ of joint
    i's row."""
    sl, sa = _subspace_into(T, i, W, b)
    S, V, X, A = b + _W_S, b + _W_V, b + _W_X, b + _W_A
    for k in range(6):
        W[V + k] = (W[pb + _W_V + k] if pb >= 0 else 0.0) + W[S + k] * vi
    ux, uy, uz, ox, oy, oz = W[V], W[V + 1], W[V + 2], W[V + 3], W[V + 4], W[V + 5]
    # v × S = [ω × s_l + u × s_a; ω × s_a]
    W[X] = oy * sl[2] - oz * sl[1] + uy * sa[2] - uz * sa[1]
    W[X + 1] = oz * sl[0] - ox * sl[2] + uz * sa[0] - ux * sa[2]
    W[X + 2] = ox * sl[1] - oy * sl[0] + ux * sa[1] - uy * sa[0]
    W[X + 3] = oy * sa[2] - oz * sa[1]
    W[X + 4] = oz * sa[0] - ox * sa[2]
    W[X + 5] = ox * sa[1] - oy * sa[0]
    if with_c:
        for k in range(6):
            W[A + k] = (W[pb + _W_A + k] if pb >= 0 else 0.0) + W[X + k] * vi


@njit(cache=True, inline="always")
def _inertia_times_into(m, c, Ic, W, u, out):
    """W[out : out + 6] = I W[u : u + 6] for the spatial inertia (mass m, centre W[c:],
    I_c W[Ic:] in world axes) at the world origin: [m (u_l + u_a × c); I_c u_a + c × ·]."""
    cx, cy, cz = W[c], W[c + 1], W[c + 2]
    lx, ly, lz, ox, oy, oz = W[u], W[u + 1], W[u + 2], W[u + 3], W[u + 4], W[u + 5]
    fx, fy, fz = (
        m * (lx + oy * cz - oz * cy),
        m * (ly + oz * cx - ox * cz),
        m * (lz + ox * cy - oy * cx),
    )
    W[out], W[out + 1], W[out + 2] = fx, fy, fz
    for k in range(3):
        W[out + 3 + k] = W[Ic + 3 * k] * ox + W[Ic + 3 * k + 1] * oy + W[Ic + 3 * k + 2] * oz
    W[out + 3] += cy * fz - cz * fy
    W[out + 4] += cz * fx - cx * fz
    W[out + 5] += cx * fy - cy * fx


@njit(cache=True, inline="always")
def _mass_into(T, i, W, b):
    """The body's centre of mass (world), first moment m c and mass into its row; m."""
    R, P, C = b + _W_R, b + _W_P, b + _W_C
    m = T[i, _K_MASS]
    lx, ly, lz = T[i, _K_COM], T[i, _K_COM + 1], T[i, _K_COM + 2]
    for k in range(3):
        W[C + k] = W[P + k] + W[R + 3 * k] * lx + W[R + 3 * k + 1] * ly + W[R + 3 * k + 2] * lz
        W[b + _W_MC + k] = m * W[C + k]
    W[b + _W_M] = m
    return m


@njit(cache=True, inline="always")
def _gravity_of(W, b, gx, gy, gz):
    """g of joint i = −S · [m g0; (m c) × g0], m and m c its row's subtree sums."""
    m, mx, my, mz = W[b + _W_M], W[b + _W_MC], W[b + _W_MC + 1], W[b + _W_MC + 2]
    S = b + _W_S
    s_g = W[S] * m * gx + W[S + 1] * m * gy + W[S + 2] * m * gz
    s_g += W[S + 3] * (my * gz - mz * gy) + W[S + 4] * (mz * gx - mx * gz)
    s_g += W[S + 5] * (mx * gy - my * gx)
    return -s_g


@njit(cache=True, inline="always")
def _add_mass_to_parent(W, b, pb):
    """The subtree's first moment and mass (row b) added to its parent's row pb."""
    for k in range(3):
        W[pb + _W_MC + k] += W[b + _W_MC + k]
    W[pb + _W_M] += W[b + _W_M]


@njit(cache=True, inline="always")
def _body_into(T, i, W, b, with_c):
    """The body's centre, I_c in world axes, first moment, momentum I v and (``with_c``)
    force I a + v ×* I v."""
    R, C, Ic = b + _W_R, b + _W_C, b + _W_I
    m = _mass_into(T, i, W, b)
    for r in range(3):  # I_c = R I_l Rᵀ, (R I_l) row r first
        a0 = W[R + 3 * r] * T[i, _K_INERTIA] + W[R + 3 * r + 1] * T[i, _K_INERTIA + 3]
        a0 += W[R + 3 * r + 2] * T[i, _K_INERTIA + 6]
        a1 = W[R + 3 * r] * T[i, _K_INERTIA + 1] + W[R + 3 * r + 1] * T[i, _K_INERTIA + 4]
        a1 += W[R + 3 * r + 2] * T[i, _K_INERTIA + 7]
        a2 = W[R + 3 * r] * T[i, _K_INERTIA + 2] + W[R + 3 * r + 1] * T[i, _K_INERTIA + 5]
        a2 += W[R + 3 * r + 2] * T[i, _K_INERTIA + 8]
        for c in range(3):
            W[Ic + 3 * r + c] = a0 * W[R + 3 * c] + a1 * W[R + 3 * c + 1] + a2 * W[R + 3 * c + 2]
    H, F, V = b + _W_H, b + _W_F, b + _W_V
    _inertia_times_into(m, C, Ic, W, V, H)
    if not with_c:
        return
    _inertia_times_into(m, C, Ic, W, b + _W_A, F)
    ux, uy, uz, ox, oy, oz = W[V], W[V + 1], W[V + 2], W[V + 3], W[V + 4], W[V + 5]
    hx, hy, hz, nx, ny, nz = W[H], W[H + 1], W[H + 2], W[H + 3], W[H + 4], W[H + 5]
    # f += v ×* h = [ω × h_l; ω × h_a + u × h_l]
    W[F] += oy * hz - oz * hy
    W[F + 1] += oz * hx - ox * hz
    W[F + 2] += ox * hy - oy * hx
    W[F + 3] += oy * nz - oz * ny + uy * hz - uz * hy
    W[F + 4] += oz * nx - ox * nz + uz * hx - ux * hz
    W[F + 5] += ox * ny - oy * nx + ux * hy - uy * hx


@njit(cache=True)
def coriolis_gravity_into(T, g0, q, v, W, c_dq, ct_dq, g, with_c):
    """C q̇, Cᵀq̇ and g at (q, q̇) into c_dq, ct_dq, g [N·m] (module doc), O(n).

    T: the :class:`ArmKinetics` table (n, KIN_STRIDE); g0: gravity (3,) [m/s²]; W:
    ``kinetics_work_size(n)`` floats of scratch. Same C as Pinocchio's
    ``computeCoriolisMatrix`` (Ṁ = C + Cᵀ): ``C q̇`` and ``Cᵀ q̇`` of it to round-off.
    ``with_c`` (bool; every caller passes it, so numba compiles one version) False:
    C q̇ is not computed (c_dq is set to NaN; a quarter of the pass: the
    accelerations and forces), for a step in which nothing reads it (e.g. the implicit
    step, which uses the matrix, and observers that read Cᵀq̇ alone); Cᵀq̇, g and what
    :func:`mass_matrix_after` and :func:`coriolis_matrix_after` read are the same bits.
    """
    n = q.shape[0]
    for i in range(n):  # root first: Pinocchio numbers a parent before its children
        b, par = _W_STRIDE * i, int(T[i, _K_PARENT])
        pb = _W_STRIDE * par if par >= 0 else -1
        _placement_into(T, i, q[i], W, b, pb)
        _motion_into(T, i, v[i], W, b, pb, with_c)
        _body_into(T, i, W, b, with_c)
    gx, gy, gz = g0[0], g0[1], g0[2]
    for i in range(n - 1, -1, -1):  # leaves first: subtree sums into the parent's row
        b, par = _W_STRIDE * i, int(T[i, _K_PARENT])
        s_ct, s_c = 0.0, 0.0
        for k in range(6):
            s_ct += W[b + _W_X + k] * W[b + _W_H + k]  # (v × S)·h
        if with_c:
            for k in range(6):
                s_c += W[b + _W_S + k] * W[b + _W_F + k]
        else:
            s_c = np.nan
        ct_dq[i], c_dq[i] = s_ct, s_c
        g[i] = _gravity_of(W, b, gx, gy, gz)
        if par >= 0:
            pb = _W_STRIDE * par
            for k in range(6):
                W[pb + _W_H + k] += W[b + _W_H + k]
            if with_c:
                for k in range(6):
                    W[pb + _W_F + k] += W[b + _W_F + k]
            _add_mass_to_parent(W, b, pb)


@njit(cache=True)
def terms_rows_into(T, g0, Q, V, W, WI, CC, G, MM):
    """:func:`coriolis_gravity_into` and :func:`mass_matrix_after` at every row k of Q,
    V (N, n): C q̇, Cᵀq̇ into CC[k, 0], CC[k, 1], g into G[k], M into MM[k] (N, n, n);
    the bits of ``RobotArm.terms`` row after row (e.g. over a recorded log)."""
    for k in range(Q.shape[0]):
        coriolis_gravity_into(T, g0, Q[k], V[k], W, CC[k, 0], CC[k, 1], G[k], True)
        mass_matrix_after(T, W, WI, MM[k])


@njit(cache=True)
def gravity_rows_into(T, g0, Q, W, G):
    """g(q) at every row of Q (N, n) into G (N, n) [N·m]: the gravity part of
    :func:`coriolis_gravity_into` alone (placements, axes, masses; no velocity), the
    same arithmetic, so the same bits as its g. W: ``kinetics_work_size(n)`` floats."""
    n = Q.shape[1]
    gx, gy, gz = g0[0], g0[1], g0[2]
    for r in range(Q.shape[0]):
        for i in range(n):
            b, par = _W_STRIDE * i, int(T[i, _K_PARENT])
            _placement_into(T, i, Q[r, i], W, b, _W_STRIDE * par if par >= 0 else -1)
            _subspace_into(T, i, W, b)
            _mass_into(T, i, W, b)
        for i in range(n - 1, -1, -1):
            b, par = _W_STRIDE * i, int(T[i, _K_PARENT])
            G[r, i] = _gravity_of(W, b, gx, gy, gz)
            if par >= 0:
                _add_mass_to_parent(W, b, _W_STRIDE * par)


@njit(cache=True)
def jacobian_sources_into(T, q, W, joint, J, R, p):
    """The joint Jacobians and one placement at q from the kinetics' placements: column
    c <= ``joint`` of J (6, n) = S_c, the motion subspace of joint c in world axes about
    the world origin (Pinocchio's ``data.J`` after ``computeJointJacobians``); R (3, 3)
    and p (3,): the rotation and origin of joint ``joint`` (a row of T, −1 for the
    world; Pinocchio's ``data.oMi``). Joints 0..joint only; columns past ``joint`` are left as they are.
    W: ``kinetics_work_size(n)`` floats of scratch. Pinocchio's to round-off (tests:
    1e-13), without a Pinocchio call.
    """
    for i in range(joint + 1):  # parents before children
        b, par = _W_STRIDE * i, int(T[i, _K_PARENT])
        _placement_into(T, i, q[i], W, b, _W_STRIDE * par if par >= 0 else -1)
        _subspace_into(T, i, W, b)
        for r in range(6):
            J[r, i] = W[b + _W_S + r]
    bj = _W_STRIDE * joint
    for r in range(3):
        p[r] = W[bj + _W_P + r] if joint >= 0 else 0.0  # joint −1: the world itself
        for c in range(3):
            R[r, c] = W[bj + _W_R + 3 * r + c] if joint >= 0 else (1.0 if r == c else 0.0)


@njit(cache=True)
def point_jacobian_into(J, R, p, point, support, out):
    """The 6×nv world-aligned Jacobian of a point fixed on a joint's body, in place.

    ``J``: the 6×nv joint Jacobians in world axes about the world origin
    (:func:`jacobian_sources_into`, or Pinocchio's ``data.J`` after
    ``computeJointJacobians``); ``R``, ``p``: that joint's placement (rotation,
    translation [m]); ``point``: the point in the joint frame [m]; ``support``: 1.0 for
    the velocity columns of the joints that move the body, else 0.0. Rows 0-2: the
    point's linear velocity, v_O + ω × p_world; rows 3-5: ω.
    """
    n = J.shape[1]
    pw = np.empty(3)
    for i in range(3):
        pw[i] = R[i, 0] * point[0] + R[i, 1] * point[1] + R[i, 2] * point[2] + p[i]
    for c in range(n):
        if support[c] == 0.0:
            for i in range(6):
                out[i, c] = 0.0
            continue
        wx, wy, wz = J[3, c], J[4, c], J[5, c]
        out[0, c] = J[0, c] + (wy * pw[2] - wz * pw[1])
        out[1, c] = J[1, c] + (wz * pw[0] - wx * pw[2])
        out[2, c] = J[2, c] + (wx * pw[1] - wy * pw[0])
        out[3, c], out[4, c], out[5, c] = wx, wy, wz


@njit(cache=True)
def point_jacobian_rows_into(T, Q, W, joint, point, support, J, R, p, out):
    """:func:`jacobian_sources_into` then :func:`point_jacobian_into` at every row k of
    Q (N, n), into out[k] (N, 6, n): the point Jacobian row after row, the bits of one
    row at a time. J (6, n), R (3, 3), p (3,): scratch."""
    for k in range(Q.shape[0]):
        jacobian_sources_into(T, Q[k], W, joint, J, R, p)
        point_jacobian_into(J, R, p, point, support, out[k])


@njit(cache=True, inline="always")
def _add_inertia_rate(T, i, W, WC, b, c):
    """Body i's I_O, m ċ and İ_O (world axes, world origin) added to its row of WC (which
    holds its children's subtree sums): I_O = I_c + m (cᵀc 1 − c cᵀ), ċ = u + ω × c,
    İ_O = [ω]× I_c − I_c [ω]× + m d/dt(cᵀc 1 − c cᵀ)."""
    _add_inertia(T, i, W, WC, b, c + _C_IO)
    m = T[i, _K_MASS]
    c0, c1, c2 = W[b + _W_C], W[b + _W_C + 1], W[b + _W_C + 2]
    u0, u1, u2 = W[b + _W_V], W[b + _W_V + 1], W[b + _W_V + 2]
    o0, o1, o2 = W[b + _W_V + 3], W[b + _W_V + 4], W[b + _W_V + 5]
    d0 = u0 + o1 * c2 - o2 * c1  # ċ = u + ω × c
    d1 = u1 + o2 * c0 - o0 * c2
    d2 = u2 + o0 * c1 - o1 * c0
    cd = 2.0 * (c0 * d0 + c1 * d1 + c2 * d2)
    cv, dv, Ic = (c0, c1, c2), (d0, d1, d2), b + _W_I
    for r in range(3):
        for k in range(3):
            if r == 0:  # ([ω]× I_c)[r, k]
                wi = -o2 * W[Ic + 3 + k] + o1 * W[Ic + 6 + k]
            elif r == 1:
                wi = o2 * W[Ic + k] - o0 * W[Ic + 6 + k]
            else:
                wi = -o1 * W[Ic + k] + o0 * W[Ic + 3 + k]
            if k == 0:  # (I_c [ω]×)[r, k]
                iw = W[Ic + 3 * r + 1] * o2 - W[Ic + 3 * r + 2] * o1
            elif k == 1:
                iw = -W[Ic + 3 * r] * o2 + W[Ic + 3 * r + 2] * o0
            else:
                iw = W[Ic + 3 * r] * o1 - W[Ic + 3 * r + 1] * o0
            e = 1.0 if r == k else 0.0
            WC[c + _C_DIO + 3 * r + k] += wi - iw + m * (cd * e - dv[r] * cv[k] - cv[r] * dv[k])
        WC[c + _C_DMC + r] += m * dv[r]


@njit(cache=True, inline="always")
def _composite_times_subspace(W, WI, b, io):
    """Y S of joint i (row b of W): Y = [M 1, −[mc]×; [mc]×, I_O] the spatial inertia of
    its subtree at the world origin (M, mc the kinetics pass's subtree sums in W, I_O at
    WI[io : io + 9])."""
    M = W[b + _W_M]
    h0, h1, h2 = W[b + _W_MC], W[b + _W_MC + 1], W[b + _W_MC + 2]
    S = b + _W_S
    sl0, sl1, sl2, sa0, sa1, sa2 = W[S], W[S + 1], W[S + 2], W[S + 3], W[S + 4], W[S + 5]
    a0 = M * sl0 - (h1 * sa2 - h2 * sa1)
    a1 = M * sl1 - (h2 * sa0 - h0 * sa2)
    a2 = M * sl2 - (h0 * sa1 - h1 * sa0)
    a3, a4, a5 = h1 * sl2 - h2 * sl1, h2 * sl0 - h0 * sl2, h0 * sl1 - h1 * sl0
    a3 += WI[io] * sa0 + WI[io + 1] * sa1 + WI[io + 2] * sa2
    a4 += WI[io + 3] * sa0 + WI[io + 4] * sa1 + WI[io + 5] * sa2
    a5 += WI[io + 6] * sa0 + WI[io + 7] * sa1 + WI[io + 8] * sa2
    return a0, a1, a2, a3, a4, a5


@njit(cache=True, inline="always")
def _add_inertia(T, i, W, WI, b, io):
    """Body i's rotational inertia about the world origin, I_c + m (cᵀc 1 − c cᵀ), added
    to WI[io : io + 9] (which holds its children's subtree sums)."""
    m = T[i, _K_MASS]
    c0, c1, c2 = W[b + _W_C], W[b + _W_C + 1], W[b + _W_C + 2]
    cc = c0 * c0 + c1 * c1 + c2 * c2
    cv, Ic = (c0, c1, c2), b + _W_I
    for r in range(3):
        for k in range(3):
            e = 1.0 if r == k else 0.0
            WI[io + 3 * r + k] += W[Ic + 3 * r + k] + m * (cc * e - cv[r] * cv[k])


@njit(cache=True)
def mass_matrix_after(T, W, WI, M):
    """M(q) into M (n, n) [kg·m²], after :func:`coriolis_gravity_into` at q left its
    work W (placements, axes, bodies and the subtree masses and first moments): the
    composite-rigid-body algorithm in world axes, M_ij = S_j · Y_i S_i for j = i and
    each ancestor of i (Y_i the subtree's spatial inertia). WI: ``9 n`` floats of
    scratch (e.g. the start of the Coriolis-matrix work). Pinocchio's ``crba`` to
    round-off, with both triangles written."""
    n = M.shape[0]
    for k in range(9 * n):
        WI[k] = 0.0
    for i in range(n - 1, -1, -1):  # leaves first, as the pass that filled W
        b, io, par = _W_STRIDE * i, 9 * i, int(T[i, _K_PARENT])
        _add_inertia(T, i, W, WI, b, io)
        a = _composite_times_subspace(W, WI, b, io)
        j = i
        while j >= 0:  # joint i and its ancestors
            S = _W_STRIDE * j + _W_S
            m_ij = (W[S] * a[0] + W[S + 1] * a[1] + W[S + 2] * a[2]
                    + W[S + 3] * a[3] + W[S + 4] * a[4] + W[S + 5] * a[5])  # fmt: skip
            M[i, j] = m_ij
            M[j, i] = m_ij
            j = int(T[j, _K_PARENT])
        if par >= 0:
            pio = 9 * par
            for k in range(9):
                WI[pio + k] += WI[io + k]


@njit(cache=True, inline="always")
def _subtree_products(W, WC, b, c):
    """(F = Y J̇ + B J, Bᵀ J, Y J) of joint i's subtree (rows b of W, c of WC), with
    Y = [M 1, −[mc]×; [mc]×, I_O], Ẏ = [0, −[m ċ]×; [m ċ]×, İ_O], B J = ½ (Ẏ J + J ×* h)
    and Bᵀ J = ½ (Ẏ J − J ×* h); M, mc, h the kinetics pass's subtree sums."""
    M = W[b + _W_M]
    h0, h1, h2 = W[b + _W_MC], W[b + _W_MC + 1], W[b + _W_MC + 2]
    p0, p1, p2 = WC[c + _C_DMC], WC[c + _C_DMC + 1], WC[c + _C_DMC + 2]
    S, X, H = b + _W_S, b + _W_X, b + _W_H
    sl0, sl1, sl2, sa0, sa1, sa2 = W[S], W[S + 1], W[S + 2], W[S + 3], W[S + 4], W[S + 5]
    xl0, xl1, xl2, xa0, xa1, xa2 = W[X], W[X + 1], W[X + 2], W[X + 3], W[X + 4], W[X + 5]
    # Y J̇, Y J and Ẏ J
    f0 = M * xl0 - (h1 * xa2 - h2 * xa1)
    f1 = M * xl1 - (h2 * xa0 - h0 * xa2)
    f2 = M * xl2 - (h0 * xa1 - h1 * xa0)
    f3, f4, f5 = h1 * xl2 - h2 * xl1, h2 * xl0 - h0 * xl2, h0 * xl1 - h1 * xl0
    y0, y1, y2 = -(p1 * sa2 - p2 * sa1), -(p2 * sa0 - p0 * sa2), -(p0 * sa1 - p1 * sa0)
    y3, y4, y5 = p1 * sl2 - p2 * sl1, p2 * sl0 - p0 * sl2, p0 * sl1 - p1 * sl0
    io, di = c + _C_IO, c + _C_DIO
    f3 += WC[io] * xa0 + WC[io + 1] * xa1 + WC[io + 2] * xa2
    f4 += WC[io + 3] * xa0 + WC[io + 4] * xa1 + WC[io + 5] * xa2
    f5 += WC[io + 6] * xa0 + WC[io + 7] * xa1 + WC[io + 8] * xa2
    y3 += WC[di] * sa0 + WC[di + 1] * sa1 + WC[di + 2] * sa2
    y4 += WC[di + 3] * sa0 + WC[di + 4] * sa1 + WC[di + 5] * sa2
    y5 += WC[di + 6] * sa0 + WC[di + 7] * sa1 + WC[di + 8] * sa2
    # J ×* h = [s_a × h_l; s_a × h_a + s_l × h_l]
    hl0, hl1, hl2, ha0, ha1, ha2 = W[H], W[H + 1], W[H + 2], W[H + 3], W[H + 4], W[H + 5]
    z0, z1, z2 = sa1 * hl2 - sa2 * hl1, sa2 * hl0 - sa0 * hl2, sa0 * hl1 - sa1 * hl0
    z3 = sa1 * ha2 - sa2 * ha1 + sl1 * hl2 - sl2 * hl1
    z4 = sa2 * ha0 - sa0 * ha2 + sl2 * hl0 - sl0 * hl2
    z5 = sa0 * ha1 - sa1 * ha0 + sl0 * hl1 - sl1 * hl0
    fv = (f0 + 0.5 * (y0 + z0), f1 + 0.5 * (y1 + z1), f2 + 0.5 * (y2 + z2),
          f3 + 0.5 * (y3 + z3), f4 + 0.5 * (y4 + z4), f5 + 0.5 * (y5 + z5))  # fmt: skip
    bj = (0.5 * (y0 - z0), 0.5 * (y1 - z1), 0.5 * (y2 - z2),
          0.5 * (y3 - z3), 0.5 * (y4 - z4), 0.5 * (y5 - z5))  # fmt: skip
    return fv, bj, _composite_times_subspace(W, WC, b, io)


@njit(cache=True)
def coriolis_matrix_after(T, W, WC, C):
    """C(q, q̇) into C (n, n) [kg·m²/s], after :func:`coriolis_gravity_into` at (q, q̇)
    left its work W (the bodies' placements, velocities and the subtree sums); WC:
    ``coriolis_matrix_work_size(n)`` floats of scratch. Pinocchio's C (module doc)."""
    n = C.shape[0]
    for i in range(n):
        for j in range(n):
            C[i, j] = 0.0
        for s in range(_C_STRIDE):
            WC[_C_STRIDE * i + s] = 0.0
        WC[_C_STRIDE * i + _C_END] = i
    for i in range(n - 1, -1, -1):  # leaves first, as the pass that filled W
        b, c, par = _W_STRIDE * i, _C_STRIDE * i, int(T[i, _K_PARENT])
        _add_inertia_rate(T, i, W, WC, b, c)
        fv, bj, ag = _subtree_products(W, WC, b, c)
        for k in range(6):
            WC[c + _C_F + k] = fv[k]
        S = b + _W_S
        # the subtree (contiguous: Pinocchio numbers a subtree depth first): J_i · F_j
        for j in range(i, int(WC[c + _C_END]) + 1):
            F = _C_STRIDE * j + _C_F
            C[i, j] = (W[S] * WC[F] + W[S + 1] * WC[F + 1] + W[S + 2] * WC[F + 2]
                       + W[S + 3] * WC[F + 3] + W[S + 4] * WC[F + 4] + W[S + 5] * WC[F + 5])  # fmt: skip
        j = par
        while j >= 0:  # the ancestors: (Y J)_i · J̇_j + (Bᵀ J)_i · J_j
            bj_ = _W_STRIDE * j
            acc = 0.0
            for k in range(6):
                acc += ag[k] * W[bj_ + _W_X + k] + bj[k] * W[bj_ + _W_S + k]
            C[i, j] = acc
            j = int(T[j, _K_PARENT])
        if par >= 0:
            pc = _C_STRIDE * par
            for k in range(_C_F):
                WC[pc + k] += WC[c + k]
            WC[pc + _C_END] = max(WC[pc + _C_END], WC[c + _C_END])
