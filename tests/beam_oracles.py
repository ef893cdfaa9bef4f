"""An independent solver for the bending modes of a beam model: Rayleigh-Ritz on global
Legendre polynomials (tests only).

flexlv's :mod:`flexlv.model.beam` uses local Hermite-cubic finite elements. This module
takes the same physical model (element line densities and bending stiffnesses, nodal point
masses and rotary inertias) and solves it by a different method: trial functions
``P_0 .. P_degree`` over the whole body, stiffness ``int EI w'' v'' ds`` and mass
``int mu w v ds + sum m_i w v + sum I_i w' v'`` by Gauss quadrature inside each element, a
dense generalised eigenproblem. Both methods bound the exact frequencies from above
(Rayleigh's minimax principle) and converge to them, the FE as ``h^4``, the polynomial
basis as its degree grows; so agreement checks the element matrices, the assembly, the
point masses, the eigen-solution and the Hermite sampling of the shapes, with none of the
code shared.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.polynomial import legendre
from scipy.linalg import eigh


def ritz_modes(stations: np.ndarray, ei: np.ndarray, mu: np.ndarray, point_mass: np.ndarray,
               point_inertia: np.ndarray, degree: int = 40, n_gauss: int = 6
               ) -> tuple[np.ndarray, Callable[[np.ndarray, int], np.ndarray]]:
    """Natural frequencies [rad/s] (ascending, the two rigid-body modes first) and a
    function ``shape(s, derivative)`` giving the mass-normalised modes (columns) or their
    slopes at stations ``s`` [m], each signed so that its nose displacement is positive."""
    s0, s1 = float(stations[0]), float(stations[-1])
    half = 0.5 * (s1 - s0)
    xg, wg = legendre.leggauss(n_gauss)
    a, b = stations[:-1, None], stations[1:, None]
    sq = (0.5 * (a + b) + 0.5 * (b - a) * xg).ravel()
    wq = (0.5 * (b - a) * wg).ravel()
    ei_q = np.repeat(ei, n_gauss)
    mu_q = np.repeat(mu, n_gauss)

    def basis(s: np.ndarray, der: int) -> np.ndarray:
        xi = (np.atleast_1d(np.asarray(s, float)) - s0) / half - 1.0
        rows = []
        for k in range(degree + 1):
            c = np.zeros(k + 1)
            c[k] = 1.0
            rows.append(legendre.legval(xi, legendre.legder(c, der) if der else c)
                        / half**der)
        return np.array(rows)

    b0, b2 = basis(sq, 0), basis(sq, 2)
    K = (b2 * ei_q * wq) @ b2.T
    M = (b0 * mu_q * wq) @ b0.T
    n0, n1 = basis(stations, 0), basis(stations, 1)
    M += (n0 * point_mass) @ n0.T + (n1 * point_inertia) @ n1.T
    w2, vec = eigh(K, M)
    vec = vec * np.sign(basis(np.array([s0]), 0).T @ vec)
    omega = np.sqrt(np.clip(w2, 0.0, None))

    def shape(s: np.ndarray, derivative: int = 0) -> np.ndarray:
        return basis(s, derivative).T @ vec

    return omega, shape
