"""Continuous turbulence along the ascent: the Dryden model of MIL-F-8785C / MIL-HDBK-1797
with altitude-varying scale lengths and intensities, generated from a seeded stream
(issue 15).

The field is frozen in space and taken along altitude, as launch-vehicle wind profiles
are (:mod:`flexlv.model.wind`; docs/decisions.md): the spatial frequency Omega [rad/m] is
per metre of altitude. Dryden one-sided spectra (MIL-F-8785C, 3.7.2; MIL-HDBK-1797,
Appendix A), each integrating to sigma^2 over 0 <= Omega < inf:

* longitudinal (along the path: here the vertical, "down" component)
  ``Phi_u(Omega) = sigma^2 (2 L / pi) / (1 + (L Omega)^2)``;
* transverse (here north and east)
  ``Phi_v(Omega) = sigma^2 (L / pi) (1 + 3 (L Omega)^2) / (1 + (L Omega)^2)^2``.

Generation: white noise through the forming filters, discretised exactly (the state
transition ``Phi = expm(A dx)`` and the noise covariance ``Q = P - Phi P Phi^T`` of the
stationary covariance ``P``), in the coordinate ``eta = int dh / L(h)`` in which the
process has unit scale length: with ``L`` and ``sigma`` varying with altitude the record
is locally Dryden with the local ``L(h)`` and ``sigma(h)``.

Intensities and scales (MIL-F-8785C 3.7.2.3, MIL-HDBK-1797 A.4): below 1000 ft,
``L_w = h``, ``L_u = L_v = h / (0.177 + 0.000823 h)^1.2`` [ft], ``sigma_w = 0.1 W_20``,
``sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4`` with the wind at 20 ft
``W_20`` = 15, 30, 45 knots for light, moderate, severe; above 2000 ft, ``L = 1750 ft``
and ``sigma_u = sigma_v = sigma_w`` from the probability-of-exceedance curves of
MIL-F-8785C Figure 7 (light 1e-2, moderate 1e-3, severe 1e-5); linear in altitude between
1000 and 2000 ft.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexlv.model.streams import STREAM_TURBULENCE, stream_rng
from flexlv.units import KNOT_MPS

FT = 0.3048  # [m]
#: Wind speed at 20 ft [knots] of the low-altitude model (MIL-F-8785C 3.7.2.3).
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
#: MIL-F-8785C Figure 7: turbulence intensity [ft/s] against altitude [ft], one row per
#: probability of exceedance (2e-1, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6).
POE_ALTITUDE_FT = np.array([500, 1750, 3750, 7500, 15000, 25000, 35000, 45000, 55000,
                            65000, 75000, 80000], float)
POE_SIGMA_FTPS = np.array([
    [3.2, 2.2, 1.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [4.2, 3.6, 3.3, 1.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [6.6, 6.9, 7.4, 6.7, 4.6, 2.7, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0],
    [8.6, 9.6, 10.6, 10.1, 8.0, 6.6, 5.0, 4.2, 2.7, 0.0, 0.0, 0.0],
    [11.8, 13.0, 16.0, 15.1, 11.6, 9.7, 8.1, 8.2, 7.9, 4.9, 3.2, 2.1],
    [15.6, 17.6, 23.0, 23.6, 22.1, 20.0, 16.0, 15.1, 12.1, 7.9, 6.2, 5.1],
    [18.7, 21.5, 28.4, 30.2, 30.7, 31.0, 25.2, 23.1, 17.5, 10.7, 8.4, 7.2],
])
#: Row of POE_SIGMA_FTPS of each intensity (MIL-F-8785C 3.7.2.3 / MIL-HDBK-1797).
POE_ROW = {"light": 2, "moderate": 3, "severe": 5}
INTENSITIES = tuple(W20_KNOTS)
MODELS = ("none", "dryden")
LOW_FT, HIGH_FT = 1000.0, 2000.0
#: Highest altitude of the model [m] (the top of MIL-F-8785C Figure 7, 80,000 ft).
TOP_M = 80000.0 * FT


def dryden_longitudinal_psd(omega: np.ndarray, sigma: float, L: float) -> np.ndarray:
    """Dryden longitudinal spectrum ``Phi_u = sigma^2 (2 L / pi) / (1 + (L Omega)^2)``
    (MIL-F-8785C 3.7.2.1), one-sided, [(m/s)^2 / (rad/m)].

    Parameters
    ----------
    omega : ndarray
        Spatial frequency Omega [rad/m].
    sigma : float
        Intensity [m/s].
    L : float
        Scale length [m].
    """
    lo = L * np.asarray(omega, float)
    return sigma ** 2 * (2.0 * L / np.pi) / (1.0 + lo * lo)


def dryden_transverse_psd(omega: np.ndarray, sigma: float, L: float) -> np.ndarray:
    """Dryden transverse spectrum ``Phi_v = sigma^2 (L / pi) (1 + 3 (L Omega)^2) /
    (1 + (L Omega)^2)^2`` (MIL-F-8785C 3.7.2.1), one-sided, [(m/s)^2 / (rad/m)].

    Parameters
    ----------
    omega : ndarray
        Spatial frequency Omega [rad/m].
    sigma : float
        Intensity [m/s].
    L : float
        Scale length [m].
    """
    lo2 = (L * np.asarray(omega, float)) ** 2
    return sigma ** 2 * (L / np.pi) * (1.0 + 3.0 * lo2) / (1.0 + lo2) ** 2


def scales_and_intensities(h_m: np.ndarray, intensity: str) -> tuple[np.ndarray, ...]:
    """MIL-F-8785C scale lengths and intensities at altitudes ``h_m`` [m]:
    ``(L_u, L_w, sigma_u, sigma_w)`` [m], [m/s] (``L_v = L_u``, ``sigma_v = sigma_u``);
    the low-altitude formulas use ``h >= 10 ft``.

    Parameters
    ----------
    h_m : ndarray
        Altitudes [m].
    intensity : {"light", "moderate", "severe"}
        Turbulence level.
    """
    if intensity not in W20_KNOTS:
        raise ValueError(f"turbulence intensity must be one of {', '.join(INTENSITIES)}, "
                         f"got {intensity!r}")
    h_ft = np.maximum(np.asarray(h_m, float) / FT, 10.0)

    def low(h):
        d = 0.177 + 0.000823 * h
        sw = 0.1 * W20_KNOTS[intensity] * KNOT_MPS
        return h / d ** 1.2 * FT, h * FT, sw / d ** 0.4, sw

    def high(h):
        s = np.interp(h, POE_ALTITUDE_FT, POE_SIGMA_FTPS[POE_ROW[intensity]]) * FT
        s = np.where(h > POE_ALTITUDE_FT[-1], 0.0, s)
        L = np.full_like(h, 1750.0 * FT)
        return L, L, s, s

    lo, hi = low(np.minimum(h_ft, LOW_FT)), high(np.maximum(h_ft, HIGH_FT))
    w = np.clip((h_ft - LOW_FT) / (HIGH_FT - LOW_FT), 0.0, 1.0)
    return tuple((1.0 - w) * a + w * b for a, b in zip(lo, hi, strict=True))


def transverse_step(step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact discretisation of the unit transverse Dryden forming filter over steps
    ``step`` = dx / L [-]: transition ``Phi`` (n, 2, 2) and the Cholesky factor of the
    noise covariance ``Q = P - Phi P Phi^T`` (n, 2, 2).

    The filter ``(1 + sqrt(3) s) / (1 + s)^2`` (unit L and sigma) in controllable form
    ``A = [[0, 1], [-1, -2]]``, ``B = [0, 1]``, output ``[1, sqrt(3)] x``; its stationary
    covariance is ``P = I / 4`` (so the output variance is 1) and
    ``expm(A r) = e^(-r) [[1 + r, r], [-r, 1 - r]]`` (double pole at -1).

    Parameters
    ----------
    step : ndarray
        Steps in units of the scale length [-].
    """
    r = np.asarray(step, float)
    e = np.exp(-r)
    Phi = np.empty(r.shape + (2, 2))
    Phi[..., 0, 0] = e * (1.0 + r)
    Phi[..., 0, 1] = e * r
    Phi[..., 1, 0] = -e * r
    Phi[..., 1, 1] = e * (1.0 - r)
    Q = 0.25 * (np.eye(2) - Phi @ np.swapaxes(Phi, -1, -2))
    # 2 x 2 Cholesky, written out (Q is positive definite for r > 0)
    c = np.zeros_like(Q)
    c[..., 0, 0] = np.sqrt(np.maximum(Q[..., 0, 0], 0.0))
    safe = np.where(c[..., 0, 0] > 0.0, c[..., 0, 0], 1.0)
    c[..., 1, 0] = np.where(c[..., 0, 0] > 0.0, Q[..., 1, 0] / safe, 0.0)
    c[..., 1, 1] = np.sqrt(np.maximum(Q[..., 1, 1] - c[..., 1, 0] ** 2, 0.0))
    return Phi, c


