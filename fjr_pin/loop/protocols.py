"""The small protocol between the simulation loop and its controllers and observers.

Every control period the loop (:func:`fjr_pin.simulate`) does, in this order:

1. read the sensors: a :class:`Measurement` at time t_k;
2. compute the model terms at the *measured* state once (``arm.terms(q, dq)``);
3. build a :class:`StepData` and call ``observer.update(step)`` on every observer;
   an observer that compensates returns the key ``"tau_comp"`` in its outputs;
4. call ``controller.command(step)`` → τ_c;
5. apply τ_m = τ_c − Σ tau_comp (report eq. 26) with zero-order hold over
   [t_k, t_k + dt] and integrate the plant.

``step.tau_m_prev`` is the motor (or, for a rigid plant, joint) torque that was held
over the interval that just ended, [t_{k−1}, t_k]; observers integrate their nominal
models with it, so they need neither the simulated disturbance nor the acceleration.
At k = 0 the loop calls ``reset(step)`` before the first ``update``/``command`` and
``tau_m_prev`` is zero.

``fjr_pin`` defines this protocol; the ``observers`` package implements it, and any
user object with the same methods plugs in.

The compiled-component protocol. A controller or observer also runs in the compiled
loop (:mod:`fjr_pin.loop.fast`) when it has a ``compiled_spec`` method that returns, after
``reset``, a :class:`CompiledSpec` — one type and one kernel signature for both::

    kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, u, par, st, out)

``C`` is what the spec's ``coriolis`` asks for: ``"matrix"`` (the default) the n × n
Coriolis matrix (``computeCoriolisMatrix``'s, to round-off, computed in the step by
``fjr_pin.model.kinetics.coriolis_matrix_after``: O(n²) entries to write per step); ``"vectors"`` the (2, n) array [C q̇; Cᵀ q̇] of the O(n) recursion of
:mod:`fjr_pin.model.kinetics` (``ModelTerms.coriolis_vectors``), all a momentum-based
observer needs; ``"transpose"`` the same (2, n) array with only its row 1, Cᵀ q̇,
computed for it (row 0 is undefined, a kernel must not read it: NaN in the Python loop
and where the compiled step does not need C q̇ itself): what the Euler momentum observer, the DOB and RIC read, and the
choice of a component that reads no Coriolis term (PD laws, friction observers). The
loop computes the matrix only when a component of the run asks for it, and C q̇ only
when the plant step (the semi-implicit one) or a ``"vectors"`` component reads it
(issue 24: C q̇ is a sixth of the kinetics pass).

``u`` is the component's input at step k: for a controller the row k (or the only
row) of its ``inputs`` table (e.g. [q_d, q̇_d, g(q_d)]), for an observer τ_m,prev;
``out`` receives the ``outputs`` in their order — a name is a vector of nv, a
``(name, shape)`` pair an output of that shape (``()`` a scalar, ``(3,)`` three
numbers; see :func:`output_layout`) — (a controller's one output is τ_c; an
observer's ``"tau_comp"``, if among its outputs, is subtracted from τ_c). An
observer also has ``compiled_sync(st, out, k)``, which takes the final state back,
and optionally ``compiled_finish(signals, t, name, k)``, run after the run (t the
time axis [s], k the last step run) with the recorded signals (writable views):
outputs the kernel cannot compute (ones that need Pinocchio and do not feed back
into the loop) are filled in there. A controller's ``compiled_spec(plant, dt,
n_steps)`` takes the run's plant, period and length (to tabulate its reference); an
observer's takes nothing.

``kernel`` is a ``numba.njit`` function defined at module level (it is imported by
name), ``par``/``st`` 1-D float arrays (``st`` is updated in place). ``None`` means
"not in this configuration" and the loop falls back to the Python path. The Python
path of an observer runs the same kernel through :func:`call_observer_kernel`. A
package whose kernels call kernels of other modules declares its kernel files (see
:func:`fjr_pin.loop.jit.register_kernel_files`) so numba's caches stay consistent.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from fjr_pin.errors import ParameterError
from fjr_pin.model.arm import ModelTerms


class CompiledSpec(tuple):
    """What a controller or observer hands the compiled loop (see the module doc).

    Attributes
    ----------
    kernel : numba.njit function, module level
        ``kernel(k, dt, M, C, g, q, dq, theta, dtheta, tau_j, u, par, st, out)``.
    par : ndarray
        Parameters (float64, read only).
    st : ndarray
        State (float64, updated in place).
    outputs : tuple of str
        Names of the nv-vectors the kernel writes into ``out`` (``("tau_c",)`` for a
        controller).
    inputs : ndarray (rows, width) or None
        A controller's input table (row k is ``u`` at step k; one row: constant);
        None for an observer (``u`` = τ_m,prev).
    coriolis : {"matrix", "vectors", "transpose"}
        What the kernel's ``C`` argument is (module doc): the n × n matrix,
        [C q̇; Cᵀ q̇] (2, n), or [undefined; Cᵀ q̇] (2, n).

    It also unpacks as the former 4-tuples, ``kernel, par, st, ref`` (controller) or
    ``kernel, par, st, names`` (observer), for code written against them.
    """

    def __new__(cls, kernel, par, st, outputs, inputs=None, coriolis="matrix"):
        if coriolis not in CORIOLIS_FORMS:
            raise ParameterError(
                f"CompiledSpec: coriolis must be one of {CORIOLIS_FORMS}, got {coriolis!r}."
            )
        outputs = tuple(outputs)
        self = super().__new__(cls, (kernel, par, st, inputs if inputs is not None else outputs))
        self.kernel, self.par, self.st, self.outputs, self.inputs = (
            kernel, par, st, outputs, inputs,
        )  # fmt: skip
        self.coriolis = coriolis
        return self


#: The forms of the ``C`` argument of a compiled component (:class:`CompiledSpec`).
CORIOLIS_FORMS = ("matrix", "vectors", "transpose")


def as_float(a) -> np.ndarray:
    """A float64 C-contiguous array (one compiled specialisation for every caller)."""
    return np.ascontiguousarray(a, dtype=float)


def output_layout(names, n: int) -> list[tuple[str, int, tuple]]:
    """(name, first column, shape) of each output of an observer with nv = n.

    ``names`` entries are a name (a vector of n) or a ``(name, shape)`` pair.
    """
    layout, col = [], 0
    for entry in names:
        name, shape = (entry, (n,)) if isinstance(entry, str) else (entry[0], tuple(entry[1]))
        layout.append((name, col, shape))
        col += math.prod(shape)
    return layout


def output_width(names, n: int) -> int:
    """Length of an observer's flat output vector (see :func:`output_layout`)."""
    return sum(math.prod(shape) for _, _, shape in output_layout(names, n))


