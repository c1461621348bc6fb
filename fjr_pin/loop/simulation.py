"""The sampled-data simulation loop: controller and observers at dt, plant in between.

:func:`simulate` is three parts: :func:`run_spec` checks the arguments once and
returns a frozen :class:`RunSpec`; one runner per loop runs it (:func:`run_python`,
the reference, and :func:`run_compiled`, the numba loop of :mod:`fjr_pin.loop.fast`);
the integrator is looked up by name in :data:`METHODS` (scipy's ``METHODS`` of
``solve_ivp``: name -> one advance function). The order of a control step and its
pieces are in :mod:`fjr_pin.loop.step`; what a component sees in :mod:`fjr_pin.loop.protocols`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from contextlib import ExitStack
from dataclasses import dataclass

import numpy as np

from fjr_pin.data.result import SimResult
from fjr_pin.errors import DivergenceError, ParameterError
from fjr_pin.loop.jit import slow_notice
from fjr_pin.loop.protocols import (
    Measurement,
    StepData,
    as_float,
    check_observers,
    python_component,
)
from fjr_pin.loop.sensors import Sensors
from fjr_pin.loop.step import (
    RecordingLayout,
    command_torque_into,
    comp_add_into,
    comp_reset_into,
    external_torque,
    record_friction_into,
    record_sample_into,
)
from fjr_pin.loop.warm import compile_cold_kernels
from fjr_pin.model.urdf_checks import substep_advice
from fjr_pin.physics.implicit import implicit_step
from fjr_pin.physics.plant import Plant, state_is_valid
from fjr_pin.validation import bad_command, check_stage, joint_vector, positive_scalar

# --------------------------------------------------------------------------- integrators


@dataclass(frozen=True)
class Integrator:
    """One integration scheme of the loop.

    Attributes
    ----------
    advance : callable
        ``advance(spec, x, tau_m, tau_ext, terms, t) -> (x_new, tau_f)``: the plant
        from t to t + dt under the held τ_m [N·m] and τ_ext [N·m]; ``terms`` are the
        model terms at the true state x; ``tau_f`` [N·m] the friction torque recorded
        for the step.
    step_limit : float or None
        ω_max·h above which the scheme is unstable (explicit spring), for the
        divergence message; None for schemes without such a limit.
    stiff_stable : bool
        True for a scheme that is stable for the joint springs at any step
        (A-stable, ``"implicit"``): its divergence message blames the closed loop.
    """

    advance: Callable
    step_limit: float | None = None
    stiff_stable: bool = False


def fixed_step(
    step: Callable, *, step_limit: float | None = None, stiff_stable: bool = False
) -> Integrator:
    """An :class:`Integrator` from a plant step, ``substeps`` of h = dt/substeps a period.

    ``step(plant, x, tau_m, tau_ext, terms, h) -> (x_new, out)`` with ``out.tau_f``
    [N·m] (the signature of :meth:`fjr_pin.physics.plant.Plant.fast_step`); the substeps after
    the first compute their own model terms; tau_f is their mean.
    """

    def advance(spec, x, tau_m, tau_ext, terms, t):
        plant = spec.plant
        tau_f = np.zeros(plant.nv)
        for s in range(spec.substeps):
            if s:
                check_stage(plant, x, t, f"after substep {s}")
            tr = terms if s == 0 else plant.arm.terms_unchecked(*plant.positions(x))
            x, out = step(plant, x, tau_m, tau_ext, tr, spec.h)
            tau_f += out.tau_f
        return x, tau_f / spec.substeps

    return Integrator(advance, step_limit, stiff_stable)


def semi_implicit_step(plant, x, tau_m, tau_ext, terms, h):
    """:meth:`fjr_pin.physics.plant.Plant.fast_step` (semi-implicit Euler, friction implicit)."""
    return plant.fast_step(x, tau_m, tau_ext, terms, h)


def symplectic_step(plant, x, tau_m, tau_ext, terms, h):
    """:meth:`fjr_pin.physics.plant.Plant.symplectic_step` (momentum-form symplectic Euler)."""
    return plant.symplectic_step(x, tau_m, tau_ext, terms, h)


def _rk4_advance(spec, x, tau_m, tau_ext, terms, t):
    """Classical Runge–Kutta, ``substeps`` per period; tau_f at the period's start."""
    plant, f, h = spec.plant, spec.plant.derivative, spec.h
    tau_f = continuous_friction(plant, x)
    for _ in range(spec.substeps):
        k1 = f(x, tau_m, tau_ext)
        x2 = x + 0.5 * h * k1
        check_stage(plant, x2, t, "in rk4 stage 2")
        k2 = f(x2, tau_m, tau_ext)
        x3 = x + 0.5 * h * k2
        check_stage(plant, x3, t, "in rk4 stage 3")
        k3 = f(x3, tau_m, tau_ext)
        x4 = x + h * k3
        check_stage(plant, x4, t, "in rk4 stage 4")
        k4 = f(x4, tau_m, tau_ext)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x, tau_f


