"""Plots of simulation results (matplotlib, file output; no display needed).

Each function draws one figure with a title, axis labels with units and a legend,
writes it atomically to a PNG and returns the path. Joints get one subplot each
(up to 7 in a column; more are wrapped), so estimates can be read against truth.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from fjr_pin.data.files import atomic_open


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


#: A line of more samples than 4 × this is drawn from the minimum and the maximum of each
#: of this many consecutive chunks of it (:func:`thin`): ~2 points per pixel of a 9-inch
#: figure at 110 dpi, the same picture as every sample.
THIN_BUCKETS = 1000


def thin(t, y, xlim=None, buckets: int = THIN_BUCKETS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) reduced to what a line plot of them shows: the samples inside ``xlim``
    (and one either side), and for more than 4 × ``buckets`` of them, the first and last
    sample and each chunk's minimum and maximum, in time order — so every peak, step and
    spike of the line stays where it was (a NaN, a gap in the line, is a minimum and is
    kept). Only the picture is thinned: the results and their files keep every sample.
    """
    t, y = np.asarray(t), np.asarray(y)
    if t.ndim != 1 or t.shape != y.shape or t.size < 3 or np.any(np.diff(t) < 0):
        return t, y  # not a line over a sorted axis (a parametric curve, a scatter)
    if xlim is not None:
        lo, hi = np.searchsorted(t, xlim[0]), np.searchsorted(t, xlim[1], side="right")
        t, y = t[max(lo - 1, 0) : hi + 1], y[max(lo - 1, 0) : hi + 1]
    n = t.size
    if n <= 4 * buckets:
        return t, y
    m = n // buckets  # samples per chunk (the last chunk takes the rest)
    body = y[: m * buckets].reshape(buckets, m)
    start = np.arange(buckets) * m
    keep = [[0, n - 1], start + body.argmin(axis=1), start + body.argmax(axis=1)]
    rest = y[m * buckets :]
    if rest.size:
        keep += [[m * buckets + int(rest.argmin()), m * buckets + int(rest.argmax())]]
    idx = np.unique(np.concatenate(keep))
    return t[idx], y[idx]


def _line(ax, t, y, *fmt, xlim=None, log=False, **kw):
    """``ax.plot`` (``ax.semilogy`` with ``log``) of the :func:`thin` of (t, y) — of
    every sample when the line has markers."""
    tt, yy = (t, y) if kw.get("marker") else thin(t, y, xlim)
    return (ax.semilogy if log else ax.plot)(tt, yy, *fmt, **kw)


def _grid(n: int, plt, title: str):
    cols = 1 if n <= 4 else 2
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(
        rows, cols, figsize=(9 if cols == 2 else 8, 1.9 * rows + 1.2), sharex=True, squeeze=False
    )
    fig.suptitle(title, fontsize=12, fontweight="bold")
    flat = axes.ravel()
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n], axes


