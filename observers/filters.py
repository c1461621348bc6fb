"""Q-filters of the disturbance observer (report sec. I.D, eq. 9), discrete and per joint.

A Q-filter is a SISO low-pass filter with unit DC gain, applied to each joint
independently with the same coefficients. Every filter here has two faces:

- its **continuous** transfer function H(s) = num(s)/den(s), for analysis
  (:meth:`DiscreteLTIFilter.tf`, :attr:`~DiscreteLTIFilter.num`,
  :attr:`~DiscreteLTIFilter.den`, :meth:`~DiscreteLTIFilter.continuous_frequency_response`);
- its **discrete** realisation at the control period ``dt`` fixed at construction,
  for running (:meth:`~DiscreteLTIFilter.update`), with the discretisation
  ``method`` one of ``"backward_euler"``, ``"tustin"``, ``"zoh"``.

The filters:

- :class:`LowPassFilter`: Q(s) = 1/(τs + 1), the report's first-order LPF.
- :class:`BinomialFilter`: the binomial family of Umeno & Hori (1991) and Kempf &
  Kobayashi (1999),

      Q_nm(s) = Σ_{k=0}^{m} C(n, k) (τs)^k / (τs + 1)^n,

  with ``order`` = n (denominator degree) and ``numerator_order`` = m < n, so the
  relative degree is r = n − m. The name "n-m" is (denominator order)-(numerator
  order): the report's "3-1 order Q-filter", eq. (9),
  Q(s) = (3τs + 1)/((τs)³ + 3(τs)² + 3τs + 1), is Q_31 (n = 3, m = 1, relative
  degree 2); :func:`binomial_31` builds it. The numerator is the first m + 1 terms of
  the binomial expansion of (τs + 1)^n, so 1 − Q_nm(s) = O(s^{m+1}) at s = 0: a
  larger m rejects slow disturbances better, at the price of more overshoot.
  Q_n0 = 1/(τs + 1)^n; Q_10 is the LPF.
- :class:`DiscreteLTIFilter`: any proper H(s) = num(s)/den(s), the common machinery.
  The momentum-form DOB needs s·Q(s) beside Q(s) (d̂ = (sQ)(s) p − Q(s) u); build it
  with :meth:`DiscreteLTIFilter.times_s` (it requires Q of relative degree >= 1).

Discretisation (h = dt, z = e^{s h}):

- ``"backward_euler"``: s ← (z − 1)/(z h). For Q = 1/(τs + 1) this gives
  Y(z)(τ(z − 1)/(z h) + 1) = X(z), i.e. (τ + h) y_k − τ y_{k−1} = h x_k, i.e.

      y_k = (y_{k−1} τ + x_k h)/(τ + h),

  exactly the report's discrete LPF ``y = (pre_y*tau + x*ts)/(tau + ts)`` (sec. V).
- ``"tustin"``: s ← (2/h)(z − 1)/(z + 1) (trapezoid). Its frequency response is the
  continuous one at the warped frequency (2/h)·tan(ωh/2).
- ``"zoh"``: the exact discretisation for an input held constant over each period:
  the discrete step response equals the continuous one at the samples.

Realisation. The continuous H(s) is realised in controllable canonical form in the
normalised variable σ = s/ω₀ (ω₀ = geometric mean of the pole magnitudes, 1/τ for
the binomial filters), balanced, and scaled back. The discrete system is stored in
**delta form**: Φ = A_d − I instead of A_d, and the state advances as
X ← X + (Φ X + B_d x). At 1 kHz the poles of A_d sit near z = 1; storing A_d would
round away the small distance to 1 and with it the DC gain (errors ~1e-10 at
τ/dt = 1e4). In delta form the DC gain −C Φ⁻¹ B + D equals the continuous one to
~1e-15. :attr:`~DiscreteLTIFilter.A` still returns I + Φ for analysis.

Discrete state-space per joint j (all joints share the matrices, the state is an
array of shape (order, nv)):

    y_k = C X_k[:, j] + D x_k[j],    X_{k+1}[:, j] = X_k[:, j] + Φ X_k[:, j] + B x_k[j].

Note: with ``"backward_euler"`` and ``"tustin"`` the discrete filter has direct
feedthrough (D ≠ 0) even for a strictly proper Q; with ``"zoh"`` it has D = 0 for a
strictly proper Q (the output lags the input by one sample). A loop that feeds the
filter's output back into its own input in the same step needs the ``"zoh"`` form or
a one-sample delay.
"""

