"""A cold first run compiles on two cores (issue 24's cold start).

With empty numba caches the first compiled run of a process compiles, one after the
other, the O(n) kinetics recursion (:func:`fjr_pin.model.kinetics.coriolis_gravity_into`
and the mass matrix, which the run's first :meth:`~fjr_pin.RobotArm.terms` needs, ~3 s),
the step's terms kernel, its components (front) kernel, and its plant step — the tail
kernel of :class:`fjr_pin.loop.fast.StepKernels` (:func:`fjr_pin.loop.fast.step_tail`
with the friction law, the solves and the recording, ~5 s). The tail depends only on the
run's :class:`~fjr_pin.loop.fast.KernelVariant`, known before anything runs:
:func:`compile_cold_kernels` starts a child process that compiles it, and returns at
once; this process compiles the kinetics, resets the components and compiles the terms
and the front, and waits for the child (:func:`wait_for`) only when it needs the tail.
The child writes numba's on-disk cache, which this process then loads instead of
compiling. The kernels and their machine code are the ones a serial compile gives (the
same sources and optimisation levels): only the wall time changes.

It does nothing when the tail is already compiled or cached, when this process has no
kinetics of its own to compile meanwhile, with one core, with ``NUMBA_DISABLE_JIT``, or
with ``FJR_PIN_PARALLEL_COMPILE=0``. The child is a fork of this process in a script or
the CLI (:func:`can_fork`), else a fresh interpreter. It is bound to this process: it
exits when its pipe from here (a fresh interpreter's stdin) closes, which the operating
system does when this process dies; it is killed if it outlives its use (and at exit).
If the child fails or is slow, this process compiles what it needs itself, as before.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import threading
from pathlib import Path

#: Seconds to wait for the child once this process needs its kernel (it is then killed
#: and this process compiles the kernel itself).
CHILD_TIMEOUT_S = 300.0

#: The kernel variants this process has already looked at: a later run of one of them
#: finds its kernels compiled (by the first run) and skips the checks (0.6 ms a run:
#: the on-disk cache index of the tail kernel is read when it is not in this process).
_LOOKED_AT: set = set()
#: Tail kernel (a dispatcher) -> the child compiling it.
_PENDING: dict = {}
_LOCK = threading.Lock()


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


def step_signature() -> tuple:
    """(k, p): the signature of each of a step's three kernels (``fast.StepKernels``)."""
    from numba import types

    return (types.int64, types.int64)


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
    """Start a child compiling the tail kernel of ``spec`` (a
    :class:`~fjr_pin.loop.simulation.RunSpec` the compiled loop can run) while this
    process compiles the rest; returns True if the child was started (it is waited for
    by :func:`wait_for`, when the tail is compiled). Call it before the run's first
    :meth:`~fjr_pin.RobotArm.terms`."""
    from fjr_pin.loop import fast
    from fjr_pin.model import kinetics

    if not enabled():
        return False
    variant = fast.KernelVariant.of_spec(spec)
    if variant in _LOOKED_AT:
        return False
    _LOOKED_AT.add(variant)
    if not is_cold(kinetics.coriolis_gravity_into, kinetics_signature()):
        return False  # this process would have little to do meanwhile: compile serially
    tail = fast._tail_kernel(variant)
    if not is_cold(tail, step_signature()):
        return False
    jobs = [f"tail={tail.py_func.__module__}={tail.py_func.__code__.co_filename}"]
    if is_cold(kinetics.mass_matrix_after, matrix_signature()):
        # M (0.6 s), which this process needs after the kinetics (3 s): first
        jobs.insert(0, "mass")
    child = _spawn(jobs)
    if child is None:
        return False
    with _LOCK:
        _PENDING[tail] = child
    return True


