"""Modal analysis job: the vehicle's free-free bending modes at a fuel fraction."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from flexlv.errors import VehicleFileError
from flexlv.model.beam import sample
from flexlv.model.prepared import Vehicle, as_vehicle
from flexlv.model.schema import VehicleFile
from flexlv.model.structure import MassDistribution, beam_modes, table_properties
from flexlv.validation import checked_arguments


@dataclass(frozen=True)
class ModalAnalysisResult:
    """Bending modes of one vehicle at one fuel fraction, in both lateral planes.

    Attributes
    ----------
    vehicle : str
        Vehicle name.
    fuel_fraction : float
        Fuel fraction of the analysis [-].
    stations : ndarray (n_nodes,)
        Beam node stations from the nose [m].
    omega : ndarray (n,)
        Natural frequencies of the plane's modes, rigid-body modes first [rad/s].
    shapes, slopes : ndarray (n, n_nodes)
        Displacement [1/kg^0.5] and slope [1/(m kg^0.5)] of each mode: the beam's
        mass-normalised shapes times ``[modes] shape_scale`` (the modal-gain calibration;
        1 by default), i.e. what the simulation flies.
    damping : ndarray (n_elastic,)
        Damping ratio of each bending mode (from the vehicle file).
    sensor_station, nozzle_station : float
        [m] from the nose.
    orthonormality_error : float
        ``max |Phi^T M Phi - I|`` of the finite-element solution (before any scale).
    mass : MassDistribution
        The calibrated mass model.
    """

    vehicle: str
    fuel_fraction: float
    stations: np.ndarray = field(repr=False)
    omega: np.ndarray
    shapes: np.ndarray = field(repr=False)
    slopes: np.ndarray = field(repr=False)
    damping: np.ndarray
    sensor_station: float
    nozzle_station: float
    orthonormality_error: float
    mass: MassDistribution = field(repr=False)
    table_mass: tuple[float, float, float, float] = field(repr=False)

    @property
    def n_rigid(self) -> int:
        """Number of rigid-body modes per plane (2: translation and rotation)."""
        return 2

    def elastic_modes(self) -> list[dict]:
        """One record per elastic mode and plane (the ``modes.json`` entries)."""
        out = []
        n_el = self.omega.shape[0] - self.n_rigid
        for b in range(n_el):
            k = self.n_rigid + b
            ws, ts = sample(self.stations, self.shapes[k:k + 1], self.slopes[k:k + 1],
                            self.sensor_station)
            wn, tn = sample(self.stations, self.shapes[k:k + 1], self.slopes[k:k + 1],
                            self.nozzle_station)
            for plane in ("y", "z"):
                out.append({
                    "mode": len(out) + 1,
                    "bending_order": b + 1,
                    "plane": plane,
                    "frequency_hz": float(self.omega[k] / (2 * np.pi)),
                    "damping": float(self.damping[b]) if b < len(self.damping) else None,
                    "phi_sensor": float(ws[0]),
                    "sigma_sensor": float(ts[0]),
                    "phi_nozzle": float(wn[0]),
                    "sigma_nozzle": float(tn[0]),
                })
        return out

    def to_dict(self) -> dict:
        """JSON-ready summary (``modes.json``)."""
        m, xcg, j = self.mass.totals()
        return {
            "vehicle": self.vehicle,
            "fuel_fraction": self.fuel_fraction,
            "units": {"frequency": "Hz", "phi": "1/kg^0.5 (mass-normalised)",
                      "sigma": "d(phi)/d(station) 1/(m kg^0.5), station from the nose"},
            "sensor_station_m": self.sensor_station,
            "nozzle_station_m": self.nozzle_station,
            "rigid_body_frequencies_hz": [float(w / (2 * np.pi)) for w in
                                          self.omega[:self.n_rigid]],
            "modes": self.elastic_modes(),
            "orthonormality_error": self.orthonormality_error,
            "mass_model": {
                "mass_kg": m, "cg_from_nose_m": xcg, "jyy_beam_kgm2": j,
                "table_mass_kg": self.table_mass[0],
                "table_cg_from_nose_m": self.table_mass[1],
                "table_jyy_kgm2": self.table_mass[3],
                "correction_factor_range": list(self.mass.correction_range),
            },
        }

    def to_pandas(self) -> pd.DataFrame:
        """Mode shapes and slopes along the length (one column per mode)."""
        cols: dict[str, np.ndarray] = {"station_m": self.stations}
        for b in range(self.omega.shape[0] - self.n_rigid):
            k = self.n_rigid + b
            cols[f"phi{b + 1}_per_sqrt_kg"] = self.shapes[k]
            cols[f"sigma{b + 1}_per_m_sqrt_kg"] = self.slopes[k]
        return pd.DataFrame(cols)


@checked_arguments(minimum={"n_elastic": 1})
def modal_analysis(vehicle: Vehicle | VehicleFile | str | Path, fuel_fraction: float | None = None,
                   n_elastic: int | None = None) -> ModalAnalysisResult:
    """Free-free bending modes of a vehicle's beam model.

    Parameters
    ----------
    vehicle : Vehicle, VehicleFile, str or Path
        Prepared vehicle (or validated file, bundled name, path); it needs a
        ``[structure]`` section.
    fuel_fraction : float, optional
        Default: ``modes.reference_fuel_fraction`` (the condition of the paper's modes).
    n_elastic : int, optional
        Number of bending modes per plane; default ``modes.modes_per_plane``.

    Raises
    ------
    VehicleFileError
        If the vehicle has no structural model or the fraction is outside [0, 1].
    """
    v = as_vehicle(vehicle)
    vf, source = v.file, v.source
    if vf.structure is None:
        raise VehicleFileError(source or vf.vehicle.name, "structure",
                               "no [structure] section: this vehicle has no beam model")
    cfg = vf.modes
    f = cfg.reference_fuel_fraction if (fuel_fraction is None and cfg) else fuel_fraction
    f = 1.0 if f is None else float(f)
    if not 0.0 <= f <= 1.0:
        raise VehicleFileError(source or vf.vehicle.name, "fuel",
                               f"fuel fraction {f:g} outside [0, 1]")
    n_el = n_elastic or (cfg.modes_per_plane if cfg else 2)
    modes, md = beam_modes(vf, f, n_elastic=n_el, source=source)
    damping = np.asarray(cfg.damping if cfg else [], float)
    # the shapes as the simulation flies them: the beam's, times [modes] shape_scale
    scale = np.ones(modes.omega.shape[0])
    if cfg is not None and cfg.shape_scale is not None:
        k = min(len(cfg.shape_scale), n_el)
        scale[2:2 + k] = cfg.shape_scale[:k]
    return ModalAnalysisResult(
        vehicle=vf.vehicle.name, fuel_fraction=f, stations=modes.stations, omega=modes.omega,
        shapes=modes.shapes * scale[:, None], slopes=modes.slopes * scale[:, None],
        damping=damping,
        sensor_station=vf.geometry.sensor_station_m, nozzle_station=vf.geometry.nozzle_station_m,
        orthonormality_error=modes.orthonormality_error(), mass=md,
        table_mass=table_properties(vf, f))
