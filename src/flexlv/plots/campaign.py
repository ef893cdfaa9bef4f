"""Figures of a Monte-Carlo campaign: outcome over pairs of dispersed factors, histograms
of the metrics, the attitude-error envelope of the stable runs, and the robustness levels;
and :class:`ForkedFigures`, figures drawn by a forked process while the command goes on
(the campaign's and ``analyze``'s)."""

from __future__ import annotations

import itertools
import multiprocessing
import os
import sys
from collections.abc import Callable, Sequence

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from flexlv.core.outputs import METRIC_NAMES
from flexlv.flight.outcome import Outcome
from flexlv.plots import axes_for, subplots_for, tight_layout

#: Columns of a runs table that are not dispersed factors: identity, outcome (every field
#: of :class:`~flexlv.flight.outcome.Outcome`), step and metrics.
NON_FACTORS = {"index", "seed", "status", "cause", "t_end_s", "substeps", *METRIC_NAMES,
               *Outcome._fields}


def factor_names(df: pd.DataFrame) -> list[str]:
    """The dispersed-factor columns of a runs table.

    Parameters
    ----------
    df : pandas.DataFrame
        Campaign runs table (``runs.csv``).
    """
    return [c for c in df.columns if c not in NON_FACTORS]


def plot_outcome_scatter(df: pd.DataFrame, title: str = "", max_pairs: int = 6,
                         *, fig: Figure | None = None) -> Figure:
    """Factor pairs of every run, stable runs in blue, diverged ones in red (the outcome
    as a function of the variation).

    Parameters
    ----------
    df : pandas.DataFrame
        Campaign runs table (``runs.csv``).
    title : str, optional
        Figure title (default empty: no title).
    max_pairs : int, optional
        Largest number of factor pairs plotted (default 6).
    fig : matplotlib.figure.Figure, optional
        Empty figure or subfigure to draw the grid of axes into (default: a new figure);
        it is the figure returned.
    """
    factors = factor_names(df)
    if not factors:  # nothing was dispersed: the outcome against the run index
        df = df.assign(run=df["index"]) if "index" in df else df.assign(run=range(len(df)))
        factors = ["run"]
    pairs = list(itertools.combinations(factors, 2))[:max_pairs] or [(factors[0], factors[0])]
    ncol = min(3, len(pairs))
    nrow = int(np.ceil(len(pairs) / ncol))
    fig, axes = subplots_for(fig, nrow, ncol, figsize=(4.2 * ncol, 3.8 * nrow), squeeze=False)
    ok = df["status"] == "ok"
    for ax, (a, b) in zip(axes.ravel(), pairs, strict=False):
        ax.scatter(df.loc[ok, a], df.loc[ok, b], s=8, c="C0", label="stable")
        ax.scatter(df.loc[~ok, a], df.loc[~ok, b], s=10, c="C3", marker="x", label="diverged")
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.grid(True, alpha=0.3)
    for ax in axes.ravel()[len(pairs):]:
        ax.set_visible(False)
    axes.ravel()[0].legend(loc="best", fontsize=8)
    fig.suptitle(title or f"Outcome of {len(df)} runs: {int(ok.sum())} stable, "
                 f"{int((~ok).sum())} diverged")
    tight_layout(fig)
    return fig


def plot_metric_histograms(df: pd.DataFrame, title: str = "",
                           *, fig: Figure | None = None) -> Figure:
    """Histograms of the per-run metrics (stable runs).

    Parameters
    ----------
    df : pandas.DataFrame
        Campaign runs table (``runs.csv``).
    title : str, optional
        Figure title (default empty: no title).
    fig : matplotlib.figure.Figure, optional
        Empty figure or subfigure to draw the grid of axes into (default: a new figure);
        it is the figure returned.
    """
    ok = df[df["status"] == "ok"]
    fig, axes = subplots_for(fig, 2, 4, figsize=(14, 6))
    for ax, name in zip(axes.ravel(), METRIC_NAMES, strict=True):
        # a campaign whose runs all raised has no metric columns
        values = ok[name].to_numpy(float) if name in ok else np.empty(0)
        values = values[np.isfinite(values)]
        if values.size:
            ax.hist(values, bins=30, color="C0")
        ax.set_xlabel(name)
        ax.grid(True, alpha=0.3)
    axes[0, 0].set_ylabel("runs")
    axes[1, 0].set_ylabel("runs")
    fig.suptitle(title or f"Metrics of the {len(ok)} stable runs")
    tight_layout(fig)
    return fig


