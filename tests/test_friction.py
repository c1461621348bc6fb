"""Friction models against theory: closed-form curves, the LuGre steady state, the
pre-sliding spring, the bristle bound, passivity, hysteresis and the stiff fixed-step
integration of a 1-DOF mass.

Closed forms are written here independently of fjr_pin.physics.friction; solve_ivp (Radau)
is the independent solver.
"""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import fjr_pin.physics.friction as fr
from fjr_pin.errors import ParameterError
from fjr_pin.physics.friction import CoulombViscous, LuGre, Stribeck

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True)

# The report experiment's LuGre parameters with the stiff bristle of DESIGN.md.
FC, FS, VS, SIGMA2 = 1.0, 1.5, 1e-3, 0.4
H = 1e-3


def g_closed(v, fc=FC, fs=FS, vs=VS):
    """LuGre g(v), written independently of the module."""
    return fc + (fs - fc) * np.exp(-((v / vs) ** 2))


def stribeck_closed(v, fc=FC, fs=FS, vs=VS, fv=SIGMA2):
    return g_closed(v, fc, fs, vs) * np.sign(v) + fv * v


def signed_speeds():
    """Velocities from 1e-4 to 1 rad/s, both signs [rad/s]."""
    mag = np.logspace(-4, 0, 13)
    return np.concatenate([mag, -mag])


finite = st.floats(-1e3, 1e3, allow_nan=False, allow_infinity=False)


# --------------------------------------------------------------------------- LuGre steady state
@pytest.mark.parametrize("sigma0", [1e2, 1e5])
def test_lugre_steady_state_from_independent_solver_is_stribeck_curve(sigma0):
    v = signed_speeds()
    m = LuGre(sigma0, 10.0, SIGMA2, FC, FS, VS).broadcast(v.size)
    tau_max = np.max(g_closed(v) / (sigma0 * np.abs(v)))  # slowest bristle time constant [s]
    sol = solve_ivp(
        lambda t, z: m.zdot(v, z),
        (0.0, 40.0 * tau_max),
        np.zeros(v.size),
        method="Radau",
        jac=lambda t, z: np.diag(-sigma0 * np.abs(v) / g_closed(v)),
        rtol=1e-10,
        atol=1e-12 * FS / sigma0,
    )
    assert sol.success
    z_end = sol.y[:, -1]
    np.testing.assert_allclose(m.force(v, z_end), stribeck_closed(v), rtol=1e-6)
    np.testing.assert_allclose(m.steady_state(v), stribeck_closed(v), rtol=1e-12)


def test_lugre_fixed_step_converges_to_stribeck_curve_at_stiff_sigma0():
    sigma0 = 1e5
    v = signed_speeds()
    m = LuGre(sigma0, 2 * np.sqrt(sigma0 * 0.5), SIGMA2, FC, FS, VS).broadcast(v.size)
    z = m.initial_state(v.size)
    # slowest contraction 1/d, d − 1 = h σ0 |v|/g >= 6.7e-3 at |v| = 1e-4: 8000 steps -> e^-53
    for _ in range(8000):
        z_new = m.advance(v, v, z, H)
        z_prev, z = z, z_new
    F0, F1 = m.linearize(v, z_prev, H)
    np.testing.assert_allclose(z, g_closed(v) * np.sign(v) / sigma0, rtol=1e-10)
    np.testing.assert_allclose(F0 + F1 * v, stribeck_closed(v), rtol=1e-9)


@pytest.mark.parametrize("sigma0", [1e2, 1e5, 1e7])
@pytest.mark.parametrize("h", [1e-4, 1e-3, 1e-2])
def test_lugre_discrete_fixed_point_is_exact_steady_state(sigma0, h):
    v = signed_speeds()
    m = LuGre(sigma0, 10.0, SIGMA2, FC, FS, VS).broadcast(v.size)
    z_ss = g_closed(v) * np.sign(v) / sigma0
    np.testing.assert_allclose(m.advance(v, v, z_ss, h), z_ss, rtol=1e-13)
    F0, F1 = m.linearize(v, z_ss, h)
    np.testing.assert_allclose(F0 + F1 * v, stribeck_closed(v), rtol=1e-12)


