"""``fjr-pin observe``: the momentum residual and collision detection on a recorded log.

``fjr-pin observe LOG --robot R [--gain K_O] [--lower X] [--upper Y] [--out DIR] [--json]``
replays the momentum residual and collision detection on a recorded log
(:func:`observers.replay`) and writes ``summary.json`` (events, peak residuals,
metrics), ``residuals.png``, ``forces.png`` and ``playback.html`` (the recorded motion
with the estimated force arrows).

The command lives here, beside the observers it runs, and registers with the CLI
through the entry-point group ``fjr_pin.commands`` (pyproject), so ``fjr_pin`` imports
no observer (the layering of DESIGN.md).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from fjr_pin.cli.common import (
    _floats,
    _load,
    _print_summary,
    _robot_arg,
    _vector,
    add_log_source_options,
)
from fjr_pin.errors import ParameterError

if TYPE_CHECKING:  # numpy too: the fjr-pin parser imports this module (issue 21)
    import numpy as np

    from fjr_pin.data.log import RobotLog
    from fjr_pin.model.arm import RobotArm

__all__ = ["add_observe_command", "run_observe"]


def add_observe_command(subparsers) -> None:
    """Register ``fjr-pin observe LOG --robot R [--gain] [--lower] [--upper] [--out] [--json]``."""
    p = subparsers.add_parser(
        "observe",
        help="run the momentum residual and collision detection on a recorded log",
        description=(
            "Replay the momentum residual observer (JTS torque on the link side when the "
            "log has tau_J, else the motor torque) and libfranka-style contact/collision "
            "flags on a log (.npz, .csv or .parquet; columns t,q_*,dq_*,theta_*,dtheta_*,"
            "tau_J_*,tau_m_*). Writes summary.json, residuals.png, forces.png, playback.html."
        ),
    )
    p.add_argument("log", metavar="LOG", help="the log file (.npz, .csv, .parquet) or a ROS bag")
    _robot_arg(p)
    add_log_source_options(p)
    p.add_argument(
        "--gain",
        type=_floats,
        default="50",  # argparse passes a text default through type
        metavar="K_O",
        help="observer gain K_O [1/s], one value or one per joint (default 50)",
    )
    p.add_argument(
        "--lower",
        type=_floats,
        default=None,
        metavar="X",
        help="contact threshold on |r| [N*m] (joint_contact; default upper/2)",
    )
    p.add_argument(
        "--upper",
        type=_floats,
        default=None,
        metavar="Y",
        help="collision threshold on |r| [N*m] (joint_collision and events; default "
        "5 x the residual's RMS over the first second, at least 1 N*m)",
    )
    p.add_argument(
        "--out", default=None, metavar="DIR", help="output folder (default fjr-out/observe)"
    )
    p.add_argument(
        "--friction",
        default=None,
        metavar="FRICTION.json",
        help="identified link-side friction (fjr-pin identify --dynamics): subtracted, with "
        "its torque offset, from tau_J before the residual",
    )
    _add_calibration_options(p)
    p.add_argument("--no-playback", action="store_true", help="skip playback.html")
    p.add_argument("--json", action="store_true", help="print summary.json to stdout")
    p.set_defaults(func=run_observe)


def run_observe(args: argparse.Namespace) -> int:
    """Handler of ``fjr-pin observe``."""
    from fjr_pin.data.files import write_json

    spec = _observe_spec(args)
    res, events, ev_rows, arrows = _replay_log(spec)
    plain = _uncompensated_residual(spec)
    metrics = _metrics(spec, res, events, plain)
    spec.out_dir.mkdir(parents=True, exist_ok=True)
    files = _write_figures(spec, res, events, arrows, not args.no_playback, plain)
    files.update(_franka_figure(spec, res))
    if getattr(args, "calibrate", None) is not None:
        files["thresholds"] = "thresholds.json"
    summary = _summary(args, spec, res, ev_rows, metrics, files)
    write_json(spec.out_dir / "summary.json", summary)
    lines = [f"observe {args.log} on {spec.arm.name}: {len(events)} event(s)"]
    for e in ev_rows:
        f = "" if e["F_hat_norm"] is None else f", |F_hat| = {e['F_hat_norm']:.3g} N"
        f += "" if e["force_identifiable"] is not False else f" ({e['force_note']})"
        lines.append(f"  t = {e['t_detect']:.4f} s: link {e['link']}{f}")
    lines.append(
        "  peak |r| per joint [N*m]: " + ", ".join(f"{x:.3g}" for x in summary["peak_residuals"])
    )
    _print_summary(summary, spec.out_dir, args.json, lines)
    return 0


@dataclass(frozen=True, eq=False)
class _ObserveSpec:
    """What ``fjr-pin observe`` runs: the log and arm, the residual's torque and gain
    [1/s], the contact/collision thresholds [N·m] per joint, the folder and the notes."""

    log: RobotLog
    arm: RobotArm
    torque: str
    gain: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    out_dir: Path
    notes: list
    calib: dict | None = None
    friction: tuple = (None, None)  # (one model per joint, offsets [N·m]) or (None, None)


def _observe_spec(args: argparse.Namespace) -> _ObserveSpec:
    """The command's options checked, with the default thresholds chosen from the log."""
    import numpy as np

    import observers as ob

    log, arm = _load(args)
    n = arm.nv
    out_dir = Path(args.out) if args.out else Path("fjr-out") / "observe"
    torque = "joint" if log.tau_J is not None else "motor"
    gain = _vector(args.gain, n, "--gain", "1/s")
    notes = list(log.notes)
    friction = _friction_arg(args, log, notes)
    upper = _vector(args.upper, n, "--upper", "N*m")
    calib = _calibrated_thresholds(args, arm, torque, gain, out_dir, notes, friction)
    if calib is not None and upper is None:
        upper = np.asarray(calib["upper"], dtype=float)
        if args.lower is None:
            args.lower = np.asarray(calib["lower"], dtype=float)
    if upper is None:  # from a quiet start: 5 x RMS of the residual over the first second
        probe = ob.MomentumObserver(arm, log.dt, gain, torque=torque)
        quiet = log.window(log.t[0], log.t[0] + min(1.0, 0.2 * (log.t[-1] - log.t[0])))
        r0 = ob.replay(quiet, arm, [probe], friction=friction[0], offset=friction[1])["mo.r"]
        upper = np.maximum(5.0 * np.sqrt(np.mean(r0**2, axis=0)), 1.0)
        notes.append(
            "upper thresholds from the first second of the log (5 x residual RMS, >= 1 N*m): "
            + ", ".join(f"{u:.3g}" for u in upper)
        )
    lower = _vector(args.lower, n, "--lower", "N*m")
    lower = 0.5 * upper if lower is None else lower
    if np.any(lower > upper):
        raise ParameterError(
            f"--lower must not exceed --upper joint by joint, got lower={lower.tolist()}, "
            f"upper={upper.tolist()}."
        )
    return _ObserveSpec(
        log, arm, torque, gain, lower, upper, out_dir, notes, calib=calib, friction=friction
    )


