"""Tests of the Q-filters (report sec. I.D, eq. 9) against theory.

Notation: h = dt/τ (samples per time constant, inverted), θ = ω·dt (normalised
frequency, Nyquist is θ = π). Binomial filters Q_nm(s) = Σ_{k≤m} C(n,k)(τs)^k/(τs+1)^n.
"""

from __future__ import annotations

from math import comb, factorial

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import signal

from fjr_pin.errors import ParameterError
from observers.filters import (
    METHODS,
    BinomialFilter,
    DiscreteLTIFilter,
    LowPassFilter,
    binomial_31,
)

DT = 1e-3
# (n, m) pairs covering the LPF, the report's 3-1 filter, all-pole filters and a
# filter with complex numerator zeros (5-2: 1 + 5σ + 10σ² has complex roots).
NM = [(1, 0), (3, 1), (2, 0), (3, 0), (5, 2), (6, 0), (8, 3)]
# Filters whose poles and zeros are all real (used by the frequency-error bound).
NM_REAL = [(1, 0), (3, 1), (2, 0), (3, 0), (6, 0)]


def erlang_step(p: int, u: np.ndarray) -> np.ndarray:
    """Step response of 1/(σ + 1)^p at u = t/τ: 1 − e^{−u} Σ_{j<p} u^j/j!."""
    return 1.0 - np.exp(-u) * sum(u**j / factorial(j) for j in range(p))


def binomial_step(n: int, m: int, u: np.ndarray) -> np.ndarray:
    """Analytic step response of Q_nm at u = t/τ.

    σ^k/(σ+1)^n = ((σ+1) − 1)^k/(σ+1)^n = Σ_j C(k,j)(−1)^{k−j}/(σ+1)^{n−j}, n − j >= 1.
    """
    return sum(
        comb(n, k) * sum(comb(k, j) * (-1) ** (k - j) * erlang_step(n - j, u) for j in range(k + 1))
        for k in range(m + 1)
    )


def binomial_expansion(tau: float, n: int) -> np.ndarray:
    """Coefficients of (τs + 1)^n by repeated polynomial multiplication (descending)."""
    poly = np.array([1.0])
    for _ in range(n):
        poly = np.polymul(poly, [tau, 1.0])
    return poly


def fit_sine(y: np.ndarray, t: np.ndarray, omega: float) -> complex:
    """Complex amplitude G with y ≈ Im(G e^{jωt}) (least squares on sin and cos)."""
    basis = np.column_stack([np.sin(omega * t), np.cos(omega * t)])
    (a, b), *_ = np.linalg.lstsq(basis, y, rcond=None)
    # a sin + b cos = Im((a + j b) e^{jωt})
    return complex(a, b)


# ----------------------------------------------------------------- the transfer functions
@pytest.mark.parametrize("tau", [1e-4, 0.01, 0.3])
def test_31_filter_is_report_eq9(tau):
    """binomial_31 is (3τs + 1)/((τs)³ + 3(τs)² + 3τs + 1), report eq. (9)."""
    q = binomial_31(tau, DT, 2)
    np.testing.assert_allclose(q.num, [3 * tau, 1.0], rtol=1e-15)
    np.testing.assert_allclose(q.den, [tau**3, 3 * tau**2, 3 * tau, 1.0], rtol=1e-15)
    sys = q.tf()
    num, den = sys.num[0][0], sys.den[0][0]
    np.testing.assert_allclose(num / den[-1], [3 * tau, 1.0], rtol=1e-12)
    np.testing.assert_allclose(den / den[-1], [tau**3, 3 * tau**2, 3 * tau, 1.0], rtol=1e-12)
    assert q.relative_degree == 2
    assert q.order == 3


@pytest.mark.parametrize(("n", "m"), NM)
def test_binomial_family_definition(n, m):
    """den = (τs+1)^n; num = its m+1 lowest-order terms; 1 − Q = O(s^{m+1}); r = n − m."""
    tau = 0.02
    q = BinomialFilter(tau, DT, 1, order=n, numerator_order=m)
    full = binomial_expansion(tau, n)
    np.testing.assert_allclose(q.den, full, rtol=1e-14)
    np.testing.assert_allclose(q.num, full[n - m :], rtol=1e-14)
    one_minus_q = np.polysub(q.den, q.num)  # numerator of 1 − Q
    np.testing.assert_allclose(one_minus_q[-(m + 1) :], 0.0, atol=1e-15)
    assert abs(one_minus_q[-(m + 2)]) > 0
    assert q.relative_degree == n - m