def output_names(names) -> list[str]:
    """The plain output names (shapes dropped)."""
    return [e if isinstance(e, str) else e[0] for e in names]


def observer_outputs(names, out) -> dict[str, np.ndarray]:
    """The outputs dict of an observer from its flat output vector (copies)."""
    vectors = sum(isinstance(e, str) for e in names)
    fixed = output_width([e for e in names if not isinstance(e, str)], 0)
    n = (out.shape[0] - fixed) // max(vectors, 1)
    return {
        name: out[c : c + math.prod(shape)].reshape(shape).copy()
        for name, c, shape in output_layout(names, n)
    }


def coriolis_argument(terms: ModelTerms, coriolis: str) -> np.ndarray:
    """The ``C`` argument of a kernel with this ``coriolis`` form (module doc), from
    ``terms``: for ``"transpose"`` row 0 is NaN, so a kernel that reads C q̇ although
    it declared ``"transpose"`` shows NaN in this loop (in the compiled one only where
    the step does not compute C q̇ for the plant)."""
    if coriolis == "matrix":
        return terms.C
    cv = terms.coriolis_vectors
    if coriolis == "transpose":
        cv[0] = np.nan
    return cv


def call_observer_kernel(
    kernel, step, terms, dt, par, st, names, *, dtheta=None, coriolis="matrix"
):
    """Run a compiled-observer kernel on one :class:`StepData`.

    The Python path of the compiled-component protocol: the same kernel the compiled
    loop calls, fed from the step's measurements and ``terms`` (the shared model
    terms, or an observer's own). Missing signals (θ, θ̇, τ_j of a rigid plant) are
    passed as empty arrays; ``dtheta`` overrides the measured θ̇; ``coriolis`` as the
    kernel's :class:`CompiledSpec` says. Returns the outputs dict (one vector of nv
    per name).
    """
    m = step.meas
    empty = np.zeros(0)
    out = np.empty(output_width(names, m.q.shape[0]))
    kernel(
        step.k,
        dt,
        terms.M,
        coriolis_argument(terms, coriolis),
        terms.g,
        as_float(terms.q),
        as_float(terms.dq),
        empty if m.theta is None else as_float(m.theta),
        as_float(dtheta) if dtheta is not None else (
            empty if m.dtheta is None else as_float(m.dtheta)
        ),
        empty if m.tau_j is None else as_float(m.tau_j),
        as_float(step.tau_m_prev),
        par,
        st,
        out,
    )  # fmt: skip
    return observer_outputs(names, out)


