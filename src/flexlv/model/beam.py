"""Free-free Euler-Bernoulli beam finite elements for the bending modes of a vehicle.

Hermite-cubic elements with two degrees of freedom per node (lateral displacement ``w``
and section rotation ``dw/ds``, ``s`` the station from the nose), consistent mass, plus
lumped masses and rotary inertias at nodes. The generalised symmetric eigenproblem
``K phi = omega^2 M phi`` is solved by ``scipy.linalg.eigh``, whose eigenvectors are
mass-normalised, ``Phi^T M Phi = I`` (the paper's mass-normalised modes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import eigh
from threadpoolctl import threadpool_limits


@dataclass(frozen=True)
class BeamModes:
    """Modes of a free-free beam in one lateral plane.

    Attributes
    ----------
    stations : ndarray (n_nodes,)
        Node stations from the nose [m].
    omega : ndarray (n_modes,)
        Natural frequencies [rad/s], ascending; the first two are the rigid-body modes.
    shapes : ndarray (n_modes, n_nodes)
        Mass-normalised lateral displacement at the nodes [1/kg^0.5].
    slopes : ndarray (n_modes, n_nodes)
        Mass-normalised slope ``d(shape)/ds`` at the nodes [1/(m kg^0.5)].
    mass_matrix : ndarray
        Assembled mass matrix (for the orthonormality check).
    vectors : ndarray
        Eigenvectors in the finite-element DOF order (w0, t0, w1, t1, ...).
    """

    stations: np.ndarray
    omega: np.ndarray
    shapes: np.ndarray
    slopes: np.ndarray
    mass_matrix: np.ndarray
    vectors: np.ndarray

    @property
    def frequency_hz(self) -> np.ndarray:
        """Natural frequencies [Hz]."""
        return self.omega / (2.0 * np.pi)

    def orthonormality_error(self) -> float:
        """``max |Phi^T M Phi - I|`` over the returned modes."""
        g = self.vectors.T @ self.mass_matrix @ self.vectors
        return float(np.max(np.abs(g - np.eye(g.shape[0]))))


def element_matrices(length: float, ei: float, mu: float) -> tuple[np.ndarray, np.ndarray]:
    """Stiffness and consistent mass of one Euler-Bernoulli element.

    Parameters
    ----------
    length : float
        Element length [m].
    ei : float
        Bending stiffness EI [N m^2].
    mu : float
        Line density [kg/m].

    Returns
    -------
    K, M : ndarray (4, 4)
        In the DOF order (w1, theta1, w2, theta2); [N/m, N, N m] and [kg, kg m, kg m^2].
    """
    l = length
    K = ei / l**3 * np.array([
        [12.0, 6 * l, -12.0, 6 * l],
        [6 * l, 4 * l * l, -6 * l, 2 * l * l],
        [-12.0, -6 * l, 12.0, -6 * l],
        [6 * l, 2 * l * l, -6 * l, 4 * l * l],
    ])
    M = mu * l / 420.0 * np.array([
        [156.0, 22 * l, 54.0, -13 * l],
        [22 * l, 4 * l * l, 13 * l, -3 * l * l],
        [54.0, 13 * l, 156.0, -22 * l],
        [-13 * l, -3 * l * l, -22 * l, 4 * l * l],
    ])
    return K, M


def assemble(stations: np.ndarray, ei: np.ndarray, mu: np.ndarray,
             point_mass: np.ndarray | None = None, point_inertia: np.ndarray | None = None
             ) -> tuple[np.ndarray, np.ndarray]:
    """Global stiffness and mass matrices of a beam.

    Parameters
    ----------
    stations : ndarray (n_nodes,)
        Strictly increasing node stations [m].
    ei, mu : ndarray (n_nodes - 1,)
        Bending stiffness [N m^2] and line density [kg/m] of each element.
    point_mass, point_inertia : ndarray (n_nodes,), optional
        Lumped mass [kg] and rotary inertia [kg m^2] at each node.
    """
    n = stations.shape[0]
    K = np.zeros((2 * n, 2 * n))
    M = np.zeros((2 * n, 2 * n))
    for e in range(n - 1):
        ke, me = element_matrices(stations[e + 1] - stations[e], ei[e], mu[e])
        idx = slice(2 * e, 2 * e + 4)
        K[idx, idx] += ke
        M[idx, idx] += me
    if point_mass is not None:
        M[0::2, 0::2] += np.diag(point_mass)
    if point_inertia is not None:
        M[1::2, 1::2] += np.diag(point_inertia)
    return K, M


def free_free_modes(stations: np.ndarray, ei: np.ndarray, mu: np.ndarray,
                    point_mass: np.ndarray | None = None,
                    point_inertia: np.ndarray | None = None, n_modes: int = 6) -> BeamModes:
    """Lowest ``n_modes`` modes (rigid-body modes included) of a free-free beam.

    Each elastic shape is signed so that its displacement at the nose is positive.

    Parameters
    ----------
    stations : numpy.ndarray
        Strictly increasing node stations [m], shape (n_nodes,).
    ei : numpy.ndarray
        Bending stiffness of each element [N m^2], shape (n_nodes - 1,).
    mu : numpy.ndarray
        Line density of each element [kg/m], shape (n_nodes - 1,).
    point_mass : numpy.ndarray, optional
        Lumped mass at each node [kg].
    point_inertia : numpy.ndarray, optional
        Lumped rotary inertia at each node [kg m^2].
    n_modes : int, optional
        Number of modes, rigid-body modes included (default 6).
    """
    K, M = assemble(stations, ei, mu, point_mass, point_inertia)
    n_dof = K.shape[0]
    n_modes = min(n_modes, n_dof)
    # one BLAS thread: the result then does not depend on the thread count of the process
    # (a Monte-Carlo worker and its driver must compute bit-identical modes)
    with threadpool_limits(limits=1):
        w2, vec = eigh(K, M, subset_by_index=(0, n_modes - 1))
    # the two rigid-body modes come out at +/- round-off of the elastic eigenvalues
    w2 = np.where(w2 < 1e-7 * np.max(np.abs(w2)), 0.0, w2)
    for k in range(n_modes):
        if vec[0, k] < 0.0:
            vec[:, k] = -vec[:, k]
    return BeamModes(stations=np.asarray(stations, float), omega=np.sqrt(w2),
                     shapes=vec[0::2].T.copy(), slopes=vec[1::2].T.copy(), mass_matrix=M,
                     vectors=vec)


def sample(stations: np.ndarray, shapes: np.ndarray, slopes: np.ndarray, s: float
           ) -> tuple[np.ndarray, np.ndarray]:
    """Displacement and slope of each mode at station ``s`` [m], by the element's own
    Hermite interpolation (exact for the finite-element solution).

    Parameters
    ----------
    stations : numpy.ndarray
        Node stations [m], shape (n_nodes,).
    shapes : numpy.ndarray
        Nodal displacements of each mass-normalised mode, shape (n_modes, n_nodes) [kg^-0.5].
    slopes : numpy.ndarray
        Nodal slopes of each mode, shape (n_modes, n_nodes) [m^-1 kg^-0.5].
    s : float
        Station from the nose [m].
    """
    i = int(np.clip(np.searchsorted(stations, s) - 1, 0, stations.shape[0] - 2))
    l = stations[i + 1] - stations[i]
    xi = (s - stations[i]) / l
    h1 = 1 - 3 * xi**2 + 2 * xi**3
    h2 = l * (xi - 2 * xi**2 + xi**3)
    h3 = 3 * xi**2 - 2 * xi**3
    h4 = l * (-(xi**2) + xi**3)
    d1 = (-6 * xi + 6 * xi**2) / l
    d2 = 1 - 4 * xi + 3 * xi**2
    d3 = (6 * xi - 6 * xi**2) / l
    d4 = -2 * xi + 3 * xi**2
    w = h1 * shapes[:, i] + h2 * slopes[:, i] + h3 * shapes[:, i + 1] + h4 * slopes[:, i + 1]
    t = d1 * shapes[:, i] + d2 * slopes[:, i] + d3 * shapes[:, i + 1] + d4 * slopes[:, i + 1]
    return w, t
