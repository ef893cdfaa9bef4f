"""Fixed-step simulation engine (compiled): RK4 plant under a zero-order-hold flight computer.

The plant is integrated at ``h = dt_fc / substeps`` with a fourth-order Runge-Kutta method:
by default the integrating-factor (Lawson) form that advances each bending mode on its
exact flow and leaves classical RK4 the rest (:func:`plant_step_into`,
``SimulationSettings.integrator``), or classical RK4 on the whole state. The flight
computer samples the sensors at each of its periods and holds its gimbal commands until
the next one (zero-order hold). The run stops early, with
a status code, on a hard failure only: non-finite state, attitude or angular-rate runaway,
modal amplitude runaway, ground impact, gimbal command saturation held. A loop that rides
its actuator rate limit (a bending limit cycle) is *not* stopped: the flight goes on so
that the post-flight classification (:func:`flexlv.flight.outcome.classify_flight`) can
measure the oscillation over a trailing window and judge it a ``limit_cycle``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from flexlv.core.dynamics import (
    burn_clock,
    derivative_scratch,
    derivatives_into,
    fuel_fraction,
    modal_frequency,
    sensor_measurement_into,
)
from flexlv.core.flight_computer import flight_computer_step_into
from flexlv.core.interpolation import grid_index
from flexlv.core.params import (
    INTEGRATOR_EXPONENTIAL,
    IX_GIMBAL,
    IX_OMEGA,
    IX_POS,
    IX_QUAT,
    ROTATION_VARIABLE_MASS,
    FlightComputerParams,
    SimulationSettings,
    VehicleParams,
)
from flexlv.core.rotations import quat_product

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_ATTITUDE_RUNAWAY = 2
STATUS_RATE_RUNAWAY = 3
STATUS_MODAL_RUNAWAY = 4
STATUS_GROUND_IMPACT = 5
STATUS_SATURATION_HELD = 6

STATUS_CAUSES = {
    STATUS_OK: "",
    STATUS_NONFINITE: "non-finite state",
    STATUS_ATTITUDE_RUNAWAY: "attitude runaway",
    STATUS_RATE_RUNAWAY: "angular-rate runaway",
    STATUS_MODAL_RUNAWAY: "modal amplitude runaway",
    STATUS_GROUND_IMPACT: "ground impact",
    STATUS_SATURATION_HELD: "gimbal saturation held",
}


@njit(cache=True, inline="always")
def _all_finite(x: np.ndarray) -> bool:
    for i in range(x.shape[0]):
        if not np.isfinite(x[i]):
            return False
    return True


@njit(cache=True, inline="always")
def _max_abs(x: np.ndarray, start: int, count: int) -> float:
    m = 0.0
    for i in range(start, start + count):
        m = max(m, abs(x[i]))
    return m


@njit(cache=True, inline="always")
def _held_since(active: bool, since: float, t: float) -> float:
    """Start time of a condition that has held continuously up to ``t`` (-1 if inactive)."""
    if not active:
        return -1.0
    return t if since < 0.0 else since


@njit(cache=True, inline="always")
def project_actuators(x: np.ndarray, n_ax: int, rate_limit: float, position_limit: float
                      ) -> None:
    """Project the actuator states of ``x`` onto their limits, in place.

    Each gimbal rate onto ``[-rate_limit, +rate_limit]`` [rad/s] and each gimbal angle
    onto ``[-position_limit, +position_limit]`` [rad] (``n_ax`` gimbal axes). Applied after
    every RK4 step (:func:`rk4_step`, :func:`run_flight`), like the renormalisation of the
    quaternion: with :func:`flexlv.core.dynamics.actuator_derivatives` (acceleration
    clipped on the limit, no pull-back term) a limited rate sits exactly on its limit at
    any step (tolerance 0: the projection is the last operation on the state) and the
    servo stays bounded even where ``wn h`` is large (a 40-ms step at wn = 50 rad/s).
    """
    for j in range(n_ax):
        x[IX_GIMBAL + j] = min(max(x[IX_GIMBAL + j], -position_limit), position_limit)
        x[IX_GIMBAL + n_ax + j] = min(max(x[IX_GIMBAL + n_ax + j], -rate_limit), rate_limit)


@njit(cache=True, inline="always")
def sensor_errors(k: int, q_meas: np.ndarray, omega_meas: np.ndarray, lag: np.ndarray,
                  p: VehicleParams) -> None:
    """The sensor outputs of flight-computer sample ``k`` with the IMU's errors, written
    into ``q_meas`` and ``omega_meas`` (in place: no second array type in the flight loop).

    Gyro: the first-order bandwidth ``y_k = a y_(k-1) + (1 - a) omega_k`` (``a =
    p.sensor_pole``; ``lag`` holds ``y`` and is updated in place; it starts on the first
    sample), then the pre-generated error of sample ``k`` (``p.sensor_noise[k, 0:3]``:
    angle random walk, bias instability, turn-on bias,
    :func:`flexlv.model.sensors.sensor_noise`) is added and the sum is quantised to
    ``p.gyro_quantum`` [rad/s]. Attitude: the measured quaternion turned by the small
    rotation of the attitude-sensor error of sample ``k`` (``p.sensor_noise[k, 3:6]``)
    [rad].

    Parameters
    ----------
    k : int
        Flight-computer sample number.
    q_meas : ndarray
        Measured attitude quaternion (sensor -> inertial).
    omega_meas : ndarray
        Measured body rates [rad/s].
    lag : ndarray
        State of the gyro bandwidth filter [rad/s] (updated in place).
    p : VehicleParams
        Frozen vehicle parameters.
    """
    w = omega_meas
    a = p.sensor_pole
    if a > 0.0:
        for j in range(3):
            lag[j] = w[j] if k == 0 else a * lag[j] + (1.0 - a) * w[j]
            w[j] = lag[j]
    noise = p.sensor_noise
    n = noise.shape[0]
    if n > 0:
        kk = min(k, n - 1)
        for j in range(3):
            w[j] += noise[kk, j]
    qs = p.gyro_quantum
    if qs > 0.0:
        for j in range(3):
            w[j] = qs * np.round(w[j] / qs)
    if n > 0:
        kk = min(k, n - 1)
        q = quat_product(q_meas, (1.0, 0.5 * noise[kk, 3], 0.5 * noise[kk, 4],
                                  0.5 * noise[kk, 5]))
        norm = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
        for j in range(4):
            q_meas[j] = q[j] / norm


@njit(cache=True, inline="always")
def oscillator_propagator(omega: float, zeta: float, tau: float
                          ) -> tuple[float, float, float, float]:
    """The exact flow over ``tau`` of one bending mode, ``exp(A tau)`` with
    ``A = [[0, 1], [-omega^2, -2 zeta omega]]`` (Eq. FlexDyn without its forcing).

    With ``s = zeta omega`` and ``d = omega^2 (zeta^2 - 1)``,
    ``exp(A tau) = exp(-s tau) [C(tau) I + S(tau) (A + s I)]``, where ``C = cos(w tau)``,
    ``S = sin(w tau) / w`` and ``w = sqrt(-d)`` for an underdamped mode, ``cosh``/``sinh``
    with ``w = sqrt(d)`` for an overdamped one and ``C = 1, S = tau`` at ``d = 0`` (also a
    mode of zero frequency). Cayley-Hamilton for a 2 x 2 matrix: the closed form of the
    matrix exponential, exact to rounding.

    Parameters
    ----------
    omega : float
        Natural frequency [rad/s], >= 0.
    zeta : float
        Damping ratio [-], >= 0.
    tau : float
        Time span [s].

    Returns
    -------
    a, b, c, d : float
        ``exp(A tau) = [[a, b], [c, d]]`` (``b`` [s], ``c`` [1/s]).
    """
    s = zeta * omega
    e = np.exp(-s * tau)
    disc = omega * omega * (zeta * zeta - 1.0)
    if disc < 0.0:
        w = np.sqrt(-disc)
        cw, sw = np.cos(w * tau), np.sin(w * tau) / w
    elif disc > 0.0:
        w = np.sqrt(disc)
        cw, sw = np.cosh(w * tau), np.sinh(w * tau) / w
    else:
        cw, sw = 1.0, tau
    return e * (cw + sw * s), e * sw, -e * sw * omega * omega, e * (cw - sw * s)


#: Span [s] over which the exact-modes step holds each mode's linear part (its frequency
#: taken at the middle of the span): the propagators are computed once per span, not per
#: step; the frequency's change within the span goes to the RK4 part with the forcing
#: (docs/decisions.md #66).
PROPAGATOR_HOLD_S = 0.1


@njit(cache=True, inline="always")
def modal_scratch(p: VehicleParams) -> np.ndarray:
    """The ``modal`` work array of :func:`plant_step_into`, (max(n_f, 1), 16), with its
    propagator cache empty."""
    modal = np.empty((max(p.n_modes, 1), 16))
    modal[0, 14] = np.nan
    return modal


def couplings_argument(p: VehicleParams, scratch: np.ndarray) -> np.ndarray | None:
    """The ``couplings`` argument of :func:`plant_step_into` and :func:`fly_kernel` for
    the record ``p``: ``scratch`` (its :func:`flexlv.core.dynamics.derivative_scratch`)
    where it switches on slosh, the tail-wags-dog loads or the variable-mass rotational
    equation, None where it flies the paper's equations only (numba then compiles the
    loop without them, docs/decisions.md #102).

    Parameters
    ----------
    p : VehicleParams
        Plant parameter record.
    scratch : numpy.ndarray
        Its derivative scratch array.
    """
    on = (p.n_slosh > 0 or p.engine_moving_mass > 0.0 or p.engine_inertia > 0.0
          or p.rotational_equation == ROTATION_VARIABLE_MASS)
    return scratch if on else None


@njit(cache=True, _nrt=False)
def plant_step_into(xn: np.ndarray, work: np.ndarray, modal: np.ndarray,
                    scratch: np.ndarray, couplings: np.ndarray | None, t: float, x: np.ndarray,
                    u: np.ndarray, h: float, p: VehicleParams, exact_modes: bool) -> None:
    """One plant step of ``xdot = f(t, x, u, p)`` with ``u`` held, written into ``xn``
    (``work``: (5, n) scratch; ``modal``: that of :func:`modal_scratch`, which also caches
    the propagators of the current slot; ``scratch``: that of
    :func:`flexlv.core.dynamics.derivative_scratch`; ``couplings``: that array again, or
    None for a record without the couplings beyond the paper, as
    :func:`flexlv.core.dynamics.derivatives_into` takes it); the attitude quaternion is
    renormalised. Allocates nothing.

    ``exact_modes`` False: the classical fourth-order Runge-Kutta step on the whole state.
    ``exact_modes`` True: the integrating-factor (Lawson) fourth-order Runge-Kutta step
    (Lawson 1967, SIAM J. Numer. Anal. 4(3); Hochbruck & Ostermann 2010, Acta Numerica
    19, Sec. 2.5): each bending mode's linear part
    ``L = [[0, 1], [-omega^2, -2 zeta omega]]`` (frequency at the middle of the
    ``PROPAGATOR_HOLD_S`` slot that holds the step's midpoint) is advanced by its exact
    flow ``E(tau) = exp(L tau)`` (:func:`oscillator_propagator`) and classical RK4
    integrates only the rest, ``N = f - L x`` (the modal forcing, the frequency's change
    since the slot's middle, and every other state):

    ``k1 = N(t, x)``, ``X2 = E(h/2) (x + h/2 k1)``, ``k2 = N(t + h/2, X2)``,
    ``X3 = E(h/2) x + h/2 k2``, ``k3 = N(t + h/2, X3)``, ``X4 = E(h) x + h E(h/2) k3``,
    ``k4 = N(t + h, X4)``,
    ``x_new = E(h) x + h/6 [E(h) k1 + 2 E(h/2) (k2 + k3) + k4]``.

    On the rows that are not modal ``E`` is the identity, so those rows take exactly the
    arithmetic of classical RK4 (a vehicle without modes flies bit for bit the RK4
    flight). A free mode is advanced without numerical damping or frequency error at any
    ``omega h``; the forced response carries the quadrature error of the step, ~``(omega
    h)^4 / 2880`` relative for a constant force (docs/decisions.md #65).

    The caller then applies :func:`project_actuators` (as :func:`rk4_step` and
    :func:`run_flight` do): kept out of this function because the flight loop measured
    8 % slower with the projection compiled in here, and free with it in the loop.
    """
    n = x.shape[0]
    nf = p.n_modes if exact_modes else 0
    ix = IX_GIMBAL + 4 * p.engine_lambda.shape[0]  # first modal displacement
    iv = ix + p.n_modes  # first modal rate
    if nf > 0:
        # L is held over a slot of PROPAGATOR_HOLD_S: the frequency at the slot's middle
        # (a pure function of t, so a step taken alone gives the flight's step); the
        # propagators are computed once per slot (modal[0, 14:16] caches slot and h)
        slot = np.floor((t + 0.5 * h) / PROPAGATOR_HOLD_S)
        if modal[0, 14] != slot or modal[0, 15] != h:
            tau = (slot + 0.5) * PROPAGATOR_HOLD_S
            if p.burn_clock_on:
                tau, _ = burn_clock(tau, p.burn_clock)
            f, _ = fuel_fraction(tau, p.burn_time, p.fuel_start, p.fuel_end)
            mi, mw = grid_index(p.mode_fuel_nodes, f)
            for m in range(nf):
                om = modal_frequency(p.mode_omega, mi, mw, m)
                a, b, c, d = oscillator_propagator(om, p.mode_zeta[m], 0.5 * h)
                modal[m, 0], modal[m, 1], modal[m, 2], modal[m, 3] = a, b, c, d
                # E(h) = E(h/2)^2
                modal[m, 4], modal[m, 5] = a * a + b * c, a * b + b * d
                modal[m, 6], modal[m, 7] = c * a + d * c, c * b + d * d
                modal[m, 8], modal[m, 9] = om * om, 2.0 * p.mode_zeta[m] * om
            modal[0, 14], modal[0, 15] = slot, h
        for m in range(nf):
            xi, eta = x[ix + m], x[iv + m]
            a, b, c, d = modal[m, 0], modal[m, 1], modal[m, 2], modal[m, 3]
            modal[m, 10], modal[m, 11] = a * xi + b * eta, c * xi + d * eta  # E(h/2) x
            modal[m, 12] = modal[m, 4] * xi + modal[m, 5] * eta  # E(h) x
            modal[m, 13] = modal[m, 6] * xi + modal[m, 7] * eta
    xs = work[4]
    for i in range(n):
        xs[i] = x[i]
    # One call site of the (inlined) right-hand side in a loop over the four stages: the
    # compiled body exists once, not four times, which cuts the first-run compile time
    # (decision #64); the arithmetic, and so every result, is the same.
    for stage in range(4):
        if stage == 0:
            ts = t
        elif stage == 3:
            ts = t + h
        else:
            ts = t + 0.5 * h
        k = work[stage]
        derivatives_into(k, ts, xs, u, p, scratch, couplings)
        for m in range(nf):  # N = f - L x on the modal rows (the displacement row is 0)
            k[iv + m] += modal[m, 8] * xs[ix + m] + modal[m, 9] * xs[iv + m]
            k[ix + m] = 0.0
        if stage < 3:
            c = h if stage == 2 else 0.5 * h
            for i in range(n):
                xs[i] = x[i] + c * k[i]
            for m in range(nf):
                g = c * k[iv + m]
                if stage == 0:  # X2 = E(h/2) (x + h/2 k1)
                    xi, eta = x[ix + m], x[iv + m] + g
                    xs[ix + m] = modal[m, 0] * xi + modal[m, 1] * eta
                    xs[iv + m] = modal[m, 2] * xi + modal[m, 3] * eta
                elif stage == 1:  # X3 = E(h/2) x + h/2 k2
                    xs[ix + m] = modal[m, 10]
                    xs[iv + m] = modal[m, 11] + g
                else:  # X4 = E(h) x + h E(h/2) k3
                    xs[ix + m] = modal[m, 12] + modal[m, 1] * g
                    xs[iv + m] = modal[m, 13] + modal[m, 3] * g
    k1, k2, k3, k4 = work[0], work[1], work[2], work[3]
    for i in range(n):
        xn[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    for m in range(nf):  # E(h) x + h/6 [E(h) k1 + 2 E(h/2) (k2 + k3) + k4]
        g1, g23, g4 = k1[iv + m], k2[iv + m] + k3[iv + m], k4[iv + m]
        xn[ix + m] = modal[m, 12] + (h / 6.0) * (modal[m, 5] * g1 + 2.0 * modal[m, 1] * g23)
        xn[iv + m] = modal[m, 13] + (h / 6.0) * (modal[m, 7] * g1 + 2.0 * modal[m, 3] * g23
                                                 + g4)
    norm = np.sqrt(xn[IX_QUAT] ** 2 + xn[IX_QUAT + 1] ** 2 + xn[IX_QUAT + 2] ** 2
                   + xn[IX_QUAT + 3] ** 2)
    for i in range(4):
        xn[IX_QUAT + i] = xn[IX_QUAT + i] / norm


@njit(cache=True)
def plant_step(t: float, x: np.ndarray, u: np.ndarray, h: float, p: VehicleParams,
               exact_modes: bool) -> np.ndarray:
    """One plant step as :func:`run_flight` takes it (returns the new state):
    :func:`plant_step_into` (classical RK4, or exact modes), the quaternion renormalised
    and the actuator states projected onto their limits (:func:`project_actuators`)."""
    xn = np.empty(x.shape[0])
    scratch = derivative_scratch(p)
    plant_step_into(xn, np.empty((5, x.shape[0])), modal_scratch(p), scratch, scratch,
                    t, x, u, h, p, exact_modes)
    project_actuators(xn, 2 * p.engine_lambda.shape[0], p.act_rate_limit, p.act_pos_limit)
    return xn


@njit(cache=True)
def rk4_step(t: float, x: np.ndarray, u: np.ndarray, h: float, p: VehicleParams) -> np.ndarray:
    """One classical RK4 plant step as :func:`run_flight` takes it with
    ``s.integrator == INTEGRATOR_RK4`` (:func:`plant_step` without exact modes)."""
    return plant_step(t, x, u, h, p, False)


@njit(cache=True)
def exponential_step(t: float, x: np.ndarray, u: np.ndarray, h: float, p: VehicleParams
                     ) -> np.ndarray:
    """One plant step as :func:`run_flight` takes it with the default
    ``s.integrator == INTEGRATOR_EXPONENTIAL``: the bending modes on their exact flow
    (:func:`plant_step` with exact modes)."""
    return plant_step(t, x, u, h, p, True)


class FlightLog(NamedTuple):
    """What a flight logs at each flight-computer sample (immutable arrays of one run).

    Attributes
    ----------
    times : ndarray (n,)
        Sample times [s].
    states : ndarray (n, n_x)
        Plant state at each sample.
    commands : ndarray (n, n_u)
        Gimbal commands held from each sample [rad].
    virtual : ndarray (n, 3)
        Virtual commands (delta_A, delta_E, delta_R) [rad].
    errors : ndarray (n, 3)
        Measured attitude errors (roll, pitch, yaw) [rad].
    measured : ndarray (n, 7)
        Measured quaternion (4) and measured body rates (3) [rad/s].
    status : int
        Status code (``STATUS_*``).
    """

    times: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    virtual: np.ndarray
    errors: np.ndarray
    measured: np.ndarray
    status: int


def run_flight(x0: np.ndarray, z0: np.ndarray, p: VehicleParams, fcp: FlightComputerParams,
               s: SimulationSettings) -> FlightLog:
    """Fly from ``t = 0`` to ``s.t_final`` (or a hard failure), logging at the flight-computer
    rate: the logs and every work array allocated here (numpy), the flight itself flown by
    the compiled :func:`fly_kernel`.

    Only the hard failures of the module docstring stop the flight; a flight that rides
    its rate limit in a limit cycle flies on to ``t_final`` with ``STATUS_OK`` and is
    classified afterwards (:func:`flexlv.flight.outcome.classify_flight`).

    The allocation is Python's, not a compiled wrapper's: a compiled one linked and
    optimised the whole kernel a second time, some 8 s of the first run's compile
    (docs/decisions.md #89).

    Parameters
    ----------
    x0 : numpy.ndarray
        Initial plant state (SI).
    z0 : numpy.ndarray
        Initial flight-computer state.
    p : VehicleParams
        Plant parameter record (SI).
    fcp : FlightComputerParams
        Flight-computer parameter record.
    s : SimulationSettings
        Settings of the run (SI: final time [s], steps [s], limits).
    """
    n_steps = int(np.round(s.t_final / fcp.dt))
    scratch = derivative_scratch.py_func(p)
    # None where a feature is off: numba then compiles the loop without its code (the
    # couplings beyond the paper, the scheduled filter's law), a specialisation of its
    # own (#102)
    couplings = couplings_argument(p, scratch)
    scheduled = fcp.filter_times if fcp.n_filter_knots > 0 else None
    x0 = np.ascontiguousarray(x0, dtype=np.float64)
    z0 = np.ascontiguousarray(z0, dtype=np.float64)
    n_x = x0.shape[0]
    n_u = fcp.allocation.shape[0]
    times = np.empty(n_steps + 1)
    states = np.empty((n_steps + 1, n_x))
    commands = np.empty((n_steps + 1, n_u))
    virtual = np.empty((n_steps + 1, 3))
    errors = np.empty((n_steps + 1, 3))
    meas = np.empty((n_steps + 1, 7))
    status, n = fly_kernel(
        x0.copy(), np.empty(n_x), np.empty((5, n_x)), modal_scratch.py_func(p), scratch,
        couplings, z0.copy(), np.empty(z0.shape[0]), np.empty(n_u), np.empty(3), np.empty(3),
        np.empty(4), np.empty(3), np.zeros(3), p, fcp, scheduled, s, n_steps, times, states,
        commands, virtual, errors, meas)
    return FlightLog(times[:n], states[:n], commands[:n], virtual[:n], errors[:n], meas[:n],
                     int(status))


@njit(cache=True, _nrt=False)
def fly_kernel(
    x: np.ndarray, x_next: np.ndarray, work: np.ndarray, modal: np.ndarray,
    scratch: np.ndarray, couplings: np.ndarray | None, z: np.ndarray, z_next: np.ndarray,
    u: np.ndarray, v: np.ndarray, err: np.ndarray, qm: np.ndarray, wm: np.ndarray,
    sensor_lag: np.ndarray, p: VehicleParams, fcp: FlightComputerParams,
    scheduled: np.ndarray | None, s: SimulationSettings, n_steps: int,
    times: np.ndarray, states: np.ndarray, commands: np.ndarray, virtual: np.ndarray,
    errors: np.ndarray, meas: np.ndarray,
) -> tuple[int, int]:
    """The flight loop of :func:`run_flight`: sensors, flight computer, plant steps and
    divergence checks at each flight-computer sample, every array given (the state ``x``
    and flight-computer state ``z`` are advanced in place with ``x_next`` and ``z_next``;
    the logs are written row by row). ``couplings`` and ``scheduled`` are None where the
    record has no coupling beyond the paper and the filter is fixed (as
    :func:`run_flight` passes them): the loop is then compiled without the slosh solve,
    the tail-wags-dog and jet-damping loads and the scheduled filter's law.

    Compiled without numba's reference counting (``_nrt=False``): the loop allocates
    nothing, and the reference counts that passing the parameter records to each inlined
    function cost (an atomic increment and decrement per array field, some 70 per
    right-hand side) are gone. Measured: 25 % of the flight's time (decision #65).

    Returns
    -------
    status, n : int
        Status code (``STATUS_*``) and the number of logged samples.
    """
    n_x = x.shape[0]
    n_u = u.shape[0]
    n_eng = n_u // 2
    ix_xi = IX_GIMBAL + 4 * n_eng
    h = fcp.dt / s.substeps
    exact_modes = s.integrator == INTEGRATOR_EXPONENTIAL
    status = STATUS_OK
    saturated_since = -1.0
    k = 0
    while True:
        t = k * fcp.dt
        sensor_measurement_into(qm, wm, t, x, p)
        if p.sensor_errors_on:
            sensor_errors(k, qm, wm, sensor_lag, p)
        flight_computer_step_into(u, v, z_next, err, t, qm, wm, z, fcp, scheduled)
        z, z_next = z_next, z
        times[k] = t
        for i in range(n_x):
            states[k, i] = x[i]
        for i in range(n_u):
            commands[k, i] = u[i]
        for i in range(3):
            virtual[k, i] = v[i]
            errors[k, i] = err[i]
            meas[k, 4 + i] = wm[i]
        for i in range(4):
            meas[k, i] = qm[i]
        # divergence checks on the sample just logged
        if not _all_finite(x):
            status = STATUS_NONFINITE
        elif t >= s.check_after and _max_abs(err, 0, 3) > s.max_attitude_error:
            status = STATUS_ATTITUDE_RUNAWAY
        elif _max_abs(x, IX_OMEGA, 3) > s.max_rate:
            status = STATUS_RATE_RUNAWAY
        elif p.n_modes > 0 and _max_abs(x, ix_xi, p.n_modes) > s.max_modal:
            status = STATUS_MODAL_RUNAWAY
        elif t > 1.0 and x[IX_POS + 2] > 0.0:
            status = STATUS_GROUND_IMPACT
        else:
            saturated_since = _held_since(
                _max_abs(u, 0, n_u) >= fcp.gimbal_limit * (1.0 - 1e-9), saturated_since, t)
            # (no check on the actuator *rate* limit here: in a bending limit cycle the rate
            # reverses every half period, so an unbroken stretch on the limit never lasts;
            # flexlv.flight.outcome judges the fraction of a sliding window instead)
            if saturated_since >= 0.0 and t - saturated_since > s.max_saturation_time:
                status = STATUS_SATURATION_HELD
        if status != STATUS_OK or k >= n_steps:
            break
        for j in range(s.substeps):
            plant_step_into(x_next, work, modal, scratch, couplings, t + j * h, x, u, h, p,
                            exact_modes)
            project_actuators(x_next, n_u, p.act_rate_limit, p.act_pos_limit)
            x, x_next = x_next, x
        k += 1
    return status, k + 1
