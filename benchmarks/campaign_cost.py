"""Cost of a collision detection campaign (issue 12): runs per second, and what 2 workers give.

Run:  python benchmarks/campaign_cost.py [--json] [--runs N] [--t-final T] [--quick]

Measured on the panda (the campaign's defaults: 2 s runs, 3 residual variants, noise):

* ``wall_s``: the whole ``fjr-pin campaign collision --runs N --workers 2`` command in
  a fresh process, as a user runs it (imports, the LocalCluster's start, the worker
  processes' imports and kernel loads, the calibration runs, the N runs, the tables
  and plots); ``runs_per_s`` = N / wall_s; the target is 1,000 runs in <= 120 s;
* ``serial_runs_per_s`` and ``cluster_runs_per_s``: the runs alone (``fp.sweep`` of
  the campaign's per-run function, fixed thresholds), in this process and on a warm
  LocalCluster of 2 workers; ``speedup_2_workers`` is their ratio (target >= 1.7);
* ``identical``: the per-run metrics of those two are equal, run by run;
* ``cpu_s_per_run`` (CPU time of one run in this process) and ``cpu_bound_wall_s`` =
  N × cpu_s_per_run / workers: the runs' share of the wall time on idle cores (a
  shared machine's load inflates the wall times above; ``load_average_1min`` says
  how loaded it was).

``--breakdown ROBOT`` instead times the parts of one run (``collision_run``, after a
warm-up run) in thread CPU time, the median over ``--alone`` runs of the campaign's
per-run function: the closed loop (``fp.simulate``), the sensor noise
(``Sensors.measure``), the observers' replay on the noisy log (``_replay``), the
detector statistics and the force error. ROBOT is a name or a URDF path.

The machine is shared and noisy: expect +-20 % between runs.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

import fjr_pin as fp
import sims.campaigns as C


def _rows(table) -> list:
    keep = [c for c in table.columns if "." in c]
    out = []
    for rec in table[keep].to_dict("records"):
        out.append(json.dumps({k: np.asarray(v, dtype=float).tolist() for k, v in rec.items()}))
    return out


def runs_alone(n: int, t_final: float, workers: int) -> tuple[float, float, bool, float]:
    """(serial runs/s, cluster runs/s, identical, CPU s per run in this process) of n
    runs of the per-run function."""
    cfg = C.CampaignConfig(t_final=t_final)
    thresholds = {v: [0.3] * 7 for v in C.VARIANTS}  # fixed: the runs, not the calibration
    fn = functools.partial(C.collision_run, config=asdict(cfg), thresholds=thresholds)
    points = [{"run": i, "seed": 123} for i in range(n)]
    fn(**points[0])  # warm: imports, geometry, kernels
    t0, c0 = time.perf_counter(), time.process_time()
    serial = fp.sweep(fn, points, workers=1, progress=False)
    serial_rate = n / (time.perf_counter() - t0)
    cpu_per_run = (time.process_time() - c0) / n
    with fp.cluster(workers=workers):
        fp.sweep(fn, [{"run": 10**6 + i, "seed": 123} for i in range(2 * workers)], progress=False)
        t0 = time.perf_counter()
        parallel = fp.sweep(fn, points, progress=False)
        cluster_rate = n / (time.perf_counter() - t0)
    return serial_rate, cluster_rate, _rows(serial) == _rows(parallel), cpu_per_run


def breakdown(robot: str, n: int, t_final: float) -> dict:
    """Thread CPU time [ms] per part of one run of ``collision_run`` (median over n)."""
    import fjr_pin.loop.sensors as S

    parts = {"simulate": (C.fp, "simulate"), "measure": (S.Sensors, "measure"),
             "replay": (C, "_replay"), "statistics": (C, "residual_statistics"),
             "force_error": (C, "_force_error"), "draw": (C, "draw_run")}  # fmt: skip
    acc = dict.fromkeys(parts, 0.0)
    saved = {name: getattr(owner, attr) for name, (owner, attr) in parts.items()}

    def timed(name, f):
        def g(*a, **k):
            t = time.thread_time()
            try:
                return f(*a, **k)
            finally:
                acc[name] += time.thread_time() - t

        return g

    cfg = C.CampaignConfig(t_final=t_final, robot=robot)
    nv = C._arm_setup(robot)[0].nv
    fn = functools.partial(
        C.collision_run, config=asdict(cfg), thresholds={v: [0.3] * nv for v in C.VARIANTS}
    )
    fn(run=0, seed=123)  # warm: imports, geometry, kernels
    rows = []
    try:
        for name, (owner, attr) in parts.items():
            setattr(owner, attr, timed(name, saved[name]))
        for i in range(n):
            for name in acc:
                acc[name] = 0.0
            t = time.thread_time()
            fn(run=i, seed=123)
            rows.append({"total": time.thread_time() - t, **acc})
    finally:
        for name, (owner, attr) in parts.items():
            setattr(owner, attr, saved[name])
    out = {k: round(1e3 * float(np.median([r[k] for r in rows])), 2) for k in rows[0]}
    out["other"] = round(out["total"] - sum(out[k] for k in parts), 2)
    return {"robot": robot, "nv": nv, "runs": n, "thread_cpu_ms": out,
            "load_average_1min": round(os.getloadavg()[0], 2)}  # fmt: skip


def whole_campaign(runs: int, t_final: float, workers: int) -> float:
    """Wall time of ``fjr-pin campaign collision`` in a fresh process [s]."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "fjr_pin.cli", "campaign", "collision", "--runs", str(runs),
               "--seed", "1", "--t-final", str(t_final), "--workers", str(workers),
               "--out", str(Path(tmp) / "c"), "--no-progress", "--json"]  # fmt: skip
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000, help="runs of the whole campaign")
    ap.add_argument("--t-final", type=float, default=2.0, help="duration of each run [s]")
    ap.add_argument("--alone", type=int, default=100, help="runs of the serial/cluster comparison")
    ap.add_argument("--workers", type=int, default=2, help="Dask worker processes")
    ap.add_argument("--quick", action="store_true", help="100 runs, 40 in the comparison")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--breakdown", metavar="ROBOT", help="only the parts of one run (module doc)")
    args = ap.parse_args()
    if args.quick:
        args.runs, args.alone = 100, 40
    if args.breakdown:
        out = breakdown(args.breakdown, args.alone, args.t_final)
        print(json.dumps(out, indent=2) if args.json else out)
        return 0
    serial_rate, cluster_rate, identical, cpu = runs_alone(args.alone, args.t_final, args.workers)
    wall = whole_campaign(args.runs, args.t_final, args.workers)
    out = {
        "robot": "panda",
        "runs": args.runs,
        "t_final_s": args.t_final,
        "workers": args.workers,
        "wall_s": round(wall, 2),
        "runs_per_s": round(args.runs / wall, 2),
        "serial_runs_per_s": round(serial_rate, 2),
        "cluster_runs_per_s": round(cluster_rate, 2),
        "speedup_2_workers": round(cluster_rate / serial_rate, 3),
        "identical": identical,
        # what the machine's load hides: CPU time of one run, and N runs on idle cores
        "cpu_s_per_run": round(cpu, 4),
        "cpu_bound_wall_s": round(args.runs * cpu / args.workers, 1),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k:20s} {v}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