@SETTINGS
@given(
    v=finite,
    v_new=finite,
    zr=st.floats(-3.0, 3.0),
    h=st.floats(1e-5, 1e-1),
    sigma0=st.floats(1.0, 1e7),
    sigma1=st.floats(0.0, 1e3),
)
def test_lugre_linearize_is_backward_euler_with_frozen_denominator(v, v_new, zr, h, sigma0, sigma1):
    m = LuGre(sigma0, sigma1, SIGMA2, FC, FS, VS)
    z = np.array([zr * FS / sigma0])
    vv, vn = np.array([v]), np.array([v_new])
    z_new = m.advance(vn, vv, z, h)
    # the defining implicit equation: z⁺ = z + h (v⁺ − σ0 |v| z⁺ / g(v))
    np.testing.assert_allclose(
        z_new, z + h * (vn - sigma0 * np.abs(vv) * z_new / g_closed(vv)), rtol=1e-9, atol=1e-12 * h
    )
    F0, F1 = m.linearize(vv, z, h)
    assert F1[0] >= 0.0
    F_def = sigma0 * z_new + sigma1 * (z_new - z) / h + SIGMA2 * vn
    scale = (
        sigma0 * np.abs(z) + sigma1 * np.abs(z) / h + (sigma0 * h + sigma1 + SIGMA2) * abs(v_new)
    )
    np.testing.assert_allclose(F0 + F1 * vn, F_def, rtol=0, atol=1e-9 * (scale[0] + 1.0))


# --------------------------------------------------------------------------- pre-sliding
@pytest.mark.parametrize("sigma0", [1e2, 1e5])
def test_presliding_is_a_spring_sigma0(sigma0):
    """x = A sin(ωt) on a quarter period with A << fc/σ0: z ≈ x and F ≈ σ0 x.

    Bound: while 0 <= z <= x <= A, |ż − v| = σ0 |v| z/g <= v σ0 A/fc, so
    |z − x| <= σ0 A x / fc <= σ0 A²/fc (the same bound holds for the discrete scheme
    with Σ h|v_k| in place of x, which exceeds x by at most h A ω).
    """
    sigma1 = 10.0
    A = 1e-3 * FC / sigma0
    w = 2 * np.pi
    m = LuGre(sigma0, sigma1, SIGMA2, FC, FS, VS).broadcast(1)
    t_end = np.pi / (2 * w)
    t = np.linspace(0.0, t_end, 200)
    sol = solve_ivp(
        lambda tt, z: m.zdot(np.array([A * w * np.cos(w * tt)]), z),
        (0.0, t_end),
        [0.0],
        t_eval=t,
        rtol=1e-11,
        atol=1e-6 * A,
    )
    x = A * np.sin(w * t)
    v = A * w * np.cos(w * t)
    z = sol.y[0]
    bound = sigma0 * A**2 / FC
    assert np.all(np.abs(z - x) <= 1.01 * bound)
    F = np.array([m.force(v[i : i + 1], z[i : i + 1])[0] for i in range(t.size)])
    assert np.all(np.abs(F - sigma0 * x) <= sigma0 * 1.01 * bound + (sigma1 + SIGMA2) * np.abs(v))

    # fixed-step scheme, displacement x_{k+1} = x_k + h v_{k+1} as in semi-implicit Euler
    k = np.arange(int(t_end / H) + 1)
    vk = A * w * np.cos(w * k * H)
    zk, xk = m.initial_state(1), 0.0
    for i in range(k.size - 1):
        zk = m.advance(vk[i + 1 : i + 2], vk[i : i + 1], zk, H)
        xk += H * vk[i + 1]
        assert abs(zk[0] - xk) <= 1.01 * sigma0 * A * (A + H * A * w) / FC


# --------------------------------------------------------------------------- bristle bound
def _bristle_run(m, speeds, z0):
    z = np.array([z0])
    out = [z[0]]
    for i in range(len(speeds) - 1):
        z = m.advance(np.array([speeds[i + 1]]), np.array([speeds[i]]), z, H)
        out.append(z[0])
    return np.array(out)


@SETTINGS
@given(
    mags=st.lists(st.floats(0.0, 10.0), min_size=2, max_size=60),
    signs=st.lists(st.sampled_from([-1.0, 1.0]), min_size=60, max_size=60),
    z0r=st.floats(-1.0, 1.0),
    sigma0=st.floats(1e1, 1e7),
)
def test_bristle_stays_inside_fs_over_sigma0_for_non_increasing_speed(mags, signs, z0r, sigma0):
    """If |z| <= fs/σ0 and |v⁺| <= |v| fs/g(v) then |z⁺| <= fs/σ0 (lugre_advance's proof).

    Non-increasing speed with arbitrary sign changes satisfies the condition.
    """
    m = LuGre(sigma0, 0.0, SIGMA2, FC, FS, VS)
    speeds = np.sort(np.array(mags))[::-1] * np.array(signs[: len(mags)])
    z = _bristle_run(m, speeds, z0r * FS / sigma0)
    assert np.all(np.abs(z) <= FS / sigma0 * (1 + 1e-12))