from __future__ import annotations

import math
from math import comb

import numpy as np
from numba import njit
from scipy import linalg

from fjr_pin.errors import ParameterError
from fjr_pin.validation import joint_vector, positive_scalar, state_vector

__all__ = [
    "METHODS",
    "BinomialFilter",
    "DiscreteLTIFilter",
    "LowPassFilter",
    "binomial_31",
    "lti_step_into",
]


@njit(cache=True)
def lti_step_into(Phi, B, Cd, Dd, X, x, y, tmp, read_after):
    """One sample of the delta-form state space on every channel (column) of X.

    X (order, nv) is advanced in place, X ← X + Φ X + B x; y = C X + D x is read
    before the update, or (``read_after``) C X after it (the ZOH DOB's read-out).
    tmp (order,) is scratch. The one implementation of :meth:`DiscreteLTIFilter.update`
    and of the Q-filter inside the compiled DOB kernel.
    """
    order, nv = X.shape
    for j in range(nv):
        if not read_after:
            s = 0.0
            for i in range(order):
                s += Cd[i] * X[i, j]
            y[j] = s + Dd * x[j] if Dd != 0.0 else s
        for i in range(order):
            s = 0.0
            for m in range(order):
                s += Phi[i, m] * X[m, j]
            tmp[i] = s + B[i] * x[j]
        for i in range(order):
            X[i, j] += tmp[i]
        if read_after:
            s = 0.0
            for i in range(order):
                s += Cd[i] * X[i, j]
            y[j] = s


#: The discretisation methods every filter accepts.
METHODS = ("backward_euler", "tustin", "zoh")

_GBT_ALPHA = {"backward_euler": 1.0, "tustin": 0.5}


