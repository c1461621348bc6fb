"""Controllers: joint PD + gravity compensation, and motor PD for elastic joints (eq. 22).

Both follow :class:`fjr_pin.loop.protocols.Controller`. They read the gravity torque from
the step's shared model terms (no Pinocchio call of their own), except g(q_d) for a
moving reference, which is a different configuration.

Each law is written once, as a compiled kernel on float arrays (:func:`pd_law_into`,
:func:`motor_targets_into`); ``command`` calls it, and so does the compiled loop of
:mod:`fjr_pin.loop.fast` (through :meth:`JointPDGravity.compiled_spec` /
:meth:`MotorPD.compiled_spec`).
"""

from __future__ import annotations

import dataclasses
import threading
import weakref
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from fjr_pin.control.trajectories import reference
from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import CompiledSpec, StepData
from fjr_pin.validation import compact_repr, joint_vector

#: ``MotorPD.feedforward`` codes of the compiled kernels.
FEEDFORWARD = {"tomei": 0, "gravity": 1, "none": 2}


@njit(cache=True)
def pd_law_into(kp, kd, x_d, dx_d, x, dx, ff, tau):
    """τ = K_p(x_d − x) + K_d(ẋ_d − ẋ) + ff per joint [N·m] (ff a feedforward torque)."""
    for i in range(tau.shape[0]):
        tau[i] = kp[i] * (x_d[i] - x[i]) + kd[i] * (dx_d[i] - dx[i]) + ff[i]


@njit(cache=True)
def motor_targets_into(mode, q_d, g_d, K, theta_d):
    """θ_d of eq. (22): q_d + K⁻¹ g(q_d) for ``"tomei"`` (mode 0), else q_d [rad]."""
    for i in range(theta_d.shape[0]):
        theta_d[i] = q_d[i] + g_d[i] / K[i] if mode == 0 else q_d[i]


# One kernel per law: a run compiles only the law it uses (fjr_pin.loop.fast's cold start).
@njit(cache=True)
def joint_pd_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, ref, par, st, tau_c):
    """The compiled-component kernel of JointPDGravity (fjr_pin.loop.protocols).

    ref = [q_d, q̇_d, g(q_d)] at this step; par = [kp, kd, K, flags]: + g(q) if
    flags[1]. st = zeros (n,), the feedforward without gravity compensation.
    """
    n = tau_c.shape[0]
    kp, kd, gravity = par[0:n], par[n : 2 * n], par[3 * n + 1]
    pd_law_into(kp, kd, ref[0:n], ref[n : 2 * n], q, dq, g if gravity != 0.0 else st, tau_c)


@njit(cache=True)
def motor_pd_kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, ref, par, st, tau_c):
    """The compiled-component kernel of MotorPD (fjr_pin.loop.protocols).

    ref = [q_d, q̇_d, g(q_d)] at this step; par = [kp, kd, K, flags] with the
    feedforward code flags[2] (:data:`FEEDFORWARD`). st = scratch (n,), θ_d.
    """
    n = tau_c.shape[0]
    kp, kd, K, mode = par[0:n], par[n : 2 * n], par[2 * n : 3 * n], par[3 * n + 2]
    q_d, dq_d, g_d = ref[0:n], ref[n : 2 * n], ref[2 * n : 3 * n]
    motor_targets_into(int(mode), q_d, g_d, K, st)
    pd_law_into(kp, kd, st, dq_d, theta, dtheta, g_d, tau_c)


class _PD:
    __repr__ = compact_repr

    def _check_at_construction(self):
        """Validate what can be checked before the arm is known (values, not lengths)."""
        for name, unit in (("kp", "N*m/rad"), ("kd", "N*m*s/rad")):
            value = getattr(self, name)
            joint_vector(value, max(np.size(value), 1), name, unit, nonnegative=True)
        if not callable(self.q_des):
            qd = self.q_des
            joint_vector(qd, max(np.size(qd), 1), "q_des", "rad")

    def _setup_gains(self, n: int):
        self._kp = joint_vector(self.kp, n, "kp", "N*m/rad", nonnegative=True)
        self._kd = joint_vector(self.kd, n, "kd", "N*m*s/rad", nonnegative=True)
        if not callable(self.q_des):
            self._qd_const = joint_vector(self.q_des, n, "q_des", "rad", broadcast=False)

    def _ref(self, t, n):
        if callable(self.q_des):
            qd, dqd = reference(self.q_des, t, n)
            if qd.shape != (n,):
                raise ParameterError(f"q_des(t) returned shape {qd.shape}; expected ({n},).")
            return qd, dqd
        return self._qd_const, np.zeros(n)


