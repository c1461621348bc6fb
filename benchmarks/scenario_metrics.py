"""Record, or compare against a recording, every scenario's metrics and loop outputs.

A regression check of "identical before and after" for refactors that must not change
behaviour (issue 15: the control step written once, simulate() in parts). It is NOT a
physics test: the recorded values are the code's own output, taken as the reference
only for the question "did the refactor change any number?". Physics is tested against
theory in tests/.

What is recorded:

* ``scenarios``: for each of the five scenarios run with its defaults, the metrics as
  ``summary.json`` holds them (:func:`sims._common.json_safe`) and a SHA-256 of every
  signal array of every variant's :class:`~fjr_pin.SimResult` (bit-identical check);
* ``loops``: a SHA-256 of the signals of small direct :func:`fjr_pin.simulate` runs that
  cover each integrator, both loops (compiled and Python), rigid and flexible plants,
  loads, a torque limit, sensor noise and substeps.

Usage::

    python benchmarks/scenario_metrics.py record before.json   # on the unchanged code
    python benchmarks/scenario_metrics.py compare before.json  # after; exit 1 on a change
    python benchmarks/scenario_metrics.py diff before.json after.json  # two recordings

Run with ``FJR_PIN_CACHE_DIR`` set to a private folder when others share the machine.
``scenario_metrics_b3a5311.json`` is the recording of commit b3a5311, the fourth session's
end: ``integrator="implicit"`` the default (187 values moved on purpose against the
previous recording eb7ac07: the flexible-joint scenarios' metrics, see issue 11's
closing note; seed-dob and dob-frequency unchanged). The refactors before it (functions
split under 80 lines, named layouts, kernel variants) gave eb7ac07's bits exactly.
``scenario_metrics_180d6be.json`` is the recording after issue 24 (C q̇, Cᵀq̇ and g from
the O(n) recursion of ``fjr_pin.model.kinetics`` instead of the Coriolis matrix and
``computeGeneralizedGravity``: the same quantities to round-off, summed in another
order). Against b3a5311, 14 of the scenarios' metrics moved, 12 of them by ≤ 4e-12
relative and two final errors at the round-off floor (4.0194448e-08 -> 4.0194447e-08,
2.14507653e-08 -> 2.14507656e-08: absolute 8e-16 and 3e-16), ten orders below the
integrators' own error against Radau (6e-5 rad at 1 ms, tests/test_implicit.py);
friction-observer and dob-frequency are bit-identical, and every compiled/Python loop
pair that was identical is still identical.
``scenario_metrics_a302088.json`` is the recording after the implicit step's Coriolis
matrix moved into the kinetics kernel (issue 24, branch speed2): against a recording of
the branch point 4924303 (which already differed from 180d6be's file in 87 values),
every loop unchanged, seed-dob, friction-observer and dob-frequency bit-identical, and
collision's and tomei-pd's metrics moved at round-off (≤ 2.4e-12 relative; tomei-pd's
final errors by 3.8e-17 and 6.6e-16 absolute), see benchmarks/README.md.
``scenario_metrics_fa7371f.json``: after g(q_d) of a motor PD's reference came from the
kinetics recursion's gravity pass instead of ``computeGeneralizedGravity`` (issue 24,
seventh session). Against a recording of its parent 4eaa491 (which differs from
a302088's file only in collision's two event counts, 3 -> 1, the event merge of issue
20): seed-dob, friction-observer and dob-frequency bit-identical; 9 metrics of
collision and tomei-pd moved by ≤ 1.2e-12 relative, tomei-pd's near-zero final error
by 9e-17 absolute; the flexible loops' signals moved at round-off, and every
compiled/Python pair that was identical is still identical.
``scenario_metrics_0aaf75d.json``: after M came from the kinetics work
(``mass_matrix_after``) instead of ``crba`` in both loops (issue 24, seventh session).
Against fa7371f: 52 metrics of all five scenarios moved at round-off, ≤ 2.9e-10
relative where the value is not itself at the round-off floor (a stick-slip
oscillation of friction-observer, 0.0076414069267 -> 0.0076414069244, the largest),
≤ 1.2e-11 absolute everywhere; every compiled/Python pair that was identical is still
identical.
``scenario_metrics_bc45028.json``: after the loads' and the detector's point Jacobians
came from the kinetics' placements instead of ``computeJointJacobians`` (issue 24,
eighth session; the compiled step driver, the notice thread and the compiled
``onset_end`` after it changed no bit). Against 0aaf75d: only runs with a load moved
(their τ_ext at round-off, and what follows from it); 4 metrics of collision moved,
≤ 1.1e-12 relative (force_estimate_rel_error 0.01441545321401755 ->
0.014415453214033045, the largest); seed-dob, friction-observer, tomei-pd and
dob-frequency are bit-identical, and every compiled/Python pair that was identical is
still identical.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys

import numpy as np

SCENARIOS = ("seed-dob", "friction-observer", "collision", "tomei-pd", "dob-frequency")


def _digest(result) -> dict[str, str]:
    out = {"t": hashlib.sha256(np.ascontiguousarray(result.t).tobytes()).hexdigest()[:16]}
    for key in sorted(result.signals):
        a = np.ascontiguousarray(result.signals[key], dtype=float)
        out[key] = hashlib.sha256(a.tobytes()).hexdigest()[:16]
    return out


def _scenario_records() -> dict:
    import sims
    from sims._common import json_safe

    records = {}
    for name in SCENARIOS:
        out = sims.run(name)
        records[name] = {
            "metrics": json_safe(out.metrics),
            "signals": {v: _digest(r) for v, r in out.results.items()},
        }
        print(f"  {name}: {len(out.metrics)} metrics", file=sys.stderr)
    return records


def _loop_cases():
    """(name, thunk) pairs of small simulate() runs covering the loop's branches."""
    import fjr_pin as fp
    from observers import FirstOrderFrictionObserver, MomentumObserver

    arm = fp.RobotArm.from_name("panda")
    qc = np.array([0.0, -0.4, 0.0, -2.0, 0.0, 1.6, 0.8])
    traj = fp.Sine(center=qc, amplitude=np.full(7, 0.2), frequency=1.0, phase=-np.pi / 2)
    lugre = fp.LuGre(sigma0=1e5, sigma1=2 * np.sqrt(1e5 * 0.5), sigma2=0.4, fc=1.0, fs=1.5)
    flex = fp.FlexibleJointPlant(arm, fp.FlexibleJoints(1e4, 0.5, friction=lugre))
    rigid = fp.RigidPlant(arm, fp.CoulombViscous(fc=2.0, fv=0.1))
    push = fp.PointForce("panda_link5", (0.0, 20.0, 0.0), t_start=0.1, t_end=0.2)

    def obs(dt):
        return [
            FirstOrderFrictionObserver(dt, 100.0, 0.5),
            MomentumObserver(arm, dt, 50.0),
        ]

    def flex_run(integrator, compiled, t_final=0.3, dt=1e-3, **kw):
        return lambda: fp.simulate(
            flex, fp.MotorPD(1000.0, 50.0, traj), t_final, dt, q0=qc - 0.2, observers=obs(dt),
            loads=[push], integrator=integrator, compiled=compiled, **kw,
        )  # fmt: skip

    def rigid_run(integrator, compiled, t_final=0.3, plant=rigid, **kw):
        return lambda: fp.simulate(
            plant, fp.JointPDGravity(50.0, 2.0, traj), t_final, q0=qc - 0.2,
            observers=[MomentumObserver(arm, 1e-3, 50.0, torque="motor")], loads=[push],
            integrator=integrator, compiled=compiled, **kw,
        )  # fmt: skip

    noisy = fp.Sensors(noise={"q": 1e-4, "dq": 1e-3}, seed=3)
    return [
        ("flex-fast-compiled", flex_run("fast", True)),
        ("flex-fast-python", flex_run("fast", False)),
        ("flex-fast-limit", flex_run("fast", True, torque_limit=20.0)),
        ("flex-fast-substeps", flex_run("fast", "auto", substeps=2)),
        ("flex-fast-noise", flex_run("fast", "auto", sensors=noisy)),
        ("flex-symplectic-compiled", flex_run("symplectic", True)),
        ("flex-symplectic-python", flex_run("symplectic", False)),
        ("flex-rk4", flex_run("rk4", "auto", t_final=0.02, substeps=20)),
        ("flex-radau", flex_run("radau", "auto", t_final=0.005)),
        ("rigid-fast-compiled", rigid_run("fast", True)),
        ("rigid-fast-python", rigid_run("fast", False)),
        ("rigid-symplectic-compiled", rigid_run("symplectic", True)),
        ("rigid-symplectic-python", rigid_run("symplectic", False)),
        # BDF on a discontinuous Coulomb law crawls: the reference runs use no friction
        ("rigid-bdf", rigid_run("bdf", "auto", t_final=0.005, plant=fp.RigidPlant(arm))),
        ("diverges-compiled", flex_run("fast", True, dt=4e-3, t_final=0.2)),
        ("diverges-python", flex_run("fast", False, dt=4e-3, t_final=0.2)),
    ]


