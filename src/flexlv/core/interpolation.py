"""Table look-up on rectilinear grids with end clamping (compiled)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def grid_index(grid: np.ndarray, x: float) -> tuple[int, float]:
    """Interval index ``i`` and fraction ``w`` in [0, 1] of ``x`` on an increasing ``grid``.

    Values outside the grid are clamped to its ends (tables are held constant beyond
    their last point, never extrapolated).
    """
    n = grid.shape[0]
    if n == 1:
        return 0, 0.0
    if x <= grid[0]:
        return 0, 0.0
    if x >= grid[n - 1]:
        return n - 2, 1.0
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if grid[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo, (x - grid[lo]) / (grid[lo + 1] - grid[lo])


@njit(cache=True, inline="always")
def interp1(grid: np.ndarray, values: np.ndarray, x: float) -> float:
    """Piecewise-linear interpolation of ``values`` on ``grid`` at ``x`` (clamped)."""
    if grid.shape[0] == 1:
        return values[0]
    i, w = grid_index(grid, x)
    return values[i] + w * (values[i + 1] - values[i])


@njit(cache=True, inline="always")
def interp1_slope(grid: np.ndarray, values: np.ndarray, x: float) -> float:
    """Derivative d(values)/dx of the piecewise-linear interpolant (zero outside the grid)."""
    n = grid.shape[0]
    if n == 1 or x < grid[0] or x > grid[n - 1]:
        return 0.0
    i, _ = grid_index(grid, x)
    return (values[i + 1] - values[i]) / (grid[i + 1] - grid[i])


@njit(cache=True, inline="always")
def bilinear(table: np.ndarray, i: int, wx: float, j: int, wy: float) -> float:
    """Bilinear blend of ``table`` in the cell ``(i, j)`` with fractions ``(wx, wy)``
    (from :func:`grid_index`; a grid of one point has ``i = 0, w = 0``)."""
    i1 = min(i + 1, table.shape[0] - 1)
    j1 = min(j + 1, table.shape[1] - 1)
    a = table[i, j] + wy * (table[i, j1] - table[i, j])
    b = table[i1, j] + wy * (table[i1, j1] - table[i1, j])
    return a + wx * (b - a)


@njit(cache=True, inline="always")
def interp2(xgrid: np.ndarray, ygrid: np.ndarray, table: np.ndarray, x: float, y: float) -> float:
    """Bilinear interpolation of ``table[ix, iy]`` at ``(x, y)`` (clamped at the edges)."""
    i, wx = grid_index(xgrid, x)
    j, wy = grid_index(ygrid, y)
    return bilinear(table, i, wx, j, wy)
