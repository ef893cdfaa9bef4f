"""Build the frozen SI parameter records of the core from a validated vehicle file.

This is the one place where file units (mm, kN, deg, knots) become SI.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from flexlv.core.params import (
    ROTATION_PAPER,
    ROTATION_VARIABLE_MASS,
    FlightComputerParams,
    VehicleParams,
)
from flexlv.model.aero import smooth_aero_tables
from flexlv.model.allocation import control_effectiveness
from flexlv.model.engines import allocation_fields, engine_set, plant_engine_fields
from flexlv.model.modes_io import load_mode_file, load_op2_mode_set
from flexlv.model.schema import VehicleFile
from flexlv.model.slosh import slosh_tables
from flexlv.model.structure import ModeSet, beam_mode_set
from flexlv.units import DEG, KNOT_MPS


def vehicle_params(vf: VehicleFile, *, wind_knots: float | None = None,
                   modes: ModeSet | None = None) -> VehicleParams:
    """Plant parameters of a vehicle.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    wind_knots : float, optional
        If given, replaces the file's wind by a constant wind of this speed [knots] along
        north and the same along east (the paper's pattern: 10 knots each).
    modes : ModeSet, optional
        Bending modes to couple into the dynamics (:func:`vehicle_modes`); rigid if None.
    """
    mp = vf.mass_properties
    order = np.argsort(mp.fuel_fraction)
    geo = vf.geometry
    env = vf.environment
    if wind_knots is None:
        w = env.wind
        down = w.down_knots if w.down_knots is not None else [0.0] * len(w.altitude_m)
        wind_alt = np.asarray(w.altitude_m, dtype=float)
        wind_ned = np.column_stack([w.north_knots, w.east_knots, down]).astype(float) * KNOT_MPS
    else:
        wind_alt = np.zeros(1)
        wind_ned = np.array([[wind_knots, wind_knots, 0.0]]) * KNOT_MPS
    aero = vf.aerodynamics
    prop = vf.propulsion
    act = vf.actuator
    return VehicleParams(
        burn_time=vf.fuel_schedule.burn_time_s,
        fuel_start=vf.fuel_schedule.start_fraction,
        fuel_end=vf.fuel_schedule.end_fraction,
        fuel_nodes=np.asarray(mp.fuel_fraction, dtype=float)[order],
        mass_nodes=np.asarray(mp.mass_kg, dtype=float)[order],
        xcg_nodes=np.asarray(mp.cg_from_nose_mm, dtype=float)[order] / 1000.0,
        inertia_nodes=np.column_stack([mp.jxx_kgm2, mp.jyy_kgm2, mp.jzz_kgm2])[order].astype(
            float),
        length=geo.length_m,
        ref_area=geo.reference_area_m2,
        ref_length=geo.damping_reference_length_m or geo.length_m,
        roll_ref_length=geo.roll_reference_length_m or geo.diameter_m,
        gimbal_station=geo.nozzle_station_m,
        sensor_station=geo.sensor_station_m,
        engine_lambda=np.array([e.lambda_deg for e in prop.engines]) * DEG,
        engine_radius=np.array([e.radius_m for e in prop.engines], dtype=float),
        engine_cos_lambda=np.cos(np.array([e.lambda_deg for e in prop.engines]) * DEG),
        engine_sin_lambda=np.sin(np.array([e.lambda_deg for e in prop.engines]) * DEG),
        thrust_vac=prop.vacuum_thrust_kN * 1e3,
        exit_area=prop.exit_area_m2,
        act_wn=act.natural_frequency_rad_s,
        act_zeta=act.damping_ratio,
        act_rate_limit=act.rate_limit_deg_s * DEG,
        act_pos_limit=act.position_limit_deg * DEG,
        **aero_table_fields(aero),
        cmq=aero.cmq_per_rad,
        cnr=aero.cnr_per_rad,
        clp=aero.clp_per_rad,
        gravity=env.gravity_mps2,
        wind_alt=wind_alt,
        wind_ned=np.ascontiguousarray(wind_ned),
        **_modal_fields(modes),
        gimbal_offset=np.zeros(2 * len(prop.engines)),
        gyro_bias=np.zeros(3),
        **coupling_fields(vf),
        **plant_engine_fields(engine_set(vf)),
    )


def aero_table_fields(aero) -> dict:
    """The ``VehicleParams`` aerodynamic-table fields: the file's tables, resampled on a
    dense grid from their monotone cubic interpolant unless ``interpolation = "linear"``
    (:func:`flexlv.model.aero.smooth_aero_tables`), after the file's calibration
    (:func:`calibration_factors`).

    Parameters
    ----------
    aero : Aerodynamics
        The vehicle file's ``[aerodynamics]`` section.
    """
    cn_scale, xcp_shift = calibration_factors(aero)
    tables = (np.asarray(aero.alpha_deg, dtype=float) * DEG, np.asarray(aero.mach, dtype=float),
              np.asarray(aero.axial_force_coefficient, dtype=float),
              cn_scale * np.asarray(aero.normal_force_coefficient, dtype=float),
              np.asarray(aero.center_of_pressure_from_nose_m, dtype=float) + xcp_shift)
    if aero.interpolation == "monotone_cubic":
        tables = smooth_aero_tables(*tables)
    return dict(zip(("aero_alpha", "aero_mach", "aero_ca", "aero_cn", "aero_xcp"), tables,
                    strict=True))


def calibration_factors(aero) -> tuple[float, float]:
    """The factors ``[aerodynamics.calibration]`` applies to the tables: the normal-force
    scale [-] and the aft shift of the centre of pressure [m] (``(1, 0)`` without an
    enabled calibration; decision #85).

    Parameters
    ----------
    aero : Aerodynamics
        The vehicle file's ``[aerodynamics]`` section.
    """
    cal = aero.calibration
    if cal is None or not cal.enabled:
        return 1.0, 0.0
    return float(cal.normal_force_scale), float(cal.center_of_pressure_shift_m)


def coupling_fields(vf: VehicleFile, *, slosh: bool | None = None,
                    tail_wags_dog: bool | None = None,
                    rotational_equation: str | None = None) -> dict:
    """The ``VehicleParams`` fields of the couplings beyond the paper, as the file switches
    them (or as the keyword arguments override the file's switches).

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    slosh : bool, optional
        Couple the ``[[slosh.tanks]]`` (default: ``slosh.enabled``).
    tail_wags_dog : bool, optional
        Engine inertial reaction (default: ``propulsion.tail_wags_dog``).
    rotational_equation : {"paper", "variable_mass"}, optional
        Default: ``dynamics.rotational_equation``.
    """
    out: dict = {}
    use_slosh = (vf.slosh is not None and vf.slosh.enabled) if slosh is None else slosh
    if use_slosh and vf.slosh is not None and vf.slosh.tanks:
        out.update(slosh_tables(vf.slosh.tanks))
    prop = vf.propulsion
    use_twd = prop.tail_wags_dog if tail_wags_dog is None else tail_wags_dog
    if use_twd:
        out.update(engine_moving_mass=float(prop.engine_moving_mass_kg),
                   engine_cg_offset=float(prop.engine_cg_offset_m),
                   engine_inertia=float(prop.engine_inertia_kgm2))
    eq = vf.dynamics.rotational_equation if rotational_equation is None else rotational_equation
    out["rotational_equation"] = ROTATION_VARIABLE_MASS if eq == "variable_mass" else \
        ROTATION_PAPER
    return out


def with_couplings(p: VehicleParams, vf: VehicleFile, **switches) -> VehicleParams:
    """``p`` with the couplings switched as :func:`coupling_fields` says (a plant record
    with slosh, tail-wags-dog or jet damping on or off, everything else unchanged).

    Parameters
    ----------
    p : VehicleParams
        Plant parameter record (SI).
    vf : VehicleFile
        Validated vehicle file.
    """
    base = VehicleParams._field_defaults
    reset = {k: base[k] for k in ("n_slosh", "slosh_fuel_nodes", "slosh_mass",
                                  "slosh_station", "slosh_kappa", "slosh_zeta",
                                  "engine_moving_mass", "engine_cg_offset", "engine_inertia")}
    reset.update(coupling_fields(vf, **switches))
    return p._replace(**reset)


def _modal_fields(modes: ModeSet | None) -> dict:
    if modes is None:
        empty = np.zeros((1, 0, 3))
        return dict(n_modes=0, mode_fuel_nodes=np.zeros(1), mode_omega=np.zeros((1, 0)),
                    mode_zeta=np.zeros(0), phi_nozzle=empty, sigma_nozzle=empty.copy(),
                    phi_sensor=empty.copy(), sigma_sensor=empty.copy())
    c = np.ascontiguousarray
    return dict(n_modes=modes.n_modes, mode_fuel_nodes=c(modes.fuel_nodes, float),
                mode_omega=c(modes.omega, float), mode_zeta=c(modes.damping, float),
                phi_nozzle=c(modes.phi_nozzle, float), sigma_nozzle=c(modes.sigma_nozzle, float),
                phi_sensor=c(modes.phi_sensor, float), sigma_sensor=c(modes.sigma_sensor, float))


def vehicle_modes(vf: VehicleFile, source: str = "") -> ModeSet | None:
    """The bending modes the vehicle file asks for (``[modes]``), or None if it has none.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    source : str
        Path of the vehicle file (relative ``modes.file`` paths are resolved against its
        folder, and error messages name it).
    """
    if vf.modes is None:
        return None
    if vf.modes.source == "beam":
        return beam_mode_set(vf, source)
    if vf.modes.source == "op2":
        return load_op2_mode_set(modes_file_path(vf, source), vf)
    return load_mode_file(modes_file_path(vf, source), vf)


def modes_file_path(vf: VehicleFile, source: str = "") -> Path | None:
    """The modes file a vehicle file names (``modes.file``, a relative path against the
    vehicle file's folder), or None if its modes are not read from a file.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    source : str, optional
        Name of the file in error messages (default empty).
    """
    if vf.modes is None or vf.modes.source not in ("file", "op2"):
        return None
    base = Path(source).parent if source else Path.cwd()
    path = Path(vf.modes.file)
    return path if path.is_absolute() else base / path


def vehicle_effectiveness(vf: VehicleFile) -> np.ndarray:
    """Normalised control effectiveness ``G`` (3 x 2n) of all the vehicle's engines
    (:func:`flexlv.model.allocation.control_effectiveness` at the mean CG of the table).

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    """
    prop = vf.propulsion
    lam = np.array([e.lambda_deg for e in prop.engines]) * DEG
    radius = np.array([e.radius_m for e in prop.engines], dtype=float)
    xcg_mid = float(np.mean(vf.mass_properties.cg_from_nose_mm)) / 1000.0
    return control_effectiveness(lam, radius, vf.geometry.nozzle_station_m, xcg_mid)


def flight_computer_params(vf: VehicleFile, filter_sos: np.ndarray,
                           filter_times: np.ndarray | None = None,
                           filter_sos_table: np.ndarray | None = None) -> FlightComputerParams:
    """Flight-computer parameters: guidance, gains (deg/rad in the file -> rad/rad),
    allocation ``G^+`` and the discrete bending filters.

    Parameters
    ----------
    vf : VehicleFile
        Validated vehicle file.
    filter_sos : ndarray
        (3, n_sec, 6) discrete second-order sections per channel (roll, pitch, yaw), from
        :func:`flexlv.model.filters.flight_computer_sos` (the prepared vehicle's
        :meth:`~flexlv.model.prepared.Vehicle.flight_computer` builds both).
    filter_times : ndarray, optional
        Knot times [s] of a scheduled filter (m,), strictly increasing; with
        ``filter_sos_table``. Default: not scheduled (``filter_sos`` throughout).
    filter_sos_table : ndarray, optional
        (m, 3, n_sec, 6) the knots' sections
        (:func:`flexlv.model.filters.flight_computer_sos_table`), interpolated linearly in
        time by the flight computer (docs/decisions.md #90).
    """
    g = vf.guidance
    c = vf.control
    G = vehicle_effectiveness(vf)
    chans = (c.roll, c.pitch_yaw, c.pitch_yaw)
    # one time grid for the three channels: the union of their schedules
    times = np.unique(np.concatenate([ch.times() for ch in chans]))

    def gains(name: str) -> np.ndarray:
        cols = [np.interp(times, ch.times(), ch.table(name)) for ch in chans]
        return np.ascontiguousarray(np.column_stack(cols))
    # normalised once (a0 = 1): the flight computer's filter step then divides nothing
    sos = np.asarray(filter_sos, float)
    sos = np.ascontiguousarray(sos / sos[..., 3:4])
    scheduled: dict = {}
    if filter_sos_table is not None:
        table = np.asarray(filter_sos_table, float)
        knots = np.ascontiguousarray(np.asarray(filter_times, float))
        if table.ndim != 4 or table.shape[1:] != sos.shape or table.shape[0] != knots.size \
                or knots.size < 2 or np.any(np.diff(knots) <= 0.0):
            raise ValueError(f"a scheduled filter needs increasing knot times (at least "
                             f"two) and a table (m, {', '.join(map(str, sos.shape))}), got "
                             f"{knots.size} times and a table {table.shape}")
        scheduled = dict(n_filter_knots=int(knots.size), filter_times=knots,
                         filter_sos_table=np.ascontiguousarray(table / table[..., 3:4]))
    programme: dict = {}
    if g.program_time_s is not None:
        n = len(g.program_time_s)
        yaw = g.program_yaw_deg if g.program_yaw_deg is not None else [g.yaw_deg] * n
        programme = dict(n_program=n, program=np.ascontiguousarray(np.vstack([
            np.asarray(g.program_time_s, float), np.asarray(g.program_pitch_deg, float) * DEG,
            np.asarray(yaw, float) * DEG])))
        # the ramp fields of a tabulated programme: its first and last rows
        ramp = (g.program_pitch_deg[0], g.program_pitch_deg[-1],
                max(g.program_time_s[-1], g.vertical_time_s + 1.0))
    else:
        ramp = (g.pitch_start_deg, g.pitch_end_deg, g.pitch_end_time_s)
    return FlightComputerParams(
        dt=1.0 / c.flight_computer_rate_hz,
        t_vertical=g.vertical_time_s,
        pitch_start=ramp[0] * DEG,
        pitch_end=ramp[1] * DEG,
        t_pitch_end=ramp[2],
        yaw_ref=g.yaw_deg * DEG,
        roll_ref=g.roll_deg * DEG,
        gain_times=times,
        k_att=gains("attitude_gain_deg_per_rad") * DEG,
        k_int=gains("integral_ratio_per_s"),
        k_rate=gains("rate_gain_deg_per_rad_s") * DEG,
        virtual_limit=c.virtual_command_limit_deg * DEG,
        filter_sos=sos,
        gimbal_limit=c.gimbal_command_limit_deg * DEG,
        **allocation_fields(engine_set(vf), G),
        **programme,
        **scheduled,
    )