def test_lowpass_is_first_order_binomial():
    lp = LowPassFilter(0.05, DT, 3)
    np.testing.assert_allclose(lp.num, [1.0])
    np.testing.assert_allclose(lp.den, [0.05, 1.0])
    assert isinstance(lp, BinomialFilter)
    assert lp.order == 1


# --------------------------------------------------------------------------- DC gain
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("n", "m"), NM)
@pytest.mark.parametrize("tau", [1e-4, 1e-3, 1e-2, 1.0, 10.0])
def test_dc_gain_is_one(method, n, m, tau):
    """C(I − A)⁻¹B + D = −CΦ⁻¹B + D = 1 to 1e-12, for τ/dt from 0.1 to 1e4."""
    q = BinomialFilter(tau, DT, 2, order=n, numerator_order=m, method=method)
    gain = -q.C @ np.linalg.solve(q.Phi, q.B) + q.D
    assert abs(gain - 1.0) <= 1e-12
    assert abs(q.dc_gain() - 1.0) <= 1e-12
    if tau / DT <= 100:
        # With A itself (I − A loses ~log10(τ/dt) digits, hence the delta form).
        gain_a = q.C @ np.linalg.solve(np.eye(n) - q.A, q.B) + q.D
        assert abs(gain_a - 1.0) <= 1e-12


# ------------------------------------------------------------------------ step responses
@pytest.mark.parametrize(("n", "m"), NM)
@pytest.mark.parametrize("ratio", [0.5, 10, 300])
def test_zoh_step_is_exact_at_samples(n, m, ratio):
    """ZOH: y_k equals the continuous step response at t_k = k·dt (to 1e-10)."""
    tau = ratio * DT
    q = BinomialFilter(tau, DT, 1, order=n, numerator_order=m, method="zoh")
    steps = int((2 * n + 12) * max(ratio, 1.0))
    y = q.run(np.ones((steps, 1)))[:, 0]
    t = np.arange(steps) * DT
    np.testing.assert_allclose(y, binomial_step(n, m, t / tau), rtol=0, atol=1e-10)


def test_zoh_lpf_step_closed_form_and_scipy():
    """ZOH LPF: 1 − e^{−t/τ} exactly; the 3-1 filter against scipy.signal.step."""
    tau = 0.02
    lp = LowPassFilter(tau, DT, 1, method="zoh")
    t = np.arange(200) * DT
    np.testing.assert_allclose(lp.run(np.ones((200, 1)))[:, 0], 1 - np.exp(-t / tau), atol=1e-10)
    q = binomial_31(tau, DT, 1, method="zoh")
    _, y_ref = signal.step((q.num, q.den), T=t)
    np.testing.assert_allclose(q.run(np.ones((200, 1)))[:, 0], y_ref, atol=1e-10)


def test_backward_euler_lpf_step_bound():
    """BE LPF: y_k = 1 − (1 + h)^{−(k+1)}, and |y_k − (1 − e^{−k h})| <= h (τ/dt >= 1).

    With a = 1/(1 + h) >= b = e^{−h} the error is e_k = b^k − a^{k+1}. Upper side:
    a^{k+1} >= b^{k+1} so e_k <= b^k (1 − b) <= 1 − e^{−h} <= h. Lower side:
    a^{k+1} <= a^k so e_k >= −(a^k − b^k) >= −k a^{k−1} (a − b) with a − b <= h²/2,
    i.e. |e_k| <= (h/2)·max_k (k h a^{k−1}) = O(h) with a constant < 1 for h <= 1.
    """
    for ratio in [1, 10, 100]:
        tau = ratio * DT
        h = DT / tau
        k = np.arange(20 * ratio)
        y = LowPassFilter(tau, DT, 1, method="backward_euler").run(np.ones((k.size, 1)))[:, 0]
        np.testing.assert_allclose(y, 1 - (1 + h) ** (-(k + 1.0)), rtol=0, atol=1e-13)
        assert np.max(np.abs(y - (1 - np.exp(-k * h)))) <= h


def _max_step_error(n, m, method, ratio, shift):
    tau = ratio * DT
    q = BinomialFilter(tau, DT, 1, order=n, numerator_order=m, method=method)
    steps = int((2 * n + 12) * ratio)
    y = q.run(np.ones((steps, 1)))[:, 0]
    t = (np.arange(steps) + shift) * DT
    return np.max(np.abs(y - binomial_step(n, m, t / tau)))