@dataclass(repr=False)
class JointPDGravity(_PD):
    """τ = K_p(q_d − q) + K_d(q̇_d − q̇) + g(q): joint PD with gravity compensation.

    The report's experiment (its sec. VI). For a flexible-joint plant this commands
    the motor torque from link measurements.

    Parameters
    ----------
    kp : float or array_like (nv,)
        Proportional gain [N·m/rad].
    kd : float or array_like (nv,)
        Derivative gain [N·m·s/rad].
    q_des : array_like (nv,) or callable t -> q_d or (q_d, q̇_d)
        Reference [rad].
    gravity_compensation : bool
        Add g(q) at the measured q (from the shared model terms).
    """

    kp: Any
    kd: Any
    q_des: Any
    gravity_compensation: bool = True

    def __post_init__(self):
        self._check_at_construction()

    def reset(self, step: StepData) -> None:
        """Broadcast and check the gains for this arm."""
        self._setup_gains(step.meas.q.shape[0])

    def command(self, step: StepData) -> np.ndarray:
        """τ_c [N·m]."""
        m = step.meas
        n = m.q.shape[0]
        qd, dqd = self._ref(step.t, n)
        ff = step.terms.g if self.gravity_compensation else np.zeros(n)
        tau = np.empty(n)
        pd_law_into(
            self._kp, self._kd, _f(qd, n), _f(dqd, n), _f(m.q, n), _f(m.dq, n), _f(ff, n), tau
        )
        return tau

    def compiled_spec(self, plant, dt, n_steps):
        """The :class:`~fjr_pin.loop.protocols.CompiledSpec` of this law; after reset()."""
        n = self._kp.shape[0]
        ref = _reference_table(self, plant, dt, n_steps, gravity=False)
        par = np.concatenate(
            [self._kp, self._kd, np.ones(n), [0.0, float(self.gravity_compensation), 0.0]]
        )
        return CompiledSpec(
            joint_pd_kernel, par, np.zeros(n), ("tau_c",), ref, coriolis="transpose"
        )


@dataclass(repr=False)
class MotorPD(_PD):
    """Motor-position PD with gravity compensation for elastic joints, eq. (22) (Tomei 1991).

        τ_m = K_p(θ_d − θ) + K_d(θ̇_d − θ̇) + g(q_d),   θ_d = q_d + K⁻¹ g(q_d)

    With a constant q_d this regulates the links to q_d exactly (Tomei 1991, for
    K_p large enough that K_p + K dominates ∂g/∂q). ``feedforward`` selects
    the variant:

    * ``"tomei"`` (default): θ_d = q_d + K⁻¹g(q_d) and + g(q_d) — eq. (22);
    * ``"gravity"``: θ_d = q_d with + g(q_d): the plain motor PD, which leaves the
      static offset q − q_d ≈ −K⁻¹ g(q_d) (the spring deflection it ignores);
    * ``"none"``: θ_d = q_d and no gravity term.

    Parameters
    ----------
    kp, kd : float or array_like (nv,)
        Motor PD gains [N·m/rad], [N·m·s/rad].
    q_des : array_like (nv,) or callable t -> q_d or (q_d, q̇_d)
        Link reference [rad]. For a moving reference, θ̇_d = q̇_d (the derivative of
        K⁻¹g(q_d) is neglected) and g(q_d) costs one Pinocchio call per step.
    stiffness : float or array_like, optional
        K used for θ_d [N·m/rad]; by default taken from the plant when the run starts.
    """

    kp: Any
    kd: Any
    q_des: Any
    stiffness: Any = None
    feedforward: str = "tomei"

    def __post_init__(self):
        self._check_at_construction()
        if self.feedforward not in ("tomei", "gravity", "none"):
            raise ParameterError(
                f"MotorPD.feedforward: expected 'tomei', 'gravity' or 'none', got {self.feedforward!r}."
            )
        self._plant = None

    def bind(self, plant) -> None:
        """Take the arm (for g(q_d)) and, if not given, K from the plant."""
        if not getattr(plant, "flexible", False):
            raise ParameterError(
                "MotorPD needs a FlexibleJointPlant (it feeds back the motor position θ); "
                "for a rigid plant use JointPDGravity."
            )
        self._plant = plant

    def reset(self, step: StepData) -> None:
        """Broadcast gains; precompute θ_d and g(q_d) for a constant reference."""
        n = step.meas.q.shape[0]
        self._setup_gains(n)
        if self.stiffness is not None:
            self._K = joint_vector(self.stiffness, n, "stiffness", "N*m/rad", positive=True)
        elif self._plant is not None:
            self._K = self._plant.K
        else:
            raise ParameterError(
                "MotorPD: no stiffness given and no plant bound. Fix: pass stiffness=K or run "
                "it through fjr_pin.simulate, which binds the plant."
            )
        self._cache = None
        if not callable(self.q_des):
            self._cache = self._targets(self._qd_const, np.zeros(n))

    def _gravity_ref(self, qd):
        if self.feedforward == "none":
            return np.zeros_like(qd)
        if self._plant is None:
            raise ParameterError("MotorPD: bind(plant) before use (simulate does it).")
        return gravity_table(self._plant.arm, np.asarray(qd, dtype=float)[None, :])[0]

    def _targets(self, qd, dqd):
        """(θ_d, θ̇_d, g(q_d)) for the link reference (q_d, q̇_d)."""
        n = self._kp.shape[0]
        qd = _f(qd, n)
        gd = self._gravity_ref(qd)
        theta_d = np.empty(n)
        motor_targets_into(FEEDFORWARD[self.feedforward], qd, _f(gd, n), _f(self._K, n), theta_d)
        return theta_d, _f(dqd, n), gd

    def command(self, step: StepData) -> np.ndarray:
        """τ_m [N·m] (before any friction compensation)."""
        m = step.meas
        if self._cache is not None:
            theta_d, dtheta_d, gd = self._cache
        else:
            theta_d, dtheta_d, gd = self._targets(*self._ref(step.t, m.q.shape[0]))
        n = m.q.shape[0]
        tau = np.empty(n)
        pd_law_into(
            self._kp,
            self._kd,
            _f(theta_d, n),
            _f(dtheta_d, n),
            _f(m.theta, n),
            _f(m.dtheta, n),
            _f(gd, n),
            tau,
        )
        return tau

    def compiled_spec(self, plant, dt, n_steps):
        """The :class:`~fjr_pin.loop.protocols.CompiledSpec` of this law; after reset()."""
        n = self._kp.shape[0]
        ref = _reference_table(self, plant, dt, n_steps, gravity=self.feedforward != "none")
        par = np.concatenate(
            [self._kp, self._kd, _f(self._K, n), [1.0, 0.0, float(FEEDFORWARD[self.feedforward])]]
        )
        return CompiledSpec(
            motor_pd_kernel, par, np.zeros(n), ("tau_c",), ref, coriolis="transpose"
        )