# ---------------------------------------------------------------------- calibration
def _add_calibration_options(p) -> None:
    """--calibrate, --thresholds, --held-out, --margin, --quantile (issue 20)."""
    g = p.add_argument_group("thresholds from a contact-free log")
    g.add_argument(
        "--calibrate",
        default=None,
        metavar="FREE",
        help="a contact-free log (or bag) of the same robot: per-joint thresholds from its "
        "residual (peak x --margin, or --quantile), written to OUT/thresholds.json",
    )
    g.add_argument(
        "--thresholds",
        default=None,
        metavar="FILE",
        help="thresholds.json of an earlier --calibrate (upper/lower per joint [N*m])",
    )
    g.add_argument(
        "--held-out",
        default=None,
        metavar="FREE2",
        help="a second contact-free log: false alarms per hour on it (summary)",
    )
    g.add_argument(
        "--margin", type=float, default=1.5, help="upper = margin x base (--calibrate; 1.5)"
    )
    g.add_argument(
        "--quantile",
        type=float,
        default=None,
        metavar="P",
        help="base = quantile P of |r| (e.g. 0.999) instead of its peak (--calibrate)",
    )


def _calibrated_thresholds(
    args, arm, torque, gain, out_dir: Path, notes: list, friction=(None, None)
):
    """The thresholds of --calibrate (written to thresholds.json) or --thresholds, with
    the false alarms per hour on the free and held-out logs; None without either. With
    --friction, the calibration and the false alarms use the compensated residual."""
    fr = {"friction": friction[0], "offset": friction[1]}
    compensated = friction[0] is not None or friction[1] is not None
    from fjr_pin.cli.common import _read_log

    from .calibration import calibrate_thresholds, false_alarms_per_hour, load_thresholds

    calibrate, given = getattr(args, "calibrate", None), getattr(args, "thresholds", None)
    if calibrate is None and given is None:
        return None
    if calibrate is not None and given is not None:
        raise ParameterError("--calibrate and --thresholds exclude each other: give one.")

    def free(path):
        log = _read_log(path, args, arm)
        log.check(arm)
        return log

    if calibrate is not None:
        free_log = free(calibrate)
        calib = calibrate_thresholds(
            free_log, arm, gain=gain, torque=torque, margin=args.margin,
            quantile=args.quantile, source=str(calibrate), **fr,
        )  # fmt: skip
        calib["false_alarms"] = {
            "calibration_log": false_alarms_per_hour(
                free_log, arm, calib["upper"], calib["lower"], gain=gain, torque=torque, **fr
            )
        }
        out_dir.mkdir(parents=True, exist_ok=True)
        from .calibration import save_thresholds

        save_thresholds(out_dir / "thresholds.json", calib)
        notes.append(f"thresholds calibrated on {calibrate}: {calib['method']}")
    else:
        calib = load_thresholds(given, arm.nv)
        calib.setdefault("false_alarms", {})
        notes.append(f"thresholds from {given}")
        was = calib.get("friction_compensated")
        if was is not None and bool(was) != compensated:
            notes.append(
                f"warning: {given} was calibrated {'with' if was else 'without'} friction "
                f"compensation and is used {'with' if compensated else 'without'} it: "
                "calibrate again with the same --friction (or none)"
            )
    held = getattr(args, "held_out", None)
    if held is not None:
        calib["false_alarms"]["held_out_log"] = false_alarms_per_hour(
            free(held), arm, calib["upper"], calib["lower"], gain=gain, torque=torque, **fr
        )
    return calib