@pytest.mark.parametrize(("n", "m"), [(1, 0), (3, 1), (3, 0), (5, 2), (6, 0)])
def test_backward_euler_and_tustin_step_accuracy(n, m):
    """Step error vs the continuous response, for τ/dt in {10, 100}.

    Backward Euler is first order: max |y_k − s(t_k)| <= 1.5·h (for the LPF the bound
    is h, proved above; the constant measured for n <= 6 is <= 1.22).
    Tustin is second order once the half-sample alignment is taken into account: the
    trapezoid reads a sampled step as a ramp over [−dt, 0], centred at −dt/2, so
    max |y_k − s(t_k + dt/2)| <= 0.5·h² (measured constant <= 0.38). Without the
    shift its error is O(h) (the feedthrough D ≈ h·Q's leading gain at k = 0).
    """
    for ratio in [10, 100]:
        h = 1.0 / ratio
        assert _max_step_error(n, m, "backward_euler", ratio, 0.0) <= 1.5 * h
        assert _max_step_error(n, m, "tustin", ratio, 0.5) <= 0.5 * h**2


@pytest.mark.parametrize(("n", "m"), [(1, 0), (3, 1)])
def test_convergence_orders(n, m):
    """Errors shrink ×10 (BE, order 1) and ×100 (Tustin, order 2) when τ/dt grows ×10."""
    be = _max_step_error(n, m, "backward_euler", 100, 0.0) / _max_step_error(
        n, m, "backward_euler", 1000, 0.0
    )
    tu = _max_step_error(n, m, "tustin", 100, 0.5) / _max_step_error(n, m, "tustin", 1000, 0.5)
    assert 9.0 <= be <= 11.0
    assert 90.0 <= tu <= 110.0


# ---------------------------------------------------------------------- frequency responses
THETA = np.linspace(1e-3, np.pi / 10, 40)  # ω from ~0 to ω_Nyquist/10


@pytest.mark.parametrize(("n", "m"), NM)
@pytest.mark.parametrize("tau", [2e-3, 0.01, 0.1])
def test_discrete_response_equals_the_method_substitution(n, m, tau):
    """H_d(e^{jθ}) is Q(s) at the method's s(z), from z near 1 up to Nyquist.

    Tustin: s = (2/dt)·j·tan(θ/2) (frequency warping); backward Euler:
    s = (1 − e^{−jθ})/dt. Checked at θ up to 0.95π and in both the delta-form
    evaluation and the z-domain (num, den) of discrete_tf().
    """
    theta = np.linspace(1e-4, 0.95 * np.pi, 60)
    omega = theta / DT
    z = np.exp(1j * theta)
    for method, s_of_z in [
        ("tustin", 2.0 / DT * (z - 1) / (z + 1)),
        ("backward_euler", (1 - 1 / z) / DT),
    ]:
        q = BinomialFilter(tau, DT, 1, order=n, numerator_order=m, method=method)
        expected = np.polyval(q.num, s_of_z) / np.polyval(q.den, s_of_z)
        np.testing.assert_allclose(q.frequency_response(omega), expected, rtol=1e-9, atol=1e-12)
        if n <= 3:
            num_z, den_z = q.discrete_num_den()
            np.testing.assert_allclose(
                np.polyval(num_z, z) / np.polyval(den_z, z), expected, rtol=1e-7, atol=1e-10
            )
            sys = q.discrete_tf()
            assert sys.dt == DT


@pytest.mark.parametrize(("n", "m"), [(1, 0), (3, 1), (3, 0)])
def test_zoh_response_equals_independent_zoh(n, m):
    """ZOH: frequency response vs scipy.signal.cont2discrete (an independent
    implementation) and, for the LPF, vs the closed form (1 − a)/(z − a), a = e^{−dt/τ}."""
    tau = 0.01
    q = BinomialFilter(tau, DT, 1, order=n, numerator_order=m, method="zoh")
    theta = np.linspace(1e-3, 0.95 * np.pi, 50)
    z = np.exp(1j * theta)
    num_z, den_z, _ = signal.cont2discrete((q.num, q.den), DT, method="zoh")
    expected = np.polyval(num_z[0], z) / np.polyval(den_z, z)
    np.testing.assert_allclose(q.frequency_response(theta / DT), expected, rtol=1e-8)
    if n == 1:
        a = np.exp(-DT / tau)
        np.testing.assert_allclose(q.frequency_response(theta / DT), (1 - a) / (z - a), rtol=1e-12)


