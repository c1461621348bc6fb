"""A long line is drawn from what it shows (fjr_pin.viz.plots.thin), the same picture.

A 20 s run at 1 ms has 20,001 samples per signal; a 9-inch figure at 110 dpi has ~1,000
pixel columns. ``thin`` keeps each of 1,000 chunks' minimum and maximum (and the ends),
so every peak and spike stays; checked here sample by sample and on the rendered PNG.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fjr_pin.viz.plots import THIN_BUCKETS, thin


def _signal(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 20.0, n)
    y = np.sin(3 * t) * np.exp(-0.1 * t) + 0.05 * rng.standard_normal(n)
    y[n // 3] = 7.0  # a one-sample spike
    y[2 * n // 3] = -5.0
    return t, y


def test_a_short_line_is_drawn_from_every_sample():
    t, y = _signal(4 * THIN_BUCKETS)
    tt, yy = thin(t, y)
    np.testing.assert_array_equal(tt, t)
    np.testing.assert_array_equal(yy, y)


@settings(max_examples=40, deadline=None)
@given(n=st.integers(4 * THIN_BUCKETS + 1, 60_000), seed=st.integers(0, 2**16))
def test_every_chunks_extremes_and_the_ends_are_kept_in_order(n, seed):
    t, y = _signal(n, seed)
    tt, yy = thin(t, y)
    assert tt.size <= 2 * THIN_BUCKETS + 4 < n
    assert np.all(np.diff(tt) > 0)  # a subsequence, in time order
    assert tt[0] == t[0] and tt[-1] == t[-1]
    idx = np.searchsorted(t, tt)
    np.testing.assert_array_equal(t[idx], tt)
    np.testing.assert_array_equal(y[idx], yy)  # samples, not interpolations
    m = n // THIN_BUCKETS
    for a in range(0, m * THIN_BUCKETS, m):
        inside = (idx >= a) & (idx < a + m)
        assert yy[inside].max() == y[a : a + m].max()
        assert yy[inside].min() == y[a : a + m].min()
    assert yy.max() == 7.0 and yy.min() == -5.0  # the spikes


def test_a_gap_stays_a_gap_and_a_window_keeps_its_samples():
    t, y = _signal(20_001)
    y[5000] = np.nan
    tt, yy = thin(t, y)
    assert np.isnan(yy).sum() == 1 and tt[np.isnan(yy)][0] == t[5000]
    tw, yw = thin(t, y, xlim=(0.0, 1.5))
    inside = (t >= 0.0) & (t <= 1.5)
    assert tw.size == inside.sum() + 1  # every sample of the window, one after it
    np.testing.assert_array_equal(yw[:-1], y[inside])


def test_a_parametric_curve_is_not_thinned():
    v = np.sin(np.linspace(0, 20, 30_000))  # a velocity sweep back and forth
    tt, yy = thin(v, np.tanh(v))
    assert tt is v or np.array_equal(tt, v)


@pytest.mark.parametrize("alpha", [1.0, 0.35])
def test_the_png_is_the_same_picture(tmp_path, alpha):
    """The same figure drawn from every sample and from the thinned line: no pixel
    differs by more than a few grey levels of anti-aliasing, almost all are equal."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    t, y = _signal(20_001)

    def png(x, z):
        fig, ax = plt.subplots(figsize=(8, 3.1))
        ax.plot(x, z, lw=1.3, alpha=alpha)
        ax.set_xlim(t[0], t[-1])
        ax.set_ylim(-6, 8)
        fig.canvas.draw()
        img = np.asarray(fig.canvas.buffer_rgba(), dtype=float)[..., :3]
        plt.close(fig)
        return img

    full, thinned = png(t, y), png(*thin(t, y))
    diff = np.abs(full - thinned).max(axis=2)
    assert np.mean(diff > 40) < 0.002, np.mean(diff > 40)
