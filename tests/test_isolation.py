"""Isolation that agrees with itself (issues 20, 21), on every link of every arm.

The residual of a contact is built from theory, not simulated: a force F at the far
point of link k gives τ_ext = J_cᵀ F (zero beyond joint k), and the momentum residual
is its first-order response r = K_O/(s + K_O) τ_ext plus sensor noise. F is chosen so
that the moment about the link's own joint k is *small* — 0.7 × the detection
threshold, above the contact (lower) threshold — while a proximal joint crosses the
detection threshold; after the release a transient on the last joint crosses its
threshold (what the README's collision example showed). The isolated joint must be k,
the event's ``joints`` must end at k, and ``link`` must be link k.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import fjr_pin as fp
import observers as ob
from observers.offline import link_far_point

K_O, DT = 50.0, 1e-3
UPPER, LOWER = 1.0, 0.5
T_ON, T_OFF, T_END = 0.05, 0.35, 0.5


def _force(J: np.ndarray, k: int) -> np.ndarray:
    """F with J[:, k]·F = 0.7 UPPER (small moment about joint k) and max over the
    proximal joints |J[:, i]·F| = 3 UPPER."""
    jk = J[:, k]
    v = jk / (jk @ jk)  # J[:, k]·v = 1
    if k == 0:
        return 1.5 * UPPER * v  # nothing proximal: the link's own joint must detect
    P = np.eye(3) - np.outer(jk, jk) / (jk @ jk)  # directions with no moment about k
    cands = [P @ J[:, i] for i in range(k)]
    i = int(np.argmax([np.linalg.norm(c) for c in cands]))
    u = cands[i]
    if np.linalg.norm(u) < 1e-9:
        return None
    u = u / abs(J[:, :k].T @ u).max()
    return 3.0 * UPPER * u + 0.7 * UPPER * v


def _residual(tau: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(T_END / DT) + 1) * DT
    a = np.exp(-K_O * DT)
    R = np.zeros((t.size, n))
    for i in range(1, t.size):  # the residual's exact discrete first-order response
        on = T_ON <= t[i] < T_OFF
        R[i] = a * R[i - 1] + (1 - a) * (tau if on else 0.0)
    R += np.random.default_rng(seed).normal(0.0, 0.02, R.shape)
    rel = np.flatnonzero(t >= T_OFF)[:3] + 5
    R[rel, n - 1] += 1.2 * UPPER  # a release transient on the last joint, over its threshold
    return t, R


def _off_axis_jacobian(arm, q, link, k):
    """J_c at a point of the link 5 cm off its far point, the offset that gives joint k
    the largest lever (a contact on the link's surface, not on the joint's axis)."""
    far = link_far_point(arm, link)
    cands = [np.asarray(arm.point_jacobian(q, link, far + d))[:3] for d in 0.05 * np.eye(3)]
    return max(cands, key=lambda J: np.linalg.norm(J[:, k]))


def _q(arm, rng):
    lo, hi = np.asarray(arm.lower_limits), np.asarray(arm.upper_limits)
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    return lo + (hi - lo) * rng.uniform(0.3, 0.7, size=lo.shape)


def _user_urdf() -> str:
    """A 5-joint arm a user might write: no meshes, offsets off every axis, one joint
    on an unaligned axis, link masses and inertias of its own."""
    axes = ["0 0 1", "0 1 0", "0 0.6 0.8", "1 0 0", "0 1 0"]
    links, joints = ['<link name="base"/>'], []
    for i, axis in enumerate(axes):
        links.append(
            f'<link name="l{i + 1}"><inertial><origin xyz="0.03 0.01 {0.12 + 0.02 * i}"/>'
            f'<mass value="{2.0 - 0.3 * i}"/><inertia ixx="0.02" iyy="0.018" izz="0.012" '
            'ixy="0.001" ixz="0" iyz="0"/></inertial></link>'
        )
        parent = "base" if i == 0 else f"l{i}"
        joints.append(
            f'<joint name="j{i + 1}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i + 1}"/><origin xyz="0.05 0.02 {0.0 if i == 0 else 0.25}"/>'
            f'<axis xyz="{axis}"/><limit lower="-2.5" upper="2.5" effort="50" velocity="2"/></joint>'
        )
    return f'<robot name="user_arm">{"".join(links)}{"".join(joints)}</robot>'


ARMS = [*fp.available_robots(), _user_urdf()]
ARM_IDS = [*fp.available_robots(), "user_urdf"]


@pytest.mark.parametrize("name", ARMS, ids=ARM_IDS)
def test_every_link_isolated_when_its_own_joint_sees_a_small_moment(name):
    arm = fp.RobotArm.load(name)
    rng = np.random.default_rng(7)
    q = _q(arm, rng)
    links = ob.joint_links(arm)
    tested = 0
    for k, link in enumerate(links):
        J = _off_axis_jacobian(arm, q, link, k)
        if np.linalg.norm(J[:, k]) < 1e-6:
            continue  # the far point is on joint k's axis: no moment, nothing to see
        F = _force(J, k)
        if F is None:
            continue
        tau = J.T @ F
        assert np.allclose(tau[k + 1 :], 0.0, atol=1e-9)  # theory: nothing beyond k
        t, R = _residual(tau, arm.nv, seed=k)
        res = fp.SimResult(t=t, signals={"mo.r": R, "q": np.tile(q, (t.size, 1))})
        events = ob.detect_collisions(res, UPPER, "mo.r", release=LOWER, arm=arm)
        assert events, f"{name} {link}: not detected"
        ev = events[0]
        assert ev.isolated_joint == k, f"{name} {link}: isolated joint {ev.isolated_joint}"
        assert ev.link == link and max(ev.joints) == k, (name, link, ev.joints)
        tested += 1
    assert tested >= max(1, arm.nv - 2), f"{name}: only {tested} links could be tested"


@pytest.mark.slow
def test_the_readme_collision_example_isolates_panda_link5():
    """`fjr-pin run collision --link panda_link5 --force 10,-15,20` (issue 21): joint 7's
    residual crosses its noise-floor threshold when the contact ends; the onset window
    keeps the isolation on panda_link5."""
    from sims import collision

    out = collision.run(link="panda_link5", force=(10.0, -15.0, 20.0))
    assert out.metrics["isolated_link"] == "panda_link5"
    assert out.metrics["isolated_correctly"] is True


def test_truncated_force_estimate_never_blows_up(planar_2r):
    """Stretched out (q2 ~ 0) the planar 2R arm's contact Jacobian is nearly rank 1: the
    plain least squares divides noise by a tiny singular value, the truncated SVD drops
    that direction (|F̂| <= |r| / (σ_max / COND_LIMIT)) and says so by its rank."""
    from observers.collision import COND_LIMIT

    q = np.array([0.3, 1e-5])
    r = np.array([0.0, 0.0]) + np.array([1e-3, -2e-3])  # noise only
    F_plain, cond = ob.identify_force(planar_2r, q, "link2", link_far_point(planar_2r, "link2"), r)
    F, cond2, rank = ob.identify_force_truncated(
        planar_2r, q, "link2", link_far_point(planar_2r, "link2"), r
    )
    assert cond == cond2 == np.inf  # planar: rank <= 2 of 3
    J = np.asarray(planar_2r.point_jacobian(q, "link2", link_far_point(planar_2r, "link2")))[:3]
    s = np.linalg.svd(J, compute_uv=False)
    assert s[1] < s[0] / COND_LIMIT  # the stretched-out direction is dropped
    assert rank == 1 and np.linalg.norm(F) <= np.linalg.norm(r) / (s[0] / COND_LIMIT)
    assert np.linalg.norm(F_plain) > 100 * np.linalg.norm(F)
    # well conditioned (q2 = 1.2): the same as the plain least squares
    q = np.array([0.3, 1.2])
    point = link_far_point(planar_2r, "link2")
    J = np.asarray(planar_2r.point_jacobian(q, "link2", point))[:3]
    r = J.T @ np.array([3.0, -4.0, 0.0])
    F, _, rank = ob.identify_force_truncated(planar_2r, q, "link2", point, r)
    assert rank == 2
    np.testing.assert_allclose(F, ob.identify_force(planar_2r, q, "link2", point, r)[0], atol=1e-9)
    np.testing.assert_allclose(J.T @ F, r, atol=1e-9)


def _step_residual(tau, t, t_on, t_off, noise, seed):
    """The exact discrete first-order response of a force held on [t_on, t_off), plus
    white noise of std ``noise`` on every joint [N·m]."""
    a = np.exp(-K_O * DT)
    R = np.zeros((t.size, len(tau(t_on))))
    for i in range(1, t.size):
        on = t_on <= t[i - 1] < t_off
        R[i] = a * R[i - 1] + (1 - a) * (tau(t[i - 1]) if on else 0.0)
    return R + np.random.default_rng(seed).normal(0.0, noise, R.shape)


@pytest.mark.parametrize("seed", range(5))
def test_the_onset_window_lasts_until_the_release_not_until_noise_or_motion(seed):
    """A contact held 0.3 s whose torque sags by 40 % as the arm moves (J_cᵀF varies,
    over 0.3 s), seen through sensor noise of a tenth of the detection level: the
    window ends at the release (its e^{-K_O t} decay reaches DECAY within
    -ln(DECAY)/K_O = 4.5 ms, the smoothing adds at most half its width), never before
    it — with ‖r‖ compared sample by sample against its maximum since detection, the
    noise ended windows after a sample or two and the sag after 0.1 s."""
    from observers.collision import DECAY, SMOOTHING_S, onset_end

    t = np.arange(int(0.6 / DT) + 1) * DT
    t_on, t_off = 0.1, 0.4
    base = np.array([1.0, -0.6, 0.3, 0.05])

    def tau(s):
        return base * (1.0 - 0.4 * (s - t_on) / (t_off - t_on))

    R = _step_residual(tau, t, t_on, t_off, noise=0.1 * 0.3, seed=seed)
    k0 = int(np.flatnonzero(np.abs(R[:, 0]) > 0.3)[0])  # detection on joint 0 at 0.3
    e = onset_end(t[k0:], R[k0:])
    t_end = t[k0 + e]
    decay = -np.log(DECAY) / K_O
    assert t_off <= t_end <= t_off + decay + SMOOTHING_S / 2 + 2 * DT, (t_end, t_off)


def _onset_end_numpy(t, r, onset=None):
    """onset_end as numpy expressions (the implementation before it was compiled): the
    independent reference of the compiled pass."""
    from numpy.lib.stride_tricks import sliding_window_view

    from observers.collision import DECAY, RELEASE_S, SMOOTHING_S

    t = np.asarray(t, dtype=float)
    if t.size == 0:
        return 0
    within = t.size if onset is None else int(np.searchsorted(t, t[0] + onset, side="right"))
    r = np.asarray(r, dtype=float)[: max(within, 1)]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    width = (lambda s: max(1, int(round(s / dt)))) if dt > 0 else (lambda s: 1)
    w0, n = width(SMOOTHING_S), r.shape[0]
    c = np.concatenate([np.zeros((1, *r.shape[1:])), np.cumsum(r, axis=0)])
    k = np.arange(n)
    lo, hi = np.maximum(0, k - w0 // 2), np.minimum(n, k + w0 // 2 + 1)
    sm = (c[hi] - c[lo]) / (hi - lo)[:, None]
    norm = np.linalg.norm(sm, axis=1)
    w = width(RELEASE_S)
    padded = np.r_[np.full(w - 1, -1.0), norm]
    ref = np.arange(norm.size) - (w - 1) + sliding_window_view(padded, w).argmax(axis=1)
    big = norm[ref]
    along = np.einsum("ij,ij->i", sm, sm[ref]) / np.where(big > 0, big, 1.0)
    decayed = np.flatnonzero(along < DECAY * big)
    return max(1, int(decayed[0]) if decayed.size else norm.size)


@settings(max_examples=300, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 9),
    dt=st.sampled_from([1e-4, 5e-4, 1e-3, 2e-3, 4e-3]),
    onset=st.sampled_from([None, 0.02, 0.1]),
    hold=st.floats(0.0, 0.5),
    noise=st.floats(0.0, 0.5),
)
def test_onset_end_is_the_numpy_definition(seed, n, dt, onset, hold, noise):
    """The compiled onset_end gives the window of the numpy expressions it replaced, on
    events of every shape (a rise, a held torque that sags or grows, a release, sensor
    noise up to half the torque, 1 to 9 joints, several sampling periods and caps)."""
    from observers.collision import onset_end

    rng = np.random.default_rng(seed)
    m = int(rng.integers(1, 400))
    t = np.arange(m) * dt
    shape = np.minimum(1.0, t / max(hold * 0.2, dt)) * (1.0 + rng.uniform(-0.5, 0.5) * t)
    shape[t > hold] *= np.exp(-50.0 * (t[t > hold] - hold))
    r = shape[:, None] * rng.normal(0, 1, n) + noise * rng.normal(0, 1, (m, n))
    assert onset_end(t, r, onset) == _onset_end_numpy(t, r, onset)


def test_a_sustained_small_distal_torque_counts_a_ringing_one_does_not():
    """Over the window, the contact's own joint k carries 1 % of the proximal residual
    but keeps its sign (a held force's small lever): in contact. A joint beyond k
    rings around zero at the same 1 % (the springs' load-proportional error): not in
    contact, though both cross their (small) thresholds."""
    from observers.collision import ISOLATION_RATIO, contact_joints

    t = np.arange(200) * DT
    r = np.zeros((t.size, 4))
    r[:, 0] = 2.0
    r[:, 2] = 0.02 * (1 + 0.2 * np.sin(2 * np.pi * 5 * t))  # 1 %, one sign
    r[:, 3] = 0.02 * np.sin(2 * np.pi * 40 * t)  # 1 %, ringing
    assert 0.02 / 2.0 < ISOLATION_RATIO  # both under the ratio: the sign decides
    over = np.abs(r) > np.array([0.5, 0.5, 0.01, 0.01])
    assert list(contact_joints(over, r)) == [0, 2]


def test_a_joint_whose_model_error_sits_at_its_threshold_is_not_in_contact():
    """A force on link 1 (τ_ext on joint 0 only). Joint 1's residual carries a slowly
    varying model error that reaches 1.1 × its lower threshold during the event — as it
    did before it: the contact did not move it, so it is not in contact and the event
    isolates link 1 (with the plain lower-threshold rule it isolated link 2). Joint 2,
    pushed by a contact from 0 to 1.2 × its lower threshold, would count."""
    t = np.arange(int(1.0 / DT) + 1) * DT
    upper, lower = np.array([1.0, 0.3, 0.3]), np.array([0.6, 0.2, 0.2])
    R = _step_residual(lambda s: np.array([2.0, 0.0, 0.0]), t, 0.5, 0.8, noise=0.005, seed=3)
    R[:, 1] += 0.22 * (1 + 0.05 * np.sin(2 * np.pi * 0.5 * t))  # model error near `lower`
    res = fp.SimResult(t=t, signals={"mo.r": R, "q": np.zeros((t.size, 3))})
    ev = ob.detect_collisions(res, upper, "mo.r", release=lower)
    ev = [e for e in ev if e.t_detect >= 0.5]
    assert ev and ev[0].joints == (0,) and ev[0].isolated_joint == 0
    R2 = R.copy()
    R2[:, 2] += _step_residual(lambda s: np.array([0.0, 0.0, 0.24]), t, 0.5, 0.8, 0.0, 0)[:, 2]
    res2 = fp.SimResult(t=t, signals={"mo.r": R2, "q": np.zeros((t.size, 3))})
    ev2 = [e for e in ob.detect_collisions(res2, upper, "mo.r", release=lower) if e.t_detect >= 0.5]
    assert ev2 and ev2[0].isolated_joint == 2 and 1 not in ev2[0].joints


@pytest.mark.parametrize("name", ARMS, ids=ARM_IDS)
def test_the_force_point_of_every_link_has_a_lever_about_its_joint(name):
    """link_far_point (where F̂ is estimated without a known contact point) must not lie
    on the link's own joint axis: there a force exerts no torque on that joint and F̂
    = (J_cᵀ)⁺ r divides by the lever. The lever is read off Pinocchio's point Jacobian
    (|∂v/∂q̇_k| = distance from the axis, for a revolute joint k): at least 2 cm on
    every link of every arm, and no shorter than the link's centre of mass gives."""
    arm = fp.RobotArm.load(name)
    q = arm.home()
    for k, link in enumerate(ob.joint_links(arm)):
        jid = int(arm.model.frames[arm.link_frame_id(link)].parentJoint)
        if arm.model.joints[jid].shortname().startswith("JointModelP"):
            continue  # prismatic (a gripper finger): no axis to keep off
        lever = np.linalg.norm(
            np.asarray(arm.point_jacobian(q, link, link_far_point(arm, link)))[:3, k]
        )
        frame = arm.model.frames[arm.link_frame_id(link)]
        c = frame.placement.actInv(np.asarray(arm.model.inertias[jid].lever))
        lever_com = np.linalg.norm(np.asarray(arm.point_jacobian(q, link, c))[:3, k])
        assert lever >= 0.02, (name, link, lever)
        assert lever >= lever_com - 1e-12, (name, link, lever, lever_com)


def test_a_decay_that_hovers_at_the_threshold_is_one_event_a_later_push_another():
    """A contact's residual decays through its threshold in sensor noise: it dips under
    and back over for a few ms (re-triggers) — one contact, one event (MERGE_S); a push
    0.2 s later is a second event. The per-sample flag still drops at each dip."""
    from observers.collision import MERGE_S

    t = np.arange(int(0.8 / DT) + 1) * DT
    R = _step_residual(lambda s: np.array([2.0]), t, 0.1, 0.3, noise=0.0, seed=0)
    R += _step_residual(lambda s: np.array([2.0]), t, 0.5, 0.6, noise=0.0, seed=0)
    k_dip = np.flatnonzero((t > 0.3) & (np.abs(R[:, 0]) < 0.5))[0]  # first under 0.5
    R[k_dip : k_dip + 3, 0] = 0.3  # chatter: under the threshold for 3 ms ...
    R[k_dip + 3 : k_dip + 6, 0] = 0.7  # ... and back over it
    res = fp.SimResult(t=t, signals={"mo.r": R, "q": np.zeros((t.size, 1))})
    events = ob.detect_collisions(res, 0.5, "mo.r")
    assert len(events) == 2, [(e.t_detect, e.t_release) for e in events]
    first, second = events
    assert first.t_detect == pytest.approx(
        0.1 + DT * np.ceil(np.log(4 / 3) / (K_O * DT)), abs=1.5 * DT
    )
    assert first.t_release > t[k_dip + 5] and second.t_detect > 0.5
    assert 0.5 - first.t_release > MERGE_S