def plot_error_envelope(times: np.ndarray, errors: np.ndarray, title: str = "",
                        *, fig: Figure | None = None) -> Figure:
    """Envelope (max |error| over runs) and median |error| of the attitude errors of the
    stable runs versus time.

    Parameters
    ----------
    times : ndarray (n,)
        [s]
    errors : ndarray (runs, n, 3)
        Measured attitude errors [deg] of each run (roll, pitch, yaw).
    title : str, optional
        Figure title (default empty: no title).
    fig : matplotlib.figure.Figure, optional
        Empty figure or subfigure to draw the grid of axes into (default: a new figure);
        it is the figure returned.
    """
    fig, axes = subplots_for(fig, 3, 1, figsize=(8, 7), sharex=True)
    mag = np.abs(errors)
    for j, axis in enumerate(("roll", "pitch", "yaw")):
        ax = axes[j]
        ax.fill_between(times, 0.0, mag[:, :, j].max(axis=0), color="C0", alpha=0.3,
                        label="envelope (max over runs)")
        ax.plot(times, np.median(mag[:, :, j], axis=0), color="C0", label="median")
        ax.set_ylabel(f"|{axis} error| [deg]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title or f"Attitude-error envelope of {errors.shape[0]} stable runs")
    tight_layout(fig)
    return fig


def plot_robustness_levels(levels_by_filter: dict[str, list[dict]], title: str = "",
                           *, ax: Axes | None = None) -> Figure:
    """Stable fraction of each level tried by the robustness search, per filter.

    Parameters
    ----------
    levels_by_filter : dict of str to list of dict
        The level records of each robustness search, by filter name.
    title : str, optional
        Figure title (default empty: no title).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into (default: a new figure); the figure returned is its figure.
    """
    fig, ax = axes_for(ax, figsize=(8, 4.5))
    for i, (name, levels) in enumerate(levels_by_filter.items()):
        x = np.array([lv["spread"] for lv in levels]) * 100.0
        y = np.array([lv["stable"] / lv["runs"] for lv in levels])
        order = np.argsort(x)
        ax.plot(x[order], y[order], "o-", color=f"C{i}", label=name)
    ax.set_xlabel("variation of modal frequencies and shapes [+- %]")
    ax.set_ylabel("stable fraction of the level")
    ax.set_ylim(-0.05, 1.05)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(title or "Robustness to modal uncertainty")
    tight_layout(fig)
    return fig


def plot_sensitivity(ranking: list[dict], title: str = "", *, measure: str = "ks_distance",
                     ax: Axes | None = None) -> Figure:
    """Horizontal bars of the factors' influence on failure, most influential on top.

    Parameters
    ----------
    ranking : list of dict
        :func:`flexlv.campaigns.sensitivity.failure_sensitivity` (or one metric's list of
        :func:`~flexlv.campaigns.sensitivity.metric_sensitivity` with
        ``measure="spearman"``).
    title : str, optional
        Figure title.
    measure : str, optional
        Key plotted ("ks_distance", or "spearman" as its magnitude).
    ax : matplotlib.axes.Axes, optional
        Axes to draw on (default: a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    f, a = axes_for(ax, (6.4, 4.2))
    names = [r["factor"] for r in ranking][::-1]
    vals = [abs(float(r[measure])) for r in ranking][::-1]
    signs = [float(r.get("spearman", 0.0)) for r in ranking][::-1]
    colors = ["tab:red" if s > 0 else "tab:blue" for s in signs]
    a.barh(names, vals, color=colors)
    a.set_xlabel("Kolmogorov-Smirnov distance, failing vs passing [-]"
                 if measure == "ks_distance" else f"|{measure}| [-]")
    a.set_xlim(0, max(1e-9, max(vals, default=0.0)) * 1.1)
    a.grid(True, axis="x", alpha=0.3)
    a.set_title(title or "Sensitivity of failure (red: larger value fails more)")
    return f


def plot_failure_boundary(df: pd.DataFrame, x: str, y: str, title: str = "", *,
                          stable: str = "status", max_points: int = 20000,
                          ax: Axes | None = None) -> Figure:
    """Passing and failing cases in the plane of two factors (the two most influential:
    the failure boundary), failing ones drawn on top.

    Parameters
    ----------
    df : pandas.DataFrame
        Runs or screen cases with the factor columns and ``stable`` ("ok" passes).
    x, y : str
        Factor columns on the axes.
    title : str, optional
        Figure title.
    stable : str, optional
        Status column.
    max_points : int, optional
        Passing cases drawn at most (an evenly spaced subset); every failing case is drawn.
    ax : matplotlib.axes.Axes, optional
        Axes to draw on (default: a new figure).

    Returns
    -------
    matplotlib.figure.Figure
    """
    f, a = axes_for(ax, (5.6, 4.8))
    ok = (df[stable] == "ok").to_numpy()
    good = df[ok]
    if len(good) > max_points:
        good = good.iloc[np.linspace(0, len(good) - 1, max_points).astype(int)]
    bad = df[~ok]
    a.scatter(good[x], good[y], s=3, c="tab:blue", alpha=0.35, label=f"pass ({int(ok.sum())})",
              rasterized=True)
    a.scatter(bad[x], bad[y], s=6, c="tab:red", alpha=0.8, label=f"fail ({int((~ok).sum())})",
              rasterized=True)
    a.set_xlabel(x)
    a.set_ylabel(y)
    a.legend(loc="upper right", fontsize=8)
    a.grid(True, alpha=0.3)
    a.set_title(title or "Failure boundary")
    return f


def plot_worst_case_search(values: Sequence[float], generation: Sequence[int],
                           monte_carlo_worst: float | None = None, title: str = "", *,
                           ax: Axes | None = None) -> Figure:
    """The worst-case search: each flight's badness in the order flown (>= 1: not ok) and
    the best so far; the line of the worst Monte-Carlo run of the same box when given.

    Parameters
    ----------
    values : sequence of float
        Badness of every evaluated flight, in order.
    generation : sequence of int
        CMA-ES generation of each.
    monte_carlo_worst : float, optional
        The worst badness among the Monte-Carlo runs of the same box.
    title : str, optional
        Figure title.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into (default: a new figure); the figure returned is its figure.
    """
    fig, ax = axes_for(ax, figsize=(8, 4.5))
    v = np.asarray(values, float)
    n = np.arange(1, v.size + 1)
    ax.scatter(n, v, c=np.asarray(generation), s=10, cmap="viridis",
               label="flights (colour: generation)")
    if v.size:
        ax.plot(n, np.maximum.accumulate(v), color="C3", label="worst so far")
    if monte_carlo_worst is not None:
        ax.axhline(monte_carlo_worst, color="C1", ls="--", label="worst Monte-Carlo run")
    ax.axhline(1.0, color="k", lw=0.8, ls=":", label="not ok above")
    ax.set_xlabel("nonlinear flight")
    ax.set_ylabel("badness [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    ax.set_title(title or "Worst-case search (CMA-ES)")
    tight_layout(fig)
    return fig


class ForkedFigures:
    """Figures drawn by a forked process while this one goes on (the simulate command's
    way, docs/decisions.md #89 and #91): ``draw`` runs in a child forked at construction,
    which inherits this process's memory (nothing is pickled) and exits without the
    interpreter's teardown; :meth:`finish` waits for it. Without fork or a second core, or
    when the child fails, :meth:`finish` draws here: the same figures either way (the
    same PNG bytes).

    Parameters
    ----------
    draw : callable
        Draws and saves the figures (no return value; nothing else that this process
        needs).
    """

    def __init__(self, draw: Callable[[], None]) -> None:
        self.draw = draw
        self.proc = None
        if sys.platform == "win32" or (os.cpu_count() or 1) < 2:
            return
        try:
            self.proc = multiprocessing.get_context("fork").Process(
                target=_draw_and_exit, args=(draw,), daemon=True)
            self.proc.start()
        except (OSError, ValueError):
            self.proc = None

    def finish(self) -> None:
        """Wait for the figures; draw them here if the child did not."""
        ok = False
        if self.proc is not None:
            self.proc.join()
            ok = self.proc.exitcode == 0
            self.proc = None
        if not ok:
            self.draw()


def _draw_and_exit(draw: Callable[[], None]) -> None:
    code = 1
    try:
        draw()
        code = 0
    except BaseException:  # noqa: BLE001 - the parent draws again and reports the error
        code = 1
    os._exit(code)  # no interpreter teardown in a forked child