def _log_s_error(method: str, theta: np.ndarray) -> np.ndarray:
    """|ln s_d − ln(jω)| of the method's s(z) at z = e^{jθ}."""
    if method == "tustin":
        return np.abs(np.log(np.tan(theta / 2) / (theta / 2)))
    rho = np.sin(theta / 2) / (theta / 2)  # s_d = jω·ρ·e^{−jθ/2}
    return np.hypot(np.log(rho), theta / 2)


@pytest.mark.parametrize("method", ["tustin", "backward_euler"])
@pytest.mark.parametrize(("n", "m"), NM_REAL)
@pytest.mark.parametrize("tau", [2e-3, 0.01, 0.1])
def test_discrete_vs_continuous_frequency_bound(method, n, m, tau):
    """|ln Q(s_d) − ln Q(jω)| <= (n + m)·|ln s_d − ln jω| for real poles and zeros.

    Each real factor (1 + c s) has |d ln(1 + cs)/d ln s| = |cs/(1 + cs)| <= 1 when
    Re(cs) >= 0, and the path from jω to s_d stays in Re s >= 0 for both methods.
    So |Δ dB| <= 8.686·(n + m)·ε and |Δ phase| <= (n + m)·ε rad with ε the
    |Δ ln s| of the method. At ω = ω_Nyquist/10 (θ = π/10): ε = 0.0083 (Tustin) →
    3-1 filter within 0.29 dB and 1.9°; ε = 0.157 (backward Euler) → 5.5 dB, 36°.
    """
    q = BinomialFilter(tau, DT, 1, order=n, numerator_order=m, method=method)
    omega = THETA / DT
    ratio = q.frequency_response(omega) / q.continuous_frequency_response(omega)
    dlog = np.log(ratio)
    bound = (n + m) * _log_s_error(method, THETA) + 1e-12
    assert np.all(np.abs(dlog) <= bound)
    assert np.all(np.abs(20 * np.log10(np.abs(ratio))) <= 20 / np.log(10) * bound)
    assert np.all(np.abs(np.angle(ratio)) <= bound)


def _zoh_bound(theta, h):
    """|ln H_zoh(e^{jθ}) − ln(Q(jω) e^{−jθ/2})| <= θ²/24 + θ·h/12 (leading order).

    θ²/24 is the droop of the hold, sinc(θ/2) ≈ 1 − θ²/24; θh/12 is the LPF's exact
    first-order term: ln H_zoh = −ln(1 + (z − 1)/(1 − e^{−h})) ≈ −jθ(1/h + 1/2 + h/12).
    Leading-order, not a proof; it holds for every binomial filter tested (n <= 8,
    0.01 <= h <= 1, θ <= π/10), tightest for the LPF at h = 1.
    """
    return theta**2 / 24 + theta * h / 12


@pytest.mark.parametrize(("n", "m"), NM)
@pytest.mark.parametrize("tau", [1e-3, 2e-3, 0.01, 0.1])
def test_zoh_vs_continuous_frequency_bound(n, m, tau):
    """ZOH ≈ continuous Q with a half-sample delay, up to ω_Nyquist/10: at θ = π/10 and
    τ/dt = 10 the bound is 0.0067 (0.06 dB, 0.38°) beyond the delay of θ/2 = 9°."""
    q = BinomialFilter(tau, DT, 1, order=n, numerator_order=m, method="zoh")
    omega = THETA / DT
    dlog = np.log(
        q.frequency_response(omega)
        / (q.continuous_frequency_response(omega) * np.exp(-0.5j * THETA))
    )
    assert np.all(np.abs(dlog) <= _zoh_bound(THETA, DT / tau) + 1e-12)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("omega", [20.0, 100.0, 300.0])