def record(parts=("loops", "scenarios")) -> dict:
    out = {}
    if "loops" in parts:
        out["loops"] = _loop_records()
    if "scenarios" in parts:
        out["scenarios"] = _scenario_records()
    return out


def _loop_records() -> dict:
    loops = {}
    for name, thunk in _loop_cases():
        try:
            loops[name] = _digest(thunk())
        except Exception as exc:  # an error's type and text are behaviour too
            loops[name] = f"{type(exc).__name__}: {exc}"
        print(f"  loop {name}", file=sys.stderr)
    return loops


def _diff(before, after, path="") -> list[str]:
    if isinstance(before, dict) and isinstance(after, dict):
        lines = []
        for key in sorted(set(before) | set(after)):
            if key not in after:
                lines.append(f"{path}{key}: missing after")
            elif key not in before:
                lines.append(f"{path}{key}: new after")
            else:
                lines += _diff(before[key], after[key], f"{path}{key}.")
        return lines
    return [] if before == after else [f"{path[:-1]}: {before!r} -> {after!r}"]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mode", choices=("record", "compare", "diff"))
    p.add_argument("path", help="the JSON file to write (record) or to compare against")
    p.add_argument("other", nargs="?", help="diff: a second recording to compare with")
    p.add_argument("--only", choices=("loops", "scenarios"), help="record/compare only this part")
    args = p.parse_args(argv)
    parts = (args.only,) if args.only else ("loops", "scenarios")
    if args.mode == "diff":
        with open(args.other) as f:
            now = json.load(f)
    else:
        now = record(parts)
    if args.mode == "record":
        with open(args.path, "w") as f:
            json.dump(now, f, indent=1, sort_keys=True)
        print(f"wrote {args.path}")
        return 0
    with open(args.path) as f:
        before = {k: v for k, v in json.load(f).items() if k in now}
    lines = _diff(before, now)
    for line in lines:
        print(line)
    print("identical" if not lines else f"{len(lines)} differences")
    return 0 if not lines else 1


if __name__ == "__main__":
    sys.exit(main())
