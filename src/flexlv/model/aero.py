"""Smooth aerodynamic tables: the vehicle file's C_A, C_N and x_cp tables resampled from a
C1 interpolant onto a dense grid for the compiled core (docs/decisions.md, "Smooth
aerodynamic tables").

The core looks the tables up bilinearly (:func:`flexlv.core.interpolation.bilinear`). On
the file's own nodes that makes the slope ``dC_N/dalpha`` -- the normal-force slope every
linear model, M_alpha and the design point are built from -- jump at each alpha node (about
20 % at 2 deg on a table with a cross-flow term) and kink at each Mach node. Here the
tables are interpolated by a monotone cubic Hermite interpolant (PCHIP, Fritsch-Carlson:
continuous first derivative, no overshoot between nodes, so a monotone column stays
monotone and no spurious C_N bump appears), first along alpha and then along Mach (tensor
product), and sampled on a refined grid (the function's parameters). The bilinear look-up
of that dense grid then has slope steps of ``C_N'' h`` with ``h`` at most 0.025 deg below
20 deg of incidence (a tenth of the file's spacing above): the linear models and the
nonlinear flight see the same smooth tables, and neither depends on where the file's nodes
are.

Symmetry of a body of revolution (the core's convention, alpha >= 0): C_N is odd in the
angle of attack, C_A and x_cp are even. The odd extension of a C1 function with C_N(0) = 0
is C1 whatever its slope at 0, so C_N is interpolated on alpha >= 0 with PCHIP's one-sided
three-point end slope (exact for a quadratic C_N = C_N_alpha a + k a^2, the cross-flow
form; mirroring C_N would force the slope at 0 to the first secant and, to keep the
integral, push the slope inside the first interval ~10 % below it). The even tables are
mirrored about 0 before interpolating, so their slope at 0 is 0 (no kink in the axial
force at zero incidence).
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

__all__ = ["AERO_INTERPOLATIONS", "refine_grid", "smooth_aero_tables"]

#: The ``aerodynamics.interpolation`` choices: the dense monotone-cubic resampling (the
#: default) or the file's nodes with bilinear look-up (flexlv before issue 17).
AERO_INTERPOLATIONS = ("monotone_cubic", "linear")

#: Default refinement of every alpha / Mach interval of the file's grid.
REFINE_ALPHA = 10
REFINE_MACH = 8
#: Largest alpha step of the dense grid below :data:`FINE_ALPHA_LIMIT_RAD` [rad] (0.025
#: deg): the bilinear slope then steps by ``C_N'' h``, 0.4 % of C_N_alpha for Falcon 9's
#: cross-flow term, where the ascent's incidences lie.
ALPHA_STEP_RAD = np.deg2rad(0.025)
FINE_ALPHA_LIMIT_RAD = np.deg2rad(20.0)


def refine_grid(nodes: np.ndarray, refine: int, max_step: float = np.inf,
                below: float = np.inf) -> np.ndarray:
    """The grid ``nodes`` with equally spaced points inserted in every interval (the
    original nodes kept): ``refine`` sub-intervals, more where needed for a step of at most
    ``max_step`` in the intervals starting below ``below``.

    Parameters
    ----------
    nodes : numpy.ndarray
        Strictly increasing grid (any unit).
    refine : int
        Sub-intervals per interval (>= 1).
    max_step : float, optional
        Largest step in the intervals that start below ``below`` (grid units; default: no
        limit).
    below : float, optional
        Where ``max_step`` applies (grid units; default everywhere).
    """
    nodes = np.asarray(nodes, float)
    if refine < 1:
        raise ValueError(f"refine must be >= 1, got {refine}")
    if nodes.shape[0] < 2:
        return nodes.copy()
    parts = []
    for lo, hi in zip(nodes[:-1], nodes[1:], strict=True):
        n = refine
        if lo < below and np.isfinite(max_step):
            n = max(n, int(np.ceil((hi - lo) / max_step - 1e-9)))
        parts.append(lo + (hi - lo) * np.arange(n) / n)
    return np.concatenate([*parts, nodes[-1:]])


def _pchip_alpha(alpha: np.ndarray, table: np.ndarray, even: bool, fine: np.ndarray
                 ) -> np.ndarray:
    """Columns of ``table`` (rows: ``alpha`` from 0) interpolated at ``fine`` by PCHIP; an
    ``even`` table is mirrored about 0 first (slope 0 there)."""
    if alpha.shape[0] < 2:
        return np.repeat(table[:1], fine.shape[0], axis=0)
    if not even:
        return PchipInterpolator(alpha, table, axis=0, extrapolate=False)(fine)
    a = np.concatenate([-alpha[:0:-1], alpha])
    t = np.concatenate([table[:0:-1], table], axis=0)
    return PchipInterpolator(a, t, axis=0, extrapolate=False)(fine)


def _pchip_mach(mach: np.ndarray, table: np.ndarray, fine: np.ndarray) -> np.ndarray:
    if mach.shape[0] < 2:
        return table.copy()
    return PchipInterpolator(mach, table, axis=1, extrapolate=False)(fine)


def smooth_aero_tables(alpha_rad: np.ndarray, mach: np.ndarray, ca: np.ndarray,
                       cn: np.ndarray, xcp: np.ndarray, *, refine_alpha: int = REFINE_ALPHA,
                       refine_mach: int = REFINE_MACH
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The aerodynamic tables resampled from their monotone cubic (PCHIP) interpolant on a
    refined grid (the module's docstring gives the method and the reasons).

    Parameters
    ----------
    alpha_rad : numpy.ndarray
        Total angle-of-attack grid [rad], strictly increasing from 0.
    mach : numpy.ndarray
        Mach grid [-], strictly increasing.
    ca, cn : numpy.ndarray
        Axial and normal force coefficient tables [-], shape ``(n_alpha, n_mach)``.
    xcp : numpy.ndarray
        Centre-of-pressure station from the nose [m], shape ``(n_alpha, n_mach)``.
    refine_alpha, refine_mach : int, optional
        Sub-intervals of each alpha / Mach interval of the given grid (default 10 / 8; the
        alpha intervals below 20 deg are refined to 0.025-deg steps at least).

    Returns
    -------
    alpha_rad, mach, ca, cn, xcp : numpy.ndarray
        The dense grid [rad], [-] and the tables on it (C-contiguous); the given nodes are
        nodes of the dense grid and the tables keep their values there.
    """
    alpha = np.asarray(alpha_rad, float)
    m = np.asarray(mach, float)
    fa = refine_grid(alpha, refine_alpha, ALPHA_STEP_RAD, FINE_ALPHA_LIMIT_RAD)
    fm = refine_grid(m, refine_mach)
    out = []
    for table, even in ((ca, True), (cn, False), (xcp, True)):
        t = np.asarray(table, float)
        t = _pchip_alpha(alpha, t, even, fa)
        t = _pchip_mach(m, t, fm)
        out.append(np.ascontiguousarray(t))
    return fa, fm, out[0], out[1], out[2]
