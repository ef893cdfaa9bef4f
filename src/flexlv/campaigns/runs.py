"""One run of a campaign: the process's prepared vehicles and flight computers, the nominal
setup built once per process, the dispersed flight and :func:`run_member` (the pure
function of ``(spec, index)`` that workers execute).

A worker imports this module and what it imports only: no python-control, no store, no
plotting (decision #67: the worker start-up).
"""

from __future__ import annotations

import functools
import json
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from flexlv.core.engine import run_flight
from flexlv.core.outputs import METRIC_NAMES, run_metrics
from flexlv.core.params import FlightComputerParams, SimulationSettings, VehicleParams
from flexlv.flight.free_response import judge_flight
from flexlv.flight.outcome import Outcome, classify_flight
from flexlv.flight.simulate import (
    SimulationOptions,
    disturbed_records,
    initial_conditions,
    simulation_settings,
)
from flexlv.flight.step import plant_substeps
from flexlv.model.filters import BendingFilter
from flexlv.model.prepared import Vehicle, prepare_vehicle
from flexlv.units import DEG

if TYPE_CHECKING:
    pass
from flexlv.campaigns.factors import Factor, apply_factors, draw_factors, mode_numbers
from flexlv.campaigns.histories import write_history
from flexlv.campaigns.spec import CAMPAIGN_GUST, CampaignSpec
from flexlv.model.engines import EngineFailure
from flexlv.model.wind import Gust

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


def campaign_flight_computer(v: Vehicle, bending_filter: BendingFilter | str
                             ) -> FlightComputerParams:
    """The flight computer of ``v`` flying ``bending_filter``: for a filter name, the one
    handed over by the driver (:func:`seed_worker`) if any; else built here.

    Parameters
    ----------
    v : Vehicle
        The campaign's prepared vehicle.
    bending_filter : BendingFilter or str
        The filter, or the name of one of the vehicle's filters.
    """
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
    fcp = campaign_flight_computer(v, spec.bending_filter)
    t_final = p.burn_time if spec.t_final_s is None else float(spec.t_final_s)
    opts = SimulationOptions(substeps=spec.substeps, integrator=spec.integrator)
    settings = simulation_settings(opts, t_final, p, fcp.dt)
    planes = v.modes.planes if v.modes is not None else ()
    numbers = mode_numbers(planes)
    setup = CampaignSetup(spec, v, p, fcp, settings, numbers,
                          int(numbers.max()) if numbers.size else 0, opts, float("nan"))
    # the nominal (undispersed) flight of the same filter and step: the reference level of
    # the bending oscillation that a dispersed run is judged against
    nominal = fly_dispersed(setup, {})
    reference = classify_flight(nominal.times, nominal.states, nominal.params, opts.outcome,
                                nominal.status).oscillation_amplitude
    return setup._replace(reference_modal_amplitude=float(reference))


class DispersedFlight(NamedTuple):
    """One dispersed run's records and logs (:func:`fly_dispersed`)."""

    params: VehicleParams
    times: np.ndarray
    states: np.ndarray
    errors: np.ndarray
    status: int
    substeps: int
    flight_computer: FlightComputerParams
    settings: SimulationSettings
    x0: np.ndarray
    z0: np.ndarray


def dispersed_outcome(setup: CampaignSetup, fl: DispersedFlight) -> Outcome:
    """The verdict of a dispersed run against the campaign's nominal flight, a slow
    divergence confirmed by the loop's response to a probe
    (:func:`flexlv.flight.free_response.judge_flight`).

    Parameters
    ----------
    setup : CampaignSetup
        The campaign's nominal records.
    fl : DispersedFlight
        The run (:func:`fly_dispersed`).
    """
    # the compiled passes: 2 ms less a run, the same verdict (compiled once per cache)
    return judge_flight(fl.times, fl.states, fl.status, fl.x0, fl.z0, fl.params,
                        fl.flight_computer, fl.settings, setup.options.outcome,
                        setup.reference_modal_amplitude, compiled_passes=True)