def _f(a, n: int) -> np.ndarray:
    """``a`` as a float64 C-contiguous array of n (scalars broadcast) for the kernels."""
    a = np.asarray(a, dtype=float)
    if a.shape != (n,):
        a = np.broadcast_to(a, (n,))
    return np.ascontiguousarray(a)


#: The last reference tables of Sine / SmoothStep references, per arm (kinetics) and
#: value key: a campaign's runs, and a scenario's calibration and contact runs, share
#: their task (1.5 ms of a 2 s panda run's 20 ms: g(q_d) on 2,001 rows and the sines).
#: The tables are read-only; the loop copies them into its buffer.
_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_TABLES_PER_ARM = 4
#: Larger tables are not kept (a 20 s panda run's is 3.4 MB; a long run divides the
#: table's cost by its many steps anyway).
_TABLE_MAX_BYTES = 4 * 2**20
_TABLES_LOCK = threading.Lock()


def _table_key(q_des, dt, n_steps, gravity, n):
    """The value key of a reference table, or None when the reference is not a frozen
    trajectory of :mod:`fjr_pin.control.trajectories` (an arbitrary callable may change)."""
    from fjr_pin.control.trajectories import Sine, SmoothStep

    if type(q_des) not in (Sine, SmoothStep):
        return None
    parts = []
    for f in dataclasses.fields(q_des):
        a = np.asarray(getattr(q_des, f.name), dtype=float)
        parts += [f.name, a.shape, a.tobytes()]
    return (type(q_des).__name__, float(dt), int(n_steps), bool(gravity), int(n), *parts)


def _reference_table(ctl, plant, dt, n_steps, gravity):
    """[q_d, q̇_d, g(q_d)] per step, shape (n_steps + 1, 3n), or (1, 3n) if constant.

    A :class:`~fjr_pin.control.trajectories.Sine` is evaluated on the whole time axis at once
    (the same expression as per step); other callables once per step; g(q_d) by
    :func:`gravity_table` (only when ``gravity``), as the per-step path computes it.
    The table of a Sine or SmoothStep is kept (read-only, the last few per arm) for the
    next run with the same reference, dt, length and arm: the same numbers.
    """
    n = ctl._kp.shape[0]
    if callable(ctl.q_des):
        ctl._ref(0.0, n)  # the shape check of the per-step path
    key = _table_key(ctl.q_des, dt, n_steps, gravity, n)
    kin = plant.arm.kinetics
    if key is not None:
        with _TABLES_LOCK:
            kept = _TABLES.get(kin)
            if kept is not None and key in kept:
                kept.move_to_end(key)
                return kept[key]
    table = _new_reference_table(ctl, plant, dt, n_steps, gravity, n)
    if key is not None and table.nbytes <= _TABLE_MAX_BYTES:
        table.flags.writeable = False
        with _TABLES_LOCK:
            kept = _TABLES.setdefault(kin, OrderedDict())
            kept[key] = table
            while len(kept) > _TABLES_PER_ARM:
                kept.popitem(last=False)
    return table


