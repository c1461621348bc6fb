"""sims.campaign: seeded collision campaigns on Dask, the residual variants, the ROC.

Held against theory and independent code: the replayed residuals follow eq. (40) and
(42), r ≈ K_O/(s + K_O)(τ_ext [+ τ_f − τ̂_f]), and equal the in-loop observer
bit for bit without noise; the vectorised detector statistics equal the event list of
``observers.detect_collisions`` (a separate, sample-by-sample implementation); the
metrics of a campaign are identical whether it runs in this process, on a
LocalCluster, or on a separately started ``dask scheduler`` with ``dask worker``
processes; a campaign interrupted by SIGINT and resumed ends with the table of an
uninterrupted one.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import fjr_pin as fp
import sims.campaigns as C  # the module (sims.campaign is the function)
from fjr_pin.cli import main
from observers import FirstOrderFrictionObserver, MomentumObserver, detect_collisions

#: The metric columns compared across engines (everything a run computes).
METRICS = ["peak_before", "peak_after", "false_alarms", "delay_s", "isolated_joint",
           "force_rel_error", "contact", "joint", "force_N", "onset_s"]  # fmt: skip


def _metrics(folder: Path) -> pd.DataFrame:
    t = pd.read_parquet(folder / "runs.parquet")
    out = t[["run", "variant", *METRICS]].copy()
    for col in ("false_alarms", "delay_s", "isolated_joint"):
        out[col] = [json.dumps([None if np.isnan(x) else x for x in np.asarray(v, float)])
                    for v in out[col]]  # fmt: skip
    return out.sort_values(["run", "variant"]).reset_index(drop=True)


# ---------------------------------------------------------------------- draws
def test_draws_are_seeded_and_cover_the_stated_ranges():
    cfg = C.CampaignConfig()
    arm, links, *_ = C._arm_setup("panda")
    assert C.draw_run(cfg, 7, 3) == C.draw_run(cfg, 7, 3)
    assert C.draw_run(cfg, 7, 3) != C.draw_run(cfg, 8, 3)
    draws = [C.draw_run(cfg, 1, i) for i in range(1500)]
    contact = [d for d in draws if d["contact"]]
    # 30 % contact-free: binomial(1500, 0.3) is within 0.3 ± 0.05 with p > 0.9999
    assert abs(1 - len(contact) / len(draws) - 0.3) < 0.05
    assert {d["link"] for d in contact} == set(links)  # any moving link
    assert {d["profile"] for d in contact} == set(C.PROFILES)
    for d in contact:
        assert 0.3 * cfg.t_final <= d["onset_s"] <= 0.7 * cfg.t_final
        if d["profile"] == "impact":
            assert 0.01 <= d["duration_s"] <= 0.05
        assert np.linalg.norm(d["force"]) == pytest.approx(d["force_N"])
    scales = np.concatenate([d["friction_scale"] for d in draws])
    assert scales.min() >= 0.7 and scales.max() <= 1.3 and scales.std() > 0.15


def test_contact_points_lie_on_the_link_geometry():
    """Every drawn point is a vertex of the link's collision mesh: its world position
    is within the mesh's bounding box around the link frame (a few decimetres)."""
    arm, links, home, points, f_ref = C._arm_setup("panda")
    for link in links:
        pts = points[link]
        assert pts.shape[1] == 3 and len(pts) > 10  # a mesh, not the CoM fallback
        assert np.abs(pts).max() < 0.35
    # the reference force: the largest gravity torque at home over the reach
    assert 5.0 < f_ref < 200.0


# ---------------------------------------------------------------------- residuals
def _first_order(x: np.ndarray, gain: float, dt: float) -> np.ndarray:
    """K_O/(s + K_O) applied to a signal held over each sample (exact discretisation)."""
    a = np.exp(-gain * dt)
    y = np.zeros_like(x)
    for k in range(1, len(x)):
        y[k] = a * y[k - 1] + (1 - a) * x[k - 1]
    return y


