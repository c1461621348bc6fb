"""``fjr-pin campaign``: many seeded collision runs on Dask, the ROC and the metrics.

The command lives beside the campaigns it runs (:func:`sims.campaign`) and registers
with the CLI through the entry-point group ``fjr_pin.commands`` (pyproject), so
``fjr_pin`` imports no scenario (the layering of DESIGN.md).
"""

from __future__ import annotations

import argparse
import sys

from fjr_pin.cli.common import PROG, _add_engine_options, _finite_list, _fmt, _interrupted, _table

__all__ = ["add_campaign_command", "run_campaign"]


def add_campaign_command(subparsers) -> None:
    """Register ``fjr-pin campaign collision --runs N --seed S [...]``."""
    p = subparsers.add_parser(
        "campaign",
        help="a detection campaign: many seeded collision runs on Dask, ROC and metrics",
        description="Run N seeded collision runs (random contact link, point, force, "
        "profile, onset, motion, sensor noise, friction mismatch; a share without "
        "contact) with three residual variants, on Dask workers; writes runs.parquet, "
        "summary.json, roc.png, delay_hist.png, isolation.png and store/ (--resume "
        "continues it).",
    )
    p.add_argument("name", choices=["collision", "reaction"], help="campaign kind")
    p.add_argument(
        "--runs", type=int, default=100, metavar="N", help="number of runs (default: 100)"
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="campaign seed (default: 0)")
    p.add_argument(
        "--robot", default="panda", metavar="R", help="robot name or URDF path (default: panda)"
    )
    p.add_argument(
        "--t-final",
        type=float,
        default=2.0,
        metavar="T",
        help="duration of each run [s] (default: 2)",
    )
    p.add_argument(
        "--no-contact-share",
        type=float,
        default=0.3,
        metavar="P",
        help="share of runs without contact, for false alarms [-] (default: 0.3)",
    )
    p.add_argument(
        "--noise",
        type=float,
        default=1.0,
        help="scale of the sensor noise levels, 0 = ideal sensors [-] (default: 1)",
    )
    _add_reaction_options(p)
    _add_joint_options(p)
    _add_engine_options(p)
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="output folder (default: ./fjr-out/campaign-NAME)",
    )
    p.add_argument("--json", action="store_true", help="print only summary.json on stdout")
    p.add_argument(
        "--progress",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="progress bar (default: when stderr is a terminal)",
    )
    p.set_defaults(func=run_campaign)


def _add_reaction_options(p) -> None:
    """The options of ``fjr-pin campaign reaction`` (sims.reaction_campaign)."""
    p.add_argument("--regions", default="hand,lower-arm,upper-arm,chest,abdomen",
                   help="reaction: body regions, comma-separated")  # fmt: skip
    p.add_argument("--speeds", default="0.25,0.5,1,2", help="reaction: approach speeds [m/s]")
    p.add_argument("--contact", default="clamping", choices=["transient", "clamping"],
                   help="reaction: the body recoils (transient) or is backed by a wall")  # fmt: skip
    p.add_argument("--directions", type=int, default=1, choices=[1, 2],
                   help="reaction: approach directions (joints with the longest levers)")  # fmt: skip
    p.add_argument("--seeds", type=int, default=1, help="reaction: noise draws per point")


def _run_reaction_campaign(args: argparse.Namespace) -> int:
    import json

    from sims.reaction_campaign import campaign_reaction

    speeds = [float(v) for v in args.speeds.split(",") if v.strip()]
    summary = campaign_reaction(
        robot=args.robot, regions=[r.strip() for r in args.regions.split(",") if r.strip()],
        speeds=speeds, contact=args.contact, directions_count=args.directions,
        seeds=args.seeds, seed=args.seed, noise=args.noise, workers=args.workers,
        scheduler=args.scheduler, out=args.out,
        progress=sys.stderr.isatty() if args.progress is None else args.progress,
    )  # fmt: skip
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
        return 0
    for region, entry in summary["regions"].items():
        best = {k: v["max_speed_within_limits_m_s"] for k, v in entry["strategies"].items()}
        print(f"{region}: ISO v_max {_fmt(entry['iso_v_max_m_s'])} m/s; within limits up to {best}")
    return 0


