"""Joint friction models: Coulomb + viscous (report eq. 24), Stribeck, sigmoid, LuGre.

Every model returns F, the friction torque in the classic curve sense: it has the
sign of the velocity when sliding (F = fc sign(v) + fv v). The plant applies
τ_f = −F, i.e. friction opposes motion (DESIGN.md's τ_f in eq. 21/23).

Each equation is written once, as a module-level *kernel*: a pure function on float
arrays (one entry per joint) that uses only numpy operations numba's nopython mode
supports, so :func:`numba.njit` can compile it unchanged. The kernels call each other
by their global names; to compile them, jit them in the order of :data:`KERNELS`
into a namespace where the already-jitted ones replace the plain ones (the test
suite does exactly that). The frozen dataclasses validate the parameters and call
the kernels.

The fixed-step interface used by the fast semi-implicit plant step:

``linearize(v, z, h) -> (F0, F1)``
    Over a step of length h that starts at velocity v and friction state z, the
    friction torque as an affine function of the end-of-step velocity v⁺:
    F(v⁺) = F0 + F1 v⁺ with F1 >= 0, so the integrator treats F1 as extra damping
    (implicitly) and the stiff friction stays stable.
``advance(v_new, v, z, h) -> z_new``
    The state at the end of the step, consistent with ``linearize``.

LuGre, discrete scheme (backward Euler on z, the nonlinear factor |v|/g(v) frozen at
the start velocity v; the displacement over the step is h v⁺ as in semi-implicit
Euler)::

    z⁺ = z + h (v⁺ − σ0 |v| z⁺ / g(v))   =>   z⁺ = (z + h v⁺) / d,
    d  = 1 + h σ0 |v| / g(v)  (>= 1),
    F  = σ0 z⁺ + σ1 (z⁺ − z)/h + σ2 v⁺
       = [(σ0 + σ1/h) z/d − σ1 z/h] + [(σ0 h + σ1)/d + σ2] v⁺  =  F0 + F1 v⁺.

Properties: |1/d| <= 1 (the z update is unconditionally stable); at constant
velocity (v⁺ = v ≠ 0) the fixed point is z = h v/(d − 1) = g(v) sign(v)/σ0, the exact
continuous steady state, so the steady force is exactly the Stribeck curve; in
sticking (v → 0, d → 1) z⁺ = z + h v⁺ and σ0 acts as an implicit spring (with σ1 an
implicit damper), so the stick phase is backward Euler on a mass–spring–damper and is
stable for any σ0, σ1 >= 0 and h.
An exponential integrator (z⁺ = z e^{−a} + h v⁺ (1 − e^{−a})/a, a = d − 1) has the same
interface and the same fixed point, but no better bound on |z| (see
:func:`lugre_advance`) and costs an exp per joint, so backward Euler is used.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import ClassVar

import numpy as np
from numba.extending import register_jitable

from fjr_pin.errors import ParameterError
from fjr_pin.validation import joint_vector, positive_scalar, show_value, state_vector

__all__ = [
    "GAZ_PANDA_SIGMOID",
    "KERNELS",
    "CoulombViscous",
    "FrictionModel",
    "LuGre",
    "Sigmoid",
    "Stribeck",
    "sigmoid_curve",
    "sigmoid_slope",
    "lugre_advance",
    "lugre_advance_at",
    "lugre_denominator",
    "lugre_force",
    "lugre_g",
    "lugre_linearize",
    "lugre_linearize_at",
    "lugre_steady_state",
    "lugre_step_force",
    "lugre_zdot",
    "FRICTION_CUSTOM",
    "FRICTION_CURVE",
    "FRICTION_LUGRE",
    "FRICTION_NONE",
    "friction_is_set_valued",
    "friction_solve_joint",
    "friction_advance_into",
    "friction_linearize_into",
    "friction_table",
    "smooth_sign",
    "stribeck_curve",
    "stribeck_linearize",
    "stribeck_magnitude",
]


# --------------------------------------------------------------------------- kernels
# Pure functions on float arrays (scalars broadcast as in numpy). Only numpy
# operations that numba's nopython mode supports. Units: v [rad/s], z [rad],
# forces [N·m], sigma0 [N·m/rad], sigma1, sigma2, fv [N·m·s/rad], vs, eps [rad/s], h [s].


@register_jitable
def smooth_sign(v, eps):
    """sign(v) (with sign(0) = 0) where eps == 0, tanh(v/eps) where eps > 0.

    The smooth sign is the optional regularisation of eq. (24) for analysis;
    |tanh(v/ε) − sign(v)| <= 2 exp(−2|v|/ε) → 0 as ε → 0 for v ≠ 0.
    """
    safe_eps = np.where(eps > 0.0, eps, 1.0)
    return np.where(eps > 0.0, np.tanh(v / safe_eps), np.sign(v))


@register_jitable
def stribeck_magnitude(v, fc, fs, vs, delta):
    """Stribeck magnitude fc + (fs − fc) exp(−|v/vs|^delta) [N·m] (>= fc, = fs at v = 0)."""
    return fc + (fs - fc) * np.exp(-(np.abs(v / vs) ** delta))


@register_jitable
def stribeck_curve(v, fc, fs, vs, fv, delta, eps):
    """Stribeck curve F = [fc + (fs − fc) exp(−|v/vs|^δ)] s(v) + fv v [N·m].

    s(v) = :func:`smooth_sign`. With fs = fc this is the Coulomb + viscous law,
    report eq. (24): F = fc sign(v) + fv v.
    """
    return stribeck_magnitude(v, fc, fs, vs, delta) * smooth_sign(v, eps) + fv * v


@register_jitable
def stribeck_linearize(v, fc, fs, vs, fv, delta, eps):
    """(F0, F1) with F(v⁺) ≈ F0 + F1 v⁺ over a step starting at v, F1 >= 0.

    Without smoothing (eps = 0): the Coulomb/Stribeck part is explicit at v
    (sign(0) = 0) and the viscous part implicit, F0 = S(v) sign(v), F1 = fv.
    With eps > 0: the smooth Coulomb/Stribeck part C(v) = S(v) tanh(v/ε) is
    linearised at v with its slope clipped at 0 (the Stribeck slope is negative
    near vs): F(v⁺) = C(v) + c (v⁺ − v) + fv v⁺, c = max(C'(v), 0), so
    F0 = C(v) − c v, F1 = fv + c.
    """
    mag = stribeck_magnitude(v, fc, fs, vs, delta)
    s = smooth_sign(v, eps)
    smooth = eps > 0.0
    safe_eps = np.where(smooth, eps, 1.0)
    safe_v = np.where(v == 0.0, 1.0, v)
    # C'(v) = S'(v) tanh(v/ε) + S(v) (1 − tanh²(v/ε))/ε, with
    # S'(v) tanh(v/ε) = −(fs − fc) δ |v/vs|^δ exp(−|v/vs|^δ) · tanh(v/ε)/v  (finite at v = 0).
    th = np.tanh(v / safe_eps)
    r = np.abs(v / vs) ** delta
    tanh_over_v = np.where(v == 0.0, 1.0 / safe_eps, th / safe_v)
    dmag_s = -(fs - fc) * delta * r * np.exp(-r) * tanh_over_v
    dcoul = dmag_s + mag * (1.0 - th * th) / safe_eps
    slope = np.where(smooth, np.maximum(dcoul, 0.0), 0.0)
    f0 = mag * s - slope * v
    f1 = fv + slope
    return f0, f1


@register_jitable
def lugre_g(v, fc, fs, vs):
    """LuGre g(v) = fc + (fs − fc) exp(−(v/vs)²) [N·m] (the Stribeck magnitude, δ = 2)."""
    return stribeck_magnitude(v, fc, fs, vs, 2.0)


@register_jitable
def lugre_zdot(v, z, sigma0, fc, fs, vs):
    """Bristle dynamics ż = v − σ0 |v| z / g(v) [rad/s]."""
    return v - sigma0 * np.abs(v) * z / lugre_g(v, fc, fs, vs)


@register_jitable
def lugre_force(v, z, sigma0, sigma1, sigma2, fc, fs, vs):
    """Continuous LuGre force F = σ0 z + σ1 ż + σ2 v [N·m]."""
    return sigma0 * z + sigma1 * lugre_zdot(v, z, sigma0, fc, fs, vs) + sigma2 * v


@register_jitable
def lugre_steady_state(v, sigma2, fc, fs, vs):
    """LuGre force at constant velocity: g(v) sign(v) + σ2 v [N·m] (a Stribeck curve)."""
    return stribeck_curve(v, fc, fs, vs, sigma2, 2.0, 0.0)


@register_jitable
def lugre_denominator(v, h, sigma0, fc, fs, vs):
    """d = 1 + h σ0 |v| / g(v) (>= 1) of the backward-Euler bristle step."""
    return 1.0 + h * sigma0 * np.abs(v) / lugre_g(v, fc, fs, vs)


@register_jitable
def lugre_linearize(v, z, h, sigma0, sigma1, sigma2, fc, fs, vs):
    """(F0, F1): the discrete LuGre force over a step as F0 + F1 v⁺ (see module doc).

    F1 = (σ0 h + σ1)/d + σ2 >= 0,  F0 = (σ0 + σ1/h) z/d − σ1 z/h.
    """
    return lugre_linearize_at(
        lugre_denominator(v, h, sigma0, fc, fs, vs), z, h, sigma0, sigma1, sigma2
    )


@register_jitable
def lugre_linearize_at(d, z, h, sigma0, sigma1, sigma2):
    """(F0, F1) of :func:`lugre_linearize` given its denominator d (:func:`lugre_denominator`
    at the start velocity): a step that needs d again (:func:`lugre_advance_at`) computes
    its exp once."""
    f0 = (sigma0 + sigma1 / h) * z / d - sigma1 * z / h
    f1 = (sigma0 * h + sigma1) / d + sigma2
    return f0, f1


@register_jitable
def lugre_advance(v_new, v, z, h, sigma0, fc, fs, vs):
    """Backward-Euler bristle step z⁺ = (z + h v⁺)/d, d frozen at the start velocity v.

    Bound on |z| (g_max = fs, the bristle limit of the continuous model). With
    e = max(0, |z| − fs/σ0) the excess over the bound::

        |z⁺| <= (|z| + h|v⁺|)/d  and  (fs/σ0) d = fs/σ0 + h|v| fs/g(v) >= fs/σ0 + h|v|,

    hence::

        e⁺ <= [e + h (|v⁺| − |v| fs/g(v))⁺] / d <= e/d + h (|v⁺| − |v|)⁺.

    So a state inside the bound stays inside whenever |v⁺| <= |v| fs/g(v) (in
    particular for any sequence of non-increasing speed, signs arbitrary), an excess
    decays by 1/d per step, and an accelerating step can add at most h (|v⁺| − |v|).
    No scheme whose force is affine in v⁺ can do better for *every* v⁺: F affine in
    v⁺ makes z⁺ affine in v⁺, hence unbounded in v⁺. In the plant v⁺ − v = O(h), so
    the excess is O(h²·acceleration) per step.
    """
    return lugre_advance_at(lugre_denominator(v, h, sigma0, fc, fs, vs), v_new, z, h)


@register_jitable
def lugre_advance_at(d, v_new, z, h):
    """z⁺ = (z + h v⁺)/d of :func:`lugre_advance` given its denominator d."""
    return (z + h * v_new) / d


@register_jitable
def lugre_step_force(v_new, z_new, z, h, sigma0, sigma1, sigma2):
    """Discrete LuGre force over a step: σ0 z⁺ + σ1 (z⁺ − z)/h + σ2 v⁺ [N·m].

    Equals F0 + F1 v⁺ of :func:`lugre_linearize` when z⁺ comes from :func:`lugre_advance`.
    """
    return sigma0 * z_new + sigma1 * (z_new - z) / h + sigma2 * v_new


#: Kernel names in dependency order (each calls only names before it).
KERNELS = (
    "smooth_sign",
    "stribeck_magnitude",
    "stribeck_curve",
    "stribeck_linearize",
    "lugre_g",
    "lugre_zdot",
    "lugre_force",
    "lugre_steady_state",
    "lugre_denominator",
    "lugre_linearize_at",
    "lugre_linearize",
    "lugre_advance_at",
    "lugre_advance",
    "lugre_step_force",
)


# ------------------------------------------------------------ per-joint dispatch
# The compiled plant step (fjr_pin.physics.plant, fjr_pin.loop.fast) calls the kernels above one
# joint at a time on scalars, through these two dispatchers. A model is described
# to them by a kind code and a (6, n) parameter table (see :func:`friction_table`).

#: No friction (F = 0).
FRICTION_NONE = 0
#: A static curve (Coulomb + viscous or Stribeck): table rows fc, fs, vs, fv, delta, eps.
FRICTION_CURVE = 1
#: LuGre: table rows sigma0, sigma1, sigma2, fc, fs, vs.
FRICTION_LUGRE = 2
#: Any other model: its own Python ``linearize``/``advance`` are used.
FRICTION_CUSTOM = -1


@register_jitable
def _lugre_linearize_joint(table, i, v, z, h, dens):
    """(F0, F1) of joint i's LuGre row of ``table`` at (v, z); its denominator d is left
    in dens[i] (when dens is not None) for :func:`friction_advance_into` of the step."""
    d = lugre_denominator(v, h, table[0, i], table[3, i], table[4, i], table[5, i])
    if dens is not None:
        dens[i] = d
    return lugre_linearize_at(d, z, h, table[0, i], table[1, i], table[2, i])


@register_jitable
def friction_linearize_into(kind, table, v, z, h, f0, f1, curves=True, dens=None):
    """Write F0, F1 of the step (see ``linearize``) per joint into f0, f1 [N·m, N·m·s/rad].

    ``kind``/``table`` from :func:`friction_table`; v [rad/s] and z [rad] per joint.
    ``curves``: None when ``kind`` is known not to be FRICTION_CURVE (a compiled caller
    then does not compile the curve's law; numba prunes ``is None`` branches).
    ``dens``: an n-vector that receives LuGre's denominators d (for
    :func:`friction_advance_into` of the same step: one exp per joint, not two).
    """
    n = v.shape[0]
    for i in range(n):
        if kind == FRICTION_LUGRE:
            a, b = _lugre_linearize_joint(table, i, v[i], z[i], h, dens)
        elif curves is not None and kind == FRICTION_CURVE:
            a, b = stribeck_linearize(
                v[i], table[0, i], table[1, i], table[2, i], table[3, i], table[4, i], table[5, i]
            )
        else:
            a, b = 0.0, 0.0
        f0[i] = a
        f1[i] = b


@register_jitable
def friction_advance_into(kind, table, v_new, v, z, h, z_new, dens=None):
    """Write the friction state after the step (see ``advance``) into z_new [rad].

    ``dens``: LuGre's denominators at v, as :func:`friction_linearize_into` or
    :func:`friction_solve_joint` left them for this step (the same numbers, not
    computed again); None computes them.
    """
    if kind == FRICTION_LUGRE:
        for i in range(v.shape[0]):
            if dens is not None:
                z_new[i] = lugre_advance_at(dens[i], v_new[i], z[i], h)
            else:
                z_new[i] = lugre_advance(
                    v_new[i], v[i], z[i], h, table[0, i], table[3, i], table[4, i], table[5, i]
                )


@register_jitable
def friction_solve_joint(kind, table, i, m, r, v, z, h, dens=None):
    """Velocity and friction of one joint over a step: solve m v⁺ = r − h F(v⁺).

    m [kg·m²] is the joint's effective inertia in the step (e.g. B + hD), r [N·m·s]
    the momentum it would have at the end of the step without friction, v [rad/s]
    and z the start velocity and friction state. Returns (v⁺, F) with F [N·m].

    * LuGre and smoothed curves: F is affine in v⁺ (``linearize``), so
      v⁺ = (r − h F0)/(m + h F1).
    * Coulomb/Stribeck with the exact sign (eps = 0): friction is set-valued at rest,
      F ∈ [−fs, fs] when v⁺ = 0. Backward Euler of that inclusion: the joint sticks
      (v⁺ = 0, F = r/h) when the friction impulse h·fs can stop it, |r| <= h fs;
      otherwise it slides with F = S(|v|) sign(r) + fv v⁺, S the Stribeck magnitude
      at the start speed (fs at rest, so break-away is continuous). An explicit sign
      instead makes a joint held below fc chatter around zero and creep.

    ``dens``: an n-vector that receives LuGre's denominator d of joint i (for
    :func:`friction_advance_into` of the same step).
    """
    if kind == FRICTION_CURVE and table[5, i] == 0.0:
        fc, fs, vs, fv, delta = table[0, i], table[1, i], table[2, i], table[3, i], table[4, i]
        if abs(r) <= h * fs:
            return 0.0, r / h
        mag = stribeck_magnitude(v, fc, fs, vs, delta)
        sgn = 1.0 if r > 0.0 else -1.0
        v_new = (r - h * mag * sgn) / (m + h * fv)
        return v_new, mag * sgn + fv * v_new
    if kind == FRICTION_LUGRE:
        f0, f1 = _lugre_linearize_joint(table, i, v, z, h, dens)
    elif kind == FRICTION_CURVE:
        f0, f1 = stribeck_linearize(
            v, table[0, i], table[1, i], table[2, i], table[3, i], table[4, i], table[5, i]
        )
    else:
        f0, f1 = 0.0, 0.0
    v_new = (r - h * f0) / (m + h * f1)
    return v_new, f0 + f1 * v_new


@register_jitable
def friction_is_set_valued(kind, table) -> bool:
    """True when some joint has exact-sign Coulomb/Stribeck friction (sticks at rest)."""
    if kind != FRICTION_CURVE:
        return False
    for i in range(table.shape[1]):
        if table[5, i] == 0.0:
            return True
    return False


def friction_table(model, n: int) -> tuple[int, np.ndarray]:
    """(kind, table): the compiled description of a friction model for n joints.

    ``None`` gives FRICTION_NONE; CoulombViscous/Stribeck FRICTION_CURVE; LuGre
    FRICTION_LUGRE; any other object FRICTION_CUSTOM (its table is empty).
    """
    table = np.zeros((6, n))
    if model is None:
        return FRICTION_NONE, table
    if type(model) in (CoulombViscous, Stribeck):
        b = model.broadcast(n)
        for row, value in enumerate(b._curve_params()):
            table[row] = value
        return FRICTION_CURVE, table
    if type(model) is LuGre:
        b = model.broadcast(n)
        for row, name in enumerate(("sigma0", "sigma1", "sigma2", "fc", "fs", "vs")):
            table[row] = getattr(b, name)
        return FRICTION_LUGRE, table
    return FRICTION_CUSTOM, table


# --------------------------------------------------------------------------- models
@dataclass(frozen=True, eq=False, repr=False)
class FrictionModel:
    """Base of the friction models: validation, broadcasting and the common interface.

    Parameters are scalars (the same for every joint) or 1-D arrays with one entry
    per joint; array parameters are stored read-only. ``broadcast(n)`` returns the
    same model with every parameter a length-``n`` array.
    """

    #: Number of friction states per joint.
    n_states: ClassVar[int] = 0
    #: Per field: (unit, constraint, meaning); constraint in {"positive", "nonnegative", ""}.
    _spec: ClassVar[dict[str, tuple[str, str, str]]] = {}

    def __post_init__(self) -> None:
        names = [f.name for f in fields(self)]
        n, n_from = None, ""
        for name in names:
            shape = np.shape(getattr(self, name))
            if len(shape) > 1:
                raise ParameterError(
                    f"{name} [{self._spec[name][0]}]: expected a scalar or a 1-D array (one "
                    f"entry per joint), got shape {shape}. Fix: pass a flat array."
                )
            if len(shape) == 1 and n is None:
                n, n_from = shape[0], name
        for name in names:
            unit, rule, _ = self._spec[name]
            value = getattr(self, name)
            kwargs = {"positive": rule == "positive", "nonnegative": rule == "nonnegative"}
            if np.ndim(value) == 0:
                checked = float(joint_vector(value, 1, name, unit, **kwargs)[0])
            else:
                try:
                    checked = joint_vector(value, n, name, unit, **kwargs)
                except ParameterError as exc:
                    if name == n_from:
                        raise
                    raise ParameterError(
                        f"{exc} (The number of joints n = {n} comes from {n_from}; every "
                        "array parameter must have that length.)"
                    ) from None
            object.__setattr__(self, name, checked)
        object.__setattr__(self, "_n", n)
        self._check()

    def _check(self) -> None:
        """Cross-parameter checks of a subclass (run after the per-field checks)."""

    def _require_fs_at_least_fc(self) -> None:
        fc, fs = np.asarray(self.fc), np.asarray(self.fs)  # type: ignore[attr-defined]
        if np.any(fs < fc):
            raise ParameterError(
                f"fs [N·m]: expected fs >= fc (static friction at least the Coulomb level) "
                f"for every joint, got fs = {show_value(self.fs)} and fc = {show_value(self.fc)}. "  # type: ignore[attr-defined]
                "Fix: raise fs or lower fc (fs = fc removes the Stribeck effect)."
            )

    # ------------------------------------------------------------------ shape
    @property
    def n(self) -> int | None:
        """Number of joints fixed by the array parameters (``None`` if all scalar)."""
        return self._n

    def broadcast(self, n: int):
        """Return the same model with every parameter a read-only float array of length n."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError(f"n: expected a positive number of joints, got {n!r}.")
        n = int(n)
        values = {}
        for f in fields(self):
            unit = self._spec[f.name][0]
            values[f.name] = joint_vector(getattr(self, f.name), n, f.name, unit)
        return replace(self, **values)

    def initial_state(self, n: int) -> np.ndarray:
        """Initial friction state: zeros of shape (n_states·n,) [rad]."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ParameterError(f"n: expected a non-negative number of joints, got {n!r}.")
        return np.zeros(self.n_states * int(n))

    # ------------------------------------------------------------------ input checks
    def _v(self, v, name: str = "v") -> np.ndarray:
        n = self._n
        if n is None:  # scalar parameters: any number of joints
            if np.ndim(v) != 1:
                raise ParameterError(
                    f"{name} [rad/s]: expected a 1-D array (one entry per joint), got "
                    f"{v!r}. Fix: pass np.atleast_1d(value)."
                )
            n = np.shape(v)[0]
        return state_vector(v, n, name, "rad/s")

    def _z(self, z, n: int) -> np.ndarray:
        return state_vector(z, self.n_states * n, "z", "rad")

    # ------------------------------------------------------------------ text
    def __repr__(self) -> str:
        cached = self.__dict__.get("_repr_text")
        if cached is not None:  # parameters are frozen and their arrays read-only
            return cached
        parts = []
        for f in fields(self):
            unit = self._spec[f.name][0]
            parts.append(
                f"{f.name}={show_value(getattr(self, f.name))}" + (f" [{unit}]" if unit else "")
            )
        text = f"{type(self).__name__}({', '.join(parts)})"
        object.__setattr__(self, "_repr_text", text)
        return text

    def describe(self) -> str:
        """A multi-line description: the law, then each parameter with unit and meaning."""
        lines = [f"{type(self).__name__}: {self._law}"]
        for f in fields(self):
            unit, _, meaning = self._spec[f.name]
            unit_txt = f" {unit}" if unit else ""
            lines.append(
                f"  {f.name:15s} = {show_value(getattr(self, f.name))}{unit_txt}  ({meaning})"
            )
        lines.append("  The plant applies tau_f = -F (friction opposes motion).")
        return "\n".join(lines)

    _law: ClassVar[str] = ""


class _StaticCurve(FrictionModel):
    """Stateless curve models: F depends on the velocity only (n_states = 0)."""

    n_states: ClassVar[int] = 0

    def _curve_params(self):  # (fc, fs, vs, fv, delta, eps)
        raise NotImplementedError

    def steady_state(self, v) -> np.ndarray:
        """The friction curve F(v) [N·m] (v [rad/s])."""
        return stribeck_curve(self._v(v), *self._curve_params())

    def force(self, v, z) -> np.ndarray:
        """F(v) [N·m]; the state z (shape (0,)) is ignored."""
        return self.steady_state(v)

    def zdot(self, v, z) -> np.ndarray:
        """No state: an empty array."""
        return np.zeros(0)

    def linearize(self, v, z, h) -> tuple[np.ndarray, np.ndarray]:
        """(F0, F1) [N·m], [N·m·s/rad]: F(v⁺) ≈ F0 + F1 v⁺ over a step of h [s] from v.

        See :func:`stribeck_linearize`: explicit Coulomb/Stribeck part, implicit
        viscous part (and the clipped slope of the smooth curve if smoothing is on).
        """
        positive_scalar(h, "h", "s")
        return stribeck_linearize(self._v(v), *self._curve_params())

    def advance(self, v_new, v, z, h) -> np.ndarray:
        """No state: an empty array."""
        return np.zeros(0)


@dataclass(frozen=True, eq=False, repr=False)
class CoulombViscous(_StaticCurve):
    """Coulomb + viscous friction, report eq. (24): F = fc sign(v) + fv v.

    Parameters
    ----------
    fc : float or array_like
        Coulomb friction level [N·m] (>= 0).
    fv : float or array_like
        Viscous coefficient [N·m·s/rad] (>= 0).
    smooth_velocity : float or array_like
        ε [rad/s] (>= 0): if > 0, sign(v) is replaced by tanh(v/ε) (for analysis).
    """

    fc: float | np.ndarray
    fv: float | np.ndarray = 0.0
    smooth_velocity: float | np.ndarray = 0.0

    _spec: ClassVar[dict[str, tuple[str, str, str]]] = {
        "fc": ("N·m", "nonnegative", "Coulomb friction"),
        "fv": ("N·m·s/rad", "nonnegative", "viscous coefficient"),
        "smooth_velocity": ("rad/s", "nonnegative", "tanh smoothing of sign; 0 = exact sign"),
    }
    _law: ClassVar[str] = "F = fc sign(v) + fv v (report eq. 24); sign -> tanh(v/eps) if eps > 0"

    def _curve_params(self):
        # Eq. (24) is the Stribeck curve with fs = fc (the exponential term vanishes).
        return (self.fc, self.fc, 1.0, self.fv, 1.0, self.smooth_velocity)


@dataclass(frozen=True, eq=False, repr=False)
class Stribeck(_StaticCurve):
    """Stribeck friction: F = [fc + (fs − fc) exp(−|v/vs|^δ)] sign(v) + fv v.

    Parameters
    ----------
    fc : float or array_like
        Coulomb (kinetic) friction level [N·m] (>= 0).
    fs : float or array_like
        Static (breakaway) friction level [N·m] (>= fc).
    vs : float or array_like
        Stribeck velocity [rad/s] (> 0).
    fv : float or array_like
        Viscous coefficient [N·m·s/rad] (>= 0).
    delta : float or array_like
        Stribeck shape exponent δ [-] (> 0; 2 is the Gaussian shape of LuGre).
    smooth_velocity : float or array_like
        ε [rad/s] (>= 0): if > 0, sign(v) is replaced by tanh(v/ε) (for analysis).
    """

    fc: float | np.ndarray
    fs: float | np.ndarray
    vs: float | np.ndarray
    fv: float | np.ndarray = 0.0
    delta: float | np.ndarray = 2.0
    smooth_velocity: float | np.ndarray = 0.0

    _spec: ClassVar[dict[str, tuple[str, str, str]]] = {
        "fc": ("N·m", "nonnegative", "Coulomb friction"),
        "fs": ("N·m", "nonnegative", "static friction, >= fc"),
        "vs": ("rad/s", "positive", "Stribeck velocity"),
        "fv": ("N·m·s/rad", "nonnegative", "viscous coefficient"),
        "delta": ("", "positive", "Stribeck shape exponent"),
        "smooth_velocity": ("rad/s", "nonnegative", "tanh smoothing of sign; 0 = exact sign"),
    }
    _law: ClassVar[str] = (
        "F = [fc + (fs - fc) exp(-|v/vs|^delta)] sign(v) + fv v; sign -> tanh(v/eps) if eps > 0"
    )

    def _check(self) -> None:
        self._require_fs_at_least_fc()

    def _curve_params(self):
        return (self.fc, self.fs, self.vs, self.fv, self.delta, self.smooth_velocity)


def sigmoid_curve(v, phi1, phi2, phi3):
    """Sigmoid friction F = φ1/(1 + e^{−φ2(v+φ3)}) − φ1/(1 + e^{−φ2 φ3}) [N·m] (F(0) = 0)."""
    return phi1 / (1.0 + np.exp(-phi2 * (v + phi3))) - phi1 / (1.0 + np.exp(-phi2 * phi3))


def sigmoid_slope(v, phi1, phi2, phi3):
    """dF/dv of :func:`sigmoid_curve` [N·m·s/rad] (>= 0 for φ1, φ2 >= 0)."""
    s = 1.0 / (1.0 + np.exp(-phi2 * (v + phi3)))
    return phi1 * phi2 * s * (1.0 - s)


@dataclass(frozen=True, eq=False, repr=False)
class Sigmoid(FrictionModel):
    """Sigmoid friction (Gaz et al., RA-L 2019, the Franka Panda's identified law).

    F = φ1/(1 + e^{−φ2(v+φ3)}) − φ1/(1 + e^{−φ2 φ3}): a smooth step of height φ1
    centred at v = −φ3, shifted so that F(0) = 0; for |v| ≫ 1/φ2 it levels off at
    φ1(1 − σ(φ2φ3)) (v > 0) and −φ1 σ(φ2φ3) (v < 0), σ the logistic function. Gaz et
    al. report φ1 = 0.3–1.3 N·m, φ2 = 5–17 s/rad, |φ3| <= 0.05 rad/s for the Panda.

    The plant treats it as a stateless smooth curve: ``linearize`` gives the tangent
    at the start velocity (slope >= 0, implicit like viscous damping).

    Parameters
    ----------
    phi1 : float or array_like
        Height of the step [N·m] (>= 0).
    phi2 : float or array_like
        Steepness [s/rad] (> 0).
    phi3 : float or array_like
        Velocity offset [rad/s] (the step is centred at v = −φ3).
    """

    phi1: float | np.ndarray
    phi2: float | np.ndarray
    phi3: float | np.ndarray = 0.0

    _spec: ClassVar[dict[str, tuple[str, str, str]]] = {
        "phi1": ("N·m", "nonnegative", "height of the sigmoid step"),
        "phi2": ("s/rad", "positive", "steepness"),
        "phi3": ("rad/s", "", "velocity offset (step centred at v = -phi3)"),
    }
    _law: ClassVar[str] = "F = phi1/(1 + exp(-phi2 (v + phi3))) - phi1/(1 + exp(-phi2 phi3))"

    def steady_state(self, v) -> np.ndarray:
        """The friction curve F(v) [N·m] at velocity v [rad/s]."""
        return sigmoid_curve(self._v(v), self.phi1, self.phi2, self.phi3)

    def force(self, v, z) -> np.ndarray:
        """F(v) [N·m]; no state."""
        return self.steady_state(v)

    def zdot(self, v, z) -> np.ndarray:
        """No state: an empty array."""
        return np.zeros(0)

    def linearize(self, v, z, h) -> tuple[np.ndarray, np.ndarray]:
        """(F0 [N·m], F1 [N·m·s/rad]): the tangent F(v⁺) ≈ F(v) + F'(v)(v⁺ − v)."""
        positive_scalar(h, "h", "s")
        v = self._v(v)
        slope = sigmoid_slope(v, self.phi1, self.phi2, self.phi3)
        return sigmoid_curve(v, self.phi1, self.phi2, self.phi3) - slope * v, slope

    def advance(self, v_new, v, z, h) -> np.ndarray:
        """No state: an empty array."""
        return np.zeros(0)


@dataclass(frozen=True, eq=False, repr=False)
class LuGre(FrictionModel):
    """LuGre friction (Åström & Canudas de Wit 2008, the report's [1]), one bristle per joint.

    ż = v − σ0 |v| z / g(v),  g(v) = fc + (fs − fc) exp(−(v/vs)²),
    F = σ0 z + σ1 ż + σ2 v.

    The defaults are the report experiment's values (DESIGN.md).

    Parameters
    ----------
    sigma0 : float or array_like
        Bristle stiffness σ0 [N·m/rad] (> 0).
    sigma1 : float or array_like
        Bristle damping σ1 [N·m·s/rad] (>= 0).
    sigma2 : float or array_like
        Viscous coefficient σ2 [N·m·s/rad] (>= 0).
    fc : float or array_like
        Coulomb friction level [N·m] (> 0).
    fs : float or array_like
        Static friction level [N·m] (>= fc).
    vs : float or array_like
        Stribeck velocity [rad/s] (> 0).
    """

    sigma0: float | np.ndarray = 100.0
    sigma1: float | np.ndarray = 10.0
    sigma2: float | np.ndarray = 0.4
    fc: float | np.ndarray = 1.0
    fs: float | np.ndarray = 1.5
    vs: float | np.ndarray = 0.001

    n_states: ClassVar[int] = 1
    _spec: ClassVar[dict[str, tuple[str, str, str]]] = {
        "sigma0": ("N·m/rad", "positive", "bristle stiffness"),
        "sigma1": ("N·m·s/rad", "nonnegative", "bristle damping"),
        "sigma2": ("N·m·s/rad", "nonnegative", "viscous coefficient"),
        "fc": ("N·m", "positive", "Coulomb friction"),
        "fs": ("N·m", "positive", "static friction, >= fc"),
        "vs": ("rad/s", "positive", "Stribeck velocity"),
    }
    _law: ClassVar[str] = (
        "dz/dt = v - sigma0 |v| z / g(v), g(v) = fc + (fs - fc) exp(-(v/vs)^2), "
        "F = sigma0 z + sigma1 dz/dt + sigma2 v  (state z [rad])"
    )

    def _check(self) -> None:
        self._require_fs_at_least_fc()

    def _g_params(self):
        return (self.sigma0, self.fc, self.fs, self.vs)

    def steady_state(self, v) -> np.ndarray:
        """Force at constant velocity v [rad/s]: g(v) sign(v) + σ2 v [N·m]."""
        return lugre_steady_state(self._v(v), self.sigma2, self.fc, self.fs, self.vs)

    def zdot(self, v, z) -> np.ndarray:
        """ż [rad/s] at velocity v [rad/s] and bristle state z [rad]."""
        v = self._v(v)
        return lugre_zdot(v, self._z(z, v.shape[0]), *self._g_params())

    def force(self, v, z) -> np.ndarray:
        """Continuous force F = σ0 z + σ1 ż + σ2 v [N·m]."""
        v = self._v(v)
        z = self._z(z, v.shape[0])
        return lugre_force(v, z, self.sigma0, self.sigma1, self.sigma2, self.fc, self.fs, self.vs)

    def linearize(self, v, z, h) -> tuple[np.ndarray, np.ndarray]:
        """(F0 [N·m], F1 [N·m·s/rad]) of the backward-Euler step of h [s] (module doc)."""
        h = positive_scalar(h, "h", "s")
        v = self._v(v)
        z = self._z(z, v.shape[0])
        return lugre_linearize(
            v, z, h, self.sigma0, self.sigma1, self.sigma2, self.fc, self.fs, self.vs
        )

    def advance(self, v_new, v, z, h) -> np.ndarray:
        """z⁺ [rad] after a step of h [s] from (v, z) ending at velocity v_new [rad/s]."""
        h = positive_scalar(h, "h", "s")
        v = self._v(v)
        v_new = state_vector(v_new, v.shape[0], "v_new", "rad/s")
        z = self._z(z, v.shape[0])
        return lugre_advance(v_new, v, z, h, *self._g_params())


#: The Panda's link-side friction identified by Gaz, Cognetti, Oliva, Robuffo Giordano
#: and De Luca (RA-L 2019, supplementary Table I), per joint, as :class:`Sigmoid`
#: parameters: φ1 [N·m], φ2 [s/rad], φ3 [rad/s]. ``Sigmoid(**GAZ_PANDA_SIGMOID)`` is
#: the friction of a real Panda's joint torque sensors for tests and benchmarks.
GAZ_PANDA_SIGMOID = {
    "phi1": (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489),
    "phi2": (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336),
    "phi3": (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526),
}