@pytest.mark.slow
def test_replayed_residuals_follow_eq_40_and_42_and_equal_the_loop():
    cfg = C.CampaignConfig(noise=0.0, t_final=1.0)
    s = next(d for d in (C.draw_run(cfg, 2, i) for i in range(50))
             if d["contact"] and d["profile"] == "step")  # fmt: skip
    res, R, tau_f_hat = C.simulate_run(cfg, s)
    dt, K = cfg.dt, cfg.observer_gain
    # eq. (40): the link-side residual is the first-order filter of tau_ext
    link_ref = _first_order(res.tau_ext, K, dt)
    peak = np.abs(res.tau_ext).max()
    assert peak > 0.5
    assert np.abs(R["link"] - link_ref).max() < 0.02 * peak
    # eq. (42): the motor-side residual also carries the motor friction
    motor_ref = _first_order(res.tau_ext + res.tau_f, K, dt)
    assert np.abs(R["motor"] - motor_ref).max() < 0.02 * peak
    assert np.abs(R["motor"] - link_ref).max() > 0.2  # friction [~0.5 N*m] shows
    comp_ref = _first_order(res.tau_ext + res.tau_f - tau_f_hat, K, dt)
    assert np.abs(R["motor_comp"] - comp_ref).max() < 0.02 * peak
    # the replay is the loop's own observer: bit-identical without noise
    arm = C._arm_setup("panda")[0]
    jv = C.config_joint_values(cfg)  # K, B, kp, kd derived from the arm
    sc, size = np.asarray(s["friction_scale"]), jv.motor_inertia / 0.5
    nf = C.NOMINAL_FRICTION
    fr = C.LuGre(sigma0=nf["sigma0"] * size, sigma1=nf["sigma1"] * size,
                 sigma2=nf["sigma2"] * sc * size, fc=nf["fc"] * sc * size,
                 fs=nf["fs"] * sc * size, vs=nf["vs"])  # fmt: skip
    plant = fp.FlexibleJointPlant(arm, fp.FlexibleJoints(jv.stiffness, jv.motor_inertia,
                                                         0.0, friction=fr))  # fmt: skip
    traj = fp.Sine(arm.home(), s["amplitude"], s["frequency"], s["phase"])
    B = jv.motor_inertia
    obs = [
        FirstOrderFrictionObserver(dt, cfg.friction_observer_gain, B, name="fo"),
        MomentumObserver(arm, dt, K, name="j"),
        MomentumObserver(arm, dt, K, torque="motor", motor_inertia=B, name="m"),
    ]
    loop = fp.simulate(plant, fp.MotorPD(jv.kp, jv.kd, traj), cfg.t_final, dt,
                       q0=traj(0.0)[0], dq0=traj(0.0)[1], observers=obs, loads=[C._load(s)])  # fmt: skip
    np.testing.assert_array_equal(loop["j.r"], R["link"])
    np.testing.assert_array_equal(loop["m.r"], R["motor"])


def test_detector_statistics_equal_detect_collisions_sample_by_sample():
    """The vectorised statistics are the detector without hysteresis, its events merged
    over the same 50 ms hold: first event after the onset (time, isolated joint) and
    the number of events before it, as observers.detect_collisions finds them, at
    every scale."""
    rng = np.random.default_rng(5)
    dt, n, N = 1e-3, 4, 1200
    t = np.arange(N) * dt
    r = 0.3 * rng.standard_normal((N, n)).cumsum(axis=0) / np.sqrt(np.arange(1, N + 1))[:, None]
    r[700:900, :3] += np.linspace(0, 3, 200)[:, None] * np.array([1.0, -0.5, 0.8])
    c = np.array([0.5, 0.4, 0.6, 0.3])
    onset = 0.7
    stats = C.residual_statistics(r, c, t, onset)
    for i, s in enumerate(C.THRESHOLD_SCALES):
        res = fp.SimResult(t, {"q": np.zeros((N, n)), "dq": np.zeros((N, n)), "mo.r": r})
        events = detect_collisions(res, s * c)
        before = [e for e in events if e.t_detect < onset - 1e-12]
        after = [e for e in events if e.t_detect >= onset - 1e-12]
        # an event running through the onset is cut there by the statistics
        running = bool(before) and (before[-1].t_release is None or before[-1].t_release > onset)
        assert stats["false_alarms"][i] == len(before), s
        if running:  # the statistics start a new alarm at the first sample over from the onset
            k_on = int(np.searchsorted(t, onset - 1e-12))
            first = np.flatnonzero((np.abs(r[k_on:]) > s * c).any(axis=1))
            assert stats["delay_s"][i] == pytest.approx(t[k_on + first[0]] - onset, abs=1e-12)
            continue
        if after:
            assert stats["delay_s"][i] == pytest.approx(after[0].t_detect - onset, abs=1e-12)
            assert stats["isolated_joint"][i] == after[0].isolated_joint
        else:
            assert np.isnan(stats["delay_s"][i]) and stats["isolated_joint"][i] == -1
    # the scales span all cases: alarms before the onset, detections, misses
    assert max(stats["false_alarms"]) > 0 and min(stats["false_alarms"]) == 0
    assert np.isfinite(stats["delay_s"]).any() and np.isnan(stats["delay_s"]).any()
    assert len(set(stats["isolated_joint"]) - {-1}) >= 2


