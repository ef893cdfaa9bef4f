"""Table look-up on rectilinear grids with end clamping (compiled)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, _nrt=False, forceinline=True)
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


@njit(cache=True, _nrt=False, forceinline=True)
def bilinear(table: np.ndarray, i: int, wx: float, j: int, wy: float) -> float:
    """Bilinear blend of ``table`` in the cell ``(i, j)`` with fractions ``(wx, wy)``
    (from :func:`grid_index`; a grid of one point has ``i = 0, w = 0``)."""
    i1 = min(i + 1, table.shape[0] - 1)
    j1 = min(j + 1, table.shape[1] - 1)
    a = table[i, j] + wy * (table[i, j1] - table[i, j])
    b = table[i1, j] + wy * (table[i1, j1] - table[i1, j])
    return a + wx * (b - a)
