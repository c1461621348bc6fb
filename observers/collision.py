"""Collision detection, isolation and identification from the momentum residual (sec. V).

The residual r ≈ K_O/(s + K_O) τ_ext of a :class:`~observers.momentum.MomentumObserver`
(eq. 38/40) is compared with per-joint thresholds:

* **detection**: a collision starts when some |r_i| > threshold_i, and ends when every
  |r_i| < release_i (hysteresis: release <= threshold; equal means none);
* **isolation** (De Luca & Mattone 2005): a force on link k gives τ_ext = J_cᵀ F whose
  entries beyond joint k vanish (link k does not move when joints after it move), so
  the contact is on the link moved by the *last* joint in contact — over its
  threshold, or over its release (lower) threshold once the contact has started —
  during the event's onset window (from detection until ‖r‖ starts to decay: a
  release transient on a distal joint does not re-isolate), and carrying at least
  :data:`ISOLATION_RATIO` of the window's largest residual or a residual that keeps
  its sign over the window (:data:`CONSISTENCY`: a held contact's torque does, the
  springs' ringing does not) — all measured from the joint's residual just before the
  event (:data:`BASELINE_S`), which it must leave by more than its release threshold
  (on a real arm a joint's model error can sit at its threshold with no contact);
* **identification**: at a known contact point on a known link, F̂ = argmin
  ‖J_cᵀ F − r‖ (least squares with the 3×nv point Jacobian); the force is determined
  when J_c has rank 3, and its accuracy degrades with the condition number
  cond(J_c) = σ_max/σ_min, which is reported;
* **fault detection** (eq. 40): a residual larger than ``fault_ratio`` times the
  measured joint torque |τ_j| (and over its threshold) flags a fault of that joint.

:class:`CollisionDetector` runs in the loop (it wraps a momentum observer and updates
it when the loop has not already done so); :func:`detect_collisions` applies the
same logic offline to a recorded residual.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numba import njit
from numba.extending import register_jitable

from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import (
    CompiledSpec,
    StepData,
    as_float,
    observer_outputs,
    output_layout,
    output_width,
)
from fjr_pin.model.arm import RobotArm
from fjr_pin.physics.loads import point_jacobian
from fjr_pin.validation import joint_vector

from .momentum import momentum_kernel

__all__ = [
    "CollisionDetector",
    "CollisionEvent",
    "collision_kernel",
    "detector_outputs_into",
    "ThresholdLogic",
    "detect_collisions",
    "identify_force",
    "identify_force_truncated",
    "COND_LIMIT",
    "joint_links",
    "onset_end",
    "onset_end_rows",
    "contact_joints",
    "ONSET_WINDOW",
    "ISOLATION_RATIO",
    "DECAY",
    "CONSISTENCY",
    "BASELINE_S",
    "CHANGE_SHARE",
    "MERGE_S",
    "pre_event_baseline",
    "SMOOTHING_S",
    "RELEASE_S",
]


@dataclass(frozen=True)
class CollisionEvent:
    """One detected collision (from detection to release).

    Attributes
    ----------
    t_detect : float
        First sample with a residual over its threshold [s].
    t_release : float or None
        First sample with every residual under its release threshold [s]
        (``None``: still in contact at the end of the run).
    joints_at_detection : tuple[int, ...]
        Joints over threshold at ``t_detect`` (0-based indices).
    joints : tuple[int, ...]
        Every joint in contact during the event's onset window (:func:`onset_end`):
        over its threshold, or over its release (lower) threshold once the contact
        has started.
    isolated_joint : int
        The last (deepest) of ``joints`` (so ``joints`` and ``link`` agree; a release
        transient after the onset does not move it).
    link : str
        The link moved by ``isolated_joint`` (the isolated contact link).
    peak_residual : ndarray (nv,)
        max |r_i| over the event [N·m].
    F_hat : ndarray (3,) or None
        Identified contact force at the last in-contact sample, world axes [N]
        (``None`` without a contact point).
    cond : float or None
        Condition number of the contact Jacobian at that sample.
    fault_joints : tuple[int, ...]
        Joints flagged as faulty (eq. 40) during the event.
    """

    t_detect: float
    t_release: float | None
    joints_at_detection: tuple[int, ...]
    joints: tuple[int, ...]
    isolated_joint: int
    link: str
    peak_residual: np.ndarray
    F_hat: np.ndarray | None = None
    cond: float | None = None
    fault_joints: tuple[int, ...] = ()


def joint_links(arm: RobotArm) -> list[str]:
    """For each joint, the link it moves directly (the first body frame attached to it)."""
    out: list[str | None] = [None] * arm.nv
    for frame in arm.model.frames:
        if frame.type != pin.FrameType.BODY:
            continue
        j = int(frame.parentJoint) - 1
        if 0 <= j < arm.nv and out[j] is None:
            out[j] = frame.name
    return [name if name is not None else arm.joint_names[j] for j, name in enumerate(out)]


def identify_force(arm: RobotArm, q, link: str, point, r) -> tuple[np.ndarray, float]:
    """(F̂ [N], cond): least-squares solution of r = J_cᵀ F at a point of a link.

    J_c is the 3×nv world-aligned point Jacobian (:meth:`fjr_pin.physics.loads.PointJacobian.rows`:
    the loads' Jacobian to round-off, from the kinetics' placements); cond = σ_max/σ_min of J_c (``inf`` when J_c has rank < 3;
    F̂ is then the minimum-norm solution).
    """
    J = point_jacobian(arm, link, point).rows(arm._q(q))[0]
    F = np.empty(3)
    cond = least_squares_force_into(J[:3], as_float(r), F)
    return F, float(cond)


#: Condition number above which :func:`identify_force_truncated` drops a direction of
#: F: a singular value of J_c under σ_max / COND_LIMIT amplifies the residual's noise
#: and model error more than 100-fold into F̂ (the |F̂| = 121 N for 2.6 N of issue 21).
COND_LIMIT = 100.0


def identify_force_truncated(
    arm: RobotArm, q, link: str, point, r, cond_limit: float = COND_LIMIT
) -> tuple[np.ndarray, float, int]:
    """(F̂ [N], cond, rank): r = J_cᵀ F solved by truncated SVD (a regularised least
    squares): the directions of F whose singular value is under σ_max / ``cond_limit``
    are left out (F̂ has no component along them), so F̂ never blows up where J_c is
    nearly singular. ``rank`` = the directions kept (3: F identified; fewer: only
    the part of F those joints see; 0: none, F̂ = 0). cond = σ_max/σ_min of J_c
    (``inf`` for rank < 3 of J_c itself).
    """
    J = point_jacobian(arm, link, point).rows(arm._q(q))[0, :3]
    U, sig, Vt = np.linalg.svd(J.T, full_matrices=False)  # J^T = U diag(sig) Vt
    s_max = float(sig.max()) if sig.size else 0.0
    full = sig.size == 3 and sig.min() > RANK_TOL * max(s_max, 1e-300)  # n < 3: rank < 3
    cond = float(s_max / sig.min()) if full else np.inf
    keep = sig > s_max / float(cond_limit) if s_max > 0 else np.zeros(sig.shape, bool)
    coeff = (U[:, keep].T @ np.asarray(r, dtype=float)) / sig[keep]
    F = Vt[keep].T @ coeff
    return np.asarray(F, dtype=float).reshape(3), cond, int(keep.sum())


#: Relative size under which a singular value of J_c counts as zero (rank < 3).
RANK_TOL = 1e-12


@njit(cache=True)
def least_squares_force_into(J, r, F):
    """F = argmin ‖Jᵀ F − r‖ for a 3×n J, minimum norm; returns cond(J) = σ_max/σ_min
    (``inf`` when σ_min <= RANK_TOL·σ_max, the rank-deficient case).

    One-sided Jacobi SVD (Hestenes) of A = Jᵀ: plane rotations V make the three
    columns of A V orthogonal, A V = [σ_1 u_1, σ_2 u_2, σ_3 u_3], and then
    F = Σ_i v_i (a_iᵀ r)/σ_i² over the nonzero σ_i. Accurate to rounding for any
    condition number, no LAPACK call: ~0.6 µs a 7×3 problem against ~3.4 µs for LAPACK's
    gesdd through numba (``np.linalg.svd`` in nopython mode, same F̂ to 2e-14) and ~10 µs
    for numpy's gelsd + svd from Python. Written here because it runs once per detected
    sample (hundreds per run); tests/test_compiled_loads.py checks it against LAPACK.
    """
    n = J.shape[1]
    A = np.empty((n, 3))
    for i in range(n):
        for c in range(3):
            A[i, c] = J[c, i]
    V = np.eye(3)
    for _ in range(40):
        rotated = False
        for a, b in ((0, 1), (0, 2), (1, 2)):
            alpha, beta, gamma = 0.0, 0.0, 0.0
            for i in range(n):
                alpha += A[i, a] * A[i, a]
                beta += A[i, b] * A[i, b]
                gamma += A[i, a] * A[i, b]
            if abs(gamma) <= 1e-15 * np.sqrt(alpha * beta):
                continue
            rotated = True
            zeta = (beta - alpha) / (2.0 * gamma)
            t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
            c = 1.0 / np.sqrt(1.0 + t * t)
            s = c * t
            for i in range(n):
                x, y = A[i, a], A[i, b]
                A[i, a], A[i, b] = c * x - s * y, s * x + c * y
            for i in range(3):
                x, y = V[i, a], V[i, b]
                V[i, a], V[i, b] = c * x - s * y, s * x + c * y
        if not rotated:
            break
    sigma = np.empty(3)
    for c in range(3):
        acc = 0.0
        for i in range(n):
            acc += A[i, c] * A[i, c]
        sigma[c] = np.sqrt(acc)
    s_max, s_min = sigma.max(), sigma.min()
    for i in range(3):
        F[i] = 0.0
    for c in range(3):
        if sigma[c] <= RANK_TOL * s_max or sigma[c] == 0.0:
            continue
        proj = 0.0
        for i in range(n):
            proj += A[i, c] * r[i]
        proj /= sigma[c] * sigma[c]
        for i in range(3):
            F[i] += V[i, c] * proj
    if s_min > RANK_TOL * max(s_max, 1e-300):
        return s_max / s_min
    return np.inf


@njit(cache=True)
def identify_rows_into(J_rows, r_rows, F_rows, cond_rows):
    """:func:`least_squares_force_into` for every row: J_rows (m, 6, n) point Jacobians
    (the first 3 rows used), r_rows (m, n) residuals [N·m] -> F_rows (m, 3) [N], cond_rows (m,)."""
    for j in range(J_rows.shape[0]):
        cond_rows[j] = least_squares_force_into(J_rows[j, :3], r_rows[j], F_rows[j])


@njit(cache=True)
def threshold_step_into(r, thresholds, release, logic, over):
    """Detection with hysteresis and last-joint isolation for one residual r, in place.

    logic = [in contact (0/1), isolated joint (−1: none)] is the state; ``over`` gets
    the joints over threshold (0/1; zeros out of contact). A contact starts when some
    |r_i| > threshold_i and ends when every |r_i| < release_i; during it a joint is
    over when |r_i| >= release_i or |r_i| > threshold_i. Isolation counts only joints
    over their *detection* threshold (noise on a distal joint just above its release
    level during the decay must not move the isolated link); while none is, the last
    isolated joint is kept. Returns True in contact.
    """
    n = r.shape[0]
    last_detected = -1
    any_held = False
    for i in range(n):
        a = abs(r[i])
        if a > thresholds[i]:
            last_detected = i
        if a >= release[i]:
            any_held = True
    in_contact = logic[0] != 0.0
    held = in_contact  # an ongoing contact counts joints over release too
    if in_contact:
        if not any_held:
            in_contact = False
    elif last_detected >= 0:
        in_contact = True
        logic[1] = -1.0
    logic[0] = 1.0 if in_contact else 0.0
    if not in_contact:
        for i in range(n):
            over[i] = 0.0
        return False
    for i in range(n):
        a = abs(r[i])
        over[i] = 1.0 if (a > thresholds[i] or (held and a >= release[i])) else 0.0
    if last_detected >= 0:
        logic[1] = float(last_detected)
    return True


@register_jitable
def detector_par_layout(n):
    """Offsets in the detector's par: (fault ratio, has contact link, momentum state
    size, thresholds, release, momentum observer's par); par = [ratio (0: off), has
    link, n_st, thresholds (n), release (n), momentum par...]."""
    return 0, 1, 2, 3, 3 + n, 3 + 2 * n


@register_jitable
def detector_state_layout(n, n_mo_st):
    """Offsets in the detector's st: (logic, momentum st, momentum out, size);
    st = [in contact, isolated joint, momentum observer's st, its out (r, p, p̂)]."""
    return 0, 2, 2 + n_mo_st, 2 + n_mo_st + 3 * n


@njit(cache=True)
def detector_outputs_into(r, tau, par, logic, out):
    """The detector's outputs at one sample from the residual r, in place.

    out = [r, collision, joints_over (n), isolated_joint, isolated_link_index,
    (F_hat (3), cond: zeros here, see :meth:`CollisionDetector.compiled_finish`),
    (fault (n): |r_i| > ratio·|τ_i| and |r_i| > threshold_i, eq. 40)]; ``tau`` is the
    measured τ_j (τ_m on a rigid plant).
    """
    n = r.shape[0]
    a_ratio, a_link, _, a_thr, a_rel, _ = detector_par_layout(n)
    thresholds, release = par[a_thr : a_thr + n], par[a_rel : a_rel + n]
    for i in range(n):
        out[i] = r[i]
    in_contact = threshold_step_into(r, thresholds, release, logic, out[n + 1 : 2 * n + 1])
    out[n] = 1.0 if in_contact else 0.0
    iso = logic[1] if in_contact else -1.0
    out[2 * n + 1] = iso
    out[2 * n + 2] = iso
    c = 2 * n + 3
    if par[a_link] != 0.0:
        for i in range(4):
            out[c + i] = 0.0
        c += 4
    ratio = par[a_ratio]
    if ratio > 0.0:
        for i in range(n):
            a = abs(r[i])
            out[c + i] = 1.0 if (a > ratio * abs(tau[i]) and a > thresholds[i]) else 0.0


@njit(cache=True)
def collision_kernel(k, dt, M, Cv, g, q, dq, theta, dtheta, tau_j, tau_m_prev, par, st, out):
    """The momentum residual (its own copy of the observer's state) and the detector
    (compiled-observer protocol; layouts :func:`detector_par_layout`,
    :func:`detector_state_layout`)."""
    n = q.shape[0]
    _, _, a_nst, _, _, a_mo = detector_par_layout(n)
    a_logic, a_st, a_out, size = detector_state_layout(n, int(par[a_nst]))
    mo_out = st[a_out:size]
    momentum_kernel(
        k, dt, M, Cv, g, q, dq, theta, dtheta, tau_j, tau_m_prev, par[a_mo:], st[a_st:a_out],
        mo_out,
    )  # fmt: skip
    tau = tau_j if tau_j.shape[0] == n else tau_m_prev
    detector_outputs_into(mo_out[0:n], tau, par, st[a_logic:a_st], out)


class ThresholdLogic:
    """Per-joint threshold detection with hysteresis and last-joint isolation.

    Parameters
    ----------
    thresholds : float or array_like (nv,)
        Detection thresholds on |r_i| [N·m] (> 0).
    release : float or array_like (nv,), optional
        Release thresholds [N·m] (0 < release <= thresholds); default = thresholds.
    n : int
        Number of joints.
    """

    def __init__(self, thresholds, release, n: int):
        self.thresholds = joint_vector(thresholds, n, "thresholds", "N*m", positive=True)
        if release is None:
            self.release = self.thresholds
        else:
            self.release = joint_vector(release, n, "release", "N*m", positive=True)
            if np.any(self.release > self.thresholds):
                raise ParameterError(
                    f"release [N*m]: expected release <= thresholds joint by joint (hysteresis), got "
                    f"release={self.release.tolist()} and thresholds={self.thresholds.tolist()}. "
                    "Fix: lower the release thresholds."
                )
        self._logic = np.array([0.0, -1.0])

    @property
    def in_contact(self) -> bool:
        """True during a contact."""
        return bool(self._logic[0])

    def reset(self) -> None:
        """No contact."""
        self._logic[:] = (0.0, -1.0)

    def step(self, r: np.ndarray) -> tuple[bool, np.ndarray, int]:
        """(in_contact, joints_over mask, isolated joint or −1) for the residual r
        (:func:`threshold_step_into`)."""
        over = np.empty(self.thresholds.shape[0])
        c = threshold_step_into(as_float(r), self.thresholds, self.release, self._logic, over)
        return bool(c), over > 0.5, int(self._logic[1]) if c else -1


#: Longest onset window [s] (None: until the residual decays however late that is; a
#: slow ramp's distal joints cross their thresholds late, so no cap by default).
ONSET_WINDOW = None


#: The onset window ends when the (smoothed) residual's component along the direction
#: of its largest norm over the last :data:`RELEASE_S` falls under this share of that
#: norm: the residual decays as a release makes it decay
#: (e^{-K_O t}: to 0.8 in 4.5 ms at K_O = 50/s), not as a moving arm's J_cᵀF varies
#: during a held contact (by tens of per cent, over a motion's period): against the
#: maximum since detection, `campaign collision --runs 200 --seed 1` cut windows early
#: and left the contact's own joint (a slow crosser) out.
DECAY = 0.8

#: The span [s] of the recent maximum the decay is measured against.
RELEASE_S = 0.03

#: Width of the centred moving average of r that :func:`onset_end` compares [s].
#: Unsmoothed, sensor noise alone made ‖r‖ drop 20 % between two samples right after
#: a detection (‖r‖ near the threshold): 1-sample windows in that campaign. Centred,
#: so the release is seen without a lag (events are decided once they end).
SMOOTHING_S = 0.005


def onset_end(t, r, onset: float | None = None) -> int:
    """Number of rows of an event's onset window: from its first sample until the
    residual (smoothed over :data:`SMOOTHING_S`) has decayed along the direction it
    had at its largest over the last :data:`RELEASE_S` — its component there under
    :data:`DECAY` of that largest norm (the contact's rise and hold; once the residual
    decays — a release — later samples, and the transients of a release on other
    joints, do not count) — within ``onset`` seconds [s] of the first sample when
    given. One compiled pass (:func:`onset_end_rows`)."""
    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return 0
    within = t.size if onset is None else int(np.searchsorted(t, t[0] + onset, side="right"))
    r = np.ascontiguousarray(np.asarray(r, dtype=float)[: max(within, 1)])
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    width = (lambda s: max(1, int(round(s / dt)))) if dt > 0 else (lambda s: 1)
    r = r.reshape(r.shape[0], -1)
    return int(onset_end_rows(r, width(SMOOTHING_S), width(RELEASE_S), DECAY))


@njit(cache=True)
def onset_end_rows(r, smooth, span, decay):
    """:func:`onset_end` on the rows of r (m, n): the centred moving mean of ``smooth``
    samples (shorter at the ends), its norm, the sample of the largest norm over the
    last ``span`` samples (the earliest of equal ones) and the first sample whose
    smoothed residual along that one's is under ``decay`` × its norm; max(1, that
    sample), or m when none."""
    m, n = r.shape
    c = np.zeros((m + 1, n))  # running sums: c[k] = Σ r[:k]
    for k in range(m):
        for j in range(n):
            c[k + 1, j] = c[k, j] + r[k, j]
    sm = np.empty((m, n))
    norm = np.empty(m)
    half = smooth // 2
    for k in range(m):
        lo, hi = max(0, k - half), min(m, k + half + 1)
        s2 = 0.0
        for j in range(n):
            v = (c[hi, j] - c[lo, j]) / (hi - lo)
            sm[k, j] = v
            s2 += v * v
        norm[k] = np.sqrt(s2)
    for k in range(m):
        ref = max(0, k - span + 1)
        for i in range(ref + 1, k + 1):
            if norm[i] > norm[ref]:
                ref = i
        big = norm[ref]
        dot = 0.0
        for j in range(n):
            dot += sm[k, j] * sm[ref, j]
        along = dot / (big if big > 0 else 1.0)
        if along < decay * big:
            return max(1, k)
    return max(1, m)


#: Share of the event's largest |r_i| under which a joint is not counted in contact
#: even above its threshold — unless its residual keeps its sign (below): the
#: residual's error grows with the load (the O(h) error of the held τ_j sample, model
#: error), so a joint with no external torque carries a small multiple of the contact;
#: on the panda with a force on link 5, joints 6 and 7 carry 0.5 % and 0.1 % of joint
#: 3's residual, and a contact that joint 5 barely feels (issue 20) 17 %.
ISOLATION_RATIO = 0.02

#: A joint under :data:`ISOLATION_RATIO` still counts in contact when its residual
#: keeps its sign over the window: abs(mean r_i) >= this share of max abs(r_i). A
#: contact's torque on its own joint is sustained (it has one sign while the force
#: holds), the load-proportional error above is a ringing of the joint springs (it
#: alternates). A lever of a few mm about the last joints gives them 1-2 % of the
#: proximal residual: 7 of 91 isolable contacts of `campaign collision --runs 200
#: --seed 1` were isolated one link too far in by the ratio alone, none with this.
CONSISTENCY = 0.3


#: The residual a joint had before the event [s]: the mean over this span before its
#: first sample is its baseline (model error and friction change slowly with the
#: motion; a contact adds to them).
BASELINE_S = 0.02


#: A joint counts in contact only if the event moved its residual from the baseline by
#: more than this share of its release (lower) threshold. The whole threshold (1) cut
#: contacts whose own-joint torque lies between half and all of it: on the perturbed
#: panda of benchmarks/real_observers.py (URDF, calibrated) 6 of 11 detected contacts
#: isolated right at 1, 8 at 0.5 (and 7 with no such test: a joint whose model error
#: sat at its threshold before the contact was counted).
CHANGE_SHARE = 0.5


def pre_event_baseline(t, r, k: int) -> np.ndarray:
    """Mean of the rows of ``r`` with t in [t_k - BASELINE_S, t_k) (zeros if none)."""
    t = np.asarray(t, dtype=float)
    a = int(np.searchsorted(t, t[k] - BASELINE_S - 1e-12))
    rows = np.asarray(r, dtype=float)[a:k]
    return rows.mean(axis=0) if rows.shape[0] else np.zeros(np.shape(r)[1])


def contact_joints(over, r, baseline=None, lower=None) -> np.ndarray:
    """The joints in contact over an onset window: over a threshold (``over``, rows x
    joints) at some sample; with ``lower`` [N·m], moved from their pre-event
    ``baseline`` (:func:`pre_event_baseline`) by more than :data:`CHANGE_SHARE` ×
    ``lower`` at some sample
    (a joint whose model error alone sits near its threshold is not pushed over it by
    the contact); and, of that change, either a peak of at least
    :data:`ISOLATION_RATIO` of the window's largest or a sign kept over the window
    (:data:`CONSISTENCY`); sorted indices."""
    over = np.asarray(over, dtype=bool)
    if over.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    peak, shaped = contact_change(r, baseline)
    keep = over.any(axis=0) & shaped
    if lower is not None:
        keep &= peak > CHANGE_SHARE * np.asarray(lower, dtype=float)
    return np.flatnonzero(keep)


def contact_change(r, baseline=None) -> tuple[np.ndarray, np.ndarray]:
    """The threshold-free part of :func:`contact_joints` over an onset window (rows x
    joints, at least one row): (peak change |r − baseline| per joint, and whether that
    change is large or steady enough). A caller that tests one window at many threshold
    levels (``sims.campaigns.residual_statistics``) computes it once."""
    r = np.asarray(r, dtype=float)
    if baseline is not None:
        r = r - np.asarray(baseline, dtype=float)
    peak = np.abs(r).max(axis=0)
    large = peak >= ISOLATION_RATIO * peak.max()
    steady = np.abs(r.mean(axis=0)) >= CONSISTENCY * peak
    return peak, large | steady


#: Two contacts separated by less than this [s] (from one's release to the next's
#: detection) are one event: a contact's decaying residual hovering at a threshold in
#: sensor noise re-triggers within milliseconds (a double event per push on the noisy
#: planar bag of tests/test_observe_real.py). The campaigns' alarm hold
#: (``sims.campaigns.ALARM_HOLD_S``) is the same 50 ms. The per-sample ``collision``
#: flag (what a reaction uses) is not delayed by it.
MERGE_S = 0.05


class _EventRecorder:
    """The events of a run from its per-sample detector outputs.

    Only the samples in contact and the samples within :data:`MERGE_S` after each
    release decide the events (contacts closer than that are merged); they are kept (one at a time from the Python loop, :meth:`record`; as
    arrays after a compiled run, :meth:`record_rows`) and turned into
    :class:`CollisionEvent` s by :meth:`events`, vectorised over each contact.
    """

    _KEYS = ("t", "contact", "over", "iso", "r", "F", "cond", "fault", "base")

    def __init__(self, links: Sequence[str], lower=None, onset: float | None = ONSET_WINDOW):
        self.links = list(links)
        self.lower = None if lower is None else np.asarray(lower, dtype=float)
        self.onset = onset
        self._blocks: list[tuple] = []
        self._in_contact = False
        self._released = -np.inf  # time of the last release
        self._recent: list[tuple[float, np.ndarray]] = []  # (t, r) of the last BASELINE_S

    def _remember(self, t, r) -> np.ndarray:
        """The baseline before sample (t, r) (:func:`pre_event_baseline`), then keep it."""
        self._recent = [(s, x) for s, x in self._recent if s >= t - BASELINE_S - 1e-12]
        base = np.mean([x for _, x in self._recent], axis=0) if self._recent else np.zeros(len(r))
        self._recent.append((float(t), np.array(r, dtype=float)))
        return base

    def record(self, t, in_contact, over, iso, r, F=None, cond=None, fault=None):
        """One sample: t [s], in contact, joints over (bool, n), isolated joint, r [N·m],
        F̂ [N] and cond (None without identification), fault (bool, n, or None)."""
        base = self._remember(t, r)
        if self._in_contact and not in_contact:
            self._released = float(t)
        if not (in_contact or self._in_contact or t - self._released < MERGE_S):
            return
        self._in_contact = bool(in_contact)
        if not in_contact:
            F = cond = None
        row = (
            np.array([t], dtype=float), np.array([bool(in_contact)]), np.array([over], dtype=bool),
            np.array([iso], dtype=np.int64), np.array([r], dtype=float),
            None if F is None else np.array([F], dtype=float),
            None if cond is None else np.array([cond], dtype=float),
            None if fault is None else np.array([fault], dtype=bool),
            np.array([base], dtype=float),
        )  # fmt: skip
        self._blocks.append(row)

    def record_rows(self, t, contact, over, iso, r, F=None, cond=None, fault=None):
        """Many samples at once, as arrays with one row per sample (see :meth:`record`);
        rows out of contact other than the first after a contact are dropped."""
        contact = np.asarray(contact, dtype=bool)
        prev = np.r_[self._in_contact, contact[:-1]] if contact.size else contact
        t, r = np.asarray(t, dtype=float), np.asarray(r, dtype=float)
        # time of the latest release at or before each row (rows within MERGE_S kept)
        rel = np.where(prev & ~contact, t, -np.inf)
        rel = np.maximum.accumulate(np.r_[self._released, rel])[1:] if t.size else rel
        keep = contact | prev | (t - rel < MERGE_S)
        if t.size:
            self._released = float(rel[-1])
        # the baseline of each event's first row, from this block and the kept tail
        tt = np.r_[[s for s, _ in self._recent], t]
        rr = np.vstack([x for _, x in self._recent] + [r]) if self._recent else r
        m = len(self._recent)
        base = np.zeros_like(r)
        for k in np.flatnonzero(contact & ~prev):
            base[k] = pre_event_baseline(tt, rr, m + k)
        tail = t >= (t[-1] if t.size else 0.0) - BASELINE_S - 1e-12
        self._recent = [(float(s), x) for s, x in zip(tt[m:][tail], r[tail], strict=True)]
        if contact.size:
            self._in_contact = bool(contact[-1])
        cols = (t, contact, over, iso, r, F, cond, fault, base)
        self._blocks.append(tuple(None if c is None else np.asarray(c)[keep] for c in cols))

    def _rows(self) -> dict:
        """The kept samples, concatenated (None for a signal not recorded)."""
        out = {}
        for j, key in enumerate(self._KEYS):
            parts = [b[j] for b in self._blocks]
            if all(p is None for p in parts):
                out[key] = None
                continue
            shape = {"F": (3,), "cond": ()}.get(key, ())
            full = [np.full((len(b[0]), *shape), np.nan) if p is None else p
                    for p, b in zip(parts, self._blocks, strict=True)]  # fmt: skip
            out[key] = np.concatenate(full)
        return out

    def events(self) -> list[CollisionEvent]:
        """The collisions so far (the last one open if still in contact)."""
        if not self._blocks:
            return []
        rows = self._rows()
        contact = rows["contact"]
        edges = np.diff(np.r_[0, contact.astype(np.int8), 0])
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        t = rows["t"]
        dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
        spans: list[list[int]] = []
        for a, b in zip(starts, ends, strict=True):
            # released at row b-1's successor: merged when the next detection comes soon
            if spans and spans[-1][1] < t.size and t[a] - t[spans[-1][1]] < MERGE_S - 0.5 * dt:
                spans[-1][1] = int(b)
            else:
                spans.append([int(a), int(b)])
        return [self._event(rows, a, b) for a, b in spans]

    def _event(self, rows, a, b) -> CollisionEvent:
        """The event of the in-contact rows a..b-1 (released at row b, if kept)."""
        over, F, cond, fault = rows["over"], rows["F"], rows["cond"], rows["fault"]
        e = onset_end(rows["t"][a:b], rows["r"][a:b], self.onset)
        joints = contact_joints(over[a : a + e], rows["r"][a : a + e], rows["base"][a], self.lower)
        iso = int(joints[-1]) if joints.size else -1
        has_F = F is not None and cond is not None
        return CollisionEvent(
            t_detect=float(rows["t"][a]),
            t_release=float(rows["t"][b]) if b < rows["t"].size else None,
            joints_at_detection=tuple(int(i) for i in np.flatnonzero(over[a])),
            joints=tuple(int(i) for i in joints),
            isolated_joint=iso,
            link=self.links[iso] if iso >= 0 else "",
            peak_residual=np.abs(rows["r"][a:b]).max(axis=0),
            F_hat=np.array(F[b - 1]) if has_F else None,
            cond=float(cond[b - 1]) if has_F else None,
            fault_joints=()
            if fault is None
            else tuple(int(i) for i in np.flatnonzero(fault[a:b].any(axis=0))),
        )


class CollisionDetector:
    """Collision detection, isolation, identification and fault flags in the loop.

    Wraps a :class:`~observers.momentum.MomentumObserver`: put the detector in
    ``simulate(..., observers=[...])`` alone (it updates the momentum observer) or
    together with it (in any order; the observer processes each sample once).

    Parameters
    ----------
    momentum_observer : MomentumObserver
        Source of the residual r (its ``arm`` and ``dt`` are used).
    thresholds : float or array_like (nv,)
        Detection thresholds on |r_i| [N·m] (> 0). Pick them above the no-contact
        residual (model error, noise) and below the smallest torque to detect.
    release : float or array_like (nv,), optional
        Release thresholds [N·m] (<= thresholds; default = thresholds, no hysteresis).
    contact_link : str, optional
        Link of a known contact point: enables identification (``F_hat``, ``cond``).
    contact_point : array_like (3,)
        The contact point in that link's frame [m].
    fault_ratio : float, optional
        Flag joint i as faulty (eq. 40) when |r_i| > fault_ratio·|τ_j,i| and
        |r_i| > threshold_i (τ_m is used on a rigid plant). ``None``: off.
    name : str

    Outputs (per step)
    ------------------
    ``r`` [N·m]; ``collision`` (1.0 in contact, else 0.0); ``joints_over`` (0/1 per
    joint); ``isolated_joint`` (the isolated joint's index i, whose link is
    ``joint_links[i]``; −1 when no contact; also under its former name
    ``isolated_link_index``, kept for one release); with a contact point ``F_hat`` [N] (zeros
    out of contact) and ``cond`` (0 out of contact); with ``fault_ratio`` ``fault``
    (0/1 per joint).

    :attr:`events` lists the :class:`CollisionEvent` s of the run.
    """

    def __init__(
        self,
        momentum_observer,
        thresholds,
        release=None,
        contact_link: str | None = None,
        contact_point=(0.0, 0.0, 0.0),
        fault_ratio: float | None = None,
        name: str = "cd",
    ):
        mo = momentum_observer
        for attr in ("arm", "dt", "reset", "update"):
            if not hasattr(mo, attr):
                raise ParameterError(
                    f"CollisionDetector: expected a MomentumObserver (with arm, dt, reset, update), got "
                    f"{type(mo).__name__} without {attr!r}."
                )
        self.observer = mo
        self.arm: RobotArm = mo.arm
        self.dt = mo.dt
        self.name = name
        n = self.arm.nv
        self.logic = ThresholdLogic(thresholds, release, n)
        self.joint_links = joint_links(self.arm)
        if contact_link is not None and contact_link not in self.arm.link_names:
            raise ParameterError(
                f"CollisionDetector.contact_link: unknown link {contact_link!r}; expected one of "
                f"{self.arm.link_names}."
            )
        self.contact_link = contact_link
        point = np.asarray(contact_point, dtype=float)
        if point.shape != (3,) or not np.all(np.isfinite(point)):
            raise ParameterError(
                f"CollisionDetector.contact_point [m]: expected 3 finite numbers (link frame), got "
                f"{contact_point!r}."
            )
        self.contact_point = point
        if fault_ratio is not None:
            fault_ratio = float(fault_ratio)
            if not np.isfinite(fault_ratio) or fault_ratio <= 0:
                raise ParameterError(
                    f"CollisionDetector.fault_ratio: expected a number > 0 or None, got {fault_ratio!r}."
                )
        self.fault_ratio = fault_ratio
        self._rec = _EventRecorder(self.joint_links, self.logic.release)
        self._k: int | None = None
        self._out: dict = {}

    def __repr__(self) -> str:
        return (
            f"CollisionDetector({self.observer!r}, thresholds={self.logic.thresholds.tolist()}, "
            f"release={self.logic.release.tolist()}, contact_link={self.contact_link!r}, name={self.name!r})"
        )

    @property
    def events(self) -> list[CollisionEvent]:
        """The collisions detected so far (the last one open if still in contact)."""
        return self._rec.events()

    def reset(self, step: StepData) -> None:
        """Reset the momentum observer (harmless if the loop also does) and the events."""
        self.observer.reset(step)
        self.logic.reset()
        self._rec = _EventRecorder(self.joint_links, self.logic.release)
        n = self.arm.nv
        names = ["r", ("collision", ()), "joints_over", ("isolated_joint", ())]
        names.append(("isolated_link_index", ()))  # the former name of isolated_joint
        if self.contact_link is not None:
            names += [("F_hat", (3,)), ("cond", ())]
        if self.fault_ratio is not None:
            names.append("fault")
        self._names = names
        ratio = 0.0 if self.fault_ratio is None else self.fault_ratio
        head = [ratio, float(self.contact_link is not None), 0.0]
        self._par = np.concatenate([head, self.logic.thresholds, self.logic.release])
        self._width = output_width(names, n)
        self._out = {}
        self._k = step.k - 1

    def update(self, step: StepData) -> Mapping[str, np.ndarray]:
        """Detection, isolation, identification at t_k (:func:`detector_outputs_into`)."""
        r = as_float(self.observer.update(step)["r"])
        m = step.meas
        tau = as_float(m.tau_j if m.tau_j is not None else step.tau_m_prev)
        flat = np.empty(self._width)
        detector_outputs_into(r, tau, self._par, self.logic._logic, flat)
        out = observer_outputs(self._names, flat)
        self._k = step.k
        if self.contact_link is not None and out["collision"]:
            F, cond = identify_force(self.arm, m.q, self.contact_link, self.contact_point, r)
            out["F_hat"], out["cond"] = F, np.array(cond)
        self._record(step.t, out)
        self._out = out
        return out

    def _record(self, t: float, out) -> None:
        """Feed one sample's outputs to the event recorder."""
        in_contact = bool(out["collision"])
        F = out["F_hat"] if self.contact_link is not None and in_contact else None
        cond = float(out["cond"]) if F is not None else None
        fault = out["fault"] > 0.5 if self.fault_ratio is not None else None
        iso = int(out["isolated_joint"])
        self._rec.record(t, in_contact, out["joints_over"] > 0.5, iso, out["r"], F, cond, fault)

    # ------------------------------------------------------------------ compiled loop
    def compiled_spec(self):
        """(kernel, par, st, output names) for the compiled loop (:mod:`fjr_pin.loop.fast`).

        The kernel runs its own copy of the momentum observer's state (so the
        detector works with or without the observer in the loop's list); F̂ and cond
        are filled in after the run (:meth:`compiled_finish`). None when the momentum
        observer declines or is not a :class:`~observers.momentum.MomentumObserver`.
        """
        spec = getattr(self.observer, "compiled_spec", lambda: None)()
        if spec is None or self._k is None or spec[0] is not momentum_kernel:
            return None
        mo_par, mo_st = spec[1], spec[2]
        n = self.arm.nv
        par = self._par.copy()
        par[2] = mo_st.size
        par = np.concatenate([par, mo_par])
        mo_out = np.concatenate([self.observer.last_output.get(key, np.zeros(n))
                                 for key in ("r", "p", "p_hat")])  # fmt: skip
        st = np.concatenate([self.logic._logic, mo_st, mo_out])
        return CompiledSpec(collision_kernel, par, st, tuple(self._names), coriolis=spec.coriolis)

    def compiled_sync(self, st, out, k) -> None:
        """Take the state back from a compiled run that ended at step k (the momentum
        observer's too: it may not have been in the loop's list)."""
        n = self.arm.nv
        a_logic, a_st, a_out, size = detector_state_layout(n, st.size - 2 - 3 * n)
        self.logic._logic[:] = st[a_logic:a_st]
        self.observer.compiled_sync(st[a_st:a_out].copy(), st[a_out:size].copy(), k)
        self._k = k
        self._out = observer_outputs(self._names, out)

    def _identify_rows(self, q_rows, r_rows) -> tuple[np.ndarray, np.ndarray]:
        """(F̂ (m, 3) [N], cond (m,)) at m samples: what :meth:`update` computes one at a
        time (:func:`identify_force`), with one compiled pass for the m Jacobians and
        one for the m least-squares problems."""
        jac = point_jacobian(self.arm, self.contact_link, self.contact_point)
        m = q_rows.shape[0]
        J = jac.rows(q_rows)
        F, cond = np.empty((m, 3)), np.empty(m)
        identify_rows_into(J, np.ascontiguousarray(r_rows, dtype=float), F, cond)
        return F, cond

    def compiled_finish(self, signals, t, name: str, k: int) -> None:
        """After a compiled run: F̂ and cond at the in-contact samples (at the measured
        q, as :meth:`update` does), then the events, from the recorded outputs."""
        pre = name + "."
        collision = signals[pre + "collision"][: k + 1]
        if self.contact_link is not None:
            q = signals["meas.q"] if "meas.q" in signals else signals["q"]
            rows = np.flatnonzero(collision > 0.5)
            F, cond = self._identify_rows(q[rows], signals[pre + "r"][rows])
            signals[pre + "F_hat"][rows] = F
            signals[pre + "cond"][rows] = cond
        ident = self.contact_link is not None
        self._rec.record_rows(
            t[: k + 1], collision > 0.5, signals[pre + "joints_over"][: k + 1] > 0.5,
            signals[pre + "isolated_joint"][: k + 1].astype(np.int64), signals[pre + "r"][: k + 1],
            signals[pre + "F_hat"][: k + 1] if ident else None,
            signals[pre + "cond"][: k + 1] if ident else None,
            signals[pre + "fault"][: k + 1] > 0.5 if self.fault_ratio is not None else None,
        )  # fmt: skip
        if self.contact_link is not None and collision[k] > 0.5:
            self._out["F_hat"] = np.array(signals[pre + "F_hat"][k])
            self._out["cond"] = np.array(signals[pre + "cond"][k])


def output_layout_names(names) -> list[str]:
    """The output names of a compiled-observer names list (shapes dropped)."""
    return [name for name, _, _ in output_layout(names, 0)]


def detect_collisions(
    result,
    thresholds,
    residual: str = "mo.r",
    release=None,
    arm: RobotArm | None = None,
    contact_link: str | None = None,
    contact_point=(0.0, 0.0, 0.0),
) -> list[CollisionEvent]:
    """Offline detection/isolation (and identification) on a recorded residual.

    Parameters
    ----------
    result : SimResult
        A run that recorded the residual signal ``residual`` (shape (N, nv)).
    thresholds, release :
        As in :class:`CollisionDetector` [N·m].
    residual : str
        Name of the residual signal, e.g. ``"mo.r"``.
    arm : RobotArm, optional
        For link names and, with ``contact_link``, identification at ``result.q``.
    contact_link, contact_point :
        Known contact point (see :class:`CollisionDetector`).
    """
    if residual not in result:
        raise ParameterError(
            f"detect_collisions: the result has no signal {residual!r}; available: {sorted(result.keys())}. "
            "Fix: run simulate with a MomentumObserver and pass its '<name>.r'."
        )
    R = np.asarray(result[residual], dtype=float)
    if R.ndim != 2:
        raise ParameterError(
            f"detect_collisions: {residual!r} must have shape (N, nv), got {R.shape}."
        )
    n = R.shape[1]
    if arm is not None and arm.nv != n:
        raise ParameterError(
            f"detect_collisions: arm has nv = {arm.nv} but {residual!r} has {n} columns."
        )
    if contact_link is not None:
        if arm is None:
            raise ParameterError("detect_collisions: identification (contact_link) needs the arm.")
        if contact_link not in arm.link_names:
            raise ParameterError(
                f"detect_collisions: unknown contact_link {contact_link!r}; expected one of {arm.link_names}."
            )
    logic = ThresholdLogic(thresholds, release, n)
    links = joint_links(arm) if arm is not None else [f"joint {i}" for i in range(n)]
    rec = _EventRecorder(links, logic.release)
    for k, t in enumerate(result.t):
        in_contact, over, iso = logic.step(R[k])
        F = cond = None
        if in_contact and contact_link is not None:
            F, cond = identify_force(arm, result.q[k], contact_link, contact_point, R[k])
        rec.record(float(t), in_contact, over, iso, R[k], F, cond)
    return rec.events()