def _alarms_sample_by_sample(over, hold):
    """The hold rule as a detector runs it online: an alarm starts on a sample over
    threshold while none is on, and ends after ``hold`` consecutive samples under it.
    Returns (start samples, (first, last) over-threshold sample of the first alarm)."""
    on, under, starts, first = False, 0, [], None
    for k, o in enumerate(over):
        if o:
            if not on:
                starts.append(k)
            on, under = True, 0
            if len(starts) == 1:
                first = (starts[0], k)
        elif on:
            under += 1
            on = under < hold
    return starts, first if first is not None else (-1, -1)


def test_vectorised_alarms_follow_the_hold_rule_sample_by_sample():
    """The statistics' alarms at every scale at once (a row per scale) equal an online
    detector with the alarm hold, sample by sample: their starts (false alarms count
    them) and the span of the first alarm (delay and isolation come from it)."""
    rng = np.random.default_rng(11)
    for hold in (1, 2, 5, 50):
        for N in (0, 1, 7, 300):
            # bursts: sparse and dense rows, so that gaps of about `hold` occur
            over = rng.random((9, N)) < rng.uniform(0.0, 0.6, (9, 1))
            starts = C._alarm_starts(over, hold)
            first, last = C._first_alarms(over, hold)
            for row in range(over.shape[0]):
                ref_starts, (f, l_) = _alarms_sample_by_sample(over[row], hold)
                assert np.flatnonzero(starts[row]).tolist() == ref_starts, (hold, N, row)
                assert (first[row], last[row]) == (f, l_), (hold, N, row)


def test_metrics_from_a_hand_made_table():
    """detection within 50 ms, false alarms per contact-free hour, isolation, AUC."""
    S = len(C.THRESHOLD_SCALES)
    k = C.THRESHOLD_SCALES.index(1.0)

    def row(contact, delay, iso, joint, alarms, free_s):
        d = np.full(S, np.nan)
        d[: k + 1] = delay  # detected at and below the default scale
        i = np.where(np.isfinite(d), iso, -1)
        return dict(run=0, variant="link", status="ok", contact=contact, joint=joint,
                    delay_s=d.tolist(), isolated_joint=i.tolist(),
                    false_alarms=[alarms] * (k + 1) + [0] * (S - k - 1),
                    contact_free_s=free_s, force_rel_error=0.1 if contact else np.nan)  # fmt: skip

    rows = pd.DataFrame([row(True, 0.01, 3, 3, 0, 1.0), row(True, 0.08, 2, 2, 0, 1.0),
                         row(True, 0.02, 1, 2, 0, 1.0), row(False, np.nan, -1, -1, 1, 2.0)])  # fmt: skip
    m = C.variant_metrics(rows, k)
    assert m["detection_rate"] == pytest.approx(2 / 3)  # 80 ms is too late
    assert m["isolation_accuracy"] == pytest.approx(1 / 2)  # of the two in the window
    assert m["false_alarm_rate_per_hour"] == pytest.approx(1 / (5.0 / 3600))
    assert m["detection_delay_median_s"] == pytest.approx(0.02)
    roc = C.roc_curve(rows)
    # above the default scale: no alarm, no detection; at and below: both
    assert roc["false_positive_rate"][k] == 1.0 and roc["false_positive_rate"][k + 1] == 0.0
    assert C.auc(roc) == pytest.approx(0.5 * 2 / 3)  # (0, 0) to (1, 2/3), then to (1, 1)


# ---------------------------------------------------------------------- engines
@pytest.fixture
def dask_cli_cluster(tmp_path):
    """`dask scheduler` + two `dask worker` processes on 127.0.0.1, random ports; the
    address is read from the scheduler file. Killed (process groups) at the end."""
    exe = Path(sys.executable).parent / "dask"
    sched_file = tmp_path / "scheduler.json"
    procs = []

    def start(*args):
        procs.append(subprocess.Popen([str(exe), *args], start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))  # fmt: skip

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0",
              "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(sched_file))  # fmt: skip
        for _ in range(2):
            start("worker", "--scheduler-file", str(sched_file), "--nthreads", "1",
                  "--nworkers", "1", "--host", "127.0.0.1", "--no-dashboard")  # fmt: skip
        address = None
        for _ in range(600):  # up to 60 s on a loaded machine
            if sched_file.exists() and sched_file.stat().st_size:
                try:
                    address = json.loads(sched_file.read_text())["address"]
                    break
                except ValueError:  # being written
                    pass
            time.sleep(0.1)
        assert address, "dask scheduler did not write its address"
        from distributed import Client

        with Client(address, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=120)
        yield address
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()