def _new_reference_table(ctl, plant, dt, n_steps, gravity, n):
    """The table of :func:`_reference_table`, computed."""
    from fjr_pin.control.trajectories import Sine

    if not callable(ctl.q_des):
        qd = ctl._qd_const[None, :]
        dqd = np.zeros((1, n))
    elif type(ctl.q_des) is Sine:
        t = (np.arange(n_steps + 1) * dt)[:, None]
        qd, dqd = ctl.q_des(t)
        qd = np.broadcast_to(qd, (n_steps + 1, n))
        dqd = np.broadcast_to(dqd, (n_steps + 1, n))
    else:
        rows = [ctl._ref(k * dt, n) for k in range(n_steps + 1)]
        qd = np.array([r[0] for r in rows], dtype=float)
        dqd = np.array([np.broadcast_to(r[1], (n,)) for r in rows], dtype=float)
    table = np.zeros((qd.shape[0], 3 * n))
    table[:, :n], table[:, n : 2 * n] = qd, dqd
    if gravity:
        arm = plant.arm
        arm._q(table[0, :n])  # the per-step path's input check, once
        table[:, 2 * n :] = gravity_table(arm, table[:, :n])
    return table


def gravity_table(arm, q_rows: np.ndarray) -> np.ndarray:
    """g(q) for every row of q_rows (N, nq) -> (N, nv) [N·m] (``arm`` a RobotArm).

    By the gravity pass of the O(n) kinetics recursion
    (:meth:`fjr_pin.model.kinetics.ArmKinetics.gravity_rows`, one compiled loop over the
    rows on the kinetics' scratch: the arm's Pinocchio data stays intact): Pinocchio's
    ``computeGeneralizedGravity`` to round-off at a fraction of its cost per row from
    Python (benchmarks/step_cost.py), and the same kernel for a whole reference table
    and for one row of the per-step path, so both loops see the same bits. Not
    ``rneaInParallel``: it sets the process-wide OpenMP thread count and, with two
    threads, its worker pool makes a later ``fork`` hang.
    """
    return arm.kinetics.gravity_rows(q_rows)


# --------------------------------------------------------------------------- eq. (22) theory
# When motor PD + gravity compensation (MotorPD, "tomei") can hold an elastic arm at q_d.


def gravity_stiffness(arm, q, h: float = 1e-6) -> np.ndarray:
    """∂g/∂q at ``q`` (symmetric part, central differences) [N·m/rad]."""
    q = np.asarray(q, dtype=float)
    cols = [
        (arm.gravity_torque(q + h * e) - arm.gravity_torque(q - h * e)) / (2 * h)
        for e in np.eye(arm.nv)
    ]
    G = np.array(cols).T
    return 0.5 * (G + G.T)


def motor_pd_stability_margin(arm, q_des, stiffness, kp) -> float:
    """Smallest eigenvalue of ∂g/∂q(q_d) + (K⁻¹ + K_p⁻¹)⁻¹ [N·m/rad] (eq. 22 at rest).

    The potential of motor PD + g(q_d) on an elastic arm, U_g(q) + ½(θ − q)ᵀK(θ − q) +
    ½(θ − θ_d)ᵀK_p(θ − θ_d) − g(q_d)ᵀθ, has its Hessian in θ eliminated to ∂g/∂q +
    the spring and the PD in series; the target is a (local) minimum, i.e. the arm can
    settle there, only if this is > 0. Negative: the gravity stiffness beats the PD
    (raise kp).
    """
    K = np.broadcast_to(np.asarray(stiffness, dtype=float), (arm.nv,))
    P = np.broadcast_to(np.asarray(kp, dtype=float), (arm.nv,))
    series = np.diag(1.0 / (1.0 / K + 1.0 / P))
    return float(np.linalg.eigvalsh(gravity_stiffness(arm, q_des) + series).min())


def kp_for_stability(arm, q_des, stiffness, kp) -> float:
    """The smallest uniform kp [N·m/rad] with a positive :func:`motor_pd_stability_margin`
    (x 1.5 for margin), or ``kp`` if it already has one; inf if the springs are too soft."""
    if motor_pd_stability_margin(arm, q_des, stiffness, kp) > 0:
        return float(kp)
    K = float(np.min(stiffness))
    need = -float(np.linalg.eigvalsh(gravity_stiffness(arm, q_des)).min())
    if need >= K:
        return float("inf")
    return float(1.5 / (1.0 / need - 1.0 / K))
