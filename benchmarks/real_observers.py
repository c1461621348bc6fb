"""The observers on "real" data (issue 20): false alarms, detection, isolation, and the
residual against a libfranka-style estimate, on logs made to look like a real Panda's.

Run:  python benchmarks/real_observers.py [--json] [--out DIR] [--seed S] [--contacts N]

The "real robot" is a panda whose every body is changed by 20-30 % (mass, centre of
mass, second moments; :func:`fjr_pin.model.perturb.perturbed_model`), with link-side
friction in its joint torque sensors' reading (the sigmoid of Gaz et al., RA-L 2019,
identified on a real Panda), sensor noise (q 1e-5 rad, dq 1e-4 rad/s, tau_J 0.02 N·m),
1 kHz samples with ±0.1 ms jitter and a dropped 5 ms gap. Its joint torques come from
Pinocchio's RNEA on that model along 5-harmonic Fourier motions; a contact log adds
``--contacts`` forces (15-40 N, 0.3 s with a 20 ms rise, on random links at a point
5 cm off the link's far point): tau_J = RNEA + friction - J_cᵀF. The log also carries
a libfranka-style ``tau_ext_hat_filtered``: the robot maker's (true) model's external
torque, first-order filtered at 50 rad/s (libfranka's own filter is not published).

Five set-ups are run through the user's commands (``fjr-pin identify --dynamics`` on
the first free log; ``fjr-pin observe`` on the held-out free log and the contact log):

* ``urdf_fixed_1Nm``: the URDF, ``--upper 1.0`` (a threshold tuned in simulation);
* ``urdf``: the URDF, thresholds from the log's first second (observe's default);
* ``urdf_calibrated``: the URDF, ``--calibrate`` on the first free log;
* ``identified_calibrated``: the identified URDF, ``--calibrate``;
* ``identified_friction_calibrated``: the identified URDF and ``--friction
  friction.json``, calibrated with the friction taken out.

Per set-up: false alarms per hour on the held-out free log and outside the contacts of
the contact log, the share of contacts detected within 50 ms, the median delay, the
isolation accuracy of the detected ones, and the RMS difference from libfranka's
estimate (the contact log). Written to OUT/real_observers.json.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pinocchio as pin

import fjr_pin as fp
from fjr_pin.data.log import RobotLog
from fjr_pin.model.perturb import perturbed_model
from fjr_pin.physics.friction import GAZ_PANDA_SIGMOID, Sigmoid
from observers import joint_links
from observers.offline import link_far_point

FRICTION = Sigmoid(**{k: np.asarray(v) for k, v in GAZ_PANDA_SIGMOID.items()})
NOISE = {"q": 1e-5, "dq": 1e-4, "tau_J": 0.02}
GAIN = 50.0
WINDOW_S = 0.05


def _motion(arm, t, rng, harmonics=5, f0=0.1):
    """q, q̇, q̈ of a random Fourier series per joint within 50 % of its range."""
    n = arm.nv
    lo, hi = np.asarray(arm.lower_limits), np.asarray(arm.upper_limits)
    q, dq, ddq = (np.zeros((t.size, n)) for _ in range(3))
    for j in range(n):
        for k in range(1, harmonics + 1):
            a, b = rng.normal(size=2) / k**1.5
            w = 2 * np.pi * f0 * k
            s, c = np.sin(w * t), np.cos(w * t)
            q[:, j] += a * s + b * c
            dq[:, j] += w * (a * c - b * s)
            ddq[:, j] -= w**2 * (a * s + b * c)
        scale = 0.25 * (hi[j] - lo[j]) / max(np.abs(q[:, j]).max(), 1e-9)
        q[:, j], dq[:, j], ddq[:, j] = (x * scale for x in (q[:, j], dq[:, j], ddq[:, j]))
        q[:, j] += 0.5 * (lo[j] + hi[j])
    return q, dq, ddq


def _contacts(arm, duration, count, rng):
    """(link index, link, point, force [N], t_on, t_off) of ``count`` contacts, apart."""
    links = joint_links(arm)
    out = []
    starts = np.linspace(1.5, duration - 1.0, count) + rng.uniform(-0.2, 0.2, count)
    for t_on in starts:
        k = int(rng.integers(arm.nv))
        point = link_far_point(arm, links[k]) + 0.05 * rng.normal(size=3) / np.sqrt(3)
        d = rng.normal(size=3)
        out.append(
            (k, links[k], point, rng.uniform(15, 40) * d / np.linalg.norm(d), t_on, t_on + 0.3)
        )
    return out


def make_log(arm, model, seed, duration, contacts=()):
    """A log of the perturbed robot (module doc) and its true external torque."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration, 1e-3) + rng.uniform(-1e-4, 1e-4, int(round(duration / 1e-3)))
    t[0] = 0.0
    gap = 0.4 * duration
    t = t[(t < gap) | (t > gap + 0.005)]
    q, dq, ddq = _motion(arm, t, np.random.default_rng(1000 + seed))
    data = model.createData()
    tau = np.array([pin.rnea(model, data, q[k], dq[k], ddq[k]) for k in range(t.size)])
    tau += np.array([FRICTION.steady_state(v) for v in dq])
    tau_ext = np.zeros_like(tau)
    for _, link, point, F, t_on, t_off in contacts:
        sel = np.flatnonzero((t >= t_on) & (t < t_off))
        rise = np.clip((t[sel] - t_on) / 0.02, 0.0, 1.0)
        for kk, s in zip(sel, rise, strict=True):
            J = np.asarray(arm.point_jacobian(q[kk], link, point))[:3]
            tau_ext[kk] += s * (J.T @ F)
    tau -= tau_ext  # the sensors read what the motors hold against the push
    hat = np.zeros_like(tau_ext)  # libfranka-style: the true model's estimate, filtered
    a = np.exp(-GAIN * 1e-3)
    est = tau_ext + NOISE["tau_J"] * rng.normal(size=tau.shape)
    for k in range(1, t.size):
        hat[k] = a * hat[k - 1] + (1 - a) * est[k - 1]
    noisy = {key: NOISE[key] * rng.normal(size=q.shape) for key in NOISE}
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # non-uniform sampling: the jitter, on purpose
        return RobotLog(
            t=t,
            q=q + noisy["q"],
            dq=dq + noisy["dq"],
            tau_J=tau + noisy["tau_J"],
            tau_ext=tau_ext,
            tau_ext_hat_filtered=hat,
            robot="panda",
            joint_names=tuple(arm.joint_names),
        )