@SETTINGS
@given(
    speeds=st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=60),
    z0r=st.floats(-1.0, 1.0),
    sigma0=st.floats(1e1, 1e7),
)
def test_bristle_excess_obeys_derived_bound_for_any_velocity_sequence(speeds, z0r, sigma0):
    """e⁺ <= [e + h (|v⁺| − |v| fs/g(v))⁺]/d with e = max(0, |z| − fs/σ0), any sequence."""
    m = LuGre(sigma0, 0.0, SIGMA2, FC, FS, VS)
    v = np.array(speeds)
    z = _bristle_run(m, v, z0r * FS / sigma0)
    e = np.maximum(np.abs(z) - FS / sigma0, 0.0)
    d = 1 + H * sigma0 * np.abs(v[:-1]) / g_closed(v[:-1])
    push = np.maximum(np.abs(v[1:]) - np.abs(v[:-1]) * FS / g_closed(v[:-1]), 0.0)
    assert np.all(e[1:] <= (e[:-1] + H * push) / d + 1e-12 * FS / sigma0)
    assert np.all(e[1:] <= e[:-1] + H * np.maximum(np.abs(v[1:]) - np.abs(v[:-1]), 0) + 1e-15)


@pytest.mark.slow
def test_continuous_bristle_stays_inside_fs_over_sigma0():
    """Continuous model: d(z²/2)/dt <= |v||z|(1 − σ0|z|/g) < 0 for |z| > fs/σ0 >= g/σ0.

    Twelve seeded random velocity histories (sums of sines) run as twelve joints.
    """
    sigma0, n = 100.0, 12
    rng = np.random.default_rng(3)
    amps = rng.uniform(0.0, 2.0, (n, 3))
    freqs = rng.uniform(0.1, 5.0, (n, 3))
    phases = rng.uniform(0.0, 2 * np.pi, (n, 3))
    m = LuGre(sigma0, 0.0, SIGMA2, FC, FS, VS).broadcast(n)

    def vel(t):
        return np.sum(amps * np.sin(2 * np.pi * freqs * t + phases), axis=1)

    sol = solve_ivp(
        lambda t, z: m.zdot(vel(t), z),
        (0.0, 3.0),
        rng.uniform(-1.0, 1.0, n) * FS / sigma0,
        method="Radau",
        jac=lambda t, z: np.diag(-sigma0 * np.abs(vel(t)) / g_closed(vel(t))),
        max_step=1e-2,
        rtol=1e-9,
        atol=1e-12,
    )
    assert sol.success
    assert np.max(np.abs(sol.y)) <= FS / sigma0 * (1 + 1e-6)
    assert np.max(np.abs(sol.y)) >= 0.5 * FC / sigma0  # the histories do slide


# --------------------------------------------------------------------------- passivity
@SETTINGS
@given(v=finite, zr=st.floats(-100.0, 100.0), sigma0=st.floats(1.0, 1e7))
def test_bristle_storage_rate_below_supply_continuous(v, zr, sigma0):
    """V = ½ σ0 z²: dV/dt = σ0 z ż = σ0 z v − σ0²|v| z²/g <= σ0 z v (Åström–Canudas de Wit)."""
    m = LuGre(sigma0, 0.0, SIGMA2, FC, FS, VS)
    z = np.array([zr * FS / sigma0])
    vv = np.array([v])
    dV = sigma0 * z * m.zdot(vv, z)
    assert dV[0] <= sigma0 * z[0] * v + 1e-12 * abs(sigma0 * z[0] * v)


@SETTINGS
@given(
    speeds=st.lists(st.floats(-10.0, 10.0), min_size=2, max_size=40),
    z0r=st.floats(-5.0, 5.0),
    sigma0=st.floats(1e1, 1e7),
)
def test_bristle_storage_discrete_passivity(speeds, z0r, sigma0):
    """ΔV <= σ0 z⁺ h v⁺ per step, for any sequence.

    ½(z⁺² − z²) = z⁺(z⁺ − z) − ½(z⁺ − z)² <= z⁺(z⁺ − z) = z⁺(h v⁺ − (d − 1) z⁺) <= h z⁺ v⁺.
    """
    m = LuGre(sigma0, 0.0, SIGMA2, FC, FS, VS)
    v = np.array(speeds)
    z = _bristle_run(m, v, z0r * FS / sigma0)
    dV = 0.5 * sigma0 * (z[1:] ** 2 - z[:-1] ** 2)
    supply = sigma0 * z[1:] * H * v[1:]
    assert np.all(dV <= supply + 1e-12 * (np.abs(supply) + sigma0 * z[:-1] ** 2))


