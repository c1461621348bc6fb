"""The scenarios' contracts on their defaults (or shortened runs), against the physics.

Each test states the theory it checks: the stiction band of PD + friction, Tomei's
exact regulation and the plain PD's static offset, the first-order momentum residual,
eq. (6) from an independent block-diagram solve.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

import sims
from fjr_pin import ParameterError
from observers import LowPassFilter, binomial_31
from sims import dob_frequency


@pytest.fixture(scope="module")
def seed_dob():
    return sims.run("seed-dob")


@pytest.fixture(scope="module")
def friction_observer():
    return sims.run("friction-observer")


@pytest.fixture(scope="module")
def collision():
    return sims.run("collision")


# ------------------------------------------------------------------ seed-dob
@pytest.mark.slow
def test_seed_dob_sticks_without_and_converges_with_the_dob(seed_dob):
    """PD + g with friction opposing motion sticks inside |e_i| <= F_s/K_p; the DOB removes it.

    At rest M q̈ = C q̇ = 0 and gravity is cancelled, so K_p (q_d − q) = −τ_f with
    |τ_f| <= F_s (LuGre at rest: σ0 z, |z| <= F_s/σ0).
    """
    m, p = seed_dob.metrics, seed_dob.params
    kp, fs = p["kp"], p["lugre"]["fs"]
    qd = np.array(p["q_des"])
    w = seed_dob.results["without_dob"]
    err = np.abs(w.q[-1] - qd)
    assert np.all(err <= fs / kp + 1e-9)
    assert m["final_error_without_dob"] > 1e-3  # really stuck away from the target
    assert np.all(np.abs(w.dq[-1]) < 1e-6)  # at rest, not oscillating
    np.testing.assert_allclose(kp * (qd - w.q[-1]), -w.tau_f[-2], atol=1e-4)
    assert m["oscillation_pp_without_dob"] < 1e-6
    # with the DOB
    assert m["final_error_with_dob"] <= 1e-3
    assert m["oscillation_pp_with_dob"] <= 1e-5
    assert m["settling_time_with_dob"] < p["t_final"] - 2.0
    d = seed_dob.results["with_dob"]
    # the DOB estimated the friction from q, q̇ and τ alone (at rest: τ_f held)
    np.testing.assert_allclose(d["dob.d_hat"][-1], d.tau_f[-1], atol=1e-3)
    # and, applying nothing in the PD + g run, the static friction that holds it stuck
    np.testing.assert_allclose(w["dob.d_hat"][-1], w.tau_f[-1], atol=1e-3)
    assert any("only estimates" in n and "holds the arm" in n for n in seed_dob.notes)


def test_seed_dobs_pd_run_is_the_pd_alone_bit_for_bit():
    """The PD + g run carries the DOB in mode="estimate" (it applies nothing): its
    motion equals a run of the PD alone, bit for bit."""
    import fjr_pin as fp
    from fjr_pin.physics.friction import LuGre

    out = sims.run("seed-dob", t_final=0.5)
    p = out.params
    plant = fp.RigidPlant(out.arm, LuGre(**p["lugre"]))
    ctl = fp.JointPDGravity(p["kp"], p["kd"], p["q_des"])
    alone = fp.simulate(plant, ctl, p["t_final"], p["dt"], q0=p["q0"])
    w = out.results["without_dob"]
    assert "dob.d_hat" in w and "dob.tau_comp" not in w
    for key in ("q", "dq", "tau_m", "tau_c", "tau_f", "z"):
        np.testing.assert_array_equal(getattr(w, key), getattr(alone, key), err_msg=key)


def test_seed_dob_on_the_panda_picks_its_own_start_and_target():
    """Without q0/q_des the panda starts at its home pose and aims inside its limits;
    the physics of the default run holds there too (stuck in |e_i| <= F_s/K_p, DOB -> 0)."""
    out = sims.run("seed-dob", robot="panda", t_final=8.0)
    p, arm = out.params, out.arm
    q0, qd = np.array(p["q0"]), np.array(p["q_des"])
    assert q0.shape == qd.shape == (arm.nv,) == (7,)
    np.testing.assert_allclose(q0, arm.home())
    assert np.all(qd > arm.lower_limits) and np.all(qd < arm.upper_limits)
    assert np.any(np.abs(qd - q0) > 0.1)  # a real move
    w = out.results["without_dob"]
    kp, fs = np.asarray(p["kp"]), np.asarray(p["lugre"]["fs"])
    assert np.all(np.abs(w.q[-1] - qd) <= fs / kp + 1e-9)
    assert out.metrics["final_error_with_dob"] <= 1e-3
    assert not any("WARNING" in n for n in out.notes)


def test_seed_dob_wrong_length_says_how_many_values():
    with pytest.raises(ParameterError, match="pass --q0 and --q-des with 7 values"):
        sims.run("seed-dob", robot="panda", q0=(0.1, 0.2), t_final=0.1)


def test_seed_dob_short_run_with_model_error():
    """A 20 % lighter nominal model still removes the stiction error (Q(0) = 1)."""
    out = sims.run("seed-dob", t_final=6.0, kd=15.0, mass_scale=0.8)
    assert out.metrics["final_error_with_dob"] <= 1e-3
    assert out.metrics["final_error_without_dob"] > 1e-3


# ------------------------------------------------------------------ friction-observer
@pytest.mark.slow
def test_friction_observer_variants(friction_observer):
    """Stiction: PD sticks (error <= F_s/K_p, no cycle); slow 1st-order compensation hunts;
    fast observers remove the error; a dead zone w stops the cycle with error <= w/K_p;
    without the static peak (F_s = F_c) the slow observer does not cycle."""
    m, p = friction_observer.metrics, friction_observer.params
    kp, fs = p["kp"], p["lugre"]["fs"]
    e = {v: m[f"steady_state_error_{v}"] for v in sims.friction_observer.VARIANTS}
    pp = {v: m[f"oscillation_pp_{v}"] for v in sims.friction_observer.VARIANTS}
    slips = {v: m[f"stick_slip_events_{v}"] for v in sims.friction_observer.VARIANTS}
    # no compensation: stuck in the stiction band, no stick-slip
    assert 1e-3 < m["motor_error_final_none"] <= fs / kp
    assert slips["none"] == 0
    # compensation reduces the steady error
    for v in ("fo1_large_L", "fo2", "dead_zone"):
        assert e[v] < e["none"] / 5, v
    assert e["fo1_large_L"] < 1e-4 and e["fo2"] < 1e-4
    # the slow observer makes a sustained stick-slip cycle ...
    assert slips["fo1_small_L"] >= 3
    assert pp["fo1_small_L"] > 20 * max(pp["fo1_large_L"], pp["fo2"], pp["none"])
    # ... which the static peak causes: with F_s = F_c the same observer does not cycle:
    # at most an isolated creep correction in the second half (the limit-cycle test
    # below). Not a p-p bound on the last window: a single late creep may fall in it
    # (Radau at rtol 1e-8 puts it at 8.6 s, p-p 1.9 mrad; the implicit step at 8.0 s,
    # 2.1 mrad; the semi-implicit step at 7.5 s, just outside, 0.05 mrad).
    assert slips["fo1_small_L_fs_eq_fc"] < sims.friction_observer.CYCLE_MIN_SLIPS
    # a 2nd-order observer of low bandwidth cycles too: the order is not the cure
    assert slips["fo2_slow"] >= 3
    assert pp["fo2_slow"] > 20 * pp["fo2"]
    # the fast observers and the dead zone remove it
    for v in ("fo1_large_L", "fo2", "dead_zone"):
        assert slips[v] == 0, v
    # the dead zone leaves the motor inside its band |θ − θ_d| <= w/K_p
    assert m["motor_error_final_dead_zone"] <= p["dead_zone"] / kp
    # a limit cycle is repeated stick-slip to the end; one creep that ends stuck is not
    cycle = {v: m[f"limit_cycle_{v}"] for v in sims.friction_observer.VARIANTS}
    assert cycle["fo1_small_L"] and cycle["fo2_slow"]
    for v in ("none", "fo1_large_L", "fo2", "dead_zone", "fo1_small_L_fs_eq_fc"):
        assert not cycle[v], v
    res = friction_observer.results
    last = {v: r.t >= r.t[-1] - sims.friction_observer.WINDOW for v, r in res.items()}
    speed = sims.friction_observer.SLIP_SPEED
    # F_s = F_c: whatever it crept before, the motor is at rest (stuck) over the last 1 s
    r = res["fo1_small_L_fs_eq_fc"]
    assert np.all(np.abs(r.dtheta[r.t >= r.t[-1] - 1.0]) <= speed)
    # a cycling variant both sticks and slips in the last window
    for v in ("fo1_small_L", "fo2_slow"):
        w = np.abs(res[v].dtheta[last[v], 0])
        assert np.any(w > speed) and np.any(w <= speed), v
    _assert_cycle_note_matches(friction_observer)


def _assert_cycle_note_matches(out):
    """The note that lists the cycling variants lists exactly those with limit_cycle."""
    m = out.metrics
    line = next(n for n in out.notes if n.startswith("limit cycle (repeated stick-slip"))
    claimed = line.split(" in: ", 1)[1].split(";", 1)[0]
    cycling = [v for v in sims.friction_observer.VARIANTS if m[f"limit_cycle_{v}"]]
    assert claimed == (", ".join(cycling) or "no variant")
    for v in sims.friction_observer.VARIANTS:
        assert f"{v} {m[f'stick_slip_events_{v}']}" in line


def _potential_hessian_min_eig(arm, q, theta, K, kp, h=1e-4):
    """Smallest eigenvalue of the Hessian of the total potential of motor PD + g(q_d),
    U_g(q) + ½K|θ − q|² + ½K_p|θ − θ_d|² − g(q_d)·θ, in (q, θ), by finite differences
    of the rigid-body potential energy (independent of the scenario's formula)."""
    n = arm.nv
    x0 = np.concatenate([q, theta])

    def U(x):
        qq, th = x[:n], x[n:]
        return (
            arm.potential_energy(qq) + 0.5 * K * np.sum((th - qq) ** 2) + 0.5 * kp * np.sum(th**2)
        )

    H = np.zeros((2 * n, 2 * n))
    E = np.eye(2 * n) * h
    for i in range(2 * n):
        for j in range(2 * n):
            H[i, j] = (
                U(x0 + E[i] + E[j])
                - U(x0 + E[i] - E[j])
                - U(x0 - E[i] + E[j])
                + U(x0 - E[i] - E[j])
            ) / (4 * h * h)
    return float(np.linalg.eigvalsh(0.5 * (H + H.T)).min())


def test_friction_observer_notes_follow_the_run_on_the_planar_2r():
    """With the pendulum's tuning given explicitly (kp = 10 etc.; the defaults derived for
    the planar 2R are stable) the planar 2R's gravity stiffness beats the PD in series
    with the spring: q_d is a saddle of the potential, the arm cannot settle there. The
    notes must say so and must not claim stick-slip results the run did not produce."""
    pendulum_tuning = dict(sims.load_scenario("friction-observer").REFERENCE, kp=10.0, kd=1.0)
    out = sims.run("friction-observer", robot="planar_2r", **pendulum_tuning)
    m, p = out.metrics, out.params
    qd = np.array(p["q_des"])
    # the Hessian's definiteness does not depend on the linear terms (θ_d, g(q_d))
    eig = _potential_hessian_min_eig(out.arm, qd, qd, p["stiffness"], p["kp"])
    assert eig < 0
    assert m["target_stability_margin"] < 0
    # the arm really did not regulate: its final link error is far outside any stiction band
    for v in sims.friction_observer.VARIANTS:
        assert m[f"steady_state_error_{v}"] > 10 * m["stiction_bound_fs_over_kp"], v
        assert not m[f"regulates_{v}"] and not m[f"limit_cycle_{v}"], v
    text = " ".join(out.notes)
    assert "WARNING" in text and "not a stable equilibrium" in text
    for claim in ("with no stick-slip", "cycle dies out", "the static peak causes", "no cycle,"):
        assert claim not in text, claim
    _assert_cycle_note_matches(out)


@pytest.mark.parametrize("variant", ["fo1_small_L", "fo1_large_L", "dead_zone"])
def test_friction_observer_estimates_follow_the_truth(variant):
    """τ̂_f = L/(s + L) τ_f (eq. 29), exact at the samples for the held friction.

    Under the default "implicit" plant (D = 0 here) the motor momentum balance over a
    step is B Δθ̇ = h (τ_m − τ̄_j + τ_f) with τ̄_j = K(θ̄ − q̄), the mean of the step's two
    JTS samples (θ and q are trapezoidal), while the observer integrates the held
    sample τ_j,k: it sees τ_f − (τ_j,k+1 − τ_j,k)/2, exactly, so that is the filter's
    input (the correction is 0 for the semi-implicit step, which uses the sample)."""
    out = sims.run("friction-observer", t_final=3.0)
    r = out.results[variant]
    assert r.meta["integrator"] == "implicit" and np.all(np.asarray(out.params["damping"]) == 0)
    L = out.params["l_large" if variant == "fo1_large_L" else "l_small"]
    a = np.exp(-L * out.params["dt"])
    seen = r.tau_f[:, 0].copy()
    seen[:-1] -= 0.5 * np.diff(r.tau_j[:, 0])
    expected = lfilter([0.0, 1.0 - a], [1.0, -a], seen)
    np.testing.assert_allclose(r["fo.tau_f_hat"][:, 0], expected, atol=1e-9)


# ------------------------------------------------------------------ collision
@pytest.mark.slow
def test_collision_defaults(collision):
    """Detected within 20 ms on the right link, |F̂ − F| <= 10 %, no false alarm."""
    m = collision.metrics
    assert m["detection_delay_s"] <= 0.02
    assert m["isolated_link"] == m["contact_link"] == collision.params["link"]
    assert m["force_estimate_rel_error"] <= 0.10
    assert m["false_alarms"] == 0
    assert m["force_identifiable"]
    # nothing was flagged before the contact
    r = collision.results["contact"]
    assert np.all(r["cd.collision"][r.t < collision.params["t_contact"]] == 0.0)
    # the thresholds sit above the no-contact residual (independent noise draw)
    thr = np.array(collision.params["derived"]["thresholds"])
    free = np.abs(collision.results["no_contact"]["mo.r"]).max(axis=0)
    assert np.all(thr >= free)


@pytest.mark.slow
def test_collision_delay_matches_first_order_residual(collision):
    """r ≈ K_O/(s + K_O) τ_ext: the first crossing comes no earlier than the noise-free
    prediction minus the noise margin and within a few samples of it."""
    p, m = collision.params, collision.metrics
    r = collision.results["contact"]
    thr = np.array(p["derived"]["thresholds"])
    ko, dt = p["observer_gain"], p["dt"]
    # noise-free prediction: integrate ṙ = K_O (τ_ext − r) on the recorded τ_ext
    te = r.tau_ext
    rr = np.zeros_like(te)
    a = np.exp(-ko * dt)
    for k in range(1, len(te)):
        rr[k] = a * rr[k - 1] + (1 - a) * te[k - 1]
    over = np.abs(rr) > thr
    k0 = int(np.argmax(over.any(axis=1)))
    predicted = r.t[k0] - p["t_contact"]
    assert abs(m["detection_delay_s"] - predicted) <= 5 * dt


def test_collision_other_link_and_robot():
    """A shortened run on the last panda link, and on the UR5 (default: the link of joint
    ⌈3n/4⌉ = 5, wrist_2_link)."""
    short = dict(t_final=1.0, t_contact=0.4, duration=0.3)
    out = sims.run("collision", link="panda_link7", **short)
    m = out.metrics
    assert m["isolated_link"] == "panda_link7"
    assert m["detection_delay_s"] <= 0.02 and m["false_alarms"] == 0
    assert m["force_estimate_rel_error"] <= 0.10
    out = sims.run("collision", robot="ur5", **short)
    m = out.metrics
    assert m["contact_link"] == "wrist_2_link" == m["isolated_link"]
    assert m["detection_delay_s"] <= 0.02


def test_collision_on_a_link_fixed_to_a_moving_one_isolates_its_joint():
    """panda_hand is rigid on link 7: isolation names link7's joint, and that is right."""
    out = sims.run("collision", link="panda_hand", t_final=0.6, t_contact=0.3, duration=0.2)
    m = out.metrics
    assert m["isolated_link"] == "panda_link7"
    assert m["isolated_correctly"] is True


def test_collision_refuses_a_link_no_joint_moves():
    with pytest.raises(ParameterError, match="fixed to the world"):
        sims.run("collision", link="panda_link0", t_final=0.6, t_contact=0.3, duration=0.2)


# ------------------------------------------------------------------ dob-frequency
def _block_diagram_gain(num, den, J, Jn, kp, kd, w):
    """|y/d| by solving the loop equations at each s (independent of the closed form).

    Unknowns (y, u, d̂):  y − P u = P d;  u + d̂ + K y = 0;  d̂ − Q P_n⁻¹ y + Q u = 0.
    """
    out = []
    for s in 1j * np.asarray(w):
        P, Pn_inv = 1 / (J * s**2), Jn * s**2
        Q = np.polyval(num, s) / np.polyval(den, s)
        K = kp + kd * s
        A = np.array([[1, -P, 0], [K, 1, 1], [-Q * Pn_inv, Q, 1]], dtype=complex)
        y = np.linalg.solve(A, np.array([P, 0, 0], dtype=complex))[0]
        out.append(abs(y))
    return np.array(out)


@pytest.mark.parametrize("scale", [1.0, 0.7, 1.4])
@pytest.mark.parametrize("make", [LowPassFilter, binomial_31], ids=["lpf", "3-1"])
def test_eq6_closed_form_matches_block_diagram(make, scale):
    q = make(0.01, 1e-3, 1)
    w = np.logspace(0, 3, 25)
    J = 0.25
    got = dob_frequency.closed_loop_gain(q.num, q.den, J, scale * J, 25.0, 5.0, w)
    np.testing.assert_allclose(got, _block_diagram_gain(q.num, q.den, J, scale * J, 25, 5, w))


@pytest.mark.slow
def test_dob_frequency_defaults():
    out = sims.run("dob-frequency")
    assert out.metrics["max_mismatch_db"] <= 1.0
    assert out.metrics["max_mismatch_db_lpf"] <= 1.0
    assert out.metrics["max_mismatch_db_q31"] <= 1.0


@pytest.mark.parametrize("method", ["tustin", "zoh"])
def test_dob_frequency_short_with_model_error(method):
    """J_n = 0.7 J: eq. (6) with the sampling delays of the Q discretisation still holds."""
    out = sims.run("dob-frequency", taus=(0.01,), nominal_scale=0.7, t_settle=1.5, method=method)
    assert out.metrics["max_mismatch_db"] <= 0.2
    # and the continuous eq. (6) is off where 1 − Q is small (the 3-1 filter)
    assert out.metrics["max_mismatch_db_continuous"] > out.metrics["max_mismatch_db"]


# ------------------------------------------------------------------ tomei-pd
def test_tomei_pd():
    """Eq. (22) regulates exactly; plain motor PD stops at its exact equilibrium offset."""
    out = sims.run("tomei-pd")
    m = out.metrics
    assert m["final_error_motor_pd"] < 1e-3
    assert m["final_error_plain_pd"] == pytest.approx(m["predicted_plain_offset"], rel=0.05)
    assert m["final_error_plain_pd"] > 10 * m["final_error_motor_pd"]


SHORT = {
    "seed-dob": dict(t_final=1.0),
    "friction-observer": dict(t_final=2.0),
    "collision": dict(t_final=0.6, t_contact=0.3, duration=0.2),
    "tomei-pd": dict(t_final=0.5),
    "dob-frequency": dict(taus=(0.01,), t_settle=0.2),
}


@pytest.mark.parametrize("name", sorted(SHORT))
def test_every_metric_has_a_unit_and_the_summary_carries_them(name, tmp_path):
    out = sims.run(name, **SHORT[name])
    assert out.missing_units() == []
    assert set(out.units) >= set(out.metrics)
    assert all(isinstance(u, str) for u in out.units.values())
    for k, v in out.metrics.items():
        if isinstance(v, (bool, str)):
            assert out.units[k] == "", k  # booleans and names carry no unit
        if k.endswith("_s"):
            assert out.units[k] == "s", k
    summary = sims.write_run(out, tmp_path, playback=False)
    assert summary["units"] == {k: out.units[k] for k in out.metrics}
    import json

    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["units"] == summary["units"]


def test_collision_times_that_are_sample_multiples_print_cleanly():
    """The detection comes at a sample k·dt: its delay prints as such (no 0.006000000000000005)."""
    out = sims.run("collision", **SHORT["collision"])
    d = out.metrics["detection_delay_s"]
    dt = out.params["dt"]
    k = round((d + out.params["t_contact"]) / dt)
    assert d == float(f"{k * dt - out.params['t_contact']:.12g}")
    assert len(repr(d)) <= 14
    names = [a.name for a in out.forces(out)]
    assert not any(n.endswith("force") for n in names)  # the legend adds " force"


def test_registry_lists_every_scenario():
    assert set(sims.available_scenarios()) == set(sims.SCENARIOS)
    for name in sims.SCENARIOS:
        mod = sims.load_scenario(name)
        assert mod.NAME == name and mod.SUMMARY and mod.run.__doc__
