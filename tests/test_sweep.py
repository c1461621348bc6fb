"""fjr_pin.studies.sweep / grid / cluster: a grid of settings on Dask, streamed to a Parquet store.

The reference for every parallel sweep is the same function called in a plain loop
in this process; a real gain sweep of a flexible-joint run must give the same
numbers from Dask workers as from the serial loop (the runs are deterministic), and a
store resumed after a partial sweep must end with the table an uninterrupted sweep
gives.
"""

from __future__ import annotations

import os

import numpy as np
import pandas as pd
import pytest

import fjr_pin as fp
from fjr_pin import DivergenceError, ParameterError, PointError, SweepError


@pytest.fixture(scope="module")
def two_workers():
    """One LocalCluster of 2 worker processes for this module's Dask tests."""
    with fp.cluster(workers=2) as client:
        yield client


def test_grid_is_the_cartesian_product_last_axis_fastest():
    pts = fp.grid(kp=[1.0, 2.0], kd=[0.1, 0.2, 0.3])
    assert len(pts) == 6
    assert pts[0] == {"kp": 1.0, "kd": 0.1} and pts[2] == {"kp": 1.0, "kd": 0.3}
    assert pts[3] == {"kp": 2.0, "kd": 0.1}


@pytest.mark.parametrize(
    "axes, match",
    [({}, "at least one"), ({"kp": []}, "empty"), ({"kp": 3.0}, "list of values"),
     ({"kp": "abc"}, "list of values")],
)  # fmt: skip
def test_grid_refuses_bad_axes(axes, match):
    with pytest.raises(ParameterError, match=match):
        fp.grid(**axes)


@pytest.mark.slow
def test_dask_sweep_equals_the_serial_loop_on_a_gain_sweep(pendulum, two_workers):
    """MotorPD gains on the flexible pendulum: a closure over the plant, cloudpickled to
    2 Dask worker processes, gives bit-identical final states to the loop here."""
    plant = fp.FlexibleJointPlant(pendulum, fp.FlexibleJoints(500.0, 0.05))

    def final_q(kp, kd):
        r = fp.simulate(plant, fp.MotorPD(kp, kd, [0.3]), 0.3, 1e-3)
        return r.q[-1].copy()

    points = fp.grid(kp=[5.0, 10.0, 20.0], kd=[0.5, 1.0])
    serial = [final_q(**p) for p in points]
    table = fp.sweep(final_q, points, progress=False)
    assert isinstance(table, pd.DataFrame) and len(table) == len(points)
    assert table[["kp", "kd"]].to_dict("records") == points  # grid order
    assert (table["status"] == "ok").all() and table.attrs["computed"] == len(points)
    for a, b in zip(serial, table["result"], strict=True):
        np.testing.assert_array_equal(a, b)
    # the runs differ from each other: the order of the results matters
    assert len({float(x[0]) for x in serial}) == len(points)


def _fails_at_two(a):
    if a == 2:
        raise DivergenceError("diverged at t = 0.1 s", time=0.1, signal="dq")
    return {"y": a * 10.0}


@pytest.mark.parametrize("where", ["here", "dask"])
def test_a_failing_point_is_recorded_or_raised_with_its_setting(where, request):
    kw = {"workers": 1} if where == "here" else {}
    if where == "dask":
        request.getfixturevalue("two_workers")
    out = fp.sweep(_fails_at_two, fp.grid(a=[1, 2, 3]), errors="record", progress=False, **kw)
    assert out["y"].iloc[0] == 10.0 and out["y"].iloc[2] == 30.0
    assert out["status"].tolist() == ["ok", "error", "ok"]
    assert out["error_type"].iloc[1] == "DivergenceError"
    [err] = out.attrs["errors"]
    assert isinstance(err, PointError) and err.point == {"a": 2}
    assert "diverged at t = 0.1 s" in str(err)
    with pytest.raises(SweepError, match=r"\{'a': 2\}.*DivergenceError") as info:
        fp.sweep(_fails_at_two, fp.grid(a=[1, 2, 3]), progress=False, **kw)
    assert info.value.point == {"a": 2}
    assert isinstance(info.value.__cause__, DivergenceError)
    assert info.value.__cause__.time == 0.1  # the error survived the trip back intact


@pytest.mark.slow
def test_a_diverging_simulation_is_a_recorded_row_of_the_store(pendulum, tmp_path):
    """A gain the loop cannot stand raises DivergenceError in fp.simulate; in a stored
    sweep it is one row with its type and message, and the other points are there."""
    plant = fp.FlexibleJointPlant(pendulum, fp.FlexibleJoints(500.0, 0.05))

    def final(kp):
        r = fp.simulate(plant, fp.MotorPD(kp, 0.0, [0.3]), 0.3, 1e-3, max_velocity=50.0)
        return {"q_end": float(r.q[-1, 0])}

    table = fp.sweep(final, fp.grid(kp=[5.0, 1e6]), workers=1, store=tmp_path / "s",
                     errors="record", progress=False)  # fmt: skip
    assert table["status"].tolist() == ["ok", "error"]
    assert table["error_type"].iloc[1] == "DivergenceError"
    assert np.isfinite(table["q_end"].iloc[0])
    stored = fp.read_store(tmp_path / "s")  # the error row first: the metric column stays
    again = fp.sweep(final, fp.grid(kp=[1e6, 5.0]), workers=1, store=tmp_path / "t",
                     errors="record", progress=False)  # fmt: skip
    assert len(stored) == 2 and again["q_end"].iloc[1] == table["q_end"].iloc[0]


