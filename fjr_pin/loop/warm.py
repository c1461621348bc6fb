"""A cold first run compiles on two cores (issue 24's cold start).

With empty numba caches the first compiled run of a process compiles two large, mutually
independent pieces one after the other: the O(n) kinetics recursion
(:func:`fjr_pin.model.kinetics.coriolis_gravity_into`, which the run's first
:meth:`~fjr_pin.RobotArm.terms` needs, ~3 s) and the plant step of the kernel
(:func:`fjr_pin.loop.fast.step_tail` with the friction law, the solves and the
recording, ~6 s). :func:`compile_cold_kernels` compiles the first (with the mass
matrix; for a flexible arm the gravity pass of a motor PD's g(q_d), and the implicit
step's Coriolis matrix where it is needed) in a child process
while this one compiles the second; the child writes numba's on-disk cache, which this
process then loads instead of compiling. The kernels and their machine code are the
ones a serial compile gives (the same sources and optimisation levels): only the wall
time changes.

It does nothing when the kernels are already compiled or cached, with one core, with
``NUMBA_DISABLE_JIT``, or with ``FJR_PIN_PARALLEL_COMPILE=0``. The child is bound to
this process: it exits when its stdin (a pipe from here) closes, which the operating
system does when this process dies; it is killed if it outlives its use. If the child
fails or is slow, this process compiles what it needs itself, as before.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

#: Seconds to wait for the child after this process's share (it is then killed and
#: this process compiles the kinetics itself).
CHILD_TIMEOUT_S = 300.0

#: The kernel variants this process has already looked at: a later run of one of them
#: finds its kernels compiled (by the first run) and skips the checks (0.6 ms a run:
#: the on-disk cache index of ``fast.step_tail`` is read when its overload is not in
#: this process, as when it is compiled into the step kernel only).
_LOOKED_AT: set = set()


def _arrays():
    from numba import types

    f1, i1 = types.Array(types.float64, 1, "C"), types.Array(types.int64, 1, "C")
    return f1, types.Array(types.float64, 2, "C"), types.Array(types.float64, 2, "F"), i1


def kinetics_signature() -> tuple:
    """The kinetics kernel's argument types: the same from Python (``ArmKinetics.into``,
    contiguous arrays) and from the step kernel (``step_terms``: contiguous slices)."""
    from numba import types

    f1, f2c, _, _ = _arrays()
    return (f2c, *(f1,) * 7, types.boolean)


def gravity_signature() -> tuple:
    """gravity_rows_into(T, g0, Q, W, G) from ``ArmKinetics.gravity_rows``."""
    f1, f2c, _, _ = _arrays()
    return (f2c, f1, f2c, f1, f2c)


def matrix_signature() -> tuple:
    """coriolis_matrix_after(T, W, WC, C) and mass_matrix_after(T, W, WC, M) with C, M
    Fortran-ordered (the step's data.C, data.M; RobotArm.terms uses that order too)."""
    f1, f2c, f2f, _ = _arrays()
    return (f2c, f1, f1, f2f)


def step_tail_signature(variant) -> tuple:
    """The argument types of ``fast.step_tail`` in the step kernel of ``variant`` (a
    :class:`fjr_pin.loop.fast.KernelVariant`): k, M, C (data.M/data.C, Fortran), Cv,
    g, F, I, R and the variant's flags (True as a literal, None)."""
    flags = (variant.flexible, variant.symplectic, variant.implicit)
    flags += (variant.set_valued, variant.curves)  # step_tail's order (template_fields)
    from numba import types

    f1, f2c, f2f, i1 = _arrays()
    flag_types = tuple(types.literal(True) if f else types.none for f in flags)
    return (types.int64, f2f, f2f, f2c, f1, f1, i1, f2c, *flag_types)


def is_cold(dispatcher, signature) -> bool:
    """True if ``dispatcher`` has no overload for ``signature`` in this process and none
    in numba's on-disk cache (False when that cannot be told: then nothing is done)."""
    try:
        if tuple(signature) in dispatcher.overloads:
            return False
        index = dispatcher._cache._cache_file._load_index()  # {} when stale or absent
        return not any(key[0] == tuple(signature) for key in index)
    except Exception:  # another numba's internals: assume warm, compile serially
        return False


def enabled() -> bool:
    """Whether a cold run may compile on a second core."""
    from numba.core import config as numba_config

    if numba_config.DISABLE_JIT or (os.cpu_count() or 1) < 2:
        return False
    return os.environ.get("FJR_PIN_PARALLEL_COMPILE", "1").strip() not in ("0", "false", "no")


def compile_cold_kernels(spec) -> bool:
    """Compile the kinetics kernel(s) in a child while this process compiles the plant
    step of ``spec`` (a :class:`~fjr_pin.loop.simulation.RunSpec` the compiled loop can
    run); returns True if the child was used. Call it before the run's first
    :meth:`~fjr_pin.RobotArm.terms`."""
    from fjr_pin.loop import fast
    from fjr_pin.model import kinetics

    if not enabled():
        return False
    variant = fast.KernelVariant.of_spec(spec)
    if variant in _LOOKED_AT:
        return False
    _LOOKED_AT.add(variant)
    tail = step_tail_signature(variant)
    jobs = []
    if is_cold(kinetics.coriolis_gravity_into, kinetics_signature()):
        jobs.append("kinetics")
    if is_cold(kinetics.mass_matrix_after, matrix_signature()):
        jobs.append("mass")  # M in every run's first terms and step
    if variant.implicit and is_cold(kinetics.coriolis_matrix_after, matrix_signature()):
        jobs.append("matrix")
    if variant.flexible and is_cold(kinetics.gravity_rows_into, gravity_signature()):
        jobs.append("gravity")  # the g(q_d) of a motor PD's reference
    if not jobs or not is_cold(fast.step_tail, tail):
        return False  # nothing to share: compile as before
    child = _spawn(jobs)
    if child is None:
        return False
    try:
        with fast._opt_level(fast.STEP_OPT_LEVEL):  # what the step kernel compiles it at
            fast.step_tail.compile(tail)
        child.wait(timeout=CHILD_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pass
    finally:
        _end(child)
    return True


def _spawn(jobs):
    """The child compiling ``jobs`` (None if it cannot start)."""
    root = str(Path(__file__).resolve().parents[2])  # the folder of this fjr_pin
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([root, *filter(None, [env.get("PYTHONPATH")])])
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "fjr_pin.loop.warm", *jobs],
            stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            env=env,
        )  # fmt: skip
    except OSError:
        return None


def _end(child) -> None:
    """Close the child's lifeline and make sure it is gone."""
    try:
        child.stdin.close()
    except OSError:
        pass
    if child.poll() is None:
        child.kill()
    child.wait()


def _exit_when_parent_goes() -> None:
    """In the child: exit as soon as stdin (the parent's pipe) closes."""

    def watch():
        try:
            sys.stdin.buffer.read()
        finally:
            os._exit(3)

    threading.Thread(target=watch, daemon=True).start()


def _child(jobs) -> int:
    from fjr_pin.model import kinetics

    for job in jobs:
        if job == "kinetics":
            kinetics.coriolis_gravity_into.compile(kinetics_signature())
        elif job == "mass":
            kinetics.mass_matrix_after.compile(matrix_signature())
        elif job == "gravity":
            kinetics.gravity_rows_into.compile(gravity_signature())
        elif job == "matrix":  # numba's default level, as fast._compile_step compiles it
            kinetics.coriolis_matrix_after.compile(matrix_signature())
        else:
            return 2
    return 0


if __name__ == "__main__":
    _exit_when_parent_goes()
    sys.exit(_child(sys.argv[1:]))