def _calibration_summary(spec) -> dict:
    """summary.json's "calibration": the thresholds' origin and the false alarms per hour."""
    c = spec.calib
    if c is None:
        return {}
    keys = ("method", "source", "margin", "quantile", "base", "false_alarms")
    out = {k: c.get(k) for k in keys if k in c}
    return {"calibration": out}


def _log_alarm_rate(spec, events) -> dict:
    """Events per hour on the observed log itself (false alarms if it is contact-free;
    with the true tau_ext of a simulated log, those that start outside every contact)."""
    import numpy as np

    log = spec.log
    duration = float(log.t[-1] - log.t[0])
    from .calibration import rate_upper_bound

    out = {"events": len(events), "duration": duration, "per_hour": len(events) / duration * 3600}
    out["per_hour_upper_95"] = rate_upper_bound(len(events), duration)
    if log.tau_ext is not None:
        touching = np.abs(np.asarray(log.tau_ext)).max(axis=1) > 0.0
        k = np.searchsorted(log.t, [e.t_detect for e in events]).clip(0, log.N - 1)
        # a detection up to 0.2 s after a contact ends belongs to it (the residual decays)
        near = np.convolve(touching, np.ones(int(round(0.2 / log.dt)) + 1), "full")[: log.N] > 0
        false = int(np.sum(~near[k]))
        out.update(
            false_alarms=false,
            false_alarms_per_hour=false / duration * 3600,
            false_alarms_per_hour_upper_95=rate_upper_bound(false, duration),
        )
    return {"alarms_on_log": out}


def _friction_arg(args, log, notes: list) -> tuple:
    """(models, offsets) of ``--friction FILE`` (checked against the log), else (None, None)."""
    if getattr(args, "friction", None) is None:
        return None, None
    from fjr_pin.ident.dynamics import load_friction

    log.require(("tau_J",), "observe --friction", "the friction is taken out of tau_J")
    models, offsets = load_friction(args.friction, with_offset=True)
    if len(models) != log.n:
        raise ParameterError(
            f"--friction {args.friction}: {len(models)} joints, the log has {log.n}. Fix: the "
            "friction.json of an identification on this robot."
        )
    notes.append(f"identified friction and offsets of {args.friction} subtracted from tau_J")
    return models, offsets


