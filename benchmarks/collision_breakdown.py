"""Where the collision setting's step goes: its pieces timed in one process.

The contact run of ``sims.collision.run()`` with its defaults (panda, sensor noise,
friction observer, momentum observer + CollisionDetector, MotorPD) is timed as
``benchmarks/step_cost.py`` does (``collision_step_us``), and its parts are timed by
wrapping them: the controller's reference table (g(q_d) per step), the noise draw,
the compiled loop (Pinocchio calls + kernel + loads), the detector's
``compiled_finish`` (F̂ after the run); in a second run the step kernel's and the
loads kernel's calls (``step_kernel``, ``loads_kernel``). The floor (three calls) and the
six calls a step made before issue 24 are timed alone at the same state; the step
makes none from Python now (``calls_now`` = 0: M, C q̇, Cᵀq̇, g and C are computed in
the step kernel). Every number is µs per control step of the run (a part run once per
run is divided by the steps).

Usage: ``python benchmarks/collision_breakdown.py [--repeat 5] [--json] [--cpu]``; medians.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from contextlib import contextmanager

import numpy as np
import pinocchio as pin

import fjr_pin as fp
from fjr_pin.control import controllers
from fjr_pin.loop import fast
from observers import collision as oc

#: The clock of every measurement (``--cpu``: this thread's CPU time, which a busy
#: shared machine disturbs less than the wall clock).
CLOCK = time.perf_counter


@contextmanager
def _timed(owner, name, into: list):
    real = getattr(owner, name)

    def wrapper(*args, **kwargs):
        t0 = CLOCK()
        try:
            return real(*args, **kwargs)
        finally:
            into.append(CLOCK() - t0)

    setattr(owner, name, wrapper)
    try:
        yield
    finally:
        setattr(owner, name, real)


def _pinocchio_us(arm, calls: int, n_iter: int = 20000) -> float:
    """µs of ``calls`` (3 or 6) crba/Coriolis/gravity calls at the panda's home state."""
    m = arm.model
    datas = [arm.data, m.createData()][: calls // 3]
    q = arm.home()
    v = np.full(arm.nv, 0.3)
    crba, cor, grav = pin.crba, pin.computeCoriolisMatrix, pin.computeGeneralizedGravity
    t0 = CLOCK()
    for _ in range(n_iter):
        for d in datas:
            crba(m, d, q)
            cor(m, d, q, v)
            grav(m, d, q)
    return (CLOCK() - t0) / n_iter * 1e6


def _calls_now_us(arm, n_iter: int = 20000) -> float:
    """µs of the Pinocchio calls a collision-setting step makes from Python now: none
    since the seventh session (M, C q̇, Cᵀq̇, g and the implicit step's C at the true and
    the measured state all come from the kinetics kernels inside the step kernel; until
    then crba on two Datas). Kept as a key so that earlier runs' tables compare."""
    return 0.0


def one_run() -> dict[str, float]:
    """The parts of one contact run [µs per step]."""
    from sims import collision

    parts: dict[str, list] = {k: [] for k in ("simulate", "reference", "noise", "loop", "finish")}
    with (
        _timed(fp, "simulate", parts["simulate"]),
        _timed(controllers, "_reference_table", parts["reference"]),
        _timed(fp.Sensors, "draw_noise", parts["noise"]),
        _timed(fast.CompiledRun, "_loop", parts["loop"]),
        _timed(oc.CollisionDetector, "compiled_finish", parts["finish"]),
    ):
        out = collision.run()
    res = out.results["contact"]
    steps = len(res.t) - 1
    # the last call of each is the contact run's (the first the calibration's)
    return {k: v[-1] / steps * 1e6 if v else 0.0 for k, v in parts.items()}


def kernel_split() -> dict[str, float]:
    """[µs per step] of the step kernel's and the loads kernel's calls in one contact
    run (their compiled entry points wrapped; the wrapper's own cost subtracted), with
    the steps driven from Python (``fast.COMPILED_DRIVER = False``) so that each call is
    seen; ``loop`` in :func:`one_run` is the compiled driver's."""
    from sims import collision

    spent = {}
    real = getattr(fast, "_entry_point", None)
    if real is None:  # an older fjr-pin without it
        return {}

    def entry_point(kernel):
        fn = real(kernel)
        # the step's kernels (fast.StepKernels: terms, front, tail; one before them)
        # add up into step_kernel
        name = "loads_kernel" if kernel is fast.step_loads else "step_kernel"
        terms = (getattr(fast, "terms_kernel", None), getattr(fast, "terms_matrix_kernel", None))
        if name not in spent or name == "loads_kernel" or kernel in terms:
            spent[name] = [0.0, 0]  # a new run: the last one (the contact run's) counts

        def timed(*args):
            t0 = CLOCK()
            status = fn(*args)
            spent[name][0] += CLOCK() - t0
            spent[name][1] += 1
            return status

        return timed

    def noop(*args):
        return 0

    n_iter, t0 = 20000, CLOCK()
    for _ in range(n_iter):
        t1 = CLOCK()
        noop(1, 2)
        _ = CLOCK() - t1
    overhead = (CLOCK() - t0) / n_iter
    fast._entry_point = entry_point
    driver = getattr(fast, "COMPILED_DRIVER", None)
    fast.COMPILED_DRIVER = False  # the Python driver: the kernels' calls are visible
    try:
        out = collision.run()
    finally:
        fast._entry_point = real
        if driver is not None:
            fast.COMPILED_DRIVER = driver
    steps = len(out.results["contact"].t) - 1
    return {k: (v[0] - v[1] * overhead) / steps * 1e6 for k, v in spent.items()}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cpu", action="store_true", help="time.thread_time instead of the wall clock")
    args = ap.parse_args(argv)
    global CLOCK
    CLOCK = time.thread_time if args.cpu else time.perf_counter
    arm = fp.RobotArm.load("panda")
    one_run()  # warm: compiles or loads the kernels
    rows = []
    for _ in range(args.repeat):
        r = one_run()
        r["floor"] = _pinocchio_us(arm, 3)
        r["six_calls"] = _pinocchio_us(arm, 6)
        r["calls_now"] = _calls_now_us(arm)
        r["loop_minus_calls_now"] = r["loop"] - r["calls_now"]
        r["rest"] = r["simulate"] - r["loop"] - r["reference"] - r["noise"] - r["finish"]
        r.update(kernel_split())  # the last contact run's (the calibration's are replaced)
        rows.append(r)
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    med["ratio_to_floor"] = med["simulate"] / med["floor"]
    if args.json:
        print(json.dumps(med, indent=2))
    else:
        for k, v in med.items():
            print(f"{k:16s} {v:8.2f}")
    return med


if __name__ == "__main__":
    main()