# --------------------------------------------------------------------------- hysteresis
def _lugre_sine_continuous(m, A, w, cycles):
    period = 2 * np.pi / w
    t = np.linspace(0.0, cycles * period, cycles * 4000 + 1)
    sol = solve_ivp(
        lambda tt, z: m.zdot(np.array([A * w * np.cos(w * tt)]), z),
        (0.0, t[-1]),
        [0.0],
        t_eval=t,
        method="Radau",
        rtol=1e-10,
        atol=1e-12,
        max_step=period / 400,
    )
    assert sol.success
    v = A * w * np.cos(w * t)
    z = sol.y[0]
    F = np.array([m.force(v[i : i + 1], z[i : i + 1])[0] for i in range(t.size)])
    return t, A * np.sin(w * t), v, z, F


def _trapz(y, x):
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def test_lugre_sinusoid_gives_hysteresis_loop_with_positive_dissipation():
    """Sliding cycles of amplitude A >> fs/σ0 (report parameters, σ0 = 100).

    Bristle part (σ1 = 0): W_b = ∮ σ0 z v dt = ΔV + ∫ σ0²|v| z²/g dt >= 0, and
    2[fc(2A − (fs + fc)/σ0) − fs²/σ0] <= W_b <= 4 A fs (per cycle).
    """
    sigma0, A, w = 100.0, 0.1, np.pi
    m0 = LuGre(sigma0, 0.0, 0.0, FC, FS, VS).broadcast(1)
    t, x, v, z, F = _lugre_sine_continuous(m0, A, w, cycles=3)
    last = t >= t[-1] - 2 * np.pi / w - 1e-12
    W_b = _trapz((F * v)[last], t[last])
    V = 0.5 * sigma0 * z**2
    W_diss = _trapz((sigma0**2 * np.abs(v) * z**2 / g_closed(v))[last], t[last])
    assert W_b == pytest.approx(V[last][-1] - V[last][0] + W_diss, rel=1e-4)
    assert 2 * (FC * (2 * A - (FS + FC) / sigma0) - FS**2 / sigma0) <= W_b <= 4 * A * FS
    # the loop's area in the (x, F) plane is the same integral: shoelace formula
    xl, Fl = x[last], F[last]
    area = 0.5 * np.sum(xl[:-1] * Fl[1:] - xl[1:] * Fl[:-1])
    assert -area == pytest.approx(W_b, rel=1e-3)  # traversed clockwise: −(signed area)

    # full model with σ1, σ2: two branches through x = 0 split by 2(g(Aω) + σ2 Aω)
    m = LuGre(sigma0, 10.0, SIGMA2, FC, FS, VS).broadcast(1)
    t, x, v, z, F = _lugre_sine_continuous(m, A, w, cycles=3)
    last = t >= t[-1] - 2 * np.pi / w - 1e-12
    assert _trapz((F * v)[last], t[last]) > W_b  # viscous adds σ2 ∮v² dt > 0
    up = last & (np.abs(x) < 1e-3) & (v > 0)
    down = last & (np.abs(x) < 1e-3) & (v < 0)
    split = F[up].mean() - F[down].mean()
    assert split == pytest.approx(2 * (g_closed(A * w) + SIGMA2 * A * w), rel=1e-2)


@pytest.mark.parametrize("sigma0", [1e2, 1e5])
def test_fixed_step_hysteresis_dissipates(sigma0):
    """Discrete cycle energy Σ F_k h v_{k+1} >= 0 and within the continuous bounds."""
    A, w = 0.1, np.pi
    m = LuGre(sigma0, 0.0, 0.0, FC, FS, VS).broadcast(1)
    n = int(round(2 * np.pi / w / H))
    v = A * w * np.cos(w * H * np.arange(3 * n + 1))
    z = m.initial_state(1)
    W = []
    for k in range(3 * n):
        F0, F1 = m.linearize(v[k : k + 1], z, H)
        z = m.advance(v[k + 1 : k + 2], v[k : k + 1], z, H)
        W.append((F0 + F1 * v[k + 1])[0] * H * v[k + 1])
    W_cycle = float(np.sum(W[-n:]))
    assert W_cycle > 0
    assert 2 * (FC * (2 * A - (FS + FC) / sigma0) - FS**2 / sigma0) <= W_cycle
    assert W_cycle <= 4 * A * FS * 1.01