def disturbance_options(spec: CampaignSpec, factors: dict[Factor, float], index: int,
                        t_final: float) -> SimulationOptions | None:
    """The faults and disturbances of run ``index`` as simulation options (turbulence of
    the campaign's form ``spec.turbulence``, gust, sensor noise, engine-out: streams from
    ``(spec.seed, index)``), or None when the campaign disperses none of them.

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
    kw: dict = {}
    for f, value in factors.items():
        if f.dispersion == "turbulence_intensity":
            kw.update(turbulence=spec.turbulence, turbulence_scale=1.0 + value)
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


def fly_dispersed(setup: CampaignSetup, factors: dict[Factor, float], index: int = 0
                  ) -> DispersedFlight:
    """One run's flight with its factors, at the step chosen for its dispersed record.

    Parameters
    ----------
    setup : CampaignSetup
        The campaign's nominal records (:func:`campaign_setup_of`).
    factors : dict of Factor -> float
        The run's factors (:func:`flexlv.campaigns.factors.draw_factors`); empty: nominal.
    index : int, optional
        Run index, the member of the run's random streams (default 0).
    """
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
    return DispersedFlight(p, log.times, log.states, log.errors, log.status, settings.substeps,
                           fcp, settings, x0, z0)


def campaign_shape(spec: CampaignSpec) -> tuple[int, int]:
    """The modes per plane and the engines of a campaign's vehicle, as
    :func:`campaign_setup_of` has them (``n_modes_per_plane``, ``n_engines``), without its
    nominal flight.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    """
    v = campaign_vehicle(spec)
    numbers = mode_numbers(v.modes.planes if v.modes is not None else ())
    return (int(numbers.max()) if numbers.size else 0), int(v.params.engine_lambda.shape[0])


def campaign_setup_of(spec: dict | CampaignSpec) -> CampaignSetup:
    """The nominal records of a campaign, built once per process (:func:`campaign_setup`).

    Parameters
    ----------
    spec : dict or CampaignSpec
        The campaign, or its :meth:`CampaignSpec.to_dict`.
    """
    d = spec.to_dict() if isinstance(spec, CampaignSpec) else spec
    return campaign_setup(json.dumps(d, sort_keys=True))


#: Key of a run function's spec dict naming the folder where each run writes its history
#: (:mod:`flexlv.campaigns.histories`); not part of the campaign's spec.
KEEP_HISTORIES = "keep_histories_dir"
#: Key of a run spec (beside the campaign's own keys): the runs with an index below it
#: that end ok return their error history with their record (:data:`ERROR_HISTORY`), for
#: the campaign's error envelope (:func:`flexlv.campaigns.campaign.stable_error_histories`).
ENVELOPE_RUNS = "envelope_runs"
#: Key of a record carrying its run's ``(times [s], measured attitude errors [deg])``, as
#: :func:`error_history` would re-fly them; taken off the record before it is stored.
ERROR_HISTORY = "error_history"


def run_member(spec: dict, index: int) -> dict:
    """Fly run ``index`` of a campaign and return its record (pure in ``(spec, index)``).

    Parameters
    ----------
    spec : dict
        :meth:`CampaignSpec.to_dict` output (with :data:`KEEP_HISTORIES`: the run also
        writes its time histories into that folder; with :data:`ENVELOPE_RUNS`: a run of a
        lower index that ends ok also returns its error history, :data:`ERROR_HISTORY`).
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
    envelope = int(spec.get(ENVELOPE_RUNS, 0)) if isinstance(spec, dict) else 0
    if keep is not None or envelope:
        spec = {k: v for k, v in spec.items() if k not in (KEEP_HISTORIES, ENVELOPE_RUNS)}
    setup = campaign_setup_of(spec)
    run_seed, factors = draw_factors(setup.spec, index, setup.n_modes_per_plane,
                                     setup.n_engines)
    fl = fly_dispersed(setup, factors, index)
    if keep is not None:
        write_history(keep, index, fl.times, fl.states, fl.errors, setup.n_engines,
                      int(fl.params.n_modes))
    outcome = dispersed_outcome(setup, fl)
    metrics = run_metrics(fl.times, fl.states, fl.errors, fl.params, setup.spec.check_after_s)
    record: dict = {"index": int(index), "seed": run_seed}
    record.update({f.column: v for f, v in factors.items()})
    record.update(outcome.to_dict())
    record["t_end_s"] = float(fl.times[-1])
    record["substeps"] = int(fl.substeps)
    record.update({name: float(v) for name, v in zip(METRIC_NAMES, metrics, strict=True)})
    if index < envelope and record["status"] == "ok":  # error_history's arrays, not re-flown
        record[ERROR_HISTORY] = (fl.times, fl.errors / DEG)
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
    setup = campaign_setup_of(spec)
    _, factors = draw_factors(setup.spec, index, setup.n_modes_per_plane, setup.n_engines)
    fl = fly_dispersed(setup, factors, index)
    return fl.times, fl.errors / DEG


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

