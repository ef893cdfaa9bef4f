"""Monte-Carlo campaigns: dispersed parameters, one pure function per run, robustness search.

A campaign is a :class:`CampaignSpec` (TOML or Python). Run ``i`` draws its factors from the
random stream ``numpy.random.default_rng(SeedSequence([seed, i]))`` and flies the nonlinear
flexible vehicle with them (:func:`run_member`): its record depends on ``(spec, i)`` only,
never on the worker, the order or the machine. Execution and the on-disk store live in
:mod:`flexlv.analysis.execution` and :mod:`flexlv.analysis.store`.

The paper (end of Nonlinear Simulation) varies "the modal frequencies and mode shapes" and
finds the elliptic filter stable up to +-34 %, the double notch only up to +-3 %;
:func:`robustness_threshold` searches that limit by bisection.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import functools
import json
import logging
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from flexlv.analysis.filters import BendingFilter
from flexlv.analysis.simulate import (
    SimulationOptions,
    disturbed_records,
    initial_conditions,
    simulation_settings,
)
from flexlv.core.engine import run_flight
from flexlv.core.outputs import METRIC_NAMES, run_metrics
from flexlv.core.params import FlightComputerParams, SimulationSettings, VehicleParams
from flexlv.errors import FlexlvInputError
from flexlv.flight.outcome import Outcome, classify_flight
from flexlv.flight.step import INTEGRATORS, plant_substeps
from flexlv.model.prepared import Vehicle, as_vehicle, prepare_vehicle
from flexlv.model.structure import mode_labels
from flexlv.units import DEG
from flexlv.validation import is_finite_number, is_integer

if TYPE_CHECKING:
    from flexlv.linear.robustness import LinearRobustnessResult

#: Dispersion names: kind ("scale": parameter x (1 + d); "offset": parameter + d in the
#: unit of the name) and what they act on. ``mode_frequencies`` and ``mode_shapes`` expand
#: to one factor per bending mode number (both planes together: an axisymmetric vehicle);
#: a mode's number comes from its label (mode k in plane y or z), never its position.
DISPERSIONS: dict[str, tuple[str, str]] = {
    "mode_frequencies": ("scale", "natural frequency of each bending mode"),
    "mode_shapes": ("scale", "phi and sigma of each bending mode at nozzle and sensor"),
    "mode_damping": ("scale", "damping ratio of all bending modes"),
    "normal_force": ("scale", "normal-force coefficient table C_N"),
    "axial_force": ("scale", "axial-force coefficient table C_A"),
    "center_of_pressure_m": ("offset", "centre-of-pressure station [m], + aft"),
    "cg_m": ("offset", "CG station [m] at every fuel node, + aft"),
    "inertia": ("scale", "Jxx, Jyy, Jzz at every fuel node"),
    "thrust": ("scale", "thrust of every engine"),
    "wind_speed": ("scale", "wind speed (the whole profile)"),
    "wind_direction_deg": ("offset", "wind direction [deg], turned about the vertical"),
    "engine_misalignment_deg": ("offset", "thrust misalignment of each engine axis [deg]"),
    "gyro_bias_deg_s": ("offset", "rate-gyro bias of each body axis [deg/s]"),
    "actuator_frequency": ("scale", "TVC servo natural frequency"),
    "actuator_damping": ("scale", "TVC servo damping ratio"),
    "actuator_rate_limit": ("scale", "TVC servo rate limit"),
    # couplings beyond the paper (issue 14): act only where the vehicle couples them
    "slosh_frequency": ("scale", "slosh natural frequency of every tank mode"),
    "slosh_mass": ("scale", "sloshing mass of every tank mode"),
    "slosh_damping": ("scale", "slosh damping ratio of every tank mode"),
    "engine_inertia": ("scale", "engine inertia about the gimbal (tail-wags-dog)"),
    # faults and disturbances (issue 15): each run draws its own streams from (seed, i)
    "turbulence_intensity": ("scale", "Dryden turbulence (moderate, MIL-F-8785C) "
                             "intensities; switches turbulence on"),
    "gust_altitude_m": ("offset", "peak altitude of the campaign's 1-cosine gust [m], "
                        "from 11,000 m"),
    "sensor_noise": ("scale", "every IMU noise level of [sensors]; switches them on"),
    "engine_out": ("offset", "an engine failure: engine drawn uniformly, time |d| [s]"),
}
#: The campaign's 1-cosine gust (``gust_altitude_m``): peak 9 m/s, half-length 150 m,
#: from the west, peak at 11,000 m + d (assumption: the size of the discrete gust that
#: NASA/TM-2008-215633 embeds in its synthetic design profiles; Falcon 9 meets max q near
#: 11 km).
CAMPAIGN_GUST = (9.0, 150.0, 11000.0, 270.0)
DISTRIBUTIONS = ("uniform", "normal", "list")


@dataclass(frozen=True)
class Dispersion:
    """One dispersed quantity of a campaign.

    Attributes
    ----------
    name : str
        A key of :data:`DISPERSIONS`.
    distribution : str
        "uniform": ``d ~ U(-half_width, +half_width)``; "normal": ``d ~ N(mean, sigma)``;
        "list": ``d = values[i % len(values)]`` for run ``i`` (a deterministic sweep).
    half_width, sigma, mean : float
        Parameters of the distribution (relative for "scale" names, in the name's unit
        for "offset" names).
    values : tuple of float
        The sweep of "list".
    corners : bool
        "uniform" only: the first runs of the campaign are the corners of the box (every
        combination of +-half_width over all factors with ``corners``), the rest random.
    """

    name: str
    distribution: str = "uniform"
    half_width: float = 0.0
    sigma: float = 0.0
    mean: float = 0.0
    values: tuple[float, ...] = ()
    corners: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or self.name not in DISPERSIONS:
            raise ValueError(f"dispersion name {self.name!r}: choose one of "
                             f"{', '.join(DISPERSIONS)}")
        for fname in ("half_width", "sigma", "mean"):
            if not is_finite_number(getattr(self, fname)):
                raise ValueError(f"dispersion {self.name}: {fname} must be a finite number, "
                                 f"got {getattr(self, fname)!r}")
        if not isinstance(self.values, tuple | list) or not all(
                is_finite_number(v) for v in self.values):
            raise ValueError(f"dispersion {self.name}: values must be a list of finite "
                             f"numbers, got {self.values!r}")
        object.__setattr__(self, "values", tuple(float(v) for v in self.values))
        if not isinstance(self.corners, bool):
            raise ValueError(f"dispersion {self.name}: corners must be true or false, got "
                             f"{self.corners!r}")
        if not isinstance(self.distribution, str) or self.distribution not in DISTRIBUTIONS:
            raise ValueError(f"dispersion {self.name}: distribution {self.distribution!r}: "
                             f"choose one of {', '.join(DISTRIBUTIONS)}")
        if self.distribution == "list" and not self.values:
            raise ValueError(f"dispersion {self.name}: distribution 'list' needs values")
        for fname in ("half_width", "sigma", "mean"):
            object.__setattr__(self, fname, float(getattr(self, fname)))
        if min(self.half_width, self.sigma) < 0.0:
            raise ValueError(f"dispersion {self.name}: half_width and sigma must be finite "
                             "and >= 0")
        if DISPERSIONS[self.name][0] == "scale" and self.distribution == "uniform" \
                and self.half_width >= 1.0:
            raise ValueError(f"dispersion {self.name}: a relative half_width must be < 1 "
                             "(a factor 1 - half_width must stay positive)")
        if DISPERSIONS[self.name][0] == "scale":
            # a scale factor 1 + d must stay positive: no negative inertia, thrust, frequency
            if self.distribution == "list" and min(self.values) <= -1.0:
                raise ValueError(f"dispersion {self.name}: relative values must be > -1 (the "
                                 f"factor 1 + value must stay positive), got {min(self.values)}")
            if self.distribution == "normal" and self.mean - 6.0 * self.sigma <= -1.0:
                raise ValueError(f"dispersion {self.name}: mean - 6 sigma must be > -1 (the "
                                 "factor 1 + d must stay positive in every draw)")


@dataclass(frozen=True)
class CampaignSpec:
    """A Monte-Carlo campaign (immutable; ``to_dict`` is what workers receive).

    Attributes
    ----------
    vehicle : str or Vehicle
        Bundled vehicle name or absolute path of a vehicle file, or a prepared vehicle
        (workers receive its name or path and prepare it once per process).
    bending_filter : BendingFilter or str
        Filter of the flight computer: a value (serialised with its coefficients, so
        workers fly exactly it) or the name of one of the vehicle's filters.
    runs : int
        Number of runs.
    seed : int
        Campaign seed; run ``i`` uses the stream ``SeedSequence([seed, i])``.
    dispersions : tuple of Dispersion
    t_final_s : float or None
        End of each flight [s] (default: end of the fuel schedule).
    substeps : int or None
        RK4 steps per flight-computer period, forced for every run; None (default): each
        run takes the step chosen for accuracy on its own dispersed record
        (:func:`flexlv.flight.step.plant_substeps`).
    check_after_s : float
        Attitude errors count from this time [s] (the paper's guidance starts at 10 s).
    step_refinement : int
        Each run's step divided by this (the step check of :func:`run_campaign` re-flies a
        sample with 2; 1 for the campaign itself).
    integrator : {"exponential", "rk4"}
        Plant integrator of every run (``SimulationOptions.integrator``; default: the
        bending modes on their exact flow, decision #65).
    """

    vehicle: str | Vehicle = "falcon9"
    bending_filter: BendingFilter | str = "elliptic"
    runs: int = 100
    seed: int = 0
    dispersions: tuple[Dispersion, ...] = ()
    t_final_s: float | None = None
    substeps: int | None = None
    check_after_s: float = 10.0
    step_refinement: int = 1
    integrator: str = "exponential"

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {sorted(INTEGRATORS)}, got "
                             f"{self.integrator!r}")
        for name in ("runs", "seed", "step_refinement"):
            value = getattr(self, name)
            if not is_integer(value):
                raise ValueError(f"{name} must be an integer, got {value!r}")
        if self.substeps is not None and not is_integer(self.substeps):
            raise ValueError(f"substeps must be an integer or None, got {self.substeps!r}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.runs < 1:
            raise ValueError("runs must be >= 1")
        if self.substeps is not None and self.substeps < 1:
            raise ValueError("substeps must be >= 1")
        if self.step_refinement < 1:
            raise ValueError("step_refinement must be >= 1")
        for name in ("t_final_s", "check_after_s"):
            value = getattr(self, name)
            if value is None and name == "t_final_s":
                continue
            if not is_finite_number(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self.t_final_s is not None and self.t_final_s <= 0.0:
            raise ValueError(f"t_final_s must be > 0, got {self.t_final_s}")
        if self.check_after_s < 0.0:
            raise ValueError(f"check_after_s must be >= 0, got {self.check_after_s}")
        if not isinstance(self.dispersions, tuple | list) or not all(
                isinstance(d, Dispersion) for d in self.dispersions):
            raise ValueError(f"dispersions must be a tuple of Dispersion, got "
                             f"{self.dispersions!r}")
        object.__setattr__(self, "dispersions", tuple(self.dispersions))
        if not isinstance(self.bending_filter, BendingFilter | str):
            raise ValueError("bending_filter must be a BendingFilter or a filter name, got "
                             f"{self.bending_filter!r}")
        if not isinstance(self.vehicle, Vehicle | str):
            raise ValueError(f"vehicle must be a Vehicle, a bundled name or a path, got "
                             f"{self.vehicle!r}")

    @property
    def vehicle_key(self) -> str:
        """How workers name the vehicle: the bundled name or the file path."""
        if isinstance(self.vehicle, Vehicle):
            if not self.vehicle.key:
                raise ValueError("a campaign needs a vehicle read from a file (its workers "
                                 "prepare it from its path)")
            return self.vehicle.key
        return str(self.vehicle)

    @property
    def filter_name(self) -> str:
        """Name of the bending filter."""
        f = self.bending_filter
        return f.name if isinstance(f, BendingFilter) else str(f)

    def to_dict(self) -> dict:
        """JSON-able form (what the store keeps and workers receive)."""
        d = {k: v for k, v in self.__dict__.items() if k not in ("vehicle", "bending_filter",
                                                                "dispersions")}
        d["vehicle"] = self.vehicle_key
        f = self.bending_filter
        d["bending_filter"] = f.to_dict() if isinstance(f, BendingFilter) else f
        d["dispersions"] = [asdict(x) | {"values": list(x.values)} for x in self.dispersions]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> CampaignSpec:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            A campaign as written by :meth:`to_dict`.
        """
        d = dict(d)
        disp = tuple(Dispersion(**(dict(x) | {"values": tuple(x.get("values", ()))}))
                     for x in d.pop("dispersions", ()))
        if isinstance(d.get("bending_filter"), dict):
            d["bending_filter"] = BendingFilter.from_dict(d["bending_filter"])
        return cls(dispersions=disp, **d)

    @classmethod
    def from_toml(cls, path: str | Path) -> CampaignSpec:
        """Read a campaign file (``[campaign]`` and ``[[dispersion]]`` tables), validated
        and checked against its vehicle: :func:`flexlv.analysis.campaign_file.read_campaign_file`.

        Parameters
        ----------
        path : str or pathlib.Path
            Path of the campaign TOML file.

        Raises
        ------
        CampaignFileError
            Naming the file and the first offending field.
        """
        from flexlv.analysis.campaign_file import read_campaign_file

        return read_campaign_file(path)


def paper_dispersions(spread: float) -> tuple[Dispersion, ...]:
    """The paper's campaign: modal frequencies and mode shapes uniform within +-spread
    (relative), varied together, with the corners of the box first.

    Parameters
    ----------
    spread : float
        Relative half-width of the uniform dispersion (0.1 for +-10 %) [-].
    """
    return (Dispersion("mode_frequencies", "uniform", half_width=spread, corners=True),
            Dispersion("mode_shapes", "uniform", half_width=spread, corners=True))


# ------------------------------------------------------------------------------------------
# Factors of one run
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Factor:
    """One drawn factor of a run: which dispersion, on which component, under which column.

    Attributes
    ----------
    dispersion : str
        A key of :data:`DISPERSIONS`.
    component : int
        Bending mode number (1, 2, ... for ``mode_*``), gimbal axis index (``2 i`` mu,
        ``2 i + 1`` eta of engine i, for the misalignment), body axis (0 p, 1 q, 2 r, for
        the gyro bias); 0 for a dispersion with one component.
    column : str
        Its column in ``runs.csv`` (unit in the name).
    """

    dispersion: str
    component: int
    column: str


def dispersion_factors(d: Dispersion, n_modes_per_plane: int, n_engines: int
                       ) -> list[Factor]:
    """The factors a dispersion expands to, in draw order.

    Parameters
    ----------
    d : Dispersion
        The dispersion to expand.
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    if d.name == "mode_frequencies":
        return [Factor(d.name, k + 1, f"mode{k + 1}_frequency_rel")
                for k in range(n_modes_per_plane)]
    if d.name == "mode_shapes":
        return [Factor(d.name, k + 1, f"mode{k + 1}_shape_rel")
                for k in range(n_modes_per_plane)]
    if d.name == "engine_misalignment_deg":
        return [Factor(d.name, 2 * i + j, f"misalign_{a}{i}_deg")
                for i in range(n_engines) for j, a in enumerate(("mu", "eta"))]
    if d.name == "gyro_bias_deg_s":
        return [Factor(d.name, j, f"gyro_bias_{a}_deg_s") for j, a in enumerate("pqr")]
    if d.name == "engine_out":
        return [Factor(d.name, 0, "engine_out_engine"), Factor(d.name, 1, "engine_out_t_s")]
    column = d.name if DISPERSIONS[d.name][0] == "offset" else f"{d.name}_rel"
    return [Factor(d.name, 0, column)]


def factor_columns(spec: CampaignSpec, n_modes_per_plane: int, n_engines: int) -> list[str]:
    """All factor columns of a campaign, in draw order.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    return [f.column for d in spec.dispersions
            for f in dispersion_factors(d, n_modes_per_plane, n_engines)]


def corner_factors(spec: CampaignSpec, n_modes_per_plane: int, n_engines: int
                   ) -> list[Factor]:
    """The factors whose corners (+-half_width) are the campaign's first ``2^m`` runs.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    return [f for d in spec.dispersions if d.distribution == "uniform" and d.corners
            for f in dispersion_factors(d, n_modes_per_plane, n_engines)]


def draw_factors(spec: CampaignSpec, index: int, n_modes_per_plane: int, n_engines: int
                 ) -> tuple[int, dict[Factor, float]]:
    """Per-run seed and factor values of run ``index`` (pure in ``(spec, index)``).

    Factors are drawn in the order of ``spec.dispersions`` and of their components from
    ``default_rng(SeedSequence([seed, index]))``; the corners of the "uniform, corners"
    factors come first: for ``index < 2^m`` (m such factors) bit j of ``index`` picks the
    sign of factor j.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    index : int
        Run index within the campaign (0-based).
    n_modes_per_plane : int
        Number of bending modes per lateral plane.
    n_engines : int
        Number of gimballed engines.
    """
    ss = np.random.SeedSequence([int(spec.seed), int(index)])
    run_seed = int(ss.generate_state(1, dtype=np.uint32)[0])
    rng = np.random.default_rng(ss)
    corner = corner_factors(spec, n_modes_per_plane, n_engines)
    is_corner = index < 2 ** len(corner) if corner else False
    out: dict[Factor, float] = {}
    for d in spec.dispersions:
        for f in dispersion_factors(d, n_modes_per_plane, n_engines):
            if f.column == "engine_out_engine":  # the failing engine: uniform over all
                out[f] = float(rng.integers(n_engines))
                continue
            if d.distribution == "uniform":
                u = float(rng.uniform(-d.half_width, d.half_width))  # always drawn: stable streams
                if is_corner and d.corners:
                    bit = (index >> corner.index(f)) & 1
                    u = d.half_width if bit else -d.half_width
            elif d.distribution == "normal":
                u = float(rng.normal(d.mean, d.sigma))
            else:
                u = float(d.values[index % len(d.values)])
            out[f] = abs(u) if f.column == "engine_out_t_s" else u
    return run_seed, out


def mode_numbers(planes: tuple[str, ...]) -> np.ndarray:
    """Bending mode number of each mode of a canonical :class:`ModeSet` order (from its
    labels: "y2" is mode 2), so a dispersion of mode k moves mode k in both planes.

    Parameters
    ----------
    planes : tuple of str
        Plane ("y" or "z") of each bending mode, in the canonical mode order.
    """
    # from the labels directly (as flexlv.linear.robustness.mode_numbers_from_planes):
    # flexlv.linear pulls in python-control, 0.7 s of each campaign worker's start
    return np.array([int(label[1:]) for label in mode_labels(tuple(planes))], int)


def apply_factors(p, factors: dict[Factor, float], numbers: np.ndarray | None = None):
    """A copy of the vehicle record ``p`` (VehicleParams) with the factors applied.

    Parameters
    ----------
    p : VehicleParams
        Nominal record.
    factors : dict of Factor -> float
        From :func:`draw_factors` (relative for "scale" dispersions, the name's unit for
        "offset" ones).
    numbers : ndarray of int, optional
        Bending mode number of each mode of ``p`` (:func:`mode_numbers` of the vehicle's
        mode planes); a mode-k factor acts on every mode numbered k, in both planes.
    """
    rep = {}
    nf = p.n_modes
    numbers = np.arange(1, nf + 1) if numbers is None else np.asarray(numbers)
    f_scale = np.ones(nf)
    s_scale = np.ones(nf)
    zeta = 1.0
    cn = ca = inertia = thrust = wind_speed = 1.0
    xcp = cg = wind_dir = 0.0
    off = np.zeros(2 * p.engine_lambda.shape[0])
    bias = np.zeros(3)
    act = {"actuator_frequency": 1.0, "actuator_damping": 1.0, "actuator_rate_limit": 1.0}
    for f, value in factors.items():
        name = f.dispersion
        if name == "mode_frequencies":
            f_scale[numbers == f.component] += value
        elif name == "mode_shapes":
            s_scale[numbers == f.component] += value
        elif name == "mode_damping":
            zeta += value
        elif name == "normal_force":
            cn += value
        elif name == "axial_force":
            ca += value
        elif name == "center_of_pressure_m":
            xcp += value
        elif name == "cg_m":
            cg += value
        elif name == "inertia":
            inertia += value
        elif name == "thrust":
            thrust += value
        elif name == "wind_speed":
            wind_speed += value
        elif name == "wind_direction_deg":
            wind_dir += value
        elif name == "engine_misalignment_deg":
            off[f.component] = value * DEG
        elif name == "gyro_bias_deg_s":
            bias[f.component] = value * DEG
        elif name in act:
            act[name] += value
    if nf:
        rep["mode_omega"] = p.mode_omega * f_scale[None, :]
        for name in ("phi_nozzle", "sigma_nozzle", "phi_sensor", "sigma_sensor"):
            rep[name] = getattr(p, name) * s_scale[None, :, None]
        rep["mode_zeta"] = p.mode_zeta * zeta
    present = {f.dispersion for f in factors}
    if "normal_force" in present:
        rep["aero_cn"] = p.aero_cn * cn
    if "axial_force" in present:
        rep["aero_ca"] = p.aero_ca * ca
    if "center_of_pressure_m" in present:
        rep["aero_xcp"] = p.aero_xcp + xcp
    if "cg_m" in present:
        rep["xcg_nodes"] = p.xcg_nodes + cg
    if "inertia" in present:
        rep["inertia_nodes"] = p.inertia_nodes * inertia
    if "thrust" in present:
        rep["thrust_vac"] = p.thrust_vac * thrust
        rep["exit_area"] = p.exit_area * thrust
    wind = p.wind_ned.copy()
    if "wind_speed" in present:
        wind = wind * wind_speed
    if "wind_direction_deg" in present:
        a = wind_dir * DEG
        c, s = np.cos(a), np.sin(a)
        wind = np.column_stack([c * wind[:, 0] - s * wind[:, 1],
                                s * wind[:, 0] + c * wind[:, 1], wind[:, 2]])
    rep["wind_ned"] = np.ascontiguousarray(wind)
    rep["gimbal_offset"] = off
    rep["gyro_bias"] = bias
    if "actuator_frequency" in present:
        rep["act_wn"] = p.act_wn * act["actuator_frequency"]
    if "actuator_damping" in present:
        rep["act_zeta"] = p.act_zeta * act["actuator_damping"]
    if "actuator_rate_limit" in present:
        rep["act_rate_limit"] = p.act_rate_limit * act["actuator_rate_limit"]
    rep.update(_coupling_factors(p, factors))
    return p._replace(**rep)


def _coupling_factors(p, factors: dict[Factor, float]) -> dict:
    """The record fields of the slosh and tail-wags-dog dispersions: the frequency scales
    ``kappa`` by ``(1 + d)^2`` (``omega^2 = a kappa``), mass, damping and engine inertia
    scale by ``1 + d``."""
    scale = {"slosh_frequency": 1.0, "slosh_mass": 1.0, "slosh_damping": 1.0,
             "engine_inertia": 1.0}
    for f, value in factors.items():
        if f.dispersion in scale:
            scale[f.dispersion] += value
    present = {f.dispersion for f in factors}
    rep = {}
    if "slosh_frequency" in present:
        rep["slosh_kappa"] = p.slosh_kappa * scale["slosh_frequency"] ** 2
    if "slosh_mass" in present:
        rep["slosh_mass"] = p.slosh_mass * scale["slosh_mass"]
    if "slosh_damping" in present:
        rep["slosh_zeta"] = p.slosh_zeta * scale["slosh_damping"]
    if "engine_inertia" in present:
        rep["engine_inertia"] = p.engine_inertia * scale["engine_inertia"]
    return rep


# ------------------------------------------------------------------------------------------
# One run
# ------------------------------------------------------------------------------------------


#: Vehicles prepared in this process, by campaign key (bundled name or file path): each
#: worker process prepares a campaign's vehicle once; the driver registers the one it has.
_VEHICLES: dict[str, Vehicle] = {}


def _vehicle(key: str) -> Vehicle:
    if key not in _VEHICLES:
        _VEHICLES[key] = prepare_vehicle(key)
    return _VEHICLES[key]


#: Flight-computer records a campaign's driver handed to this process, by (vehicle key,
#: filter name in lower case): a worker that has its campaign's record designs no filter.
_FLIGHT_COMPUTERS: dict[tuple[str, str], FlightComputerParams] = {}


def _flight_computer(v: Vehicle, bending_filter: BendingFilter | str) -> FlightComputerParams:
    """The flight computer of ``v`` flying ``bending_filter``: for a filter name, the one
    handed over by the driver (:func:`seed_worker`) if any; else built here."""
    if isinstance(bending_filter, str):
        fcp = _FLIGHT_COMPUTERS.get((v.key, bending_filter.lower()))
        if fcp is not None:
            return fcp
    return v.flight_computer(bending_filter)


def seed_worker(vehicle: Vehicle, bending_filter: str, fcp: FlightComputerParams) -> None:
    """Start of a local campaign worker: take the driver's prepared vehicle and flight
    computer (values, so the worker neither prepares the vehicle nor designs the filter:
    scipy.signal is not even imported), then :func:`warm_up` on them.

    A run stays a pure function of ``(spec, index)``: the values are those the worker
    would build from the spec itself, pickled exactly.

    Parameters
    ----------
    vehicle : Vehicle
        The campaign's prepared vehicle.
    bending_filter : str
        The campaign's filter name.
    fcp : FlightComputerParams
        ``vehicle.flight_computer(bending_filter)``.
    """
    register_vehicle(vehicle)
    _FLIGHT_COMPUTERS[(vehicle.key, bending_filter.lower())] = fcp
    warm_up(vehicle.key, bending_filter)


def register_vehicle(vehicle: Vehicle) -> None:
    """Make a prepared vehicle known to this process's campaigns (no second preparation).

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle.
    """
    if vehicle.key:
        _VEHICLES.setdefault(vehicle.key, vehicle)


class CampaignSetup(NamedTuple):
    """The nominal records of a campaign, built once per process."""

    spec: CampaignSpec
    vehicle: Vehicle
    params: VehicleParams
    flight_computer: FlightComputerParams
    settings: SimulationSettings
    mode_numbers: np.ndarray
    n_modes_per_plane: int
    options: SimulationOptions
    reference_modal_amplitude: float

    @property
    def n_engines(self) -> int:
        """Number of engines."""
        return int(self.params.engine_lambda.shape[0])


@functools.lru_cache(maxsize=8)
def campaign_setup(spec_json: str) -> CampaignSetup:
    """Nominal records of a campaign (canonical JSON of its spec), built once per process."""
    spec = CampaignSpec.from_dict(json.loads(spec_json))
    v = _vehicle(spec.vehicle_key)
    p = v.params
    fcp = _flight_computer(v, spec.bending_filter)
    t_final = p.burn_time if spec.t_final_s is None else float(spec.t_final_s)
    opts = SimulationOptions(substeps=spec.substeps, integrator=spec.integrator)
    settings = simulation_settings(opts, t_final, p, fcp.dt)
    planes = v.modes.planes if v.modes is not None else ()
    numbers = mode_numbers(planes)
    setup = CampaignSetup(spec, v, p, fcp, settings, numbers,
                          int(numbers.max()) if numbers.size else 0, opts, float("nan"))
    # the nominal (undispersed) flight of the same filter and step: the reference level of
    # the bending oscillation that a dispersed run is judged against
    nominal = _fly(setup, {})
    reference = classify_flight(nominal.times, nominal.states, nominal.params, opts.outcome,
                                nominal.status).oscillation_amplitude
    return setup._replace(reference_modal_amplitude=float(reference))


class _Flight(NamedTuple):
    params: VehicleParams
    times: np.ndarray
    states: np.ndarray
    errors: np.ndarray
    status: int
    substeps: int


def disturbance_options(spec: CampaignSpec, factors: dict[Factor, float], index: int,
                        t_final: float) -> SimulationOptions | None:
    """The faults and disturbances of run ``index`` as simulation options (turbulence,
    gust, sensor noise, engine-out: streams from ``(spec.seed, index)``), or None when the
    campaign disperses none of them.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    factors : dict of Factor -> float
        The run's factors (:func:`draw_factors`).
    index : int
        Run index (the member of the random streams).
    t_final : float
        End of the flight [s].
    """
    from flexlv.model.engines import EngineFailure
    from flexlv.model.wind import Gust

    kw: dict = {}
    for f, value in factors.items():
        if f.dispersion == "turbulence_intensity":
            kw.update(turbulence="dryden", turbulence_scale=1.0 + value)
        elif f.dispersion == "gust_altitude_m":
            a, d, h, direction = CAMPAIGN_GUST
            kw["gust"] = Gust(a, d, h + value, direction)
        elif f.dispersion == "sensor_noise":
            kw.update(sensor_noise=True, sensor_noise_scale=1.0 + value)
    eo = {f.column: v for f, v in factors.items() if f.dispersion == "engine_out"}
    if eo:
        kw["engine_out"] = (EngineFailure(int(eo["engine_out_engine"]),
                                          float(eo["engine_out_t_s"])),)
    if not kw:
        return None
    return SimulationOptions(t_final=t_final, seed=int(spec.seed), member=int(index), **kw)


def _fly(setup: CampaignSetup, factors: dict[Factor, float], index: int = 0) -> _Flight:
    """One run's flight with its factors, at the step chosen for its dispersed record."""
    p = apply_factors(setup.params, factors, setup.mode_numbers)
    fcp = setup.flight_computer
    dist = disturbance_options(setup.spec, factors, index, setup.settings.t_final)
    if dist is not None:
        p, fcp = disturbed_records(setup.vehicle.file, p, fcp, dist)
    n = (setup.spec.substeps if setup.spec.substeps is not None
         else plant_substeps(p, fcp.dt, setup.options.max_omega_h,
                             setup.options.integrator))
    settings = setup.settings._replace(substeps=int(n) * setup.spec.step_refinement)
    x0, z0 = initial_conditions(p, fcp)
    log = run_flight(x0, z0, p, fcp, settings)
    return _Flight(p, log.times, log.states, log.errors, log.status, settings.substeps)


def _setup_of(spec: dict | CampaignSpec) -> CampaignSetup:
    d = spec.to_dict() if isinstance(spec, CampaignSpec) else spec
    return campaign_setup(json.dumps(d, sort_keys=True))


#: Key of a run function's spec dict naming the folder where each run writes its history
#: (:mod:`flexlv.campaigns.histories`); not part of the campaign's spec.
KEEP_HISTORIES = "keep_histories_dir"


def run_member(spec: dict, index: int) -> dict:
    """Fly run ``index`` of a campaign and return its record (pure in ``(spec, index)``).

    Parameters
    ----------
    spec : dict
        :meth:`CampaignSpec.to_dict` output (with :data:`KEEP_HISTORIES`: the run also
        writes its time histories into that folder).
    index : int
        Run number, 0 .. runs - 1.

    Returns
    -------
    dict
        ``index``, ``seed`` (of the run's stream), every factor column, ``status`` ("ok",
        "limit_cycle" or "diverged", judged against the campaign's nominal flight),
        ``cause``, ``onset_s``, ``t_end_s``, the oscillation measurements of
        :class:`flexlv.flight.outcome.Outcome`, ``substeps`` and the metrics of
        :data:`flexlv.core.outputs.METRIC_NAMES`.
    """
    keep = spec.get(KEEP_HISTORIES) if isinstance(spec, dict) else None
    if keep is not None:
        spec = {k: v for k, v in spec.items() if k != KEEP_HISTORIES}
    setup = _setup_of(spec)
    run_seed, factors = draw_factors(setup.spec, index, setup.n_modes_per_plane,
                                     setup.n_engines)
    fl = _fly(setup, factors, index)
    if keep is not None:
        from flexlv.campaigns.histories import write_history

        write_history(keep, index, fl.times, fl.states, fl.errors, setup.n_engines,
                      int(fl.params.n_modes))
    outcome = classify_flight(fl.times, fl.states, fl.params, setup.options.outcome,
                              fl.status, setup.reference_modal_amplitude)
    metrics = run_metrics(fl.times, fl.states, fl.errors, fl.params, setup.spec.check_after_s)
    record: dict = {"index": int(index), "seed": run_seed}
    record.update({f.column: v for f, v in factors.items()})
    record.update(outcome.to_dict())
    record["t_end_s"] = float(fl.times[-1])
    record["substeps"] = int(fl.substeps)
    record.update({name: float(v) for name, v in zip(METRIC_NAMES, metrics, strict=True)})
    return record


def warm_up(vehicle_key: str = "falcon9", bending_filter: str = "elliptic") -> None:
    """Compile (or load from numba's cache) the flight loop in this process: one 0.05-s
    run of ``vehicle_key`` flying ``bending_filter``.

    Parameters
    ----------
    vehicle_key : str, optional
        Bundled vehicle name or vehicle file path (default the bundled Falcon 9).
    bending_filter : str, optional
        Filter name (default ``"elliptic"``).
    """
    spec = CampaignSpec(vehicle=vehicle_key, bending_filter=bending_filter, runs=1,
                        t_final_s=0.05).to_dict()
    run_member(spec, 0)


def error_history(spec: CampaignSpec, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Time [s] and measured attitude errors [deg] (n, 3) of run ``index`` (re-flown: a run
    is a pure function of ``(spec, index)``), for the error envelope of a campaign.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    index : int
        Run index within the campaign (0-based).
    """
    setup = _setup_of(spec)
    _, factors = draw_factors(setup.spec, index, setup.n_modes_per_plane, setup.n_engines)
    fl = _fly(setup, factors, index)
    return fl.times, fl.errors / DEG


def stable_error_histories(result: CampaignResult, max_runs: int
                           ) -> tuple[np.ndarray, np.ndarray] | None:
    """Time [s] and measured attitude errors [deg] (runs, n, 3) of the first ``max_runs``
    stable runs of a campaign, re-flown (for the error envelope); None without any.

    Parameters
    ----------
    result : CampaignResult
        A finished campaign.
    max_runs : int
        Largest number of stable runs re-flown.
    """
    stable = [r["index"] for r in result.records if r["status"] == "ok"][:max_runs]
    if not stable:
        return None
    hist = [error_history(result.spec, int(i)) for i in stable]
    n = min(h[0].shape[0] for h in hist)
    return hist[0][0][:n], np.stack([h[1][:n] for h in hist])


# ------------------------------------------------------------------------------------------
# Campaigns
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CampaignResult:
    """Outcome of a campaign (immutable).

    Attributes
    ----------
    spec : CampaignSpec
    records : tuple of dict
        One per run, sorted by index.
    wall_time_s : float
        Wall time of this execution (a resumed campaign counts only its own part) [s].
    step_check : dict or None
        The sample re-flown at half the step (:func:`step_check`): ``runs``,
        ``verdict_flips`` (indices), ``max_metric_change``; None if not checked.
    """

    spec: CampaignSpec
    records: tuple = field(repr=False)
    wall_time_s: float = 0.0
    step_check: dict | None = None

    def to_pandas(self):
        """One row per run: index, seed, factors, status, cause, t_end_s, metrics."""
        import pandas as pd

        return pd.DataFrame(list(self.records))

    def _repr_html_(self) -> str:
        from flexlv.display import summary_html

        return summary_html(f"flexlv campaign: {self.spec.runs} runs", self.summary())

    def summary(self, confidence: float = 0.95,
                percentiles: tuple[float, ...] | None = None) -> dict:
        """``summary.json`` content, with the statistics of
        :func:`flexlv.campaigns.statistics.summary_statistics` (``stable_fraction_ci`` at
        ``confidence``, ``runs_needed``, bootstrap ``percentiles`` of every metric) and
        the ``sensitivity`` of failure and metrics to the factors
        (:func:`flexlv.campaigns.sensitivity.sensitivity_record`).

        Parameters
        ----------
        confidence : float, optional
            Confidence level of the intervals [-] (default 0.95).
        percentiles : tuple of float, optional
            Percentiles of the metrics [%] (default 1, 50, 99).
        """
        from flexlv.campaigns.sensitivity import sensitivity_record
        from flexlv.campaigns.statistics import DEFAULT_PERCENTILES, summary_statistics

        n = len(self.records)
        count = {k: sum(r["status"] == k for r in self.records)
                 for k in ("ok", "limit_cycle", "diverged", "error")}
        stats = summary_statistics(self.records, METRIC_NAMES, confidence=confidence,
                                   percentiles=percentiles or DEFAULT_PERCENTILES,
                                   seed=self.spec.seed)
        stats.pop("stable_fraction")
        columns = [c for c in (self.records[0] if self.records else {})
                   if c not in _NON_FACTORS]
        return {"runs": n, "stable": count["ok"], "limit_cycle": count["limit_cycle"],
                "diverged": count["diverged"], "error": count["error"],
                "stable_fraction": count["ok"] / n if n else float("nan"),
                **stats,
                "sensitivity": sensitivity_record(self.records, columns, METRIC_NAMES),
                "first_error": next((f"run {r['index']}: {r.get('cause', '')}"
                                     for r in self.records if r["status"] == "error"), None),
                "wall_time_s": self.wall_time_s, "bending_filter": self.spec.filter_name,
                "seed": self.spec.seed, "step_check": self.step_check}


#: Record keys that are not dispersed factors (identity, outcome, step, metrics).
_NON_FACTORS = {"index", "seed", "status", "cause", "t_end_s", "substeps", *METRIC_NAMES,
                *Outcome._fields}


def run_campaign(spec: CampaignSpec, store_path: str | Path | None = None, *,
                 workers: int = 1, scheduler=None, resume: bool = False,
                 on_record: Callable[[dict], None] | None = None,
                 check_step: bool = True,
                 input_files: dict[str, str | Path] | None = None,
                 keep_histories: str | Path | None = None) -> CampaignResult:
    """Run (or resume) a campaign; every finished run is committed to the store at once.

    Parameters
    ----------
    spec : CampaignSpec
    store_path : str or Path, optional
        SQLite campaign store; None keeps the runs in memory only.
    workers : int
        Local worker processes (1: in this process).
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``tcp://host:port``): run on that cluster instead.
    resume : bool
        Continue the campaign of an existing store (its spec must be the same); without it
        an existing store is an error.
    on_record : callable, optional
        Called with each new record (progress display).
    check_step : bool
        Re-fly a sample at half the step afterwards (:func:`step_check`); a verdict that
        flips is logged as a warning and reported in ``summary()["step_check"]``.
    input_files : dict, optional
        Further files the campaign was made from (the CLI: ``{"campaign": path}``); with the
        vehicle's own files (vehicle, modes) and the flexlv version their digests are
        recorded in a new store and must match on resume
        (:func:`flexlv.analysis.store.input_record`).
    keep_histories : str or Path, optional
        Folder where every run flown writes its time histories
        (:func:`flexlv.campaigns.histories.read_histories` reads them back); default none.

    Raises
    ------
    CampaignMismatchError
        Resuming a store made for another spec or from other input files (named).
    StoreInUseError
        The store exists without ``resume``, or another campaign holds it.
    """
    from flexlv.analysis.execution import WorkerPool, execute

    if isinstance(spec.vehicle, Vehicle):
        register_vehicle(spec.vehicle)
    vehicle = campaign_vehicle(spec)
    vehicle.filter(spec.bending_filter)  # refused before any run flies
    spec_dict = spec.to_dict()
    run_dict = (spec_dict if keep_histories is None
                else spec_dict | {KEEP_HISTORIES: str(Path(keep_histories).resolve())})
    start = time.perf_counter()
    if workers > 1 and scheduler is None:
        # compile here once and fill numba's cache, so that the workers load it instead of
        # all compiling at the same time
        warm_up()
    # one set of local workers for the runs and the step check (their start is paid once)
    with contextlib.ExitStack() as stack:
        # each worker gets the prepared vehicle and the flight computer of a named filter
        # as values (decision #67)
        worker_start, worker_args = warm_up, ()
        if isinstance(spec.bending_filter, str) and vehicle.key:
            worker_start, worker_args = seed_worker, (
                vehicle, spec.bending_filter, _flight_computer(vehicle, spec.bending_filter))
        pool = (stack.enter_context(WorkerPool(workers, initializer=worker_start,
                                               initargs=worker_args))
                if workers > 1 and scheduler is None else None)
        if store_path is None:
            records: dict[int, dict] = {}

            def keep(rec: dict) -> None:
                records[rec["index"]] = rec
                if on_record:
                    on_record(rec)

            execute(run_member, run_dict, list(range(spec.runs)), workers=workers,
                    scheduler=scheduler, on_result=keep, initializer=warm_up, pool=pool)
            ordered = tuple(records[i] for i in sorted(records))
            check = (step_check(spec, ordered, workers=workers, scheduler=scheduler,
                                pool=pool) if check_step else None)
            return CampaignResult(spec=spec, records=ordered,
                                  wall_time_s=time.perf_counter() - start, step_check=check)
        path = Path(store_path)
        inputs = campaign_inputs(spec, input_files)
        with store_lock(path):
            if path.exists() and not resume:
                raise StoreInUseError(f"{path} exists: resume it with resume=True (--resume) "
                                      "or choose another output folder")
            return _run_stored(spec, spec_dict, path, start, workers, scheduler, on_record,
                               check_step, inputs, run_dict, pool)


def campaign_inputs(spec: CampaignSpec, extra: dict[str, str | Path] | None = None) -> dict:
    """The :func:`~flexlv.analysis.store.input_record` of a campaign: its vehicle's files
    (vehicle, modes) and ``extra`` (e.g. the campaign file), with the flexlv version.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    extra : dict of str to str or pathlib.Path, optional
        Further input files recorded by role (e.g. the campaign file); default none.
    """
    from flexlv.analysis.store import input_record

    return input_record(campaign_vehicle(spec).input_files() | dict(extra or {}))


def campaign_vehicle(spec: CampaignSpec) -> Vehicle:
    """The campaign's vehicle, prepared once in this process.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.

    Raises
    ------
    VehicleFileError
        The vehicle does not load.
    """
    return spec.vehicle if isinstance(spec.vehicle, Vehicle) else _vehicle(spec.vehicle_key)


class StoreInUseError(FlexlvInputError, FileExistsError):
    """A campaign store that exists (without resume) or that another campaign holds."""


@contextlib.contextmanager
def store_lock(path: Path):
    """Hold an exclusive lock on ``path``'s campaign for the whole campaign (a lock file
    beside it, ``flock``): a second campaign on the same store is refused at once.

    Parameters
    ----------
    path : pathlib.Path
        Path of the campaign store (the lock file is made beside it).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = path.with_name(path.name + ".lock")
    fh = open(lock, "a+")  # noqa: SIM115 - held for the campaign, closed below
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreInUseError(f"{path}: another campaign is running on this store; "
                                  "wait for it or choose another output folder") from None
        yield
    finally:
        fh.close()


def _run_stored(spec: CampaignSpec, spec_dict: dict, path: Path, start: float, workers: int,
                scheduler, on_record, check_step: bool, inputs: dict,
                run_dict: dict | None = None, pool=None) -> CampaignResult:
    from flexlv.analysis.execution import execute
    from flexlv.analysis.store import CampaignStore

    with CampaignStore.open(path, spec_dict, inputs) as store:
        done = store.finished()
        # runs that raised (status "error": a worker died, an exception) are flown again
        # on resume; a finished run, ok or not, is never flown twice
        failed = {r["index"] for r in store.records() if r.get("status") == "error"}
        todo = sorted(i for i in range(spec.runs) if i not in done or i in failed)

        def save(rec: dict) -> None:
            if rec["index"] in failed:
                store.replace_error(rec)
            else:
                store.add(rec)
            if on_record:
                on_record(rec)

        if todo:
            execute(run_member, spec_dict if run_dict is None else run_dict, todo,
                    workers=workers, scheduler=scheduler, on_result=save,
                    initializer=warm_up, pool=pool)
        ordered = tuple(store.records())
    check = (step_check(spec, ordered, workers=workers, scheduler=scheduler, pool=pool)
             if check_step else None)
    return CampaignResult(spec=spec, records=ordered, wall_time_s=time.perf_counter() - start,
                          step_check=check)


def step_check_indices(spec: CampaignSpec, fraction: float = 0.03) -> list[int]:
    """The runs a step check re-flies: every corner of the box (the worst cases of the
    dispersions with ``corners``) plus ``fraction`` of the other runs (at least 2, evenly
    spread over the indices), deterministic in the spec.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    fraction : float, optional
        Fraction of the non-corner runs re-flown (default 0.03).
    """
    setup = _setup_of(spec)
    n_corner_factors = len(corner_factors(spec, setup.n_modes_per_plane, setup.n_engines))
    corners = list(range(min(spec.runs, 2 ** n_corner_factors))) if n_corner_factors else []
    rest = [i for i in range(len(corners), spec.runs)]
    k = min(len(rest), max(2, math.ceil(fraction * len(rest))))
    picked = [rest[int(j)] for j in np.linspace(0, len(rest) - 1, k).round()] if k else []
    return sorted(set(corners + picked))


def step_check(spec: CampaignSpec, records: tuple, *, workers: int = 1, scheduler=None,
               fraction: float = 0.03, pool=None) -> dict:
    """Re-fly a sample of a campaign at half each run's step and compare.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    records : tuple of dict
        The campaign's run records (as flown at the nominal step).
    workers : int, optional
        Number of local worker processes (default 1).
    scheduler : str or distributed.Client, optional
        Dask scheduler address or client; default none (local).
    fraction : float, optional
        Fraction of the non-corner runs re-flown (default 0.03).
    pool : flexlv.analysis.execution.WorkerPool, optional
        Local workers already started (the campaign's own); default: start them.

    Returns
    -------
    dict
        ``runs`` (re-flown), ``indices``, ``verdict_flips`` (indices whose status changed),
        ``max_metric_change`` (largest relative change of a :data:`METRIC_NAMES` metric
        among runs ok at both steps), ``refinement`` (2). A flip is logged as a warning:
        the campaign's verdicts depend on the step.
    """
    from flexlv.analysis.execution import execute

    by_index = {r["index"]: r for r in records}
    indices = [i for i in step_check_indices(spec, fraction) if i in by_index]
    fine_spec = dataclasses.replace(spec, step_refinement=2 * spec.step_refinement)
    fine: dict[int, dict] = {}
    if indices:
        execute(run_member, fine_spec.to_dict(), indices, workers=workers, scheduler=scheduler,
                on_result=lambda rec: fine.__setitem__(rec["index"], rec),
                initializer=warm_up, pool=pool)
    flips, change = [], 0.0
    for i in indices:
        a, b = by_index[i], fine.get(i)
        if b is None:
            continue
        if a["status"] != b["status"]:
            flips.append(int(i))
        elif a["status"] == "ok":
            for m in METRIC_NAMES:
                x, y = float(a[m]), float(b[m])
                scale = max(abs(x), abs(y))
                if scale > 0.0:
                    change = max(change, abs(x - y) / scale)
    if flips:
        logging.getLogger(__name__).warning(
            "step check: %d of %d runs change verdict at half the step (%s)", len(flips),
            len(indices), ", ".join(map(str, flips[:10])))
    return {"runs": len(indices), "indices": [int(i) for i in indices],
            "verdict_flips": flips, "max_metric_change": change, "refinement": 2}


# ------------------------------------------------------------------------------------------
# Robustness threshold
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RobustnessResult:
    """Largest modal variation for which every run of a level is stable.

    Attributes
    ----------
    bending_filter : str
    threshold_fraction : float
        Largest spread tried with all runs stable (relative, 0.34 = +-34 %).
    first_unstable_fraction : float
        Smallest spread tried with an unstable run (NaN if none was).
    levels : tuple of dict
        Per level tried, in order: ``spread``, ``runs``, ``stable``, ``all_stable``,
        ``first_unstable_index`` (or None).
    linear : LinearRobustnessResult or None
        The same corner dispersions on the linear flight loop along the trajectory
        (:func:`flexlv.linear.robustness.linear_robustness_threshold`).
    step_check : dict or None
        Per spread (the threshold and the first unstable level) the :func:`step_check` of
        that level's runs at half the step.
    sensitivity : dict or None
        Which factor drives the failures: the runs of every level with a failing run,
        pooled, each factor as a fraction of its level's spread (the corners at +-1), ranked
        by :func:`flexlv.campaigns.sensitivity.sensitivity_record`; ``driving_factor``
        names the first (:func:`failure_drivers`).
    """

    bending_filter: str
    threshold_fraction: float
    first_unstable_fraction: float
    levels: tuple = field(repr=False)
    runs_per_level: int = 0
    wall_time_s: float = 0.0
    linear: LinearRobustnessResult | None = field(default=None, repr=False)
    step_check: dict | None = None
    sensitivity: dict | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """``robustness.json`` content: the nonlinear threshold, the linear one beside it
        (``linear_threshold_fraction``, ``linear_critical_time_s``, ``linear``)."""
        lin = self.linear
        return {"bending_filter": self.bending_filter,
                "threshold_fraction": self.threshold_fraction,
                "first_unstable_fraction": (None if np.isnan(self.first_unstable_fraction)
                                            else self.first_unstable_fraction),
                "linear_threshold_fraction": None if lin is None else lin.threshold_fraction,
                "linear_critical_time_s": (None if lin is None or not np.isfinite(
                    lin.critical_time_s) else lin.critical_time_s),
                "runs_per_level": self.runs_per_level, "levels": list(self.levels),
                "linear": None if lin is None else lin.to_dict(),
                "step_check": self.step_check,
                "sensitivity": self.sensitivity,
                "wall_time_s": self.wall_time_s}


def failure_drivers(flown: dict[float, tuple[CampaignSpec, tuple]]) -> dict:
    """The factor that drives the failures of a robustness search: the runs of every level
    flown (``{spread: (spec, records)}``) that has a failing run, pooled, each factor as
    ``value / spread`` (its place in the box, the faces at -1 and +1, so that levels of
    different spreads pool), ranked by
    :func:`flexlv.campaigns.sensitivity.sensitivity_record` (KS distance between the
    failing and the passing runs, then the signed Spearman correlation: its sign says
    which side fails). Signed rather than ``|value|``: the failing corners then still say
    which face fails (Falcon 9, elliptic: mode 1's frequency lowered, KS 0.77; on
    ``|value|`` every factor of a corner is 1 and the four tie at 0.47); a factor that
    fails on both faces (a mode pushed out of a notch either way) still separates.

    Parameters
    ----------
    flown : dict
        Spread [-] -> (the level's spec, its run records).

    Returns
    -------
    dict
        The ``sensitivity_record`` of the pooled runs, with ``levels`` (the spreads pooled).
    """
    from flexlv.campaigns.sensitivity import sensitivity_record

    failing = [(x, spec, records) for x, (spec, records) in sorted(flown.items())
               if x > 0.0 and any(r["status"] not in ("ok", "error") for r in records)]
    if not failing:
        return {"failure": [], "driving_factor": None, "metrics": {}, "levels": []}
    # the levels of one search differ by their spread only: one set of factor columns
    # (from one setup: a nominal flight in this process, not one per level)
    setup = _setup_of(failing[0][1])
    columns = factor_columns(failing[0][1], setup.n_modes_per_plane, setup.n_engines)
    pooled = [{"status": r["status"]} | {c: float(r[c]) / x for c in columns if c in r}
              for x, _, records in failing for r in records]
    return sensitivity_record(pooled, columns) | {"levels": [float(x) for x, _, _ in failing]}


def robustness_threshold(vehicle: Vehicle | str = "falcon9",
                         bending_filter: BendingFilter | str = "elliptic", *,
                         runs_per_level: int = 16, seed: int = 0, lower: float = 0.0,
                         upper: float = 0.6, tolerance: float = 0.01, workers: int = 1,
                         scheduler=None, on_level: Callable[[dict], None] | None = None,
                         linear: bool = True, linearization=None,
                         on_dashboard: Callable[[str], None] | None = None
                         ) -> RobustnessResult:
    """Bisection on the spread X of the paper's campaign (modal frequencies and mode shapes
    uniform in +-X, varied together) for the largest X whose runs are all stable.

    Each level flies the ``2^(2 n)`` corners of the box (n bending modes per plane) and
    ``runs_per_level`` random points. ``upper`` is tried first; if it is stable the
    threshold is reported as at least ``upper``. ``vehicle`` (a prepared vehicle, or a
    name or path prepared once) and ``bending_filter`` (a value, or one of the vehicle's
    filter names) are resolved once, here. With ``linear`` (default) the same corners are
    also applied to the linear flight loop along the trajectory (``linearization``: the
    models, default linearised here) and its threshold reported beside. A multi-worker
    search starts a local Dask cluster on 127.0.0.1 without a dashboard; with
    ``on_dashboard`` it gets a dashboard on 127.0.0.1 and the callable its address.
    ``scheduler`` may be an address or a ``distributed.Client`` (TLS: a client made with a
    ``distributed.Security``, docs/campaigns.md "Security").

    Parameters
    ----------
    vehicle : Vehicle or str, optional
        Prepared vehicle, or a bundled vehicle name or file path (default ``"falcon9"``).
    bending_filter : BendingFilter or str, optional
        Bending filter, or the name of one of the vehicle's filters (default ``"elliptic"``).
    runs_per_level : int, optional
        Random runs flown per level, beside the corners (default 16).
    seed : int, optional
        Seed of the random draws (default 0).
    lower : float, optional
        Lower bound of the bisection on the relative spread [-] (default 0).
    upper : float, optional
        Upper bound of the bisection on the relative spread [-], tried first (default 0.6).
    tolerance : float, optional
        Width of the final bisection bracket on the relative spread [-] (default 0.01).
    workers : int, optional
        Number of local worker processes (default 1).
    scheduler : str or distributed.Client, optional
        Dask scheduler address or client; default none (local).
    on_level : callable, optional
        Called with each level's record (spread, runs, stable, ...) once flown.
    linear : bool, optional
        Also search the threshold of the linear flight loop (default True).
    linearization : TrajectoryLinearization, optional
        Linear models along the trajectory for the linear search; default: linearised here.
    on_dashboard : callable, optional
        Called with the Dask dashboard address; with it the local cluster gets a dashboard.
    """
    start = time.perf_counter()
    levels: list[dict] = []
    v = as_vehicle(vehicle)
    register_vehicle(v)
    filt = v.filter(bending_filter)
    planes = v.modes.planes if v.modes is not None else ()
    n_pp = int(mode_numbers(planes).max()) if planes else 0
    n_corners = 2 ** (2 * n_pp)

    def level(x: float) -> bool:
        spec = CampaignSpec(vehicle=v, bending_filter=filt,
                            runs=n_corners + runs_per_level, seed=seed,
                            dispersions=paper_dispersions(x))
        # the step check of a robustness search is made once, on its two last levels
        res = run_campaign(spec, workers=workers, scheduler=scheduler, check_step=False)
        flown[x] = (spec, res.records)
        bad = [r["index"] for r in res.records if r["status"] != "ok"]
        rec = {"spread": x, "runs": spec.runs, "stable": spec.runs - len(bad),
               "all_stable": not bad, "first_unstable_index": bad[0] if bad else None}
        levels.append(rec)
        if on_level:
            on_level(rec)
        return not bad

    cluster = None
    if scheduler is None and workers > 1:
        # one set of worker processes for all levels (a process pool per level would pay
        # the worker start-up, about 2 s, at every level): a local Dask cluster
        from distributed import LocalCluster

        # loopback only: scheduler and workers on 127.0.0.1, and no dashboard unless asked
        # (Dask's ":0" would bind its unauthenticated dashboard to every interface)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1",
                               dashboard_address="127.0.0.1:0" if on_dashboard else None,
                               silence_logs=logging.ERROR)
        if on_dashboard is not None:
            on_dashboard(str(cluster.dashboard_link))
        scheduler = cluster
    flown: dict[float, tuple] = {}
    try:
        res = _bisect(level, lower, upper, tolerance, filt.name, runs_per_level, levels,
                      start)
        # the step check: the corners (and a few runs) of the two levels that set the
        # threshold, re-flown at half the step
        checks = {}
        for x in (res.threshold_fraction, res.first_unstable_fraction):
            if x in flown:
                spec_x, recs = flown[x]
                checks[f"{x:g}"] = step_check(spec_x, recs, workers=workers,
                                              scheduler=scheduler)
        res = dataclasses.replace(res, step_check=checks, sensitivity=failure_drivers(flown))
    finally:
        if cluster is not None:
            cluster.close()
    if not linear or v.modes is None:
        return res
    from flexlv.linear.robustness import linear_robustness_threshold

    lin = linear_robustness_threshold(v, filt, linearization=linearization, lower=lower,
                                      upper=upper)
    return dataclasses.replace(res, linear=lin, wall_time_s=time.perf_counter() - start)


def _bisect(level: Callable[[float], bool], lower: float, upper: float, tolerance: float,
            bending_filter: str, runs_per_level: int, levels: list, start: float
            ) -> RobustnessResult:
    lo, hi = lower, upper
    if level(hi):
        lo, hi = upper, float("nan")  # stable at the largest spread tried
    else:
        while hi - lo > tolerance:
            mid = round(0.5 * (lo + hi), 6)
            if level(mid):
                lo = mid
            else:
                hi = mid
    return RobustnessResult(bending_filter=bending_filter, threshold_fraction=lo,
                            first_unstable_fraction=hi, levels=tuple(levels),
                            runs_per_level=runs_per_level,
                            wall_time_s=time.perf_counter() - start)