def test_31_filter_sine_response(method, omega):
    """Simulated sine through the 3-1 filter: amplitude and phase of the steady state
    equal H_d(e^{jωdt}) (1e-8), and |Q(jω)|, ∠Q(jω) within the bound above (Tustin,
    BE) or, for ZOH, Q(jω)·e^{−jωdt/2} within the ZOH bound below."""
    tau = 0.01
    q = binomial_31(tau, DT, 2, method=method)
    t = np.arange(3000) * DT
    x = np.column_stack([np.sin(omega * t), 2.0 * np.sin(omega * t)])
    y = q.run(x)
    tail = slice(1000, None)  # transient ~ e^{−t/τ}: e^{−100} after 1 s
    g0 = fit_sine(y[tail, 0], t[tail], omega)
    g1 = fit_sine(y[tail, 1], t[tail], omega)
    hd = q.frequency_response(omega)
    assert abs(g0 - hd) <= 1e-8 * abs(hd)
    assert abs(g1 - 2 * hd) <= 2e-8 * abs(hd)
    hc = q.continuous_frequency_response(omega)
    theta = omega * DT
    if method == "zoh":
        dlog = np.log(g0 / (hc * np.exp(-0.5j * theta)))
        assert abs(dlog) <= _zoh_bound(theta, DT / tau) + 1e-9
    else:
        assert abs(np.log(g0 / hc)) <= 4 * _log_s_error(method, np.array([theta]))[0] + 1e-9


# ------------------------------------------------------------------ the report's LPF formula
@pytest.mark.parametrize("tau", [1e-4, 1e-3, 0.05])
def test_backward_euler_is_report_lpf(tau):
    """method="backward_euler" runs y = (y_prev τ + x ts)/(τ + ts) sample by sample."""
    rng = np.random.default_rng(7)
    nv, steps = 3, 400
    x = rng.normal(size=(steps, nv)).cumsum(axis=0)
    lp = LowPassFilter(tau, DT, nv, method="backward_euler")
    y_prev = np.zeros(nv)
    for k in range(steps):
        y_report = (y_prev * tau + x[k] * DT) / (tau + DT)
        y = lp.update(x[k])
        np.testing.assert_allclose(y, y_report, rtol=1e-12, atol=1e-12)
        y_prev = y_report


