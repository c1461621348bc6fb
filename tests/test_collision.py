"""Collision detection, isolation and identification (report sec. V) on the panda FJR.

Theory: for a force F held from t0 at a point of link k, τ_ext = J_cᵀ F has zeros
beyond joint k (the link does not move with the later joints), and the residual is
r_i(t) ≈ (1 − e^{−K_O (t − t0)}) τ_ext,i (eq. 38). So joint i crosses a threshold c_i at
t0 − ln(1 − c_i/|τ_ext,i|)/K_O, the detection happens at the first such crossing,
the isolated link is link k, and F = (J_cᵀ)⁺ r once r has settled (rank-3 J_c).
"""

from __future__ import annotations

import numpy as np
import pytest

import fjr_pin as f
from fjr_pin.errors import ParameterError
from observers.collision import CollisionDetector, detect_collisions, identify_force, joint_links
from observers.momentum import MomentumObserver

DT = 1e-3
KO = 50.0
Q0 = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
FORCE = np.array([10.0, -15.0, 20.0])  # [N], world axes
# [m] in the link frame, off every joint axis: at Q0 the last joint of each link 2-7
# feels >= 0.8 N·m of FORCE (a torque under the threshold there would isolate the
# contact one link too early, the method's limit), and cond(J_c) <= 4.2 for links 4-7.
POINT = (0.0, 0.08, 0.05)
T0 = 0.1
THRESH = 0.3  # [N·m]


@pytest.fixture(scope="module")
def flex_panda(panda):
    return f.FlexibleJointPlant(panda, f.FlexibleJoints(1e4, 0.5, 0.0))


def _run(panda, plant, link, t_final=0.35, t_end=np.inf, **kw):
    mo = MomentumObserver(panda, DT, KO)
    cd = CollisionDetector(mo, THRESH, contact_link=link, contact_point=POINT, **kw)
    load = f.PointForce(link, FORCE, POINT, t_start=T0, t_end=t_end)
    res = f.simulate(
        plant, f.MotorPD(300.0, 30.0, Q0), t_final, q0=Q0, observers=[cd], loads=[load]
    )
    return res, cd