# --------------------------------------------------------------------------- stiff 1-DOF mass
B_MASS = 0.5  # kg·m²
SIGMA0_STIFF = 1e5


def stiff_model():
    return LuGre(SIGMA0_STIFF, 2 * np.sqrt(SIGMA0_STIFF * B_MASS), SIGMA2, FC, FS, VS).broadcast(1)


def semi_implicit_mass(m, u, t_end):
    """B (v⁺ − v)/h = u − F0 − F1 v⁺, x⁺ = x + h v⁺, z⁺ = advance(v⁺, v, z, h)."""
    v, z, x = np.zeros(1), m.initial_state(1), 0.0
    xs, vs, zs, Fs = [], [], [], []
    for _ in range(int(round(t_end / H))):
        F0, F1 = m.linearize(v, z, H)
        v_new = (B_MASS * v / H + u - F0) / (B_MASS / H + F1)
        z = m.advance(v_new, v, z, H)
        x += H * v_new[0]
        Fs.append((F0 + F1 * v_new)[0])
        v = v_new
        xs.append(x)
        vs.append(v[0])
        zs.append(z[0])
    t = H * np.arange(1, len(xs) + 1)
    return t, np.array(xs), np.array(vs), np.array(zs), np.array(Fs)


def test_stiff_lugre_sticks_below_breakaway():
    """u = 0.5 fc: no sliding. At rest σ0 z = u; while v >= 0, ż >= v (1 − σ0 z_max/fc), so
    u/σ0 <= x <= z_max / (1 − σ0 z_max/fc) ≈ (u/σ0)/(1 − u/fc) = 2 u/σ0."""
    u = 0.5 * FC
    t, x, v, z, F = semi_implicit_mass(stiff_model(), u, 5.0)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(v))
    z_max = np.max(np.abs(z))
    assert z_max <= FS / SIGMA0_STIFF
    bound = z_max / (1 - SIGMA0_STIFF * z_max / FC)
    assert bound <= 2.1 * u / SIGMA0_STIFF
    assert np.max(np.abs(x)) <= bound
    assert x[-1] >= u / SIGMA0_STIFF * (1 - 1e-9)
    assert abs(v[-1]) < 1e-9
    assert F[-1] == pytest.approx(u, rel=1e-8)
    assert SIGMA0_STIFF * z[-1] == pytest.approx(u, rel=1e-6)


def test_stiff_lugre_slides_like_viscous_closed_form_above_breakaway():
    """u = 3 > fs: after a breakaway of a few ms, v >> vs and F ≈ fc + σ2 v, so
    B v̇ = u − fc − σ2 v: v(t) = v_T (1 − exp(−σ2 t / B)), v_T = (u − fc)/σ2."""
    u = 3.0
    t, x, v, z, F = semi_implicit_mass(stiff_model(), u, 20.0)
    v_T = (u - FC) / SIGMA2
    v_closed = v_T * (1 - np.exp(-SIGMA2 * t / B_MASS))
    assert np.max(np.abs(v - v_closed)) <= 1e-2 * v_T
    assert v[-1] == pytest.approx(v_closed[-1], rel=1e-4)
    assert np.max(np.abs(z)) <= FS / SIGMA0_STIFF


@pytest.mark.slow
def test_stiff_lugre_fixed_step_matches_radau_near_breakaway():
    """u = 1.4 between fc and fs: with critical bristle damping the mass creeps and
    breaks away; the 1 ms semi-implicit step follows the Radau solution."""
    u, t_end = 1.4, 5.0
    m = stiff_model()

    def rhs(_t, y):
        v, z = y[1:2], y[2:3]
        return np.r_[v, (u - m.force(v, z)) / B_MASS, m.zdot(v, z)]

    sol = solve_ivp(
        rhs,
        (0.0, t_end),
        np.zeros(3),
        method="Radau",
        rtol=1e-9,
        atol=[1e-12, 1e-12, 1e-14],
        max_step=1e-3,
    )
    assert sol.success
    t, x, v, z, F = semi_implicit_mass(m, u, t_end)
    assert x[-1] == pytest.approx(sol.y[0, -1], rel=1e-2)
    assert v[-1] == pytest.approx(sol.y[1, -1], rel=1e-2)