#: The campaign's joint options: (flag, CampaignConfig field, unit).
JOINT_OPTIONS = (
    ("--stiffness", "stiffness", "N*m/rad"),
    ("--motor-inertia", "motor_inertia", "kg*m^2"),
    ("--kp", "kp", "N*m/rad"),
    ("--kd", "kd", "N*m*s/rad"),
)


def _add_joint_options(p) -> None:
    """--stiffness --motor-inertia --kp --kd (one value, or one per joint) and --integrator."""
    for flag, _, unit in JOINT_OPTIONS:
        p.add_argument(
            flag,
            type=_finite_list,
            default=None,
            metavar="X[,X...]",
            help=f"[{unit}], one value or one per joint (default: derived from the arm, "
            "as the scenarios do; summary.json records the values used)",
        )
    p.add_argument(
        "--integrator",
        default=None,
        metavar="NAME",
        help="integrator of the closed loop, e.g. implicit, semi-implicit, radau "
        "(default: fjr_pin.simulate's, implicit)",
    )


def _joint_settings(args: argparse.Namespace) -> dict:
    """The CampaignConfig fields the joint options give (the ones left out are derived)."""
    out = {}
    for _, field, _ in JOINT_OPTIONS:
        value = getattr(args, field, None)
        if value is not None:
            out[field] = value[0] if len(value) == 1 else tuple(value)
    if getattr(args, "integrator", None) is not None:
        out["integrator"] = args.integrator
    return out


def run_campaign(args: argparse.Namespace) -> int:
    """Handler of ``fjr-pin campaign``."""
    import json

    import sims
    from sims.campaigns import campaign_folder

    if args.name == "reaction":
        return _run_reaction_campaign(args)

    out = campaign_folder(args.name, args.out or None)
    try:
        summary = sims.campaign(
            args.name,
            runs=args.runs,
            seed=args.seed,
            workers=args.workers,
            scheduler=args.scheduler,
            out=out,
            resume=args.resume,
            progress=sys.stderr.isatty() if args.progress is None else args.progress,
            robot=args.robot,
            t_final=args.t_final,
            no_contact_share=args.no_contact_share,
            noise=args.noise,
            **_joint_settings(args),
        )
    except KeyboardInterrupt:
        print(_interrupted(f"{PROG} campaign {args.name}", out / "store"), file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps(summary, indent=2, default=str))
        return 0
    keys = [
        "runs", "detection_rate", "false_alarm_rate_per_hour", "detection_delay_median_s",
        "detection_delay_p95_s", "isolation_accuracy", "detectable_share",
        "detection_rate_detectable", "isolable_share", "isolation_accuracy_isolable",
        "force_rel_error_median", "auc",
    ]  # fmt: skip
    variants = list(summary["variants"])
    rows = []
    for k in keys:
        cells = []
        for v in variants:
            x = summary["variants"][v].get(k)
            cells.append("n/a" if x is None else _fmt(x) if isinstance(x, float) else str(x))
        rows.append([k, summary["units"].get(k, ""), *cells])
    print(
        f"campaign {args.name}: {summary['runs']} runs ({summary['computed_runs']} computed, "
        f"{summary['reused_runs']} reused) in {summary['elapsed_s']:.1f} s"
    )
    print("\n".join(_table(["metric", "unit", *variants], rows, n_text=2)))
    if summary.get("workers_lost"):
        lost = summary["workers_lost"]
        print(
            f"  warning: {lost} Dask worker{'s were' if lost > 1 else ' was'} lost during the "
            "campaign; their runs were computed again on the others (each stored once)"
        )
    for note in summary.get("notes", [])[1:5]:
        print(f"  note: {note}")
    print(f"wrote {out}/: " + ", ".join(summary["files"].values()) + ", summary.json")
    return 0