@pytest.mark.parametrize("k", [2, 3, 4, 5, 6, 7])
def test_force_on_link_k_is_detected_and_isolated(panda, flex_panda, k):
    link = f"panda_link{k}"
    res, cd = _run(panda, flex_panda, link)
    r = res["cd.r"]
    before = res.t < T0
    # No false alarm before contact (the exact model at rest gives r at round-off).
    assert np.all(res["cd.collision"][before] == 0.0)
    assert np.abs(r[before]).max() < 1e-12
    # Link k is moved by joint index k − 1; the joints after it (indices >= k) feel
    # nothing: J_c has zero columns there, and so has the residual.
    assert np.all(res.tau_ext[:, k:] == 0.0)
    # Only the O(h) error of the euler form remains there: it holds the JTS sample
    # τ_j,k over the step, where the (default, second-order) implicit plant, like the
    # continuous one, is driven by the step's mean, (τ_j,k + τ_j,k+1)/2 with D = 0: a lag
    # of h/2, so |r_i| <= max |τ_j,k+1 − τ_j,k|/2 (the LPF has unit gain), plus the
    # rectangle rule on Cᵀq̇ − g (<= 1.5e-4 N·m, measured with the semi-implicit plant,
    # which uses the sample itself: there it was <= 1.5e-4 N·m in all). Measured
    # 5e-3-4.7e-2 N·m (links 2-7), vs contact torques of 1-9 N·m: a quarter of the
    # threshold at most, so the isolation holds (checked below).
    lag = 0.5 * np.abs(np.diff(res.tau_j[:, k:], axis=0)).max(initial=0.0)
    assert np.abs(r[:, k:]).max(initial=0.0) <= lag + 1e-3
    assert np.abs(r[:, k:]).max(initial=0.0) < 0.25 * THRESH
    # One event, on the right link, still open at the end.
    (ev,) = cd.events
    assert ev.link == link and ev.isolated_joint == k - 1
    assert joint_links(panda)[ev.isolated_joint] == link
    assert ev.t_release is None
    # Detection time = the predicted first threshold crossing, within one sample.
    te = res.tau_ext[int(round(T0 / DT)) + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cross = np.where(np.abs(te) > THRESH, -np.log1p(-THRESH / np.abs(te)) / KO, np.inf)
    predicted = T0 + cross.min()
    assert abs(ev.t_detect - predicted) <= 1.5 * DT
    assert ev.t_detect - T0 < 0.02  # within 20 ms (measured 1-5 ms)
    assert set(ev.joints) == set(np.flatnonzero(np.abs(te) > THRESH))
    # Per-step outputs agree with the event.
    after = res.t >= ev.t_detect
    assert np.all(res["cd.collision"][after] == 1.0)
    assert np.all(res["cd.isolated_joint"][after][-1] == ev.isolated_joint)
    assert np.array_equal(res["cd.isolated_link_index"], res["cd.isolated_joint"])  # old name
    np.testing.assert_array_equal(ev.peak_residual, np.abs(r[after]).max(axis=0))


@pytest.mark.parametrize("k", [4, 5, 6, 7])
def test_force_is_identified_where_the_jacobian_allows(panda, flex_panda, k):
    link = f"panda_link{k}"
    res, cd = _run(panda, flex_panda, link)
    (ev,) = cd.events
    J = panda.point_jacobian(res.q[-1], link, POINT)
    s = np.linalg.svd(J, compute_uv=False)
    assert np.isclose(ev.cond, s[0] / s[-1]) and ev.cond < 10  # measured 2.7-4.2
    # After 5/K_O = 0.1 s of contact the residual has settled to 0.7 % (measured error
    # of F̂ <= 0.3 %).
    assert np.linalg.norm(ev.F_hat - FORCE) < 0.05 * np.linalg.norm(FORCE)
    np.testing.assert_allclose(res["cd.F_hat"][-1], ev.F_hat)
    assert np.all(res["cd.F_hat"][res.t < T0] == 0.0)


def test_rank_deficient_contact_jacobian_is_reported(panda):
    """A point of link 2 moves with joints 1-2 only: rank 2, cond = inf, minimum-norm F̂."""
    F, cond = identify_force(panda, Q0, "panda_link2", POINT, np.r_[1.0, 2.0, np.zeros(5)])
    assert cond == np.inf and np.all(np.isfinite(F))


def test_release_and_hysteresis(panda, flex_panda):
    """Force 0.1-0.2 s: release when every |r_i| < release_i, predicted from the decay."""
    t_end = 0.2
    release = 0.1
    res, cd = _run(panda, flex_panda, "panda_link7", t_final=0.35, t_end=t_end, release=release)
    (ev,) = cd.events
    # After the force goes, r_i ≈ r_i(t_end) e^{−K_O (t − t_end)}: last joint to fall below
    # the release threshold decides.
    r_end = np.abs(res["cd.r"][int(round(t_end / DT))])
    predicted = t_end + np.max(np.log(r_end / release)) / KO
    assert abs(ev.t_release - predicted) <= 2 * DT
    res2, cd2 = _run(panda, flex_panda, "panda_link7", t_final=0.35, t_end=t_end)  # no hysteresis
    (ev2,) = cd2.events
    predicted2 = t_end + np.max(np.log(r_end / THRESH)) / KO
    assert abs(ev2.t_release - predicted2) <= 2 * DT
    assert ev2.t_release < ev.t_release
    assert np.all(res["cd.collision"][res.t >= ev.t_release] == 0.0)


def test_hysteresis_keeps_one_event_through_a_dip():
    """A torque that dips between the release and detection thresholds: one event, not two."""
    arm = f.RobotArm.from_name("pendulum_1dof")
    plant = f.FlexibleJointPlant(arm, f.FlexibleJoints(500.0, 0.05))

    def torque(t):
        return 1.0 if t < 0.3 or t >= 0.5 else 0.35

    load = f.JointTorque(torque, t_start=0.1, t_end=0.7)
    outs = {}
    for name, rel in (("hyst", 0.2), ("plain", None)):
        mo = MomentumObserver(arm, DT, KO, discretization="matched")
        cd = CollisionDetector(mo, 0.5, release=rel, name=name)
        f.simulate(plant, f.MotorPD(20.0, 2.0, [0.0]), 1.0, q0=[0.0], observers=[cd], loads=[load])
        outs[name] = cd.events
    assert len(outs["hyst"]) == 1 and len(outs["plain"]) == 2
    # Without hysteresis the first event ends when r = e^{−K_O (t−0.3)}·(1 − …) + 0.35(…) < 0.5.
    assert 0.3 < outs["plain"][0].t_release < 0.35 and outs["plain"][1].t_detect > 0.5


def test_detector_and_observer_in_the_same_loop_in_any_order(panda, flex_panda):
    """The wrapped observer processes each sample once, whoever calls it first."""
    load = f.PointForce("panda_link5", FORCE, POINT, t_start=T0)
    results = []
    for order in ("mo-first", "cd-first", "cd-only"):
        mo = MomentumObserver(panda, DT, KO)
        cd = CollisionDetector(mo, THRESH)
        obs = {"mo-first": [mo, cd], "cd-first": [cd, mo], "cd-only": [cd]}[order]
        res = f.simulate(
            flex_panda, f.MotorPD(300.0, 30.0, Q0), 0.2, q0=Q0, observers=obs, loads=[load]
        )
        results.append(res["cd.r"])
        if order != "cd-only":
            np.testing.assert_array_equal(res["mo.r"], res["cd.r"])
    np.testing.assert_array_equal(results[0], results[1])
    np.testing.assert_array_equal(results[0], results[2])


def test_offline_detection_matches_online(panda, flex_panda):
    res, cd = _run(panda, flex_panda, "panda_link6", t_end=0.2, release=0.1)
    offline = detect_collisions(
        res,
        THRESH,
        residual="cd.r",
        release=0.1,
        arm=panda,
        contact_link="panda_link6",
        contact_point=POINT,
    )
    assert len(offline) == len(cd.events) == 1
    a, b = offline[0], cd.events[0]
    assert (a.t_detect, a.t_release, a.joints, a.link) == (
        b.t_detect,
        b.t_release,
        b.joints,
        b.link,
    )
    np.testing.assert_allclose(a.F_hat, b.F_hat)


def test_fault_flag_follows_eq_40():
    """fault_i = |r_i| > ratio·|τ_j,i| and over threshold: a torque the JTS does not see."""
    arm = f.RobotArm.from_name("pendulum_1dof")
    plant = f.FlexibleJointPlant(arm, f.FlexibleJoints(500.0, 0.05))
    mo = MomentumObserver(arm, DT, KO, discretization="matched")
    cd = CollisionDetector(mo, 0.2, fault_ratio=2.0)
    # Hanging pendulum (τ_j ≈ 0); the external torque is resisted by the PD through the
    # spring, so τ_j grows only as the link deflects: early on |r| >> |τ_j|.
    res = f.simulate(
        plant,
        f.MotorPD(20.0, 2.0, [0.0]),
        0.3,
        q0=[0.0],
        observers=[cd],
        loads=[f.JointTorque(1.0, t_start=0.1)],
    )
    r, tj = res["cd.r"][:, 0], res.tau_j[:, 0]
    expected = (np.abs(r) > 2.0 * np.abs(tj)) & (np.abs(r) > 0.2)
    np.testing.assert_array_equal(res["cd.fault"][:, 0] == 1.0, expected)
    assert expected.any() and cd.events[0].fault_joints == (0,)


def test_bad_construction(panda):
    mo = MomentumObserver(panda, DT, KO)
    with pytest.raises(ParameterError, match="gain"):
        CollisionDetector(MomentumObserver(panda, DT, 0.0), 1.0)
    with pytest.raises(ParameterError, match="thresholds"):
        CollisionDetector(mo, [1.0, 2.0, 3.0])
    with pytest.raises(ParameterError, match="thresholds"):
        CollisionDetector(mo, 0.0)
    with pytest.raises(ParameterError, match="release"):
        CollisionDetector(mo, 1.0, release=2.0)
    with pytest.raises(ParameterError, match="contact_link"):
        CollisionDetector(mo, 1.0, contact_link="panda_link99")
    with pytest.raises(ParameterError, match="contact_point"):
        CollisionDetector(mo, 1.0, contact_link="panda_link7", contact_point=(1.0, 2.0))
    with pytest.raises(ParameterError, match="fault_ratio"):
        CollisionDetector(mo, 1.0, fault_ratio=-1.0)
    with pytest.raises(ParameterError, match="MomentumObserver"):
        CollisionDetector(object(), 1.0)