def _solve_ivp(method: str) -> Integrator:
    """``scipy.integrate.solve_ivp`` over each period with the analytic Jacobian."""

    def advance(spec, x, tau_m, tau_ext, terms, t):
        from scipy.integrate import solve_ivp  # here: ~0.2 s of import a run without it saves

        plant = spec.plant
        tau_f = continuous_friction(plant, x)
        try:
            sol = solve_ivp(
                lambda _t, y: plant.derivative(y, tau_m, tau_ext),
                (t, t + spec.dt),
                x,
                method=method,
                jac=lambda _t, y: plant.jacobian(y, tau_m, tau_ext),
                rtol=spec.rtol,
                atol=spec.atol,
            )
        except DivergenceError:
            raise
        except (ValueError, FloatingPointError, ZeroDivisionError, np.linalg.LinAlgError) as exc:
            # a non-finite trial state (the friction model's input checks would report
            # it as a ParameterError) is a divergence at the step's time
            raise DivergenceError(
                f"simulation diverged at t = {t:.4f} s inside a {method} step: {exc} Fix: a "
                "smaller dt, tighter rtol/atol, or check the gains and loads.",
                time=float(t),
                signal="state",
            ) from None
        if not sol.success:
            raise DivergenceError(
                f"solve_ivp failed at t = {t:.4f} s: {sol.message}", time=t, signal="state"
            )
        return sol.y[:, -1], tau_f

    return Integrator(advance)


#: Integration schemes by name (add one: ``METHODS["name"] = fixed_step(my_step)``).
#:
#: * ``"implicit"`` (the default): the joint spring, damping and LuGre bristle
#:   trapezoidal, M, C, g extrapolated (CNAB2, :mod:`fjr_pin.physics.implicit`): second order,
#:   A-stable, so no ω_max·h < 2 limit and no substeps on any arm at 1 ms; compiled,
#:   about the semi-implicit step's cost. On a rigid plant (no spring) it is the
#:   semi-implicit step;
#: * ``"semi-implicit"`` (alias ``"fast"``, the default before ``"implicit"``): the
#:   plant's semi-implicit step, :meth:`Plant.fast_step` (friction implicit, the spring
#:   explicit: stable while ω_max·h < 2, light wrists on stiff joints need substeps;
#:   compiled; first order, a small energy drift in free undamped motion);
#: * ``"symplectic"``: the momentum-form symplectic Euler step (no energy drift;
#:   compiled too, ~4-5 extra CRBA calls a step for the implicit drift, ≈ 2x; the
#:   same ω_max·h < 2 limit);
#: * ``"rk4"``: classical Runge–Kutta, ``substeps`` a period (stiff friction needs many);
#: * ``"radau"``/``"bdf"``: ``scipy.integrate.solve_ivp`` over each period with the
#:   analytic Jacobian — the accuracy reference.
METHODS: dict[str, Integrator] = {
    "semi-implicit": fixed_step(semi_implicit_step, step_limit=2.0),
    "symplectic": fixed_step(symplectic_step, step_limit=2.0),
    "implicit": fixed_step(implicit_step, stiff_stable=True),
    "rk4": Integrator(_rk4_advance),
    "radau": _solve_ivp("Radau"),
    "bdf": _solve_ivp("BDF"),
}
#: Other names of schemes in :data:`METHODS`.
ALIASES = {"fast": "semi-implicit"}
#: Every integrator name :func:`simulate` accepts.
INTEGRATORS = ("semi-implicit", "fast", "symplectic", "implicit", "rk4", "radau", "bdf")
#: The integrator :func:`simulate` uses when none is given.
DEFAULT_INTEGRATOR = "implicit"


