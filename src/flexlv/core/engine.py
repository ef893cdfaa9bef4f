"""Fixed-step simulation engine (compiled): RK4 plant under a zero-order-hold flight computer.

The plant is integrated with the classical fourth-order Runge-Kutta method at
``dt_fc / substeps``; the flight computer samples the sensors at each of its periods and
holds its gimbal commands until the next one (zero-order hold). The run stops early, with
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

from flexlv.core.dynamics import derivatives_into, sensor_measurement
from flexlv.core.flight_computer import flight_computer_step
from flexlv.core.params import (
    IX_GIMBAL,
    IX_OMEGA,
    IX_POS,
    IX_QUAT,
    FlightComputerParams,
    SimulationSettings,
    VehicleParams,
)
from flexlv.core.rotations import quat_multiply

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


@njit(cache=True)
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
        if k == 0:
            lag[:] = w
        else:
            for j in range(3):
                lag[j] = a * lag[j] + (1.0 - a) * w[j]
        w[:] = lag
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
        q = quat_multiply(q_meas, np.array([1.0, 0.5 * noise[kk, 3], 0.5 * noise[kk, 4],
                                            0.5 * noise[kk, 5]]))
        norm = np.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)
        for j in range(4):
            q_meas[j] = q[j] / norm


@njit(cache=True)
def rk4_step_into(xn: np.ndarray, work: np.ndarray, t: float, x: np.ndarray, u: np.ndarray,
                  h: float, p: VehicleParams) -> None:
    """One classical Runge-Kutta step of ``xdot = f(t, x, u, p)`` with ``u`` held, written
    into ``xn`` (``work``: (5, n) scratch); the attitude quaternion is renormalised.

    The caller then applies :func:`project_actuators` (as :func:`rk4_step` and
    :func:`run_flight` do): kept out of this function because the flight loop measured
    8 % slower with the projection compiled in here, and free with it in the loop.
    """
    n = x.shape[0]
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
        derivatives_into(k, ts, xs, u, p)
        if stage < 3:
            c = h if stage == 2 else 0.5 * h
            for i in range(n):
                xs[i] = x[i] + c * k[i]
    k1, k2, k3, k4 = work[0], work[1], work[2], work[3]
    for i in range(n):
        xn[i] = x[i] + (h / 6.0) * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    norm = np.sqrt(xn[IX_QUAT] ** 2 + xn[IX_QUAT + 1] ** 2 + xn[IX_QUAT + 2] ** 2
                   + xn[IX_QUAT + 3] ** 2)
    for i in range(4):
        xn[IX_QUAT + i] = xn[IX_QUAT + i] / norm


@njit(cache=True)
def rk4_step(t: float, x: np.ndarray, u: np.ndarray, h: float, p: VehicleParams) -> np.ndarray:
    """One plant step as :func:`run_flight` takes it (returns the new state): classical
    Runge-Kutta with ``u`` held, the quaternion renormalised and the actuator states
    projected onto their limits (:func:`project_actuators`)."""
    xn = np.empty(x.shape[0])
    rk4_step_into(xn, np.empty((5, x.shape[0])), t, x, u, h, p)
    project_actuators(xn, 2 * p.engine_lambda.shape[0], p.act_rate_limit, p.act_pos_limit)
    return xn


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
    """Fly from ``t = 0`` to ``s.t_final`` (or a hard failure): the compiled loop
    :func:`fly_compiled`, its arrays returned as a :class:`FlightLog`.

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
    times, states, commands, virtual, errors, meas, status, _ = fly_compiled(x0, z0, p, fcp, s)
    return FlightLog(times, states, commands, virtual, errors, meas, int(status))


@njit(cache=True)
def fly_compiled(
    x0: np.ndarray, z0: np.ndarray, p: VehicleParams, fcp: FlightComputerParams,
    s: SimulationSettings,
):
    """Fly from ``t = 0`` to ``s.t_final`` (or divergence), logging at the flight-computer rate
    (compiled; :func:`run_flight` wraps its tuple in a :class:`FlightLog`).

    Only the hard failures of the module docstring stop the flight; a flight that rides
    its rate limit in a limit cycle flies on to ``t_final`` with ``STATUS_OK`` and is
    classified afterwards (:func:`flexlv.flight.outcome.classify_flight`).

    Returns
    -------
    tuple
        The fields of :class:`FlightLog` in its order, then the number of valid samples.
    """
    n_steps = int(np.round(s.t_final / fcp.dt))
    n_x = x0.shape[0]
    n_u = fcp.allocation.shape[0]
    n_eng = n_u // 2
    ix_xi = IX_GIMBAL + 4 * n_eng
    times = np.empty(n_steps + 1)
    states = np.empty((n_steps + 1, n_x))
    commands = np.empty((n_steps + 1, n_u))
    virtual = np.empty((n_steps + 1, 3))
    errors = np.empty((n_steps + 1, 3))
    meas = np.empty((n_steps + 1, 7))
    h = fcp.dt / s.substeps
    x = x0.copy()
    x_next = np.empty(n_x)
    work = np.empty((5, n_x))
    z = z0.copy()
    status = STATUS_OK
    saturated_since = -1.0
    k = 0
    sensor_lag = np.zeros(3)
    while True:
        t = k * fcp.dt
        qm, wm = sensor_measurement(t, x, p)
        if p.sensor_errors_on:
            sensor_errors(k, qm, wm, sensor_lag, p)
        u, v, z, err = flight_computer_step(t, qm, wm, z, fcp)
        times[k] = t
        states[k] = x
        commands[k] = u
        virtual[k] = v
        errors[k] = err
        meas[k, 0:4] = qm
        meas[k, 4:7] = wm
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
            rk4_step_into(x_next, work, t + j * h, x, u, h, p)
            project_actuators(x_next, n_u, p.act_rate_limit, p.act_pos_limit)
            x, x_next = x_next, x
        k += 1
    n = k + 1
    return times[:n], states[:n], commands[:n], virtual[:n], errors[:n], meas[:n], status, n
