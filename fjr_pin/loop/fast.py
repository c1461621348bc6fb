"""The compiled path of :func:`fjr_pin.simulate`: one numba kernel per control step.

Per step, Python makes no Pinocchio call: M, C q̇, Cᵀq̇ and g (at the true state and,
with non-ideal sensors, at the measured one the components see) come from the O(n)
recursion of :mod:`fjr_pin.model.kinetics` inside compiled code (:func:`step_terms`,
issue 24: ``mass_matrix_after`` for M, into Pinocchio's ``data.M``), and so does the
Coriolis matrix where it is needed as a matrix (``integrator="implicit"``, or a
component whose spec asks for ``coriolis="matrix"``): Pinocchio's C to round-off,
written into ``data.C`` (``kinetics.coriolis_matrix_after``). A step is three compiled
kernels (:class:`StepKernels`), which a compiled driver (:func:`drive_steps`) calls
through their addresses: the terms; the observers and the controller (generated for
the run's components); then τ_m = τ_c − Σ tau_comp, the plant's step (friction state
implicit), the divergence check, the recording into preallocated arrays and — with
non-ideal sensors — the sensors of the next sample
(:func:`fjr_pin.loop.sensors.sense_into` on the noise drawn up front; generated for the
run's :class:`KernelVariant`). Outputs that need Pinocchio and do not feed back (the
CollisionDetector's F̂) are filled in after the run (``compiled_finish``). The kernel calls the very same compiled
functions the Python classes call (``FlexibleJointPlant.fast_step`` ->
:func:`fjr_pin.physics.plant.flexible_step_into`, ``MotorPD.command`` ->
:func:`fjr_pin.control.controllers.pd_law_into`, ``MomentumObserver.update`` ->
:func:`observers.momentum.momentum_kernel`, ...): each equation is written once.
The kernel receives its arrays by address (see "buffers" below), so that it makes no
reference-count traffic (``benchmarks/step_cost.py`` measures a step against the three
Pinocchio calls it used to need).

The compiled-component protocol (what a controller or observer provides to take
part) is described in :mod:`fjr_pin.loop.protocols`. ``fjr_pin``
never imports ``observers``: the components' kernel is generated from the kernels'
module and name into a small module in the cache directory (``FJR_PIN_CACHE_DIR``,
default ``~/.cache/fjr-pin``), compiled with ``cache=True``, so the first call of a new
combination compiles (seconds, see :func:`compile_seconds`) and later runs — in any
process — load it from numba's cache.
"""

from __future__ import annotations

import hashlib
import importlib.util
import math
import os
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numba import carray, farray, njit, types
from numba.core import config as numba_config
from numba.extending import intrinsic, register_jitable

from fjr_pin.loop.jit import slow_notice
from fjr_pin.loop.protocols import (  # noqa: F401 (as_float & co. re-exported for one release)
    CompiledSpec,
    as_float,
    call_observer_kernel,
    observer_outputs,
    output_layout,
    output_width,
    python_component,
)
from fjr_pin.loop.sensors import sense_into, signal_layout
from fjr_pin.loop.step import (
    REC_KEYS,  # noqa: F401 (re-exported)
    RecordingLayout,
    add_into,
    command_torque_into,
    comp_add_into,
    record_friction_into,
    record_sample_into,
)
from fjr_pin.model.kinetics import (
    KIN_STRIDE,
    coriolis_gravity_into,
    coriolis_matrix_after,
    coriolis_matrix_work_size,
    jacobian_sources_into,
    kinetics_work_size,
    mass_matrix_after,
)
from fjr_pin.physics.contact import CONTACT_OUT, CONTACT_PAR, BodyContact, body_contact_into
from fjr_pin.physics.friction import FRICTION_CURVE, friction_is_set_valued
from fjr_pin.physics.implicit import implicit_buffer_size, implicit_flexible_step_into
from fjr_pin.physics.loads import (
    JointTorque,
    PointForce,
    load_scale,
    point_jacobian,
    point_jacobian_into,
    scaled_wrench_into,
    wrench_torque_into,
)
from fjr_pin.physics.plant import (
    DRIFT_MAX_ITERATIONS,  # noqa: F401 (re-exported)
    DRIFT_TOL,
    drift_finish_into,
    drift_iteration_into,
    drift_sequence,
    flexible_state_layout,
    flexible_step_into,
    held_joints_into,
    hold_check_into,
    joint_torque_into,
    kick_torque_into,
    rigid_state_layout,
    rigid_step_into,
    state_is_valid,
    step_work_shape,
    symmetric_matvec_into,
)

# as_float, call_observer_kernel, observer_outputs live in fjr_pin.loop.protocols; these
# names stay importable from here for one release.

__all__ = [
    "as_float",
    "cache_dir",
    "call_observer_kernel",
    "compile_seconds",
    "observer_outputs",
    "prepare",
    "unsupported_reason",
]