def integrator_name(name) -> str:
    """The :data:`METHODS` key of integrator ``name`` (an alias resolved)."""
    name = ALIASES.get(name, name) if isinstance(name, str) else name
    if name not in METHODS:
        names = tuple(METHODS) + tuple(ALIASES)
        raise ParameterError(f"integrator: expected one of {names}, got {name!r}.")
    return name


# --------------------------------------------------------------------------- the run


@dataclass(frozen=True, eq=False)
class RunSpec:
    """Everything one run needs, checked (see :func:`run_spec`); units as in simulate."""

    plant: Plant
    controller: object
    observers: tuple
    names: tuple[str, ...]
    loads: tuple
    sensors: Sensors
    dt: float
    n_steps: int
    integrator: str
    substeps: int
    rtol: float
    atol: float
    max_velocity: float
    limit: np.ndarray | None
    compiled: object
    progress: bool

    @property
    def method(self) -> Integrator:
        """The integrator of this run."""
        return METHODS[self.integrator]

    @property
    def h(self) -> float:
        """Integrator step [s]."""
        return self.dt / self.substeps

    @property
    def nv(self) -> int:
        """Number of joints."""
        return self.plant.arm.nv


def simulate(
    plant, controller, t_final: float, dt: float = 1e-3, *,
    q0=None, dq0=None, theta0=None, dtheta0=None, z0=None,
    observers: Sequence = (), loads: Sequence = (), sensors: Sensors | None = None,
    integrator: str = DEFAULT_INTEGRATOR, substeps: int = 1, rtol: float = 1e-9,
    atol: float = 1e-11, max_velocity: float = 1e3, torque_limit=None,
    progress: bool = False, compiled="auto",
) -> SimResult:  # fmt: skip
    """Run a sampled-data simulation and return its :class:`SimResult`.

    Parameters
    ----------
    plant : RigidPlant or FlexibleJointPlant
    controller : Controller
        Computes τ_c each step (see :class:`fjr_pin.loop.protocols.Controller`).
    t_final : float
        Duration [s]; the run has round(t_final/dt) steps and t_final/dt + 1 samples.
    dt : float
        Control period [s] (zero-order hold of τ_m and of the loads).
    q0, dq0, theta0, dtheta0, z0 : array_like, optional
        Initial state (see the plant's ``initial_state``; θ0 defaults to the static
        spring deflection q0 + K⁻¹g(q0)).
    observers : sequence of Observer
        Run every step before the controller; an output ``"tau_comp"`` is
        subtracted from τ_c (τ_m = τ_c − Σ tau_comp, eq. 26).
    loads : sequence of PointForce / JointTorque
        External loads, τ_ext = Σ Jᵀ F, sampled at dt.
    sensors : Sensors, optional
        Noise, quantisation, bias and delay; default ideal (measurements = true
        state). The noise of the whole run is drawn up front from the seed.
    integrator : {"semi-implicit", "fast", "symplectic", "implicit", "rk4", "radau", "bdf"}
        A name of :data:`METHODS` (described there). The default ``"implicit"``
        (CNAB2, compiled) has no ω_max·h limit: it needs no substeps on any arm.
        ``"semi-implicit"`` (former name ``"fast"``, the default before) and
        ``"symplectic"`` need ω_max·h < 2 (substeps on light, stiff wrists).
        ``"radau"``/``"bdf"`` (tolerances ``rtol``/``atol``) are the accuracy reference.
    substeps : int
        Integrator steps per control period (every fixed-step scheme and rk4); the
        compiled loop runs substeps = 1 only. ``"implicit"`` needs none (1).
    max_velocity : float
        A |velocity| above this [rad/s] counts as divergence.
    torque_limit : float or array_like, optional
        Saturate |τ_m| at this [N·m].
    progress : bool
        Show a tqdm progress bar.
    compiled : {"auto", True, False}
        ``"auto"``: the compiled loop of :mod:`fjr_pin.loop.fast` (one numba kernel per
        step) when the configuration allows it (a compiled integrator, substeps = 1,
        a built-in plant and friction model, components with ``compiled_spec``),
        else the Python loop, with one :class:`CompiledFallbackWarning` naming the
        component and why (also in ``meta["fallback_reason"]``); both loops give the
        same results, bit for bit.
        ``False`` forces the Python loop; ``True`` requires the compiled one
        (ParameterError with the reason if it cannot run).
    """
    spec = run_spec(
        plant, controller, t_final, dt, observers=observers, loads=loads, sensors=sensors,
        integrator=integrator, substeps=substeps, rtol=rtol, atol=atol,
        max_velocity=max_velocity, torque_limit=torque_limit, progress=progress,
        compiled=compiled,
    )  # fmt: skip
    _bind_components(spec)
    x = spec.plant.initial_state(q0=q0, dq0=dq0, theta0=theta0, dtheta0=dtheta0, z0=z0)
    bar = _progress_bar(spec)
    try:
        run, why = _prepare_compiled(spec, x)
        rec = run_python(spec, x, bar) if run is None else run_compiled(spec, run, x, bar)
    finally:
        if bar is not None:
            bar.close()
    t_axis = np.arange(spec.n_steps + 1) * spec.dt
    meta = _meta(spec, run is not None, why)
    describe = getattr(spec.controller, "result_meta", None)  # e.g. fp.reactions: trigger time
    if callable(describe):
        meta["reaction"] = describe()
    return SimResult(t=t_axis, signals=rec, meta=meta)


