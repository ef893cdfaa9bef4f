"""The compiled spectral radius and matrix exponential of flexlv.core.eigen against LAPACK
(numpy.linalg.eigvals) and scipy.linalg.expm, matrix by matrix."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from flexlv.core.eigen import expm_stack, spectral_radii


def test_spectral_radius_is_lapacks_to_round_off() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 6, 13, 20):
        X = rng.normal(size=(300, n, n))
        rho = spectral_radii(X)
        ref = np.abs(np.linalg.eigvals(X)).max(axis=-1)
        np.testing.assert_allclose(rho, ref, rtol=1e-12, atol=0)
    # special forms: zero, identity, triangular, a nilpotent shift, a rotation
    special = np.zeros((5, 6, 6))
    special[1] = np.eye(6)
    special[2] = np.triu(rng.normal(size=(6, 6)))
    special[3] = np.diag(np.ones(5), 1)
    c, s = np.cos(0.3), np.sin(0.3)
    special[4, :2, :2] = [[c, -s], [s, c]]
    np.testing.assert_allclose(spectral_radii(special),
                               np.abs(np.linalg.eigvals(special)).max(axis=-1),
                               rtol=1e-12, atol=1e-12)
    assert np.isnan(spectral_radii(np.full((1, 3, 3), np.nan)))[0]


def test_a_matrix_radius_does_not_depend_on_its_neighbours() -> None:
    rng = np.random.default_rng(1)
    X = rng.normal(size=(50, 13, 13))
    whole = spectral_radii(X)
    parts = np.concatenate([spectral_radii(X[i:i + 7]) for i in range(0, 50, 7)])
    np.testing.assert_array_equal(whole, parts)


def test_matrix_exponential_is_scipys_and_alone_per_matrix() -> None:
    rng = np.random.default_rng(2)
    # badly scaled (a servo row of omega^2) and well scaled stacks
    X = rng.normal(size=(40, 10, 10)) * 0.3
    X[:20, 8, 7] = -2500.0 * 0.01
    X[:20, 7, 8] = 0.01
    E = expm_stack(X)
    ref = np.array([scipy.linalg.expm(x) for x in X])
    np.testing.assert_allclose(E, ref, rtol=1e-12, atol=1e-13 * np.abs(ref).max())
    np.testing.assert_array_equal(np.concatenate([expm_stack(X[:3]), expm_stack(X[3:])]), E)