@njit(cache=True)
def _transverse_run(Phi: np.ndarray, chol: np.ndarray, x0: np.ndarray,
                    w: np.ndarray) -> np.ndarray:
    """Run the discretised transverse filter: ``x_(k+1) = Phi_k x_k + chol_k w_k``,
    output ``[1, sqrt(3)] x_k`` (unit sigma) for k = 0 .. n-1."""
    n = w.shape[0]
    out = np.empty(n + 1)
    a, b = x0[0], x0[1]
    s3 = np.sqrt(3.0)
    out[0] = a + s3 * b
    for k in range(n):
        na = Phi[k, 0, 0] * a + Phi[k, 0, 1] * b + chol[k, 0, 0] * w[k, 0]
        nb = Phi[k, 1, 0] * a + Phi[k, 1, 1] * b + chol[k, 1, 0] * w[k, 0] + \
            chol[k, 1, 1] * w[k, 1]
        a, b = na, nb
        out[k + 1] = a + s3 * b
    return out


@njit(cache=True)
def _longitudinal_run(a: np.ndarray, x0: float, w: np.ndarray) -> np.ndarray:
    """``x_(k+1) = a_k x_k + sqrt(1 - a_k^2) w_k`` (unit sigma) for k = 0 .. n-1."""
    n = w.shape[0]
    out = np.empty(n + 1)
    x = x0
    out[0] = x
    for k in range(n):
        x = a[k] * x + np.sqrt(1.0 - a[k] * a[k]) * w[k]
        out[k + 1] = x
    return out