def wait_for(kernel) -> None:
    """Wait for the child compiling ``kernel`` (if one is), so that this process loads
    it from numba's cache; a child slower than :data:`CHILD_TIMEOUT_S` is killed."""
    with _LOCK:
        child = _PENDING.pop(kernel, None)
    if child is None:
        return
    try:
        child.wait(timeout=CHILD_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pass
    finally:
        _end(child)


def _end_all() -> None:
    """At exit: no child outlives this process's use of it."""
    with _LOCK:
        children = list(_PENDING.values())
        _PENDING.clear()
    for child in children:
        _end(child)


atexit.register(_end_all)


#: The threads of fjr-pin that may run while it forks (they hold no lock while idle).
_OWN_THREADS = ("fjr-pin notices",)


def can_fork() -> bool:
    """Whether the compile child may be a fork of this process: on Linux, from the main
    thread of a process whose other threads are fjr-pin's own (a script, the CLI). A
    fork copies no thread but the caller, so a lock another thread held at that moment
    (a Jupyter kernel's, a Dask worker's) would stay held in the child for good: those
    processes start a fresh interpreter instead (~0.9 s later on a cold start)."""
    if not sys.platform.startswith("linux") or not hasattr(os, "fork"):
        return False
    if threading.current_thread() is not threading.main_thread():
        return False
    main = threading.main_thread()
    return all(t is main or t.name in _OWN_THREADS for t in threading.enumerate())


def _spawn(jobs, fork: bool | None = None):
    """The child compiling ``jobs`` (None if it cannot start): a fork of this process
    where :func:`can_fork` (it starts at once, with everything imported: ~0.9 s less than
    a fresh interpreter, on a cold start's critical path), else a fresh interpreter."""
    if fork is None:
        fork = can_fork()
    if fork:
        return _fork(jobs)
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


class _Lifeline:
    """The parent's end of a forked child's pipe (``stdin`` of a spawned one)."""

    def __init__(self, fd: int):
        self.fd = fd

    def close(self) -> None:
        if self.fd >= 0:
            fd, self.fd = self.fd, -1
            os.close(fd)


class _Forked:
    """A forked child, with the part of :class:`subprocess.Popen` :func:`_end` and
    :func:`wait_for` use."""

    def __init__(self, pid: int, lifeline: int):
        self.pid, self.stdin, self.returncode = pid, _Lifeline(lifeline), None

    def poll(self):
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout=None):
        import time

        end = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if end is not None and time.monotonic() > end:
                raise subprocess.TimeoutExpired("fjr-pin compile child", timeout)
            time.sleep(0.005)
        return self.returncode

    def kill(self) -> None:
        if self.returncode is None:
            try:
                os.kill(self.pid, 9)
            except ProcessLookupError:
                pass


def _fork(jobs):
    """Fork a child that compiles ``jobs`` and exits; it also exits as soon as the pipe
    from this process closes (this process ended it, or died). numba's compiler lock is
    held across the fork, so that no other thread of this process is inside a compile
    the child would inherit half-done; the child writes nothing on this process's
    stdout/stderr and runs none of its exit handlers."""
    import warnings

    from numba.core.compiler_lock import global_compiler_lock

    read, write = os.pipe()
    with global_compiler_lock, warnings.catch_warnings():
        # Python >= 3.12 warns on a fork of a process with threads: the child here
        # only compiles (the lock above) and leaves by os._exit
        warnings.simplefilter("ignore", DeprecationWarning)
        try:
            pid = os.fork()
        except OSError:
            os.close(read), os.close(write)
            return None
        if pid == 0:  # the child
            code = 1
            try:
                os.close(write)
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 1), os.dup2(devnull, 2)
                warnings.simplefilter("ignore")  # nothing goes through sys.stderr's lock
                _exit_when_closed(read)
                code = _child(jobs)
            finally:
                os._exit(code)
    os.close(read)
    return _Forked(pid, write)


def _end(child) -> None:
    """Close the child's lifeline and make sure it is gone."""
    try:
        child.stdin.close()
    except OSError:
        pass
    if child.poll() is None:
        child.kill()
    child.wait()


def _exit_when_closed(fd: int) -> None:
    """In the child: exit as soon as the parent's pipe (file descriptor ``fd``) closes."""

    def watch():
        try:
            while os.read(fd, 4096):
                pass
        finally:
            os._exit(3)

    threading.Thread(target=watch, daemon=True).start()


def _child(jobs) -> int:
    """Compile ``jobs``: ``mass`` (the mass matrix's kernel) and
    ``tail=<module name>=<file>`` (a generated tail kernel, at the level
    :func:`fjr_pin.loop.fast._compile_step` compiles it)."""
    import importlib.util

    from fjr_pin.loop import fast

    for job in jobs:
        if job == "mass":  # at numba's default level, as a Python call compiles it
            from fjr_pin.model import kinetics

            kinetics.mass_matrix_after.compile(matrix_signature())
            continue
        kind, _, where = job.partition("=")
        modname, _, path = where.partition("=")
        if kind != "tail" or not modname or not path:
            return 2
        module = sys.modules.get(modname)  # a forked child has it already
        if module is None:
            spec = importlib.util.spec_from_file_location(modname, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[modname] = module
            spec.loader.exec_module(module)
        with fast._opt_level(fast.STEP_OPT_LEVEL):
            module.tail.compile(step_signature())
    return 0


if __name__ == "__main__":
    _exit_when_closed(sys.stdin.fileno())
    sys.exit(_child(sys.argv[1:]))
