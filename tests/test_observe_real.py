"""Observers on recorded data: `fjr-pin observe|bag-info` on ROS bags, thresholds
calibrated on a contact-free log (observers.calibrate_thresholds, --calibrate,
--thresholds, --held-out), libfranka's estimate beside ours, and strict JSON."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402

import fjr_pin as fp
import observers as ob
from fjr_pin.cli import main
from fjr_pin.data import bags  # noqa: E402
from fjr_pin.errors import ParameterError

GAIN = 50.0
NOISE = fp.Sensors(noise={"q": 1e-5, "theta": 1e-5, "tau_j": 0.02, "dq": 1e-3, "dtheta": 1e-3})
T0 = 1_700_000_000_000_000_000


def _strict(text: str):
    """json.loads that refuses NaN and Infinity (not JSON)."""

    def refuse(name):
        raise ValueError(f"non-JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


def _run(arm, seed, push: bool):
    lugre = fp.LuGre(sigma0=2e4, sigma1=30.0, sigma2=2.0, fc=1.0, fs=1.5, vs=0.02)
    plant = fp.FlexibleJointPlant(arm, fp.FlexibleJoints(1e4, 0.5, friction=lugre))
    traj = fp.Sine([0.3, -0.5], [0.2, 0.2], 0.5)
    loads = [fp.PointForce("link2_tip", (0.0, 0.0, -20.0), t_start=1.0, t_end=1.5)] if push else []
    q0, dq0 = traj(0.0)
    sensors = fp.Sensors(noise=NOISE.noise, seed=seed)
    res = fp.simulate(
        plant, fp.MotorPD(2000.0, 100.0, traj), 2.5, q0=q0, dq0=dq0, loads=loads, sensors=sensors
    )
    return fp.RobotLog.from_result(res)


@pytest.fixture(scope="module")
def logs(planar_2r):
    """(contact log, free log, held-out free log) of the planar 2R arm, noisy sensors."""
    return _run(planar_2r, 1, True), _run(planar_2r, 2, False), _run(planar_2r, 3, False)


def _joint_state_bag(path, log, names):
    """The log as a ROS 1 bag of sensor_msgs/JointState (effort = tau_J), 1 kHz stamps."""
    ts = bags._typestore(True)
    JS, H = ts.types["sensor_msgs/msg/JointState"], ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    with Writer1(path) as w:
        c = w.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for k in range(log.N):
            t_ns = T0 + int(round(log.t[k] * 1e9))
            msg = JS(
                header=H(seq=k, stamp=Time(sec=t_ns // 10**9, nanosec=t_ns % 10**9), frame_id=""),
                name=list(names),
                position=np.array(log.q[k]),
                velocity=np.array(log.dq[k]),
                effort=np.array(log.tau_J[k]),
            )
            w.write(c, t_ns, ts.serialize_ros1(msg, "sensor_msgs/msg/JointState"))
    return path


def test_bag_info_lists_topics_rates_durations(tmp_path, planar_2r, logs, capsys):
    bag = _joint_state_bag(tmp_path / "run.bag", logs[0].window(0.0, 0.2), planar_2r.joint_names)
    assert main(["bag-info", str(bag), "--json"]) == 0
    info = _strict(capsys.readouterr().out)
    (row,) = info["topics"]
    assert row["topic"] == "/joint_states" and row["layout"] == "joint-state"
    assert row["count"] == 201 and row["rate"] == pytest.approx(1000.0, rel=1e-6)
    assert row["duration"] == pytest.approx(0.2, abs=1e-9)
    assert main(["bag-info", str(bag)]) == 0
    assert "1000" in capsys.readouterr().out


def test_observe_a_bag_calibrated_and_strict_json(tmp_path, planar_2r, logs, capsys):
    contact, free, held = logs
    bag = _joint_state_bag(tmp_path / "run.bag", contact, planar_2r.joint_names)
    free_csv, held_csv = free.save(tmp_path / "free.csv"), held.save(tmp_path / "held.csv")
    out = tmp_path / "obs"
    argv = ["observe", str(bag), "--robot", "planar_2r", "--effort", "joint-torque"]
    argv += ["--calibrate", str(free_csv), "--held-out", str(held_csv), "--out", str(out)]
    assert main([*argv, "--no-playback", "--json"]) == 0
    printed = _strict(capsys.readouterr().out)
    written = {p.name: _strict(p.read_text()) for p in out.glob("*.json")}
    assert set(written) == {"summary.json", "thresholds.json"}
    summary, thr = written["summary.json"], written["thresholds.json"]
    assert printed["upper"] == summary["upper"]
    # the calibrated thresholds: margin x the free log's peak residual, recomputed here
    mo = ob.MomentumObserver(planar_2r, free.dt, GAIN, torque="joint")
    peak = np.abs(ob.replay(free, planar_2r, [mo])["mo.r"]).max(axis=0)
    np.testing.assert_allclose(thr["upper"], 1.5 * peak, rtol=1e-9)
    np.testing.assert_allclose(summary["upper"], thr["upper"])
    np.testing.assert_allclose(summary["lower"], peak, rtol=1e-9)
    on_log = summary["alarms_on_log"]
    assert on_log["events"] == len(summary["events"])
    assert on_log["per_hour"] == pytest.approx(on_log["events"] / on_log["duration"] * 3600)
    fa = summary["calibration"]["false_alarms"]
    assert fa["calibration_log"]["events"] == 0  # its own peak x 1.5 is never crossed
    assert fa["held_out_log"]["duration"] == pytest.approx(2.5, abs=2e-3)
    # the push on link2's tip (t in [1, 1.5) s) is found and isolated
    ev = [e for e in summary["events"] if 1.0 <= e["t_detect"] < 1.5]
    assert ev and ev[0]["link"] == "link2" and ev[0]["joints"] == [0, 1]
    # --thresholds reuses the file: the same thresholds
    out2 = tmp_path / "obs2"
    argv2 = ["observe", str(bag), "--robot", "planar_2r", "--effort", "joint-torque"]
    argv2 += ["--thresholds", str(out / "thresholds.json"), "--out", str(out2), "--no-playback"]
    assert main(argv2) == 0
    again = _strict((out2 / "summary.json").read_text())
    assert again["upper"] == summary["upper"] and again["lower"] == summary["lower"]


def test_calibrate_thresholds_quantile_and_refusals(planar_2r, logs):
    free = logs[1]
    mo = ob.MomentumObserver(planar_2r, free.dt, GAIN, torque="joint")
    a = np.abs(ob.replay(free, planar_2r, [mo])["mo.r"])
    cal = ob.calibrate_thresholds(free, planar_2r, quantile=0.99, margin=2.0)
    np.testing.assert_allclose(cal["lower"], np.quantile(a, 0.99, axis=0), rtol=1e-12)
    np.testing.assert_allclose(cal["upper"], 2.0 * np.quantile(a, 0.99, axis=0), rtol=1e-12)
    # the 1 % of samples above the 0.99 quantile: a lower margin gives false alarms
    rate = ob.false_alarms_per_hour(free, planar_2r, cal["lower"], cal["lower"])
    assert rate["events"] > 0 and rate["per_hour"] == pytest.approx(
        rate["events"] / rate["duration"] * 3600
    )
    with pytest.raises(ParameterError, match="margin: expected > 1"):
        ob.calibrate_thresholds(free, planar_2r, margin=1.0)
    with pytest.raises(ParameterError, match="quantile"):
        ob.calibrate_thresholds(free, planar_2r, quantile=1.5)


def test_libfranka_estimate_beside_ours():
    """RMS difference, correlation and flag agreement, against their closed forms."""
    from observers.cli import _franka_summary

    t = np.arange(200) * 1e-3
    r = np.column_stack([np.sin(20 * t), np.cos(30 * t)])
    flags = (np.abs(r) > 0.5).astype(float)
    log = SimpleNamespace(tau_ext_hat_filtered=-r, joint_contact=flags, joint_collision=None)
    res = {"mo.r": r, "cd.joint_contact": flags}
    out = _franka_summary(SimpleNamespace(log=log), res)["libfranka"]
    np.testing.assert_allclose(out["rms_difference"], 2 * np.sqrt(np.mean(r**2, axis=0)))
    np.testing.assert_allclose(out["correlation"], [-1.0, -1.0])
    assert out["joint_contact_agreement"] == [1.0, 1.0] and "joint_collision_agreement" not in out
    log2 = SimpleNamespace(tau_ext_hat_filtered=None, joint_contact=1 - flags, joint_collision=None)
    out2 = _franka_summary(SimpleNamespace(log=log2), res)["libfranka"]
    assert out2["joint_contact_agreement"] == [0.0, 0.0]


def test_json_writer_never_writes_nan_or_infinity(tmp_path):
    from fjr_pin.data.files import write_json

    p = write_json(
        tmp_path / "x.json", {"cond": np.inf, "v": [1.0, np.nan], "k": np.float64(-np.inf)}
    )
    assert _strict(p.read_text()) == {"cond": None, "v": [1.0, None], "k": None}


def test_a_log_option_on_a_csv_is_refused(tmp_path, logs, capsys):
    csv = logs[1].save(tmp_path / "free.csv")
    code = main(["observe", str(csv), "--robot", "planar_2r", "--topic", "/x", "--out",
                 str(tmp_path / "o")])  # fmt: skip
    assert code == 2 and "--topic is for ROS bags" in capsys.readouterr().err


def _link_friction_log(arm, seed, friction):
    """A contact-free log whose joint torque sensors read the link-side friction too:
    tau_J = RNEA(q, q̇, q̈) + F(q̇) along a two-joint sine, with JTS noise 0.02 N·m."""
    import pinocchio as pin

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 3.0, 1e-3)
    w = 2 * np.pi * np.array([0.5, 0.7])
    q = np.array([0.3, -0.5]) + 0.4 * np.sin(w * t[:, None])
    dq = 0.4 * w * np.cos(w * t[:, None])
    ddq = -0.4 * w**2 * np.sin(w * t[:, None])
    data = arm.model.createData()
    tau = np.array([pin.rnea(arm.model, data, q[k], dq[k], ddq[k]) for k in range(t.size)])
    tau += np.column_stack([f.steady_state(dq[:, i]) for i, f in enumerate(friction)])
    return fp.RobotLog(t=t, q=q, dq=dq, tau_J=tau + 0.02 * rng.normal(size=q.shape), robot=arm.name)


def test_calibration_with_friction_compensation_takes_the_friction_out(planar_2r, tmp_path):
    """Link-side friction (a sigmoid of 1.5 N·m) is an external torque to the residual:
    calibrated without compensation the thresholds sit above the friction; with the
    friction taken out of tau_J (the exact model) they sit at the noise, an order of
    magnitude lower, and thresholds.json says which residual they are for."""
    friction = [fp.Sigmoid(phi1=3.0, phi2=20.0, phi3=0.0)] * 2  # steps of ±1.5 N·m
    log = _link_friction_log(planar_2r, 1, friction)
    plain = ob.calibrate_thresholds(log, planar_2r, gain=GAIN)
    comp = ob.calibrate_thresholds(log, planar_2r, gain=GAIN, friction=friction)
    assert min(plain["base"]) > 1.0  # the friction's 1.5 N·m, filtered, is in the residual
    assert max(comp["base"]) < 0.1 * min(plain["base"])
    assert comp["friction_compensated"] and not plain["friction_compensated"]
    held = _link_friction_log(planar_2r, 2, friction)
    fa = ob.false_alarms_per_hour(
        held, planar_2r, comp["upper"], comp["lower"], gain=GAIN, friction=friction
    )
    assert fa["duration"] == pytest.approx(3.0 - 1e-3)
    # without the compensation these small thresholds see the friction as contacts
    fa_wrong = ob.false_alarms_per_hour(held, planar_2r, comp["upper"], comp["lower"], gain=GAIN)
    assert fa_wrong["events"] > fa["events"]


@pytest.mark.parametrize("events", [0, 1, 5, 40])
def test_false_alarm_rate_upper_bound_is_the_poisson_bound(events):
    """rate_upper_bound is the rate λ at which seeing <= events in the duration has
    probability 5 % (Poisson); none in an hour bounds it by -ln 0.05 ≈ 3.0 per hour."""
    from scipy.stats import poisson

    from observers.calibration import rate_upper_bound

    duration = 1800.0
    lam = rate_upper_bound(events, duration) * duration / 3600.0  # expected count
    assert poisson.cdf(events, lam) == pytest.approx(0.05, rel=1e-9)
    if events == 0:
        assert rate_upper_bound(0, 3600.0) == pytest.approx(-np.log(0.05), rel=1e-12)


def test_observe_with_friction_plots_and_summarises_the_residual_with_and_without(
    planar_2r, tmp_path, capsys
):
    """observe --friction FILE: the residual with the friction taken out is the one the
    detector sees, the one without is drawn beside it and summarised (RMS and peak per
    joint); calibrated with --friction, the thresholds are the compensated ones."""
    friction = [fp.Sigmoid(phi1=3.0, phi2=20.0, phi3=0.0)] * 2
    free = _link_friction_log(planar_2r, 1, friction).save(tmp_path / "free.csv")
    run = _link_friction_log(planar_2r, 2, friction).save(tmp_path / "run.csv")
    fj = {
        "side": "link",
        "joints": [{"name": n, "law": "sigmoid", "model": "Sigmoid", "offset": 0.0,
                    "params": {"phi1": 3.0, "phi2": 20.0, "phi3": 0.0}}
                   for n in planar_2r.joint_names],
    }  # fmt: skip
    (tmp_path / "friction.json").write_text(json.dumps(fj))
    out = tmp_path / "obs"
    argv = [
        "observe",
        str(run),
        "--robot",
        "planar_2r",
        "--friction",
        str(tmp_path / "friction.json"),
    ]
    argv += ["--calibrate", str(free), "--out", str(out), "--no-playback"]
    assert main(argv) == 0
    capsys.readouterr()
    s = _strict((out / "summary.json").read_text())
    fc = s["metrics"]["friction_compensation"]
    # the ±1.5 N·m friction is in the uncompensated residual, the noise only in the other
    assert min(fc["rms_without"]) > 1.0 and max(fc["rms_with"]) < 0.1
    assert max(s["upper"]) < 0.2 and s["alarms_on_log"]["events"] == 0
    assert json.loads((out / "thresholds.json").read_text())["friction_compensated"] is True
    assert (out / "residuals.png").stat().st_size > 10_000


def test_a_gap_in_the_log_does_not_make_a_collision(planar_2r):
    """Two dropped stretches (50 and 200 ms) of a contact-free log: the log interpolates
    straight across them, which is not the motion, so integrating the momentum balance
    there would make the residual jump; replay holds r at its last value over each gap
    (constant there) and it stays at the noise level of the gap-free log."""
    friction = [fp.Sigmoid(phi1=3.0, phi2=20.0, phi3=0.0)] * 2
    full = _link_friction_log(planar_2r, 4, friction)
    t = full.t
    keep = ~(((t > 1.0) & (t < 1.05)) | ((t > 2.0) & (t < 2.2)))
    log = fp.RobotLog(t=t[keep], q=full.q[keep], dq=full.dq[keep], tau_J=full.tau_J[keep],
                      robot="planar_2r")  # fmt: skip
    assert len(log.meta["gaps"]) == 2
    r_full = ob.replay(full, planar_2r, [ob.MomentumObserver(planar_2r, full.dt, GAIN)],
                       friction=friction)["mo.r"]  # fmt: skip
    r = ob.replay(log, planar_2r, [ob.MomentumObserver(planar_2r, log.dt, GAIN)],
                  friction=friction)["mo.r"]  # fmt: skip
    inside = log.gap_mask()
    for t0, length in log.meta["gaps"]:
        sel = (log.t >= t0) & (log.t <= t0 + length)
        assert np.ptp(r[sel], axis=0).max() == 0.0  # held
    assert np.abs(r).max() < 1.5 * np.abs(r_full).max()
    assert inside.sum() > 0.2 / log.dt