def dryden_unit(kind: str, steps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A unit-intensity Dryden record (len(steps) + 1 samples) over the steps ``steps``
    (dx / L, each in units of the local scale length), started stationary.

    Parameters
    ----------
    kind : {"longitudinal", "transverse"}
        Spectrum.
    steps : ndarray
        Steps in units of the local scale length [-] (> 0).
    rng : numpy.random.Generator
        Random stream.
    """
    steps = np.asarray(steps, float)
    if kind == "longitudinal":
        x0 = float(rng.standard_normal())
        w = rng.standard_normal(steps.shape[0])
        return _longitudinal_run(np.exp(-steps), x0, w)
    if kind == "transverse":
        x0 = rng.standard_normal(2) * 0.5  # P = I / 4
        w = rng.standard_normal((steps.shape[0], 2))
        Phi, chol = transverse_step(steps)
        return _transverse_run(Phi, chol, x0, w)
    raise ValueError(f"kind must be 'longitudinal' or 'transverse', got {kind!r}")


def altitude_grid(intensity: str, top_m: float = TOP_M, per_scale: float = 8.0,
                  min_step_m: float = 1.0, max_step_m: float = 25.0) -> np.ndarray:
    """Altitude nodes [m] of the turbulence table: at least ``per_scale`` nodes per the
    smallest scale length (``L_w = h`` near the ground), between ``min_step_m`` and
    ``max_step_m``, from 0 to ``top_m``.

    Parameters
    ----------
    intensity : str
        Turbulence level (the scales do not depend on it; kept for symmetry).
    top_m : float, optional
        Highest node [m].
    per_scale : float, optional
        Nodes per smallest scale length.
    min_step_m, max_step_m : float, optional
        Bounds of the node spacing [m].
    """
    h = [0.0]
    while h[-1] < top_m:
        Lu, Lw, _, _ = scales_and_intensities(np.array([h[-1]]), intensity)
        dh = float(np.clip(min(Lu[0], Lw[0]) / per_scale, min_step_m, max_step_m))
        h.append(min(h[-1] + dh, top_m))
    return np.asarray(h)


def turbulence_profile(intensity: str, rng: np.random.Generator, scale: float = 1.0,
                       top_m: float = TOP_M) -> tuple[np.ndarray, np.ndarray]:
    """Dryden turbulence along altitude: nodes [m] and velocities (n, 3) north, east, down
    [m/s] (north, east: transverse spectrum with ``L_u``, ``sigma_u``; down: longitudinal
    with ``L_w``, ``sigma_w``; three independent records drawn in that order).

    Parameters
    ----------
    intensity : {"light", "moderate", "severe"}
        Turbulence level.
    rng : numpy.random.Generator
        The turbulence stream (:func:`turbulence_stream`).
    scale : float, optional
        Factor on the intensities (a campaign's ``turbulence_intensity_scale``).
    top_m : float, optional
        Highest altitude [m].
    """
    h = altitude_grid(intensity, top_m)
    Lu, Lw, su, sw = scales_and_intensities(h, intensity)
    dh = np.diff(h)
    mid = lambda L: 0.5 * (L[1:] + L[:-1])  # noqa: E731
    north = dryden_unit("transverse", dh / mid(Lu), rng) * su
    east = dryden_unit("transverse", dh / mid(Lu), rng) * su
    down = dryden_unit("longitudinal", dh / mid(Lw), rng) * sw
    return h, np.ascontiguousarray(np.column_stack([north, east, down]) * scale)


def turbulence_stream(seed: int, member: int = 0) -> np.random.Generator:
    """The turbulence stream of a run (``STREAM_TURBULENCE`` of (seed, member)).

    Parameters
    ----------
    seed : int
        Seed of the run or campaign.
    member : int, optional
        Campaign member index (default 0).
    """
    return stream_rng(seed, member, STREAM_TURBULENCE)