def _positive_int(value, name: str, minimum: int = 1) -> int:
    """Return ``value`` as an int >= ``minimum`` (bools and non-integers refused)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ParameterError(
            f"{name}: expected an integer >= {minimum}, got {value!r} of type "
            f"{type(value).__name__}. Fix: pass a whole number such as {max(minimum, 1)}."
        )
    if value < minimum:
        raise ParameterError(
            f"{name}: expected an integer >= {minimum}, got {int(value)}. "
            f"Fix: pass {name} >= {minimum}."
        )
    return int(value)


def _polynomial(coeffs, name: str) -> np.ndarray:
    """Return a 1-D float coefficient array (descending powers), leading zeros stripped."""
    try:
        arr = np.atleast_1d(np.asarray(coeffs, dtype=float))
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name}: expected polynomial coefficients in descending powers of s "
            f"(a 1-D array of numbers), got {coeffs!r}."
        ) from None
    if arr.ndim != 1 or arr.size == 0:
        raise ParameterError(
            f"{name}: expected a non-empty 1-D array of coefficients in descending powers of s, "
            f"got shape {arr.shape}. Fix: pass e.g. [tau, 1] for tau*s + 1."
        )
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}: expected finite coefficients, got {arr}.")
    nz = np.flatnonzero(arr)
    if nz.size == 0:
        raise ParameterError(
            f"{name}: expected a nonzero polynomial, got all-zero coefficients {arr}."
        )
    return arr[nz[0] :].copy()


def _realise(num: np.ndarray, den: np.ndarray):
    """Continuous (A, B, C, D) of num/den: balanced companion form in σ = s/ω₀.

    ``den`` is monic of degree n >= 1 and ``num`` has degree <= n.
    Returns A (n, n), B (n,), C (n,), D float.
    """
    n = den.size - 1
    # ω₀: geometric mean of the nonzero pole magnitudes, |a_low|^(1/(n - d)) with a_low
    # the coefficient of the lowest power s^d of the monic denominator.
    nz = np.flatnonzero(den)
    low = nz[-1]  # index of the lowest nonzero power (power n - low)
    w0 = abs(den[low]) ** (1.0 / low) if low > 0 else 1.0
    pow_den = np.arange(n, -1, -1, dtype=float)
    den_s = den * w0**pow_den
    num_s = num * w0 ** np.arange(num.size - 1, -1, -1, dtype=float)
    lead = den_s[0]
    A, B, C, D = _companion(num_s / lead, den_s / lead)
    A, (scale, _) = linalg.matrix_balance(A, permute=False, separate=True)
    return A * w0, B / scale * w0, C * scale, D


def _companion(num: np.ndarray, den: np.ndarray):
    """(A, B, C, D) of num/den in controllable companion form, den monic of degree n
    >= 1, deg num <= n: what ``scipy.signal.tf2ss`` gives for a SISO system (the tests
    compare the two), written out because importing scipy.signal costs ~0.8 s, a fifth
    of a warm ``fjr-pin demo``, for these few lines; scipy.signal stays for analysis."""
    n = den.size - 1
    b = np.zeros(n + 1)
    b[n + 1 - num.size :] = num
    A = np.zeros((n, n))
    A[0, :] = -den[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros(n)
    B[0] = 1.0
    return A, B, b[1:] - b[0] * den[1:], float(b[0])


def _discretise(A, B, C, D, dt: float, method: str):
    """Delta-form discrete system (Φ = A_d − I, B_d, C_d, D_d) of (A, B, C, D)."""
    n = A.shape[0]
    eye = np.eye(n)
    if method == "zoh":
        # expm([[A, I], [0, 0]] dt) has ∫_0^dt e^{A s} ds = G0 in its top-right block;
        # A_d − I = A G0 and B_d = G0 B, with no cancellation near A_d ≈ I.
        aug = np.zeros((2 * n, 2 * n))
        aug[:n, :n] = A * dt
        aug[:n, n:] = eye * dt
        G0 = linalg.expm(aug)[:n, n:]
        return A @ G0, G0 @ B, C.copy(), D
    # Generalised bilinear transform s ← (z − 1)/(dt (α z + 1 − α)): α = 1/2 Tustin,
    # α = 1 backward Euler. With M = I − α dt A:
    #   A_d = M⁻¹(I + (1 − α) dt A)  ⇒  A_d − I = M⁻¹ dt A,
    #   B_d = M⁻¹ dt B,  C_d = C M⁻¹,  D_d = D + α C B_d.
    alpha = _GBT_ALPHA[method]
    M = eye - alpha * dt * A
    lu = linalg.lu_factor(M)
    Phi = linalg.lu_solve(lu, dt * A)
    Bd = linalg.lu_solve(lu, dt * B)
    Cd = linalg.lu_solve(lu, C, trans=1)
    Dd = D + alpha * float(C @ Bd)
    return Phi, Bd, Cd, Dd


class DiscreteLTIFilter:
    """A proper SISO transfer function num(s)/den(s), discretised at dt, run per joint.

    The common machinery of the Q-filters (report sec. I.D); the DOB builds its
    Q(s) and s·Q(s) (report eqs. 1-8, momentum form) with it.

    Parameters
    ----------
    num, den : array_like
        Coefficients of the continuous numerator and denominator in descending
        powers of s (``[tau, 1]`` is τs + 1); units such that H(s) maps the input
        unit to the output unit (s in [1/s]). Leading zeros are ignored. The filter
        must be proper: deg num <= deg den, and deg den >= 1.
    dt : float
        Sample period [s], fixed for the life of the object.
    nv : int
        Number of joints (channels); each runs the same filter independently.
    method : {"backward_euler", "tustin", "zoh"}
        Discretisation (see the module docstring).

    Raises
    ------
    ParameterError
        If the transfer function is improper, dt <= 0, nv < 1 or the method is
        unknown.
    """

    def __init__(self, num, den, dt: float, nv: int, method: str = "tustin"):
        num = _polynomial(num, "num")
        den = _polynomial(den, "den")
        p, q = num.size - 1, den.size - 1
        if q < 1:
            raise ParameterError(
                f"den: expected a denominator of degree >= 1 (a filter with dynamics), got "
                f"degree 0 ({den}). Fix: a static gain needs no filter; multiply by it directly."
            )
        if p > q:
            raise ParameterError(
                f"improper transfer function: numerator degree {p} > denominator degree {q} "
                f"(relative degree {q - p}); it is not causal and has no state-space "
                f"realisation. Fix: add at least {p - q} pole(s), e.g. multiply the "
                f"denominator by (tau*s + 1)**{p - q}; for s*Q(s) start from a Q of relative "
                "degree >= 1."
            )
        self._dt = positive_scalar(dt, "dt", "s")
        self._nv = _positive_int(nv, "nv")
        if not isinstance(method, str) or method not in METHODS:
            raise ParameterError(
                f"method: expected one of {list(METHODS)}, got {method!r}. "
                'Fix: pass e.g. method="tustin".'
            )
        self._method = method

        poles = np.roots(den)
        if np.any(poles.real > 0):
            raise ParameterError(
                f"unstable transfer function: den {den.tolist()} has pole(s) "
                f"{[complex(np.round(p, 6)) for p in poles if p.real > 0]} in the right half "
                "plane; the filter's output would grow without bound. Fix: every pole needs a "
                "negative real part, e.g. den = [tau, 1] with tau > 0."
            )
        self._poles = poles
        self._num = num
        self._den = den
        self._num.setflags(write=False)
        self._den.setflags(write=False)

        A, B, C, D = _realise(num / den[0], den / den[0])
        Phi, Bd, Cd, Dd = _discretise(A, B, C, D, self._dt, method)
        self._order = q
        self._Phi = Phi
        self._Bd = Bd
        self._Cd = Cd
        self._Dd = float(Dd)
        for arr in (self._Phi, self._Bd, self._Cd):
            arr.setflags(write=False)
        # Steady state per unit constant input: 0 = Φ X + B  ⇒  X = −Φ⁻¹ B.
        if np.linalg.cond(Phi) < 1e14:
            self._x_ss = -np.linalg.solve(Phi, Bd)
            self._x_ss.setflags(write=False)
        else:  # a pole at s = 0 (z = 1): no steady state for a constant input
            self._x_ss = None

        # Per-step buffers (no allocation in update() except the returned output).
        self._X = np.zeros((q, self._nv))
        self._tmp = np.zeros(q)
        self._y = np.zeros(self._nv)

    # ----------------------------------------------------------------- description
    @property
    def num(self) -> np.ndarray:
        """Continuous numerator coefficients, descending powers of s (as given)."""
        return self._num

    @property
    def den(self) -> np.ndarray:
        """Continuous denominator coefficients, descending powers of s (as given)."""
        return self._den

    @property
    def dt(self) -> float:
        """Sample period [s]."""
        return self._dt

    @property
    def nv(self) -> int:
        """Number of joints (independent channels)."""
        return self._nv

    @property
    def method(self) -> str:
        """Discretisation method."""
        return self._method

    @property
    def order(self) -> int:
        """Number of states per joint (the denominator degree)."""
        return self._order

    @property
    def poles(self) -> np.ndarray:
        """Poles of the continuous transfer function [1/s] (roots of ``den``)."""
        return self._poles.copy()

    @property
    def fastest_pole(self) -> float:
        """Largest pole magnitude max |p| [rad/s]: the filter's highest corner frequency."""
        return float(np.max(np.abs(self._poles)))

    @property
    def nyquist(self) -> float:
        """Nyquist frequency of the sample period, π/dt [rad/s]."""
        return math.pi / self._dt

    @property
    def relative_degree(self) -> int:
        """deg den − deg num of the continuous transfer function."""
        return self._den.size - self._num.size

    @property
    def Phi(self) -> np.ndarray:
        """Φ = A − I of the discrete system (order, order): the matrix actually used."""
        return self._Phi

    @property
    def A(self) -> np.ndarray:
        """Discrete state matrix A = I + Φ (order, order), for analysis."""
        return np.eye(self._order) + self._Phi

    @property
    def B(self) -> np.ndarray:
        """Discrete input vector (order,)."""
        return self._Bd

    @property
    def C(self) -> np.ndarray:
        """Discrete output vector (order,)."""
        return self._Cd

    @property
    def D(self) -> float:
        """Discrete feedthrough."""
        return self._Dd

    def dc_gain(self) -> float:
        """Discrete DC gain C (I − A)⁻¹ B + D = −C Φ⁻¹ B + D (1 for a Q-filter)."""
        if self._x_ss is None:
            return float("inf")
        return float(self._Cd @ self._x_ss + self._Dd)

    def tf(self):
        """The continuous transfer function as a ``control.TransferFunction``."""
        import control

        return control.tf(self._num, self._den)

    def discrete_num_den(self) -> tuple[np.ndarray, np.ndarray]:
        """Discrete transfer function (num, den) in descending powers of z.

        Computed from the state-space; for analysis only (the coefficients of a
        high-order filter with poles near z = 1 are ill-conditioned; the filter runs
        on the delta-form state-space, not on these).
        """
        from scipy import signal

        num, den = signal.ss2tf(self.A, self._Bd[:, None], self._Cd[None, :], [[self._Dd]])
        return num[0], den

    def discrete_tf(self):
        """The discrete transfer function as a ``control.TransferFunction`` with ``dt``."""
        import control

        num, den = self.discrete_num_den()
        return control.tf(num, den, self._dt)

    def continuous_frequency_response(self, omega) -> np.ndarray:
        """H(jω) of the continuous filter at angular frequencies ``omega`` [rad/s]."""
        s = 1j * np.asarray(omega, dtype=float)
        return np.polyval(self._num, s) / np.polyval(self._den, s)

    def frequency_response(self, omega) -> np.ndarray:
        """H_d(e^{jω dt}) of the discrete filter at ``omega`` [rad/s] (from the delta form)."""
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        zm1 = np.expm1(1j * w * self._dt)  # z − 1, accurate for ω dt ≪ 1
        eye = np.eye(self._order)
        out = np.empty(w.shape, dtype=complex)
        for i, d in enumerate(zm1.flat):
            out.flat[i] = self._Cd @ np.linalg.solve(d * eye - self._Phi, self._Bd) + self._Dd
        return out.reshape(np.shape(omega)) if np.ndim(omega) else out[0]

    def times_s(self) -> DiscreteLTIFilter:
        """The filter s·H(s), same dt, nv and method (for the momentum-form DOB).

        Raises ParameterError if H has relative degree 0 (s·H would be improper).
        """
        return DiscreteLTIFilter(
            np.polymul(self._num, [1.0, 0.0]), self._den, self._dt, self._nv, self._method
        )

    # ------------------------------------------------------------------- running
    @property
    def output(self) -> np.ndarray:
        """The last output y_k (nv,) (after :meth:`reset`, the steady-state output)."""
        return self._y.copy()

    @property
    def state(self) -> np.ndarray:
        """A copy of the state X_k, shape (order, nv)."""
        return self._X.copy()

    def reset(self, x0=None) -> None:
        """Put the state at the steady state for the constant input ``x0`` (default 0).

        Afterwards a constant input x0 gives the constant output H(0)·x0 (= x0 for a
        Q-filter) from the first sample on.

        Parameters
        ----------
        x0 : float or array_like (nv,), optional
            The constant input the filter is assumed to have seen forever (its unit).
        """
        if x0 is None:
            self._X[:] = 0.0
            self._y = np.zeros(self._nv)  # a new array: an output handed out stays intact
            return
        x0 = joint_vector(x0, self._nv, "x0")
        if self._x_ss is None:
            if np.any(x0 != 0):
                raise ParameterError(
                    "x0: this filter has a pole at s = 0 (an integrator), so no steady state "
                    f"exists for a constant nonzero input; got {x0}. Fix: call reset() "
                    "(zero state) instead."
                )
            self._X[:] = 0.0
            self._y = np.zeros(self._nv)
            return
        np.multiply(self._x_ss[:, None], x0[None, :], out=self._X)
        self._y = self._Cd @ self._X + self._Dd * x0

    def update(self, x) -> np.ndarray:
        """Feed one sample x_k (nv,) and return y_k (nv,) (a new array).

        y_k = C X_k + D x_k;  X_{k+1} = X_k + Φ X_k + B x_k.
        """
        x = np.ascontiguousarray(state_vector(x, self._nv, "x"), dtype=float)
        y = np.empty(self._nv)
        lti_step_into(self._Phi, self._Bd, self._Cd, self._Dd, self._X, x, y, self._tmp, False)
        self._y = y
        return y

    def run(self, xs) -> np.ndarray:
        """Filter a whole signal ``xs`` (N, nv) from the current state; returns (N, nv).

        Equivalent to calling :meth:`update` on each row; the state advances.
        """
        xs = np.asarray(xs, dtype=float)
        if xs.ndim != 2 or xs.shape[1] != self._nv:
            raise ParameterError(
                f"xs: expected shape (N, {self._nv}) (one row per sample, one column per "
                f"joint), got shape {xs.shape}. Fix: stack the samples as rows."
            )
        out = np.empty_like(xs)
        for k in range(xs.shape[0]):
            out[k] = self.update(xs[k])
        return out

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(num={self._num.tolist()}, den={self._den.tolist()}, "
            f"dt={self._dt}, nv={self._nv}, method={self._method!r})"
        )