@pytest.mark.slow
def test_same_seed_same_metrics_here_on_a_localcluster_and_on_dask_workers(
    tmp_path, capsys, dask_cli_cluster
):
    opts = ["campaign", "collision", "--runs", "10", "--seed", "4", "--t-final", "0.5"]
    assert main([*opts, "--workers", "1", "--out", str(tmp_path / "serial"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary == json.loads((tmp_path / "serial" / "summary.json").read_text())
    for f in ("runs.parquet", "roc.png", "delay_hist.png", "isolation.png"):
        assert (tmp_path / "serial" / f).stat().st_size > 1000, f
    assert summary["runs"] == 10 and summary["computed_runs"] == 10
    assert summary["reused_runs"] == 0 and set(summary["variants"]) == set(C.VARIANTS)
    for key in (
        "detection_rate",
        "false_alarm_rate_per_hour",
        "detection_delay_median_s",
        "detection_delay_p95_s",
        "isolation_accuracy",
        "force_rel_error_median",
        "auc",
    ):
        assert key in summary and summary[key] == summary["variants"]["link"][key]  # fmt: skip
    serial = _metrics(tmp_path / "serial")
    assert len(serial) == 30  # one row per run and variant
    C.campaign("collision", runs=10, seed=4, t_final=0.5, workers=2,
               out=tmp_path / "local", progress=False, plots=False)  # fmt: skip
    C.campaign("collision", runs=10, seed=4, t_final=0.5, scheduler=dask_cli_cluster,
               out=tmp_path / "remote", progress=False, plots=False)  # fmt: skip
    pd.testing.assert_frame_equal(_metrics(tmp_path / "local"), serial)
    pd.testing.assert_frame_equal(_metrics(tmp_path / "remote"), serial)


@pytest.mark.slow
def test_sigint_keeps_the_finished_runs_and_resume_computes_the_rest(tmp_path):
    out = tmp_path / "c"
    runs = 100
    cmd = [sys.executable, "-m", "fjr_pin.cli", "campaign", "collision", "--runs", str(runs),
           "--seed", "9", "--t-final", "0.5", "--workers", "2", "--out", str(out),
           "--no-progress"]  # fmt: skip
    proc = subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(1200):  # the first batch of rows lands (<= 120 s on a loaded machine)
            if list((out / "store").glob("part-*.parquet")) or proc.poll() is not None:
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "--resume" in err
    # no worker outlives the campaign (multiprocessing's resource tracker may take a
    # moment to notice that its parent is gone)
    for _ in range(300):
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    with pytest.raises(ProcessLookupError):
        os.killpg(proc.pid, 0)
    kept = fp.read_store(out / "store")
    assert 0 < len(kept) < runs and (kept["status"] == "ok").all()
    assert not list((out / "store").glob(".*tmp"))
    # the rest and the reference in this process (the engines agree: test above)
    s = C.campaign("collision", runs=runs, seed=9, t_final=0.5, workers=1, out=out,
                   resume=True, progress=False, plots=False)  # fmt: skip
    assert s["reused_runs"] == len(kept) and s["computed_runs"] == runs - len(kept)
    full = tmp_path / "full"
    shutil.rmtree(full, ignore_errors=True)
    C.campaign("collision", runs=runs, seed=9, t_final=0.5, workers=1, out=full,
               progress=False, plots=False)  # fmt: skip
    pd.testing.assert_frame_equal(_metrics(out), _metrics(full))


def test_campaign_input_checks(tmp_path):
    with pytest.raises(fp.ParameterError, match="unknown campaign"):
        C.campaign("friction", runs=2)
    with pytest.raises(fp.ParameterError, match="runs must be"):
        C.campaign("collision", runs=0)
    with pytest.raises(fp.ParameterError, match="unknown settings"):
        C.campaign("collision", runs=2, gain=3)
    with pytest.raises(fp.ParameterError, match="friction_mismatch"):
        C.CampaignConfig(friction_mismatch=1.5)


def test_a_failed_run_is_a_row_with_its_error_and_the_summary_counts_it(tmp_path):
    """A run that raises (here: diverges) is recorded with its error in the table;
    the metrics come from the other runs and the plots still draw."""
    cfg = C.CampaignConfig(t_final=0.3)
    thresholds = {v: [0.3] * 7 for v in C.VARIANTS}

    def run(run, seed):
        if run == 1:
            raise fp.DivergenceError("diverged at t = 0.2 s", time=0.2, signal="dq")
        return C.collision_run(run, seed, config=asdict(cfg), thresholds=thresholds)

    table = fp.sweep(run, [{"run": i, "seed": 3} for i in range(3)], workers=1,
                     errors="record", progress=False)  # fmt: skip
    long = C.long_table(table)
    assert len(long) == 9 and (long[long.run == 1].status == "error").all()
    assert (long[long.run == 1].error_type == "DivergenceError").all()
    s = C.summarize(long, cfg)
    assert s["runs"] == 3 and s["failed_runs"] == 1 and s["variants"]["link"]["runs"] == 2
    s.update(settings=asdict(cfg), thresholds=thresholds)
    files = C.write_plots(long, s, tmp_path)
    assert {f: (tmp_path / n).stat().st_size > 1000 for f, n in files.items()} == {
        "roc": True,
        "delay_hist": True,
        "isolation": True,
    }


def test_the_compiled_replay_is_observers_replay_on_the_noisy_log():
    """The campaign's replay (one compiled loop per observer) gives what
    observers.replay (the reference, sample by sample) gives on the same noisy log."""
    from observers import replay

    cfg = C.CampaignConfig(t_final=0.4)
    s = C.draw_run(cfg, 5, 0)
    res, R, tau_f_hat = C.simulate_run(cfg, s)
    # the noisy log as the module doc states it: SENSOR_NOISE x noise, the run's seed
    sd = {k: cfg.noise * v for k, v in C.SENSOR_NOISE.items()}
    sensors = fp.Sensors(noise=sd, seed=s["noise_seed"])
    m = sensors.measure(fp.Measurement(res.t, res.q, res.dq, res.theta, res.dtheta, res.tau_j),
                        sensors.generator())  # fmt: skip
    log = fp.RobotLog(t=res.t, q=m.q, dq=m.dq, tau_m=res.tau_m, theta=m.theta,
                      dtheta=m.dtheta, tau_J=m.tau_j)  # fmt: skip
    arm = C._arm_setup("panda")[0]
    dt, K, B = cfg.dt, cfg.observer_gain, C.config_joint_values(cfg).motor_inertia
    ref = replay(log, arm, [
        FirstOrderFrictionObserver(dt, cfg.friction_observer_gain, B, compensate=False,
                                   name="fo"),
        MomentumObserver(arm, dt, K, name="link"),
        MomentumObserver(arm, dt, K, torque="motor", motor_inertia=B, name="motor"),
    ])  # fmt: skip
    assert np.abs(R["link"] - res.tau_ext).max() > 0.0  # noise is in
    np.testing.assert_allclose(ref["fo.tau_f_hat"], tau_f_hat, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref["link.r"], R["link"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(ref["motor.r"], R["motor"], rtol=0, atol=1e-12)


def test_contacts_under_the_noise_floor_are_counted_apart():
    """ideal_residual is the exact first-order response of the held torque (closed
    form of a step: τ(1 - a^(k-k0)), a = e^{-K_O dt}); a contact whose noise-free
    residual stays under every threshold in the detection window is not detectable,
    one whose own joint stays under its threshold is not isolable, and the metrics
    count both apart."""
    dt, K = 1e-3, 50.0
    t = np.arange(400) * dt
    tau = np.zeros((t.size, 3))
    k0 = 100
    tau[k0:300] = [2.0, 0.3, 0.04]
    ideal = C.ideal_residual(tau, K, dt)
    a = np.exp(-K * dt)
    k = np.arange(k0 + 1, 300)
    np.testing.assert_allclose(ideal[k], np.outer(1 - a ** (k - k0), tau[k0]), rtol=1e-12)
    assert not ideal[: k0 + 1].any()
    c = np.array([0.5, 0.5, 0.05])
    st = C.ideal_statistics(ideal, c, t, t[k0], joint=2)
    # within 50 ms joint 0 reaches 2 (1 - a^50) / 0.5; joint 2 at most 0.04 (1 - a^200)
    # / 0.05 (row 300 answers the last held row, 299)
    assert st["ideal_peak_window"] == pytest.approx(2 * (1 - a**50) / 0.5, rel=1e-9)
    assert st["ideal_peak_own"] == pytest.approx(0.04 * (1 - a ** (300 - k0)) / 0.05, rel=1e-9)
    assert C.ideal_statistics(ideal, c, t, t[k0], joint=-1) == {
        "ideal_peak_window": 0.0, "ideal_peak_own": 0.0}  # fmt: skip
    S = len(C.THRESHOLD_SCALES)
    ks = C.THRESHOLD_SCALES.index(1.0)

    def row(delay, iso, joint, win, own):
        return dict(run=0, variant="link", status="ok", contact=True, joint=joint,
                    delay_s=[delay] * S, isolated_joint=[iso] * S, false_alarms=[0] * S,
                    contact_free_s=1.0, force_rel_error=np.nan,
                    ideal_peak_window=win, ideal_peak_own=own)  # fmt: skip

    rows = pd.DataFrame([row(0.01, 2, 2, 4.0, 3.0),       # detected, isolated
                         row(0.01, 1, 2, 4.0, 0.8),       # detected, not isolable
                         row(np.nan, -1, 0, 0.6, 0.6),    # under the noise floor
                         row(0.02, 0, 1, 2.0, 1.5)])  # isolable, isolated wrong  # fmt: skip
    m = C.variant_metrics(rows, ks)
    assert m["detection_rate"] == pytest.approx(3 / 4)
    assert m["detectable_share"] == pytest.approx(3 / 4)
    assert m["detection_rate_detectable"] == pytest.approx(1.0)
    assert m["isolation_accuracy"] == pytest.approx(1 / 3)
    assert m["isolable_share"] == pytest.approx(2 / 3)
    assert m["isolation_accuracy_isolable"] == pytest.approx(1 / 2)


def _isolation_per_scale_reference(r, c, t, onset_s, scales, first, last):
    """The isolation of residual_statistics written per scale with
    observers.collision.contact_joints (its form before the threshold-free part was
    shared between the scales of one window)."""
    from observers.collision import contact_joints, onset_end, pre_event_baseline

    A_post = (np.abs(r) / c)[int(np.searchsorted(t, onset_s - 1e-12)) :]
    k_on = int(np.searchsorted(t, onset_s - 1e-12))
    iso = []
    for i, s in enumerate(scales):
        if first[i] < 0:
            iso.append(-1)
            continue
        seg = slice(k_on + first[i], k_on + last[i] + 1)
        e = onset_end(t[seg], r[seg], C.ONSET_WINDOW)
        base = pre_event_baseline(t, r, k_on + first[i])
        joints = contact_joints(
            A_post[first[i] : first[i] + e] > C.ISOLATION_LOWER * s, r[seg][:e], base,
            C.ISOLATION_LOWER * s * c,
        )  # fmt: skip
        iso.append(int(joints.max()) if joints.size else -1)
    return iso


@pytest.mark.parametrize("seed", range(12))
def test_isolation_shared_between_scales_equals_contact_joints_per_scale(seed):
    """residual_statistics tests each first alarm's onset window once and every scale
    on it: the isolated joints are those of contact_joints run scale by scale."""
    rng = np.random.default_rng(100 + seed)
    dt, n, N = 1e-3, 5, 900
    t = np.arange(N) * dt
    r = 0.2 * rng.standard_normal((N, n)) + 0.05 * rng.standard_normal(n)
    on = int(rng.integers(300, 600))
    push = rng.uniform(0.5, 4.0) * rng.uniform(-1.0, 1.0, n) * (rng.random(n) < 0.7)
    r[on : on + 150] += np.linspace(0, 1, 150)[:, None] * push
    c = rng.uniform(0.2, 0.6, n)
    onset = t[on] - float(rng.uniform(0.0, 0.02))
    stats = C.residual_statistics(r, c, t, onset)
    scales = np.asarray(C.THRESHOLD_SCALES)
    k_on = int(np.searchsorted(t, onset - 1e-12))
    u = (np.abs(r) / c).max(axis=1)[k_on:]
    hold = max(1, int(round(C.ALARM_HOLD_S / dt)))
    first, last = C._first_alarms(u[None, :] > scales[:, None], hold)
    ref = _isolation_per_scale_reference(r, c, t, onset, scales, first, last)
    assert stats["isolated_joint"] == ref
    assert len(set(ref) - {-1}) >= 1  # the case isolates something
