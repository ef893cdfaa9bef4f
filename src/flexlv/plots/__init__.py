"""Thin plotting functions (edge layer): they take result tables and return figures.

Every function draws into a new figure by default, or into the caller's: ``ax=`` (one
axes) or ``fig=`` (an empty figure or subfigure that receives the function's grid of
axes); it returns the figure drawn into. No backend is chosen here.
"""

from __future__ import annotations

from typing import Any

from matplotlib.axes import Axes
from matplotlib.figure import Figure, SubFigure


def axes_for(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    """The figure and axes a one-axes plot draws into: ``ax`` and its figure, or new ones.

    Parameters
    ----------
    ax : Axes or None
        The caller's axes, or None for a new figure.
    figsize : tuple of float
        Size of a new figure [in].
    """
    if ax is None:
        import matplotlib.pyplot as plt

        return plt.subplots(figsize=figsize)
    return ax.figure, ax


def subplots_for(fig: Figure | SubFigure | None, nrows: int, ncols: int = 1, *,
                 figsize: tuple[float, float], **kwargs: Any) -> tuple[Any, Any]:
    """The figure and grid of axes a multi-axes plot draws into: a grid added to ``fig``,
    or a new figure with it.

    Parameters
    ----------
    fig : Figure, SubFigure or None
        The caller's (empty) figure, or None for a new one.
    nrows, ncols : int
        Grid of axes.
    figsize : tuple of float
        Size of a new figure [in] (unused with ``fig``).
    **kwargs
        Passed to ``subplots`` (``sharex``, ``squeeze``...).
    """
    if fig is None:
        import matplotlib.pyplot as plt

        return plt.subplots(nrows, ncols, figsize=figsize, **kwargs)
    return fig, fig.subplots(nrows, ncols, **kwargs)


def tight_layout(fig: Figure | SubFigure) -> None:
    """Lay out a figure drawn into as ``fig.tight_layout()`` does, unless it is a
    subfigure (laid out by its parent) or already has a layout engine (the caller's
    constrained or tight layout applies when it is drawn).

    Parameters
    ----------
    fig : Figure or SubFigure
        The figure a plot function drew into.
    """
    if isinstance(fig, Figure) and fig.get_layout_engine() is None:
        fig.tight_layout()
