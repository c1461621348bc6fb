"""The rigid link side of an arm: a Pinocchio model with the terms fjr-pin needs.

:class:`RobotArm` wraps one ``pinocchio.Model`` and one ``pinocchio.Data``. It gives
M(q) (CRBA), C(q, q̇) (``computeCoriolisMatrix``), g(q)
(``computeGeneralizedGravity``), the generalized momentum p = M q̇ and Cᵀ(q, q̇) q̇ of
the momentum residual (report eq. 34), forward/inverse dynamics, placements and
point Jacobians. :meth:`RobotArm.terms` computes what the simulation loop and every
observer share at one state by the kernels of :mod:`fjr_pin.model.kinetics` (the
same quantities as Pinocchio's to round-off).

Property used throughout (and tested): Ṁ = C + Cᵀ, hence ṗ = Cᵀq̇ − g + τ.
"""

from __future__ import annotations

import warnings
from functools import cached_property
from pathlib import Path

import numpy as np
import pinocchio as pin

from fjr_pin.errors import ModelError, ParameterError
from fjr_pin.model import robots, urdf_checks
from fjr_pin.model.kinetics import ArmKinetics
from fjr_pin.validation import state_vector

# Joint models with one position and one velocity coordinate along one axis.
_ACCEPTED_JOINTS = {
    "JointModelRX": "revolute",
    "JointModelRY": "revolute",
    "JointModelRZ": "revolute",
    "JointModelRevoluteUnaligned": "revolute",
    "JointModelPX": "prismatic",
    "JointModelPY": "prismatic",
    "JointModelPZ": "prismatic",
    "JointModelPrismaticUnaligned": "prismatic",
}


class ModelTerms:
    """The rigid-body terms at one state (q, q̇), computed once and shared.

    Attributes
    ----------
    q, dq : ndarray (nv,)
        The state the terms were computed at [rad or m], [rad/s or m/s].
    M : ndarray (nv, nv)
        Joint-space inertia matrix [kg·m² / kg].
    C : ndarray (nv, nv)
        Coriolis/centrifugal matrix (Christoffel form, Ṁ = C + Cᵀ) [kg·m²/s]. It may
        be given as a zero-argument callable instead: then it is computed on its first
        read (:meth:`RobotArm.terms` does so, since a step needs C q̇ and Cᵀ q̇ but only
        the implicit integrator and a component with ``coriolis="matrix"`` the O(n²)
        matrix; a run without them never compiles or calls its kernel).
    g : ndarray (nv,)
        Generalized gravity torque [N·m / N].
    CT_dq : ndarray (nv,)
        Cᵀ q̇, the term of the momentum residual, report eq. (34) [N·m].
    p : ndarray (nv,)
        Generalized momentum M q̇ [N·m·s].
    C_dq : ndarray (nv,) or None
        C q̇ [N·m]. :meth:`RobotArm.terms` gives CT_dq, C_dq and g by the O(n)
        recursion of :mod:`fjr_pin.model.kinetics` (what both simulation loops use;
        equal to ``C.T @ dq``, ``C @ dq`` to round-off); None: ``C @ dq``.
    """

    __slots__ = ("q", "dq", "M", "_C", "g", "CT_dq", "p", "C_dq")

    def __init__(self, q, dq, M, C, g, CT_dq, p, C_dq=None):
        for name, value in (("q", q), ("dq", dq), ("M", M), ("_C", C), ("g", g)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "CT_dq", CT_dq)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "C_dq", self.C @ self.dq if C_dq is None else C_dq)

    @property
    def C(self) -> np.ndarray:
        """The Coriolis matrix (computed on first read if it was given as a callable)."""
        C = self._C
        if callable(C):
            C = C()
            object.__setattr__(self, "_C", C)
        return C

    def __setattr__(self, name, value):
        raise AttributeError(f"ModelTerms is immutable: cannot set {name!r}.")

    def __delattr__(self, name):
        raise AttributeError(f"ModelTerms is immutable: cannot delete {name!r}.")

    def __repr__(self) -> str:
        return f"ModelTerms(nv={len(self.dq)}, q={self.q!r}, dq={self.dq!r})"

    @property
    def nle(self) -> np.ndarray:
        """Nonlinear effects C q̇ + g [N·m]."""
        return self.C_dq + self.g

    @property
    def coriolis_vectors(self) -> np.ndarray:
        """[C q̇; Cᵀ q̇], shape (2, nv): what a compiled component with
        ``coriolis="vectors"`` receives instead of C (:mod:`fjr_pin.loop.protocols`)."""
        return np.ascontiguousarray(np.stack([self.C_dq, self.CT_dq]))


