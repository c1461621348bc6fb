"""Input checks shared by every public constructor and function.

Each helper raises :class:`~fjr_pin.errors.ParameterError` with a message that names
the parameter, the expected shape/unit/range, the value that came and the fix.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import ParameterError


def _show(value, limit: int = 80) -> str:
    text = (
        np.array2string(np.asarray(value), precision=4, threshold=12)
        if np.ndim(value)
        else repr(value)
    )
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _all_numbers(value) -> bool:
    """True for an object array whose entries are all real numbers (not text)."""
    flat = np.asarray(value, dtype=object).ravel()
    return all(isinstance(v, (int, float, np.number)) and not isinstance(v, bool) for v in flat)


def joint_vector(
    value,
    n: int,
    name: str,
    unit: str = "",
    *,
    positive: bool = False,
    nonnegative: bool = False,
    broadcast: bool = True,
) -> np.ndarray:
    """Return ``value`` as a float array of length ``n`` (a scalar broadcasts).

    Parameters
    ----------
    value : float or array_like
        Scalar (broadcast to every joint when ``broadcast``) or length-``n`` array.
    n : int
        Number of joints (``nv``).
    name : str
        Parameter name used in the error message.
    unit : str
        Unit shown in the error message, e.g. ``"N*m/rad"``.
    positive, nonnegative : bool
        Require every entry ``> 0`` (or ``>= 0``).
    broadcast : bool
        Whether a scalar is accepted.
    """
    unit_txt = f" [{unit}]" if unit else ""
    try:
        if np.asarray(value).dtype.kind in "USO" and not _all_numbers(value):
            raise TypeError  # numpy would parse "200" as 200.0: refuse text
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name}{unit_txt}: expected a number (for every joint) or one number per "
            f"joint, got {_show(value)} of type {type(value).__name__}."
        ) from None
    if arr.ndim == 0:
        if not broadcast:
            raise ParameterError(
                f"{name}{unit_txt}: expected a length-{n} array (one entry per joint), "
                f"got the scalar {float(arr)!r}. Fix: pass np.full({n}, value)."
            )
        arr = np.full(n, float(arr))
    elif arr.shape != (n,):
        raise ParameterError(
            f"{name}{unit_txt}: expected shape ({n},) (one entry per joint"
            f"{', or a scalar for all joints' if broadcast else ''}), got shape {arr.shape}: "
            f"{_show(arr)}. Fix: pass {n} values in the model's joint order."
        )
    else:
        arr = arr.astype(float, copy=True)
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name}{unit_txt}: expected finite values, got {_show(arr)}.")
    if positive and np.any(arr <= 0):
        raise ParameterError(
            f"{name}{unit_txt}: expected every entry > 0, got {_show(arr)}. "
            "Fix: use a strictly positive value for each joint."
        )
    if nonnegative and np.any(arr < 0):
        raise ParameterError(
            f"{name}{unit_txt}: expected every entry >= 0, got {_show(arr)}. "
            "Fix: use zero or a positive value for each joint."
        )
    arr.setflags(write=False)
    return arr


def state_vector(value, n: int, name: str, unit: str = "") -> np.ndarray:
    """Check a per-call state vector (no broadcast, finite, length ``n``).

    This is the hot-path check: it returns the input itself when it already is a
    finite float64 array of shape ``(n,)``.
    """
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == (n,):
        if np.isfinite(value).all():
            return value
    arr = joint_vector(value, n, name, unit, broadcast=False)
    return arr


def positive_scalar(value, name: str, unit: str = "") -> float:
    """Return ``value`` as a float that must be finite and > 0."""
    unit_txt = f" [{unit}]" if unit else ""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(
            f"{name}{unit_txt}: expected a positive number, got {value!r}."
        ) from None
    if not np.isfinite(x) or x <= 0:
        raise ParameterError(
            f"{name}{unit_txt}: expected a finite number > 0, got {x!r}. Fix: pass a positive value."
        )
    return x


def names_in(given: Sequence[str], valid: Sequence[str], what: str) -> None:
    """Raise if any of ``given`` is not in ``valid`` (message lists the valid ones)."""
    unknown = [g for g in given if g not in valid]
    if unknown:
        raise ParameterError(f"unknown {what} {unknown}; expected one of {list(valid)}.")


def show_value(value) -> str:
    """A parameter as short text: a uniform array as ``[v]*n``, a short 1-D array as
    ``[a, b, ...]`` (floats exactly, as ``repr`` writes them), anything else by ``repr``.

    For reprs that end up in every result's metadata: numpy's own array printing
    costs ~40 µs an array, more than a short simulation step loop.
    """
    if isinstance(value, np.ndarray):
        if value.size > 1 and np.all(value == value.flat[0]):
            return f"[{float(value.flat[0])!r}]*{value.size}"
        if value.ndim == 1 and value.size <= 32:
            return "[" + ", ".join(repr(float(v)) for v in value) + "]"
        return np.array2string(value, precision=6, separator=", ", threshold=8)
    return repr(value)


def compact_repr(obj) -> str:
    """``Name(field=value, ...)`` of a dataclass with :func:`show_value` values."""
    from dataclasses import fields

    parts = [f"{f.name}={show_value(getattr(obj, f.name))}" for f in fields(obj) if f.repr]
    return f"{type(obj).__name__}({', '.join(parts)})"