def save_figure(fig, path, *, layout: bool = True, bottom: float = 0.0, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` as PNG atomically and close it (every saved figure).

    ``layout``: run ``tight_layout`` first (False when the caller laid it out), keeping
    ``bottom`` [in] free under the subplots (a shared legend).
    """
    import matplotlib.pyplot as plt

    path = Path(path)
    if layout:
        fig.tight_layout(rect=(0, bottom / fig.get_figheight(), 1, 1))
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi)
    plt.close(fig)
    return path


def _save(fig, path, plt, bottom: float = 0.0) -> Path:
    """Save as PNG; ``bottom`` [in] is kept free under the subplots (a shared legend)."""
    return save_figure(fig, path, bottom=bottom)


def _bottom_labels(axes_grid, label="time [s]"):
    """Label the lowest visible subplot of each column (and show its tick labels)."""
    for col in axes_grid.T:
        visible = [ax for ax in col if ax.get_visible() and ax.axison]  # not a legend slot
        if visible:
            visible[-1].set_xlabel(label)
            visible[-1].xaxis.set_tick_params(labelbottom=True)


def _fit_x(ax, xlim) -> None:
    """Limit the x axis to ``xlim`` and fit the y range to the lines visible there."""
    lo, hi = xlim
    ax.set_xlim(lo, hi)
    ys = []
    for line in ax.get_lines():
        x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
        if x.size == y.size and x.size > 2:
            sel = (x >= lo) & (x <= hi) & np.isfinite(y)
            if sel.any():
                ys.append(y[sel])
    if ys:
        _set_ylim(ax, np.concatenate(ys))


def _set_ylim(ax, y) -> None:
    """y range of the data without isolated spikes (0.1/99.9 percentiles), padded."""
    lo, hi = np.percentile(y, [0.1, 99.9]) if y.size > 500 else (y.min(), y.max())
    pad = 0.08 * (hi - lo) or 0.05 * max(abs(hi), 1e-12)
    ax.set_ylim(lo - pad, hi + pad)


def _names(result, n):
    names = list(result.meta.get("joint_names", [])) if hasattr(result, "meta") else []
    return names if len(names) == n else [f"joint {i + 1}" for i in range(n)]


def joint_errors(
    results: Mapping[str, object],
    q_des,
    path,
    *,
    title: str = "Joint position error",
    unit: str = "mrad",
    log: bool = False,
    xlim: tuple[float, float] | None = None,
    hlines: Mapping[str, float] | None = None,
) -> Path:
    """q − q_d per joint for one or several labelled runs.

    ``q_des`` is a constant (nv,) array or a callable t -> q_d (or (q_d, q̇_d)).
    ``log=True`` draws |q − q_d| on a log axis, which shows small steady errors
    next to a large transient. ``xlim`` limits the time axis [s]; ``hlines`` draws
    labelled horizontal reference levels (in rad, e.g. a tolerance or a bound),
    as ± levels on a linear axis.
    """
    plt = _plt()
    scale = 1e3 if unit == "mrad" else 1.0
    first = next(iter(results.values()))
    n = first.q.shape[1]
    fig, axes, grid = _grid(n, plt, title)
    for label, res in results.items():
        if callable(q_des):
            ref = [q_des(t) for t in res.t]
            qd = np.array([r[0] if isinstance(r, tuple) else r for r in ref])
        else:
            qd = np.broadcast_to(np.asarray(q_des, dtype=float), res.q.shape)
        err = (res.q - qd) * scale
        for i, ax in enumerate(axes):
            if log:
                y = np.maximum(np.abs(err[:, i]), 1e-9 * scale)
                _line(ax, res.t, y, xlim=xlim, log=True, label=label, lw=1.3)
            else:
                _line(ax, res.t, err[:, i], xlim=xlim, label=label, lw=1.3)
    for j, (label, level) in enumerate((hlines or {}).items()):
        for i, ax in enumerate(axes):
            kw = dict(color="0.25", ls=[":", "--", "-."][j % 3], lw=1.0)
            ax.axhline(level * scale, label=label if i == 0 else None, **kw)
            if not log:
                ax.axhline(-level * scale, **kw)
    for i, ax in enumerate(axes):
        if xlim is not None:
            ax.set_xlim(*xlim)
        if not log:
            ax.axhline(0.0, color="0.6", lw=0.8)
        ylabel = f"|q - q_d| {_names(first, n)[i]}" if log else _names(first, n)[i]
        ax.set_ylabel(f"{ylabel}\n[{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    _bottom_labels(grid)
    return _save(fig, path, plt)


def estimate_vs_truth(
    result,
    pairs: Sequence[tuple[str, str | None, str]],
    path,
    *,
    title: str,
    unit: str = "N·m",
    window: tuple[float, float] | None = None,
    xlim: tuple[float, float] | None = None,
    truth_label: str | None = None,
) -> Path:
    """Estimates against the truth they estimate, per joint.

    ``pairs`` lists (estimate signal, truth signal or None, label) from ``result``.
    ``window`` shades a time interval (e.g. a contact) [s]; ``xlim`` limits the
    time axis [s] (the y range then fits the visible part). ``truth_label`` names
    the truth curve in the legend (default "truth (<signal>)").
    """
    plt = _plt()
    est0 = result[pairs[0][0]]
    n = est0.shape[1]
    fig, axes, grid = _grid(n, plt, title)
    styles = ["-", "--", "-.", ":"]
    for j, (est_key, truth_key, label) in enumerate(pairs):
        est = result[est_key]
        for i, ax in enumerate(axes):
            if (
                truth_key is not None
                and j == 0
                or (truth_key is not None and truth_key != pairs[0][1])
            ):
                _line(
                    ax,
                    result.t,
                    result[truth_key][:, i],
                    xlim=xlim,
                    color="k",
                    lw=2.2,
                    alpha=0.35,
                    label=(truth_label or f"truth ({truth_key})") if i == 0 else None,
                )
            _line(ax, result.t, est[:, i], styles[j % 4], xlim=xlim, lw=1.2,
                  label=label if i == 0 else None)  # fmt: skip
    for i, ax in enumerate(axes):
        if window is not None:
            ax.axvspan(*window, color="tab:orange", alpha=0.12, lw=0)
        if xlim is not None:
            _fit_x(ax, xlim)
        ax.set_ylabel(f"{_names(result, n)[i]}\n[{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    _bottom_labels(grid)
    return _save(fig, path, plt)


def residuals(
    result,
    residual_key: str,
    path,
    *,
    thresholds=None,
    window: tuple[float, float] | None = None,
    truth_key: str | None = "tau_ext",
    detections: Sequence[float] = (),
    title: str = "Momentum residual",
    compare=None,
) -> Path:
    """Residual per joint with ± thresholds, the contact window and detection times;
    ``compare`` = (array (N, n), label) draws a second residual beside it (e.g. the
    residual without friction compensation)."""
    plt = _plt()
    r = result[residual_key]
    n = r.shape[1]
    fig, axes, grid = _grid(n, plt, title)
    thr = None if thresholds is None else np.broadcast_to(np.asarray(thresholds, float), (n,))
    for i, ax in enumerate(axes):
        if truth_key is not None and truth_key in result:
            _line(
                ax,
                result.t,
                result[truth_key][:, i],
                color="k",
                lw=2.2,
                alpha=0.35,
                label="true τ_ext" if i == 0 else None,
            )
        if compare is not None:
            _line(ax, result.t, np.asarray(compare[0])[:, i], color="tab:orange", lw=0.9,
                  alpha=0.8, label=compare[1] if i == 0 else None)  # fmt: skip
        _line(ax, result.t, r[:, i], color="tab:blue", lw=1.2,
              label="residual r" if i == 0 else None)  # fmt: skip
        if thr is not None:
            ax.axhline(
                thr[i], color="tab:red", ls="--", lw=0.9, label="threshold" if i == 0 else None
            )
            ax.axhline(-thr[i], color="tab:red", ls="--", lw=0.9)
        if window is not None:
            ax.axvspan(
                *window, color="tab:orange", alpha=0.12, lw=0, label="contact" if i == 0 else None
            )
        for td in detections:
            ax.axvline(
                td,
                color="tab:green",
                lw=1.0,
                label="detected" if i == 0 and td == detections[0] else None,
            )
        ax.set_ylabel(f"{_names(result, n)[i]}\n[N·m]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc="best")
    _bottom_labels(grid)
    return _save(fig, path, plt)


def series(
    curves: Sequence[tuple],
    path,
    *,
    title: str,
    xlabel: str,
    ylabel: str,
    logx: bool = False,
    logy: bool = False,
    markers: bool = False,
    legend_cols: int = 1,
    note: str | None = None,
) -> Path:
    """One axis with labelled (x, y, label) curves — Bode magnitudes, friction curves.

    A curve may carry a fourth element, a dict of matplotlib keyword arguments
    (e.g. ``{"color": "C0", "ls": "none", "marker": "o"}``). With ``markers=True``
    curves whose label starts with "measured" are drawn as markers only.
    ``note`` is a line of small text under the axis.
    """
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8.5, 5.0))
    fig.suptitle(title, fontsize=12, fontweight="bold")
    for curve in curves:
        x, y, label = curve[:3]
        kw = {"lw": 1.4, "ms": 4}
        if markers and label.startswith("measured"):
            kw.update(ls="none", marker="o")
        if len(curve) > 3 and curve[3]:
            kw.update(curve[3])
        _line(ax, x, y, label=label, **kw)
    if logx:
        ax.set_xscale("log")
    if logy:
        ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, ncol=legend_cols)
    if note:
        fig.text(0.01, 0.005, note, fontsize=7, color="0.3", ha="left", va="bottom")
    return _save(fig, path, plt)


def panels(
    items: Sequence[tuple[str, Sequence[tuple]]],
    path,
    *,
    title: str,
    xlabel: str = "time [s]",
    ylabel: str = "",
    xlim: tuple[float, float] | None = None,
    sharey: bool = False,
    logy: bool = False,
) -> Path:
    """Small multiples: one subplot per (panel title, curves), e.g. one per variant.

    Each curve is (x, y, label) or (x, y, label, matplotlib kwargs). ``xlim``
    limits every x axis (and fits each y range to what is visible).
    """
    plt = _plt()
    n = len(items)
    fig, axes, grid = _grid(n, plt, title)
    if sharey:
        for ax in axes[1:]:
            ax.sharey(axes[0])
    for ax, (name, curves) in zip(axes, items, strict=True):
        for curve in curves:
            x, y, label = curve[:3]
            kw = {"lw": 1.2}
            if len(curve) > 3 and curve[3]:
                kw.update(curve[3])
            _line(ax, x, y, xlim=xlim, label=label, **kw)
        if logy:
            ax.set_yscale("log")
        if xlim is not None and not logy and not sharey:
            _fit_x(ax, xlim)
        elif xlim is not None:
            ax.set_xlim(*xlim)
        ax.set_title(name, fontsize=9, loc="left")
        ax.set_ylabel(ylabel, fontsize=8)
        ax.grid(alpha=0.3)
    # the same curves in every panel (e.g. one per joint): one legend for all, outside
    # the plots, instead of one per panel that covers the curves
    labelled = [[str(c[2]) for c in curves if c[2] and not str(c[2]).startswith("_")]
                for _, curves in items]  # fmt: skip
    shared = n > 1 and labelled[0] and all(lab == labelled[0] for lab in labelled)
    bottom = 0.0
    if shared:
        handles, labels = axes[0].get_legend_handles_labels()
        spare = [ax for ax in grid.ravel()[n:]]
        if spare:  # an empty slot of the grid holds it
            spare[0].set_visible(True)
            spare[0].axis("off")
            spare[0].legend(handles, labels, loc="center", ncol=2, fontsize=8, frameon=False)
        else:
            ncol = min(len(labels), 4)
            bottom = 0.22 * int(np.ceil(len(labels) / ncol)) + 0.15
            fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=8, frameon=False)
    else:
        for ax, lab in zip(axes, labelled, strict=True):
            if lab:
                ax.legend(fontsize=7, loc="best")
    if sharey and xlim is not None and not logy:
        lo, hi = xlim
        ys = []
        for ax in axes:
            for line in ax.get_lines():
                x, y = np.asarray(line.get_xdata(), float), np.asarray(line.get_ydata(), float)
                sel = (x >= lo) & (x <= hi) & np.isfinite(y)
                if x.size == y.size and sel.any():
                    ys.append(y[sel])
        if ys:
            _set_ylim(axes[0], np.concatenate(ys))
    _bottom_labels(grid, xlabel)
    return _save(fig, path, plt, bottom)