def cache_dir() -> Path:
    """Where the generated step kernels (and numba's cache of them) live."""
    env = os.environ.get("FJR_PIN_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "fjr-pin"


# --------------------------------------------------------------------------- layout
# Int table I (int64) and float buffer F (float64) shared by the generated kernels.
(
    I_N,
    I_NX,
    I_FLEX,
    I_NZ,
    I_FKIND,
    I_NSTEPS,
    I_LIMIT,
    I_NREF,
    I_X,
    I_XN,
    I_V,
    I_FT,
    I_WORK,
    I_CPAR,
    I_CPAR_END,
    I_CST,
    I_CST_END,
    I_REF,
    I_COL_Z,
    I_NOBS,
    I_SYMP,
    I_ZERO_NN,
    I_DRIFT_NN,
    I_IMPL,
    I_SENS,
    I_SPAR,
    I_SPAR_END,
    I_HIST,
    I_HIST_ROWS,
    I_STRUE,
    I_SMEAS,
    I_COL_MEAS,
    I_KIN,
    I_KINW,
    I_CDQ_TRUE,
    I_CDQ_MEAS,
    I_MAT_TRUE,
    I_MAT_MEAS,
    I_OBS,
) = range(39)
#: Per observer, 7 entries from I_OBS: par, par end, st, st end, out col, out end, comp col.
OBS_STRIDE = 7
#: Vectors of length n in block V, in this order.
(
    V_TAU_PREV,
    V_TAU_C,
    V_TAU_M,
    V_COMP,
    V_TAU_EXT,
    V_TAU_F,
    V_TAU_J,
    V_LIMIT,
    V_K,
    V_B,
    V_D,
    V_KICK_EXT,
    V_P,
    V_V_NEW,
    V_ZERO,
    V_HELD,
    V_DRIFT_RHS,
    V_TAU_F_KICK,
    V_C_DQ,
    V_CT_DQ,
    V_G,
    V_C_DQ_MEAS,
    V_CT_DQ_MEAS,
    V_G_MEAS,
) = range(24)
N_VECTORS = 24
# V_C_DQ, V_CT_DQ (and their _MEAS pair) are adjacent: together the (2, n) array
# [C q̇; Cᵀ q̇] of a component with coriolis="vectors" or "transpose" (fjr_pin.loop.protocols;
# C q̇ is computed, at the true / measured state, only when I[I_CDQ_TRUE] / I[I_CDQ_MEAS]).
#: Recording columns: :class:`fjr_pin.loop.step.RecordingLayout` (REC_KEYS, then z, then observers).
#: F[0] = dt, F[1] = max_velocity; blocks start at F_HEAD.
F_HEAD = 2

STATUS_OK, STATUS_DIVERGED, STATUS_BAD_COMMAND, STATUS_DRIFT = 0, 1, 2, 3

# Kernels only the generated step (or another kernel) calls are compiled with
# no_cpython_wrapper=True: numba then builds no Python entry point for them (the
# boxing/unboxing of their array arguments), ~0.4 s of a cold demo.

# --------------------------------------------------------------------------- buffers
# The step kernel receives its arrays as raw addresses (one int64 table, P_*), not as
# numpy arrays. Arrays numba unboxes at the call carry a reference-counted owner, so
# every view the step makes of them and every kernel it hands them to costs an
# atomic increment and decrement; the ~300 of those per step were half the kernel's
# cost (2.3 µs of compute -> 1.1 µs, and the call itself 0.4 -> 0.2 µs, for the
# panda benchmark). Arrays rebuilt with numba.carray from an address have no owner,
# so the same code runs without any of that. The addresses are of arrays that
# CompiledRun keeps alive for the whole run and of Pinocchio's data.M/C (g is the kernel's
# own V_G, see step_terms), checked
# (dtype, shape, layout) before the run and unchanged after it.
# P_MM/P_CM/P_GM: the terms at the *measured* state the components see (with ideal
# sensors the same addresses as P_M/P_C/P_G); P_NOISE: the run's pre-drawn noise.
(P_M, P_C, P_G, P_F, P_I, P_R, P_N, P_NF, P_NI, P_ROWS, P_COLS) = range(11)
(P_MM, P_CM, P_GM, P_NOISE, P_NOISE_COLS) = range(11, 16)
P_SIZE = 16


def _pointer_intrinsic(dtype):
    @intrinsic
    def as_pointer(typingctx, address):
        sig = types.CPointer(dtype)(types.int64)

        def codegen(context, builder, signature, args):
            return builder.inttoptr(args[0], context.get_value_type(types.CPointer(dtype)))

        return sig, codegen

    return as_pointer


f64_pointer = _pointer_intrinsic(types.float64)
i64_pointer = _pointer_intrinsic(types.int64)


@register_jitable
def _terms_at(P, i_m, i_c, i_g):
    """(M, C, g) at the addresses P[i_m], P[i_c], P[i_g] (M, C Fortran-ordered n×n)."""
    n = P[P_N]
    M = farray(f64_pointer(P[i_m]), (n, n))
    C = farray(f64_pointer(P[i_c]), (n, n))
    return M, C, carray(f64_pointer(P[i_g]), (n,))


@njit(cache=True, no_cpython_wrapper=True)
def step_buffers(p):
    """(M, C, g, F, I, R) of the run from the address table at address p."""
    P = carray(i64_pointer(p), (P_SIZE,))
    M, C, g = _terms_at(P, P_M, P_C, P_G)
    F = carray(f64_pointer(P[P_F]), (P[P_NF],))
    I = carray(i64_pointer(P[P_I]), (P[P_NI],))
    R = carray(f64_pointer(P[P_R]), (P[P_ROWS], P[P_COLS]))
    return M, C, g, F, I, R


@njit(cache=True, no_cpython_wrapper=True)
def component_terms(p):
    """(M, C, g) at the measured state, the ones the controller and observers see."""
    return _terms_at(carray(i64_pointer(p), (P_SIZE,)), P_MM, P_CM, P_GM)


@njit(cache=True, no_cpython_wrapper=True)
def noise_rows(p):
    """The run's pre-drawn standard normals, shape (samples, columns)."""
    P = carray(i64_pointer(p), (P_SIZE,))
    return carray(f64_pointer(P[P_NOISE]), (P[P_ROWS], P[P_NOISE_COLS]))


#: Address table -> (M, C, g, F, I, R) of the runs under way. Only read with
#: NUMBA_DISABLE_JIT=1, where the kernels run as plain Python and cannot turn an
#: address back into an array.
_BUFFERS: dict[int, tuple] = {}

if numba_config.DISABLE_JIT:

    def step_buffers(p):  # noqa: F811 - the interpreted stand-in of the kernel above
        """(M, C, g, F, I, R) of the run with address table p (interpreted kernels)."""
        return _BUFFERS[p][:6]

    def component_terms(p):  # noqa: F811
        """(M, C, g) at the measured state (interpreted kernels)."""
        return _BUFFERS[p][6:9]

    def noise_rows(p):  # noqa: F811
        """The run's pre-drawn noise (interpreted kernels)."""
        return _BUFFERS[p][9]


def _address(a: np.ndarray, name: str, dtype, shape, order: str) -> int:
    """The data address of ``a`` after checking it is what the kernel will read it as."""
    ok = a.dtype == dtype and a.shape == shape
    ok = ok and (a.flags.f_contiguous if order == "F" else a.flags.c_contiguous)
    if not ok:
        raise RuntimeError(
            f"compiled loop: {name} is {a.dtype}{a.shape} "
            f"(C {a.flags.c_contiguous}, F {a.flags.f_contiguous}); expected "
            f"{np.dtype(dtype)}{shape}, {order}-contiguous. This is a bug in fjr-pin or an "
            "unsupported Pinocchio build; simulate(..., compiled=False) avoids the compiled loop."
        )
    return int(a.ctypes.data)


# One explicit signature: called with the module constants V_* (which numba types as
# distinct literals) it would otherwise be compiled once per vector, ~15 times.
@njit("float64[::1](float64[::1], int64[::1], int64)", cache=True, no_cpython_wrapper=True)
def vec(F, I, j):
    """The j-th length-n vector of block V."""
    n = I[I_N]
    a = I[I_V] + j * n
    return F[a : a + n]


@njit(cache=True)
def step_sense(k, p):
    """The sensors at step k (:func:`fjr_pin.loop.sensors.sense_into`), recorded as meas.*.

    Runs before the driver's Pinocchio calls at the measured state; also writes the
    true JTS torque (recorded as tau_j).
    """
    M, C, g, F, I, R = step_buffers(p)
    n, nx = I[I_N], I[I_NX]
    x = F[I[I_X] : I[I_X] + nx]
    true = F[I[I_STRUE] : I[I_SMEAS]]
    sn = true.shape[0]
    meas = F[I[I_SMEAS] : I[I_SMEAS] + sn]
    s_q, s_v, s_th, s_w, s_tj, _ = signal_layout(n)
    x_q, x_v, x_th, x_w, _ = flexible_state_layout(n)  # a rigid x starts the same: q, q̇
    for i in range(n):
        true[s_q + i], true[s_v + i] = x[x_q + i], x[x_v + i]
    if I[I_FLEX] != 0:
        tau_j = vec(F, I, V_TAU_J)
        joint_torque_into(x, vec(F, I, V_K), vec(F, I, V_D), tau_j)
        for i in range(n):
            true[s_th + i], true[s_w + i], true[s_tj + i] = x[x_th + i], x[x_w + i], tau_j[i]
    hist = F[I[I_HIST] : I[I_HIST] + I[I_HIST_ROWS] * sn].reshape((I[I_HIST_ROWS], sn))
    sense_into(k, n, true, F[I[I_SPAR] : I[I_SPAR_END]], hist, noise_rows(p)[k], meas)
    c = I[I_COL_MEAS]
    for i in range(sn):
        R[k, c + i] = meas[i]
    return 0


@njit(cache=True)
def sense_next(k, p, status):
    """After a committed step k: the sensors at k + 1 (so the driver can compute the
    terms at the measured state before the next step); ``status`` passed through."""
    if status == STATUS_OK:
        M, C, g, F, I, R = step_buffers(p)
        if I[I_SENS] != 0 and k < I[I_NSTEPS]:
            step_sense(k + 1, p)
    return status


@njit(cache=True, no_cpython_wrapper=True)
def step_head(k, F, I, R, flexible, sensed):
    """Measurements (views of the state, or of the sensors' output) and τ_j at step k.

    ``flexible``, ``sensed``: None or True, the kernel's :class:`KernelVariant` (numba
    compiles only the branch of the variant, see :func:`step_tail`).
    """
    n, nx = I[I_N], I[I_NX]
    x = F[I[I_X] : I[I_X] + nx]
    tau_j = vec(F, I, V_TAU_J)
    if sensed is not None:  # step_sense ran: the measured signals, in sensor order
        s_q, s_v, s_th, s_w, s_tj, s_end = signal_layout(n)
        y = F[I[I_SMEAS] : I[I_SMEAS] + (s_end if flexible is not None else s_th)]
        q, v = y[s_q : s_q + n], y[s_v : s_v + n]
        if flexible is not None:
            return q, v, y[s_th : s_th + n], y[s_w : s_w + n], y[s_tj : s_tj + n]
        empty = F[0:0]
        return q, v, empty, empty, empty
    if flexible is not None:
        a_q, a_v, a_th, a_w, _ = flexible_state_layout(n)
        joint_torque_into(x, vec(F, I, V_K), vec(F, I, V_D), tau_j)
        return x[a_q : a_q + n], x[a_v : a_v + n], x[a_th : a_th + n], x[a_w : a_w + n], tau_j
    a_q, a_v, _ = rigid_state_layout(n)
    empty = F[0:0]
    return x[a_q : a_q + n], x[a_v : a_v + n], empty, empty, empty


@njit(cache=True, no_cpython_wrapper=True)
def step_ref(k, F, I):
    """The controller's reference row of step k (the only row for a constant one)."""
    n3 = 3 * I[I_N]
    row = k if I[I_NREF] > 1 else 0
    a = I[I_REF] + row * n3
    return F[a : a + n3]


@njit(cache=True, no_cpython_wrapper=True)
def coriolis_views(F, I):
    """The two (2, n) arrays [C q̇; Cᵀ q̇] at the true and at the measured state (the
    same array without sensors), as :func:`step_terms` leaves them."""
    n = I[I_N]
    v0 = I[I_V] + V_C_DQ * n
    cv = F[v0 : v0 + 2 * n].reshape((2, n))
    if I[I_SENS] == 0:
        return cv, cv
    m0 = I[I_V] + V_C_DQ_MEAS * n
    return cv, F[m0 : m0 + 2 * n].reshape((2, n))


@njit(cache=True, no_cpython_wrapper=True)
def step_terms(p, matrix):
    """M (into data.M), C q̇, Cᵀq̇, g at the true state (V_C_DQ, V_CT_DQ, V_G) and, with
    sensors (I_SENS), at the measured one (into the measured M and the _MEAS vectors),
    by :func:`fjr_pin.model.kinetics.coriolis_gravity_into` and
    :func:`~fjr_pin.model.kinetics.mass_matrix_after` (C q̇ only where I_CDQ_TRUE /
    I_CDQ_MEAS asks for it). ``matrix`` (None or True): the kernel also computes the
    Coriolis matrix (:func:`~fjr_pin.model.kinetics.coriolis_matrix_after`) into
    data.C where I_MAT_TRUE asks for it, into the measured C where I_MAT_MEAS does.

    What ``crba``, ``computeCoriolisMatrix`` and ``computeGeneralizedGravity`` gave the
    step before issue 24, without leaving compiled code.
    """
    M, C, g, F, I, R = step_buffers(p)
    Mm, Cm, gm = component_terms(p)
    n, nx = I[I_N], I[I_NX]
    x = F[I[I_X] : I[I_X] + nx]
    a, w = I[I_KIN], I[I_KINW]
    T = F[a : a + KIN_STRIDE * n].reshape((n, KIN_STRIDE))
    g0 = F[a + KIN_STRIDE * n : a + KIN_STRIDE * n + 3]
    W = F[w : w + kinetics_work_size(n)]
    WC = F[w + kinetics_work_size(n) : w + kinetics_work_size(n) + coriolis_matrix_work_size(n)]
    a_q, a_v, _ = rigid_state_layout(n)  # q, q̇ lead both plants' states
    v0 = I[I_V] + V_C_DQ * n
    cv = F[v0 : v0 + 2 * n]
    coriolis_gravity_into(
        T, g0, x[a_q : a_q + n], x[a_v : a_v + n], W, cv[:n], cv[n:], vec(F, I, V_G),
        I[I_CDQ_TRUE] != 0,
    )  # fmt: skip
    mass_matrix_after(T, W, WC, M)
    if matrix is not None and I[I_MAT_TRUE] != 0:
        coriolis_matrix_after(T, W, WC, C)
    if I[I_SENS] == 0:
        return 0
    s_q, s_v = signal_layout(n)[:2]
    y = F[I[I_SMEAS] : I[I_SMEAS] + s_v + n]
    m0 = I[I_V] + V_C_DQ_MEAS * n
    cm = F[m0 : m0 + 2 * n]
    coriolis_gravity_into(
        T, g0, y[s_q : s_q + n], y[s_v : s_v + n], W, cm[:n], cm[n:], vec(F, I, V_G_MEAS),
        I[I_CDQ_MEAS] != 0,
    )  # fmt: skip
    mass_matrix_after(T, W, WC, Mm)
    if matrix is not None and I[I_MAT_MEAS] != 0:
        coriolis_matrix_after(T, W, WC, Cm)
    return 0


@njit(cache=True)
def terms_kernel(k, p):
    """The terms of step k (:func:`step_terms`) without the Coriolis matrix: the first
    of the three kernels a step runs (then the components', then the plant's)."""
    return step_terms(p, None)


@njit(cache=True)
def terms_matrix_kernel(k, p):
    """:func:`terms_kernel` with the Coriolis matrix where the int table asks for it
    (integrator="implicit", or a component with coriolis="matrix")."""
    return step_terms(p, True)


@njit(cache=True, no_cpython_wrapper=True)
def impl_view(F, I):
    """The history/scratch buffer of integrator="implicit" (:mod:`fjr_pin.physics.implicit`)."""
    return F[I[I_IMPL] : I[I_IMPL] + implicit_buffer_size(I[I_N])]


@njit(cache=True, no_cpython_wrapper=True, inline="always")
def step_tail(k, M, C, Cv, g, F, I, R, flexible, symplectic, implicit, set_valued, curves):
    """τ_m, recording, the plant step and the divergence check (after the components).

    Cv = [C q̇; Cᵀ q̇] at the true state (:func:`step_terms`); C, the Coriolis matrix
    (data.C), is read only by ``implicit`` (its trapezoidal Coriolis term).

    ``flexible``, ``symplectic``, ``implicit``, ``set_valued``, ``curves``: None or
    True, the generated tail kernel's :class:`KernelVariant`, as constants. numba prunes
    a branch on ``arg is None`` of a constant before typing it, so a kernel compiles only
    its own plant step: a rigid run never compiles the flexible-joint step, a
    semi-implicit one not the symplectic kick, a LuGre one not the Stribeck curve nor the
    set-valued Gauss-Seidel solve. Inlined into the tail kernel (``inline="always"``):
    a kernel of its own would be compiled, and its whole module optimised, once more.
    """
    n, x, x_new = state_views(F, I)
    nz = I[I_NZ]
    tau_c, tau_m, comp = vec(F, I, V_TAU_C), vec(F, I, V_TAU_M), vec(F, I, V_COMP)
    tau_ext, tau_f, tau_j = vec(F, I, V_TAU_EXT), vec(F, I, V_TAU_F), vec(F, I, V_TAU_J)
    if not command_torque_into(tau_c, comp, vec(F, I, V_LIMIT), I[I_LIMIT] != 0, tau_m):
        return STATUS_BAD_COMMAND
    rec = R[k]
    record_sample_into(rec, x, tau_m, tau_c, tau_ext, tau_j, n, I[I_FLEX] != 0, nz, I[I_COL_Z])
    if k == I[I_NSTEPS]:
        return STATUS_OK
    ft = F[I[I_FT] : I[I_FT] + 6 * n].reshape((6, n))
    work = work_view(F, I)
    h = F[0]
    a_v = rigid_state_layout(n)[1]  # q̇ sits at the same offset in the flexible state
    ext, c_dq = tau_ext, Cv[0]
    if symplectic is not None:  # the kick: the fast step with C q̇ -> −Cᵀ q̇ (see symplectic_step)
        ext = vec(F, I, V_KICK_EXT)
        kick_torque_into(Cv[1], tau_ext, ext)
        c_dq = vec(F, I, V_ZERO)  # zeros
    if flexible is not None and implicit is not None:  # integrator="implicit"
        implicit_flexible_step_into(
            x, tau_m, ext, M, C, g, vec(F, I, V_K), vec(F, I, V_B), vec(F, I, V_D),
            I[I_FKIND], ft, h, x_new, tau_f, tau_j, work, impl_view(F, I),
        )  # fmt: skip
    elif flexible is not None:
        flexible_step_into(
            x, tau_m, ext, M, c_dq, g, vec(F, I, V_K), vec(F, I, V_B), vec(F, I, V_D),
            I[I_FKIND], ft, h, x_new, tau_f, tau_j, work,
        )  # fmt: skip
    else:
        rigid_step_into(
            x, tau_m, ext, M, c_dq, g, I[I_FKIND], ft, h, x_new, tau_f, work, set_valued, curves
        )
    record_friction_into(rec, tau_f, n)
    if symplectic is not None:
        v_new = x_new[a_v : a_v + n]
        symmetric_matvec_into(M, v_new, vec(F, I, V_P))
        held_joints_into(I[I_FKIND], ft, I[I_FLEX] != 0, v_new, vec(F, I, V_HELD))
        kick = vec(F, I, V_TAU_F_KICK)
        for i in range(n):
            kick[i] = tau_f[i]
        return STATUS_DRIFT  # the driver iterates step_drift with M(q⁺), then step_finish
    return step_commit(F, I)


@njit(cache=True, no_cpython_wrapper=True)
def state_views(F, I):
    """(n, x, x_new): the joint count and the state before and after the step."""
    nx = I[I_NX]
    return I[I_N], F[I[I_X] : I[I_X] + nx], F[I[I_XN] : I[I_XN] + nx]


@njit(cache=True, no_cpython_wrapper=True)
def work_view(F, I):
    """The plant step's scratch array, shape ``step_work_shape(n)``."""
    rows, cols = step_work_shape(I[I_N])
    return F[I[I_WORK] : I[I_WORK] + rows * cols].reshape((rows, cols))


@njit(cache=True, no_cpython_wrapper=True)
def step_commit(F, I):
    """Divergence check, then x <- x_new and τ_m,prev <- τ_m."""
    n, x, x_new = state_views(F, I)
    nx = x.shape[0]
    if not state_is_valid(x_new, n, I[I_FLEX] != 0, F[1]):
        return STATUS_DIVERGED
    for i in range(nx):
        x[i] = x_new[i]
    tau_prev, tau_m = vec(F, I, V_TAU_PREV), vec(F, I, V_TAU_M)
    for i in range(n):
        tau_prev[i] = tau_m[i]
    return STATUS_OK


@njit(cache=True)
def step_drift(p):
    """One drift iteration with data.M = M(q⁺) (the driver's crba); 1 when converged."""
    M, C, g, F, I, R = step_buffers(p)
    n, x, x_new = state_views(F, I)
    work = work_view(F, I)
    A = F[I[I_DRIFT_NN] : I[I_DRIFT_NN] + n * n].reshape((n, n))
    a_q = rigid_state_layout(n)[0]
    done = drift_iteration_into(
        M, vec(F, I, V_P), x[a_q : a_q + n], F[0], x_new[a_q : a_q + n], vec(F, I, V_V_NEW),
        vec(F, I, V_ZERO), work[6 : 6 + n, :n], DRIFT_TOL, vec(F, I, V_HELD), A,
        vec(F, I, V_DRIFT_RHS),
    )  # fmt: skip
    return 1 if done else 0


@njit(cache=True)
def step_hold(k, p):
    """After a drift: the held joints' friction (recorded at step k), or their release
    (:func:`fjr_pin.physics.plant.hold_check_into`); 1 when one was released (drift again)."""
    M, C, g, F, I, R = step_buffers(p)
    n = I[I_N]
    ft = F[I[I_FT] : I[I_FT] + 6 * n].reshape((6, n))
    tau_f = vec(F, I, V_TAU_F)
    released = hold_check_into(
        M, vec(F, I, V_P), vec(F, I, V_V_NEW), F[0], vec(F, I, V_HELD),
        vec(F, I, V_TAU_F_KICK), ft, tau_f,
    )  # fmt: skip
    record_friction_into(R[k], tau_f, n)
    return 1 if released else 0


@njit(cache=True)
def step_finish(p):
    """After the drift: q̇⁺ = (q⁺ − q)/h, then :func:`step_commit`."""
    M, C, g, F, I, R = step_buffers(p)
    n, x, x_new = state_views(F, I)
    a_q, a_v, _ = rigid_state_layout(n)  # q and q̇ lead the flexible state too
    drift_finish_into(x[a_q : a_q + n], x_new[a_q : a_q + n], F[0], x_new[a_v : a_v + n])
    return step_commit(F, I)


@njit(cache=True)
def step_finish_sensed(k, p):
    """:func:`step_finish` of step k, then the sensors at k + 1 (:func:`sense_next`)."""
    return sense_next(k, p, step_finish(p))


# The generated kernel passes obs_slices/add_comp the observer's index as np.int64(j), not
# as the literal j: numba would compile them once per index (and an explicit signature,
# like vec's, compiles at import: 0.3 s of a cold start before anything runs in parallel).
@njit(cache=True, no_cpython_wrapper=True)
def obs_slices(k, F, I, R, j):
    """(par, st, out) of observer j at step k."""
    b = I_OBS + OBS_STRIDE * j
    return F[I[b] : I[b + 1]], F[I[b + 2] : I[b + 3]], R[k, I[b + 4] : I[b + 5]]


@njit(cache=True, no_cpython_wrapper=True)
def add_comp(k, F, I, R, j):
    """Σ tau_comp += observer j's tau_comp (if it has one)."""
    c = I[I_OBS + OBS_STRIDE * j + 6]
    if c >= 0:
        comp_add_into(vec(F, I, V_COMP), R[k, c : c + I[I_N]])


@njit(cache=True, no_cpython_wrapper=True)
def ctl_slices(F, I):
    """(par, st) of the controller."""
    return F[I[I_CPAR] : I[I_CPAR_END]], F[I[I_CST] : I[I_CST_END]]


_TEMPLATE = '''"""Generated by fjr_pin.loop.fast for one combination of compiled components; do not edit."""
# key: {key}
import numpy as np  # noqa: F401 (np.int64 of an observer's index)
from numba import njit

from fjr_pin.loop.fast import (
    V_COMP, V_TAU_C, V_TAU_PREV, add_comp, component_terms, coriolis_views, ctl_slices,
    obs_slices, step_buffers, step_head, step_ref, vec,
)
from fjr_pin.loop.step import comp_reset_into
{imports}


@njit(cache=True)
def step(k, p):
    M, C, g, F, I, R = step_buffers(p)
    Mm, Cm, gm = component_terms(p)
    Cv, Cvm = coriolis_views(F, I)
    dt = F[0]
    q, dq, th, w, tj = step_head(k, F, I, R, {head})
    tp = vec(F, I, V_TAU_PREV)
    comp_reset_into(vec(F, I, V_COMP))
{observers}
    cpar, cst = ctl_slices(F, I)
    _ctl(k, dt, Mm, {ctl_c}, gm, q, dq, th, w, tj, step_ref(k, F, I), cpar, cst, vec(F, I, V_TAU_C))
    return 0
'''

_OBS_CALL = """    par, st, out = obs_slices(k, F, I, R, np.int64({j}))
    _o{j}(k, dt, Mm, {c}, gm, q, dq, th, w, tj, tp, par, st, out)
    add_comp(k, F, I, R, np.int64({j}))"""

_TAIL_TEMPLATE = '''"""Generated by fjr_pin.loop.fast for one plant step (a KernelVariant); do not edit."""
# key: {key}
from numba import njit

from fjr_pin.loop.fast import coriolis_views, sense_next, step_buffers, step_tail  # noqa: F401


@njit(cache=True)
def tail(k, p):
    M, C, g, F, I, R = step_buffers(p)
    Cv = coriolis_views(F, I)[0]
    return {tail}
'''


@dataclass(frozen=True)
class StepKernels:
    """The three compiled kernels of one control step, (k, p) -> status each, in the
    order both drivers call them: ``terms`` (M, C q̇, Cᵀq̇, g — and the Coriolis matrix
    where needed — at the true and the measured state: :func:`terms_kernel` or
    :func:`terms_matrix_kernel`), ``front`` (generated for the run's components: the
    measurements, the observers, the controller) and ``tail`` (generated for its
    :class:`KernelVariant`: τ_m, the recording, the plant step, the sensors of the next
    step; its status is the step's).

    Three kernels called through their addresses rather than one that calls the three
    parts: numba links every callee into a kernel and optimises and compiles the whole
    module again, so the plant step and the kinetics (most of the code) were compiled
    once more for every combination of components (seconds of a cold start); now each
    part is compiled once and a new combination compiles its components only.
    """

    terms: object
    front: object
    tail: object

    def all(self) -> tuple:
        return self.terms, self.front, self.tail


_KERNEL_CACHE: dict[str, object] = {}
#: Whether a run without Python loads and without the symplectic drift runs its steps in
#: the compiled loop :func:`drive_steps` (True) or calls the step kernel from a Python
#: loop (the benchmarks time the kernel alone that way). The same kernels, the same bits.
COMPILED_DRIVER = True
_COMPILE_SECONDS: dict[str, float] = {}


#: What a compile that takes over a second prints on stderr (once per process).
COMPILING_NOTICE = "compiling the simulation kernels (first run only) …"


#: numba's LLVM optimisation level while a step kernel compiles (and every kernel it calls
#: that compiles with it), unless NUMBA_OPT is set. The step's time was the same at 1 as at
#: numba's default 3 (panda, benchmarks/step_cost.py: 7.9 µs both, when Pinocchio computed
#: the terms) while a cold first run compiles ~2 s faster: the step's own kernels are short
#: loops. The kinetics kernels are the exception, compiled at numba's default level
#: (before the step, which then uses them): the Coriolis matrix (O(n²) entries) takes 0.91
#: µs at 1 and 0.62 at 3 on the panda (the recursion for C q̇, Cᵀq̇, g: 0.71 at both).
STEP_OPT_LEVEL = 1


@contextmanager
def _opt_level(level: int):
    """numba's optimisation level set to ``level`` for what compiles inside the block.

    numba reads ``config.OPT`` whenever it builds a pass pipeline, so the level applies
    to these compiles only; the compiler lock is held so that no other thread compiles
    at it meanwhile. An explicit NUMBA_OPT is the user's choice and is kept.
    """
    if "NUMBA_OPT" in os.environ or numba_config.DISABLE_JIT:
        yield
        return
    from numba.core.compiler_lock import global_compiler_lock
    from numba.core.registry import cpu_target

    with global_compiler_lock:
        cpu_target.target_context.codegen()  # its target machine keeps the process's level
        saved = numba_config.OPT
        numba_config.OPT = numba_config._OptLevel(level)
        try:
            yield
        finally:
            numba_config.OPT = saved


def _compile_step(kernels: StepKernels, tag: str, variant: KernelVariant) -> None:
    """Compile the three kernels of a step for (k, p) — or load them from numba's cache —
    now, with the drift kernels the driver calls after them in a symplectic run.

    The Coriolis matrix's kernel (:func:`~fjr_pin.model.kinetics.coriolis_matrix_after`,
    in :func:`terms_matrix_kernel`) is compiled first, at numba's own optimisation
    level (:data:`STEP_OPT_LEVEL`'s note), and the terms kernel then uses it.
    Prints :data:`COMPILING_NOTICE` if that takes more than a second and records the
    time in :func:`compile_seconds`.
    """
    i64 = types.int64
    todo = [(kernel, (i64, i64)) for kernel in kernels.all()]
    if variant.symplectic:
        todo += [(step_drift, (i64,)), (step_finish_sensed, (i64, i64))]
        todo += [(step_hold, (i64, i64))] if not variant.flexible else []
    todo = [(d, sig) for d, sig in todo if hasattr(d, "compile") and sig not in d.overloads]
    if not todo:
        return
    from fjr_pin.loop.warm import matrix_signature, wait_for

    t0 = time.perf_counter()
    with slow_notice(COMPILING_NOTICE):
        matrix = any(d is terms_matrix_kernel for d, _ in todo)
        if matrix and hasattr(coriolis_matrix_after, "compile"):
            coriolis_matrix_after.compile(matrix_signature())
        for dispatcher, sig in todo:
            if dispatcher is kernels.tail:  # a child may be compiling it (fjr_pin.loop.warm)
                wait_for(dispatcher)
            with _opt_level(STEP_OPT_LEVEL):
                dispatcher.compile(sig)
    _COMPILE_SECONDS.setdefault(tag, time.perf_counter() - t0)


def compile_seconds() -> dict[str, float]:
    """Seconds each generated step kernel took to compile in this process, by key.

    A value well below a second means numba loaded the kernel from its cache.
    """
    return dict(_COMPILE_SECONDS)


def _importable(fn) -> tuple[str, str] | None:
    mod, name = getattr(fn, "__module__", None), getattr(fn, "__name__", None)
    if not mod or not name or not hasattr(fn, "py_func") and not callable(fn):
        return None
    if getattr(sys.modules.get(mod), name, None) is not fn:
        return None
    return mod, name


_DIGESTS: dict[tuple, str] = {}


def _sources_digest(modules) -> str:
    """Hash of the kernels' source files (re-read only when a file's mtime/size moves)."""
    mods = sorted(
        set(modules)
        | {
            __name__,
            "fjr_pin.physics.plant",
            "fjr_pin.physics.friction",
            "fjr_pin.physics.loads",
            "fjr_pin.loop.step",
            "fjr_pin.physics.implicit",
            "fjr_pin.model.kinetics",
        }
    )
    paths = [getattr(sys.modules[mod], "__file__", None) for mod in mods]
    stats = []
    for path in paths:
        try:
            st = os.stat(path) if path else None
        except OSError:
            st = None
        stats.append((st.st_mtime_ns, st.st_size) if st else None)
    key = (tuple(mods), tuple(stats))
    if key in _DIGESTS:
        return _DIGESTS[key]
    import numba

    h = hashlib.sha256()
    for mod, path, st in zip(mods, paths, stats, strict=True):
        h.update(mod.encode())
        if st is not None:
            h.update(Path(path).read_bytes())
    h.update(numba.__version__.encode())
    h.update(sys.version.encode())
    from fjr_pin.loop.jit import (
        fingerprint,  # every kernel file, callees of the components included
    )

    h.update(fingerprint().encode())
    _DIGESTS[key] = digest = h.hexdigest()[:16]
    return digest


@dataclass(frozen=True)
class KernelVariant:
    """The plant step a generated step kernel is compiled for (numba prunes the rest).

    Read from the run's int table (:meth:`of`), so the kernel and the buffers it runs
    on cannot disagree. Part of the kernel's key: a run compiles only what it uses.
    """

    flexible: bool
    symplectic: bool
    implicit: bool
    sensed: bool
    #: A rigid plant whose friction is a Coulomb/Stribeck curve (FRICTION_CURVE) / is
    #: set-valued (exact sign); the flexible step treats every law joint by joint.
    curves: bool = True
    set_valued: bool = True

    @classmethod
    def of(cls, I: np.ndarray, F: np.ndarray) -> KernelVariant:
        """The variant of the run with int table ``I`` and float buffer ``F`` (I_*)."""
        n = int(I[I_N])
        ftable = F[I[I_FT] : I[I_FT] + 6 * n].reshape((6, n))
        return cls._from(
            bool(I[I_FLEX]), bool(I[I_SYMP]), bool(I[I_IMPL]), bool(I[I_SENS]),
            int(I[I_FKIND]), ftable,
        )  # fmt: skip

    @classmethod
    def of_spec(cls, spec) -> KernelVariant:
        """The variant a :class:`~fjr_pin.loop.simulation.RunSpec` will run, before its
        buffers exist (the same as :meth:`of` on them: tested)."""
        fkind, ftable = spec.plant._compiled_friction()
        return cls._from(
            bool(spec.plant.flexible), spec.integrator == "symplectic",
            spec.integrator == "implicit", not spec.sensors.ideal, int(fkind),
            np.asarray(ftable, dtype=float).reshape((6, spec.nv)),
        )  # fmt: skip

    @classmethod
    def _from(cls, flexible, symplectic, implicit, sensed, fkind, ftable) -> KernelVariant:
        curves = not flexible and fkind == FRICTION_CURVE
        set_valued = curves and bool(friction_is_set_valued(fkind, ftable))
        return cls(flexible, symplectic, flexible and implicit, sensed, curves, set_valued)

    def key(self) -> str:
        """The kernel-key suffix, e.g. ``"|rigid"`` or ``"|flexible|implicit|sensed"``."""
        names = ("symplectic", "implicit", "sensed", "curves", "set-valued")
        flags = (self.symplectic, self.implicit, self.sensed, self.curves, self.set_valued)
        return (
            "|flexible" * self.flexible
            + "|rigid" * (not self.flexible)
            + "".join(f"|{name}" for name, on in zip(names, flags, strict=True) if on)
        )

    def template_fields(self) -> dict[str, str]:
        """The step_head arguments of the generated components kernel ("head") and the
        return expression of the generated tail kernel ("tail")."""
        flag = {True: "True", False: "None"}
        flags = (self.flexible, self.symplectic, self.implicit, self.set_valued, self.curves)
        tail = f"step_tail(k, M, C, Cv, g, F, I, R, {', '.join(flag[f] for f in flags)})"
        return {
            "head": f"{flag[self.flexible]}, {flag[self.sensed]}",
            "tail": f"sense_next(k, p, {tail})" if self.sensed else tail,
        }


def _generated(template: str, key: str, digest: str, prefix: str, **fields):
    """The module generated from ``template`` for ``key`` (written into
    :func:`cache_dir` as ``fjr_{prefix}_<tag>.py`` when new or changed, imported once
    per process as ``_fjr_pin_{prefix}_<tag>``) and its tag."""
    tag = hashlib.sha256((key + digest).encode()).hexdigest()[:16]
    modname = f"_fjr_pin_{prefix}_{tag}"
    if modname in sys.modules:
        return sys.modules[modname], tag
    source = template.format(key=key, **fields)
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"fjr_{prefix}_{tag}.py"
    if not path.exists() or path.read_text() != source:
        from fjr_pin.data.files import write_text

        write_text(path, source)
    spec = importlib.util.spec_from_file_location(modname, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[modname] = module
    spec.loader.exec_module(module)
    return module, tag


def _tail_kernel(variant: KernelVariant):
    """The generated, compiled-on-demand tail kernel of ``variant`` (:class:`StepKernels`)."""
    module, _ = _generated(
        _TAIL_TEMPLATE, variant.key(), _sources_digest([]), "tail",
        tail=variant.template_fields()["tail"],
    )  # fmt: skip
    return module.tail


def _step_kernel(ctl_fn, obs_fns, variant: KernelVariant, forms=None):
    """(:class:`StepKernels`, tag) for this controller/observers combination and plant
    step (:class:`KernelVariant`), compiled (or loaded from numba's cache); ``forms``:
    each component's ``coriolis`` (controller first; default all "matrix"), what its C
    argument is."""
    if not isinstance(variant, KernelVariant):
        raise TypeError(f"_step_kernel: variant must be a KernelVariant, got {variant!r}")
    names = [_importable(ctl_fn)] + [_importable(f) for f in obs_fns]
    forms = tuple(forms) if forms is not None else ("matrix",) * len(names)
    arg = {"matrix": "Cm", "vectors": "Cvm", "transpose": "Cvm"}
    key = "|".join(f"{m}.{n}:{f[0]}" for (m, n), f in zip(names, forms, strict=True))
    key += "|flexible" * variant.flexible + "|sensed" * variant.sensed  # what the front reads
    digest = _sources_digest([m for m, _ in names])
    # the Coriolis matrix (kinetics.coriolis_matrix_after, in the terms kernel): at the
    # true state for the implicit step (and a component that reads it without sensors),
    # at the measured one for a component that reads it with sensors
    matrix = variant.implicit or "matrix" in forms
    terms = terms_matrix_kernel if matrix else terms_kernel
    full = f"{key}|{variant.key()}|{'matrix' if matrix else 'lean'}"
    tag = hashlib.sha256((full + digest).encode()).hexdigest()[:16]
    if tag in _KERNEL_CACHE:
        return _KERNEL_CACHE[tag], tag
    imports = [f"from {names[0][0]} import {names[0][1]} as _ctl"]
    imports += [f"from {m} import {n} as _o{j}" for j, (m, n) in enumerate(names[1:])]
    module, _ = _generated(
        _TEMPLATE, key, digest, "step",
        imports="\n".join(imports),
        observers="\n".join(
            _OBS_CALL.format(j=j, c=arg[forms[j + 1]]) for j in range(len(obs_fns))
        ),
        ctl_c=arg[forms[0]],
        head=variant.template_fields()["head"],
    )  # fmt: skip
    kernels = StepKernels(terms, module.step, _tail_kernel(variant))
    _compile_step(kernels, tag, variant)
    _KERNEL_CACHE[tag] = kernels
    return kernels, tag


# --------------------------------------------------------------------------- support
#: The integrators the compiled loop runs (the symplectic one drives the drift itself).
COMPILED_INTEGRATORS = ("semi-implicit", "symplectic", "implicit")


def unsupported_reason(spec):
    """Why the compiled path cannot run this :class:`fjr_pin.loop.simulation.RunSpec` (None
    if it can)."""
    from fjr_pin.physics.friction import FRICTION_CUSTOM
    from fjr_pin.physics.plant import FlexibleJointPlant, RigidPlant

    plant, controller, observers, loads = spec.plant, spec.controller, spec.observers, spec.loads
    if spec.integrator not in COMPILED_INTEGRATORS:
        return (
            f"integrator {spec.integrator!r} (only {' and '.join(map(repr, COMPILED_INTEGRATORS))} "
            "are compiled)"
        )
    if spec.substeps != 1:
        return "substeps > 1"
    if type(plant) not in (FlexibleJointPlant, RigidPlant):
        return f"plant type {type(plant).__name__}"
    if plant._compiled_friction()[0] == FRICTION_CUSTOM:
        return f"friction model {type(plant.friction).__name__}"
    why = python_component(controller, observers)
    if why is not None:
        return why
    for load in loads:
        if not callable(getattr(load, "joint_torque", None)):
            return f"load {load!r} has no joint_torque"
    return None


class CompiledRun:
    """A prepared compiled run: buffers, the step kernel and its Python driver."""

    def __init__(self, spec, ctl_spec, obs_specs, sensing=None):
        plant = spec.plant
        self.plant, self.n, self.nx, self.n_steps = plant, plant.arm.nv, plant.nx, spec.n_steps
        self.flexible = flexible = bool(plant.flexible)
        self.sensing, self.obs_specs, self.names = sensing, obs_specs, spec.names
        self.symplectic = spec.integrator == "symplectic"
        implicit = spec.integrator == "implicit" and flexible
        ref = np.ascontiguousarray(ctl_spec.inputs, dtype=float)
        self.blocks, size = self._allocate(ctl_spec, ref, obs_specs, sensing, implicit)
        # ---- recording columns
        self.layout = layout = RecordingLayout.of(plant, sensing is None)
        self.base = layout.col_z
        col, self.out_cols = layout.width, []
        for o in obs_specs:
            width = output_width(o.outputs, self.n)
            self.out_cols.append((col, col + width))
            col += width
        forms = [getattr(s, "coriolis", "matrix") for s in (ctl_spec, *obs_specs)]
        #: C q̇ at the true state: for the semi-implicit plant step (the implicit one uses
        #: the matrix, the symplectic one Cᵀq̇) or a "vectors" component without sensors;
        #: at the measured state: for a "vectors" component with sensors.
        vectors = "vectors" in forms
        self.cdq_true = (not implicit and not self.symplectic) or (vectors and sensing is None)
        self.cdq_meas = vectors and sensing is not None
        #: The Coriolis matrix at the measured state: only for a component that asks for
        #: it; at the true state: for integrator="implicit" (or that component without
        #: sensors). The terms kernel computes it; everything else reads its O(n) vectors.
        self.matrix_meas = "matrix" in forms
        self.matrix_true = implicit or (self.matrix_meas and sensing is None)
        self.I = self._int_table(spec, ref, implicit)
        self.F = self._float_buffer(spec, size, ctl_spec, ref)
        self.V = self.F[slice(*self.blocks["V"])].reshape(N_VECTORS, self.n)
        if spec.limit is not None:
            self.V[V_LIMIT] = spec.limit
        if flexible:
            self.V[V_K], self.V[V_B], self.V[V_D] = plant.K, plant.B, plant.D
        self.R = np.empty((spec.n_steps + 1, col))  # every entry is written by the loop
        self.kernels, self.tag = _step_kernel(
            ctl_spec.kernel, [o.kernel for o in obs_specs], KernelVariant.of(self.I, self.F),
            forms,
        )  # fmt: skip

    def _allocate(self, ctl_spec, ref, obs_specs, sensing, implicit):
        """(name -> (start, end) in F, size of F) of the run's float blocks."""
        n, nx = self.n, self.nx
        blocks, size = {}, F_HEAD
        rows, cols = step_work_shape(n)
        lengths = [("x", nx), ("xn", nx), ("V", N_VECTORS * n), ("ft", 6 * n)]
        lengths += [("work", rows * cols), ("zero_nn", n * n), ("drift_nn", n * n)]
        lengths += [("impl", implicit_buffer_size(n) if implicit else 0)]
        kin_work = kinetics_work_size(n) + coriolis_matrix_work_size(n)
        lengths += [("kin", KIN_STRIDE * n + 3), ("kinw", kin_work)]
        lengths += [("cpar", ctl_spec.par.size), ("cst", ctl_spec.st.size), ("ref", ref.size)]
        if sensing is not None:
            sn = len(sensing.names) * n
            lengths += [("spar", sensing.par.size), ("hist", sensing.hist.size)]
            lengths += [("strue", sn), ("smeas", sn)]
        for j, o in enumerate(obs_specs):
            lengths += [(f"par{j}", o.par.size), (f"st{j}", o.st.size)]
        for name, length in lengths:
            blocks[name] = (size, size + int(length))
            size += int(length)
        return blocks, size

    def _int_table(self, spec, ref, implicit) -> np.ndarray:
        """The int table I (see I_*): sizes, flags and where each block starts."""
        blocks, n, sensing, obs_specs = self.blocks, self.n, self.sensing, self.obs_specs
        I = np.zeros(I_OBS + OBS_STRIDE * len(obs_specs), dtype=np.int64)
        fkind, _ = self.plant._compiled_friction()
        I[I_N], I[I_NX], I[I_FLEX], I[I_NZ] = n, self.nx, int(self.flexible), self.plant.nz
        I[I_FKIND], I[I_NSTEPS], I[I_LIMIT] = fkind, spec.n_steps, int(spec.limit is not None)
        I[I_NREF] = ref.shape[0]
        I[I_X], I[I_XN], I[I_V] = blocks["x"][0], blocks["xn"][0], blocks["V"][0]
        I[I_FT], I[I_WORK] = blocks["ft"][0], blocks["work"][0]
        I[I_CPAR], I[I_CPAR_END] = blocks["cpar"]
        I[I_CST], I[I_CST_END] = blocks["cst"]
        I[I_REF] = blocks["ref"][0]
        I[I_COL_Z], I[I_NOBS] = self.base, len(obs_specs)
        I[I_SYMP], I[I_ZERO_NN] = int(self.symplectic), blocks["zero_nn"][0]
        I[I_DRIFT_NN] = blocks["drift_nn"][0]
        I[I_IMPL] = blocks["impl"][0] if implicit else 0
        I[I_KIN], I[I_KINW] = blocks["kin"][0], blocks["kinw"][0]
        I[I_CDQ_TRUE], I[I_CDQ_MEAS] = int(self.cdq_true), int(self.cdq_meas)
        I[I_MAT_TRUE] = int(self.matrix_true)
        I[I_MAT_MEAS] = int(self.matrix_meas and sensing is not None)
        if sensing is not None:
            I[I_SENS] = 1
            I[I_SPAR], I[I_SPAR_END] = blocks["spar"]
            I[I_HIST], I[I_HIST_ROWS] = blocks["hist"][0], sensing.hist.shape[0]
            I[I_STRUE], I[I_SMEAS] = blocks["strue"][0], blocks["smeas"][0]
            I[I_COL_MEAS] = self.layout.col_meas
        for j, o in enumerate(obs_specs):
            b = I_OBS + OBS_STRIDE * j
            I[b], I[b + 1] = blocks[f"par{j}"]
            I[b + 2], I[b + 3] = blocks[f"st{j}"]
            I[b + 4], I[b + 5] = self.out_cols[j]
            comp_col = {name: c for name, c, _ in output_layout(o.outputs, n)}.get("tau_comp")
            I[b + 6] = -1 if comp_col is None else self.out_cols[j][0] + comp_col
        return I

    def _float_buffer(self, spec, size, ctl_spec, ref) -> np.ndarray:
        """The float buffer F: dt, max velocity, then the blocks' initial contents."""
        F = np.zeros(size)
        F[0], F[1] = spec.dt, spec.max_velocity
        _, ftable = self.plant._compiled_friction()
        contents = {"ft": ftable.ravel(), "cpar": ctl_spec.par, "cst": ctl_spec.st}
        contents["ref"] = ref.ravel()
        kin = self.plant.arm.kinetics
        contents["kin"] = np.concatenate([kin.table.ravel(), kin.gravity])
        for j, o in enumerate(self.obs_specs):
            contents[f"par{j}"], contents[f"st{j}"] = o.par, o.st
        if self.sensing is not None:
            contents["spar"] = self.sensing.par
            self.noise = np.ascontiguousarray(self.sensing.noise, dtype=float)
        else:
            self.noise = np.zeros((spec.n_steps + 1, 0))
        for name, value in contents.items():
            a, b = self.blocks[name]
            F[a:b] = value
        return F

    @property
    def x(self) -> np.ndarray:
        a, b = self.blocks["x"]
        return self.F[a:b]

    @property
    def x_new(self) -> np.ndarray:
        a, b = self.blocks["xn"]
        return self.F[a:b]

    def obs_state(self, j) -> np.ndarray:
        a, b = self.blocks[f"st{j}"]
        return self.F[a:b]

    def run(self, x0, loads, arm, dt, bar=None):
        """Drive the loop; returns (status, k) with status 0 on success."""
        x = self.x
        x[:] = x0
        model, data = arm.model, arm.data
        # the terms at the measured state go to a Data of their own (with sensors)
        self.meas_data = dm = model.createData() if self.sensing is not None else data
        # data.M/C are views of Pinocchio's own buffers: the kernel writes M, C (where a
        # part needs the matrix) and g into them every step (step_terms), before any read.
        P = self.address_table(data, dm)
        p = int(P.ctypes.data)
        g, gm = self._gravity_vectors()
        _BUFFERS[p] = (data.M, data.C, g, self.F, self.I, self.R, dm.M, dm.C, gm)
        _BUFFERS[p] += (self.noise,)
        # no Pinocchio pass of the loop leaves data.J: the loads compute their own
        tau_ext = self.V[V_TAU_EXT]
        self.loads = CompiledLoads(loads, arm, dt, self.n_steps, tau_ext, x)
        try:
            return self._loop(p, P, x, arm, bar)
        finally:
            _BUFFERS.pop(p, None)
            self.loads.close()

    def _loop(self, p, P, x, arm, bar):
        data = arm.data
        sensed = self.sensing is not None  # the kernel of step k senses step k + 1
        if sensed:
            step_sense(0, p)
        pre, need = self.loads.driver(lambda where: self._check_addresses(data, P, where))
        if COMPILED_DRIVER and pre is None and not self.symplectic and not numba_config.DISABLE_JIT:
            status, k = self._drive(p, need, bar)
            self._check_addresses(data, P, "the loop")
            return (status, k) if status else (STATUS_OK, self.n_steps)
        loads, l = step_loads, self.loads.l  # τ_ext at the true q, before the step
        kernel = self._drift_kernel(arm) if self.symplectic else self._python_step()
        status = 0
        for k in range(self.n_steps + 1):
            if pre is not None:  # before the terms: a Python load may call Pinocchio
                pre(k)
            # M, C q̇, Cᵀq̇, g (and C where needed), at the true and the measured state:
            # the terms kernel (no Pinocchio call per step)
            if need is not None and need[k]:
                loads(k, p, l)
                if loads is step_loads:  # compiled by now
                    loads = _entry_point(step_loads)
            status = kernel(k, p)
            if bar is not None and k % 1000 == 0 and k:
                bar.update(1000)
            if status:
                break
        self._check_addresses(data, P, "the loop")
        return (status, k) if status else (STATUS_OK, self.n_steps)

    def _drive(self, p, need, bar):
        """The steps in the compiled loop :func:`drive_steps` (in blocks of 1,000 for a
        progress bar); (status, k) of the first failing step, or (0, n_steps + 1)."""
        N = self.n_steps + 1
        terms, front, tail = (
            _function_address(kernel, (types.int64, types.int64)) for kernel in self.kernels.all()
        )
        if need is None:
            need, loads = np.zeros(0, dtype=np.bool_), _function_address(no_loads, _LOADS_SIG)
        else:
            need, loads = (
                np.asarray(need, dtype=np.bool_),
                _function_address(step_loads, _LOADS_SIG),
            )
        block = 1000  # between blocks, Python sees Ctrl-C and updates the bar
        k, status = 0, 0
        with _raised_in_kernels() as raised:
            while k < N and not status and not raised:
                end = min(k + block, N)
                status, k_next = drive_steps(
                    terms, front, tail, loads, k, end, p, self.loads.l, need
                )
                if bar is not None and not status:
                    bar.update(k_next - k)
                k = k_next
        return status, k

    def _python_step(self):
        """One step from Python: the three kernels' compiled entry points in turn
        (:class:`StepKernels`); the status of the tail."""
        terms, front, tail = (_entry_point(kernel) for kernel in self.kernels.all())

        def step(k, p):
            terms(k, p)
            front(k, p)
            return tail(k, p)

        return step

    def _drift_kernel(self, arm):
        """integrator="symplectic": the kick (the step's kernels), then the drift's fixed
        point on M(q⁺) driven from Python, then the finish."""
        model, data = arm.model, arm.data
        q_new = self.x_new[0 : self.n]
        step_kernel = self._python_step()
        # only set-valued friction on a rigid arm can hold a joint through the drift
        fkind, ftable = self.plant._compiled_friction()
        may_hold = not self.flexible and friction_is_set_valued(fkind, ftable)

        def kernel(k, p):
            status = step_kernel(k, p)
            if status != STATUS_DRIFT:
                return status
            drift_sequence(
                lambda: pin.crba(model, data, q_new),
                lambda: step_drift(p),
                (lambda: step_hold(k, p)) if may_hold else None,
            )
            return step_finish_sensed(k, p)

        return kernel

    def _check_addresses(self, data, P, where: str) -> None:
        """Refuse to go on if data (or its M, C) is not the one the kernel reads."""
        if data.M.ctypes.data != P[P_M] or data.C.ctypes.data != P[P_C]:
            raise RuntimeError(
                f"compiled loop: the M/C/g buffers of arm.data were reallocated during the "
                f"run (by {where}), so the compiled step would read freed memory. A load "
                "must not assign arm.data.M/C/g; simulate(..., compiled=False) runs such "
                "code."
            )

    def _gravity_vectors(self):
        """The V vectors step_terms writes g into: (true, measured; the same without sensors)."""
        return self.V[V_G], self.V[V_G if self.sensing is None else V_G_MEAS]

    def address_table(self, data, meas_data=None) -> np.ndarray:
        """The int64 address table the step kernel reads its arrays from (see P_*)."""
        dm = data if meas_data is None else meas_data
        n, F, I, R = self.n, self.F, self.I, self.R
        P = np.zeros(P_SIZE, dtype=np.int64)
        P[P_M] = _address(data.M, "data.M", np.float64, (n, n), "F")
        P[P_C] = _address(data.C, "data.C", np.float64, (n, n), "F")
        g, gm = self._gravity_vectors()
        P[P_G] = _address(g, "g (V_G)", np.float64, (n,), "C")
        P[P_F] = _address(F, "F", np.float64, F.shape, "C")
        P[P_I] = _address(I, "I", np.int64, I.shape, "C")
        P[P_R] = _address(R, "R", np.float64, R.shape, "C")
        P[P_N], P[P_NF], P[P_NI] = n, F.size, I.size
        P[P_ROWS], P[P_COLS] = R.shape
        P[P_MM] = _address(dm.M, "M (measured)", np.float64, (n, n), "F")
        P[P_CM] = _address(dm.C, "C (measured)", np.float64, (n, n), "F")
        P[P_GM] = _address(gm, "g (measured, V_G_MEAS)", np.float64, (n,), "C")
        noise = self.noise
        P[P_NOISE] = _address(noise, "noise", np.float64, noise.shape, "C")
        P[P_NOISE_COLS] = noise.shape[1]
        return P

    def signals(self, plant) -> dict[str, np.ndarray]:
        """The recorded signals, keyed and ordered as the Python path records them.

        Views of the one recording array (no copy).
        """
        n, R = self.n, self.R
        rec = self.layout.signals(R)
        for name, o, (c0, _) in zip(self.names, self.obs_specs, self.out_cols, strict=True):
            for key, c, shape in output_layout(o.outputs, n):
                a = c0 + c
                rec[f"{name}.{key}"] = R[:, a] if shape == () else R[:, a : a + shape[0]]
        return rec


def _as_spec(spec, controller: bool) -> CompiledSpec:
    """A :class:`~fjr_pin.loop.protocols.CompiledSpec` from one, or from the former plain
    tuples ``(kernel, par, st, ref)`` (controller) / ``(kernel, par, st, names)``."""
    if isinstance(spec, CompiledSpec):
        return spec
    kernel, par, st, last = spec
    if controller:
        return CompiledSpec(kernel, par, st, ("tau_c",), last)
    return CompiledSpec(kernel, par, st, tuple(last))


def prepare(spec, sensing=None):
    """(:class:`CompiledRun`, None) of the :class:`~fjr_pin.loop.simulation.RunSpec` for
    components already reset at k = 0 (``sensing`` the run's
    :class:`~fjr_pin.loop.sensors.SensorRun`), or (None, why) when a component declines
    (``compiled_spec`` None, or a kernel numba cannot import by name)."""
    controller, observers = spec.controller, spec.observers
    ctl_spec = controller.compiled_spec(spec.plant, spec.dt, spec.n_steps)
    if ctl_spec is None:
        return None, f"controller {type(controller).__name__} declined (compiled_spec None)"
    specs = [(controller, _as_spec(ctl_spec, controller=True))]
    for o, name in zip(observers, spec.names, strict=True):
        obs_spec = o.compiled_spec()
        if obs_spec is None:
            return None, (
                f"observer {name!r} ({type(o).__name__}) declined (compiled_spec None, e.g. "
                "its own nominal model)"
            )
        specs.append((o, _as_spec(obs_spec, controller=False)))
    for comp, s in specs:
        if _importable(s.kernel) is None:
            return None, (
                f"{type(comp).__name__}'s kernel {s.kernel!r} is not a module-level function "
                "importable by name"
            )
    return CompiledRun(spec, specs[0][1], [s for _, s in specs[1:]], sensing), None


def _function_address(dispatcher, args):
    """A compiled kernel as a numba first-class function (numba's
    ``CompileResultWAP``: its C wrapper's address): :func:`drive_steps` calls it
    through that address, so one compiled driver serves every generated step kernel
    (a direct call would compile, and link, the driver once per kernel: seconds of a
    cold start)."""
    import numba.experimental.function_type  # noqa: F401 - registers the typing

    args = tuple(args)
    if args not in dispatcher.overloads:
        dispatcher.compile(args)
    return types.CompileResultWAP(dispatcher.overloads[args])


class _KernelErrors:
    """Where an exception raised inside a kernel called through its C wrapper goes:
    numba reports it as "unraisable" (``sys.unraisablehook``) and the call returns.
    One hook, installed while some thread runs the compiled driver, gives it to that
    thread's open :func:`_raised_in_kernels` block and passes everything else on to
    the hook it replaced."""

    lock = threading.Lock()
    local = threading.local()
    depth = 0
    previous = None


def _kernel_error_hook(info):
    """The ``sys.unraisablehook`` of :class:`_KernelErrors`."""
    box = getattr(_KernelErrors.local, "box", None)
    if box is not None and info.exc_value is not None:
        if not box:
            box.append(info.exc_value)
        return
    (_KernelErrors.previous or sys.__unraisablehook__)(info)


@contextmanager
def _raised_in_kernels():
    """A list that receives the first exception a kernel called through its C wrapper
    raises in this thread; it is raised again when the block ends, as a call from
    Python would have raised it."""
    K = _KernelErrors
    raised: list = []
    with K.lock:
        if K.depth == 0 or sys.unraisablehook is not _kernel_error_hook:
            K.previous, sys.unraisablehook = sys.unraisablehook, _kernel_error_hook
        K.depth += 1
    K.local.box = raised
    try:
        yield raised
    finally:
        K.local.box = None
        with K.lock:
            K.depth -= 1
            if K.depth == 0 and sys.unraisablehook is _kernel_error_hook:
                sys.unraisablehook, K.previous = K.previous, None
    if raised:
        raise raised[0]


_LOADS_SIG = (types.int64, types.int64, types.int64)


@njit(cache=True)
def no_loads(k, p, l):
    """The loads kernel of a run without loads (never called: ``need`` is empty)."""
    return 0


@njit(cache=True)
def drive_steps(terms, front, tail, loads, k0, k1, p, l, need):
    """Steps k0 .. k1 − 1 of a run in compiled code: ``loads(k, p, l)`` where need[k]
    (need empty: none), then ``terms(k, p)``, ``front(k, p)``, ``tail(k, p)`` (a
    :class:`StepKernels`); (status, k) of the first step whose tail's status is not 0,
    else (0, k1). The kernels are first-class functions (:func:`_function_address`): the
    same ones the Python driver calls."""
    for k in range(k0, k1):
        if need.size and need[k]:
            loads(k, p, l)
        terms(k, p)
        front(k, p)
        status = tail(k, p)
        if status:
            return status, k
    return 0, k1


def _entry_point(kernel):
    """A dispatcher's compiled entry point for (int64, ...) arguments once it exists
    (calling it skips the argument typing), else the dispatcher itself."""
    for sig, overload in getattr(kernel, "overloads", {}).items():
        if all(str(t) == "int64" for t in sig):
            return getattr(overload, "entry_point", kernel)
    return kernel


# --------------------------------------------------------------------------- loads
# τ_ext of the built-in loads (fjr_pin.physics.loads) in the compiled loop: on the steps where
# a load is in its window (and the step after), the driver calls step_loads before the
# step kernel; it sums τ_ext = Σ Jᵀ [F; moment] (PointForce) + τ (JointTorque) in the
# loads' order, with the point Jacobian from the kinetics' placements at the true q (no
# Pinocchio call: fjr_pin.model.kinetics.jacobian_sources_into on the run's kinetics
# table), by the kernels the loads' own methods call (PointJacobian.at; load_scale,
# point_jacobian_into, wrench_torque_into), so both loops give the same bits. A load
# with a Python callable (a force of t, a torque of t, a user's own load type or a
# subclass) is evaluated in Python on its steps, before the step as the Python loop
# does, and its value read from the buffer.
#: Load kinds: a constant PointForce; a PointForce whose wrench Python evaluates; a
#: constant JointTorque; any other load, its joint_torque evaluated in Python; a
#: BodyContact (its body state and per-step trace live in LF, taken back at the end).
LOAD_POINT, LOAD_POINT_WRENCH, LOAD_JOINT, LOAD_TORQUE, LOAD_CONTACT = range(5)
#: The loads table L (int64): header (L_KW: the address of the kinetics scratch of the
#: loads' Jacobians), then LOAD_STRIDE entries per load (kind, offset of its parameters
#: in LF, addresses of the R and p buffers of its joint's placement, the joint's row
#: in the kinetics table or −1).
L_COUNT, L_LF, L_NLF, L_J, L_JP, L_W, L_TAU, L_KW, L_NKW, L_HEAD = range(10)
LOAD_STRIDE = 5

#: Loads table address -> (L, LF, J, KW, [(R, p) per load]); read only with NUMBA_DISABLE_JIT=1.
_LOAD_BUFFERS: dict[int, tuple] = {}


@njit(cache=True)
def load_buffers(l, n):
    """(L, LF, J, KW): the loads table, the loads' float buffer, the joint Jacobians
    (6, n) and the kinetics scratch they are computed in."""
    head = carray(i64_pointer(l), (L_HEAD,))
    L = carray(i64_pointer(l), (L_HEAD + LOAD_STRIDE * head[L_COUNT],))
    LF = carray(f64_pointer(L[L_LF]), (L[L_NLF],))
    return L, LF, farray(f64_pointer(L[L_J]), (6, n)), carray(f64_pointer(L[L_KW]), (L[L_NKW],))


@njit(cache=True)
def load_placement(L, j):
    """(R, p) of the placement of the joint that moves load j's link."""
    b = L_HEAD + LOAD_STRIDE * j
    return farray(f64_pointer(L[b + 2]), (3, 3)), carray(f64_pointer(L[b + 3]), (3,))


if numba_config.DISABLE_JIT:

    def load_buffers(l, n):  # noqa: F811 - the interpreted stand-in of the kernel above
        """(L, LF, J, KW) of the loads table l (interpreted kernels)."""
        return _LOAD_BUFFERS[l][:4]

    def load_placement(L, j):  # noqa: F811
        """(R, p) of load j (interpreted kernels)."""
        return _LOAD_BUFFERS[int(L.ctypes.data)][4][j]


@njit(cache=True)
def step_loads(k, p, l):
    """τ_ext at step k into V_TAU_EXT: Σ over the loads of L, in their order (zeros out
    of their windows), as :func:`fjr_pin.loop.step.external_torque` sums them."""
    M, C, g, F, I, R = step_buffers(p)
    n = I[I_N]
    L, LF, J, KW = load_buffers(l, n)
    T = F[I[I_KIN] : I[I_KIN] + KIN_STRIDE * n].reshape((n, KIN_STRIDE))
    q = F[I[I_X] : I[I_X] + n]  # q leads both plants' states
    t = k * F[0]
    tau_ext = vec(F, I, V_TAU_EXT)
    Jp = LF[L[L_JP] : L[L_JP] + 6 * n].reshape((6, n))
    w, tau = LF[L[L_W] : L[L_W] + 6], LF[L[L_TAU] : L[L_TAU] + n]
    for i in range(n):
        tau_ext[i] = 0.0
    for j in range(L[L_COUNT]):
        kind, a = L[L_HEAD + LOAD_STRIDE * j], L[L_HEAD + LOAD_STRIDE * j + 1]
        if kind == LOAD_POINT or kind == LOAD_POINT_WRENCH:
            if kind == LOAD_POINT:  # [t0, t1, ramp, rise, F (3), moment (3), point, support]
                s = load_scale(t, LF[a], LF[a + 1], LF[a + 2], LF[a + 3])
                scaled_wrench_into(s, LF[a + 4 : a + 7], LF[a + 7 : a + 10], w)
                if s == 0.0:
                    for i in range(6):
                        w[i] = 0.0
                a += 10
            else:  # [wrench (6, written by the driver), point, support]
                for i in range(6):
                    w[i] = LF[a + i]
                a += 6
            for i in range(6):
                if w[i] != 0.0:
                    Rj, pj = load_placement(L, j)
                    jacobian_sources_into(T, q, KW, L[L_HEAD + LOAD_STRIDE * j + 4], J, Rj, pj)
                    point_jacobian_into(J, Rj, pj, LF[a : a + 3], LF[a + 3 : a + 3 + n], Jp)
                    break
            wrench_torque_into(Jp, w, tau)
            add_into(tau_ext, tau)
        elif kind == LOAD_JOINT:  # [t_start, t_end, torque (n)]
            if not (t < LF[a] or t >= LF[a + 1]):
                add_into(tau_ext, LF[a + 2 : a + 2 + n])
            else:
                for i in range(n):
                    tau[i] = 0.0
                add_into(tau_ext, tau)
        elif kind == LOAD_CONTACT:  # [par, point, support, state (2), trace (steps, out)]
            b = a + CONTACT_PAR
            par, point, support = LF[a:b], LF[b : b + 3], LF[b + 3 : b + 3 + n]
            st = LF[b + 3 + n : b + 5 + n]
            row = LF[b + 5 + n + k * CONTACT_OUT : b + 5 + n + (k + 1) * CONTACT_OUT]
            x = F[I[I_X] : I[I_X] + n * 2]  # q, q̇ lead both plants' states
            a_v = rigid_state_layout(n)[1]
            Rj, pj = load_placement(L, j)
            jacobian_sources_into(T, q, KW, L[L_HEAD + LOAD_STRIDE * j + 4], J, Rj, pj)
            body_contact_into(J, Rj, pj, point, support, x[a_v : a_v + n], par, st, F[0],
                              Jp, w, tau, row)  # fmt: skip
            add_into(tau_ext, tau)
        else:  # [torque (n), written by the driver]
            add_into(tau_ext, LF[a : a + n])
    return 0


class CompiledLoads:
    """The loads of one compiled run: their buffers, and the per-step driver.

    The point loads compute their joint Jacobians and placements inside the loads
    kernel on the steps they act (:func:`fjr_pin.model.kinetics.jacobian_sources_into`
    at the true q, into buffers of this object), as their own
    :meth:`~fjr_pin.physics.loads.PointJacobian.at` does: no Pinocchio call, nothing
    read from ``arm.data``.

    Parameters
    ----------
    loads : sequence
        The run's loads (:class:`~fjr_pin.physics.loads.PointForce`,
        :class:`~fjr_pin.physics.loads.JointTorque`, or any object with ``joint_torque``).
    arm : RobotArm
    dt : float
        Control period [s].
    n_steps : int
    tau_ext : ndarray (n,)
        The kernel's τ_ext vector (zeroed here when there are no loads).
    x : ndarray
        The run's true state (q, q̇ lead it) [rad, rad/s].
    """

    def __init__(self, loads, arm, dt, n_steps, tau_ext, x):
        self.loads, self.arm, self.dt, self.n_steps = tuple(loads), arm, dt, n_steps
        n = arm.nv
        a_q, _, _ = rigid_state_layout(n)  # q, q̇ lead both plants' states
        self.q = x[a_q : a_q + n]
        tau_ext[:] = 0.0
        parts, self.python = [], []
        size = 0
        for load in self.loads:
            kind, par, joint = _load_parameters(load, arm, n_steps)
            if kind in (LOAD_POINT_WRENCH, LOAD_TORQUE):
                slot = (size, size + (6 if kind == LOAD_POINT_WRENCH else n))
                self.python.append((load, kind, slot, *_window(load)))
            parts.append((kind, size, par, joint))
            size += par.size
        self.LF = LF = np.zeros(size + 6 * n + 6 + n)
        self.L = L = np.zeros(L_HEAD + LOAD_STRIDE * len(self.loads), dtype=np.int64)
        L[L_COUNT], L[L_NLF] = len(self.loads), LF.size
        L[L_JP], L[L_W], L[L_TAU] = size, size + 6 * n, size + 6 * n + 6
        L[L_LF] = _address(LF, "loads buffer", np.float64, LF.shape, "C")
        # the joint Jacobians (Pinocchio's column-major order, as PointJacobian's) and
        # their kinetics scratch
        self.J, self.KW = np.zeros((6, n), order="F"), np.zeros(kinetics_work_size(n))
        L[L_J] = _address(self.J, "J (loads)", np.float64, (6, n), "F")
        L[L_KW], L[L_NKW] = (
            _address(self.KW, "loads scratch", np.float64, self.KW.shape, "C"),
            self.KW.size,
        )
        sources = [self._fill(j, part) for j, part in enumerate(parts)]
        self.l = int(L.ctypes.data)
        _LOAD_BUFFERS[self.l] = (L, LF, self.J, self.KW, sources)
        self.need = self._schedule(n_steps)

    def _fill(self, j, part):
        """Load j's entries of L and LF; its (R, p) buffers (None without a link)."""
        kind, a, par, joint = part
        b = L_HEAD + LOAD_STRIDE * j
        self.L[b], self.L[b + 1] = kind, a
        self.LF[a : a + par.size] = par
        self.L[b + 4] = -1 if joint is None else joint - 1  # the kinetics' row of the joint
        if joint is None:
            return None
        R, p = np.zeros((3, 3), order="F"), np.zeros(3)
        self.L[b + 2] = _address(R, "R (loads)", np.float64, (3, 3), "F")
        self.L[b + 3] = _address(p, "p (loads)", np.float64, (3,), "C")
        return R, p

    def _schedule(self, n_steps):
        """Per step: call step_loads? (in a load's window, or the step after one)."""
        t = np.arange(n_steps + 1) * self.dt  # the same doubles as k * dt
        active = np.zeros(t.size, dtype=bool)
        for load in self.loads:
            t0, t1 = _window(load)
            active |= (t >= t0) & (t < t1)
        need = active.copy()
        need[1:] |= active[:-1]  # the step after a window: τ_ext back to zero
        return need.tolist()

    def driver(self, check):
        """(pre, need): ``pre(k)`` (None if nothing to do) runs the Python loads, which
        may call Pinocchio themselves, before step k, and ``need[k]`` says whether
        :func:`step_loads` runs after them (None without loads). ``check(where)`` is
        called after a Python load ran."""
        if not self.loads:
            return None, None
        arm, q, dt, need, python, LF = self.arm, self.q, self.dt, self.need, self.python, self.LF

        def pre(k):
            if not need[k]:
                return
            t = k * dt
            ran = False  # a load's joint_torque(arm, q, t): user code with the arm
            for load, kind, (a, b), t0, t1 in python:
                if not (t0 <= t < t1):
                    LF[a:b] = 0.0
                elif kind == LOAD_POINT_WRENCH:  # a force(t) callable: t alone
                    LF[a:b] = load.wrench(t)
                else:
                    LF[a:b] = load.joint_torque(arm, q, t)
                    ran = True
            if ran:  # the kernel must not read a buffer it replaced
                check(f"a load's joint_torque (t = {t:.4f} s)")

        return (pre if python else None), need

    def close(self) -> None:
        """Hand the body contacts their state and trace; forget the buffers' addresses
        (the run is over)."""
        n = self.arm.nv
        for j, load in enumerate(self.loads):
            if type(load) is BodyContact:
                b = int(self.L[L_HEAD + LOAD_STRIDE * j + 1]) + CONTACT_PAR + 3 + n
                rows = self.LF[b + 2 : b + 2 + (self.n_steps + 1) * CONTACT_OUT]
                load.compiled_sync(self.LF[b : b + 2], rows.reshape(-1, CONTACT_OUT))
        _LOAD_BUFFERS.pop(self.l, None)


def _window(load) -> tuple[float, float]:
    """[t_start, t_end) of a load [s] (the whole run for a load without them)."""
    t0, t1 = getattr(load, "t_start", None), getattr(load, "t_end", None)
    return (-math.inf if t0 is None else float(t0)), (math.inf if t1 is None else float(t1))


def _load_parameters(load, arm, n_steps=0):
    """(kind, parameters in LF, the joint whose placement it reads or None)."""
    n = arm.nv
    if type(load) is BodyContact:  # its state (at rest) and trace follow its parameters
        jac = point_jacobian(arm, load.link, load.point)
        trace = np.zeros(2 + (n_steps + 1) * CONTACT_OUT)
        par = np.concatenate([load.parameters(), jac.point, jac.support, trace])
        return LOAD_CONTACT, par, jac.joint
    # the exact types: a subclass may override joint_torque (then Python evaluates it)
    if type(load) is PointForce:
        jac = point_jacobian(arm, load.link, load.point)
        tail = np.concatenate([jac.point, jac.support])
        if load.constant:
            moment = np.zeros(3) if load.moment is None else load.moment
            head = [load.t_start, load.t_end, load.ramp, load.rise]
            par = np.concatenate([head, np.asarray(load.force, float).ravel(), np.ravel(moment)])
            return LOAD_POINT, np.concatenate([par, tail]).astype(float), jac.joint
        return LOAD_POINT_WRENCH, np.concatenate([np.zeros(6), tail]), jac.joint
    if type(load) is JointTorque and not callable(load.torque):
        tq = np.broadcast_to(np.asarray(load.torque, dtype=float), (n,))
        return LOAD_JOINT, np.concatenate([[load.t_start, load.t_end], tq]), None
    return LOAD_TORQUE, np.zeros(n), None
