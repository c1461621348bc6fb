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
    "coriolis_gravity_rows_into",
    "kinetics_work_size",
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

    def into(self, q, v, c_dq, ct_dq, g) -> None:
        """C q̇, Cᵀq̇, g at (q, q̇) into the three n-vectors (float64, contiguous)."""
        coriolis_gravity_into(self.table, self.gravity, q, v, self.work, c_dq, ct_dq, g)

    def rows_into(self, q, v, cc, g) -> None:
        """:meth:`into` at every row of q, q̇ (N, n), in one compiled loop: C q̇ and
        Cᵀq̇ into ``cc[k, 0]``, ``cc[k, 1]`` (cc: (N, 2, n)), g into ``g[k]`` (N, n); all
        float64 C-contiguous. The same kernel as :meth:`into`, so the same numbers."""
        coriolis_gravity_rows_into(self.table, self.gravity, q, v, self.work, cc, g)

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
def _motion_into(T, i, vi, W, b, pb):
    """S, v = v_parent + S q̇, v × S and a = a_parent + (v × S) q̇ of joint i's row."""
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
    S, V, X, A = b + _W_S, b + _W_V, b + _W_X, b + _W_A
    for k in range(3):
        W[S + k], W[S + 3 + k] = sl[k], sa[k]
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
def _body_into(T, i, W, b):
    """The body's centre, I_c in world axes, first moment, momentum I v, force I a + v ×* I v."""
    R, P, C, Ic = b + _W_R, b + _W_P, b + _W_C, b + _W_I
    m = T[i, _K_MASS]
    lx, ly, lz = T[i, _K_COM], T[i, _K_COM + 1], T[i, _K_COM + 2]
    for k in range(3):
        W[C + k] = W[P + k] + W[R + 3 * k] * lx + W[R + 3 * k + 1] * ly + W[R + 3 * k + 2] * lz
        W[b + _W_MC + k] = m * W[C + k]
    W[b + _W_M] = m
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
def coriolis_gravity_into(T, g0, q, v, W, c_dq, ct_dq, g):
    """C q̇, Cᵀq̇ and g at (q, q̇) into c_dq, ct_dq, g [N·m] (module doc), O(n).

    T: the :class:`ArmKinetics` table (n, KIN_STRIDE); g0: gravity (3,) [m/s²]; W:
    ``kinetics_work_size(n)`` floats of scratch. Same C as Pinocchio's
    ``computeCoriolisMatrix`` (Ṁ = C + Cᵀ): ``C q̇`` and ``Cᵀ q̇`` of it to round-off.
    """
    n = q.shape[0]
    for i in range(n):  # root first: Pinocchio numbers a parent before its children
        b, par = _W_STRIDE * i, int(T[i, _K_PARENT])
        pb = _W_STRIDE * par if par >= 0 else -1
        _placement_into(T, i, q[i], W, b, pb)
        _motion_into(T, i, v[i], W, b, pb)
        _body_into(T, i, W, b)
    gx, gy, gz = g0[0], g0[1], g0[2]
    for i in range(n - 1, -1, -1):  # leaves first: subtree sums into the parent's row
        b, par = _W_STRIDE * i, int(T[i, _K_PARENT])
        s_ct, s_c = 0.0, 0.0
        for k in range(6):
            s_ct += W[b + _W_X + k] * W[b + _W_H + k]  # (v × S)·h
            s_c += W[b + _W_S + k] * W[b + _W_F + k]
        ct_dq[i], c_dq[i] = s_ct, s_c
        m, mx, my, mz = W[b + _W_M], W[b + _W_MC], W[b + _W_MC + 1], W[b + _W_MC + 2]
        S = b + _W_S  # g = −S · [m g0; (m c) × g0]
        s_g = W[S] * m * gx + W[S + 1] * m * gy + W[S + 2] * m * gz
        s_g += W[S + 3] * (my * gz - mz * gy) + W[S + 4] * (mz * gx - mx * gz)
        s_g += W[S + 5] * (mx * gy - my * gx)
        g[i] = -s_g
        if par >= 0:
            pb = _W_STRIDE * par
            for k in range(6):
                W[pb + _W_H + k] += W[b + _W_H + k]
                W[pb + _W_F + k] += W[b + _W_F + k]
            for k in range(3):
                W[pb + _W_MC + k] += W[b + _W_MC + k]
            W[pb + _W_M] += m


@njit(cache=True)
def coriolis_gravity_rows_into(T, g0, Q, V, W, CC, G):
    """:func:`coriolis_gravity_into` at every row k of Q, V (N, n): C q̇, Cᵀq̇ into
    CC[k, 0], CC[k, 1] (CC: (N, 2, n)) and g into G[k] (e.g. over a recorded log)."""
    for k in range(Q.shape[0]):
        coriolis_gravity_into(T, g0, Q[k], V[k], W, CC[k, 0], CC[k, 1], G[k])
