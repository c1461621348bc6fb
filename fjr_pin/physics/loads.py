"""External loads on the links: τ_ext = Jᵀ F for a force at a point, or a joint torque.

Loads are sampled at the control rate and held over the interval (zero-order hold),
in every integrator alike, so the fast scheme and the reference solve the same
sampled-data problem.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin
from numba import njit

from fjr_pin.errors import DivergenceError, ParameterError
from fjr_pin.model.arm import RobotArm
from fjr_pin.model.kinetics import (  # noqa: F401 - point_jacobian_into: the loads' API too
    jacobian_sources_into,
    kinetics_work_size,
    point_jacobian_into,
    point_jacobian_rows_into,
)

# --------------------------------------------------------------------------- loads (5.)
# The compiled loop's loads kernel (fjr_pin.loop.fast) and the loads' own Python methods
# below call these, so that τ_ext has one definition in both loops.


@njit(cache=True)
def window_scale(t, t_start, t_end, ramp):
    """A load's window factor in [0, 1] at time t [s]: 0 outside [t_start, t_end), 1
    inside, with cosine ramps of ``ramp`` [s] at both ends (0: a step)."""
    if t < t_start or t >= t_end:
        return 0.0
    if ramp <= 0.0:
        return 1.0
    up = (t - t_start) / ramp
    down = (t_end - t) / ramp
    s = min(1.0, up, down)
    return 0.5 - 0.5 * math.cos(math.pi * s)


@njit(cache=True)
def rise_scale(t, t_start, rise):
    """A linear rise's factor at time t [s]: min(1, (t − t_start)/rise), 1 for rise <= 0
    (a PointForce's ``rise``, on top of its window factor :func:`window_scale`)."""
    if rise <= 0.0:
        return 1.0
    return min(1.0, (t - t_start) / rise)


@njit(cache=True)
def load_scale(t, t_start, t_end, ramp, rise):
    """A PointForce's factor at t: :func:`window_scale` × :func:`rise_scale`."""
    return window_scale(t, t_start, t_end, ramp) * rise_scale(t, t_start, rise)


@njit(cache=True)
def wrench_torque_into(Jp, wrench, out):
    """τ = Jpᵀ [F; moment] [N·m] for the 6×nv point Jacobian Jp, in place (zero for a
    zero wrench)."""
    n = Jp.shape[1]
    nonzero = False
    for i in range(6):
        if wrench[i] != 0.0:
            nonzero = True
    for c in range(n):
        acc = 0.0
        if nonzero:
            for i in range(6):
                acc += Jp[i, c] * wrench[i]
        out[c] = acc


@njit(cache=True)
def scaled_wrench_into(s, force, moment, out):
    """[s·F; s·moment] (a PointForce's constant wrench in its window, scale s)."""
    for i in range(3):
        out[i] = s * force[i]
        out[3 + i] = s * moment[i]


def _window_check(t_start, t_end, who):
    try:
        ok = bool(np.isfinite(float(t_start)) and float(t_end) > float(t_start))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ParameterError(
            f"{who}: expected a finite t_start < t_end [s] (t_end may be inf), got "
            f"t_start={t_start!r}, t_end={t_end!r}."
        )


def _fixed_vector(value, shape, who: str, unit: str, example: str) -> None:
    """A constant vector of a load: numbers, the right shape, every entry finite."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or np.asarray(value).dtype.kind in "USO" or (shape and arr.shape not in shape):
        raise ParameterError(
            f"{who} [{unit}]: expected {example} or a function of t, got {value!r}."
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(
            f"{who} [{unit}]: expected finite numbers, got {value!r}. Fix: replace the nan/inf "
            "entries (a load that switches off is written with t_end, not inf values)."
        )


def _name_of(fn) -> str:
    return getattr(fn, "__qualname__", None) or type(fn).__name__


def call_signal(
    fn, t: float, who: str, unit: str, shapes: tuple[tuple[int, ...], ...], fix: str = ""
):
    """``fn(t)`` as a float array, checked: its shape one of ``shapes``, every entry finite.

    A user's callable that returns NaN/inf (or text, or the wrong shape) stops the run
    with a :class:`~fjr_pin.errors.DivergenceError` that names the callable and the
    time, not a downstream signal of the plant.
    """
    out = fn(t)
    try:
        arr = np.asarray(out, dtype=float)
    except (TypeError, ValueError):
        arr = None
    label = f"{who} = {_name_of(fn)}(t)"
    if arr is None or arr.shape not in shapes:
        want = " or ".join(str(s) if s else "a scalar" for s in shapes)
        raise ParameterError(
            f"{label} returned {out!r} at t = {t:.6g} s; expected numbers of shape {want} "
            f"[{unit}]. Fix: {fix or 'return a numpy array of that shape.'}"
        )
    if not np.all(np.isfinite(arr)):
        raise DivergenceError(
            f"{label} returned {arr!r} at t = {t:.6g} s; expected finite values [{unit}]. "
            "Fix: make the function finite for every t of the run.",
            time=float(t),
            signal=f"{who}",
        )
    return arr


@dataclass(frozen=True)
class PointForce:
    """A force (and optional moment) at a point of a link, active in [t_start, t_end).

    Parameters
    ----------
    link : str
        Link (body frame) name, see :attr:`RobotArm.link_names`.
    force : array_like (3,) or callable t -> (3,)
        Force in world axes [N].
    point : array_like (3,)
        Application point in the link frame [m].
    t_start, t_end : float
        Activity window [s].
    moment : array_like (3,) or callable, optional
        Moment in world axes [N·m].
    ramp : float
        Rise/fall time of a smooth (cosine) ramp at both ends of the window [s];
        0 is a step.
    name : str
        Label in results and playback.
    rise : float
        A linear rise from zero to the full force over the first ``rise`` seconds of the
        window, then held (a push that builds up) [s]; 0: none. It multiplies the
        window's factor. Compiled like a constant force, where a ``force(t)`` callable
        for the same shape runs its window in Python.
    """

    link: str
    force: Any
    point: Any = (0.0, 0.0, 0.0)
    t_start: float = 0.0
    t_end: float = np.inf
    moment: Any = None
    ramp: float = 0.0
    name: str = "contact"
    rise: float = 0.0

    def __post_init__(self):
        _window_check(self.t_start, self.t_end, f"PointForce on {self.link!r}")
        if not callable(self.force):
            _fixed_vector(self.force, ((3,),), "PointForce.force", "N", "3 numbers (world axes)")
        _fixed_vector(self.point, ((3,),), "PointForce.point", "m", "3 numbers (link frame)")
        if np.any(np.abs(np.asarray(self.point, dtype=float)) > 1e6):
            raise ParameterError(
                f"PointForce.point [m]: {self.point!r} is absurdly far from the link (> 1e6 m). "
                "Fix: give the point in the link frame, in metres."
            )
        if self.moment is not None and not callable(self.moment):
            _fixed_vector(self.moment, ((3,),), "PointForce.moment", "N*m", "3 numbers")
        for key in ("ramp", "rise"):
            value = getattr(self, key)
            try:
                number = float(value)
            except (TypeError, ValueError):
                number = float("nan")
            if not np.isfinite(number) or number < 0:
                raise ParameterError(
                    f"PointForce.{key} [s]: expected a finite number >= 0, got {value!r}. "
                    f"Fix: e.g. {key}=0.05 (0 for none)."
                )

    def check(self, arm: RobotArm) -> None:
        """Raise if the link does not exist on ``arm``."""
        if self.link not in arm.link_names:
            raise ParameterError(
                f"PointForce: unknown link {self.link!r}; expected one of {arm.link_names}."
            )

    def scale(self, t: float) -> float:
        """Window factor in [0, 1] at time t (with the cosine ramps and the linear rise;
        :func:`fjr_pin.physics.loads.load_scale`)."""
        return float(
            load_scale(
                float(t), float(self.t_start), float(self.t_end), float(self.ramp),
                float(self.rise),
            )
        )  # fmt: skip

    def wrench(self, t: float) -> np.ndarray:
        """[F; moment] in world axes at time t [N, N·m] (zero outside the window)."""
        s = self.scale(t)
        out = np.zeros(6)
        if s == 0.0:
            return out
        who = f"PointForce {self.name!r}"
        f = (
            call_signal(self.force, t, f"{who}.force", "N", ((3,),))
            if callable(self.force)
            else self.force
        )
        m = np.zeros(3)
        if self.moment is not None:
            m = (
                call_signal(self.moment, t, f"{who}.moment", "N*m", ((3,),))
                if callable(self.moment)
                else self.moment
            )
        scaled_wrench_into(s, _as_float(f), _as_float(m), out)
        return out

    @property
    def constant(self) -> bool:
        """True when force and moment are constants (no Python callable to evaluate)."""
        return not callable(self.force) and not callable(self.moment)

    def joint_torque(self, arm: RobotArm, q: np.ndarray, t: float) -> np.ndarray:
        """τ_ext = Jᵀ [F; moment] at (q, t) [N·m]."""
        w = self.wrench(t)
        tau = np.zeros(arm.nv)
        if w.any():
            J = point_jacobian(arm, self.link, self.point).at(arm._q(q))
            wrench_torque_into(J, w, tau)
        return tau


@dataclass(frozen=True)
class JointTorque:
    """An arbitrary joint-space disturbance τ_ext(t) [N·m], active in [t_start, t_end).

    Parameters
    ----------
    torque : array_like (nv,) or callable t -> (nv,)
    """

    torque: Any
    t_start: float = 0.0
    t_end: float = np.inf
    name: str = "disturbance"

    def __post_init__(self):
        _window_check(self.t_start, self.t_end, "JointTorque")
        if not callable(self.torque):
            _fixed_vector(self.torque, (), "JointTorque.torque", "N*m", "one number per joint")

    def check(self, arm: RobotArm) -> None:
        """Raise if a constant torque has the wrong length."""
        if not callable(self.torque):
            tq = np.asarray(self.torque, dtype=float)
            if tq.shape not in ((), (arm.nv,)):
                raise ParameterError(
                    f"JointTorque.torque [N*m]: expected shape ({arm.nv},) or a scalar, got {tq.shape}."
                )

    def joint_torque(self, arm: RobotArm, q: np.ndarray, t: float) -> np.ndarray:
        """τ_ext(t) [N·m]."""
        if t < self.t_start or t >= self.t_end:
            return np.zeros(arm.nv)
        if callable(self.torque):
            tq = call_signal(
                self.torque,
                t,
                f"JointTorque {self.name!r}.torque",
                "N*m",
                ((), (arm.nv,)),
                fix="return one value per joint, e.g. "
                f"np.array([5.0] + [0.0] * {arm.nv - 1}) for joint 1 only.",
            )
        else:
            tq = np.asarray(self.torque, dtype=float)
        if tq.shape not in ((), (arm.nv,)):
            raise ParameterError(
                f"JointTorque.torque(t={t:g}) [N*m]: expected a scalar (every joint) or shape "
                f"({arm.nv},), got shape {tq.shape}. Fix: return one value per joint, e.g. "
                f"np.array([5.0] + [0.0] * {arm.nv - 1}) for joint 1 only."
            )
        return np.broadcast_to(tq, (arm.nv,)).copy()


def _as_float(a) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).reshape(-1)


class PointJacobian:
    """The world-aligned Jacobian of a point fixed on a link, at any q, in place.

    The joint Jacobians and the link joint's placement from the placements of the
    arm's kinetics (:func:`fjr_pin.model.kinetics.jacobian_sources_into`, into buffers
    of this object: the arm's ``data`` is left alone), then
    :func:`fjr_pin.physics.loads.point_jacobian_into`. Pinocchio's frame Jacobian
    (:meth:`RobotArm.point_jacobian`) to round-off (tests/test_kinetics.py); both loops
    of :func:`fjr_pin.simulate` (the compiled loads kernel runs the same two kernels)
    and the collision detector use this one, so they agree bit for bit.

    Parameters
    ----------
    arm : RobotArm
    link : str
        Link (or frame) name.
    point : array_like (3,)
        The point in the link frame [m].
    """

    def __init__(self, arm: RobotArm, link: str, point):
        model = arm.model
        fid = arm.link_frame_id(link)
        frame = model.frames[fid]
        self.nv = arm.nv
        self.kinetics = arm.kinetics
        self.joint = int(frame.parentJoint)
        #: The point in the frame of the joint that moves the link [m].
        self.point = _as_float(frame.placement.act(_as_float(point)))
        support = np.zeros(arm.nv)
        for j in model.supports[self.joint]:
            jm = model.joints[int(j)]
            if int(j) > 0 and jm.nv > 0:
                support[jm.idx_v : jm.idx_v + jm.nv] = 1.0
        #: 1.0 for the velocity columns of the joints that move the link.
        self.support = support
        self.out = np.zeros((6, arm.nv))
        self._work = np.zeros(kinetics_work_size(arm.nv))  # not the kinetics' own scratch
        # (J (6, nv), R, p): the order of Pinocchio's data.J and oMi (column-major)
        self._sources = (np.zeros((6, arm.nv), order="F"), np.zeros((3, 3), order="F"), np.zeros(3))
        self.compute(pin.neutral(model))

    def sources(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(J (6, nv) joint Jacobians, R, p of the link joint's placement): buffers of
        this object, which :meth:`compute` rewrites in place."""
        return self._sources

    def compute(self, q) -> None:
        """The joint Jacobians and the placement at q [rad] into :meth:`sources`."""
        J, R, p = self._sources
        q = np.ascontiguousarray(q, dtype=float).reshape(self.nv)
        jacobian_sources_into(self.kinetics.table, q, self._work, self.joint - 1, J, R, p)

    def at(self, q, out: np.ndarray | None = None) -> np.ndarray:
        """The 6×nv Jacobian of the point at q [rad] (rows: linear, then angular);
        into ``out`` (default: a buffer of this object, overwritten by the next call)."""
        self.compute(q)
        out = self.out if out is None else out
        J, R, p = self.sources()
        point_jacobian_into(J, R, p, self.point, self.support, out)
        return out

    def rows(self, q_rows) -> np.ndarray:
        """The Jacobian at every row of q_rows (N, nv) [rad] as a new (N, 6, nv) array,
        in one compiled loop (:func:`fjr_pin.model.kinetics.point_jacobian_rows_into`):
        :meth:`at` row after row, bit for bit. The collision detector's F̂ uses it."""
        q = np.require(q_rows, dtype=float, requirements=("C", "W")).reshape(-1, self.nv)
        out = np.empty((q.shape[0], 6, self.nv))
        J, R, p = self._sources
        point_jacobian_rows_into(
            self.kinetics.table, q, self._work, self.joint - 1, self.point, self.support,
            J, R, p, out,
        )  # fmt: skip
        return out


_JACOBIANS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def point_jacobian(arm: RobotArm, link: str, point) -> PointJacobian:
    """The :class:`PointJacobian` of (link, point) on ``arm``, made once per arm."""
    key = (link, tuple(_as_float(point).tolist()))
    per_arm = _JACOBIANS.setdefault(arm, {})
    if key not in per_arm:
        per_arm[key] = PointJacobian(arm, link, point)
    return per_arm[key]


Load = PointForce | JointTorque
LoadFn = Callable[[RobotArm, np.ndarray, float], np.ndarray]