def run_spec(
    plant, controller, t_final, dt, *, observers=(), loads=(), sensors=None,
    integrator=DEFAULT_INTEGRATOR, substeps=1, rtol=1e-9, atol=1e-11, max_velocity=1e3,
    torque_limit=None, progress=False, compiled="auto",
) -> RunSpec:  # fmt: skip
    """Check :func:`simulate`'s arguments once; the :class:`RunSpec` of the run."""
    _check_components(plant, controller)
    n = plant.arm.nv
    dt = positive_scalar(dt, "dt", "s")
    t_final = positive_scalar(t_final, "t_final", "s")
    max_velocity = positive_scalar(max_velocity, "max_velocity", "rad/s")
    integrator = integrator_name(integrator)
    if compiled not in ("auto", True, False):
        raise ParameterError(f"compiled: expected 'auto', True or False, got {compiled!r}.")
    if int(substeps) != substeps or substeps < 1:
        raise ParameterError(f"substeps: expected an integer >= 1, got {substeps!r}.")
    n_steps = _step_count(t_final, dt)
    observers, loads = tuple(observers), tuple(loads)
    names = check_observers(observers, dt)
    for load in loads:
        load.check(plant.arm)
    limit = None
    if torque_limit is not None:
        limit = joint_vector(torque_limit, n, "torque_limit", "N*m", positive=True)
    return RunSpec(
        plant, controller, observers, names, loads, sensors or Sensors(), dt, n_steps,
        integrator, int(substeps), rtol, atol, max_velocity, limit, compiled, bool(progress),
    )  # fmt: skip


def _check_components(plant, controller) -> None:
    if not isinstance(plant, Plant):
        raise ParameterError(
            f"plant: expected a fjr_pin.RigidPlant or fjr_pin.FlexibleJointPlant, got "
            f"{type(plant).__name__}. Fix: e.g. FlexibleJointPlant(RobotArm.from_name('panda'), "
            "FlexibleJoints(1e4, 0.5))."
        )
    if not callable(getattr(controller, "command", None)) or not callable(
        getattr(controller, "reset", None)
    ):
        raise ParameterError(
            f"controller: expected an object with reset(step) and command(step) (see "
            f"fjr_pin.loop.protocols.Controller), got {type(controller).__name__}. Fix: e.g. "
            "fjr_pin.MotorPD(kp, kd, q_des) or fjr_pin.JointPDGravity(kp, kd, q_des)."
        )


def _step_count(t_final: float, dt: float) -> int:
    n_steps = int(round(t_final / dt))
    if n_steps < 1:
        raise ParameterError(
            f"t_final = {t_final} s is shorter than one control period dt = {dt} s. "
            "Fix: t_final >= dt."
        )
    if abs(n_steps * dt - t_final) > 1e-9 * max(1.0, t_final):
        warnings.warn(
            f"t_final = {t_final} s is not a multiple of dt = {dt} s; the run lasts "
            f"{n_steps} steps = {n_steps * dt:g} s.",
            stacklevel=4,  # simulate's caller
        )
    return n_steps