@dataclass(frozen=True)
class Measurement:
    """What the sensors report at one sample.

    Attributes
    ----------
    t : float
        Sample time [s].
    q, dq : ndarray (nv,)
        Link encoder position [rad] and velocity [rad/s].
    theta, dtheta : ndarray (nv,) or None
        Motor encoder position [rad] and velocity [rad/s] (motor side, reflected
        through the gear); ``None`` for a rigid plant.
    tau_j : ndarray (nv,) or None
        Joint torque sensor reading K(θ − q) (+ D(θ̇ − q̇)) [N·m]; ``None`` for a
        rigid plant.
    """

    t: float
    q: np.ndarray
    dq: np.ndarray
    theta: np.ndarray | None = None
    dtheta: np.ndarray | None = None
    tau_j: np.ndarray | None = None


@dataclass(frozen=True)
class StepData:
    """Everything a controller or observer may use at one control step.

    Attributes
    ----------
    k : int
        Step index (t = k·dt).
    t : float
        Time [s].
    dt : float
        Control period [s]; fixed for the run.
    meas : Measurement
        The sensor readings.
    terms : ModelTerms
        M, C, g, Cᵀq̇, p at the measured (q, q̇), shared by all components.
    tau_m_prev : ndarray (nv,)
        Torque applied over [t − dt, t] (zero at k = 0) [N·m].
    flexible : bool
        True for a flexible-joint plant (θ, θ̇, τ_j available).
    """

    k: int
    t: float
    dt: float
    meas: Measurement
    terms: ModelTerms
    tau_m_prev: np.ndarray
    flexible: bool


@runtime_checkable
class Controller(Protocol):
    """A feedback law: τ_c from the step's measurements and model terms."""

    def reset(self, step: StepData) -> None:
        """Prepare for a run that starts at ``step`` (k = 0)."""

    def command(self, step: StepData) -> np.ndarray:
        """The commanded torque τ_c [N·m], shape (nv,)."""


@runtime_checkable
class Observer(Protocol):
    """An estimator that runs at the control period.

    ``name`` prefixes its outputs in :class:`~fjr_pin.SimResult` (``"<name>.<key>"``).
    ``dt`` is the period it was built for; the loop refuses a mismatch.
    """

    name: str
    dt: float

    def reset(self, step: StepData) -> None:
        """Initialise the internal state from the first step (k = 0)."""

    def update(self, step: StepData) -> Mapping[str, np.ndarray]:
        """Advance to t_k and return named outputs at t_k.

        The key ``"tau_comp"`` (shape (nv,)) is subtracted from τ_c when present.
        """


def check_observers(
    observers, dt: float, *, rel_tol: float = 1e-9, source: str = "the loop runs at"
) -> tuple[str, ...]:
    """The observers' names, checked: each a unique non-empty str, each built for ``dt`` [s].

    ``rel_tol`` is the relative tolerance on dt (a log's dt, estimated from its time
    stamps, gets a looser one); ``source`` says where dt comes from in the message.
    """
    names = tuple(getattr(o, "name", None) for o in observers)
    for o, name in zip(observers, names, strict=True):
        if not name or not isinstance(name, str):
            raise ParameterError(f"observer {o!r} has no 'name' attribute (a non-empty str).")
        odt = getattr(o, "dt", None)
        if odt is None or not math.isclose(odt, dt, rel_tol=rel_tol, abs_tol=0.0):
            raise ParameterError(
                f"observer {name!r} was built for dt = {odt} s but {source} dt = {dt:.6g} s. "
                "Fix: construct the observer with that dt."
            )
    if len(set(names)) != len(names):
        raise ParameterError(f"observer names must be unique, got {list(names)}.")
    return names


def python_component(controller, observers) -> str | None:
    """Why a run with these components cannot be compiled, or None: the first one
    without ``compiled_spec`` (an observer also needs ``compiled_sync``) runs in Python,
    so the whole run does (checked before the compiled loop's kernels are loaded)."""
    for comp, what in ((controller, "controller"), *((o, "observer") for o in observers)):
        label = f"{what} {type(comp).__name__}"
        if not callable(getattr(comp, "compiled_spec", None)):
            return f"{label} has no compiled_spec (a Python component runs in the Python loop)"
        if what == "observer" and not callable(getattr(comp, "compiled_sync", None)):
            return f"{label} has no compiled_sync"
    return None