# --------------------------------------------------------------------------- Coulomb/Stribeck
@SETTINGS
@given(
    v=st.lists(finite, min_size=1, max_size=5),
    fc=st.floats(0.0, 10.0),
    fv=st.floats(0.0, 10.0),
)
def test_coulomb_viscous_matches_eq24(v, fc, fv):
    v = np.array(v + [0.0])
    m = CoulombViscous(fc, fv)
    expected = fc * np.sign(v) + fv * v
    np.testing.assert_allclose(m.steady_state(v), expected, rtol=1e-14, atol=0)
    np.testing.assert_allclose(m.force(v, np.zeros(0)), expected, rtol=1e-14, atol=0)
    F0, F1 = m.linearize(v, np.zeros(0), H)
    np.testing.assert_allclose(F0, fc * np.sign(v), rtol=1e-14, atol=0)
    np.testing.assert_allclose(F1, fv, rtol=1e-14)
    assert m.zdot(v, np.zeros(0)).shape == (0,)
    assert m.advance(v, v, np.zeros(0), H).shape == (0,)


@pytest.mark.parametrize("delta", [0.5, 1.0, 2.0, 3.0])
def test_stribeck_matches_formula(delta):
    fc, fs, vs, fv = 0.8, 2.0, 0.05, 0.3
    v = np.concatenate([signed_speeds() * 10, [0.0]])
    m = Stribeck(fc, fs, vs, fv, delta)
    mag = fc + (fs - fc) * np.exp(-(np.abs(v / vs) ** delta))
    np.testing.assert_allclose(m.steady_state(v), mag * np.sign(v) + fv * v, rtol=1e-14)
    # limits: static level fs just after 0, Coulomb level far away
    assert m.steady_state(np.array([1e-14 * vs]))[0] == pytest.approx(fs, rel=1e-6)
    big = np.array([1e4 * vs])
    assert m.steady_state(big)[0] == pytest.approx(fc + fv * big[0], rel=1e-12)


@pytest.mark.parametrize("model", [CoulombViscous(1.2, 0.3), Stribeck(1.0, 1.5, 0.01, 0.3)])
def test_smooth_sign_tends_to_sign(model):
    """|tanh(v/ε) − sign(v)| <= 2 exp(−2|v|/ε): the smooth curve → the exact one as ε → 0."""
    v = np.concatenate([signed_speeds(), [0.0]])
    exact = model.steady_state(v)
    scale = float(np.max(np.atleast_1d(model.fs if isinstance(model, Stribeck) else model.fc)))
    for eps in [1e-2, 1e-3, 1e-4, 1e-5, 1e-6]:
        smooth = replace_eps(model, eps).steady_state(v)
        bound = scale * 2 * np.exp(-2 * np.abs(v) / eps)
        assert np.all(np.abs(smooth - exact) <= bound + 1e-15)
    assert np.max(np.abs(replace_eps(model, 1e-7).steady_state(v) - exact)) < 1e-12


def replace_eps(model, eps):
    return dataclasses.replace(model, smooth_velocity=eps)


@SETTINGS
@given(
    v=st.lists(st.floats(-1.0, 1.0), min_size=1, max_size=6),
    fc=st.floats(0.0, 5.0),
    extra=st.floats(0.0, 5.0),
    vs=st.floats(1e-4, 1.0),
    fv=st.floats(0.0, 5.0),
    delta=st.floats(0.3, 4.0),
    eps=st.sampled_from([0.0, 1e-4, 1e-3, 1e-2, 1e-1]),
)
def test_static_linearize_nonnegative_slope_and_through_curve(v, fc, extra, vs, fv, delta, eps):
    v = np.array(v)
    m = Stribeck(fc, fc + extra, vs, fv, delta, smooth_velocity=eps)
    F0, F1 = m.linearize(v, np.zeros(0), H)
    assert np.all(F1 >= 0.0)
    assert np.all(F1 >= fv * (1 - 1e-15))
    # the affine map passes through the curve at the start velocity
    curve = m.steady_state(v)
    np.testing.assert_allclose(F0 + F1 * v, curve, rtol=1e-9, atol=1e-9 * (fc + extra + fv))


@pytest.mark.parametrize(("eps", "dips"), [(1e-3, True), (1e-2, False)])
def test_smooth_linearize_slope_is_curve_derivative_clipped_at_zero(eps, dips):
    fc, fs, vs, fv = 1.0, 1.5, 0.01, 0.2
    m = Stribeck(fc, fs, vs, fv, 2.0, eps)
    v = np.concatenate([np.linspace(-0.1, 0.1, 41), [1e-7, -1e-7]])
    _, F1 = m.linearize(v, np.zeros(0), H)
    dv = 1e-7

    def coulomb_part(x):
        return (fc + (fs - fc) * np.exp(-((x / vs) ** 2))) * np.tanh(x / eps)

    slope = (coulomb_part(v + dv) - coulomb_part(v - dv)) / (2 * dv)
    np.testing.assert_allclose(F1, fv + np.maximum(slope, 0.0), rtol=1e-5, atol=1e-6)
    # ε << vs keeps the Stribeck dip (negative slope, clipped); ε ~ vs smooths it away
    assert np.any(slope < 0) == dips