def _progress_bar(spec: RunSpec):
    if not spec.progress:
        return None
    from tqdm.auto import tqdm

    desc = f"simulate {spec.plant.arm.name}"
    return tqdm(total=spec.n_steps, unit="step", desc=desc, mininterval=0.5)


def _meta(spec: RunSpec, compiled: bool, fallback_reason: str | None = None) -> dict:
    plant = spec.plant
    meta = {
        "robot": plant.arm.name,
        "joint_names": plant.arm.joint_names,
        "plant": type(plant).__name__,
        "dt": spec.dt,
        "t_final": spec.n_steps * spec.dt,
        "integrator": spec.integrator,
        "substeps": spec.substeps,
        "controller": repr(spec.controller),
        "observers": list(spec.names),
        "loads": [repr(ld) for ld in spec.loads],
        "friction": repr(plant.friction),
        "compiled": compiled,
        "fallback_reason": None if compiled else fallback_reason,
    }
    if plant.flexible:
        meta.update(
            stiffness=plant.K.tolist(), motor_inertia=plant.B.tolist(), damping=plant.D.tolist()
        )
    return meta


# --------------------------------------------------------------------------- one step


def measure_step(spec: RunSpec, x, k: int, tau_prev, sensing=None):
    """(StepData, true Measurement, model terms at the true state) at step k.

    The sensors measure the true state (``sensing`` the run's
    :class:`~fjr_pin.loop.sensors.SensorRun`; None with ideal sensors); the components'
    terms are at the measured state.
    """
    plant, arm = spec.plant, spec.plant.arm
    t = k * spec.dt
    q, v = plant.positions(x)
    terms_true = arm.terms_unchecked(q, v)
    if plant.flexible:
        _, _, th, w, _ = plant.split(x)
        true = Measurement(t, q, v, th, w, plant.joint_torque(x))
    else:
        true = Measurement(t, q, v)
    ideal = spec.sensors.ideal
    meas = true if ideal else sensing.measure(k, true)
    terms = terms_true if ideal else arm.terms_unchecked(meas.q, meas.dq)
    step = StepData(k, t, spec.dt, meas, terms, tau_prev, bool(plant.flexible))
    return step, true, terms_true


def sensor_run(spec: RunSpec):
    """The :class:`~fjr_pin.loop.sensors.SensorRun` of the run (None with ideal sensors)."""
    if spec.sensors.ideal:
        return None
    return spec.sensors.run(spec.nv, bool(spec.plant.flexible), spec.n_steps + 1)


def _bind_components(spec: RunSpec) -> None:
    """Tell the components which plant they run on (their optional ``bind(plant)``)."""
    for component in (spec.controller, *spec.observers):
        bind = getattr(component, "bind", None)
        if callable(bind):
            bind(spec.plant)


def _reset_components(spec: RunSpec, step: StepData) -> None:
    spec.controller.reset(step)
    for o in spec.observers:
        o.reset(step)


def _run_observers(spec: RunSpec, step: StepData, outputs: dict, N: int) -> np.ndarray:
    """Update every observer, record its outputs; Σ tau_comp [N·m]."""
    comp = np.empty(spec.nv)
    comp_reset_into(comp)
    for o, name in zip(spec.observers, spec.names, strict=True):
        out = o.update(step)
        for key, value in out.items():
            full = f"{name}.{key}"
            if full not in outputs:
                value = np.asarray(value, dtype=float)
                outputs[full] = np.zeros((N, *value.shape))
            outputs[full][step.k] = value
        if "tau_comp" in out:
            tau_comp = np.broadcast_to(np.asarray(out["tau_comp"], dtype=float), comp.shape)
            comp_add_into(comp, as_float(tau_comp))
    return comp


def _motor_torque(spec: RunSpec, step: StepData, comp) -> tuple[np.ndarray, np.ndarray]:
    """(τ_c, τ_m): the controller's command and the saturated motor torque [N·m]."""
    n = spec.nv
    tau_c = np.asarray(spec.controller.command(step), dtype=float)
    tau_m = np.empty(n)
    limit = spec.limit if spec.limit is not None else comp
    if tau_c.shape != (n,) or not command_torque_into(
        as_float(tau_c), comp, limit, spec.limit is not None, tau_m
    ):
        raise bad_command(spec.controller, tau_c, step.t, n)
    return tau_c, tau_m