def _fjr(*args) -> None:
    subprocess.run([sys.executable, "-m", "fjr_pin.cli", *map(str, args)], check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip


def _observe(log_path, out, model, extra) -> dict:
    _fjr("observe", log_path, "--robot", model, "--out", out, "--no-playback", *extra)
    return json.loads((Path(out) / "summary.json").read_text())


def _score(summary, log, contacts) -> dict:
    """Detection within 50 ms, delay and isolation per contact; false alarms outside."""
    events = summary["events"]
    hits, delays, right = 0, [], 0
    for k, _, _, _, t_on, _ in contacts:
        ev = [e for e in events if t_on - 1e-9 <= e["t_detect"] <= t_on + WINDOW_S]
        if ev:
            hits += 1
            delays.append(ev[0]["t_detect"] - t_on)
            right += ev[0]["isolated_joint"] == k
    return {
        "detected": hits / len(contacts),
        "delay_median_s": float(np.median(delays)) if delays else None,
        "isolation_accuracy": right / hits if hits else None,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--out", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--contacts", type=int, default=12)
    args = ap.parse_args(argv)
    arm = fp.RobotArm.load("panda")
    model = perturbed_model(arm.model, np.random.default_rng(args.seed))
    out = Path(args.out or tempfile.mkdtemp(prefix="real_observers_"))
    out.mkdir(parents=True, exist_ok=True)
    contacts = _contacts(arm, 20.0, args.contacts, np.random.default_rng(args.seed + 7))
    paths = {}
    for name, seed, dur, cs in (("free", 1, 30.0, ()), ("held_out", 2, 120.0, ()),
                                ("contact", 3, 20.0, contacts)):  # fmt: skip
        paths[name] = make_log(arm, model, args.seed * 10 + seed, dur, cs).save(
            out / f"{name}.parquet"
        )
    _fjr("identify", paths["free"], "--robot", "panda", "--dynamics", "--out", out / "ident")
    ident = json.loads((out / "ident" / "summary.json").read_text())
    setups = {
        "urdf_fixed_1Nm": ("panda", ["--upper", "1.0"]),
        "urdf": ("panda", []),
        "urdf_calibrated": ("panda", ["--calibrate", paths["free"]]),
        "identified_calibrated": (
            out / "ident" / "identified.urdf",
            ["--calibrate", paths["free"]],
        ),
        "identified_friction_calibrated": (
            out / "ident" / "identified.urdf",
            ["--calibrate", paths["free"], "--friction", out / "ident" / "friction.json"],
        ),
    }
    result = {
        "rms_test_identified": ident.get("rms_test"),
        "rms_test_urdf": ident.get("rms_test_urdf"),
    }
    for name, (robot, extra) in setups.items():
        free = _observe(paths["held_out"], out / name / "held_out", robot, extra)
        hit = _observe(paths["contact"], out / name / "contact", robot, extra)
        row = {
            "false_alarms_per_hour_held_out": free["alarms_on_log"]["per_hour"],
            "false_alarms_per_hour_held_out_upper_95": free["alarms_on_log"]["per_hour_upper_95"],
            "false_alarms_per_hour_contact_log": hit["alarms_on_log"].get("false_alarms_per_hour"),
            "libfranka_rms_difference_max": hit.get("libfranka", {}).get("rms_difference_max"),
            "upper_thresholds": hit["upper"],
        }
        row.update(_score(hit, None, contacts))
        result[name] = row
    from fjr_pin.data.files import write_json

    write_json(out / "real_observers.json", result)
    if args.json:
        print(json.dumps(result, indent=2, default=str))
    else:
        for name in setups:
            r = result[name]
            up = np.mean(r["upper_thresholds"])
            print(f"{name:32s} mean upper {up:6.3f} N*m  FA/h held-out "
                  f"{r['false_alarms_per_hour_held_out']:8.1f}  "
                  f"contact-log {r['false_alarms_per_hour_contact_log']!s:>8}  detected "
                  f"{r['detected']:.2f}  delay {r['delay_median_s']}  isolation "
                  f"{r['isolation_accuracy']}  vs libfranka {r['libfranka_rms_difference_max']}")  # fmt: skip
        print(f"written: {out / 'real_observers.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