def _binomial_coefficients(tau: float, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """num, den of Q_nm(s) = Σ_{k=0}^{m} C(n,k) (τs)^k / (τs+1)^n, descending powers."""
    den = np.array([comb(n, k) * tau**k for k in range(n, -1, -1)])
    num = np.array([comb(n, k) * tau**k for k in range(m, -1, -1)])
    return num, den


class BinomialFilter(DiscreteLTIFilter):
    """Binomial Q-filter Q_nm(s) = Σ_{k=0}^{m} C(n,k)(τs)^k / (τs+1)^n (report eq. 9 for 3-1).

    ``order`` = n, ``numerator_order`` = m (0 <= m < n), relative degree r = n − m.
    Q_31 = (3τs + 1)/(τs + 1)³ is the report's eq. (9); Q_10 = 1/(τs + 1) is the LPF.

    Parameters
    ----------
    tau : float
        Time constant τ [s] (the same for every joint); the n poles sit at −1/τ.
    dt : float
        Sample period [s].
    nv : int
        Number of joints.
    order : int
        n >= 1, the denominator degree (number of states per joint).
    numerator_order : int
        m, 0 <= m <= n − 1, the numerator degree.
    method : {"backward_euler", "tustin", "zoh"}
        Discretisation.
    """

    def __init__(
        self,
        tau: float,
        dt: float,
        nv: int,
        order: int,
        numerator_order: int = 0,
        method: str = "tustin",
    ):
        self._tau = positive_scalar(tau, "tau", "s")
        n = _positive_int(order, "order", 1)
        if isinstance(numerator_order, bool) or not isinstance(numerator_order, int | np.integer):
            raise ParameterError(
                f"numerator_order: expected an integer in 0..{n - 1}, got {numerator_order!r}."
            )
        m = int(numerator_order)
        if not 0 <= m <= n - 1:
            raise ParameterError(
                f"numerator_order: expected an integer in 0..{n - 1} (relative degree >= 1 "
                f"for order {n}), got {m}. Fix: use numerator_order < order, e.g. order=3, "
                "numerator_order=1 for the 3-1 filter of eq. (9)."
            )
        self._n = n
        self._m = m
        num, den = _binomial_coefficients(self._tau, n, m)
        super().__init__(num, den, dt, nv, method)

    @property
    def tau(self) -> float:
        """Time constant τ [s]."""
        return self._tau

    @property
    def numerator_order(self) -> int:
        """m, the numerator degree."""
        return self._m

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(tau={self._tau}, dt={self._dt}, nv={self._nv}, "
            f"order={self._n}, numerator_order={self._m}, method={self._method!r})"
        )


class LowPassFilter(BinomialFilter):
    """First-order low-pass Q-filter Q(s) = 1/(τs + 1) (report sec. I.D and sec. V).

    With ``method="backward_euler"`` it runs y_k = (y_{k−1} τ + x_k dt)/(τ + dt),
    the report's discrete LPF.

    Parameters
    ----------
    tau : float
        Time constant τ [s]; cut-off 1/τ [rad/s].
    dt : float
        Sample period [s].
    nv : int
        Number of joints.
    method : {"backward_euler", "tustin", "zoh"}
        Discretisation.
    """

    def __init__(self, tau: float, dt: float, nv: int, method: str = "tustin"):
        super().__init__(tau, dt, nv, order=1, numerator_order=0, method=method)

    def __repr__(self) -> str:
        return (
            f"LowPassFilter(tau={self._tau}, dt={self._dt}, nv={self._nv}, method={self._method!r})"
        )


def binomial_31(tau: float, dt: float, nv: int, method: str = "tustin") -> BinomialFilter:
    """The report's 3-1 order Q-filter, eq. (9): Q(s) = (3τs + 1)/(τs + 1)³.

    Parameters are those of :class:`BinomialFilter` (tau [s], dt [s], nv, method).
    """
    return BinomialFilter(tau, dt, nv, order=3, numerator_order=1, method=method)
