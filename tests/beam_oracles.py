"""An independent solver for the bending modes of a vehicle's beam, and the beam itself
built from the vehicle file's raw fields (tests only; nothing here imports flexlv).

:func:`vehicle_beam` reads a vehicle TOML file with ``tomllib`` and builds the continuous
beam that docs/vehicle-file.md (``[structure]``, ``[mass_properties]``) describes, at a fuel
fraction ``f``:

* line density: every ``[[structure.segment]]`` band, plus each ``[[structure.tank]]``'s
  propellant spread uniformly over the aft ``f`` of the tank ("propellant settles aft
  under thrust"), exactly piecewise constant (no elements);
* point masses ``[[structure.point_mass]]`` at their own stations;
* bending stiffness ``EI(s)``: the ``stiffness_station_m`` table, linear in between, held
  beyond;
* the layout multiplied by the smooth factor ``a + b u + c u^2``, ``u = (s - x_cg) / L``,
  solved so that the beam's mass, CG and pitch inertia about the CG equal the mass table
  (``[mass_properties]``, linear in the fuel fraction), with the section rotary inertia
  taking ``Jxx / 2`` of the pitch inertia, carried by every section alike (each section,
  and each point mass, with the table's radius of gyration ``Jxx / m``).

:func:`ritz_modes` solves that beam by a method unlike flexlv's :mod:`flexlv.model.beam`
(local Hermite-cubic finite elements): Rayleigh-Ritz on global Legendre polynomials
``P_0 .. P_degree`` over the whole body, stiffness ``int EI w'' v'' ds`` and mass ``int
mu w v ds + int j w' v' ds + sum m_i w v + sum I_i w' v'`` by Gauss quadrature between the
layout's own break points, a dense generalised eigenproblem. Both methods bound the exact
frequencies from above (Rayleigh's minimax principle) and converge to them, the FE as
``h^4`` for its element matrices, plus its mesh's sampling of the layout (density
averaged over an element, EI and the correction at its midpoint, rotary inertia at its
nodes: ``O(h^2)``; each point mass at its nearest node: ``O(h)`` when it does not sit on
one, which ``vehicle_beam(..., mesh_elements=n)`` reproduces), the polynomial basis as
its degree grows. Agreement therefore checks flexlv's
mass layout (segments, tanks, the fuel fraction's fill, point masses), its correction to
the mass table, its stiffness table, element matrices, assembly and eigen-solution, with
neither code nor the mass model shared.
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.polynomial import legendre
from scipy.linalg import eigh


@dataclass(frozen=True)
class Beam:
    """A free-free beam from the nose (``s = 0``) to the tail (``s = length``).

    Attributes
    ----------
    length : float
        [m].
    breaks : ndarray
        Stations [m] between which the line density and the slope of EI are smooth (the
        quadrature intervals), from 0 to ``length``.
    ei, mu, rotary : callable
        ``s -> EI [N m^2]``, line density [kg/m] and section rotary inertia per length
        [kg m] at stations ``s`` (evaluated strictly inside an interval).
    point_station, point_mass, point_inertia : ndarray
        Lumped masses [m], [kg] and their rotary inertias [kg m^2].
    """

    length: float
    breaks: np.ndarray
    ei: Callable[[np.ndarray], np.ndarray]
    mu: Callable[[np.ndarray], np.ndarray]
    rotary: Callable[[np.ndarray], np.ndarray]
    point_station: np.ndarray
    point_mass: np.ndarray
    point_inertia: np.ndarray

    def quadrature(self, max_step: float, n_gauss: int = 8) -> tuple[np.ndarray, np.ndarray]:
        """Gauss points and weights on every interval between the break points, each cut
        into pieces no longer than ``max_step`` [m]."""
        xg, wg = legendre.leggauss(n_gauss)
        s, w = [], []
        for a, b in zip(self.breaks[:-1], self.breaks[1:], strict=True):
            n = max(1, int(np.ceil((b - a) / max_step)))
            edges = np.linspace(a, b, n + 1)
            lo, hi = edges[:-1, None], edges[1:, None]
            s.append((0.5 * (lo + hi) + 0.5 * (hi - lo) * xg).ravel())
            w.append((0.5 * (hi - lo) * wg).ravel())
        return np.concatenate(s), np.concatenate(w)


def _bands(doc: dict, fuel: float) -> list[tuple[float, float, float]]:
    """``(start, end, line density)`` of the raw layout at fuel fraction ``fuel``."""
    st = doc["structure"]
    bands = [(float(g["start_m"]), float(g["end_m"]), float(g["line_density_kg_m"]))
             for g in st["segment"]]
    f = min(max(fuel, 0.0), 1.0)
    for tank in st.get("tank", []):
        a, b = float(tank["start_m"]), float(tank["end_m"])
        if f > 0.0:  # the aft f of the tank is full, at propellant / tank length
            bands.append((b - f * (b - a), b, float(tank["propellant_kg"]) / (b - a)))
    return bands


def _table_at(doc: dict, fuel: float) -> tuple[float, float, float, float]:
    """Mass [kg], CG [m], Jxx and Jyy [kg m^2] of ``[mass_properties]``, linear in fuel."""
    mp = doc["mass_properties"]
    ff = np.asarray(mp["fuel_fraction"], float)
    order = np.argsort(ff)

    def at(key: str) -> float:
        return float(np.interp(fuel, ff[order], np.asarray(mp[key], float)[order]))

    return at("mass_kg"), at("cg_from_nose_mm") / 1000.0, at("jxx_kgm2"), at("jyy_kgm2")


def vehicle_beam(path: str | Path, fuel: float, mesh_elements: int | None = None) -> Beam:
    """The beam docs/vehicle-file.md describes, from the vehicle file's raw fields.

    Parameters
    ----------
    path : str or Path
        The vehicle TOML file.
    fuel : float
        Fuel fraction [-].
    mesh_elements : int, optional
        Sample the layout on a uniform mesh of that many elements before the correction
        to the table: the line density averaged over each element, each point mass at its
        nearest node (what a beam discretised on that mesh can represent of the layout);
        default: the layout itself, continuous.
    """
    doc = tomllib.loads(Path(path).read_text())
    L = float(doc["geometry"]["length_m"])
    st = doc["structure"]
    bands = _bands(doc, fuel)
    pts = st.get("point_mass", [])
    ps = np.array([float(p["station_m"]) for p in pts])
    pm = np.array([float(p["mass_kg"]) for p in pts])
    es = np.asarray(st["stiffness_station_m"], float)
    ei_table = np.asarray(st["bending_stiffness_Nm2"], float)
    breaks = np.unique(np.clip(np.concatenate(
        [[0.0, L], [x for b in bands for x in b[:2]], es]), 0.0, L))

    def raw_mu(s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, float)
        out = np.zeros(s.shape)
        for a, b, d in bands:
            out += np.where((s > a) & (s < b), d, 0.0)
        return out

    if mesh_elements is not None:  # the mesh's sampling of the layout
        nodes = np.linspace(0.0, L, mesh_elements + 1)
        h = L / mesh_elements
        lo, hi = nodes[:-1], nodes[1:]
        avg = sum(d * np.clip(np.minimum(hi, b) - np.maximum(lo, a), 0.0, None)
                  for a, b, d in bands) / h
        bands = [(float(x0), float(x1), float(d)) for x0, x1, d in zip(lo, hi, avg,
                                                                       strict=True)]
        ps = np.round(ps / h) * h
        breaks = np.unique(np.concatenate([nodes, np.clip(es, 0.0, L)]))

    m_t, xcg, jxx, jyy = _table_at(doc, fuel)
    # moments of the corrected layout about the table's CG, linear in (a, b, c): the
    # quadrature is exact (degree <= 4 polynomials times a piecewise-constant density)
    sq, wq = Beam(L, breaks, np.ones_like, raw_mu, np.zeros_like, ps, pm,
                  np.zeros_like(pm)).quadrature(L, 4)
    d_q, d_p = sq - xcg, ps - xcg
    u_q, u_p = d_q / L, d_p / L
    A = np.array([[np.sum(wq * raw_mu(sq) * u_q**k * d_q**j) + np.sum(pm * u_p**k * d_p**j)
                   for k in range(3)] for j in range(3)])
    coef = np.linalg.solve(A, [m_t, 0.0, jyy - 0.5 * jxx])
    gyration2 = 0.5 * jxx / m_t  # section rotary inertia per unit mass [m^2]

    def factor(s: np.ndarray) -> np.ndarray:
        u = (np.asarray(s, float) - xcg) / L
        return coef[0] + coef[1] * u + coef[2] * u**2

    def mu(s: np.ndarray) -> np.ndarray:
        return factor(s) * raw_mu(s)

    def rotary(s: np.ndarray) -> np.ndarray:
        return gyration2 * mu(s)

    def ei(s: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(s, float), es, ei_table)

    pm_c = factor(ps) * pm
    return Beam(length=L, breaks=breaks, ei=ei, mu=mu, rotary=rotary, point_station=ps,
                point_mass=pm_c, point_inertia=gyration2 * pm_c)


def beam_totals(beam: Beam) -> tuple[float, float, float]:
    """Mass [kg], CG [m] and pitch inertia about the CG [kg m^2] of a beam (rotary
    inertia included), by the same quadrature as the modes."""
    s, w = beam.quadrature(beam.length / 140.0)
    mu, ps, pm = beam.mu(s), beam.point_station, beam.point_mass
    m = np.sum(w * mu) + np.sum(pm)
    xcg = (np.sum(w * mu * s) + np.sum(pm * ps)) / m
    j = (np.sum(w * mu * (s - xcg) ** 2) + np.sum(pm * (ps - xcg) ** 2)
         + np.sum(w * beam.rotary(s)) + np.sum(beam.point_inertia))
    return float(m), float(xcg), float(j)


def ritz_modes(beam: Beam, degree: int = 40, max_step: float | None = None
               ) -> tuple[np.ndarray, Callable[[np.ndarray, int], np.ndarray]]:
    """Natural frequencies [rad/s] (ascending, the two rigid-body modes first) and a
    function ``shape(s, derivative)`` giving the mass-normalised modes (columns) or their
    slopes at stations ``s`` [m], each signed so that its nose displacement is positive.

    Parameters
    ----------
    beam : Beam
        The beam (:func:`vehicle_beam`).
    degree : int
        Highest Legendre polynomial of the trial functions.
    max_step : float, optional
        Longest quadrature piece [m] (8 Gauss points each); default ``length / 200``,
        which integrates the degree-80 products of a degree-40 basis to round-off.
    """
    L = beam.length
    half = 0.5 * L
    sq, wq = beam.quadrature(L / 200.0 if max_step is None else max_step)

    def basis(s: np.ndarray, der: int) -> np.ndarray:
        xi = np.atleast_1d(np.asarray(s, float)) / half - 1.0
        rows = []
        for k in range(degree + 1):
            c = np.zeros(k + 1)
            c[k] = 1.0
            rows.append(legendre.legval(xi, legendre.legder(c, der) if der else c)
                        / half**der)
        return np.array(rows)

    b0, b1, b2 = basis(sq, 0), basis(sq, 1), basis(sq, 2)
    K = (b2 * beam.ei(sq) * wq) @ b2.T
    M = (b0 * beam.mu(sq) * wq) @ b0.T + (b1 * beam.rotary(sq) * wq) @ b1.T
    n0, n1 = basis(beam.point_station, 0), basis(beam.point_station, 1)
    M += (n0 * beam.point_mass) @ n0.T + (n1 * beam.point_inertia) @ n1.T
    w2, vec = eigh(K, M)
    vec = vec * np.sign(basis(np.array([0.0]), 0).T @ vec)
    omega = np.sqrt(np.clip(w2, 0.0, None))

    def shape(s: np.ndarray, derivative: int = 0) -> np.ndarray:
        return basis(s, derivative).T @ vec

    return omega, shape
