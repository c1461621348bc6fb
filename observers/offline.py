"""Observers offline: run any observer of the package on a recorded :class:`~fjr_pin.RobotLog`.

:func:`replay` feeds the log to the observers exactly as the simulation loop feeds
the sensor readings (:func:`fjr_pin.simulate`, steps 1-3 of
:mod:`fjr_pin.loop.protocols`): at sample k a :class:`~fjr_pin.Measurement` of
(q, q̇, θ, θ̇, τ_J), the model terms at the measured (q, q̇) (``arm.terms_unchecked``,
as the loop does), and ``tau_m_prev`` = τ_m of sample k − 1 (zero at k = 0); then
``reset`` at k = 0 and ``update`` every sample. The observers' own ``update``
methods run, i.e. the same compiled kernels as in the loop, so on the log of a
simulation the outputs equal the in-loop ones bit for bit.

A log of the joint torque sensors only (``t, q, dq, tau_J``, no motor signals) is
replayed as a rigid arm with JTS: the measurement carries τ_J (for
``MomentumObserver(torque="joint")``) and ``tau_m_prev`` is τ_J too.

With ``friction`` (one model per joint, e.g. :func:`fjr_pin.load_friction` of an
identification, and ``offset``), the joint torque the observers see is
τ_J − F(q̇) − offset: the link-side friction F (the sign of the torque it takes to
overcome it, ``steady_state``) and the sensor offset are taken out, so the residual
estimates τ_ext alone.

libfranka-style outputs (``setCollisionBehavior`` semantics) for every momentum
residual r (of a :class:`~observers.MomentumObserver`, or the one a
:class:`~observers.CollisionDetector` wraps), with per-joint thresholds
``lower`` <= ``upper`` [N·m]:

* ``<name>.tau_ext_hat_filtered`` = r, the low-pass filtered estimate
  K_O/(s + K_O) τ_ext of the external joint torque (sign: the torque the environment
  applies to the robot, fjr-pin's τ_ext);
* ``<name>.joint_contact`` (0/1 per joint): |r_i| > lower_i, drops back to 0 when the
  contact ends;
* ``<name>.joint_collision`` (0/1 per joint): |r_i| > upper_i, latched (it stays 1
  until a reset — in libfranka ``automaticErrorRecovery``; a log has none).

For a CollisionDetector the defaults are lower = its release thresholds and
upper = its detection thresholds; its events (time, isolated link, force estimate)
are in :attr:`ReplayResult.events`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from fjr_pin.data.log import RobotLog
from fjr_pin.data.result import SimResult
from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import Measurement, StepData, check_observers
from fjr_pin.validation import joint_vector

from .collision import CollisionDetector, CollisionEvent, identify_force_truncated
from .momentum import MomentumObserver

__all__ = ["ReplayResult", "replay", "event_forces", "link_far_point"]


@dataclass
class ReplayResult(SimResult):
    """The outputs of :func:`replay` over the log's time axis.

    ``signals`` holds the log's signals (``q``, ``dq``, ``tau_m``, and ``theta``,
    ``dtheta``, ``tau_j``, ``tau_ext`` when present) and every observer output as
    ``"<observer>.<key>"``, each shape (N, ...). ``events`` maps each
    CollisionDetector's name to its :class:`~observers.CollisionEvent` list.
    """

    events: dict[str, list[CollisionEvent]] = field(default_factory=dict)


class _LogPlant:
    """What ``bind(plant)`` of an observer reads: the arm and whether joints are elastic."""

    def __init__(self, arm, flexible: bool):
        self.arm = arm
        self.flexible = flexible
        self.nv = arm.nv


def replay(
    log: RobotLog,
    arm,
    observers: Sequence,
    *,
    lower=None,
    upper=None,
    progress: bool = False,
    friction=None,
    offset=None,
) -> ReplayResult:
    """Run ``observers`` on ``log`` with the simulation loop's kernels (module doc).

    Parameters
    ----------
    log : RobotLog
        The recorded signals; its joint count must match ``arm``.
    arm : RobotArm
        The model whose M, C, g the observers use (shared terms at the measured state).
    observers : sequence of Observer
        Built for the log's period ``dt`` (checked), with unique names.
    lower, upper : float or array_like (n,), optional
        Contact / collision thresholds [N·m] of the libfranka-style outputs (module
        doc). Default for a CollisionDetector: its release / detection thresholds;
        for a bare MomentumObserver the contact/collision outputs need both.
    progress : bool
        Show a tqdm progress bar.
    friction : sequence of friction models (n,), optional
        Link-side friction per joint (each with ``steady_state(v)`` [N·m]), subtracted
        from the joint torque τ_J at the logged q̇ (module doc).
    offset : array_like (n,), optional
        Torque sensor offset [N·m], subtracted from τ_J.
    """
    observers, names, lo, up = _checked_inputs(log, arm, observers, lower, upper)
    log = _net_joint_torque(log, friction, offset)
    shim = _LogPlant(arm, log.flexible)
    for o in observers:
        bind = getattr(o, "bind", None)
        if callable(bind):
            bind(shim)
    rec = _run_log(log, arm, observers, names, progress)
    events = _detector_outputs(rec, observers, names, lo, up)
    return _replay_result(log, arm, names, rec, events)


def _checked_inputs(log, arm, observers, lower, upper):
    """(observers, their names, lower, upper [N·m] per joint or None), checked."""
    if not isinstance(log, RobotLog):
        raise ParameterError(
            f"replay: expected a fjr_pin.RobotLog, got {type(log).__name__}. Fix: "
            "RobotLog.load(path) or RobotLog.from_result(result)."
        )
    log.check(arm)
    n, dt = log.n, log.dt
    observers = list(observers)
    names = list(check_observers(observers, dt, rel_tol=1e-6, source="the log is sampled at"))
    lo = None if lower is None else joint_vector(lower, n, "lower", "N*m", positive=True)
    up = None if upper is None else joint_vector(upper, n, "upper", "N*m", positive=True)
    if lo is not None and up is not None and np.any(lo > up):
        raise ParameterError(
            f"lower [N*m] must not exceed upper joint by joint (contact below collision), got "
            f"lower={lo.tolist()}, upper={up.tolist()}."
        )
    return observers, names, lo, up


def _net_joint_torque(log: RobotLog, friction, offset) -> RobotLog:
    """The log with τ_J − F(q̇) − offset in place of τ_J (unchanged without either)."""
    if friction is None and offset is None:
        return log
    log.require(
        ("tau_J",),
        "replay(friction=..., offset=...)",
        "the link-side friction is taken out of the joint torque sensors' reading",
    )
    tau = np.array(log.tau_J, dtype=float)
    n = log.n
    if friction is not None:
        models = list(friction)
        if len(models) != n:
            raise ParameterError(
                f"replay: friction needs one model per joint ({n}), got {len(models)}. Fix: "
                "fjr_pin.load_friction(friction.json) of an identification on this arm."
            )
        for j, model in enumerate(models):
            v = np.asarray(log.dq[:, j], dtype=float)
            tau[:, j] -= np.asarray(model.steady_state(v), dtype=float)
    if offset is not None:
        tau -= joint_vector(offset, n, "offset", "N*m")
    return log.replace(tau_J=tau, notes=(*log.notes, "tau_J - identified friction - offset"))


def _run_log(log: RobotLog, arm, observers: list, names: list, progress: bool) -> dict:
    """Every observer output over the log, ``"<name>.<key>"`` -> (N, ...) array: the loop's
    steps 1-3 at each sample (``reset`` at k = 0, then ``update``)."""
    n, N, dt, flexible = log.n, log.N, log.dt, log.flexible
    in_gap = log.gap_mask()  # the samples interpolated over a gap, and its two ends
    rec: dict[str, np.ndarray] = {}
    tau_prev = np.zeros(n)
    empty = (None, None, None)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=N, unit="sample", desc="replay", mininterval=0.5)
    try:
        for k in range(N):
            t = float(log.t[k])
            q, dq = log.q[k].copy(), log.dq[k].copy()
            th, w, tj = (
                (log.theta[k].copy(), log.dtheta[k].copy(), log.tau_J[k].copy())
                if flexible
                else empty
            )
            if tj is None and log.tau_J is not None:  # a rigid arm with JTS (a Franka bag)
                tj = log.tau_J[k].copy()
            meas = Measurement(t, q, dq, th, w, tj)
            terms = arm.terms_unchecked(q, dq)
            step = StepData(k, t, dt, meas, terms, tau_prev, flexible)
            if k == 0:
                for o in observers:
                    o.reset(step)
            elif in_gap[k]:  # no data here: the momentum residuals hold their value
                for o in observers:
                    m = o.observer if isinstance(o, CollisionDetector) else o
                    if isinstance(m, MomentumObserver):
                        m.hold_residual(step)
            for o, name in zip(observers, names, strict=True):
                for key, value in o.update(step).items():
                    full = f"{name}.{key}"
                    if full not in rec:
                        value = np.asarray(value, dtype=float)
                        rec[full] = np.zeros((N, *value.shape))
                    rec[full][k] = value
            applied = log.tau_m if log.tau_m is not None else log.tau_J  # a Franka bag: tau_J
            if applied is not None:
                tau_prev = applied[k].copy()
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return rec


def _detector_outputs(rec: dict, observers: list, names: list, lo, up) -> dict:
    """The libfranka-style outputs of every residual (added to ``rec``) and the events
    of every CollisionDetector (name -> list)."""
    events: dict[str, list[CollisionEvent]] = {}
    for o, name in zip(observers, names, strict=True):
        if isinstance(o, CollisionDetector):
            events[name] = o.events
            lo_o = lo if lo is not None else o.logic.release
            up_o = up if up is not None else o.logic.thresholds
            _franka_outputs(rec, name, rec[f"{name}.r"], lo_o, up_o)
        elif isinstance(o, MomentumObserver):
            _franka_outputs(rec, name, rec[f"{name}.r"], lo, up)
    return events


def _replay_result(log: RobotLog, arm, names: list, rec: dict, events: dict) -> ReplayResult:
    """The log's signals and the observer outputs on the log's time axis."""
    signals = {"q": np.array(log.q), "dq": np.array(log.dq)}
    if log.tau_m is not None:
        signals["tau_m"] = np.array(log.tau_m)
    if log.theta is not None:
        signals.update(theta=np.array(log.theta), dtheta=np.array(log.dtheta))
    if log.tau_J is not None:
        signals["tau_j"] = np.array(log.tau_J)
    if log.tau_ext is not None:
        signals["tau_ext"] = np.array(log.tau_ext)
    signals.update(rec)
    meta = {
        "robot": log.robot or arm.name,
        "joint_names": list(log.joint_names) or arm.joint_names,
        "dt": log.dt,
        "observers": names,
        "source": "replay of a RobotLog",
        "notes": list(log.notes),
    }
    return ReplayResult(t=np.array(log.t), signals=signals, meta=meta, events=events)


def _franka_outputs(rec, name, r, lower, upper) -> None:
    """tau_ext_hat_filtered, joint_contact (|r| > lower), joint_collision (|r| > upper, latched)."""
    rec[f"{name}.tau_ext_hat_filtered"] = r.copy()
    a = np.abs(r)
    if lower is not None:
        rec[f"{name}.joint_contact"] = (a > lower).astype(float)
    if upper is not None:
        rec[f"{name}.joint_collision"] = np.maximum.accumulate(a > upper, axis=0).astype(float)


def link_far_point(arm, link: str) -> np.ndarray:
    """The point of ``link`` farthest from its joint axis, in the link frame [m].

    Among the origins of the child joints, of the frames attached to the joint that
    moves ``link``, the link's centre of mass and the vertices of its mesh
    (:meth:`fjr_pin.RobotArm.surface_points`), the one with the longest lever about
    that joint's axis (distance from the axis for a revolute joint; from the joint's
    origin otherwise), ties broken by the distance from the origin — e.g. the next
    joint's origin, the tip of the last link, or, where the next joint sits on this
    joint's axis (the panda's link 1: joint 2's origin is on joint 1's axis), the
    link's outer surface. A force on the joint axis exerts no torque on that joint, so this
    is where a contact force estimate (r = J_cᵀ F) is best conditioned without
    knowing the contact point.
    """
    import pinocchio as pin

    model = arm.model
    fid = model.getFrameId(link, pin.FrameType.BODY)  # a joint may share the name
    jid = int(model.frames[fid].parentJoint)
    cands = [
        model.jointPlacements[c].translation
        for c in range(1, model.njoints)
        if model.parents[c] == jid
    ]
    cands += [f.placement.translation for f in model.frames if int(f.parentJoint) == jid]
    cands.append(np.asarray(model.inertias[jid].lever))
    # the link's surface (its mesh's vertices, link frame -> joint frame)
    place = model.frames[fid].placement
    surface = arm.surface_points(link) @ np.asarray(place.rotation).T + place.translation
    cands.extend(surface)
    axis = _revolute_axis(model, jid)
    best, best_key = np.zeros(3), (-1.0, -1.0)
    for p in cands:
        p = np.asarray(p, dtype=float)
        d = float(np.linalg.norm(p))
        lever = d if axis is None else float(np.linalg.norm(p - (p @ axis) * axis))
        key = (round(lever, 9), d)
        if key > best_key:
            best, best_key = p, key
    # from the joint frame to the link frame
    return np.asarray(model.frames[fid].placement.actInv(best), dtype=float)


def _revolute_axis(model, jid: int):
    """The unit rotation axis of joint ``jid`` in its own frame (None unless the joint
    is a 1-dof rotation: revolute, continuous, or unaligned revolute)."""
    import pinocchio as pin

    joint = model.joints[jid]
    if joint.nv != 1:
        return None
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    S = np.asarray(data.joints[jid].S).reshape(6, -1)[:, 0]
    w = S[3:]
    nw = float(np.linalg.norm(w))
    return None if nw < 1e-12 or np.linalg.norm(S[:3]) > 1e-9 * nw else w / nw


def event_forces(result: SimResult, arm, events: Sequence[CollisionEvent], residual: str):
    """Per event: (index of its peak sample, link, point [m], F̂ [N], cond).

    The force estimate is the least-squares F of r = J_cᵀ F at :func:`link_far_point`
    of the isolated link, by truncated SVD (:func:`~observers.collision.identify_force_truncated`:
    directions of F with cond > COND_LIMIT left out; None when no direction is kept),
    at the sample of the event with the largest ‖r‖ — unless the event already carries an ``F_hat`` (a detector with a
    known contact point; the point is then None).
    """
    R = np.asarray(result[residual], dtype=float)
    t = np.asarray(result.t)
    out = []
    for ev in events:
        t1 = ev.t_release if ev.t_release is not None else t[-1] + 1.0
        sel = np.flatnonzero((t >= ev.t_detect) & (t < t1))
        if sel.size == 0 or not ev.link:
            out.append((None, ev.link, None, None, None))
            continue
        k = int(sel[np.argmax(np.linalg.norm(R[sel], axis=1))])
        if ev.F_hat is not None:
            out.append((k, ev.link, None, np.asarray(ev.F_hat), ev.cond))
            continue
        point = link_far_point(arm, ev.link)
        F, cond, rank = identify_force_truncated(arm, result.q[k], ev.link, point, R[k])
        out.append((k, ev.link, point, F if rank > 0 else None, cond))
    return out