# --------------------------------------------------------------------- per joint, reset
@pytest.mark.parametrize("method", METHODS)
def test_joints_are_independent(method):
    """Each joint equals a one-joint filter fed with that joint's signal alone, and
    changing one joint's input leaves the other joints' outputs unchanged."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(300, 4)) * np.array([1.0, 10.0, 0.1, 3.0])
    y = binomial_31(0.01, DT, 4, method=method).run(x)
    for j in range(4):
        yj = binomial_31(0.01, DT, 1, method=method).run(x[:, j : j + 1])[:, 0]
        np.testing.assert_allclose(y[:, j], yj, rtol=1e-12, atol=1e-14)
    x2 = x.copy()
    x2[:, 2] = rng.normal(size=300)
    y2 = binomial_31(0.01, DT, 4, method=method).run(x2)
    np.testing.assert_array_equal(y2[:, [0, 1, 3]], y[:, [0, 1, 3]])


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("n", "m"), NM)
def test_reset_to_steady_state(method, n, m):
    """After reset(x0) a constant input x0 gives output x0 from the first sample."""
    x0 = np.array([0.5, -2.0, 30.0])
    q = BinomialFilter(0.02, DT, 3, order=n, numerator_order=m, method=method)
    q.reset(x0)
    np.testing.assert_allclose(q.output, x0, rtol=1e-12)
    y = q.run(np.tile(x0, (50, 1)))
    np.testing.assert_allclose(y, np.tile(x0, (50, 1)), rtol=1e-12)
    q.reset()
    np.testing.assert_array_equal(q.state, 0.0)
    np.testing.assert_array_equal(q.output, 0.0)
    q.reset(1.5)  # a scalar broadcasts
    np.testing.assert_allclose(q.update(np.full(3, 1.5)), 1.5, rtol=1e-12)


# ------------------------------------------------------------------------------ s·Q(s)
@pytest.mark.parametrize("method", METHODS)
def test_times_s(method):
    """s·Q(s): coefficients, DC gain 0, H_d = s_d(z)·Q_d(z) (Tustin, BE), and its
    steady response to a sampled ramp of slope c: exactly c for BE and Tustin; for ZOH
    of the LPF c·h/(1 − e^{−h}), h = dt/τ (the staircase's impulses through Q)."""
    tau, slope = 0.01, 2.5
    q = LowPassFilter(tau, DT, 2, method=method)
    sq = q.times_s()
    np.testing.assert_allclose(sq.num, [1.0, 0.0])
    np.testing.assert_allclose(sq.den, [tau, 1.0])
    assert sq.method == method and sq.dt == DT and sq.nv == 2
    assert abs(sq.dc_gain()) <= 1e-12
    theta = np.linspace(1e-3, 0.9 * np.pi, 30)
    z = np.exp(1j * theta)
    if method != "zoh":
        s_d = 2.0 / DT * (z - 1) / (z + 1) if method == "tustin" else (1 - 1 / z) / DT
        np.testing.assert_allclose(
            sq.frequency_response(theta / DT), s_d * q.frequency_response(theta / DT), rtol=1e-9
        )
    t = np.arange(2000) * DT
    y = sq.run(np.column_stack([slope * t, -slope * t]))
    h = DT / tau
    expected = slope if method != "zoh" else slope * h / (1 - np.exp(-h))
    np.testing.assert_allclose(y[-1], [expected, -expected], rtol=1e-9)
    sq.reset(3.0)  # steady state of a derivative filter for a constant: output 0
    np.testing.assert_allclose(sq.update(np.full(2, 3.0)), 0.0, atol=1e-12)


def test_times_s_of_31_filter_and_refusal():
    q = binomial_31(0.01, DT, 1)
    sq = q.times_s()
    np.testing.assert_allclose(sq.num, [0.03, 1.0, 0.0])
    assert sq.relative_degree == 1
    with pytest.raises(ParameterError, match=r"numerator degree 2 > denominator degree 1"):
        LowPassFilter(0.01, DT, 1).times_s().times_s()


# -------------------------------------------------------------------- property tests
@settings(max_examples=50, deadline=None)
@given(
    tau=st.floats(1e-4, 1.0),
    dt=st.floats(1e-4, 1e-2),
    n=st.integers(1, 6),
    m_frac=st.floats(0.0, 0.999),
    method=st.sampled_from(METHODS),
)
def test_dc_gain_property(tau, dt, n, m_frac, method):
    m = int(m_frac * n)
    q = BinomialFilter(tau, dt, 2, order=n, numerator_order=m, method=method)
    assert abs(-q.C @ np.linalg.solve(q.Phi, q.B) + q.D - 1.0) <= 1e-12


@settings(max_examples=50, deadline=None)
@given(
    tau=st.floats(1e-4, 1.0),
    dt=st.floats(1e-4, 1e-2),
    n=st.integers(1, 6),
    m_frac=st.floats(0.0, 0.999),
    method=st.sampled_from(METHODS),
    a=st.floats(-10.0, 10.0),
    b=st.floats(-10.0, 10.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_linearity_property(tau, dt, n, m_frac, method, a, b, seed):
    """filter(a x + b y) = a filter(x) + b filter(y), from rest."""
    m = int(m_frac * n)
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(150, 3))
    y = rng.normal(size=(150, 3))

    def run(sig):
        return BinomialFilter(tau, dt, 3, order=n, numerator_order=m, method=method).run(sig)

    lhs = run(a * x + b * y)
    rhs = a * run(x) + b * run(y)
    scale = (abs(a) + abs(b) + 1.0) * max(1.0, np.max(np.abs(run(x))), np.max(np.abs(run(y))))
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-10 * scale)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("kwargs", "pattern"),
    [
        ({"tau": 0.0}, r"tau \[s\]: expected a finite number > 0, got 0\.0\. Fix"),
        ({"tau": -1e-3}, r"tau \[s\]: expected a finite number > 0, got -0\.001"),
        ({"dt": 0.0}, r"dt \[s\]: expected a finite number > 0, got 0\.0\. Fix"),
        ({"dt": -1e-3}, r"dt \[s\].*-0\.001"),
        ({"method": "euler"}, r"method: expected one of .*'tustin'.*got 'euler'\. Fix"),
        ({"order": 0}, r"order: expected an integer >= 1, got 0\. Fix"),
        ({"order": 2.5}, r"order: expected an integer >= 1, got 2\.5.*Fix"),
        ({"numerator_order": 3}, r"numerator_order: expected an integer in 0\.\.2.*got 3\. Fix"),
        ({"numerator_order": -1}, r"numerator_order: expected an integer in 0\.\.2.*got -1"),
        ({"nv": 0}, r"nv: expected an integer >= 1, got 0\. Fix"),
    ],
)
def test_bad_construction(kwargs, pattern):
    args = {"tau": 0.01, "dt": DT, "nv": 2, "order": 3, "numerator_order": 1, "method": "tustin"}
    args.update(kwargs)
    with pytest.raises(ParameterError, match=pattern):
        BinomialFilter(**args)


