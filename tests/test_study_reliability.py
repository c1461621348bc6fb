"""Long studies survive what happens to long studies: a Dask worker killed mid-sweep,
the whole process killed mid-write, a store from another campaign given to --resume.

The reference is the function itself: each stored row must hold fn(point) and each
point must be stored exactly once (counted over every batch file, not after the
de-duplication read_store does).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading
import time

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

import fjr_pin as fp
from fjr_pin import ParameterError


def _rows_per_key(store) -> pd.Series:
    """How many rows each key has over every batch of the store (duplicates kept)."""
    files = sorted(store.glob("part-*.parquet"))
    keys = pd.concat([pq.read_table(f, columns=["key"]).to_pandas() for f in files])
    return keys["key"].value_counts()


@pytest.mark.slow
def test_a_killed_worker_loses_no_run_and_the_sweep_says_so(tmp_path):
    def slow_square(x):
        time.sleep(0.25)
        return {"y": x * x, "pid": os.getpid()}

    points = fp.grid(x=[float(i) for i in range(24)])
    store = tmp_path / "store"
    with fp.cluster(workers=2) as client:
        pids = list(client.run(os.getpid).values())
        assert len(pids) == 2 and os.getpid() not in pids

        def kill_one():  # mid-sweep: once the first batch is stored, before the last
            for _ in range(600):
                if list(store.glob("part-*.parquet")):
                    break
                time.sleep(0.05)
            os.kill(pids[0], signal.SIGKILL)

        killer = threading.Thread(target=kill_one)
        killer.start()
        table = fp.sweep(slow_square, points, store=store, progress=False, errors="record")
        killer.join()
    assert table.attrs["workers_lost"] == 1
    assert (table["status"] == "ok").all(), table[table.status != "ok"]
    np.testing.assert_array_equal(table["y"], [p["x"] ** 2 for p in points])
    counts = _rows_per_key(store)
    assert len(counts) == len(points) and (counts == 1).all()


_KILLED_SWEEP = textwrap.dedent(
    """
    import sys
    import numpy as np
    import fjr_pin as fp
    from fjr_pin.studies import sweep as S

    S.FLUSH_INTERVAL_S = 0.0  # a batch per point: many writes to be killed in

    def big(x):
        return {"y": np.full(20000, x * x)}

    fp.sweep(big, fp.grid(x=[float(i) for i in range(int(sys.argv[2]))]), workers=1,
             store=sys.argv[1], resume=True, progress=False)
    """
)


@pytest.mark.slow
def test_a_process_killed_mid_write_resumes_without_a_corrupt_batch(tmp_path):
    """SIGKILL at seeded random moments while batches of 160 kB are written (one per point): every
    read-back batch is whole, a finished point is never lost, --resume completes it."""
    script = tmp_path / "sweep_job.py"
    script.write_text(_KILLED_SWEEP)
    store, n = tmp_path / "store", 400  # enough that three kills cannot miss the sweep
    rng = np.random.default_rng(2026)
    kept = set()
    for delay in rng.uniform(0.0, 0.3, 3):  # after the first new batch, mid-sweep
        before = set(store.glob("part-*.parquet"))
        proc = subprocess.Popen([sys.executable, str(script), str(store), str(n)])
        for _ in range(1200):  # the imports take a while on a loaded machine
            if set(store.glob("part-*.parquet")) - before or proc.poll() is not None:
                break
            time.sleep(0.05)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        table = fp.read_store(store)  # never a half batch: this reads every file whole
        for f in store.glob("part-*.parquet"):
            pq.read_metadata(f)
        got = set(table["key"])
        assert kept <= got, "a finished point was lost"
        assert all(np.all(np.asarray(y) == y[0]) for y in table["y"])
        kept = got
    assert 0 < len(kept) < n, "the kills should land mid-sweep"
    done = subprocess.run([sys.executable, str(script), str(store), str(n)], timeout=120)
    assert done.returncode == 0
    table = fp.read_store(store)
    assert len(table) == n and (table["status"] == "ok").all()
    assert sorted(float(np.asarray(y)[0]) for y in table["y"]) == [i * i for i in range(n)]
    counts = _rows_per_key(store)
    assert (counts == 1).all()  # nothing computed twice: resume ran only the missing ones


def test_an_unreadable_batch_is_set_aside_and_its_points_rerun(tmp_path):
    store = tmp_path / "s"
    fp.sweep(lambda x: {"y": x + 1}, fp.grid(x=[1.0, 2.0]), workers=1, store=store,
             progress=False)  # fmt: skip
    [part] = store.glob("part-*.parquet")
    part.write_bytes(part.read_bytes()[:50])  # damaged outside the sweep (a bad copy)
    with pytest.warns(UserWarning, match="unreadable batch"):
        t = fp.sweep(lambda x: {"y": x + 1}, fp.grid(x=[1.0, 2.0]), workers=1, store=store,
                     resume=True, progress=False)  # fmt: skip
    assert t.attrs["computed"] == 2 and list(t["y"]) == [2.0, 3.0]
    assert list(store.glob(".corrupt-part-*"))


def test_resume_refuses_a_store_of_another_campaign(tmp_path):
    """The folder's campaign.json (or an older folder's summary.json) names the
    campaign that wrote the store; --resume with other settings or another seed is
    refused before any run, with what differs; more runs of the same one are fine."""
    import json

    import sims.campaigns as C

    out = tmp_path / "c"
    kw = dict(robot="planar_2r", t_final=0.1, workers=1, progress=False, plots=False)
    C._claim_folder(out, C.CampaignConfig(robot="planar_2r", t_final=0.1), 2, resume=False)
    assert json.loads((out / "campaign.json").read_text())["seed"] == 2
    with pytest.raises(ParameterError, match=r"refused.*t_final 0\.1 there, 0\.2 now.*Fix"):
        C.campaign("collision", runs=5, seed=2, out=out, resume=True, **{**kw, "t_final": 0.2})
    with pytest.raises(ParameterError, match=r"seed 2 there, seed 3 now"):
        C.campaign("collision", runs=5, seed=3, out=out, resume=True, **kw)
    C._claim_folder(out, C.CampaignConfig(robot="planar_2r", t_final=0.1), 2, resume=True)
    # an older folder: only its summary.json says what it was
    (out / "campaign.json").unlink()
    (out / "summary.json").write_text(json.dumps({"seed": 2, "settings": {"noise": 0.5}}))
    with pytest.raises(ParameterError, match=r"noise 0\.5 there, 1\.0 now"):
        C.campaign("collision", runs=5, seed=2, out=out, resume=True, **kw)