def _record(spec, layout, row, x, true, meas, tau_c, tau_m, tau_ext) -> None:
    tau_j = true.tau_j if true.tau_j is not None else np.zeros(0)
    record_sample_into(
        row, as_float(x), tau_m, as_float(tau_c), as_float(tau_ext), as_float(tau_j),
        layout.n, layout.flexible, layout.nz, layout.col_z,
    )  # fmt: skip
    for j, key in enumerate(layout.meas_keys):
        c = layout.col_meas + j * layout.n
        row[c : c + layout.n] = getattr(meas, key)


def run_python(spec: RunSpec, x, bar=None) -> dict[str, np.ndarray]:
    """The reference loop (any component, sensor model and integrator); the signals."""
    plant, n_steps = spec.plant, spec.n_steps
    N = n_steps + 1
    layout = RecordingLayout.of(plant, spec.sensors.ideal)
    R = np.zeros((N, layout.width))
    outputs: dict[str, np.ndarray] = {}
    sensing = sensor_run(spec)
    advance = spec.method.advance
    tau_prev = np.zeros(spec.nv)
    with ExitStack() as first:
        first.enter_context(
            slow_notice("compiling (or loading) the kernels the Python loop calls …")
        )
        for k in range(N):
            step, true, terms_true = measure_step(spec, x, k, tau_prev, sensing)
            if k == 0:
                _reset_components(spec, step)
            if k == 1:
                first.close()  # numba compiled what the first step calls
            comp = _run_observers(spec, step, outputs, N)
            tau_c, tau_m = _motor_torque(spec, step, comp)
            tau_ext = external_torque(spec.loads, plant.arm, true.q, step.t, true.dq, k, spec.dt)
            _record(spec, layout, R[k], x, true, step.meas, tau_c, tau_m, tau_ext)
            if k == n_steps:
                record_friction_into(R[k], continuous_friction(plant, x), spec.nv)
                break
            x_old = x
            x, tau_f = advance(spec, x, tau_m, tau_ext, terms_true, step.t)
            record_friction_into(R[k], as_float(tau_f), spec.nv)
            check_state(spec, x, x_old, step.t + spec.dt)
            tau_prev = tau_m
            if bar is not None:
                bar.update(1)
    rec = layout.signals(R)
    rec.update(outputs)
    return rec


class CompiledFallbackWarning(UserWarning):
    """``compiled="auto"`` ran the Python loop; the message says which component and why."""


def _prepare_compiled(spec: RunSpec, x):
    """(the :class:`fjr_pin.loop.fast.CompiledRun` of this run or None, why not).

    Resets the components at k = 0 when it prepares one. With ``compiled="auto"`` a
    fallback to the Python loop is announced by one :class:`CompiledFallbackWarning`.
    """
    if spec.compiled is False:
        return None, "compiled=False"
    why = python_component(spec.controller, spec.observers)
    if why is not None and spec.compiled == "auto":  # the compiled kernels are not needed
        _fallback_warning(why)
        return None, why
    with slow_notice("loading the compiled loop's kernels …"):
        from fjr_pin.loop import fast
    why = fast.unsupported_reason(spec)
    run = None
    if why is None:
        sensing = sensor_run(spec)
        with slow_notice(fast.COMPILING_NOTICE):  # empty caches: on two cores
            compile_cold_kernels(spec)
        step0, _, _ = measure_step(spec, x, 0, np.zeros(spec.nv), sensing)
        _reset_components(spec, step0)
        run, why = fast.prepare(spec, sensing)
    if why is not None and spec.compiled is True:
        raise ParameterError(
            f"compiled=True but the compiled loop cannot run this configuration: {why}. "
            "Fix: compiled='auto' (falls back to the Python loop)."
        )
    if why is not None:
        _fallback_warning(why)
    return run, why


def _fallback_warning(why: str) -> None:
    warnings.warn(
        f"fjr-pin: running the Python loop (the reference; tens of times slower): {why}.",
        CompiledFallbackWarning,
        stacklevel=4,  # simulate's caller
    )


