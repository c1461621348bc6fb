"""Sensor models: motor and link encoders, joint torque sensors.

Per measured signal (``q``, ``dq``, ``theta``, ``dtheta``, ``tau_j``), in this order:

    y_k = Q(x_{k−d} + b + σ·w_k)

with d the delay [samples] (x_{k−d} = x_0 while k < d), b a constant bias, σ the
standard deviation of Gaussian noise (w_k ~ N(0, 1), drawn up front for the whole run
from one seeded numpy Generator, :meth:`Sensors.draw_noise`) and Q the rounding to a
quantisation step (Q = identity without one). :func:`sense_into` is that model, one
numba kernel that both loops of :func:`fjr_pin.simulate` call (the Python loop
through :class:`SensorRun`, the compiled one from :mod:`fjr_pin.loop.fast`), so they
consume the very same numbers and agree bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numba.extending import register_jitable

from fjr_pin.errors import ParameterError
from fjr_pin.loop.protocols import Measurement

_SIGNALS = ("q", "dq", "theta", "dtheta", "tau_j")
#: The signals a plant measures: all five for a flexible plant, q and q̇ for a rigid one.
SIGNALS = _SIGNALS


def measured_signals(flexible: bool) -> tuple[str, ...]:
    """The signal names a plant measures, in the sensor kernel's order."""
    return _SIGNALS if flexible else _SIGNALS[:2]


@register_jitable
def signal_layout(n):
    """Offsets of q, q̇, θ, θ̇, τ_j in a stacked signal vector (:data:`SIGNALS` order, n
    each; a rigid plant's vector holds the first two), and the flexible vector's size."""
    return 0, n, 2 * n, 3 * n, 4 * n, 5 * n


@register_jitable
def sensor_par_layout(n_signals, n):
    """Offsets of the sensor kernel's parameter vector par, and its size.

    par = [σ (S·n), quantisation step (S·n), bias (S·n), delay (S), noise column (S)]
    with S = ``n_signals``; the noise column of a signal is the first column of its
    block in a noise row (−1: no noise). Returns (σ, step, bias, delay, column, size).
    """
    sn = n_signals * n
    return 0, sn, 2 * sn, 3 * sn, 3 * sn + n_signals, 3 * sn + 2 * n_signals


@njit(cache=True)
def sense_into(k, n, true, par, hist, noise_row, out):
    """y_k = Q(x_{k−d} + b + σ·w_k) for every signal (module doc), in place.

    ``true`` (S·n): the true signals at sample k, stacked in :data:`SIGNALS` order;
    ``hist`` (D + 1, S·n): ring buffer of the true samples (D the largest delay; row
    k mod (D + 1) is written here, so calling again at the same k gives the same y);
    ``noise_row``: the pre-drawn standard normals of sample k; ``out`` (S·n): y_k.
    """
    sn = true.shape[0]
    n_signals = sn // n
    a_sd, a_qs, a_b, a_d, a_c, _ = sensor_par_layout(n_signals, n)
    rows = hist.shape[0]
    row = k % rows
    for i in range(sn):
        hist[row, i] = true[i]
    for s in range(n_signals):
        d = int(par[a_d + s])
        src = (k - d) % rows if k >= d else 0
        col = int(par[a_c + s])
        for i in range(n):
            j = s * n + i
            x = hist[src, j] + par[a_b + j]
            if col >= 0:
                x = x + noise_row[col + i] * par[a_sd + j]
            qs = par[a_qs + j]
            if qs > 0.0:
                x = np.round(x / qs) * qs
            out[j] = x


def _signal_dict(value, what: str) -> dict:
    d = value or {}
    if not isinstance(d, dict):
        raise ParameterError(
            f"Sensors.{what}: expected a dict keyed by signal (among {list(_SIGNALS)}), got "
            f"{value!r}. Fix: e.g. Sensors({what}={{'q': ...}})."
        )
    for k in d:
        if k not in _SIGNALS:
            raise ParameterError(
                f"Sensors.{what}: unknown signal {k!r}; expected keys among {list(_SIGNALS)}."
            )
    return d