def _replay_log(spec: _ObserveSpec):
    """Replay the residual and the detector on the log: (result, events, one summary row
    per event, the force arrows link -> (F̂ per sample (N, 3) [N], point [m]))."""
    import numpy as np

    import observers as ob

    from . import offline

    arm = spec.arm
    mo = ob.MomentumObserver(arm, spec.log.dt, spec.gain, torque=spec.torque)
    cd = ob.CollisionDetector(mo, thresholds=spec.upper, release=spec.lower)
    res = ob.replay(
        spec.log,
        arm,
        [mo, cd],
        lower=spec.lower,
        upper=spec.upper,
        friction=spec.friction[0],
        offset=spec.friction[1],
    )
    events = res.events["cd"]
    ev_rows = []
    arrows: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for ev, (k, link, point, F, cond) in zip(
        events, offline.event_forces(res, arm, events, "cd.r"), strict=True
    ):
        ev_rows.append(_event_row(ev, res, k, point, F, cond))
        if F is None or not link:
            continue
        t1 = ev.t_release if ev.t_release is not None else np.inf
        sel = np.flatnonzero((res.t >= ev.t_detect) & (res.t < t1))
        p = np.zeros(3) if point is None else point
        arr, _ = arrows.setdefault(link, (np.zeros((res.t.size, 3)), p))
        for kk in sel:
            arr[kk] = ob.identify_force_truncated(arm, res.q[kk], link, p, res["cd.r"][kk])[0]
    return res, events, ev_rows, arrows


def _event_row(ev, res, k, point, F, cond) -> dict:
    """One event of summary.json: times, isolation, peak residual and the force estimate."""
    import numpy as np

    return {
        "t_detect": ev.t_detect,
        "t_release": ev.t_release,
        "isolated_joint": ev.isolated_joint,
        "link": ev.link,
        "joints": list(ev.joints),
        "peak_residual": ev.peak_residual.tolist(),
        "point": None if point is None else np.asarray(point).tolist(),
        "F_hat": None if F is None else np.asarray(F).tolist(),
        "F_hat_norm": None if F is None else float(np.linalg.norm(F)),
        "t_F_hat": None if k is None else float(res.t[k]),
        "cond": cond,
        **_force_note(cond),
    }


def _force_note(cond) -> dict:
    """Whether the joints of the event determine F (cond(J_c) <= COND_LIMIT), said."""
    import numpy as np

    from .collision import COND_LIMIT

    if cond is None:
        return {"force_identifiable": None, "force_note": "no force estimate"}
    ok = bool(np.isfinite(cond) and cond <= COND_LIMIT)
    note = (
        "force identified"
        if ok
        else f"force not identifiable from these joints (cond(J_c) = {cond:.3g} > "
        f"{COND_LIMIT:g}): F_hat keeps only the directions they see (truncated SVD)"
    )
    return {"force_identifiable": ok, "force_note": note}


def _uncompensated_residual(spec: _ObserveSpec):
    """With --friction: the residual of the same observer without the friction taken
    out (for the plot and the summary's comparison); else None."""
    if spec.friction == (None, None):
        return None
    import observers as ob

    mo = ob.MomentumObserver(spec.arm, spec.log.dt, spec.gain, torque=spec.torque)
    return ob.replay(spec.log, spec.arm, [mo])["mo.r"]


def _metrics(spec: _ObserveSpec, res, events, plain=None) -> dict:
    """Counts, peak residual, contact share and, when the log has τ_ext, the residual's
    RMS error against it [N·m]; with friction compensation, the RMS and peak of the
    residual with and without it (per joint)."""
    import numpy as np

    r = res["mo.r"]
    metrics = {
        "events": len(events),
        "samples": int(res.t.size),
        "duration": float(res.t[-1] - res.t[0]),
        "dt": float(spec.log.dt),
        "peak_residual_max": float(np.max(np.abs(r))),
        "contact_fraction": float(np.mean(res["cd.joint_contact"].any(axis=1))),
        "collision_latched": bool(res["cd.joint_collision"][-1].any()),
    }
    if spec.log.tau_ext is not None:
        err = r - np.asarray(spec.log.tau_ext)
        metrics["residual_rms_error_vs_tau_ext"] = float(np.sqrt(np.mean(err**2)))
    if plain is not None:
        plain = np.asarray(plain)
        metrics["friction_compensation"] = {
            "rms_with": np.sqrt(np.mean(np.asarray(r) ** 2, axis=0)).tolist(),
            "rms_without": np.sqrt(np.mean(plain**2, axis=0)).tolist(),
            "peak_with": np.abs(r).max(axis=0).tolist(),
            "peak_without": np.abs(plain).max(axis=0).tolist(),
        }
    return metrics


