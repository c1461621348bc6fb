"""Parameter sweeps: a grid of settings, one independent run per point, over processes.

A flexible-joint loop is sequential in time, so the parallelism of a gain study is
across runs: :func:`sweep` calls ``fn(**point)`` for every point of a grid in a
pool of worker processes and returns the results in grid order::

    import fjr_pin as fp

    def final_error(kp, kd):
        r = fp.simulate(plant, fp.MotorPD(kp, kd, q_d), 2.0, q0=q0)
        return float(abs(r.q[-1] - q_d).max())

    points = fp.grid(kp=[200.0, 500.0, 1000.0], kd=[10.0, 30.0])
    errors = fp.sweep(final_error, points, workers=2)

Workers are forked from the calling process (on Linux), so ``fn`` may be a lambda
or a function defined in a notebook, and it sees the arms, plants and compiled
kernels already loaded; only the points and the results cross process
boundaries (results must be picklable: numbers, dicts, arrays, SimResults). Where
``fork`` is not available the pool pickles ``fn``, which must then be a module-level
function.

A point whose run raises (e.g. a :class:`~fjr_pin.DivergenceError` at a gain the
loop cannot stand) does not stop the sweep with ``errors="record"``: its result is a
:class:`PointError` naming the point, the exception type and the message.
"""

from __future__ import annotations

import itertools
import multiprocessing as mp
import os
import pickle
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

from .errors import FjrPinError, ParameterError

__all__ = ["PointError", "SweepError", "grid", "sweep"]


@dataclass(frozen=True)
class PointError:
    """The result of a sweep point whose run raised (``errors="record"``)."""

    point: Mapping[str, Any]
    type: str
    message: str

    def __str__(self) -> str:
        return f"{self.type} at {dict(self.point)}: {self.message}"


def grid(**axes: Iterable) -> list[dict[str, Any]]:
    """The Cartesian product of named value lists, as a list of dicts (last axis fastest).

    ``grid(kp=[1, 2], kd=[0.1, 0.2])`` ->
    ``[{kp: 1, kd: 0.1}, {kp: 1, kd: 0.2}, {kp: 2, kd: 0.1}, {kp: 2, kd: 0.2}]``.
    """
    if not axes:
        raise ParameterError("grid: expected at least one named axis, e.g. grid(kp=[1, 2]).")
    values = {}
    for name, vals in axes.items():
        if isinstance(vals, (str, bytes)) or not isinstance(vals, Iterable):
            raise ParameterError(
                f"grid: axis {name!r} must be a list of values, got {vals!r}. "
                f"Fix: {name}=[{vals!r}]."
            )
        vals = list(vals)
        if not vals:
            raise ParameterError(f"grid: axis {name!r} is empty; give it at least one value.")
        values[name] = vals
    names = list(values)
    return [dict(zip(names, combo, strict=True)) for combo in itertools.product(*values.values())]


class SweepError(FjrPinError, RuntimeError):
    """A run of a sweep raised (``errors="raise"``); ``point`` is its setting and the
    original exception is chained as ``__cause__`` when it could be sent back."""

    def __init__(self, message: str, *, point: Mapping[str, Any]):
        super().__init__(message)
        self.point = dict(point)


# The function of the sweep under way, inherited by forked workers (not pickled).
_FN: Callable | None = None


def _call(args):
    index, point, fn = args
    fn = _FN if fn is None else fn
    try:
        return index, fn(**point), None
    except KeyboardInterrupt:
        raise
    except Exception as exc:  # reported with its point by the parent
        error = PointError(dict(point), type(exc).__name__, str(exc))
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:  # an exception that cannot cross back: its text does
            exc = None
        return index, error, exc


def sweep(
    fn: Callable[..., Any],
    points: Sequence[Mapping[str, Any]],
    *,
    workers: int | None = None,
    errors: str = "raise",
    progress: bool = False,
) -> list[Any]:
    """``[fn(**point) for point in points]``, computed in ``workers`` processes.

    Parameters
    ----------
    fn : callable
        Called as ``fn(**point)``; returns something picklable.
    points : sequence of dict
        The settings, e.g. from :func:`grid`.
    workers : int, optional
        Worker processes (default: the number of CPUs, at most one per point). 1 runs
        in this process, in order (no pool).
    errors : {"raise", "record"}
        ``"raise"`` (default): the first failing point raises a :class:`SweepError`
        naming it, chained to the original exception. ``"record"``: its result is a :class:`PointError` and the
        sweep goes on.
    progress : bool
        A tqdm bar over the points.

    Returns
    -------
    list
        One result per point, in the order of ``points``.
    """
    global _FN
    if not callable(fn):
        raise ParameterError(f"sweep: fn must be callable, got {fn!r}.")
    if errors not in ("raise", "record"):
        raise ParameterError(f"sweep: errors must be 'raise' or 'record', got {errors!r}.")
    points = [dict(p) for p in points]
    for p in points:
        bad = [k for k in p if not isinstance(k, str)]
        if bad:
            raise ParameterError(f"sweep: point keys must be parameter names, got {bad!r}.")
    if workers is None:
        workers = min(os.cpu_count() or 1, max(len(points), 1))
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ParameterError(f"sweep: workers must be an integer >= 1, got {workers!r}.")
    results: list[Any] = [None] * len(points)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(points), unit="run", desc="sweep")

    def take(index, value, exc):
        if isinstance(value, PointError) and errors == "raise":
            raise SweepError(
                f"sweep: the run at {value.point} failed: {value.type}: "
                f"{value.message}. Fix the setting, or sweep(..., "
                "errors='record') to keep going.",
                point=value.point,
            ) from exc
        results[index] = value
        if bar is not None:
            bar.update(1)

    try:
        if workers == 1 or len(points) <= 1:
            for i, p in enumerate(points):
                take(*_call((i, p, fn)))
            return results
        methods = mp.get_all_start_methods()
        ctx = mp.get_context("fork" if "fork" in methods else None)
        forked = ctx.get_start_method() == "fork"
        _FN = fn
        try:
            with ProcessPoolExecutor(min(workers, len(points)), mp_context=ctx) as pool:
                futures = {
                    pool.submit(_call, (i, p, None if forked else fn)): i
                    for i, p in enumerate(points)
                }
                try:
                    for fut in as_completed(futures):
                        try:
                            item = fut.result()
                        except Exception as exc:  # e.g. a result that cannot be unpickled
                            i = futures[fut]
                            error = PointError(points[i], type(exc).__name__, str(exc))
                            item = (i, error, exc)
                        take(*item)
                except BaseException:
                    for fut in futures:
                        fut.cancel()
                    raise
        finally:
            _FN = None
        return results
    finally:
        if bar is not None:
            bar.close()