@dataclass(frozen=True)
class Sensors:
    """Noise (Gaussian, seeded), quantisation, bias and delay per measured signal.

    Parameters
    ----------
    noise : dict, optional
        Standard deviation per signal: keys among ``q`` [rad], ``dq`` [rad/s],
        ``theta`` [rad], ``dtheta`` [rad/s], ``tau_j`` [N·m]; a number or one per joint.
    quantization : dict, optional
        Quantisation step per signal (same keys and units), e.g. an encoder
        resolution 2π/2¹⁹ rad.
    bias : dict, optional
        Constant offset per signal (same keys and units; any sign), e.g. a torque
        sensor's zero offset.
    delay : dict, optional
        Delay per signal [samples of the control period] (an integer >= 0): the
        signal at t_k reports the true value at t_{k−d} (the initial value while
        k < d).
    seed : int
        Seed of the noise generator (runs are reproducible).

    ``Sensors()`` is ideal: measurements equal the true state, and the loop then
    shares one set of model terms between the plant and the controllers.
    """

    noise: dict | None = None
    quantization: dict | None = None
    seed: int = 0
    bias: dict | None = None
    delay: dict | None = None

    def __post_init__(self):
        for what in ("noise", "quantization", "bias"):
            for k, v in _signal_dict(getattr(self, what), what).items():
                try:
                    arr = np.asarray(v, dtype=float)
                except (TypeError, ValueError):
                    raise ParameterError(
                        f"Sensors.{what}[{k!r}]: expected a number or one number per joint, "
                        f"got {v!r}."
                    ) from None
                bad = arr.ndim > 1 or not np.all(np.isfinite(arr))
                if what != "bias":
                    bad = bad or np.any(arr < 0)
                if bad:
                    sign = "" if what == "bias" else " >= 0"
                    raise ParameterError(
                        f"Sensors.{what}[{k!r}]: expected a finite number{sign} or a 1-D array "
                        f"of them (one per joint), got {v!r}."
                    )
        for k, v in _signal_dict(self.delay, "delay").items():
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 0:
                raise ParameterError(
                    f"Sensors.delay[{k!r}] [samples]: expected an integer >= 0, got {v!r}. "
                    "Fix: a delay in control periods, e.g. delay={'tau_j': 2}."
                )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise ParameterError(
                f"Sensors.seed: expected an integer >= 0 (numpy's seed), got {self.seed!r}. "
                "Fix: e.g. seed=0; runs with equal seeds draw the same noise."
            )
        if self.seed < 0:
            raise ParameterError(
                f"Sensors.seed: expected an integer >= 0 (numpy's seed), got {self.seed}. "
                f"Fix: seed={abs(int(self.seed))}."
            )

    @property
    def ideal(self) -> bool:
        """True when no noise, quantisation, bias or delay is configured."""
        has = [
            np.any(np.asarray(v) != 0)
            for d in (self.noise, self.quantization, self.bias, self.delay)
            if d
            for v in d.values()
        ]
        return not any(has)

    def generator(self) -> np.random.Generator:
        """A fresh seeded generator for one run."""
        return np.random.default_rng(self.seed)

    def noisy_signals(self, flexible: bool) -> tuple[str, ...]:
        """The measured signals with noise, in kernel order (their noise-row blocks)."""
        noise = self.noise or {}
        return tuple(
            s for s in measured_signals(flexible) if s in noise and np.any(np.asarray(noise[s]) > 0)
        )

    def draw_noise(self, n: int, flexible: bool, n_samples: int, rng=None) -> np.ndarray:
        """The standard normals of a run, shape (n_samples, n · noisy signals).

        Row k holds sample k's draws, a block of n per noisy signal in kernel order
        (one draw from ``rng``, default :meth:`generator`, in C order: the same numbers
        as drawing sample by sample).
        """
        rng = self.generator() if rng is None else rng
        m = len(self.noisy_signals(flexible)) * n
        if m == 0:
            return np.zeros((n_samples, 0))
        return rng.standard_normal((n_samples, m))

    def parameters(self, n: int, flexible: bool) -> np.ndarray:
        """The kernel's parameter vector par (see :func:`sensor_par_layout`) for nv = n."""
        names = measured_signals(flexible)
        S = len(names)
        a_sd, a_qs, a_b, a_d, a_c, size = sensor_par_layout(S, n)
        par = np.zeros(size)
        noisy = self.noisy_signals(flexible)
        for s, name in enumerate(names):
            blk = slice(s * n, (s + 1) * n)
            for a, d in ((a_sd, self.noise), (a_qs, self.quantization), (a_b, self.bias)):
                v = (d or {}).get(name)
                if v is not None:
                    par[a:][blk] = _per_joint(v, n, name)
            par[a_d + s] = (self.delay or {}).get(name, 0)
            par[a_c + s] = noisy.index(name) * n if name in noisy else -1
        return par

    def max_delay(self) -> int:
        """The largest delay [samples] (0 without delays)."""
        return max((int(v) for v in (self.delay or {}).values()), default=0)

    def run(self, n: int, flexible: bool, n_samples: int) -> SensorRun:
        """The sensor state of one run of ``n_samples`` samples (noise drawn up front)."""
        return SensorRun(self, n, flexible, n_samples)

    def measure(self, true: Measurement, rng: np.random.Generator) -> Measurement:
        """The sensors on signals of shape (n,) (one sample) or (N, n) (a whole log).

        The same kernel as the loops (:func:`sense_into`, sample after sample, the
        delay counted in rows); the noise is drawn signal by signal with the signal's
        shape (for a log: all of q's samples, then q̇'s, ...).
        """
        if self.ideal:
            return true
        flexible = true.theta is not None
        names = measured_signals(flexible)
        X = [np.atleast_2d(np.asarray(getattr(true, name), dtype=float)) for name in names]
        N, n = X[0].shape
        noisy = self.noisy_signals(flexible)
        draws = {name: rng.normal(0.0, 1.0, np.shape(getattr(true, name))) for name in noisy}
        noise = np.zeros((N, len(noisy) * n))
        for c, name in enumerate(noisy):
            noise[:, c * n : (c + 1) * n] = np.reshape(draws[name], (N, n))
        par = self.parameters(n, flexible)
        hist = np.zeros((self.max_delay() + 1, len(names) * n))
        Y = np.empty((N, len(names) * n))
        _sense_log(n, np.hstack(X), par, hist, noise, Y)
        values = {
            name: Y[:, s * n : (s + 1) * n].reshape(np.shape(getattr(true, name))).copy()
            for s, name in enumerate(names)
        }
        return Measurement(t=true.t, **values)