def run_compiled(spec: RunSpec, run, x, bar=None) -> dict[str, np.ndarray]:
    """The compiled loop of :mod:`fjr_pin.loop.fast` on a prepared run; the signals."""
    from fjr_pin.loop import fast

    plant = spec.plant
    status, k = run.run(x, spec.loads, plant.arm, spec.dt, bar)
    t = k * spec.dt
    for j, o in enumerate(spec.observers):  # their state at the last step run, as the
        c0, c1 = run.out_cols[j]  # Python loop leaves it (also when stopping early)
        o.compiled_sync(run.obs_state(j).copy(), run.R[k, c0:c1].copy(), k)
    sync = getattr(spec.controller, "compiled_sync", None)  # e.g. a reaction's latched times
    if callable(sync):
        sync(run.F[slice(*run.blocks["cst"])].copy())
    rec = run.signals(plant)
    for o, name in zip(spec.observers, spec.names, strict=True):
        finish = getattr(o, "compiled_finish", None)  # outputs the kernel leaves out
        if callable(finish):
            finish(rec, np.arange(spec.n_steps + 1) * spec.dt, name, k)
    if status == fast.STATUS_BAD_COMMAND:
        raise bad_command(spec.controller, run.V[fast.V_TAU_C].copy(), t, spec.nv)
    if status == fast.STATUS_DIVERGED:
        check_state(spec, run.x_new.copy(), run.x.copy(), t + spec.dt)
    rec["tau_f"][spec.n_steps] = continuous_friction(plant, run.x.copy())
    if bar is not None:
        bar.update(spec.n_steps - bar.n)
    return rec


def continuous_friction(plant, x) -> np.ndarray:
    """τ_f = −F(v, z) at the state x [N·m] (what the continuous schemes record)."""
    if plant.friction is None:
        return np.zeros(plant.nv)
    parts = plant.split(x)
    vel, z = (parts[3], parts[4]) if plant.flexible else (parts[1], parts[2])
    return -plant.friction.force(vel, z)


# --------------------------------------------------------------------------- divergence


def check_state(spec: RunSpec, x, x_old, t: float) -> None:
    """Raise :class:`DivergenceError` naming the signal and joint if x is not valid."""
    plant, max_velocity = spec.plant, spec.max_velocity
    if state_is_valid(as_float(x), plant.nv, plant.flexible, max_velocity):
        return
    bad = _first_bad_entry(plant, x, max_velocity)
    if bad is None:
        return
    bad_key, bad_joint = bad
    signal = {"dq": "dq", "dtheta": "theta_dot", "q": "q", "theta": "theta", "z": "z"}[bad_key]
    names = plant.arm.joint_names
    jname = names[bad_joint % len(names)]
    value = x[plant.layout[bad_key]][bad_joint]
    raise DivergenceError(
        f"simulation diverged at t = {t:.4f} s: signal {signal} of joint {jname!r} = {value:.4g}"
        f" (limit {max_velocity:g} rad/s for velocities, finite for all)."
        f"{_divergence_cause(spec, x_old)}",
        time=t,
        signal=signal,
    )


def _first_bad_entry(plant, x, max_velocity):
    """(layout key, index) of the first non-finite or too fast state entry, or None."""
    finite = np.isfinite(x)
    for key, sl in plant.layout.items():
        seg = x[sl]
        if seg.size == 0:
            continue
        mask = ~finite[sl]
        if key in ("dq", "dtheta"):
            mask = mask | (np.abs(np.nan_to_num(seg, nan=np.inf)) > max_velocity)
        if mask.any():
            return key, int(np.argmax(mask))
    return None


def _divergence_cause(spec: RunSpec, x_old) -> str:
    """The likely cause, for a scheme with a step-size limit (ω_max·h) or none."""
    if spec.method.stiff_stable and spec.plant.flexible:
        return (
            f" The {spec.integrator!r} scheme has no omega_max*h limit for the joint "
            "springs, so the closed loop itself is probably unstable: check the "
            "controller and observer gains and the loads."
        )
    if spec.method.step_limit is None:
        return ""
    try:
        omega = spec.plant.max_frequency(x_old)
    except Exception:  # the last good state may already be extreme
        return ""
    if not np.isfinite(omega):
        return ""
    wh = omega * spec.h
    if wh >= 0.9 * spec.method.step_limit:
        return substep_advice(spec.plant.arm, spec.plant.positions(x_old)[0], omega, spec.h)
    return (
        f" omega_max*h = {wh:.2f} is within the scheme's limit, so the closed loop itself "
        "is probably unstable: check the controller and observer gains and the loads."
    )
