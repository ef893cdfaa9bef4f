"""Structural model of a vehicle: mass distribution consistent with its mass table, and
its bending modes from the free-free beam of :mod:`flexlv.model.beam`.

The vehicle file gives the *shape* of the mass distribution (dry segments, propellant
tanks draining from their forward end, point masses) and the bending stiffness. At a fuel
fraction the distribution is corrected by a smooth factor ``a + b u + c u^2`` so that its
mass, CG and pitch inertia equal the vehicle's mass table exactly (the paper's Table
"Estimated inertial data"); the correction is reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flexlv.errors import VehicleFileError
from flexlv.model.beam import BeamModes, free_free_modes, sample
from flexlv.model.schema import VehicleFile


@dataclass(frozen=True)
class MassDistribution:
    """Beam mass model at one fuel fraction.

    Attributes
    ----------
    stations : ndarray (n_nodes,)
        Node stations from the nose [m].
    line_density : ndarray (n_elements,)
        Calibrated line density of each element [kg/m].
    point_mass : ndarray (n_nodes,)
        Calibrated lumped masses at the nodes [kg].
    point_inertia : ndarray (n_nodes,)
        Section rotary inertia lumped at the nodes [kg m^2].
    correction : ndarray (3,)
        Coefficients (a, b, c) of the calibration factor ``a + b u + c u^2``,
        ``u = (s - x_cg) / L``.
    correction_range : tuple of float
        Smallest and largest value of the factor along the body.
    """

    stations: np.ndarray
    line_density: np.ndarray
    point_mass: np.ndarray
    point_inertia: np.ndarray
    correction: np.ndarray
    correction_range: tuple[float, float]

    def totals(self) -> tuple[float, float, float]:
        """Mass [kg], CG station [m] and pitch inertia about the CG [kg m^2] of the model."""
        s = self.stations
        l = np.diff(s)
        mid = 0.5 * (s[:-1] + s[1:])
        m = np.sum(self.line_density * l) + np.sum(self.point_mass)
        xcg = (np.sum(self.line_density * l * mid) + np.sum(self.point_mass * s)) / m
        j = (np.sum(self.line_density * l * ((mid - xcg) ** 2 + l**2 / 12.0))
             + np.sum(self.point_mass * (s - xcg) ** 2) + np.sum(self.point_inertia))
        return float(m), float(xcg), float(j)


def table_properties(vf: VehicleFile, fuel_fraction: float) -> tuple[float, float, float, float]:
    """Mass [kg], CG [m], Jxx and Jyy [kg m^2] of the mass table at a fuel fraction.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    fuel_fraction : float
        Fuel fraction [-] (1 full, 0 empty).
    """
    mp = vf.mass_properties
    order = np.argsort(mp.fuel_fraction)
    ff = np.asarray(mp.fuel_fraction)[order]

    def at(values: list[float]) -> float:
        return float(np.interp(fuel_fraction, ff, np.asarray(values, float)[order]))

    return (at(mp.mass_kg), at(mp.cg_from_nose_mm) / 1000.0, at(mp.jxx_kgm2), at(mp.jyy_kgm2))


def mass_distribution(vf: VehicleFile, fuel_fraction: float, source: str = "") -> MassDistribution:
    """Calibrated beam mass model of the vehicle at ``fuel_fraction``.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    fuel_fraction : float
        Fuel fraction [-] (1 full, 0 empty).
    source : str, optional
        Name of the file in error messages (default empty).

    Raises
    ------
    VehicleFileError
        If the file's distribution cannot be corrected to the mass table with a positive
        factor (it is too far from the table).
    """
    st = vf.structure
    L = vf.geometry.length_m
    s = np.linspace(0.0, L, st.n_elements + 1)
    l = np.diff(s)
    mid = 0.5 * (s[:-1] + s[1:])
    mu = np.zeros(st.n_elements)
    # element overlap with a segment [a, b]: density * overlap / element length
    lo, hi = s[:-1], s[1:]

    def add_band(a: float, b: float, density: float) -> None:
        overlap = np.clip(np.minimum(hi, b) - np.maximum(lo, a), 0.0, None)
        mu[:] += density * overlap / l

    for seg in st.segment:
        add_band(seg.start_m, seg.end_m, seg.line_density_kg_m)
    # propellant settles aft under thrust: the filled part is the aft end of each tank
    table_fuel = fuel_fraction
    for tank in st.tank:
        length = tank.end_m - tank.start_m
        filled = np.clip(table_fuel, 0.0, 1.0) * length
        if filled > 0.0:
            add_band(tank.end_m - filled, tank.end_m, tank.propellant_kg / length)
    if np.any(mu <= 0.0):
        # a massless element makes the mass matrix singular: the beam needs mass everywhere
        empty = np.flatnonzero(mu <= 0.0)
        raise VehicleFileError(source or vf.vehicle.name, "structure.segment",
                               f"no mass between {lo[empty[0]]:g} m and {hi[empty[-1]]:g} m "
                               f"at fuel fraction {fuel_fraction:g}: the segments must cover "
                               "the whole body")
    pm = np.zeros(s.shape[0])
    for p in st.point_mass:
        pm[int(np.argmin(np.abs(s - p.station_m)))] += p.mass_kg

    m_t, xcg_t, jxx_t, jyy_t = table_properties(vf, fuel_fraction)
    # section rotary inertia: a thin shell's inertia about a diameter is half its polar one
    kx2 = jxx_t / m_t
    j_target = jyy_t - 0.5 * jxx_t
    u_e = (mid - xcg_t) / L
    u_n = (s - xcg_t) / L
    basis_e = [mu * u_e**k for k in range(3)]
    basis_n = [pm * u_n**k for k in range(3)]

    def moments(me: np.ndarray, mn: np.ndarray) -> np.ndarray:
        m0 = np.sum(me * l) + np.sum(mn)
        m1 = np.sum(me * l * (mid - xcg_t)) + np.sum(mn * (s - xcg_t))
        m2 = np.sum(me * l * ((mid - xcg_t) ** 2 + l**2 / 12)) + np.sum(mn * (s - xcg_t) ** 2)
        return np.array([m0, m1, m2])

    A = np.column_stack([moments(basis_e[k], basis_n[k]) for k in range(3)])
    try:
        coef = np.linalg.solve(A, np.array([m_t, 0.0, j_target]))
    except np.linalg.LinAlgError:
        coef = np.full(3, np.nan)
    if not np.all(np.isfinite(coef)):
        raise VehicleFileError(source or vf.vehicle.name, "structure.segment",
                               "the mass layout has too little mass or extent to be matched to "
                               f"the mass table at fuel fraction {fuel_fraction:g}")
    uu = np.linspace(-xcg_t / L, (L - xcg_t) / L, 201)
    factor = coef[0] + coef[1] * uu + coef[2] * uu**2
    if factor.min() <= 0.05:
        raise VehicleFileError(source or vf.vehicle.name, "structure.segment",
                               f"the mass distribution cannot be matched to the mass table at "
                               f"fuel fraction {fuel_fraction:g} with a positive correction "
                               f"(factor down to {factor.min():.2f}); revise the segments/tanks")
    mu_c = sum(coef[k] * basis_e[k] for k in range(3))
    pm_c = sum(coef[k] * basis_n[k] for k in range(3))
    # lump the section rotary inertia (mu kx^2 / 2 per length) at the nodes
    pi_n = np.zeros(s.shape[0])
    ri = 0.5 * kx2 * mu_c * l
    pi_n[:-1] += 0.5 * ri
    pi_n[1:] += 0.5 * ri
    pi_n += 0.5 * kx2 * pm_c  # point masses carry the same section radius of gyration
    return MassDistribution(stations=s, line_density=mu_c, point_mass=pm_c,
                            point_inertia=pi_n, correction=coef,
                            correction_range=(float(factor.min()), float(factor.max())))


def bending_stiffness(vf: VehicleFile, stations: np.ndarray) -> np.ndarray:
    """Element bending stiffness EI [N m^2] (file table, linear in station, at midpoints).

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    stations : numpy.ndarray
        Node stations from the nose [m].
    """
    st = vf.structure
    mid = 0.5 * (stations[:-1] + stations[1:])
    return np.interp(mid, st.stiffness_station_m, st.bending_stiffness_Nm2)


def beam_modes(vf: VehicleFile, fuel_fraction: float, n_elastic: int = 4, source: str = ""
               ) -> tuple[BeamModes, MassDistribution]:
    """Free-free bending modes of one lateral plane at ``fuel_fraction`` (the vehicle is
    axisymmetric: the other plane has the same modes). Returns the rigid-body modes too.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    fuel_fraction : float
        Fuel fraction [-] (1 full, 0 empty).
    n_elastic : int, optional
        Number of elastic modes (default 4).
    source : str, optional
        Name of the file in error messages (default empty).
    """
    md = mass_distribution(vf, fuel_fraction, source)
    ei = bending_stiffness(vf, md.stations)
    try:
        modes = free_free_modes(md.stations, ei, md.line_density, md.point_mass,
                                md.point_inertia, n_modes=2 + n_elastic)
    except np.linalg.LinAlgError as exc:
        raise VehicleFileError(source or vf.vehicle.name, "structure",
                               f"the beam model has no valid modes ({exc})") from None
    return modes, md


@dataclass(frozen=True)
class ModeSet:
    """Bending modes as the simulation uses them, tabulated on fuel fraction.

    Mode order: first bending in Y, first in Z, second in Y, second in Z, ... Vectors are
    in body axes: ``phi_*`` lateral displacement [1/kg^0.5] and ``sigma_*`` section
    rotation about body x, y, z [rad/(m kg^0.5)] per unit modal coordinate.

    Attributes
    ----------
    fuel_nodes : ndarray (n_nodes,)
        Ascending fuel fractions of the table (one node: fixed modes).
    omega : ndarray (n_nodes, n_f)
        Natural frequencies [rad/s].
    damping : ndarray (n_f,)
        Modal damping ratios.
    planes : tuple of str
        "y" or "z" per mode.
    phi_nozzle, sigma_nozzle, phi_sensor, sigma_sensor : ndarray (n_nodes, n_f, 3)
    """

    fuel_nodes: np.ndarray
    omega: np.ndarray
    damping: np.ndarray
    planes: tuple[str, ...]
    phi_nozzle: np.ndarray
    sigma_nozzle: np.ndarray
    phi_sensor: np.ndarray
    sigma_sensor: np.ndarray

    @property
    def n_modes(self) -> int:
        """Number of bending modes n_f."""
        return len(self.planes)

    @property
    def labels(self) -> tuple[str, ...]:
        """Plane and number of each mode ("y1", "z1", "y2", ...): the k-th mode of a plane
        in this order is its mode number k."""
        return mode_labels(self.planes)


def mode_labels(planes: tuple[str, ...]) -> tuple[str, ...]:
    """Labels "y1", "z1", "y2", ... of modes in the given plane order (the k-th mode of a
    plane is numbered k).

    Parameters
    ----------
    planes : tuple of str
        Plane ("y" or "z") of each mode, in order.
    """
    count: dict[str, int] = {}
    out = []
    for plane in planes:
        count[plane] = count.get(plane, 0) + 1
        out.append(f"{plane}{count[plane]}")
    return tuple(out)


def plane_vectors(plane: str, w: float, slope: float) -> tuple[np.ndarray, np.ndarray]:
    """Body-axis displacement and rotation vectors of a lateral mode at one station.

    With ``s`` the station from the nose and body x = x_cg - s: a displacement ``w(s)``
    along body y turns the section about z by ``-dw/ds``; along body z, about y by
    ``+dw/ds`` (right-hand rule). These are the paper's ``phi = [0, phi_Y, phi_Z]`` and
    ``sigma = [0, sigma_Z, sigma_Y]`` with the signs made explicit.

    Parameters
    ----------
    plane : str
        ``"y"`` or ``"z"``.
    w : float
        Mode displacement at the station (mass-normalised) [kg^-0.5].
    slope : float
        Mode slope ``dw/ds`` at the station [m^-1 kg^-0.5].
    """
    if plane == "y":
        return np.array([0.0, w, 0.0]), np.array([0.0, 0.0, -slope])
    return np.array([0.0, 0.0, w]), np.array([0.0, slope, 0.0])


def _mode_set_from_planes(fuel_nodes: np.ndarray, omega_plane: np.ndarray,
                          w_noz: np.ndarray, t_noz: np.ndarray, w_sen: np.ndarray,
                          t_sen: np.ndarray, damping: np.ndarray) -> ModeSet:
    """Assemble a :class:`ModeSet` from per-plane bending data (n_nodes, n_per_plane)."""
    n_nodes, n_pp = omega_plane.shape
    nf = 2 * n_pp
    planes = tuple("yz"[k % 2] for k in range(nf))
    arrays = {name: np.zeros((n_nodes, nf, 3)) for name in
              ("phi_nozzle", "sigma_nozzle", "phi_sensor", "sigma_sensor")}
    omega = np.zeros((n_nodes, nf))
    for i in range(n_nodes):
        for k in range(nf):
            b = k // 2
            omega[i, k] = omega_plane[i, b]
            arrays["phi_nozzle"][i, k], arrays["sigma_nozzle"][i, k] = plane_vectors(
                planes[k], w_noz[i, b], t_noz[i, b])
            arrays["phi_sensor"][i, k], arrays["sigma_sensor"][i, k] = plane_vectors(
                planes[k], w_sen[i, b], t_sen[i, b])
    return ModeSet(fuel_nodes=np.asarray(fuel_nodes, float), omega=omega,
                   damping=np.repeat(np.asarray(damping[:n_pp], float), 2), planes=planes,
                   **arrays)


def beam_mode_set(vf: VehicleFile, source: str = "") -> ModeSet:
    """The vehicle's bending modes from its beam model (``[modes] source = "beam"``).

    ``variation = "fixed"``: the modes at ``reference_fuel_fraction`` for the whole flight
    (the paper's choice). ``"fuel"``: modes at every fuel fraction of the mass table,
    interpolated along the flight; each mode keeps the sign of the previous node's shape.
    ``shape_scale`` multiplies each mode's shape and slopes (a calibration of its modal
    gain; equivalent to a generalised mass of ``1 / scale^2`` in the beam's normalisation).

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    source : str, optional
        Name of the file in error messages (default empty).
    """
    cfg = vf.modes
    n_pp = cfg.modes_per_plane
    if cfg.variation == "fixed":
        nodes = np.array([cfg.reference_fuel_fraction])
    else:
        nodes = np.sort(np.asarray(vf.mass_properties.fuel_fraction, float))
    g = vf.geometry
    out = {k: np.zeros((nodes.shape[0], n_pp)) for k in ("om", "wn", "tn", "ws", "ts")}
    prev_shapes = None
    for i, f in enumerate(nodes):
        modes, _ = beam_modes(vf, float(f), n_elastic=n_pp, source=source)
        shapes = modes.shapes[2:2 + n_pp].copy()
        slopes = modes.slopes[2:2 + n_pp].copy()
        if prev_shapes is not None:
            for k in range(n_pp):
                if np.dot(shapes[k], prev_shapes[k]) < 0.0:
                    shapes[k], slopes[k] = -shapes[k], -slopes[k]
        prev_shapes = shapes
        wn, tn = sample(modes.stations, shapes, slopes, g.nozzle_station_m)
        ws, ts = sample(modes.stations, shapes, slopes, g.sensor_station_m)
        scale = np.ones(n_pp) if cfg.shape_scale is None else np.asarray(cfg.shape_scale)
        out["om"][i] = modes.omega[2:2 + n_pp]
        out["wn"][i], out["tn"][i] = wn * scale, tn * scale
        out["ws"][i], out["ts"][i] = ws * scale, ts * scale
    return _mode_set_from_planes(nodes, out["om"], out["wn"], out["tn"], out["ws"], out["ts"],
                                 np.asarray(cfg.damping))
