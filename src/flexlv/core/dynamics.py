"""Plant dynamics of the flexible launch vehicle: ``xdot = f(t, x, u, p)`` (compiled).

Each physical law of the paper is one function here; ``derivatives`` assembles them.
State layout: :mod:`flexlv.core.params`. ``u`` holds the commanded gimbal angles
``(mu_0, eta_0, mu_1, eta_1, ...)`` [rad] that the flight computer holds over its period.

Why one long module: the laws are compiled functions inlined into ``derivatives_into``,
and numba recompiles a cached function only when its own file changes, not when a
function it inlines from another file does (docs/decisions.md #66); the plant's laws in
one file keep the cache right.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexlv.core.atmosphere import us1976
from flexlv.core.interpolation import bilinear, grid_index
from flexlv.core.params import (
    IX_GIMBAL,
    IX_OMEGA,
    IX_POS,
    IX_QUAT,
    IX_VEL,
    ROTATION_VARIABLE_MASS,
    VehicleParams,
)
from flexlv.core.rotations import dcm_tuple, quat_product


@njit(cache=True, _nrt=False, forceinline=True)
def fuel_fraction(t: float, burn_time: float, fuel_start: float, fuel_end: float
                  ) -> tuple[float, float]:
    """Fuel fraction [-] and its rate [1/s] at time ``t`` [s] (linear schedule of the paper).

    The paper burns the propellant of its inertial-data table from 100 % to 0 % over the
    165-s trajectory (``burn_time`` [s]); afterwards the fraction stays at ``fuel_end``.
    """
    if t >= burn_time:
        return fuel_end, 0.0
    if t < 0.0:
        return fuel_start, 0.0
    rate = (fuel_end - fuel_start) / burn_time
    return fuel_start + rate * t, rate


@njit(cache=True, _nrt=False, forceinline=True)
def burn_clock(t: float, clock: np.ndarray) -> tuple[float, float]:
    """Full-flow burn time elapsed at ``t`` [s] and its rate [-] (the burn clock).

    ``tau(t) = int_0^t sum_i s_i on_i(t') dt' / sum_i s_i``: the fuel schedule of the file
    is written for every engine burning; with an engine out (or cut off) the propellant
    flow falls with the thrust, so the schedule runs on ``tau``. Tabulated by
    :func:`flexlv.model.engines.burn_clock_table`: ``clock[0]`` time nodes [s],
    ``clock[1]`` tau at the nodes [s]; linear between nodes, the last rate continued.

    Parameters
    ----------
    t : float
        Time [s].
    clock : ndarray (2, n_c)
        Time nodes [s] and the burn clock at the nodes [s].
    """
    ct = clock[0]
    n = ct.shape[0]
    i, w = grid_index(ct, t)
    slope = (clock[1, i + 1] - clock[1, i]) / (ct[i + 1] - ct[i])
    if t > ct[n - 1]:  # beyond the table: the last rate continues
        return clock[1, n - 1] + slope * (t - ct[n - 1]), slope
    return clock[1, i] + w * (clock[1, i + 1] - clock[1, i]), slope


@njit(cache=True, _nrt=False, forceinline=True)
def vehicle_fuel(t: float, p: VehicleParams) -> tuple[float, float, float]:
    """Fuel fraction [-], its rate [1/s] and the burn clock tau [s] of the vehicle at ``t``
    [s]: :func:`fuel_fraction` on :func:`burn_clock` (``tau = t`` when the record has no
    clock: the paper's schedule, the same operations)."""
    tau, rate = t, 1.0
    if p.burn_clock_on:
        tau, rate = burn_clock(t, p.burn_clock)
    f, fdot = fuel_fraction(tau, p.burn_time, p.fuel_start, p.fuel_end)
    return f, fdot * rate, tau


@njit(cache=True, _nrt=False, forceinline=True)
def engine_on_fraction(t: float, t_on: float, t_off: float, decay: float) -> float:
    """Fraction [-] of its thrust an engine gives at ``t`` [s]: 0 before ignition ``t_on``
    [s], 1 until ``t_off`` [s] (a planned cutoff or a failure), then a linear decay to 0
    over ``decay`` [s] (0: at once).

    Parameters
    ----------
    t, t_on, t_off, decay : float
        Time, ignition, start of the decay and its duration [s].
    """
    if t < t_on:
        return 0.0
    if t <= t_off:
        return 1.0
    if decay <= 0.0:
        return 0.0
    return max(1.0 - (t - t_off) / decay, 0.0)


@njit(cache=True, _nrt=False, forceinline=True)
def mass_properties(f: float, fdot: float, fn: np.ndarray, mass: np.ndarray, xcg_nodes: np.ndarray,
                    J: np.ndarray):
    """Mass [kg], CG station from the nose [m], principal inertia and its rate.

    Linear interpolation of the paper's Table "Estimated inertial data" in fuel fraction;
    the rate ``dJ/dt`` [kg m^2/s] feeds the ``Jdot omega`` term of Eq. RigidDyn.

    Parameters
    ----------
    f, fdot : float
        Fuel fraction [-] and its rate [1/s].
    fn : ndarray
        Ascending fuel-fraction nodes of the table [-].
    mass, xcg_nodes : ndarray
        Mass [kg] and CG station from the nose [m] at the nodes.
    J : ndarray (n, 3)
        Principal inertias Jxx, Jyy, Jzz at the nodes [kg m^2].

    Returns
    -------
    m, xcg, (Jxx, Jyy, Jzz), (dJxx, dJyy, dJzz)
    """
    i, w = grid_index(fn, f)
    m = mass[i] + w * (mass[i + 1] - mass[i])
    xcg = xcg_nodes[i] + w * (xcg_nodes[i + 1] - xcg_nodes[i])
    Jx = J[i, 0] + w * (J[i + 1, 0] - J[i, 0])
    Jy = J[i, 1] + w * (J[i + 1, 1] - J[i, 1])
    Jz = J[i, 2] + w * (J[i + 1, 2] - J[i, 2])
    # slope of the piecewise-linear interpolant (the table is held beyond its ends)
    inside = fn[0] <= f <= fn[fn.shape[0] - 1]
    k = fdot / (fn[i + 1] - fn[i]) if inside else 0.0
    return m, xcg, (Jx, Jy, Jz), (k * (J[i + 1, 0] - J[i, 0]), k * (J[i + 1, 1] - J[i, 1]),
                                  k * (J[i + 1, 2] - J[i, 2]))


@njit(cache=True, _nrt=False, forceinline=True)
def vehicle_mass_properties(t: float, p: VehicleParams):
    """Mass properties of the vehicle at time ``t`` [s]: :func:`vehicle_fuel` then
    :func:`mass_properties` on the vehicle's table."""
    f, fdot, _ = vehicle_fuel(t, p)
    return mass_properties(f, fdot, p.fuel_nodes, p.mass_nodes, p.xcg_nodes, p.inertia_nodes)


@njit(cache=True, _nrt=False, forceinline=True)
def engine_thrust(pressure_pa: float, t: float, thrust_vac: float, exit_area: float,
                  burn_time: float) -> float:
    """Thrust of one engine [N], Eq. thrust: ``T = 914.11 - 0.68 P`` [kN, P in kPa].

    In SI: ``T = T_vac - A_e P`` with ``T_vac`` [N] and the exit area ``A_e`` [m^2]; the
    engines are shut down once the fuel schedule is exhausted (``t > burn_time``).

    Parameters
    ----------
    pressure_pa : float
        Ambient static pressure [Pa].
    t : float
        Time [s].
    thrust_vac : float
        Vacuum thrust per engine [N].
    exit_area : float
        Nozzle exit area per engine [m^2].
    burn_time : float
        End of the fuel schedule [s].
    """
    if t > burn_time:
        return 0.0
    return max(thrust_vac - exit_area * pressure_pa, 0.0)


@njit(cache=True, _nrt=False, forceinline=True)
def throttle_level(t: float, table: np.ndarray) -> float:
    """Throttle level [-] at ``t`` [s]: linear between the nodes of ``table`` (rows: time
    [s], level [-]), held beyond its ends.

    Parameters
    ----------
    t : float
        Time [s].
    table : ndarray (2, n)
        Time nodes [s] and levels [-].
    """
    i, w = grid_index(table[0], t)
    if table.shape[1] == 1:
        return table[1, 0]
    return table[1, i] + w * (table[1, i + 1] - table[1, i])


@njit(cache=True, _nrt=False, forceinline=True)
def vehicle_thrust(pressure_pa: float, t: float, tau: float, p: VehicleParams) -> float:
    """Thrust of one engine of thrust scale 1 [N] at ``t`` [s]: Eq. thrust with the
    vehicle's throttle, ``T = s(t) T_vac - A_e P`` (the exit pressure scales with the
    chamber pressure, the ambient term does not), shut down once the fuel schedule's clock
    ``tau`` [s] passes its end (:func:`engine_thrust`).

    Parameters
    ----------
    pressure_pa : float
        Ambient static pressure [Pa].
    t : float
        Time [s].
    tau : float
        Burn clock at ``t`` [s] (:func:`vehicle_fuel`).
    p : VehicleParams
        The vehicle.
    """
    tv = p.thrust_vac
    if p.throttle_on:
        tv = tv * throttle_level(t, p.throttle)
    return engine_thrust(pressure_pa, tau, tv, p.exit_area, p.burn_time)


#: Largest |angle| [rad] for which :func:`small_angle_cos_sin` sums its Taylor series
#: (degree 12 / 11): there the first omitted terms, ``x^14/14!`` and ``x^13/13!``, are below
#: 2.5e-18, i.e. under a fiftieth of an ulp of the result. Gimbal angles and bending slopes
#: stay far inside it; a larger angle goes to libm.
SMALL_ANGLE = 0.25


@njit(cache=True, _nrt=False, forceinline=True)
def _taylor_cos_sin(x: float) -> tuple[float, float]:
    z = x * x
    s = x + x * z * (-1.0 / 6.0 + z * (1.0 / 120.0 + z * (-1.0 / 5040.0 + z * (
        1.0 / 362880.0 + z * (-1.0 / 39916800.0)))))
    c = 1.0 + z * (-0.5 + z * (1.0 / 24.0 + z * (-1.0 / 720.0 + z * (1.0 / 40320.0 + z * (
        -1.0 / 3628800.0 + z * (1.0 / 479001600.0))))))
    return c, s


@njit(cache=True, _nrt=False, forceinline=True)
def small_angle_cos_sin(x: float) -> tuple[float, float]:
    """``(cos x, sin x)`` of an angle [rad] that is usually small: the Taylor series for
    ``|x| <= SMALL_ANGLE`` (within an ulp or two of libm, no call), libm beyond.

    The propulsion loads take the cosines and sines of every gimbal angle and of the
    bending slope at the nozzle in every right-hand side; as libm calls they were the
    largest single cost of the flight (docs/decisions.md #66).
    """
    if abs(x) > SMALL_ANGLE:
        return np.cos(x), np.sin(x)
    return _taylor_cos_sin(x)


@njit(cache=True, _nrt=False, forceinline=True)
def gimbal_cos_sin_into(angles: np.ndarray, offsets: np.ndarray, c: np.ndarray,
                        s: np.ndarray) -> None:
    """Cosines and sines of the gimbal angles ``angles + offsets`` [rad], written into
    ``c`` and ``s``: :func:`small_angle_cos_sin` of each, as one loop without calls or
    branches when every angle is small (the compiler vectorises it across the engines),
    libm for all when one is not."""
    n = angles.shape[0]
    small = True
    for j in range(n):
        small &= abs(angles[j] + offsets[j]) <= SMALL_ANGLE
    if small:
        for j in range(n):
            c[j], s[j] = _taylor_cos_sin(angles[j] + offsets[j])
    else:
        for j in range(n):
            a = angles[j] + offsets[j]
            c[j], s[j] = np.cos(a), np.sin(a)


@njit(cache=True, _nrt=False, forceinline=True)
def engine_force_trig(cos_lam: float, sin_lam: float, cos_mu: float, sin_mu: float,
                      cos_eta: float, sin_eta: float, thrust: float):
    """Eq. engineForce from the cosines and sines of the engine position angle
    ``lambda_i`` and of the gimbal angles ``mu_i``, ``eta_i`` (:func:`engine_force_cs`);
    returns ``(Fx, Fy, Fz)`` [N] in body axes."""
    return (thrust * cos_mu * cos_eta,
            thrust * (cos_lam * sin_mu * cos_eta + sin_lam * sin_eta),
            thrust * (sin_lam * sin_mu * cos_eta - cos_lam * sin_eta))


@njit(cache=True, _nrt=False, forceinline=True)
def engine_force_cs(cos_lam: float, sin_lam: float, mu: float, eta: float, thrust: float):
    """Thrust vector of one engine in body axes [N], Eq. engineForce.

    ``F_i = R_e1(lambda_i) R_e3(mu_i) R_e2(eta_i) T_i e1``, with the engine position angle
    given by its cosine and sine (precomputed: the layout is fixed).

    Parameters
    ----------
    cos_lam, sin_lam : float
        cos and sin of the engine angular position about the roll axis, lambda_i.
    mu, eta : float
        Gimbal angles about the engine's local z and y axes [rad].
    thrust : float
        Engine thrust T_i [N].

    Returns
    -------
    (Fx, Fy, Fz) : tuple of float
    """
    return engine_force_trig(cos_lam, sin_lam, np.cos(mu), np.sin(mu), np.cos(eta),
                             np.sin(eta), thrust)


@njit(cache=True, _nrt=False, forceinline=True)
def engine_force(lam: float, mu: float, eta: float, thrust: float):
    """Eq. engineForce for an engine at angular position ``lam`` [rad] (see
    :func:`engine_force_cs`); returns ``(Fx, Fy, Fz)`` [N] in body axes."""
    return engine_force_cs(np.cos(lam), np.sin(lam), mu, eta, thrust)


@njit(cache=True, _nrt=False, forceinline=True)
def engine_arm_cs(cos_lam: float, sin_lam: float, radius: float, gimbal_station: float,
                  xcg: float):
    """Position of an engine gimbal relative to the CG in body axes [m], Eq. ContForces.

    ``[-(L - x_cg), -r sin(lambda_i), r cos(lambda_i)]`` with ``L`` the gimbal station
    from the nose [m], ``x_cg`` the CG station from the nose [m], ``r`` the radius [m].
    """
    return (-(gimbal_station - xcg), -radius * sin_lam, radius * cos_lam)


@njit(cache=True, _nrt=False, forceinline=True)
def engine_arm(lam: float, radius: float, gimbal_station: float, xcg: float):
    """Eq. ContForces moment arm for an engine at angular position ``lam`` [rad]."""
    return engine_arm_cs(np.cos(lam), np.sin(lam), radius, gimbal_station, xcg)


@njit(cache=True, _nrt=False, forceinline=True)
def modal_value(table: np.ndarray, i: int, w: float, k: int, j: int) -> float:
    """Component ``j`` of mode ``k`` of a (n_n, n_f, 3) modal table, linear between the
    fuel nodes ``i`` and ``i + 1`` with fraction ``w`` (a single node is constant)."""
    if table.shape[0] == 1:
        return table[0, k, j]
    return table[i, k, j] + w * (table[i + 1, k, j] - table[i, k, j])


@njit(cache=True, _nrt=False, forceinline=True)
def modal_frequency(omega: np.ndarray, i: int, w: float, k: int) -> float:
    """Natural frequency [rad/s] of mode ``k`` from the (n_n, n_f) table (see modal_value)."""
    if omega.shape[0] == 1:
        return omega[0, k]
    return omega[i, k] + w * (omega[i + 1, k] - omega[i, k])


@njit(cache=True, _nrt=False, forceinline=True)
def propulsion_loads(gimbal_cos: np.ndarray, gimbal_sin: np.ndarray, xi: np.ndarray,
                     thrust: float, xcg: float, cos_lam: np.ndarray, sin_lam: np.ndarray,
                     radius: np.ndarray, gimbal_station: float, phi_nozzle: np.ndarray,
                     sigma_nozzle: np.ndarray, mode_node: int, mode_weight: float,
                     t: float, scheduled: int, schedule: np.ndarray):
    """Total engine force and moment about the CG in body axes, with bending.

    Eq. ContForces for the rigid vehicle; with bending modes, the flexible forms
    ``F_hat_i = R_e3(sigma_YT xi) R_e2(sigma_ZT xi) F_i`` and
    ``tau_hat = sum (r_i + phi_T^T xi) x F_hat_i`` of "Flexibility Effects on Engine Gimbals".

    Parameters
    ----------
    gimbal_cos, gimbal_sin : ndarray
        Cosines and sines of the gimbal angles (mu_0, eta_0, ...) with their thrust
        misalignment (:func:`gimbal_cos_sin_into`).
    xi : ndarray
        Modal coordinates [m kg^0.5] (empty for a rigid vehicle).
    thrust : float
        Thrust per engine [N].
    xcg : float
        CG station from the nose [m].
    cos_lam, sin_lam, radius : ndarray
        cos/sin of the engine angular positions lambda_i and their radii [m].
    gimbal_station : float
        Gimbal station from the nose [m].
    phi_nozzle, sigma_nozzle : ndarray (n_n, n_f, 3)
        Modal displacement and section rotation at the nozzle, tabulated on fuel fraction.
    mode_node, mode_weight : int, float
        Interval and fraction of the current fuel fraction in that table.
    t : float
        Time [s] (for the thrust schedule).
    scheduled : int
        Whether the engines follow ``schedule`` (0: every engine gives ``thrust``).
    schedule : ndarray (4, n_eng)
        Per-engine thrust schedule (:func:`engine_on_fraction`): rows thrust scale [-],
        ignition [s], start [s] and duration [s] of the thrust decay.

    Returns
    -------
    force_hat, moment_hat, force_unbent : tuple of 3 floats each
        Bent total force [N], bent total moment [N m], and the unbent total force [N]
        that drives the modes in Eq. FlexDyn.
    """
    th_y = th_z = 0.0
    dx = dy = dz = 0.0
    i, w = mode_node, mode_weight
    for k in range(xi.shape[0]):
        th_y += modal_value(sigma_nozzle, i, w, k, 1) * xi[k]
        th_z += modal_value(sigma_nozzle, i, w, k, 2) * xi[k]
        dx += modal_value(phi_nozzle, i, w, k, 0) * xi[k]
        dy += modal_value(phi_nozzle, i, w, k, 1) * xi[k]
        dz += modal_value(phi_nozzle, i, w, k, 2) * xi[k]
    cz, sz = small_angle_cos_sin(th_z)
    cy, sy = small_angle_cos_sin(th_y)
    Fx = Fy = Fz = 0.0
    Mx = My = Mz = 0.0
    Ux = Uy = Uz = 0.0
    for i in range(cos_lam.shape[0]):
        cl, sl = cos_lam[i], sin_lam[i]
        th = thrust
        if scheduled:
            th = thrust * schedule[0, i] * engine_on_fraction(t, schedule[1, i], schedule[2, i],
                                                              schedule[3, i])
        fx, fy, fz = engine_force_trig(cl, sl, gimbal_cos[2 * i], gimbal_sin[2 * i],
                                       gimbal_cos[2 * i + 1], gimbal_sin[2 * i + 1], th)
        Ux += fx
        Uy += fy
        Uz += fz
        # F_hat = R_e3(theta_z) R_e2(theta_y) F_i
        ax = cy * fx + sy * fz
        hz = -sy * fx + cy * fz
        hx = cz * ax - sz * fy
        hy = sz * ax + cz * fy
        rx, ry, rz = engine_arm_cs(cl, sl, radius[i], gimbal_station, xcg)
        rx += dx
        ry += dy
        rz += dz
        Fx += hx
        Fy += hy
        Fz += hz
        Mx += ry * hz - rz * hy
        My += rz * hx - rx * hz
        Mz += rx * hy - ry * hx
    return (Fx, Fy, Fz), (Mx, My, Mz), (Ux, Uy, Uz)


@njit(cache=True, _nrt=False, forceinline=True)
def mass_flow_rate(f: float, fdot: float, fn: np.ndarray, mass: np.ndarray) -> float:
    """Propellant mass flow leaving the vehicle [kg/s] (positive while burning).

    ``-dm/dt`` of the piecewise-linear mass table of :func:`mass_properties`: the slope
    ``dm/df`` [kg] of the interval holding ``f`` times the fuel-fraction rate ``fdot``
    [1/s]; zero outside the table (held) and once the schedule ends.
    """
    i, _ = grid_index(fn, f)
    inside = fn[0] <= f <= fn[fn.shape[0] - 1]
    if not inside:
        return 0.0
    return -fdot * (mass[i + 1] - mass[i]) / (fn[i + 1] - fn[i])


@njit(cache=True, _nrt=False, forceinline=True)
def jet_damping_moment(omega: tuple, mdot_engine: float, cos_lam: np.ndarray,
                       sin_lam: np.ndarray, radius: np.ndarray, gimbal_station: float,
                       xcg: float):
    """Jet-damping moment of the exhaust about the CG in body axes [N m].

    Thomson, *Introduction to Space Dynamics* (1961), Ch. 9 (variable-mass bodies), and
    Eke & Mao (2002), for a body whose mass leaves through its nozzles: the flow carries
    out the angular momentum ``mdot r_e x (omega x r_e)`` of the matter it takes, so
    ``M_jd = - sum_i mdot_i r_i x (omega x r_i) = - sum_i mdot_i (|r_i|^2 omega -
    r_i (r_i . omega))`` with ``r_i`` the exit of engine ``i`` relative to the CG
    (the gimbal position of Eq. ContForces; docs/theory.md derives it).

    Parameters
    ----------
    omega : tuple of 3 float
        Body angular velocity [rad/s].
    mdot_engine : float
        Mass flow of each engine [kg/s].
    cos_lam, sin_lam, radius : ndarray
        Engine angular positions (cos, sin) and radii [m].
    gimbal_station, xcg : float
        Nozzle station and CG station from the nose [m].
    """
    Mx = My = Mz = 0.0
    for i in range(cos_lam.shape[0]):
        rx, ry, rz = engine_arm_cs(cos_lam[i], sin_lam[i], radius[i], gimbal_station, xcg)
        r2 = rx * rx + ry * ry + rz * rz
        rw = rx * omega[0] + ry * omega[1] + rz * omega[2]
        Mx -= mdot_engine * (r2 * omega[0] - rx * rw)
        My -= mdot_engine * (r2 * omega[1] - ry * rw)
        Mz -= mdot_engine * (r2 * omega[2] - rz * rw)
    return Mx, My, Mz


@njit(cache=True, _nrt=False, forceinline=True)
def tail_wags_dog_loads(gimbal_acc: np.ndarray, cos_lam: np.ndarray, sin_lam: np.ndarray,
                        radius: np.ndarray, gimbal_station: float, xcg: float,
                        moving_mass: float, cg_offset: float, inertia_gimbal: float):
    """Inertial reaction of the gimballed engines on the vehicle ("tail-wags-dog").

    Engine ``i`` turns about its gimbal by the body-axis rotation
    ``theta_i = R_e1(lambda_i) [0, eta_i, mu_i]`` (the small-angle form of Eq.
    engineForce); its CG, ``l_R`` aft of the gimbal, moves by ``d_i = theta_i x (-l_R e1)``.
    The reaction on the vehicle is the force ``-m_R d_i''`` and, about the CG, the moment
    ``-(I_cg theta_i'' + rho_i x m_R d_i'')`` with ``rho_i`` the engine CG relative to the
    vehicle CG and ``I_cg = I_R - m_R l_R^2`` (Greensite, *Analysis and Design of Space
    Vehicle Flight Control Systems*, 1970, Ch. 5, "tail-wags-dog"; in pitch it is
    ``-(m_R l_R l_c + I_R) eta''``, whence the zeros ``omega_twd^2 = T l_c / (m_R l_R l_c
    + I_R)``). Rate-product (Coriolis) terms of the engine motion are neglected.

    Parameters
    ----------
    gimbal_acc : ndarray (2 n_eng,)
        Gimbal angular accelerations (mu_0'', eta_0'', ...) [rad/s^2].
    cos_lam, sin_lam, radius : ndarray
        Engine angular positions (cos, sin) and radii [m].
    gimbal_station, xcg : float
        Gimbal station and CG station from the nose [m].
    moving_mass, cg_offset, inertia_gimbal : float
        Engine moving mass m_R [kg], its CG offset aft of the gimbal l_R [m] and its
        transverse inertia about the gimbal I_R [kg m^2].

    Returns
    -------
    force, moment, couple : tuple of 3 floats each
        Total reaction force [N], its moment about the CG [N m], and the pure couple part
        ``-sum I_cg theta''`` [N m] (it drives the bending modes through sigma_T).
    """
    i_cg = inertia_gimbal - moving_mass * cg_offset * cg_offset
    Fx = Fy = Fz = 0.0
    Mx = My = Mz = 0.0
    Cx = Cy = Cz = 0.0
    for i in range(cos_lam.shape[0]):
        cl, sl = cos_lam[i], sin_lam[i]
        mu_dd, eta_dd = gimbal_acc[2 * i], gimbal_acc[2 * i + 1]
        ay = cl * eta_dd - sl * mu_dd  # theta'' about body y
        az = sl * eta_dd + cl * mu_dd  # theta'' about body z
        # d'' = theta'' x (-l_R e1) = (0, -l_R az, l_R ay); reaction -m_R d''
        fy = moving_mass * cg_offset * az
        fz = -moving_mass * cg_offset * ay
        rx, ry, rz = engine_arm_cs(cl, sl, radius[i], gimbal_station, xcg)
        rx -= cg_offset
        Fy += fy
        Fz += fz
        cy = -i_cg * ay
        cz = -i_cg * az
        Cy += cy
        Cz += cz
        Mx += ry * fz - rz * fy
        My += -rx * fz + cy
        Mz += rx * fy + cz
    return (Fx, Fy, Fz), (Mx, My, Mz), (Cx, Cy, Cz)


@njit(cache=True, _nrt=False, forceinline=True)
def slosh_frequency_squared(axial_specific_force: float, kappa: float) -> float:
    """Slosh natural frequency squared [rad^2/s^2] of a cylindrical tank mode.

    Abramson, NASA SP-106 (1966), Ch. 6 / Dodge, SwRI (2000), Ch. 3:
    ``omega_n^2 = (a xi_n / R) tanh(xi_n h / R)`` with the axial specific force ``a``
    [m/s^2] (thrust and drag over mass: the field that restores the free surface) and
    ``kappa = (xi_n / R) tanh(xi_n h / R)`` [1/m] from the tank geometry and fill level
    (:func:`flexlv.model.slosh.slosh_kappa`). No restoring field (``a <= 0``, coast) gives
    zero: the liquid floats.
    """
    if axial_specific_force <= 0.0:
        return 0.0
    return axial_specific_force * kappa


@njit(cache=True, _nrt=False, forceinline=True)
def _table_value(table: np.ndarray, i: int, w: float, k: int) -> float:
    """Column ``k`` of a (n_n, n) table on fuel-fraction nodes, linear (one node: constant)."""
    if table.shape[0] == 1:
        return table[0, k]
    return table[i, k] + w * (table[i + 1, k] - table[i, k])


@njit(cache=True, inline="always")
def derivative_scratch(p: VehicleParams) -> np.ndarray:
    """Scratch array that :func:`derivatives_into` needs for the record ``p``, compiled:
    every caller, Python or compiled, sizes it here.

    With slosh (``n = 6 + 2 n_s``): rows ``0 .. n-1`` the mass matrix, row ``n`` the
    right-hand side and solution, rows ``n+1 .. n+3`` the fluid inertia
    (:func:`slosh_coupled_accelerations`); always, the last two rows the cosines and
    sines of the gimbal angles (:func:`gimbal_cos_sin_into`). Shape ``(n + 6, max(n, 9,
    2 n_eng))``, or ``(2, 2 n_eng)`` without slosh.

    Parameters
    ----------
    p : VehicleParams
        Vehicle record.
    """
    n_ax = 2 * p.engine_lambda.shape[0]
    if p.n_slosh == 0:
        return np.zeros((2, max(n_ax, 1)))
    nn = 6 + 2 * p.n_slosh
    return np.zeros((nn + 6, max(nn, 9, n_ax)))


@njit(cache=True, _nrt=False, forceinline=True)
def solve_in_place(a: np.ndarray, b: np.ndarray, n: int) -> None:
    """Solve ``a[:n, :n] y = b[:n]`` in place (``b`` becomes ``y``; ``a`` is overwritten):
    Gaussian elimination with partial pivoting (Golub & Van Loan, *Matrix Computations*,
    4th ed., Alg. 3.4.1), for the small dense slosh mass matrix of
    :func:`slosh_coupled_accelerations` inside the flight loop, which allocates nothing
    (LAPACK's ``gesv`` through ``np.linalg.solve`` needs new arrays)."""
    for k in range(n):
        piv, big = k, abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                piv, big = i, abs(a[i, k])
        if piv != k:
            for j in range(n):
                a[k, j], a[piv, j] = a[piv, j], a[k, j]
            b[k], b[piv] = b[piv], b[k]
        for i in range(k + 1, n):
            f = a[i, k] / a[k, k]
            if f != 0.0:
                for j in range(k + 1, n):
                    a[i, j] -= f * a[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        acc = b[k]
        for j in range(k + 1, n):
            acc -= a[k, j] * b[j]
        b[k] = acc / a[k, k]


@njit(cache=True, _nrt=False, no_cpython_wrapper=True)
def slosh_coupled_accelerations(x: np.ndarray, ix_s: int, ns: int, m: float, J: tuple,
                                Jdot: tuple, xcg: float, g_body: tuple, force: tuple,
                                moment: tuple, axial_specific_force: float, fuel: float,
                                p: VehicleParams, scratch: np.ndarray) -> None:
    """Accelerations of the vehicle carrying spring-mass slosh elements (Eq. RigidDyn with
    slosh).

    The body reference point O is the CG of the mass table (slosh masses at rest). The
    rigid part has mass ``m_r = m - sum m_n``, first moment ``-sum m_n b_n e1`` and inertia
    ``J - sum m_n b_n^2`` about the transverse axes (``b_n = x_cg - s_n``, ``s_n`` the
    station of slosh mass ``n``); each slosh mass sits at ``rho_n = (b_n, y_n, z_n)`` and
    moves laterally against the spring ``k_n = m_n omega_n^2`` and damper
    ``c_n = 2 zeta_n m_n omega_n`` (:func:`slosh_frequency_squared`). Newton-Euler for
    the rigid part and each mass, internal reactions eliminated (Bryson, *Control of
    Spacecraft and Aircraft*, 1994, Ch. 11; Abramson SP-106 Ch. 6 for the model):

    * ``m A + omega' x S + sum m_n rho_n'' = F + m g - omega x (omega x S) - 2 omega x P``
    * ``S x A + J_f omega' + sum m_n rho_n x rho_n'' = M + S x g - J' omega -
      omega x J_r omega - sum m_n rho_n x (omega x (omega x rho_n) + 2 omega x rho_n')``
    * ``m_n (A + omega' x rho_n + rho_n'')_lat = m_n g_lat - k_n r_n - c_n r_n' -
      m_n (omega x (omega x rho_n) + 2 omega x rho_n')_lat``

    with ``A`` the inertial acceleration of O in body axes, ``S = sum m_n (0, y_n, z_n)``,
    ``P = sum m_n rho_n'``, ``J_f = J_r + sum m_n (|rho_n|^2 I - rho_n rho_n^T)``. The
    symmetric mass matrix is solved for ``(A, omega', y_n'', z_n'')``.

    Parameters
    ----------
    x : ndarray
        State vector; slosh states from ``ix_s``: y (ns), z (ns), y' (ns), z' (ns) [m, m/s].
    ix_s, ns : int
        Index of the first slosh state and number of slosh elements.
    m : float
        Vehicle mass of the table [kg].
    J, Jdot : tuple of 3 float
        Principal inertias about the table CG [kg m^2] and their rates [kg m^2/s].
    xcg : float
        CG station from the nose [m].
    g_body : tuple of 3 float
        Gravity in body axes [m/s^2].
    force, moment : tuple of 3 float
        External force [N] on the rigid part and its moment about O [N m] (aerodynamics,
        thrust, tail-wags-dog, jet damping).
    axial_specific_force : float
        Restoring field along body x [m/s^2].
    fuel : float
        Fuel fraction [-] (the slosh tables' abscissa).
    p : VehicleParams
        Slosh tables and damping.
    scratch : ndarray
        Work array of :func:`derivative_scratch`; the result is written into its row
        ``6 + 2 ns``: ``A`` (3) [m/s^2], ``omega'`` (3) [rad/s^2], ``y_n''`` (ns),
        ``z_n''`` (ns) [m/s^2].
    """
    nn = 6 + 2 * ns
    M = scratch  # rows 0..nn-1: the mass matrix; row nn: right-hand side, then solution
    r = scratch[nn]
    Jf = scratch[nn + 1:nn + 4]  # (3, 3) in the first three columns
    for i in range(nn):
        r[i] = 0.0
        for j in range(nn):
            M[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            Jf[i, j] = 0.0
    w0, w1, w2 = x[IX_OMEGA], x[IX_OMEGA + 1], x[IX_OMEGA + 2]
    si, sw = grid_index(p.slosh_fuel_nodes, fuel)
    Jxr, Jyr, Jzr = J[0], J[1], J[2]
    Sy = Sz = 0.0
    Py = Pz = 0.0
    for n in range(ns):
        mn = _table_value(p.slosh_mass, si, sw, n)
        if mn <= 1e-12 * m:
            # an empty tank: no sloshing mass acts on the vehicle; its (meaningless) states
            # relax to zero (y'' = -y - y'), so a linear model has no spurious free poles
            M[6 + n, 6 + n] = 1.0
            M[6 + ns + n, 6 + ns + n] = 1.0
            r[6 + n] = -x[ix_s + n] - x[ix_s + 2 * ns + n]
            r[6 + ns + n] = -x[ix_s + ns + n] - x[ix_s + 3 * ns + n]
            continue
        b = xcg - _table_value(p.slosh_station, si, sw, n)
        y, z = x[ix_s + n], x[ix_s + ns + n]
        yd, zd = x[ix_s + 2 * ns + n], x[ix_s + 3 * ns + n]
        Jyr -= mn * b * b
        Jzr -= mn * b * b
        Sy += mn * y
        Sz += mn * z
        Py += mn * yd
        Pz += mn * zd
        # J_f contribution m (|rho|^2 I - rho rho^T)
        r2 = b * b + y * y + z * z
        rho = (b, y, z)
        for a in range(3):
            for c in range(3):
                Jf[a, c] -= mn * rho[a] * rho[c]
            Jf[a, a] += mn * r2
        # omega x rho, omega x (omega x rho), omega x rho'
        wr = (w1 * z - w2 * y, w2 * b - w0 * z, w0 * y - w1 * b)
        wwr = (w1 * wr[2] - w2 * wr[1], w2 * wr[0] - w0 * wr[2], w0 * wr[1] - w1 * wr[0])
        wv = (w1 * zd - w2 * yd, -w0 * zd, w0 * yd)
        acc = (wwr[0] + 2.0 * wv[0], wwr[1] + 2.0 * wv[1], wwr[2] + 2.0 * wv[2])
        # moment rows: - m rho x acc
        r[3] -= mn * (y * acc[2] - z * acc[1])
        r[4] -= mn * (z * acc[0] - b * acc[2])
        r[5] -= mn * (b * acc[1] - y * acc[0])
        # slosh rows
        om2 = slosh_frequency_squared(axial_specific_force, _table_value(p.slosh_kappa, si,
                                                                           sw, n))
        om = np.sqrt(om2)
        k = mn * om2
        cdamp = 2.0 * p.slosh_zeta[n] * mn * om
        iy, iz = 6 + n, 6 + ns + n
        r[iy] = mn * (g_body[1] - acc[1]) - k * y - cdamp * yd
        r[iz] = mn * (g_body[2] - acc[2]) - k * z - cdamp * zd
        M[iy, iy] = mn
        M[iz, iz] = mn
        M[1, iy] = M[iy, 1] = mn
        M[2, iz] = M[iz, 2] = mn
        # rho x e_y = (-z, 0, b); rho x e_z = (y, -b, 0)
        M[3, iy] = M[iy, 3] = -mn * z
        M[5, iy] = M[iy, 5] = mn * b
        M[3, iz] = M[iz, 3] = mn * y
        M[4, iz] = M[iz, 4] = -mn * b
    Jf[0, 0] += Jxr
    Jf[1, 1] += Jyr
    Jf[2, 2] += Jzr
    for a in range(3):
        M[a, a] = m
        for c in range(3):
            M[3 + a, 3 + c] = Jf[a, c]
    # [S x] with S = (0, Sy, Sz): rows of omega' x S = -[S x] omega' in the force rows
    Sx = ((0.0, -Sz, Sy), (Sz, 0.0, 0.0), (-Sy, 0.0, 0.0))
    for a in range(3):
        for c in range(3):
            M[a, 3 + c] = -Sx[a][c]
            M[3 + a, c] = Sx[a][c]
    # force rows: F + m g - omega x (omega x S) - 2 omega x P
    wS = (w1 * Sz - w2 * Sy, -w0 * Sz, w0 * Sy)
    wwS = (w1 * wS[2] - w2 * wS[1], w2 * wS[0] - w0 * wS[2], w0 * wS[1] - w1 * wS[0])
    wP = (w1 * Pz - w2 * Py, -w0 * Pz, w0 * Py)
    for a in range(3):
        r[a] = force[a] + m * g_body[a] - wwS[a] - 2.0 * wP[a]
    # moment rows: M + S x g - J' omega - omega x J_r omega (+ the slosh terms above)
    Sg = (Sy * g_body[2] - Sz * g_body[1], Sz * g_body[0], -Sy * g_body[0])
    r[3] += moment[0] + Sg[0] - Jdot[0] * w0 - w1 * w2 * (Jzr - Jyr)
    r[4] += moment[1] + Sg[1] - Jdot[1] * w1 - w2 * w0 * (Jxr - Jzr)
    r[5] += moment[2] + Sg[2] - Jdot[2] * w2 - w0 * w1 * (Jyr - Jxr)
    solve_in_place(M, r, nn)


@njit(cache=True, _nrt=False, forceinline=True)
def wind_velocity(altitude_m: float, wind_alt: np.ndarray, wind_ned: np.ndarray):
    """Wind (air-mass) velocity in the inertial NED frame [m/s] at ``altitude_m`` [m].

    A profile ``wind_ned`` (n, 3) [m/s] tabulated on ``wind_alt`` [m]; a single row is the
    paper's constant wind.
    """
    if wind_ned.shape[0] == 1:
        return wind_ned[0, 0], wind_ned[0, 1], wind_ned[0, 2]
    i, w = grid_index(wind_alt, altitude_m)
    return (wind_ned[i, 0] + w * (wind_ned[i + 1, 0] - wind_ned[i, 0]),
            wind_ned[i, 1] + w * (wind_ned[i + 1, 1] - wind_ned[i, 1]),
            wind_ned[i, 2] + w * (wind_ned[i + 1, 2] - wind_ned[i, 2]))


@njit(cache=True, _nrt=False, forceinline=True)
def aerodynamic_loads(vx: float, vy: float, vz: float, p_rate: float, q_rate: float,
                      r_rate: float, rho: float, sound_speed: float, xcg: float,
                      ref_area: float, ref_length: float, roll_ref_length: float,
                      alpha_grid: np.ndarray, mach_grid: np.ndarray, ca_table: np.ndarray,
                      cn_table: np.ndarray, xcp_table: np.ndarray, cmq: float, cnr: float,
                      clp: float):
    """Aerodynamic force and moment about the CG in body axes (F_aero, M_aero of Eq. RigidDyn).

    Body of revolution: the axial and normal force coefficients and the centre of
    pressure are tabulated on the total angle of attack and Mach; the normal force lies in
    the plane of incidence, which gives the negative-alpha and sideslip data by symmetry.
    Damping: ``M = qbar S l (l w / 2V) C_w`` for ``C_lp`` (l = D), ``C_mq``, ``C_nr`` (l = L).

    Parameters
    ----------
    vx, vy, vz : float
        Velocity of the CG relative to the air, body axes [m/s].
    p_rate, q_rate, r_rate : float
        Body angular rates [rad/s].
    rho : float
        Air density [kg/m^3].
    sound_speed : float
        Speed of sound [m/s].
    xcg : float
        CG station from the nose [m].
    ref_area, ref_length, roll_ref_length : float
        Reference area [m^2] and damping reference lengths [m].
    alpha_grid, mach_grid : ndarray
        Total angle of attack [rad] and Mach grids of the tables.
    ca_table, cn_table, xcp_table : ndarray
        C_A, C_N [-] and centre-of-pressure station from the nose [m].
    cmq, cnr, clp : float
        Damping derivatives per rad.

    Returns
    -------
    (Fx, Fy, Fz), (Mx, My, Mz) : tuples [N], [N m]
    """
    speed = np.sqrt(vx * vx + vy * vy + vz * vz)
    if speed < 1e-6:
        return (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    cross_speed = np.sqrt(vy * vy + vz * vz)
    alpha_t = np.arctan2(cross_speed, vx)
    mach = speed / sound_speed
    qbar_s = 0.5 * rho * speed * speed * ref_area
    ia, wa = grid_index(alpha_grid, alpha_t)
    im, wm = grid_index(mach_grid, mach)
    ca = bilinear(ca_table, ia, wa, im, wm)
    cn = bilinear(cn_table, ia, wa, im, wm)
    xcp = bilinear(xcp_table, ia, wa, im, wm)
    Fx = -qbar_s * ca
    Fy = Fz = 0.0
    if cross_speed > 1e-9:
        Fy = -qbar_s * cn * vy / cross_speed
        Fz = -qbar_s * cn * vz / cross_speed
    lever = xcg - xcp  # centre of pressure ahead of the CG when positive
    damp = 0.25 * rho * speed * ref_area
    Mx = damp * roll_ref_length**2 * clp * p_rate
    My = -lever * Fz + damp * ref_length**2 * cmq * q_rate
    Mz = lever * Fy + damp * ref_length**2 * cnr * r_rate
    return (Fx, Fy, Fz), (Mx, My, Mz)


@njit(cache=True, _nrt=False, forceinline=True)
def actuator_derivatives(angle: float, rate: float, command: float, wn: float, zeta: float,
                         rate_limit: float, position_limit: float):
    """Second-order TVC actuator with position and rate limits, per gimbal axis.

    ``angle'' = wn^2 (sat(command) - angle) - 2 zeta wn angle'``, the angle rate held
    within ``rate_limit`` [rad/s] and the angle stopped at ``position_limit`` [rad].

    The rate limit is a hard bound, not a stiff spring: on the limit (``|rate| >=
    rate_limit``) the acceleration may only bring the rate back inside (``acc`` is clipped
    to ``<= 0`` on the upper limit, ``>= 0`` on the lower), and the angle moves at the
    clipped rate. A rate state that an integration stage carries past the limit is *not*
    pulled back here: :func:`flexlv.core.engine.project_actuators` projects the rate states
    onto ``[-rate_limit, +rate_limit]`` after each RK4 step (as the quaternion is
    renormalised), so the logged rate never exceeds the limit and the scheme stays
    bounded at any step (a pull-back term ``-2 wn (rate - limit)`` would be a stiff term
    that explicit RK4 cannot integrate once ``wn h`` is large: 1e46 deg/s at 40 ms).

    Parameters
    ----------
    angle, rate : float
        Gimbal angle [rad] and rate [rad/s].
    command : float
        Commanded angle [rad].
    wn, zeta : float
        Natural frequency [rad/s] and damping ratio [-].
    rate_limit, position_limit : float
        Rate limit [rad/s] and angle limit [rad].

    Returns
    -------
    d_angle, d_rate : float
        [rad/s], [rad/s^2].
    """
    cmd = min(max(command, -position_limit), position_limit)
    acc = wn * wn * (cmd - angle) - 2.0 * zeta * wn * rate
    # on the rate limit: no acceleration that would carry the rate further out
    if rate >= rate_limit:
        acc = min(acc, 0.0)
    elif rate <= -rate_limit:
        acc = max(acc, 0.0)
    d_angle = min(max(rate, -rate_limit), rate_limit)
    if (angle >= position_limit and d_angle > 0.0) or (angle <= -position_limit and d_angle < 0.0):
        d_angle = 0.0
    return d_angle, acc


@njit(cache=True, _nrt=False, forceinline=True)
def air_data_t(x: np.ndarray, c: tuple, wind_alt: np.ndarray, wind_ned: np.ndarray):
    """:func:`air_data` with the rotation matrix as a row-major 9-tuple ``c`` (no array:
    the dynamics call this four times per RK4 step)."""
    altitude = -x[IX_POS + 2]
    _, pressure, rho, a = us1976(altitude)
    wn, we, wd = wind_velocity(altitude, wind_alt, wind_ned)
    vx = x[IX_VEL] - (c[0] * wn + c[3] * we + c[6] * wd)
    vy = x[IX_VEL + 1] - (c[1] * wn + c[4] * we + c[7] * wd)
    vz = x[IX_VEL + 2] - (c[2] * wn + c[5] * we + c[8] * wd)
    return (vx, vy, vz), altitude, pressure, rho, a


@njit(cache=True, _nrt=False, forceinline=True)
def air_data(x: np.ndarray, C: np.ndarray, wind_alt: np.ndarray, wind_ned: np.ndarray):
    """Air-relative velocity in body axes [m/s] and the atmosphere at the vehicle.

    ``C`` is the body-to-inertial rotation matrix of the state's quaternion; the wind
    profile is as in :func:`wind_velocity`.

    Returns
    -------
    (vx, vy, vz), altitude [m], pressure [Pa], density [kg/m^3], sound speed [m/s]
    """
    c = (C[0, 0], C[0, 1], C[0, 2], C[1, 0], C[1, 1], C[1, 2], C[2, 0], C[2, 1], C[2, 2])
    return air_data_t(x, c, wind_alt, wind_ned)


@njit(cache=True)
def derivatives(t: float, x: np.ndarray, u: np.ndarray, p: VehicleParams) -> np.ndarray:
    """State derivative ``xdot = f(t, x, u, p)`` of the flexible 6-DOF vehicle (pure; see
    :func:`derivatives_into` for the equations)."""
    xdot = np.empty_like(x)
    scratch = derivative_scratch(p)
    derivatives_into(xdot, t, x, u, p, scratch, scratch)
    return xdot


@njit(cache=True, inline="always")
def derivatives_into(xdot: np.ndarray, t: float, x: np.ndarray, u: np.ndarray,
                     p: VehicleParams, scratch: np.ndarray,
                     couplings: np.ndarray | None) -> None:
    """Write ``f(t, x, u, p)`` of the flexible 6-DOF vehicle into ``xdot``.

    The same function as :func:`derivatives` without allocating (the integrator calls it
    four times per step into work arrays; ``scratch`` from :func:`derivative_scratch`).

    Translational and rotational dynamics of Eq. RigidDyn (with the ``Jdot omega`` term),
    quaternion kinematics, position kinematics, the TVC actuators, and the bending modes
    of Eq. FlexDyn (driven by the unbent engine forces, as in the paper). Beyond the paper,
    each switched on by the vehicle record: propellant slosh
    (:func:`slosh_coupled_accelerations`), the engines' inertial reaction
    (:func:`tail_wags_dog_loads`, also driving the modes) and the jet-damping moment of the
    variable-mass rotational equation (:func:`jet_damping_moment`). With all three off the
    equations, and their floating-point operations, are the paper's.

    Parameters
    ----------
    t : float
        Time [s].
    x : ndarray
        State vector (layout in :mod:`flexlv.core.params`), SI units.
    u : ndarray
        Commanded gimbal angles [rad].
    p : VehicleParams
        Frozen vehicle parameters.
    scratch : ndarray
        Work array of :func:`derivative_scratch` (the slosh mass matrix).
    couplings : ndarray or None
        ``scratch`` again for a record that may carry a coupling beyond the paper; None
        for one with none (no slosh, no tail-wags-dog, the paper's rotational equation:
        :func:`flexlv.core.engine.couplings_argument`). Each coupling is taken only when
        this is an array and the record switches it on; with None numba prunes them
        before typing, so the paper's flight never compiles
        :func:`slosh_coupled_accelerations` (4.9 s of a cold run's CPU),
        :func:`tail_wags_dog_loads` or :func:`jet_damping_moment` (docs/decisions.md
        #102).
    """
    n_eng = p.engine_lambda.shape[0]
    ig_rate = IX_GIMBAL + 2 * n_eng
    ix_xi = IX_GIMBAL + 4 * n_eng
    nf = p.n_modes
    q = x[IX_QUAT : IX_QUAT + 4]
    u_, v_, w_ = x[IX_VEL], x[IX_VEL + 1], x[IX_VEL + 2]
    pr, qr, rr = x[IX_OMEGA], x[IX_OMEGA + 1], x[IX_OMEGA + 2]
    C = dcm_tuple(q[0], q[1], q[2], q[3])
    # vehicle_fuel written out: an inlined function taking the record costs the reference
    # counts of all its arrays on every call
    tau, rate = t, 1.0
    if p.burn_clock_on:
        tau, rate = burn_clock(t, p.burn_clock)
    f, fdot = fuel_fraction(tau, p.burn_time, p.fuel_start, p.fuel_end)
    fdot = fdot * rate
    m, xcg, J, Jdot = mass_properties(f, fdot, p.fuel_nodes, p.mass_nodes, p.xcg_nodes,
                                      p.inertia_nodes)
    (vx, vy, vz), _, pressure, rho, a = air_data_t(x, C, p.wind_alt, p.wind_ned)
    Fa, Ma = aerodynamic_loads(vx, vy, vz, pr, qr, rr, rho, a, xcg, p.ref_area, p.ref_length,
                               p.roll_ref_length, p.aero_alpha, p.aero_mach, p.aero_ca,
                               p.aero_cn, p.aero_xcp, p.cmq, p.cnr, p.clp)
    thrust = vehicle_thrust(pressure, t, tau, p)
    mi, mw = grid_index(p.mode_fuel_nodes, f)
    gc, gs = scratch[scratch.shape[0] - 2], scratch[scratch.shape[0] - 1]
    gimbal_cos_sin_into(x[IX_GIMBAL:ig_rate], p.gimbal_offset, gc, gs)
    Ft, Mt, Fu = propulsion_loads(gc, gs, x[ix_xi : ix_xi + nf], thrust, xcg,
                                  p.engine_cos_lambda, p.engine_sin_lambda, p.engine_radius,
                                  p.gimbal_station, p.phi_nozzle, p.sigma_nozzle, mi, mw,
                                  t, p.engine_schedule_on, p.engine_schedule)

    wn, zeta, rl, pl = p.act_wn, p.act_zeta, p.act_rate_limit, p.act_pos_limit
    for j in range(2 * n_eng):
        d_angle, d_rate = actuator_derivatives(x[IX_GIMBAL + j], x[ig_rate + j], u[j], wn, zeta,
                                               rl, pl)
        xdot[IX_GIMBAL + j] = d_angle
        xdot[ig_rate + j] = d_rate
    # tail-wags-dog: the inertial reaction of the gimbal accelerations just computed
    twd = couplings is not None and (p.engine_moving_mass > 0.0 or p.engine_inertia > 0.0)
    if twd:
        Ftw, Mtw, Ctw = tail_wags_dog_loads(xdot[ig_rate : ig_rate + 2 * n_eng],
                                            p.engine_cos_lambda, p.engine_sin_lambda,
                                            p.engine_radius, p.gimbal_station, xcg,
                                            p.engine_moving_mass, p.engine_cg_offset,
                                            p.engine_inertia)
        Fu = (Fu[0] + Ftw[0], Fu[1] + Ftw[1], Fu[2] + Ftw[2])
        Ft = (Ft[0] + Ftw[0], Ft[1] + Ftw[1], Ft[2] + Ftw[2])
        Mt = (Mt[0] + Mtw[0], Mt[1] + Mtw[1], Mt[2] + Mtw[2])
    else:
        Ctw = (0.0, 0.0, 0.0)
    if (couplings is not None and p.rotational_equation == ROTATION_VARIABLE_MASS
            and thrust > 0.0):
        mdot = mass_flow_rate(f, fdot, p.fuel_nodes, p.mass_nodes) / n_eng
        Mj = jet_damping_moment((pr, qr, rr), mdot, p.engine_cos_lambda, p.engine_sin_lambda,
                                p.engine_radius, p.gimbal_station, xcg)
        Mt = (Mt[0] + Mj[0], Mt[1] + Mj[1], Mt[2] + Mj[2])

    for i in range(3):
        xdot[IX_POS + i] = C[3 * i] * u_ + C[3 * i + 1] * v_ + C[3 * i + 2] * w_
    g = p.gravity
    Jx, Jy, Jz = J
    ns = p.n_slosh
    if couplings is None or ns == 0:
        # m (Vdot + omega x V) = m g R_I^B e3 + F_aero + F_T
        xdot[IX_VEL] = g * C[6] + (Fa[0] + Ft[0]) / m - (qr * w_ - rr * v_)
        xdot[IX_VEL + 1] = g * C[7] + (Fa[1] + Ft[1]) / m - (rr * u_ - pr * w_)
        xdot[IX_VEL + 2] = g * C[8] + (Fa[2] + Ft[2]) / m - (pr * v_ - qr * u_)
        # Jdot omega + J omegadot + omega x J omega = M_aero + tau   (J principal)
        xdot[IX_OMEGA] = (Ma[0] + Mt[0] - Jdot[0] * pr - (qr * rr * (Jz - Jy))) / Jx
        xdot[IX_OMEGA + 1] = (Ma[1] + Mt[1] - Jdot[1] * qr - (rr * pr * (Jx - Jz))) / Jy
        xdot[IX_OMEGA + 2] = (Ma[2] + Mt[2] - Jdot[2] * rr - (pr * qr * (Jy - Jx))) / Jz
    else:
        ix_s = ix_xi + 2 * nf
        force = (Fa[0] + Ft[0], Fa[1] + Ft[1], Fa[2] + Ft[2])
        slosh_coupled_accelerations(
            x, ix_s, ns, m, J, Jdot, xcg, (g * C[6], g * C[7], g * C[8]), force,
            (Ma[0] + Mt[0], Ma[1] + Mt[1], Ma[2] + Mt[2]), force[0] / m, f, p, couplings)
        acc = couplings[6 + 2 * ns]
        xdot[IX_VEL] = acc[0] - (qr * w_ - rr * v_)
        xdot[IX_VEL + 1] = acc[1] - (rr * u_ - pr * w_)
        xdot[IX_VEL + 2] = acc[2] - (pr * v_ - qr * u_)
        xdot[IX_OMEGA] = acc[3]
        xdot[IX_OMEGA + 1] = acc[4]
        xdot[IX_OMEGA + 2] = acc[5]
        for n in range(2 * ns):
            xdot[ix_s + n] = x[ix_s + 2 * ns + n]
            xdot[ix_s + 2 * ns + n] = acc[6 + n]
    # qdot = 1/2 q * [0, omega]
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    xdot[IX_QUAT] = 0.5 * (-q1 * pr - q2 * qr - q3 * rr)
    xdot[IX_QUAT + 1] = 0.5 * (q0 * pr + q2 * rr - q3 * qr)
    xdot[IX_QUAT + 2] = 0.5 * (q0 * qr - q1 * rr + q3 * pr)
    xdot[IX_QUAT + 3] = 0.5 * (q0 * rr + q1 * qr - q2 * pr)
    for k in range(nf):
        gen_force = (modal_value(p.phi_nozzle, mi, mw, k, 0) * Fu[0]
                     + modal_value(p.phi_nozzle, mi, mw, k, 1) * Fu[1]
                     + modal_value(p.phi_nozzle, mi, mw, k, 2) * Fu[2])
        if twd:
            # the engines' reaction couple acts on the structure through the nozzle slope
            gen_force += (modal_value(p.sigma_nozzle, mi, mw, k, 1) * Ctw[1]
                          + modal_value(p.sigma_nozzle, mi, mw, k, 2) * Ctw[2])
        om = modal_frequency(p.mode_omega, mi, mw, k)
        xdot[ix_xi + k] = x[ix_xi + nf + k]
        xdot[ix_xi + nf + k] = (
            -om * om * x[ix_xi + k] - 2.0 * p.mode_zeta[k] * om * x[ix_xi + nf + k] + gen_force
        )


@njit(cache=True)
def sensor_measurement(t: float, x: np.ndarray, p: VehicleParams
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Attitude quaternion and body rates seen by the IMU at the sensor station
    (:func:`sensor_measurement_into`, returning new arrays).

    Returns
    -------
    q_measured : ndarray
        Sensor-frame attitude quaternion (sensor -> inertial).
    omega_measured : ndarray
        Measured body rates [rad/s].
    """
    qm = np.empty(4)
    wm = np.empty(3)
    sensor_measurement_into(qm, wm, t, x, p)
    return qm, wm


@njit(cache=True, inline="always")
def sensor_measurement_into(qm: np.ndarray, wm: np.ndarray, t: float, x: np.ndarray,
                            p: VehicleParams) -> None:
    """Attitude quaternion and body rates seen by the IMU at the sensor station, written
    into ``qm`` (sensor -> inertial) and ``wm`` [rad/s] (allocates nothing).

    Eqs. R_Bf and omega_m: the sensor frame is the body frame turned by the local bending
    rotation ``theta_G = sigma_G^T xi`` (small angles), and the gyros measure
    ``omega_m = omega + sigma_G^T xi_dot + b`` with ``b`` the gyro bias (a campaign
    dispersion, zero when nominal). Without modes and bias both equal the rigid values.

    Parameters
    ----------
    qm, wm : ndarray
        Outputs: measured quaternion (4) and body rates (3) [rad/s].
    t : float
        Time [s].
    x : ndarray
        Plant state (SI).
    p : VehicleParams
        Frozen vehicle parameters.
    """
    n_eng = p.engine_lambda.shape[0]
    ix_xi = IX_GIMBAL + 4 * n_eng
    nf = p.n_modes
    for j in range(3):
        wm[j] = x[IX_OMEGA + j] + p.gyro_bias[j]
    if nf == 0:
        for j in range(4):
            qm[j] = x[IX_QUAT + j]
        return
    tau = t
    if p.burn_clock_on:
        tau, _ = burn_clock(t, p.burn_clock)
    f, _ = fuel_fraction(tau, p.burn_time, p.fuel_start, p.fuel_end)
    mi, mw = grid_index(p.mode_fuel_nodes, f)
    th0 = th1 = th2 = 0.0
    r0 = r1 = r2 = 0.0
    for k in range(nf):
        s0 = modal_value(p.sigma_sensor, mi, mw, k, 0)
        s1 = modal_value(p.sigma_sensor, mi, mw, k, 1)
        s2 = modal_value(p.sigma_sensor, mi, mw, k, 2)
        xi, xd = x[ix_xi + k], x[ix_xi + nf + k]
        th0 += s0 * xi
        th1 += s1 * xi
        th2 += s2 * xi
        r0 += s0 * xd
        r1 += s1 * xd
        r2 += s2 * xd
    q = quat_product((x[IX_QUAT], x[IX_QUAT + 1], x[IX_QUAT + 2], x[IX_QUAT + 3]),
                     (1.0, 0.5 * th0, 0.5 * th1, 0.5 * th2))
    norm = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
    for j in range(4):
        qm[j] = q[j] / norm
    wm[0] += r0
    wm[1] += r1
    wm[2] += r2