@njit(cache=True)
def _sense_log(n, true, par, hist, noise, out):
    """:func:`sense_into` over a whole log, sample after sample (row k of ``true``
    (N, S·n), ``noise`` and ``out`` = sample k): one compiled loop instead of N calls
    from Python, the same kernel and the same numbers."""
    for k in range(true.shape[0]):
        sense_into(k, n, true[k], par, hist, noise[k], out[k])


def _per_joint(v, n: int, name: str) -> np.ndarray:
    arr = np.asarray(v, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.shape != (n,):
        raise ParameterError(
            f"Sensors[{name!r}]: expected a number or {n} numbers (one per joint), got "
            f"{arr.shape[0]}."
        )
    return arr


class SensorRun:
    """The sensors over one run: parameters, pre-drawn noise and the delay history.

    The Python loop's side of :func:`sense_into` (the compiled loop holds the same
    arrays in its buffers).
    """

    def __init__(self, sensors: Sensors, n: int, flexible: bool, n_samples: int, rng=None):
        self.n, self.flexible = n, bool(flexible)
        self.names = measured_signals(self.flexible)
        self.par = sensors.parameters(n, self.flexible)
        self.noise = sensors.draw_noise(n, self.flexible, n_samples, rng)
        self.hist = np.zeros((sensors.max_delay() + 1, len(self.names) * n))
        self._true = np.empty(len(self.names) * n)
        self._out = np.empty(len(self.names) * n)

    def measure(self, k: int, true: Measurement) -> Measurement:
        """The measurement of sample k (call once per sample, in order)."""
        n = self.n
        for s, name in enumerate(self.names):
            self._true[s * n : (s + 1) * n] = getattr(true, name)
        sense_into(k, n, self._true, self.par, self.hist, self.noise[k], self._out)
        y = self._out
        values = {name: y[s * n : (s + 1) * n].copy() for s, name in enumerate(self.names)}
        return Measurement(t=true.t, **values)
