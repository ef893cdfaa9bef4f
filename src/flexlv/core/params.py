"""Frozen parameter records and the state layout of the compiled core.

The dynamics ``f(t, x, u, p)`` and the flight computer take these immutable records
(``typing.NamedTuple`` of floats and numpy arrays, which numba compiles natively). Every
quantity is SI: metres, kilograms, seconds, radians, newtons.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

# --- state vector layout -------------------------------------------------------------
# x = [r_I (3), V_B (3), q (4), omega_B (3), gimbal angles (2 n_eng),
#      gimbal rates (2 n_eng), modal displacements xi (n_f), modal rates (n_f),
#      slosh displacements y (n_s), z (n_s), slosh rates y' (n_s), z' (n_s)]
# (the slosh block is empty unless the vehicle couples slosh: n_s = 0)
IX_POS = 0  # inertial position of the CG, NED at the launch point [m]
IX_VEL = 3  # CG velocity w.r.t. the inertial frame, in body axes [m/s]
IX_QUAT = 6  # attitude quaternion, body -> inertial, scalar first
IX_OMEGA = 10  # angular velocity of the body w.r.t. inertial, body axes [rad/s]
IX_GIMBAL = 13  # gimbal angles (mu_0, eta_0, mu_1, eta_1, ...) [rad]


def state_size(n_engines: int, n_modes: int, n_slosh: int = 0) -> int:
    """Length of the state vector for ``n_engines`` engines, ``n_modes`` bending modes and
    ``n_slosh`` slosh elements (each moves in both lateral planes: 4 states).

    Parameters
    ----------
    n_engines : int
        Number of gimballed engines.
    n_modes : int
        Number of bending modes.
    n_slosh : int, optional
        Number of slosh elements (default 0).
    """
    return IX_GIMBAL + 4 * n_engines + 2 * n_modes + 4 * n_slosh


def slosh_index(n_engines: int, n_modes: int) -> int:
    """Index of the first slosh state (lateral displacement y of slosh element 0) [m].

    Parameters
    ----------
    n_engines : int
        Number of gimballed engines.
    n_modes : int
        Number of bending modes.
    """
    return IX_GIMBAL + 4 * n_engines + 2 * n_modes


ROTATION_PAPER = 0  # Eq. RigidDyn as the paper writes it: d(J omega)/dt = M
ROTATION_VARIABLE_MASS = 1  # variable-mass form with the jet-damping moment


class VehicleParams(NamedTuple):
    """Everything the plant dynamics need, in SI units (frozen)."""

    # fuel schedule: fuel fraction falls linearly from fuel_start to fuel_end over burn_time
    burn_time: float  # [s]
    fuel_start: float  # [-]
    fuel_end: float  # [-]
    # mass properties versus fuel fraction (ascending fuel fraction)
    fuel_nodes: np.ndarray  # [-]
    mass_nodes: np.ndarray  # [kg]
    xcg_nodes: np.ndarray  # CG station from the nose [m]
    inertia_nodes: np.ndarray  # (n, 3) principal moments Jxx, Jyy, Jzz [kg m^2]
    # geometry
    length: float  # [m]
    ref_area: float  # aerodynamic reference area [m^2]
    ref_length: float  # pitch/yaw damping reference length [m]
    roll_ref_length: float  # roll damping reference length [m]
    gimbal_station: float  # nozzle gimbal station from the nose [m]
    sensor_station: float  # IMU station from the nose [m]
    # engines
    engine_lambda: np.ndarray  # (n_eng,) angular position about the roll axis [rad]
    engine_radius: np.ndarray  # (n_eng,) radial distance of the gimbal from the axis [m]
    engine_cos_lambda: np.ndarray  # (n_eng,) cos(lambda_i), precomputed for speed
    engine_sin_lambda: np.ndarray  # (n_eng,) sin(lambda_i)
    thrust_vac: float  # vacuum thrust per engine [N]
    exit_area: float  # nozzle exit area per engine [m^2]
    # TVC actuator (second order, per gimbal axis)
    act_wn: float  # [rad/s]
    act_zeta: float  # [-]
    act_rate_limit: float  # [rad/s]
    act_pos_limit: float  # [rad]
    # aerodynamics (body of revolution: tables on total angle of attack x Mach)
    aero_alpha: np.ndarray  # total angle of attack grid [rad], from 0
    aero_mach: np.ndarray  # Mach grid [-]
    aero_ca: np.ndarray  # axial-force coefficient table (n_alpha, n_mach)
    aero_cn: np.ndarray  # normal-force coefficient table (n_alpha, n_mach)
    aero_xcp: np.ndarray  # centre-of-pressure station from the nose [m] (n_alpha, n_mach)
    cmq: float  # pitch damping derivative per rad (q L / 2V)
    cnr: float  # yaw damping derivative per rad (r L / 2V)
    clp: float  # roll damping derivative per rad (p D / 2V)
    # environment
    gravity: float  # [m/s^2], flat non-rotating Earth, along inertial +z (down)
    wind_alt: np.ndarray  # altitude grid of the wind profile [m]
    wind_ned: np.ndarray  # (n, 3) wind velocity (air mass velocity) N, E, D [m/s]
    # bending (n_modes may be 0 for a rigid vehicle), tabulated on fuel fraction
    n_modes: int
    mode_fuel_nodes: np.ndarray  # (n_n,) ascending fuel fractions (1 node: fixed modes)
    mode_omega: np.ndarray  # (n_n, n_f) natural frequencies [rad/s]
    mode_zeta: np.ndarray  # (n_f,) damping ratios [-]
    phi_nozzle: np.ndarray  # (n_n, n_f, 3) mass-normalised displacement at the nozzle [1/kg^0.5]
    # (n_n, n_f, 3) section rotation about body x, y, z at the nozzle [rad/(m kg^0.5)]
    sigma_nozzle: np.ndarray
    phi_sensor: np.ndarray  # (n_n, n_f, 3) displacement at the sensor [1/kg^0.5]
    sigma_sensor: np.ndarray  # (n_n, n_f, 3) section rotation at the sensor [rad/(m kg^0.5)]
    # dispersions of a campaign (zero for the nominal vehicle)
    gimbal_offset: np.ndarray  # (2 n_eng,) thrust misalignment per gimbal axis [rad]
    gyro_bias: np.ndarray  # (3,) rate-gyro bias, body axes [rad/s]
    # --- couplings beyond the paper (defaults: off, the paper's model) -----------------
    # propellant slosh: equivalent spring-mass elements (one per tank and slosh mode),
    # tabulated on fuel fraction by the model layer (flexlv.model.slosh)
    n_slosh: int = 0
    slosh_fuel_nodes: np.ndarray = np.zeros(1)  # (n_sn,) ascending fuel fractions [-]
    slosh_mass: np.ndarray = np.zeros((1, 0))  # (n_sn, n_s) sloshing mass m_n [kg]
    slosh_station: np.ndarray = np.zeros((1, 0))  # (n_sn, n_s) station of m_n from nose [m]
    # (n_sn, n_s) omega_n^2 per unit axial specific force, (xi_n / R) tanh(xi_n h / R) [1/m]
    slosh_kappa: np.ndarray = np.zeros((1, 0))
    slosh_zeta: np.ndarray = np.zeros(0)  # (n_s,) damping ratio [-]
    # tail-wags-dog: each gimballed engine's moving mass, CG offset aft of its gimbal and
    # inertia about the gimbal (transverse axes); zero = no inertial reaction
    engine_moving_mass: float = 0.0  # [kg]
    engine_cg_offset: float = 0.0  # [m]
    engine_inertia: float = 0.0  # [kg m^2]
    # rotational equation: ROTATION_PAPER or ROTATION_VARIABLE_MASS (jet damping)
    rotational_equation: int = 0
    # --- per-engine thrust schedule (issue 15): off (0) = every engine at full thrust for
    # the whole burn, the paper's propulsion. Rows of engine_schedule (4, n_eng): thrust
    # scale [-], ignition [s], start of the thrust decay (cutoff or failure) [s], duration
    # of the decay to zero [s]; thrust of engine i = engine_thrust(...) * scale_i * on_i(t)
    # (flexlv.core.dynamics.engine_on_fraction, flexlv.model.engines). (Packed arrays and
    # integer switches: every array field costs reference counting on each compiled call.)
    engine_schedule_on: int = 0
    engine_schedule: np.ndarray = np.zeros((4, 0))
    # burn clock: the fuel schedule runs on tau(t), the full-flow burn time elapsed at t;
    # rows of burn_clock (2, n_c): time nodes [s], tau at the nodes [s] (off: tau = t)
    burn_clock_on: int = 0
    burn_clock: np.ndarray = np.zeros((2, 0))
    # throttle (issue 33): every engine's vacuum thrust times the level at t; rows of
    # throttle (2, n_th): time nodes [s], level [-] (linear between nodes, held beyond);
    # off: full thrust, the paper's propulsion
    throttle_on: int = 0
    throttle: np.ndarray = np.zeros((2, 0))
    # --- sensor errors (issue 15; off: perfect sensors apart from gyro_bias) -------------
    # sensor_noise (n_k, 6) pre-generated per flight-computer sample k (flexlv.model.sensors):
    # gyro error (3) [rad/s], attitude error (3) [rad]
    sensor_errors_on: int = 0
    sensor_noise: np.ndarray = np.zeros((0, 6))
    gyro_quantum: float = 0.0  # rate quantisation step [rad/s] (0: none)
    # first-order sensor bandwidth as the discrete pole a of y_k = a y_(k-1) + (1 - a) x_k
    sensor_pole: float = 0.0  # [-] (0: no lag)


class FlightComputerParams(NamedTuple):
    """Guidance, attitude control law and allocation of the discrete flight computer."""

    dt: float  # flight-computer period [s]
    # guidance: vertical, then pitch linear in time; yaw and roll held
    t_vertical: float  # [s]
    pitch_start: float  # [rad]
    pitch_end: float  # [rad]
    t_pitch_end: float  # [s]
    yaw_ref: float  # [rad]
    roll_ref: float  # [rad]
    # control law per channel (roll, pitch, yaw):
    #   v = F(z) [ k_att (1 + k_int / s) e - k_rate omega_m ]
    # gains tabulated on gain_times (linear in time, held beyond the ends; one node: fixed)
    gain_times: np.ndarray  # (n_g,) [s]
    k_att: np.ndarray  # (n_g, 3) [rad of command per rad of error]
    k_int: np.ndarray  # (n_g, 3) integral-to-proportional ratio [1/s]
    k_rate: np.ndarray  # (n_g, 3) [rad of command per rad/s]
    virtual_limit: float  # saturation of each virtual command [rad]
    # bending filter per channel as second-order sections (3, n_sec, 6): b0 b1 b2 a0 a1 a2
    filter_sos: np.ndarray
    # allocation: gimbal angles = G^+ [delta_A, delta_E, delta_R]
    allocation: np.ndarray  # (2 n_eng, 3)
    gimbal_limit: float  # commanded gimbal angle limit [rad]
    # reallocation (issue 15): from alloc_times[j] on, the flight computer allocates with
    # alloc_table[j], the G^+ of the engines it knows to be gimballed and burning then
    # (n_alloc = 0: ``allocation`` throughout)
    n_alloc: int = 0
    alloc_times: np.ndarray = np.zeros(0)  # (n_a,) ascending [s]
    alloc_table: np.ndarray = np.zeros((0, 0, 3))  # (n_a, 2 n_eng, 3)
    # tabulated pitch and yaw programme (issue 15; n_program = 0: the paper's linear ramp):
    # rows of program (3, n_p): times [s] (ascending), pitch [rad], yaw [rad]; held at the
    # first row until t_vertical, linear in time between rows, held after the last
    n_program: int = 0
    program: np.ndarray = np.zeros((3, 0))
    # scheduled bending filter (issue 29, decision #90; n_filter_knots = 0: filter_sos
    # throughout): the sections at knot times filter_times (m,) ascending [s], table
    # filter_sos_table (m, 3, n_sec, 6) normalised to a0 = 1, coefficients linear in time
    # between knots and held beyond the ends (filter_sos holds the first knot's)
    n_filter_knots: int = 0
    filter_times: np.ndarray = np.zeros(0)
    filter_sos_table: np.ndarray = np.zeros((0, 3, 0, 6))


INTEGRATOR_RK4 = 0  # classical fourth-order Runge-Kutta on the whole state
# (default) integrating-factor RK4: the bending modes advanced on their exact flow
INTEGRATOR_EXPONENTIAL = 1


class SimulationSettings(NamedTuple):
    """Integration and termination settings of one run."""

    t_final: float  # [s]
    substeps: int  # plant RK4 steps per flight-computer period
    max_attitude_error: float  # attitude runaway threshold [rad]
    max_rate: float  # angular-rate runaway threshold [rad/s]
    max_modal: float  # modal-amplitude runaway threshold (|xi|) [m kg^0.5]
    check_after: float  # time after which attitude-runaway is checked [s]
    max_saturation_time: float  # longest continuous gimbal saturation accepted [s]
    # plant integrator: INTEGRATOR_EXPONENTIAL (modes on their exact flow) or INTEGRATOR_RK4
    integrator: int = INTEGRATOR_EXPONENTIAL