def test_bad_generic_filters():
    with pytest.raises(ParameterError, match=r"numerator degree 2 > denominator degree 1.*Fix"):
        DiscreteLTIFilter([1.0, 0.0, 0.0], [0.01, 1.0], DT, 1)
    with pytest.raises(ParameterError, match=r"degree >= 1.*got degree 0.*Fix"):
        DiscreteLTIFilter([1.0], [2.0], DT, 1)
    with pytest.raises(ParameterError, match=r"den: expected a nonzero polynomial"):
        DiscreteLTIFilter([1.0], [0.0, 0.0], DT, 1)
    with pytest.raises(ParameterError, match=r"num: expected finite"):
        DiscreteLTIFilter([np.nan], [1.0, 1.0], DT, 1)
    # Leading zeros are not degrees: [0, 0, 1]/[0.01, 1] is the LPF.
    f = DiscreteLTIFilter([0.0, 0.0, 1.0], [0.01, 1.0], DT, 1)
    assert f.order == 1 and abs(f.dc_gain() - 1) <= 1e-12


def test_integrator_has_no_steady_state():
    f = DiscreteLTIFilter([1.0], [1.0, 0.0], DT, 2)  # 1/s
    f.reset()  # zero is fine
    with pytest.raises(ParameterError, match=r"pole at s = 0.*Fix: call reset\(\)"):
        f.reset(np.ones(2))


def test_bad_inputs_at_run_time():
    q = binomial_31(0.01, DT, 3)
    with pytest.raises(ParameterError, match=r"x: expected shape \(3,\).*got shape \(2,\).*Fix"):
        q.update(np.zeros(2))
    with pytest.raises(ParameterError, match=r"x: expected a length-3 array.*Fix"):
        q.update(1.0)
    with pytest.raises(ParameterError, match=r"x: expected finite"):
        q.update(np.array([0.0, np.inf, 0.0]))
    with pytest.raises(ParameterError, match=r"x0: expected shape \(3,\).*got shape \(4,\)"):
        q.reset(np.zeros(4))
    with pytest.raises(ParameterError, match=r"xs: expected shape \(N, 3\).*got shape \(10,\)"):
        q.run(np.zeros(10))


def test_an_output_handed_out_survives_reset():
    """update() returns a new array: a later reset() must not zero it in place."""
    f = LowPassFilter(0.02, 1e-3, 3)
    f.reset()
    a = f.update([1.0, 2.0, 3.0])
    kept = a.copy()
    f.reset()
    f.reset(np.array([1.0, 1.0, 1.0]))
    np.testing.assert_array_equal(a, kept)
    assert np.all(kept > 0)


@settings(max_examples=60, deadline=None)
@given(
    den=st.lists(st.floats(-50, 50), min_size=1, max_size=7),
    num=st.lists(st.floats(-50, 50), min_size=1, max_size=8),
)
def test_companion_form_is_scipy_tf2ss(den, num):
    """observers.filters._companion (written out to spare the scipy.signal import) gives
    the (A, B, C, D) of scipy.signal.tf2ss for every proper SISO num/den (den monic)."""
    from observers.filters import _companion

    den = np.array([1.0, *den])
    num = np.array(num[: den.size])  # deg num <= deg den
    # tf2ss trims leading coefficients within 1e-8 of zero as zeros; _companion keeps them
    assume(not 0 < abs(num[0]) < 1e-6)
    A, B, C, D = _companion(num, den)
    As, Bs, Cs, Ds = signal.tf2ss(num, den)
    np.testing.assert_array_equal(A, As)
    np.testing.assert_array_equal(B, Bs[:, 0])
    np.testing.assert_allclose(C, Cs[0], rtol=1e-15, atol=1e-12)
    assert D == pytest.approx(Ds[0, 0], rel=1e-15, abs=1e-300)


def test_a_low_pass_filter_does_not_import_scipy_signal():
    """Building and running a Q-filter stays off scipy.signal (0.8 s of import)."""
    import subprocess
    import sys

    code = (
        "import numpy as np, sys\nfrom observers.filters import LowPassFilter, binomial_31\n"
        "f = LowPassFilter(0.01, 1e-3, 2); f.update(np.ones(2)); binomial_31(0.01, 1e-3, 2).run(np.ones((5, 2)))\n"
        "print('scipy.signal' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
