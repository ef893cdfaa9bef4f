"""Figures of the loop analysis: step and loop-shape comparisons of the bending filters (the
paper's figures "Step response comparison" and "Frequency response comparison"), the
Nichols chart, margins along the trajectory, and the nominal flights of both filters."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from flexlv.control.loop_analysis import LoopAnalysis
from flexlv.control.margins import frequency_grid, loop_response
from flexlv.plots import axes_for, subplots_for, tight_layout

if TYPE_CHECKING:
    from flexlv.studies.time_margins import TimeDomainMargins


def _label(a: LoopAnalysis) -> str:
    return a.controller.bending_filter.name


def _loop_response(a: LoopAnalysis, w: np.ndarray) -> np.ndarray:
    return loop_response(a.loop_flexible, w)


def plot_step_comparison(analyses: Sequence[LoopAnalysis], title: str = "",
                         *, ax: Axes | None = None) -> Figure:
    """Unit attitude-step responses of the closed flexible loop, one line per filter.

    Parameters
    ----------
    analyses : sequence of LoopAnalysis
        Loop analyses to compare, one per filter.
    title : str, optional
        Figure title (default empty: no title).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into (default: a new figure); the figure returned is its figure.
    """
    fig, ax = axes_for(ax, figsize=(8, 4.5))
    for a in analyses:
        stable = "" if a.flexible.closed_loop_stable else " (unstable)"
        ax.plot(a.step_t_s, a.step_flexible, label=_label(a) + stable)
    ax.axhline(1.0, color="k", lw=0.6, ls=":")
    ax.set_ylim(-0.5, 2.0)  # an unstable loop leaves the frame instead of hiding the others
    ax.set_xlabel("time [s]")
    ax.set_ylabel("pitch attitude [rad per rad of reference]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    t = analyses[0].design_point_t_s if analyses else 0.0
    ax.set_title(title or f"Step response of the attitude loop at the design point t = {t:g} s")
    tight_layout(fig)
    return fig


def plot_loop_bode_comparison(analyses: Sequence[LoopAnalysis], title: str = "",
                              *, fig: Figure | None = None) -> Figure:
    """Bode diagram of the flexible loop L(j w) broken at the actuator, one line per
    filter; the phase is shown wrapped to (-360, 0] so that the -180 deg crossings read
    directly.

    Parameters
    ----------
    analyses : sequence of LoopAnalysis
        Loop analyses to compare, one per filter.
    title : str, optional
        Figure title (default empty: no title).
    fig : matplotlib.figure.Figure, optional
        Empty figure or subfigure to draw the grid of axes into (default: a new figure);
        it is the figure returned.
    """
    fig, (ax1, ax2) = subplots_for(fig, 2, 1, figsize=(8, 6.5), sharex=True)
    for a in analyses:
        w = frequency_grid(a.loop_flexible, 1e-2, 1e3, n=6000)
        h = _loop_response(a, w)
        ax1.semilogx(w, 20 * np.log10(np.abs(h)), label=_label(a))
        ax2.semilogx(w, np.mod(np.degrees(np.angle(h)), -360.0), ".", ms=1.0, label=_label(a))
    ax1.axhline(0.0, color="k", lw=0.6)
    ax2.axhline(-180.0, color="k", lw=0.6)
    ax1.set_ylabel("|L| [dB]")
    ax2.set_ylabel("phase of L [deg]")
    ax2.set_xlabel("frequency [rad/s]")
    for ax in (ax1, ax2):
        ax.grid(True, which="both", alpha=0.3)
    ax1.legend(loc="best")
    t = analyses[0].design_point_t_s if analyses else 0.0
    fig.suptitle(title or f"Loop shape at the design point t = {t:g} s (broken at the actuator)")
    tight_layout(fig)
    return fig


def plot_nichols(analyses: Sequence[LoopAnalysis], title: str = "",
                 *, ax: Axes | None = None) -> Figure:
    """Nichols chart (gain vs phase of L) of the flexible loop, one line per filter, with
    the critical point (-180 deg, 0 dB).

    Parameters
    ----------
    analyses : sequence of LoopAnalysis
        Loop analyses to compare, one per filter.
    title : str, optional
        Figure title (default empty: no title).
    ax : matplotlib.axes.Axes, optional
        Axes to draw into (default: a new figure); the figure returned is its figure.
    """
    fig, ax = axes_for(ax, figsize=(7, 6))
    for a in analyses:
        w = frequency_grid(a.loop_flexible, 1e-2, 1e3, n=6000)
        h = _loop_response(a, w)
        phase = np.degrees(np.unwrap(np.angle(h)))
        phase -= 360.0 * np.round((phase[0] + 180.0) / 360.0)  # start within one turn
        ax.plot(phase, 20 * np.log10(np.abs(h)), label=_label(a))
    lo, hi = ax.get_xlim()
    for k in range(int(np.floor((lo + 180.0) / 360.0)), int(np.ceil((hi + 180.0) / 360.0)) + 1):
        ax.plot([-180.0 + 360.0 * k], [0.0], "r+", ms=14, mew=2)  # critical points
    ax.set_xlabel("phase of L [deg] (critical points at -180 + k 360)")
    ax.set_ylabel("|L| [dB]")
    ax.set_ylim(-60, 60)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    ax.set_title(title or "Nichols chart of the flexible pitch loop")
    tight_layout(fig)
    return fig


def plot_margins_along_trajectory(analyses: Sequence[LoopAnalysis], title: str = "",
                                  *, fig: Figure | None = None) -> Figure:
    """Gain increase and reduction margins, phase margin, disk margin and closed-loop
    stability versus flight time, in the readable convention (positive numbers; docs/
    theory.md "Margin conventions").

    Parameters
    ----------
    analyses : sequence of LoopAnalysis
        Loop analyses to compare, one per filter.
    title : str, optional
        Figure title (default empty: no title).
    fig : matplotlib.figure.Figure, optional
        Empty figure or subfigure to draw the grid of axes into (default: a new figure);
        it is the figure returned.
    """
    fig, axes = subplots_for(fig, 4, 1, figsize=(8, 9), sharex=True)
    for k, a in enumerate(analyses):
        df = a.to_pandas()
        c = f"C{k}"
        axes[0].plot(df["t_s"], df["gain_increase_margin_db"].astype(float), color=c,
                     label=f"{_label(a)}: increase")
        axes[0].plot(df["t_s"], df["gain_reduction_margin_db"].astype(float), "--", color=c,
                     label=f"{_label(a)}: reduction")
        axes[1].plot(df["t_s"], df["phase_margin_abs_deg"].astype(float), color=c,
                     label=_label(a))
        axes[2].plot(df["t_s"], df["disk_margin_alpha"].astype(float), color=c,
                     label=_label(a))
        axes[3].step(df["t_s"], df["closed_loop_stable"].astype(int), where="mid", color=c,
                     label=_label(a))
    axes[0].set_ylabel("gain margins [dB]")
    axes[1].set_ylabel("phase margin [deg]")
    axes[2].set_ylabel("disk margin alpha [-]")
    axes[3].set_ylabel("stable (1) / unstable (0)")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axis = analyses[0].axis if analyses else "pitch"
    fig.suptitle(title or f"Flexible {axis} loop along the trajectory")
    tight_layout(fig)
    return fig


def plot_nominal_flights(flights: dict[str, pd.DataFrame], title: str = "",
                         *, fig: Figure | None = None) -> Figure:
    """Pitch/yaw attitude errors and virtual commands of several nonlinear flights (the
    paper's nominal-performance comparison of the two filters).

    Parameters
    ----------
    flights : dict of str to pandas.DataFrame
        Flight time histories by filter name.
    title : str, optional
        Figure title (default empty: no title).
    fig : matplotlib.figure.Figure, optional
        Empty figure or subfigure to draw the grid of axes into (default: a new figure);
        it is the figure returned.
    """
    fig, axes = subplots_for(fig, 2, 2, figsize=(10, 6.5), sharex=True)
    for name, df in flights.items():
        t = df["time_s"]
        axes[0, 0].plot(t, df["pitch_error_deg"], label=name)
        axes[0, 1].plot(t, df["yaw_error_deg"], label=name)
        axes[1, 0].plot(t, df["delta_e_cmd_deg"], label=name)
        axes[1, 1].plot(t, df["delta_r_cmd_deg"], label=name)
    for ax, lab in zip(axes.ravel(), ("pitch error [deg]", "yaw error [deg]",
                                       "delta_E command [deg]", "delta_R command [deg]"),
                       strict=True):
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    axes[0, 0].legend(loc="best")
    fig.suptitle(title or "Nominal flights with wind: attitude errors and commands")
    tight_layout(fig)
    return fig


def plot_time_domain_margins(res: TimeDomainMargins, title: str = "", *,
                             fig: Figure | None = None) -> Figure:
    """Time-domain margins (the bracket where the nonlinear flight stops being ok) beside
    the flight loop's frequency-domain margins, per axis: gain increase and reduction [dB]
    and the delay margin [ms].

    Parameters
    ----------
    res : TimeDomainMargins
        :func:`flexlv.studies.time_margins.time_domain_margins`.
    title : str, optional
        Figure title (default: vehicle, filter and window).
    fig : matplotlib.figure.Figure, optional
        Empty figure or subfigure to draw the grid of axes into (default: a new figure);
        it is the figure returned.
    """
    fig, axes = subplots_for(fig, 1, 3, figsize=(11, 3.8))
    df = res.to_pandas()
    panels = (("gain_increase", "gain increase [dB]", 1.0),
              ("gain_reduction", "gain reduction [dB]", 1.0), ("delay", "delay [ms]", 1e3))
    names = [a.axis for a in res.axes]
    x = np.arange(len(names))
    for ax, (margin, label, scale) in zip(axes, panels, strict=True):
        rows = df[df["margin"] == margin].set_index("axis").reindex(names)
        ok = rows["time_domain_ok"].astype(float) * scale
        bad = rows["time_domain_not_ok"].astype(float).fillna(rows["time_domain_ok"]) * scale
        fd = rows["frequency_domain"].astype(float) * scale
        ax.bar(x - 0.2, ok, width=0.4, color="C0", label="time domain (nonlinear flight)")
        ax.errorbar(x - 0.2, ok, yerr=[np.zeros(len(x)), bad - ok], fmt="none", color="k")
        ax.bar(x + 0.2, fd, width=0.4, color="C1", label="frequency domain (flight loop)")
        ax.set_xticks(x, names)
        ax.set_ylabel(label)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(loc="lower center", fontsize="small")
    window = ("whole flight" if res.window_s is None else
              f"gain probe in {res.window_s[0]:g}-{res.window_s[1]:g} s")
    fig.suptitle(title or f"{res.vehicle}, {res.bending_filter}: time- and frequency-domain "
                 f"margins ({window}; delay over the whole flight)")
    tight_layout(fig)
    return fig
