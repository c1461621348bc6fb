"""Collision thresholds that fit the data: calibrated on a contact-free log of the robot.

A momentum residual on a real arm is never zero without contact: sensor noise, model
error (masses, friction, the JTS offset) and unmodelled dynamics leave a residual
whose size depends on the joint and the motion. :func:`calibrate_thresholds` replays
the residual (:func:`observers.replay`, the observe command's observer) on a log of
the same robot moving *without* contact and sets, per joint i,

* ``base_i`` = the peak of |r_i| over that log (``quantile=None``), or its stated
  quantile (e.g. 0.999: a threshold that the free log crosses 0.1 % of the time
  before the margin);
* ``upper_i = margin · base_i`` — the collision (detection) threshold;
* ``lower_i = base_i`` — the contact threshold (libfranka's lower, the release level
  of the detector): at the free log's own peak, so that noise alone never holds a
  joint "in contact".

:func:`false_alarms_per_hour` counts the events a detector with those thresholds
raises on a contact-free log (the calibration log itself, or a held-out one), per
hour of log. The thresholds are saved as JSON (``thresholds.json``: ``upper``,
``lower`` [N·m], and how they were made) and read back by :func:`load_thresholds`.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from fjr_pin.data.files import write_json
from fjr_pin.errors import FileFormatError, ParameterError

__all__ = [
    "calibrate_thresholds",
    "false_alarms_per_hour",
    "load_thresholds",
    "rate_upper_bound",
    "save_thresholds",
]

#: Default margin of the detection threshold over the contact-free peak.
MARGIN = 1.5
#: Smallest threshold [N·m] (a joint whose residual is round-off still needs one).
FLOOR = 1e-6


def _residual(log, arm, gain, torque, friction=None, offset=None):
    import observers as ob

    torque = torque or ("joint" if log.tau_J is not None else "motor")
    mo = ob.MomentumObserver(arm, log.dt, gain, torque=torque)
    r = ob.replay(log, arm, [mo], friction=friction, offset=offset)["mo.r"]
    return np.asarray(r), torque


def calibrate_thresholds(
    log,
    arm,
    *,
    gain=50.0,
    torque: str | None = None,
    margin: float = MARGIN,
    quantile: float | None = None,
    source: str | None = None,
    friction=None,
    offset=None,
) -> dict:
    """Per-joint contact/collision thresholds from a contact-free log (module doc).

    Parameters
    ----------
    log : RobotLog
        The robot moving without contact (its joint count must match ``arm``).
    arm : RobotArm
        The model of the residual.
    gain : float or array_like (n,)
        Observer gain K_O [1/s] (the one the thresholds will be used with).
    torque : {"joint", "motor"}, optional
        The residual's torque (default: ``"joint"`` when the log has tau_J).
    margin : float
        upper = margin × base (> 1).
    quantile : float, optional
        In (0, 1]: base = that quantile of |r_i| instead of its peak.
    source : str, optional
        Where the log came from (written into the result).
    friction, offset : optional
        Identified link-side friction (one model per joint) and torque offsets [N·m]
        taken out of tau_J before the residual (:func:`fjr_pin.load_friction`, as
        ``observe --friction``): thresholds for the compensated residual are smaller,
        and must be used with the same compensation (``friction_compensated``).

    Returns
    -------
    dict
        ``upper``, ``lower``, ``base`` [N·m] per joint, ``method``, ``margin``,
        ``quantile``, ``gain`` [1/s], ``torque``, ``duration`` [s], ``robot``,
        ``joint_names``, ``source``, ``units`` (the content of thresholds.json).
    """
    if not np.isfinite(margin) or margin <= 1.0:
        raise ParameterError(f"margin: expected > 1 (above the free log's residual), got {margin}.")
    if quantile is not None and not 0.0 < quantile <= 1.0:
        raise ParameterError(f"quantile: expected in (0, 1], e.g. 0.999, got {quantile}.")
    r, torque = _residual(log, arm, gain, torque, friction, offset)
    a = np.abs(r)
    base = a.max(axis=0) if quantile is None else np.quantile(a, quantile, axis=0)
    base = np.maximum(base, FLOOR)
    method = "peak" if quantile is None else f"quantile {quantile:g}"
    return {
        "upper": (margin * base).tolist(),
        "lower": base.tolist(),
        "base": base.tolist(),
        "method": f"upper = {margin:g} x {method} of |r| on a contact-free log; lower = {method}",
        "margin": float(margin),
        "quantile": quantile,
        "gain": np.broadcast_to(np.asarray(gain, dtype=float), (arm.nv,)).tolist(),
        "torque": torque,
        "friction_compensated": friction is not None or offset is not None,
        "duration": float(log.t[-1] - log.t[0]),
        "robot": arm.name,
        "joint_names": list(arm.joint_names),
        "source": source,
        "units": {"upper": "N*m", "lower": "N*m", "base": "N*m", "gain": "1/s", "duration": "s"},
    }


def false_alarms_per_hour(
    log, arm, upper, lower=None, *, gain=50.0, torque=None, friction=None, offset=None
) -> dict:
    """Events a detector with thresholds ``upper`` / ``lower`` [N·m] raises on the
    contact-free ``log`` (with ``friction``/``offset`` taken out of tau_J as in
    :func:`calibrate_thresholds`): ``{"events", "duration" [s], "per_hour",
    "per_hour_upper_95"}`` (the last: :func:`rate_upper_bound`)."""
    import observers as ob

    torque = torque or ("joint" if log.tau_J is not None else "motor")
    mo = ob.MomentumObserver(arm, log.dt, gain, torque=torque)
    cd = ob.CollisionDetector(mo, thresholds=upper, release=lower)
    res = ob.replay(log, arm, [mo, cd], friction=friction, offset=offset)
    n = len(res.events["cd"])
    duration = float(log.t[-1] - log.t[0])
    return {
        "events": n,
        "duration": duration,
        "per_hour": n / duration * 3600.0,
        "per_hour_upper_95": rate_upper_bound(n, duration),
    }


def rate_upper_bound(events: int, duration: float, confidence: float = 0.95) -> float:
    """One-sided upper confidence bound of a Poisson rate per hour from ``events`` seen
    in ``duration`` seconds: chi²(confidence; 2 events + 2) / 2 per duration (the "rule
    of three" for none: 3.0 events / duration at 95 %). A short free log that shows no
    false alarm bounds the rate, it does not make it zero: 30 s without one still
    allows 360 per hour."""
    from scipy.stats import chi2

    if duration <= 0:
        return float("inf")
    return float(chi2.ppf(confidence, 2 * int(events) + 2) / 2.0 / duration * 3600.0)


def save_thresholds(path, thresholds: dict) -> Path:
    """Write ``thresholds`` (:func:`calibrate_thresholds`) as JSON, atomically."""
    return write_json(path, thresholds)


def load_thresholds(path, n: int | None = None) -> dict:
    """Read a thresholds.json (``upper`` and ``lower`` [N·m] per joint), checked."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ParameterError(f"no thresholds file at {str(path)!r}.") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise FileFormatError(
            f"{str(path)!r} is not JSON ({exc}). Fix: write it with fjr-pin observe --calibrate.",
            path=str(path),
        ) from None
    for key in ("upper", "lower"):
        v = np.asarray(data.get(key, []), dtype=float) if isinstance(data, dict) else None
        if v is None or v.ndim != 1 or v.size == 0 or not np.all(np.isfinite(v) & (v > 0)):
            raise FileFormatError(
                f"{str(path)!r}: expected {key!r}, a list of positive thresholds [N*m] per joint. "
                "Fix: write it with fjr-pin observe --calibrate FREE.",
                path=str(path),
            )
        if n is not None and v.size != n:
            raise ParameterError(
                f"{str(path)!r}: {key} has {v.size} values but the robot has {n} joints. Fix: "
                "calibrate on a log of this robot."
            )
    return data
