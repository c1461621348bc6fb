"""Parameter sweeps: one independent run per point, on Dask, streamed to a Parquet store.

A flexible-joint loop is sequential in time, so the parallelism of a study is across
runs: :func:`sweep` calls ``fn(**point)`` for every point and returns a pandas
DataFrame with one row per point, in the order of ``points``::

    import fjr_pin as fp

    def final_error(kp, kd):
        r = fp.simulate(plant, fp.MotorPD(kp, kd, q_d), 2.0, q0=q0)
        return {"error": float(abs(r.q[-1] - q_d).max())}

    table = fp.sweep(final_error, fp.grid(kp=[200.0, 500.0], kd=[10.0, 30.0]), workers=2)
    table[["kp", "kd", "error"]]

Columns: the point's parameters, ``key`` (a hash of the point and ``version``),
``status`` (``"ok"`` / ``"error"``), ``error_type`` and ``error_message``, then the
result: one column per key when ``fn`` returns a mapping (metrics), else one column
``result`` holding whatever ``fn`` returned (an array, a tuple, a SimResult, ...).

Where the points run:

* ``workers=1`` (or a single point): in this process, in order, no Dask;
* otherwise on ``dask.distributed``: inside a ``with fp.cluster(...)`` block on that
  cluster; with ``scheduler="tcp://host:port"`` on a running cluster (many machines);
  else on a LocalCluster of ``workers`` processes (default: one per CPU) that the
  call starts and closes. ``fn`` travels with cloudpickle, once per sweep (lambdas,
  closures over a plant and notebook functions work); functions of an importable
  module travel by name, so remote workers need fjr-pin installed.

With ``store`` (a folder), every finished point is written by this process (remote
workers need no shared disk) as it completes, as a Parquet dataset: batches of rows, each batch one file written under a temporary name
and renamed into place, so the store never holds a half-written file. Ctrl-C cancels
what is still queued, writes the rows already finished, stops the workers and raises
:class:`KeyboardInterrupt`; ``resume=True`` then computes only the points whose key
is not in the store. :func:`read_store` reads a store back. Each batch is flushed to
the disk before its rename, so a process killed (even SIGKILL) or a power cut at any
moment leaves whole batches only; a batch damaged outside a sweep is set aside as
``.corrupt-*`` (with a warning) and its points run again. A Dask worker that dies
mid-sweep is replaced by the scheduler, which reruns its points on the others; every
point's row is still taken once, and ``table.attrs["workers_lost"]`` counts the lost
workers.

A point whose run raises (e.g. a :class:`~fjr_pin.DivergenceError` at a gain the loop
cannot stand) stops the sweep with ``errors="raise"`` (a :class:`SweepError` naming
it); with ``errors="record"`` its row has status ``"error"`` with the exception's type
and message, and ``table.attrs["errors"]`` lists them as :class:`PointError`.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import pickle
import time
import uuid
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pandas as pd

from fjr_pin.errors import FjrPinError, ParameterError

__all__ = ["PointError", "SweepError", "grid", "point_key", "read_store", "sweep"]

#: Columns every sweep table has besides the parameters and the results.
RESERVED = ("key", "status", "error_type", "error_message")

#: A batch of stored rows is written at least this often while points finish [s].
FLUSH_INTERVAL_S = 1.0


@dataclass(frozen=True)
class PointError:
    """A sweep point whose run raised (``errors="record"``)."""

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


# ---------------------------------------------------------------------- keys and rows
def _plain(value):
    """A value as plain Python for JSON and Parquet (numpy scalars and arrays unwrapped)."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def point_key(point: Mapping[str, Any], version: str = "") -> str:
    """The store key of ``point``: a hash of its parameters and ``version`` (hex, 20 chars).

    ``version`` names what the function computes (e.g. a scenario's version): a store
    written by another version is not resumed from.
    """
    text = json.dumps(
        {"point": {k: _plain(v) for k, v in point.items()}, "version": version},
        sort_keys=True,
        default=repr,
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _result_columns(value, point: Mapping[str, Any]) -> dict[str, Any]:
    if isinstance(value, Mapping):
        clash = [k for k in value if k in point or k in RESERVED]
        if clash:
            raise ParameterError(
                f"sweep: the result keys {clash} clash with the point's parameters or the "
                f"columns {list(RESERVED)}. Fix: rename them in the function's result."
            )
        return {str(k): _plain(v) for k, v in value.items()}
    return {"result": value}


# ---------------------------------------------------------------------- the store
def _part_files(path: Path) -> list[Path]:
    return sorted(path.glob("part-*.parquet"))


def read_store(path) -> pd.DataFrame:
    """The rows of a sweep store (a folder of Parquet batches) as a pandas DataFrame.

    A point stored twice (a rerun) keeps its latest row. An empty or missing store
    gives an empty DataFrame.
    """
    import pandas as pd
    import pyarrow.parquet as pq

    files = _part_files(Path(path))
    if not files:
        return pd.DataFrame(columns=list(RESERVED))
    frames = []
    for f in files:
        try:
            frames.append(pq.read_table(f).to_pandas())
        except Exception as exc:  # a batch damaged outside a sweep: its points rerun
            warnings.warn(
                f"sweep store: skipped the unreadable batch {f.name} ({exc})", stacklevel=2
            )
    frames = [f for f in frames if len(f)]
    if not frames:
        return pd.DataFrame(columns=list(RESERVED))
    table = pd.concat(frames, ignore_index=True) if len(frames) > 1 else frames[0]
    return table.drop_duplicates(subset="key", keep="last").reset_index(drop=True)


class _Store:
    """Append-only Parquet batches in a folder, each written then renamed into place."""

    def __init__(self, path):
        self.path = Path(path)
        if self.path.exists() and not self.path.is_dir():
            raise ParameterError(
                f"sweep: store must be a folder (a Parquet dataset), got the file {self.path}. "
                "Fix: pass a folder path, e.g. store='runs.parquet' as a new folder."
            )
        self.path.mkdir(parents=True, exist_ok=True)
        for stale in self.path.glob(".part-*.tmp"):  # an interrupted write never landed
            stale.unlink(missing_ok=True)
        self.set_aside = _set_aside_unreadable(self.path)

    def write(self, rows: list[dict]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        if not rows:
            return
        names: dict[str, None] = {}  # every row's columns, in first-seen order (an
        for row in rows:  # error row has no metrics: the first row alone is not enough)
            names.update(dict.fromkeys(row))
        try:
            table = pa.Table.from_pydict({k: [row.get(k) for row in rows] for k in names})
        except (pa.ArrowInvalid, pa.ArrowTypeError, TypeError) as exc:
            raise ParameterError(
                f"sweep: the results cannot be stored as Parquet columns ({exc}). Fix: return "
                "a dict of numbers, strings, booleans or 1-D arrays from the function (or "
                "run without store=)."
            ) from None
        name = f"part-{time.time_ns():020d}-{uuid.uuid4().hex[:8]}.parquet"
        tmp = self.path / f".{name}.tmp"
        # written whole, flushed to the disk, then renamed into place: a kill (or a power
        # cut) at any moment leaves either no batch or the whole batch under its name
        with open(tmp, "wb") as fh:
            pq.write_table(table, fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, self.path / name)
        _fsync_dir(self.path)


def _fsync_dir(path: Path) -> None:
    """Make a rename in ``path`` durable (a no-op where directories cannot be opened)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _set_aside_unreadable(path: Path) -> list[str]:
    """Rename every part file of ``path`` whose Parquet footer cannot be read to
    ``.corrupt-<name>`` (its points are then computed again); returns their names."""
    import pyarrow.parquet as pq

    bad = []
    for f in _part_files(path):
        try:
            pq.read_metadata(f)
        except Exception:  # truncated or overwritten outside a sweep
            os.replace(f, f.with_name(f".corrupt-{f.name}"))
            bad.append(f.name)
    if bad:
        warnings.warn(
            f"sweep store {path}: {len(bad)} unreadable batch(es) set aside as .corrupt-*; "
            "their points run again",
            stacklevel=3,
        )
    return bad


# ---------------------------------------------------------------------- running a point
#: fn deserialised once per worker process: its pickle's hash -> fn.
_FN_CACHE: dict[str, Callable] = {}


def _load_fn(blob: bytes, digest: str) -> Callable:
    fn = _FN_CACHE.get(digest)
    if fn is None:
        import cloudpickle

        fn = cloudpickle.loads(blob)
        _FN_CACHE.clear()  # one sweep's function at a time
        _FN_CACHE[digest] = fn
    return fn


def _run_point(fn, point: dict) -> tuple[str, Any, Any]:
    """("ok", result, None) or ("error", (type, message), exception or None)."""
    try:
        return "ok", fn(**point), None
    except Exception as exc:  # reported with its point by the caller
        info = (type(exc).__name__, str(exc))
        try:
            pickle.loads(pickle.dumps(exc))
        except Exception:  # an exception that cannot cross back: its text does
            exc = None
        return "error", info, exc


def _remote_point(blob: bytes, digest: str, point: dict):
    return _run_point(_load_fn(blob, digest), point)


def _remote_points(blob: bytes, digest: str, points: list) -> list:
    """:func:`_run_point` of each point of a chunk, in order (one Dask task)."""
    fn = _load_fn(blob, digest)
    return [_run_point(fn, p) for p in points]


#: Points per Dask task: up to this many, so that a sweep has about
#: :data:`CHUNKS_PER_WORKER` tasks per worker at least (the scheduler's and this
#: process's ~5 ms per task shared the two cores with the workers: a 1,000-run campaign
#: spent ~5 s of CPU on its 1,000 tasks). A chunk whose task fails (a worker died, a
#: result that cannot travel) is run again point by point, so one bad point never
#: takes its chunk-mates with it.
CHUNK_MAX = 8
CHUNKS_PER_WORKER = 8


def _chunk_size(n_points: int, n_workers: int) -> int:
    return max(1, min(CHUNK_MAX, n_points // (CHUNKS_PER_WORKER * max(1, n_workers))))


# ---------------------------------------------------------------------- sweep
def sweep(
    fn: Callable[..., Any],
    points: Sequence[Mapping[str, Any]],
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    store=None,
    resume: bool = False,
    progress: bool = True,
    errors: str = "raise",
    version: str = "",
    desc: str = "sweep",
) -> pd.DataFrame:
    """``fn(**point)`` for every point, on Dask, as a DataFrame in the order of ``points``.

    Parameters
    ----------
    fn : callable
        Called as ``fn(**point)``; returns a mapping of metrics (one column each) or any
        other value (one ``result`` column). With ``store``, the metrics must be
        numbers, strings, booleans or 1-D arrays.
    points : sequence of dict
        The settings, e.g. from :func:`grid`.
    workers : int, optional
        Worker processes of the LocalCluster the call starts (default: one per CPU, at
        most one per point); 1 runs in this process, in order, without Dask. Inside a
        ``with fp.cluster(...)`` block that cluster is used (and ``workers`` only
        matters as ``workers=1``).
    scheduler : str, optional
        Address of a running Dask scheduler, ``"tcp://host:port"``.
    store : str or Path, optional
        Folder of a Parquet dataset that receives each finished point as one row.
    resume : bool
        Reuse the points already in ``store`` (matched by :func:`point_key`) and run
        only the others. Without it, a non-empty store is refused.
    progress : bool
        A progress bar on stderr (done / total, rate, time left).
    errors : {"raise", "record"}
        ``"raise"``: the first failing point raises a :class:`SweepError` naming it,
        chained to the original exception (rows finished before it are stored).
        ``"record"``: its row has status ``"error"`` and the sweep goes on.
    version : str
        Mixed into every point's key (see :func:`point_key`).
    desc : str
        Label of the progress bar.

    Returns
    -------
    pandas.DataFrame
        One row per point, in the order of ``points``; read back from the store when
        there is one. ``attrs["errors"]``: the :class:`PointError` of failed points;
        ``attrs["computed"]`` / ``attrs["reused"]``: how many points ran now / came
        from the store; ``attrs["workers_lost"]``: Dask workers that left unexpectedly
        during the sweep (killed, crashed; the scheduler reran their points elsewhere,
        and each point's row is taken once).
    """
    points, keys = _checked_points(fn, points, workers, resume, store, errors, version)
    st, done_keys = _open_store(store, keys, resume)
    todo = [(k, p) for k, p in zip(keys, points, strict=True) if k not in done_keys]
    bar = None
    if progress and points:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(points), initial=len(done_keys), unit="run", desc=desc)
    sink = _Rows(st, errors, bar)
    try:
        lost = _run_todo(fn, todo, workers, scheduler, sink)
    finally:
        if bar is not None:
            bar.close()
    table = _table(st, sink.rows, points, keys, computed=len(todo), reused=len(done_keys))
    table.attrs["workers_lost"] = lost
    return table


def _checked_points(fn, points, workers, resume, store, errors, version):
    """The points as dicts and their keys, after checking the arguments of :func:`sweep`."""
    if not callable(fn):
        raise ParameterError(f"sweep: fn must be callable, got {fn!r}.")
    if errors not in ("raise", "record"):
        raise ParameterError(f"sweep: errors must be 'raise' or 'record', got {errors!r}.")
    if workers is not None:
        from fjr_pin.studies.cluster import _check_workers

        _check_workers(workers)
    if resume and store is None:
        raise ParameterError("sweep: resume=True needs store= (the folder to resume from).")
    points = [dict(p) for p in points]
    for p in points:
        bad = [k for k in p if not isinstance(k, str)]
        if bad:
            raise ParameterError(f"sweep: point keys must be parameter names, got {bad!r}.")
        clash = [k for k in p if k in RESERVED]
        if clash:
            raise ParameterError(
                f"sweep: the parameter names {clash} are reserved for the table's columns "
                f"{list(RESERVED)}; rename them."
            )
    keys = [point_key(p, version) for p in points]
    if len(set(keys)) != len(keys):
        raise ParameterError("sweep: some points are identical; give each point once.")
    return points, keys


def _open_store(store, keys, resume) -> tuple[_Store | None, set[str]]:
    """The store (None without one) and the keys of ``keys`` it already holds."""
    if store is None:
        return None, set()
    st = _Store(store)
    existing = read_store(st.path)
    if len(existing) and not resume:
        raise ParameterError(
            f"sweep: the store {st.path} already holds {len(existing)} rows. Fix: "
            "resume=True to continue it (only missing points run), or a new folder."
        )
    return st, set(existing["key"]) & set(keys) if len(existing) else set()


class _Rows:
    """The finished rows of a sweep: kept by key, written to the store in batches."""

    def __init__(self, store: _Store | None, errors: str, bar):
        self.store = store
        self.errors = errors
        self.bar = bar
        self.rows: dict[str, dict] = {}
        self.pending: list[dict] = []
        self.last_flush = time.monotonic()

    def flush(self, force: bool = False) -> None:
        """Write the pending rows when forced or when a batch is due."""
        if self.store is None or not self.pending:
            return
        due = time.monotonic() - self.last_flush >= FLUSH_INTERVAL_S or len(self.pending) >= 500
        if force or due:
            self.store.write(self.pending)
            self.pending.clear()
            self.last_flush = time.monotonic()

    def take(self, key: str, point: dict, status: str, value, exc) -> None:
        """Keep the row of a finished point (or raise its SweepError with errors="raise")."""
        row = {**{k: _plain(v) for k, v in point.items()}, "key": key, "status": status}
        if status == "ok":
            row.update(error_type=None, error_message=None)
            row.update(_result_columns(value, point))
        else:
            if self.errors == "raise":
                self.flush(force=True)
                raise SweepError(
                    f"sweep: the run at {point} failed: {value[0]}: {value[1]}. Fix the "
                    "setting, or sweep(..., errors='record') to keep going.",
                    point=point,
                ) from exc
            row.update(error_type=value[0], error_message=value[1])
        self.rows[key] = row
        self.pending.append(row)
        self.flush()
        if self.bar is not None:
            self.bar.update(1)


def _client_for(todo, workers, scheduler):
    """The Dask client to run ``todo`` on (None: in this process) and whether it is ours."""
    from fjr_pin.studies.cluster import active_client, connect

    if not todo or workers == 1:
        return None, False
    client = active_client() if scheduler is None else None
    if client is None and (scheduler is not None or len(todo) > 1):
        n = workers if workers is not None else min(os.cpu_count() or 1, len(todo))
        if scheduler is not None or n > 1:
            return connect(n, scheduler), True
    return client, False


def _run_todo(fn, todo, workers, scheduler, sink: _Rows) -> int:
    """Run the points still to do, here or on Dask, and store every finished row;
    returns how many Dask workers were lost meanwhile (0 in this process)."""
    from fjr_pin.studies.cluster import close

    client, own = _client_for(todo, workers, scheduler)
    lost = 0
    try:
        if client is None:
            for key, p in todo:
                sink.take(key, p, *_run_point(fn, p))
        else:
            lost = _run_on(client, fn, todo, sink.take)
    except BaseException:
        sink.flush(force=True)
        if own:
            close(client, now=True)
        raise
    sink.flush(force=True)
    if own:
        close(client)
    return lost


def _table(st, rows, points, keys, *, computed: int, reused: int) -> pd.DataFrame:
    """The sweep's DataFrame in the order of ``keys`` (from the store when there is one)."""
    import pandas as pd

    if st is not None:
        table = read_store(st.path)
        table = table.set_index("key", drop=False).loc[keys].reset_index(drop=True)
    else:
        table = pd.DataFrame.from_records([rows[k] for k in keys]) if keys else pd.DataFrame()
    table.attrs["errors"] = [
        PointError(p, r.error_type, r.error_message)
        for p, r in zip(points, table.itertuples(), strict=True)
        if r.status == "error"
    ]
    table.attrs["computed"] = computed
    table.attrs["reused"] = reused
    return table


def _count_lost_workers(since: float, dask_scheduler=None) -> int:
    """On the scheduler: workers removed unexpectedly (not a graceful close) since
    ``since`` (``time.time()``), from its event log (its events hold objects that
    cannot travel, so they are counted there)."""
    return len(
        {
            msg.get("worker")
            for stamp, msg in dask_scheduler.get_events("all")
            if stamp >= since
            and isinstance(msg, dict)
            and msg.get("action") == "remove-worker"
            and not msg.get("expected", False)
        }
    )


def _workers_lost_since(client, since: float) -> int:
    """Dask workers lost (killed, crashed) since the time ``since`` (0 if unknown)."""
    try:
        return int(client.run_on_scheduler(_count_lost_workers, since))
    except Exception:  # a scheduler without the event log or fjr-pin: nothing known
        return 0


def _run_on(client, fn, todo, take) -> int:
    """Submit every point to the cluster (in chunks of :func:`_chunk_size` points a
    task), ``take`` each as its chunk finishes; cancel on exit.

    A worker that dies mid-run (killed, out of memory) is removed by the scheduler,
    which reruns its tasks on the others (up to distributed's ``allowed-failures``
    times); a chunk that still fails is run again point by point, and a single point
    that fails is an error row. Each point is taken once. Returns how many workers were
    lost (:func:`_workers_lost_since`).
    """
    import cloudpickle
    from distributed import as_completed

    started = time.time()

    blob = cloudpickle.dumps(fn)
    digest = hashlib.sha256(blob).hexdigest()
    [blob_future] = client.scatter([blob], broadcast=True, hash=False)
    try:
        n_workers = len(client.scheduler_info().get("workers", {}))
    except Exception:  # an unusual scheduler: one point per task, as before
        n_workers = 0
    size = _chunk_size(len(todo), n_workers) if n_workers else 1
    futures = {}

    def submit(chunk):
        (k0, _), tag = chunk[0], f"{digest[:8]}-{len(chunk)}"
        if len(chunk) == 1:
            fut = client.submit(
                _remote_point, blob_future, digest, chunk[0][1], key=f"fjr-{k0}-{tag}"
            )
        else:
            points = [p for _, p in chunk]
            fut = client.submit(_remote_points, blob_future, digest, points, key=f"fjr-{k0}-{tag}")
        futures[fut] = chunk

    for i in range(0, len(todo), size):
        submit(todo[i : i + size])
    try:
        done = as_completed(list(futures), loop=client.loop)
        for fut in done:
            chunk = futures.pop(fut)
            try:
                items = fut.result()
                items = [items] if len(chunk) == 1 else items
            except Exception as exc:  # e.g. a worker that died, a result that cannot travel
                if len(chunk) > 1:  # again point by point: only the bad point fails
                    fut.release()
                    for one in chunk:
                        submit([one])
                        done.add(list(futures)[-1])
                    continue
                items = [("error", (type(exc).__name__, str(exc)), exc)]
            fut.release()
            for (key, p), item in zip(chunk, items, strict=True):
                take(key, p, *item)
    finally:
        if futures:
            client.cancel(list(futures), force=True)
        client.cancel([blob_future], force=True)
    return _workers_lost_since(client, started)