# --------------------------------------------------------------------------- interface
def test_n_states_and_initial_state():
    assert LuGre.n_states == 1 and CoulombViscous.n_states == 0 and Stribeck.n_states == 0
    assert LuGre().initial_state(4).shape == (4,)
    assert np.all(LuGre().initial_state(4) == 0)
    assert CoulombViscous(1.0).initial_state(4).shape == (0,)
    assert Stribeck(1.0, 2.0, 0.1).initial_state(3).shape == (0,)


@pytest.mark.parametrize(
    "model",
    [LuGre(1e5, 10.0, 0.4, 1.0, 1.5, 1e-3), CoulombViscous(1.0, 0.2), Stribeck(1.0, 2.0, 0.1)],
)
def test_broadcast_gives_read_only_arrays_of_length_n(model):
    b = model.broadcast(3)
    assert type(b) is type(model)
    assert b.n == 3 and model.n is None
    for f in dataclasses.fields(b):
        value = getattr(b, f.name)
        assert isinstance(value, np.ndarray) and value.shape == (3,) and value.dtype == float
        assert not value.flags.writeable
        assert np.all(value == getattr(model, f.name))
    assert b.broadcast(3).n == 3
    with pytest.raises(ParameterError, match=r"expected shape \(2,\)"):
        b.broadcast(2)
    with pytest.raises(ParameterError, match="number of joints"):
        model.broadcast(0)
    # unbroadcast models work for any n; the results agree
    v = np.array([0.3, -0.002, 0.0])
    z = b.initial_state(3) + 1e-6
    np.testing.assert_array_equal(model.linearize(v, z, H)[1], b.linearize(v, z, H)[1])


def test_per_joint_parameters_are_used_per_joint():
    m = LuGre(sigma0=[1e2, 1e5], sigma1=0.0, sigma2=[0.1, 0.5], fc=[1.0, 2.0], fs=[1.5, 3.0])
    v = np.array([0.2, -0.3])
    expected = np.array(
        [stribeck_closed(0.2, 1.0, 1.5, 1e-3, 0.1), stribeck_closed(-0.3, 2.0, 3.0, 1e-3, 0.5)]
    )
    np.testing.assert_allclose(m.steady_state(v), expected, rtol=1e-14)
    assert m.n == 2


@pytest.mark.parametrize(
    ("make", "name"),
    [
        (lambda: LuGre(sigma0=-1.0), "sigma0"),
        (lambda: LuGre(sigma0=0.0), "sigma0"),
        (lambda: LuGre(sigma1=-1.0), "sigma1"),
        (lambda: LuGre(fc=1.0, fs=0.5), "fs"),
        (lambda: LuGre(vs=0.0), "vs"),
        (lambda: LuGre(vs=-1e-3), "vs"),
        (lambda: LuGre(sigma0=[1e5, 1e5], fc=[1.0, 1.0, 1.0]), "fc"),
        (lambda: LuGre(sigma0=[[1e5]]), "sigma0"),
        (lambda: LuGre(sigma2=np.nan), "sigma2"),
        (lambda: Stribeck(1.0, 0.9, 0.1), "fs"),
        (lambda: Stribeck(1.0, 2.0, 0.0), "vs"),
        (lambda: Stribeck(1.0, 2.0, 0.1, delta=0.0), "delta"),
        (lambda: Stribeck(1.0, [2.0, 3.0], 0.1, fv=[1.0, 2.0, 3.0]), "fv"),
        (lambda: CoulombViscous(-1.0), "fc"),
        (lambda: CoulombViscous(1.0, smooth_velocity=-1e-3), "smooth_velocity"),
        (lambda: CoulombViscous("a"), "fc"),
    ],
)
def test_validation_errors_name_the_parameter(make, name):
    with pytest.raises(ParameterError, match=rf"^{name}[ :]"):
        make()


def test_call_input_errors():
    m = LuGre().broadcast(2)
    with pytest.raises(ParameterError, match="^v "):
        m.force(np.zeros(3), np.zeros(2))
    with pytest.raises(ParameterError, match="^z "):
        m.force(np.zeros(2), np.zeros(3))
    with pytest.raises(ParameterError, match="^h "):
        m.linearize(np.zeros(2), np.zeros(2), 0.0)
    with pytest.raises(ParameterError, match="^v_new "):
        m.advance(np.zeros(1), np.zeros(2), np.zeros(2), H)
    with pytest.raises(ParameterError, match="^v "):
        LuGre().force(0.1, np.zeros(1))