def _write_figures(
    spec: _ObserveSpec, res, events, arrows: dict, playback: bool, plain=None
) -> dict:
    """residuals.png, forces.png and (``playback``) playback.html; returns their names."""
    import numpy as np

    from fjr_pin.viz import plots

    out_dir, N = spec.out_dir, res.t.size
    files = {}
    plots.residuals(
        res,
        "mo.r",
        out_dir / "residuals.png",
        thresholds=spec.upper,
        detections=[e.t_detect for e in events],
        title="Momentum residual (replayed on the log)"
        + (", identified friction taken out" if plain is not None else ""),
        compare=None if plain is None else (plain, "without friction compensation"),
    )
    files["residuals"] = "residuals.png"
    items = []
    for link, (arr, _p) in arrows.items():
        items.append((f"F_hat on {link}", [(res.t, arr[:, i], "xyz"[i]) for i in range(3)]))
    if not items:
        items = [("no event", [(res.t, np.zeros(N), "_none")])]
    plots.panels(items, out_dir / "forces.png", title="Estimated contact force", ylabel="[N]")
    files["forces"] = "forces.png"
    if playback:
        from fjr_pin.viz.playback import ForceArrow, export_html

        arrow_objs = [
            ForceArrow(name=f"F_hat {link}", link=link, point=tuple(p), force=arr)
            for link, (arr, p) in arrows.items()
        ]
        export_html(
            spec.arm,
            res.t,
            res.q,
            out_dir / "playback.html",
            forces=arrow_objs,
            title=f"{spec.arm.name}: log replay, {len(events)} event(s)",
        )
        files["playback"] = "playback.html"
    return files


def _summary(args, spec: _ObserveSpec, res, ev_rows: list, metrics: dict, files: dict) -> dict:
    """summary.json of ``fjr-pin observe``."""
    import numpy as np

    return {
        "command": "observe",
        "log": str(args.log),
        "robot": spec.arm.name,
        "torque": spec.torque,
        "gain": spec.gain.tolist(),
        "lower": spec.lower.tolist(),
        "upper": spec.upper.tolist(),
        "events": ev_rows,
        "peak_residuals": np.max(np.abs(res["mo.r"]), axis=0).tolist(),
        "metrics": metrics,
        "units": {
            "gain": "1/s",
            "lower": "N*m",
            "upper": "N*m",
            "peak_residuals": "N*m",
            "F_hat": "N",
            "duration": "s",
        },
        "notes": spec.notes,
        "files": files,
        **_calibration_summary(spec),
        **_log_alarm_rate(spec, res.events["cd"]),
        **_franka_summary(spec, res),
    }


# ---------------------------------------------------------------------- libfranka beside ours
def _franka_summary(spec, res) -> dict:
    """summary.json's "libfranka": fjr-pin's residual against the robot's own estimate
    (tau_ext_hat_filtered) and flags (joint_contact, joint_collision) when the log has
    them: RMS difference and correlation per joint, and how often the flags agree."""
    import numpy as np

    log = spec.log
    out: dict = {}
    r = np.asarray(res["mo.r"])
    if log.tau_ext_hat_filtered is not None:
        theirs = np.asarray(log.tau_ext_hat_filtered)
        d = r - theirs
        corr = []
        for j in range(r.shape[1]):
            sa, sb = np.std(r[:, j]), np.std(theirs[:, j])
            corr.append(float(np.corrcoef(r[:, j], theirs[:, j])[0, 1]) if sa * sb > 0 else None)
        out["rms_difference"] = np.sqrt(np.mean(d**2, axis=0)).tolist()
        out["rms_difference_max"] = float(np.sqrt(np.mean(d**2, axis=0)).max())
        out["correlation"] = corr
    for key in ("joint_contact", "joint_collision"):
        theirs = getattr(log, key)
        if theirs is None:
            continue
        ours = np.asarray(res[f"cd.{key}"]) > 0.5
        same = ours == (np.asarray(theirs) > 0.5)
        out[f"{key}_agreement"] = same.mean(axis=0).tolist()
        out[f"{key}_agreement_all"] = float(same.all(axis=1).mean())
    if not out:
        return {}
    out["units"] = {"rms_difference": "N*m", "agreement": "fraction of samples"}
    return {"libfranka": out}


def _franka_figure(spec, res) -> dict:
    """franka.png: the residual r and libfranka's tau_ext_hat_filtered per joint."""
    theirs = spec.log.tau_ext_hat_filtered
    if theirs is None:
        return {}
    from fjr_pin.viz import plots

    r = res["mo.r"]
    items = [
        (f"joint {j}", [(res.t, r[:, j], "fjr-pin r"), (res.t, theirs[:, j], "libfranka")])
        for j in range(r.shape[1])
    ]
    plots.panels(
        items,
        spec.out_dir / "franka.png",
        title="fjr-pin residual vs libfranka tau_ext_hat_filtered",
        ylabel="[N*m]",
    )
    return {"libfranka": "franka.png"}