def _square(x):
    return {"x2": x * x, "vec": [x, -x]}


def test_resume_computes_only_the_missing_points_and_ends_with_the_same_table(tmp_path):
    store = tmp_path / "store"
    whole = fp.sweep(_square, fp.grid(x=[1.0, 2.0, 3.0, 4.0]), workers=1, progress=False)
    first = fp.sweep(_square, fp.grid(x=[1.0, 3.0]), workers=1, store=store, progress=False)
    assert first.attrs["computed"] == 2
    with pytest.raises(ParameterError, match="already holds 2 rows.*resume=True"):
        fp.sweep(_square, fp.grid(x=[1.0, 2.0]), workers=1, store=store, progress=False)
    again = fp.sweep(_square, fp.grid(x=[1.0, 2.0, 3.0, 4.0]), workers=1, store=store,
                     resume=True, progress=False)  # fmt: skip
    assert again.attrs["computed"] == 2 and again.attrs["reused"] == 2
    assert again["x"].tolist() == [1.0, 2.0, 3.0, 4.0]
    assert again["x2"].tolist() == whole["x2"].tolist() == [1.0, 4.0, 9.0, 16.0]
    assert [list(v) for v in again["vec"]] == [list(v) for v in whole["vec"]]
    assert again["key"].tolist() == [fp.point_key({"x": x}) for x in (1.0, 2.0, 3.0, 4.0)]
    # every batch landed whole: no temporary file is left, each is a Parquet file
    assert not list(store.glob(".*tmp")) and len(list(store.glob("part-*.parquet"))) >= 2


def test_a_different_version_is_not_resumed_from(tmp_path):
    store = tmp_path / "v"
    fp.sweep(_square, fp.grid(x=[1.0]), workers=1, store=store, progress=False, version="a")
    t = fp.sweep(_square, fp.grid(x=[1.0]), workers=1, store=store, resume=True,
                 progress=False, version="b")  # fmt: skip
    assert t.attrs["computed"] == 1 and t.attrs["reused"] == 0


def test_sweep_input_checks(tmp_path):
    with pytest.raises(ParameterError, match="callable"):
        fp.sweep(3, [{"a": 1}])
    with pytest.raises(ParameterError, match="workers"):
        fp.sweep(abs, [{"x": 1}], workers=0)
    with pytest.raises(ParameterError, match="errors"):
        fp.sweep(abs, [{"x": 1}], errors="ignore")
    with pytest.raises(ParameterError, match="resume=True needs store"):
        fp.sweep(abs, [{"x": 1}], resume=True)
    with pytest.raises(ParameterError, match="reserved"):
        fp.sweep(abs, [{"status": 1}])
    with pytest.raises(ParameterError, match="scheduler address"):
        fp.sweep(abs, [{"x": 1}, {"x": 2}], scheduler="localhost", progress=False)
    (tmp_path / "f").write_text("")
    with pytest.raises(ParameterError, match="must be a folder"):
        fp.sweep(abs, [{"x": 1}], store=tmp_path / "f")
    assert len(fp.sweep(abs, [], workers=2)) == 0


def test_workers_start_without_distributeds_malloc_trim_threshold(two_workers):
    """fp.cluster's workers keep glibc's adaptive mmap threshold: distributed's default
    MALLOC_TRIM_THRESHOLD_=65536 made every array over 64 KiB a fresh zero-filled mapping
    (a campaign run 37 instead of 27 ms of CPU); its one-thread BLAS/OpenMP settings stay,
    and a threshold a user configured is kept."""
    import dask

    from fjr_pin.studies.cluster import DISTRIBUTED_TRIM_DEFAULT, worker_environ

    env = two_workers.run(
        lambda: {k: os.environ.get(k) for k in ("MALLOC_TRIM_THRESHOLD_", "OMP_NUM_THREADS")}
    )
    assert len(env) == 2
    expected = os.environ.get("MALLOC_TRIM_THRESHOLD_")  # inherited from here, if set
    for got in env.values():
        assert got["MALLOC_TRIM_THRESHOLD_"] == expected != str(DISTRIBUTED_TRIM_DEFAULT)
        assert got["OMP_NUM_THREADS"] == "1"
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": 4096}):
        assert worker_environ()["MALLOC_TRIM_THRESHOLD_"] == 4096


def test_points_travel_in_chunks_and_a_bad_point_fails_alone(two_workers):
    """A sweep's points go to the workers in chunks (fewer tasks for the scheduler); a
    chunk whose result cannot come back is run again point by point, so only the point
    whose result cannot travel is an error row, its chunk-mates are computed."""
    from fjr_pin.studies import sweep as S

    points = fp.grid(x=[float(i) for i in range(40)])
    assert S._chunk_size(len(points), 2) > 1

    def fn(x):
        class Stuck:  # a result that cannot be sent back
            def __reduce__(self):
                raise TypeError("this result cannot travel")

        return {"y": x * x, "extra": Stuck() if x == 7.0 else 0.0}

    table = fp.sweep(fn, points, progress=False, errors="record")
    bad = table["x"] == 7.0
    assert (table.loc[bad, "status"] == "error").all() and bad.sum() == 1
    assert (table.loc[~bad, "status"] == "ok").all()
    np.testing.assert_array_equal(table.loc[~bad, "y"], table.loc[~bad, "x"] ** 2)