def test_repr_and_describe_show_units():
    m = LuGre(1e5, 10.0, 0.4, 1.0, 1.5, 1e-3)
    text = repr(m)
    assert "sigma0=100000.0 [N·m/rad]" in text and "vs=0.001 [rad/s]" in text
    d = m.describe()
    assert "N·m·s/rad" in d and "tau_f = -F" in d
    assert "eq. 24" in CoulombViscous(1.0).describe()


# --------------------------------------------------------------------------- numba
@pytest.mark.slow
def test_kernels_compile_with_numba_nopython_unchanged():
    import numba  # a runtime dependency of fjr-pin: never skipped

    ns = dict(vars(fr))
    for name in fr.KERNELS:  # dependency order: callees are jitted first
        f = getattr(fr, name)
        ns[name] = numba.njit(types.FunctionType(f.__code__, ns, name, f.__defaults__))
    rng = np.random.default_rng(7)
    n = 5
    v, vn = rng.normal(size=n), rng.normal(size=n)
    v[0] = 0.0
    z = rng.normal(scale=1e-5, size=n)
    p = {
        k: np.full(n, x) for k, x in dict(s0=1e5, s1=10.0, s2=0.4, fc=1.0, fs=1.5, vs=1e-3).items()
    }
    eps = np.array([0.0, 1e-3, 0.0, 1e-2, 0.0])
    cases = [
        ("stribeck_curve", (v, p["fc"], p["fs"], p["vs"], p["s2"], np.full(n, 2.0), eps)),
        ("stribeck_linearize", (v, p["fc"], p["fs"], p["vs"], p["s2"], np.full(n, 2.0), eps)),
        ("lugre_force", (v, z, p["s0"], p["s1"], p["s2"], p["fc"], p["fs"], p["vs"])),
        ("lugre_steady_state", (v, p["s2"], p["fc"], p["fs"], p["vs"])),
        ("lugre_linearize", (v, z, H, p["s0"], p["s1"], p["s2"], p["fc"], p["fs"], p["vs"])),
        ("lugre_advance", (vn, v, z, H, p["s0"], p["fc"], p["fs"], p["vs"])),
        ("lugre_step_force", (vn, z, z, H, p["s0"], p["s1"], p["s2"])),
    ]
    for name, args in cases:
        got, want = ns[name](*args), getattr(fr, name)(*args)
        np.testing.assert_allclose(np.array(got), np.array(want), rtol=1e-13, atol=0)


@settings(max_examples=60, deadline=None)
@given(
    v=st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
    z=st.lists(st.floats(-1e-4, 1e-4), min_size=3, max_size=3),
    v_new=st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
)
def test_lugre_denominators_shared_by_a_step_change_no_bit(v, z, v_new):
    """A step computes LuGre's d once (friction_linearize_into / friction_solve_joint
    leave it in ``dens``, friction_advance_into reads it): F0, F1, v⁺ and z⁺ are the
    bits of the calls that compute d themselves, and d is lugre_denominator's."""
    model = LuGre(fc=0.3, fs=0.5, vs=0.02, sigma0=1e5, sigma1=300.0, sigma2=0.4)
    kind, table = fr.friction_table(model, 3)
    v, z, v_new, h = np.array(v), np.array(z), np.array(v_new), 1e-3
    f0, f1, g0, g1, dens = (np.zeros(3) for _ in range(5))
    fr.friction_linearize_into(kind, table, v, z, h, f0, f1)
    fr.friction_linearize_into(kind, table, v, z, h, g0, g1, True, dens)
    assert np.array_equal(f0, g0) and np.array_equal(f1, g1)
    d = fr.lugre_denominator(v, h, *table[[0, 3, 4, 5]])
    assert np.array_equal(dens, d)
    z1, z2 = np.zeros(3), np.zeros(3)
    fr.friction_advance_into(kind, table, v_new, v, z, h, z1)
    fr.friction_advance_into(kind, table, v_new, v, z, h, z2, dens)
    assert np.array_equal(z1, z2)
    assert np.array_equal(z1, model.advance(v_new, v, z, h))
    other = np.zeros(3)
    for i in range(3):
        a = fr.friction_solve_joint(kind, table, i, 0.5, 0.1, v[i], z[i], h)
        b = fr.friction_solve_joint(kind, table, i, 0.5, 0.1, v[i], z[i], h, other)
        assert a == b
    assert np.array_equal(other, d)