def _short(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _read_urdf(path: Path) -> str:
    """The text of a URDF file; unreadable or non-UTF-8 files raise ModelError."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ModelError(
            f"URDF file {str(path)!r} is not UTF-8 text ({exc.reason} at byte {exc.start}). "
            "Fix: pass a URDF (XML) file; is it a mesh or an archive?"
        ) from None
    except OSError as exc:
        raise ModelError(
            f"cannot read URDF file {str(path)!r}: {exc.strerror or exc}. Fix: check the path "
            "and its permissions."
        ) from None


# ---------------------------------------------------------------------- from_urdf's steps
def _urdf_source(path_or_xml) -> tuple[str | None, Path | None]:
    """(XML text, None) for a URDF string, else (None, the checked resolved file path)."""
    text = str(path_or_xml)
    if isinstance(path_or_xml, str) and text.lstrip().startswith("<"):
        return text, None
    path = Path(path_or_xml).expanduser()
    if not path.exists():
        raise ModelError(
            f"URDF file {str(path)!r} does not exist. Fix: pass the path of a .urdf file, "
            f"a URDF XML string, or one of the names {robots.available_robots()}."
        )
    if path.is_dir():
        raise ModelError(f"{str(path)!r} is a folder; expected a .urdf file inside it.")
    return None, path.resolve()


def _build_full_model(text: str, xml: str | None, path: Path | None, where: str):
    """(Pinocchio model of every joint, what the parser printed) of a checked URDF."""
    with urdf_checks.capture_stderr() as noise:  # urdfdom prints on fd 2
        try:
            full = (
                pin.buildModelFromXML(text)
                if xml is not None
                else pin.buildModelFromUrdf(str(path))
            )
            exc = None
        except Exception as caught:  # Pinocchio raises ValueError/RuntimeError on bad XML
            exc = caught
    said = f" (parser output: {' | '.join(noise[0].splitlines())})" if noise and noise[0] else ""
    if exc is not None:
        raise ModelError(
            f"could not parse {where}: {str(exc).rstrip('.')}{said}. Fix: check that it is a "
            "valid URDF (a <robot> element with <link> and <joint> children)."
        ) from None
    return full, said


def _gravity_vector(gravity) -> np.ndarray:
    """The gravity vector [m/s²] as 3 finite floats."""
    try:
        g = np.asarray(gravity, dtype=float).reshape(3)
    except (TypeError, ValueError):
        raise ParameterError(f"gravity [m/s^2]: expected 3 numbers, got {gravity!r}.") from None
    if not np.all(np.isfinite(g)):
        raise ParameterError(f"gravity [m/s^2]: expected finite values, got {g}.")
    return g


def _lock_configuration(full: pin.Model, locked_joints, lock_configuration) -> np.ndarray:
    """The full model's configuration at which ``locked_joints`` (checked names) are held."""
    valid = [full.names[i] for i in range(1, full.njoints)]
    unknown = [j for j in locked_joints if j not in valid]
    if unknown:
        raise ModelError(
            f"cannot lock unknown joint(s) {unknown}; the model's joints are {valid}. "
            "Fix: pass names from that list in locked_joints."
        )
    if lock_configuration is None:
        return pin.neutral(full)
    q_lock = np.asarray(lock_configuration, dtype=float)
    if q_lock.shape != (full.nq,):
        raise ParameterError(
            f"lock_configuration: expected shape ({full.nq},) for the full model, got "
            f"{q_lock.shape}."
        )
    if not np.all(np.isfinite(q_lock)):
        raise ParameterError(
            f"lock_configuration [rad or m]: expected finite values, got {q_lock}."
        )
    return q_lock


class RobotArm:
    """A fixed-base serial or tree arm whose joints all have one degree of freedom.

    Build it with :meth:`from_urdf` or :meth:`from_name`. Vectors are 1-D arrays of
    length ``nv`` in Pinocchio's joint order (see :attr:`joint_names`).
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        name: str = "robot",
        urdf_path: Path | None = None,
        urdf_xml: str | None = None,
        full_model: pin.Model | None = None,
        locked_joint_ids: tuple[int, ...] = (),
        lock_configuration: np.ndarray | None = None,
    ):
        if not isinstance(model, pin.Model):
            hint = (
                f"RobotArm.from_urdf({str(model)!r})"
                if isinstance(model, (str, Path))
                else "RobotArm.from_urdf(path) or RobotArm.from_name('panda')"
            )
            raise ParameterError(
                f"RobotArm(model): expected a pinocchio.Model, got {type(model).__name__} "
                f"{_short(model)}. Fix: build the arm with {hint} (RobotArm.load(x) takes a "
                "name, a path or a URDF string)."
            )
        self.model = model
        self.data = model.createData()
        self.name = name
        self.urdf_path = urdf_path
        self._urdf_xml = urdf_xml
        self._full_model = full_model if full_model is not None else model
        self._locked_ids = locked_joint_ids
        self._lock_q = lock_configuration
        self._check_joints()

    # ------------------------------------------------------------------ building
    @classmethod
    def from_urdf(
        cls,
        path_or_xml: str | Path,
        locked_joints=(),
        gravity=(0.0, 0.0, -9.81),
        *,
        name: str | None = None,
        lock_configuration=None,
        mimic: str = "refuse",
    ) -> RobotArm:
        """Load an arm from a URDF file path or a URDF XML string.

        Parameters
        ----------
        path_or_xml : str or Path
            Path to a ``.urdf`` file, or the URDF document itself (a string that
            starts with ``<``).
        locked_joints : sequence of str
            Joint names to lock (removed from the model, held at
            ``lock_configuration``; default: the neutral configuration).
        gravity : array_like (3,)
            Gravity vector in the world frame [m/s²].
        name : str, optional
            Display name (default: the URDF's robot name).
        lock_configuration : array_like (full nq,), optional
            Configuration of the full model at which locked joints are frozen.
        mimic : {"refuse", "independent"}
            A ``<mimic>`` joint that is not locked is refused (fjr-pin does not enforce
            the coupling), or with ``"independent"`` driven as a joint of its own.

        Every value that enters the dynamics is read from the XML and checked before
        Pinocchio builds the model (:func:`fjr_pin.model.urdf_checks.check_urdf_xml`), and
        M(q) must be positive definite at home and at seeded postures
        (:func:`fjr_pin.model.urdf_checks.check_mass_matrix`); a bad model raises
        :class:`~fjr_pin.errors.ModelError` naming the link or joint.
        """
        xml, path = _urdf_source(path_or_xml)
        where = "the URDF string" if xml is not None else f"URDF file {str(path)!r}"
        text = xml if xml is not None else _read_urdf(path)
        if isinstance(locked_joints, str):
            locked_joints = (locked_joints,)
        locked_joints = tuple(dict.fromkeys(locked_joints))  # drop repeats, keep order
        facts = urdf_checks.check_urdf_xml(text, where, mimic=mimic, locked=locked_joints)
        full, said = _build_full_model(text, xml, path, where)
        urdf_checks.check_built_model(full, facts, where + said)
        if said:  # loaded, but the parser had something to say: not silently dropped
            warnings.warn(f"{where} loaded; the URDF parser reported:{said}", stacklevel=2)
        g = _gravity_vector(gravity)
        full.gravity.linear = g
        q_lock = _lock_configuration(full, locked_joints, lock_configuration)
        ids = tuple(full.getJointId(j) for j in locked_joints)
        try:
            model = pin.buildReducedModel(full, list(ids), q_lock) if ids else full
        except ValueError as exc:  # e.g. a joint named like a link: Pinocchio cannot tell
            raise ModelError(
                f"Pinocchio could not lock {list(locked_joints)}: {str(exc).rstrip('.')}. Fix: rename the joint "
                "in the URDF so that no link or frame has the same name, then lock it."
            ) from None
        model.gravity.linear = g
        arm = cls(
            model,
            name=name or full.name or "robot",
            urdf_path=path,
            urdf_xml=xml,
            full_model=full,
            locked_joint_ids=ids,
            lock_configuration=q_lock,
        )
        arm._check_limits()
        urdf_checks.check_mass_matrix(arm, where)
        return arm

    @classmethod
    def from_name(cls, name: str, locked_joints=None, gravity=(0.0, 0.0, -9.81)) -> RobotArm:
        """Load a named arm (see :func:`fjr_pin.available_robots`).

        ``locked_joints=None`` uses the robot's default (e.g. the panda's fingers);
        pass ``()`` to keep every joint (``from_name("panda", locked_joints=())`` is
        the 9-DOF model). A path to a URDF file (``str`` or :class:`~pathlib.Path`),
        as the unknown-name error offers, loads that file (:meth:`from_urdf`).
        """
        if str(name) not in robots.available_robots() and _looks_like_path(name):
            return cls.from_urdf(name, locked_joints=locked_joints or (), gravity=gravity)
        entry = robots.robot_entry(name)
        path = robots.robot_urdf_path(name)
        locked = entry.default_locked if locked_joints is None else locked_joints
        arm = cls.from_urdf(
            path, locked_joints=locked, gravity=gravity, name=name, mimic=entry.mimic
        )
        arm._home = entry.home
        return arm

    @classmethod
    def load(cls, robot, locked_joints=None, gravity=(0.0, 0.0, -9.81)) -> RobotArm:
        """A :class:`RobotArm` from a name, a URDF path/string, or an existing arm."""
        if isinstance(robot, RobotArm):
            return robot
        text = str(robot)
        if text in robots.available_robots():
            return cls.from_name(text, locked_joints=locked_joints, gravity=gravity)
        if _looks_like_path(robot) or text.lstrip().startswith("<"):
            return cls.from_urdf(robot, locked_joints=locked_joints or (), gravity=gravity)
        robots.robot_entry(text)  # raises UnknownRobotError with the list of names
        raise AssertionError("unreachable")

    def _check_limits(self) -> None:
        """Pinocchio's limits must be what the XML said: finite-or-inf, lower <= upper."""
        lo = np.asarray(self.model.lowerPositionLimit, dtype=float)
        hi = np.asarray(self.model.upperPositionLimit, dtype=float)
        for i, name in enumerate(self.joint_names):
            if np.isnan(lo[i]) or np.isnan(hi[i]) or lo[i] > hi[i]:
                raise ModelError(
                    f"joint {name!r}: position limits lower = {lo[i]:g}, upper = {hi[i]:g}; "
                    "expected lower <= upper. Fix: correct the joint's <limit> in the URDF."
                )

    def _check_joints(self) -> None:
        m = self.model
        for i in range(1, m.njoints):
            short = m.joints[i].shortname()
            if short not in _ACCEPTED_JOINTS:
                kind = {
                    "JointModelFreeFlyer": "a floating base (free-flyer)",
                    "JointModelSpherical": "a ball joint",
                    "JointModelSphericalZYX": "a ball joint",
                    "JointModelPlanar": "a planar joint",
                    "JointModelTranslation": "a 3-DOF translation joint",
                    "JointModelRUBX": "a continuous revolute joint (nq=2)",
                    "JointModelRUBY": "a continuous revolute joint (nq=2)",
                    "JointModelRUBZ": "a continuous revolute joint (nq=2)",
                    "JointModelRevoluteUnboundedUnaligned": "a continuous revolute joint (nq=2)",
                }.get(short, f"a {short} joint")
                raise ModelError(
                    f"joint {m.names[i]!r} is {kind}; the flexible-joint model accepts only "
                    "1-DOF revolute or prismatic joints (one motor and one spring per joint). "
                    f"Fix: lock it with locked_joints=[{m.names[i]!r}], or give it type "
                    "'revolute'/'prismatic' with limits in the URDF."
                )
        if m.nq != m.nv:
            raise ModelError(f"expected nq == nv for 1-DOF joints, got nq={m.nq}, nv={m.nv}.")
        if m.nv == 0:
            raise ModelError("the model has no moving joint left; lock fewer joints.")

    # ------------------------------------------------------------------ facts
    @property
    def nq(self) -> int:
        """Number of configuration coordinates (= nv for accepted joints)."""
        return self.model.nq

    @property
    def nv(self) -> int:
        """Number of joints / velocity coordinates."""
        return self.model.nv

    @cached_property
    def joint_names(self) -> list[str]:
        """Joint names in Pinocchio's order (the order of every vector)."""
        return [self.model.names[i] for i in range(1, self.model.njoints)]

    @cached_property
    def joint_types(self) -> list[str]:
        """``"revolute"`` or ``"prismatic"`` for each joint."""
        return [
            _ACCEPTED_JOINTS[self.model.joints[i].shortname()] for i in range(1, self.model.njoints)
        ]

    @cached_property
    def locked_joint_names(self) -> list[str]:
        """Names of the joints locked out of the full URDF model."""
        return [self._full_model.names[i] for i in self._locked_ids]

    def _position_limits(self) -> tuple[np.ndarray, np.ndarray]:
        lo = np.array(self.model.lowerPositionLimit, dtype=float)
        hi = np.array(self.model.upperPositionLimit, dtype=float)
        unset = lo == hi  # e.g. <limit lower="0" upper="0"/> of CAD exporters: no range
        lo[unset], hi[unset] = -np.inf, np.inf
        return lo, hi

    @property
    def lower_limits(self) -> np.ndarray:
        """Lower position limits [rad or m] (−inf where the URDF gives none, or gives a
        zero-width range such as lower = upper = 0, which CAD exporters write for
        "not set")."""
        return self._position_limits()[0]

    @property
    def upper_limits(self) -> np.ndarray:
        """Upper position limits [rad or m] (+inf where the URDF gives none; see
        :attr:`lower_limits`)."""
        return self._position_limits()[1]

    @property
    def velocity_limits(self) -> np.ndarray:
        """Velocity limits [rad/s or m/s] (+inf where the URDF gives none or 0)."""
        v = np.array(self.model.velocityLimit, dtype=float)
        return np.where(v > 0, v, np.inf)

    @property
    def effort_limits(self) -> np.ndarray:
        """Effort limits [N·m or N] (+inf where the URDF gives none or 0)."""
        e = np.array(self.model.effortLimit, dtype=float)
        return np.where(e > 0, e, np.inf)

    @cached_property
    def total_mass(self) -> float:
        """Mass of every moving and fixed body of the (reduced) model [kg]."""
        return float(sum(inertia.mass for inertia in self.model.inertias))

    @cached_property
    def link_names(self) -> list[str]:
        """Names of the body frames (links) of the model."""
        return [f.name for f in self.model.frames if f.type == pin.FrameType.BODY]

    @property
    def gravity(self) -> np.ndarray:
        """Gravity vector in the world frame [m/s²]."""
        return np.array(self.model.gravity.linear)

    def neutral(self) -> np.ndarray:
        """The neutral configuration (zeros for revolute/prismatic joints)."""
        return np.array(pin.neutral(self.model))

    def home(self) -> np.ndarray:
        """A typical start pose inside the joint limits.

        The robot's registered home pose where one exists (e.g. the panda's "ready"
        pose), else zero clipped into the limits.
        """
        entry_home = getattr(self, "_home", None)
        if entry_home is not None and len(entry_home) == self.nv:
            return np.array(entry_home, dtype=float)
        lo = np.where(np.isfinite(self.lower_limits), self.lower_limits, -np.inf)
        hi = np.where(np.isfinite(self.upper_limits), self.upper_limits, np.inf)
        return np.clip(np.zeros(self.nv), lo, hi)

    def random_configuration(self, rng: np.random.Generator | int | None = None) -> np.ndarray:
        """A configuration drawn uniformly within the joint limits (±π where unlimited)."""
        rng = np.random.default_rng(rng)
        lo = np.where(np.isfinite(self.lower_limits), self.lower_limits, -np.pi)
        hi = np.where(np.isfinite(self.upper_limits), self.upper_limits, np.pi)
        return rng.uniform(lo, hi)

    def __repr__(self) -> str:
        return f"RobotArm({self.name!r}, nv={self.nv}, joints={self.joint_names})"

    # ------------------------------------------------------------------ checks
    def _q(self, q) -> np.ndarray:
        return state_vector(q, self.nv, "q", "rad or m")

    def _dq(self, dq, name: str = "dq") -> np.ndarray:
        return state_vector(dq, self.nv, name, "rad/s or m/s")

    # ------------------------------------------------------------------ dynamics
    def mass_matrix(self, q) -> np.ndarray:
        """M(q) by CRBA (symmetric) [kg·m²]."""
        return pin.crba(self.model, self.data, self._q(q)).copy()

    def coriolis_matrix(self, q, dq) -> np.ndarray:
        """C(q, q̇) in Christoffel form, so that Ṁ = C + Cᵀ [kg·m²/s]."""
        return pin.computeCoriolisMatrix(self.model, self.data, self._q(q), self._dq(dq)).copy()

    def gravity_torque(self, q) -> np.ndarray:
        """g(q), the generalized gravity torque [N·m]."""
        return pin.computeGeneralizedGravity(self.model, self.data, self._q(q)).copy()

    def nonlinear_effects(self, q, dq) -> np.ndarray:
        """C(q, q̇) q̇ + g(q) by RNEA [N·m]."""
        return pin.nonLinearEffects(self.model, self.data, self._q(q), self._dq(dq)).copy()

    def generalized_momentum(self, q, dq) -> np.ndarray:
        """p = M(q) q̇ [N·m·s]."""
        return self.mass_matrix(q) @ self._dq(dq)

    def coriolis_transpose_dq(self, q, dq) -> np.ndarray:
        """Cᵀ(q, q̇) q̇, the momentum-residual term of report eq. (34) [N·m]."""
        dq = self._dq(dq)
        return self.coriolis_matrix(q, dq).T @ dq

    def forward_dynamics(self, q, dq, tau) -> np.ndarray:
        """q̈ = M⁻¹(τ − C q̇ − g) by ABA [rad/s²]."""
        tau = state_vector(tau, self.nv, "tau", "N*m")
        return pin.aba(self.model, self.data, self._q(q), self._dq(dq), tau).copy()

    def inverse_dynamics(self, q, dq, ddq) -> np.ndarray:
        """τ = M q̈ + C q̇ + g by RNEA [N·m]."""
        ddq = self._dq(ddq, "ddq")
        return pin.rnea(self.model, self.data, self._q(q), self._dq(dq), ddq).copy()

    def terms(self, q, dq) -> ModelTerms:
        """M, C, g, Cᵀq̇ and p at (q, q̇).

        M, C q̇, Cᵀq̇, g and C (for code that wants the matrix, on first read) by the
        recursion of :mod:`fjr_pin.model.kinetics` (:attr:`kinetics`; M is Pinocchio's
        ``crba`` and C its ``computeCoriolisMatrix`` to round-off), the same kernels the
        compiled loop runs, so both loops see the same bits; p = M q̇.
        """
        return self.terms_unchecked(self._q(q), self._dq(dq))

    def terms_unchecked(self, q, dq) -> ModelTerms:
        """:meth:`terms` without the input checks, for loops whose q, q̇ are float
        arrays of nv by construction (the simulation loop)."""
        q = np.array(q, dtype=float)  # own copies: the caller may update its arrays in place
        dq = np.array(dq, dtype=float)
        kin = self.kinetics
        vectors = np.empty((3, self.nv))
        kin.into(q, dq, vectors[0], vectors[1], vectors[2])
        c_dq, ct_dq, g = vectors
        M = np.empty((self.nv, self.nv), order="F")  # the compiled loop's data.M layout
        kin.mass_matrix_after_into(M)
        M = np.ascontiguousarray(M)  # what the Python loop's kernels were compiled for
        # C on first read (the same kernels on the same state: the same bits as at once)
        return ModelTerms(
            q=q, dq=dq, M=M, C=lambda: kin.coriolis_matrix(q, dq), g=g, CT_dq=ct_dq,
            p=M @ dq, C_dq=c_dq,
        )  # fmt: skip

    @cached_property
    def kinetics(self) -> ArmKinetics:
        """The constants of the O(n) C q̇, Cᵀq̇, g recursion (:mod:`fjr_pin.model.kinetics`)."""
        return ArmKinetics(self.model)

    # ------------------------------------------------------------------ energy
    def kinetic_energy(self, q, dq) -> float:
        """½ q̇ᵀ M q̇ [J]."""
        dq = self._dq(dq)
        return 0.5 * float(dq @ self.mass_matrix(q) @ dq)

    def potential_energy(self, q) -> float:
        """Gravitational potential energy −Σ mᵢ g·cᵢ (zero at the world origin) [J]."""
        return float(pin.computePotentialEnergy(self.model, self.data, self._q(q)))

    # ------------------------------------------------------------------ kinematics
    def link_frame_id(self, link: str) -> int:
        """Frame id of a link by name: the body frame of that name first, else the one
        frame so named (a joint or fixed-joint frame).

        A URDF may give a joint, a fixed joint and a link the same name; Pinocchio's
        ``getFrameId(name)`` then refuses ("Several frames match the filter"), the link
        (body frame) is what a link name means here.
        """
        model = self.model
        if isinstance(link, str):
            if model.existFrame(link, pin.FrameType.BODY):
                return int(model.getFrameId(link, pin.FrameType.BODY))
            ids = [i for i, f in enumerate(model.frames) if f.name == link]
            if len(ids) == 1:
                return ids[0]
        import difflib

        close = difflib.get_close_matches(str(link), self.link_names, n=3)
        hint = f" Did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        raise ParameterError(
            f"unknown link or frame {link!r}; expected one of the links {self.link_names}.{hint}"
        )

    _frame_id = link_frame_id

    def frame_placement(self, q, frame: str) -> pin.SE3:
        """World placement oMf of a frame (a link name works) at q."""
        fid = self._frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, self._q(q))
        return pin.SE3(self.data.oMf[fid])

    def point_position(self, q, link: str, point=(0.0, 0.0, 0.0)) -> np.ndarray:
        """World position of a point given in the link's frame [m]."""
        oMf = self.frame_placement(q, link)
        return oMf.act(np.asarray(point, dtype=float).reshape(3))

    def point_jacobian(
        self, q, link: str, point=(0.0, 0.0, 0.0), *, angular: bool = False
    ) -> np.ndarray:
        """World-aligned Jacobian of a point fixed on a link.

        Returns the 3×nv linear Jacobian J with ṗ_world = J q̇ (so τ_ext = Jᵀ F for a
        force F [N] in world axes), or with ``angular=True`` the 6×nv Jacobian whose
        last three rows map to the link's angular velocity (τ_ext = Jᵀ [F; moment]).

        Parameters
        ----------
        point : array_like (3,)
            Point in the link frame [m].
        """
        fid = self._frame_id(link)
        q = self._q(q)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        J = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        J = np.asarray(J).reshape(6, self.nv)  # Pinocchio drops the column axis when nv = 1
        r = self.data.oMf[fid].rotation @ np.asarray(point, dtype=float).reshape(3)
        Jv = J[:3] - pin.skew(r) @ J[3:]  # v_point = v_frame + ω × r
        if angular:
            return np.vstack([Jv, J[3:]])
        return np.array(Jv)

    def link_parent_joint(self, link: str) -> int:
        """Index (0-based, into the joint vectors) of the joint that moves a link."""
        fid = self._frame_id(link)
        jid = self.model.frames[fid].parentJoint
        return int(jid) - 1  # -1: the link is fixed to the world

    # ------------------------------------------------------------------ geometry
    def surface_points(self, link: str) -> np.ndarray:
        """Points of ``link``'s collision (else visual) mesh in the link frame [m], (k, 3);
        its centre of mass (k = 1) when it has no mesh (none found, or primitives only)."""
        fid = self.link_frame_id(link)  # the link's frame, where a joint shares its name
        frame = self.model.frames[fid]
        try:
            visual, collision = self.geometry_models()
        except Exception:  # no meshes found: fall back to the CoM
            visual = collision = None
        for geoms in (collision, visual):
            if geoms is None:
                continue
            pts = []
            for g in geoms.geometryObjects:
                if g.parentFrame != fid:
                    continue
                try:
                    v = np.asarray(g.geometry.vertices(), dtype=float)
                except Exception:  # a primitive (box, capsule): no vertex list
                    continue
                if v.ndim == 2 and v.shape[1] == 3 and len(v):
                    # vertex in the geometry frame -> parent joint frame -> link frame
                    in_joint = (g.placement.rotation @ v.T).T + g.placement.translation
                    pts.append((in_joint - frame.placement.translation) @ frame.placement.rotation)
            if pts:
                return np.vstack(pts)
        inertia = self.model.inertias[frame.parentJoint]
        com = frame.placement.actInv(pin.SE3(np.eye(3), np.asarray(inertia.lever))).translation
        return np.asarray(com, dtype=float).reshape(1, 3)

    def geometry_models(self) -> tuple[pin.GeometryModel, pin.GeometryModel]:
        """Visual and collision geometry of the (reduced) model, meshes resolved.

        Loaded on first use (mesh loading is slow) and cached.
        """
        if getattr(self, "_geoms", None) is None:
            dirs = robots.package_dirs()
            if self.urdf_path is not None:
                dirs = [str(self.urdf_path.parent), *dirs]
            vis = self._load_geometry(pin.GeometryType.VISUAL, dirs)
            col = self._load_geometry(pin.GeometryType.COLLISION, dirs)
            if self._locked_ids:
                _, (vis, col) = pin.buildReducedModel(
                    self._full_model, [vis, col], list(self._locked_ids), self._lock_q
                )
            self._geoms = (vis, col)
        return self._geoms

    def _load_geometry(self, kind, dirs):
        if self._urdf_xml is not None:
            return pin.buildGeomFromUrdfString(
                self._full_model, self._urdf_xml, kind, package_dirs=dirs
            )
        return pin.buildGeomFromUrdf(self._full_model, str(self.urdf_path), kind, package_dirs=dirs)


def _looks_like_path(robot) -> bool:
    """A URDF file rather than a robot name: a Path, a ``.urdf``/``.xml`` name, a ``/``."""
    text = str(robot)
    return isinstance(robot, Path) or text.endswith((".urdf", ".xml")) or "/" in text
