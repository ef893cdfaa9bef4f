"""Discrete flight computer: guidance reference, attitude control law, bending filters,
and control allocation (compiled).

The flight computer state ``z`` is an explicit array (no hidden state):
``z = [integral of error (3), previous error (3), filter states (3 * n_sec * 2)]``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexlv.core.interpolation import grid_index
from flexlv.core.params import FlightComputerParams
from flexlv.core.rotations import attitude_error_t, quat_from_euler_zyx, quat_from_euler_zyx_t

N_FC_FIXED = 6  # integral (3) + previous error (3)


def flight_computer_state_size(fcp: FlightComputerParams) -> int:
    """Length of the flight-computer state for the filters in ``fcp``.

    Parameters
    ----------
    fcp : FlightComputerParams
        Flight-computer parameter record.
    """
    return N_FC_FIXED + 3 * fcp.filter_sos.shape[1] * 2


@njit(cache=True, inline="always")
def guidance_euler(t: float, fcp: FlightComputerParams) -> np.ndarray:
    """Reference yaw, pitch, roll [rad] at ``t`` [s] (:func:`guidance_euler_t`)."""
    e = guidance_euler_t(t, fcp)
    return np.array([e[0], e[1], e[2]])


@njit(cache=True, inline="always")
def guidance_euler_t(t: float, fcp: FlightComputerParams) -> tuple[float, float, float]:
    """Reference yaw, pitch, roll [rad] at ``t`` [s], as a 3-tuple: the paper's pitch
    programme, or the vehicle's tabulated one (:func:`programme_euler`).

    Paper: vertical until ``t_vertical``; then the pitch falls linearly from
    ``pitch_start`` to ``pitch_end`` at ``t_pitch_end`` and is held; yaw (launch azimuth)
    and roll are held.
    """
    if fcp.n_program > 0:
        return programme_euler(t, fcp)
    if t <= fcp.t_vertical:
        theta = fcp.pitch_start
    elif t >= fcp.t_pitch_end:
        theta = fcp.pitch_end
    else:
        w = (t - fcp.t_vertical) / (fcp.t_pitch_end - fcp.t_vertical)
        theta = fcp.pitch_start + w * (fcp.pitch_end - fcp.pitch_start)
    return fcp.yaw_ref, theta, fcp.roll_ref


@njit(cache=True, inline="always")
def programme_euler(t: float, fcp: FlightComputerParams) -> tuple[float, float, float]:
    """Reference yaw, pitch, roll [rad] of a tabulated pitch and yaw programme at ``t`` [s].

    The first row (the vertical rise) is held until ``t_vertical``; then yaw and pitch are
    linear in time between the rows' times ``program[0]`` and held after the last; roll
    is ``roll_ref``.
    """
    pr = fcp.program
    if t <= fcp.t_vertical:
        return pr[2, 0], pr[1, 0], fcp.roll_ref
    i, w = grid_index(pr[0], t)
    i1 = min(i + 1, pr.shape[1] - 1)
    yaw = pr[2, i] + w * (pr[2, i1] - pr[2, i])
    pitch = pr[1, i] + w * (pr[1, i1] - pr[1, i])
    return yaw, pitch, fcp.roll_ref


@njit(cache=True, inline="always")
def allocation_at(t: float, fcp: FlightComputerParams) -> np.ndarray:
    """The allocation ``G^+`` (2 n_eng x 3) the flight computer uses at ``t`` [s]: the last
    entry of its reallocation table that has begun (``alloc_times[j] <= t``), or the
    nominal ``allocation`` (all gimballed engines) before the first or without a table."""
    n = fcp.n_alloc
    if n == 0:
        return fcp.allocation
    times = fcp.alloc_times
    if t < times[0]:
        return fcp.allocation
    j = 0
    while j + 1 < n and times[j + 1] <= t:
        j += 1
    return fcp.alloc_table[j]


@njit(cache=True, inline="always")
def guidance_quaternion(t: float, fcp: FlightComputerParams) -> np.ndarray:
    """Reference attitude quaternion (body -> inertial) at ``t`` [s]."""
    e = guidance_euler_t(t, fcp)
    return quat_from_euler_zyx(e[0], e[1], e[2])


@njit(cache=True, inline="always")
def sos_step(sos: np.ndarray, state: np.ndarray, offset: int, x: float) -> float:
    """One sample through a cascade of second-order sections (direct form II transposed).

    ``sos[k] = (b0, b1, b2, a0, a1, a2)`` as in ``scipy.signal``, normalised to ``a0 = 1``
    (:func:`flexlv.model.build.flight_computer_params`); the two delay values of
    section ``k`` are ``state[offset + 2k]`` and ``state[offset + 2k + 1]``, updated in place
    (``state`` is the new flight-computer state being built, never the caller's input).
    """
    y = x
    for k in range(sos.shape[0]):
        b0, b1, b2, a1, a2 = sos[k, 0], sos[k, 1], sos[k, 2], sos[k, 4], sos[k, 5]
        i = offset + 2 * k
        out = b0 * y + state[i]
        state[i] = b1 * y - a1 * out + state[i + 1]
        state[i + 1] = b2 * y - a2 * out
        y = out
    return y


@njit(cache=True, inline="always")
def sos_step_scheduled(table: np.ndarray, i0: int, i1: int, w: float, c: int,
                       state: np.ndarray, offset: int, x: float) -> float:
    """One sample of channel ``c`` through a scheduled filter's sections (direct form II
    transposed, as :func:`sos_step`), each coefficient interpolated between knots ``i0``
    and ``i1`` of ``table`` (m, 3, n_sec, 6) by ``c_i0 + w (c_i1 - c_i0)`` (Eq. SchedSOS,
    docs/theory.md) as it is used: nothing is allocated.
    """
    y = x
    for k in range(table.shape[2]):
        b0 = table[i0, c, k, 0] + w * (table[i1, c, k, 0] - table[i0, c, k, 0])
        b1 = table[i0, c, k, 1] + w * (table[i1, c, k, 1] - table[i0, c, k, 1])
        b2 = table[i0, c, k, 2] + w * (table[i1, c, k, 2] - table[i0, c, k, 2])
        a1 = table[i0, c, k, 4] + w * (table[i1, c, k, 4] - table[i0, c, k, 4])
        a2 = table[i0, c, k, 5] + w * (table[i1, c, k, 5] - table[i0, c, k, 5])
        i = offset + 2 * k
        out = b0 * y + state[i]
        state[i] = b1 * y - a1 * out + state[i + 1]
        state[i + 1] = b2 * y - a2 * out
        y = out
    return y


@njit(cache=True)
def filter_sos_at(t: float, fcp: FlightComputerParams) -> np.ndarray:
    """The sections (3, n_sec, 6) the flight computer flies at ``t`` [s]: ``filter_sos``,
    or for a scheduled filter its table interpolated as :func:`sos_step_scheduled` does
    (the same operations; the analysis' twin is
    :func:`flexlv.model.scheduled_filters.interpolated_sections`).

    Parameters
    ----------
    t : float
        Time [s].
    fcp : FlightComputerParams
        Frozen flight-computer parameters.
    """
    if fcp.n_filter_knots == 0:
        return fcp.filter_sos.copy()
    table = fcp.filter_sos_table
    i0, w = grid_index(fcp.filter_times, t)
    i1 = min(i0 + 1, table.shape[0] - 1)
    out = fcp.filter_sos.copy()  # sections beyond the table's (appended) stay fixed
    for c in range(table.shape[1]):
        for k in range(table.shape[2]):
            for j in range(6):
                out[c, k, j] = table[i0, c, k, j] + w * (table[i1, c, k, j] - table[i0, c, k, j])
    return out


@njit(cache=True, _nrt=False)
def scheduled_law_into(v: np.ndarray, z_next: np.ndarray, t: float, err: np.ndarray,
                       omega_meas: np.ndarray, z: np.ndarray, gi: int, gw: float, g1: int,
                       fcp: FlightComputerParams) -> None:
    """The control law of :func:`flight_computer_step_into` with a scheduled filter:
    the same gains, integral and limits, the filter by :func:`sos_step_scheduled` at the
    knots ``grid_index(fcp.filter_times, t)``, then any sections ``filter_sos`` has beyond
    the table's, fixed (those appended after the filter, e.g. the delay of
    :func:`flexlv.model.loop_probes.delayed_commands`); ``v`` and ``z_next`` written in
    place."""
    n_sec = fcp.filter_sos.shape[1]
    n_tab = fcp.filter_sos_table.shape[2]
    fi, fw = grid_index(fcp.filter_times, t)
    f1 = min(fi + 1, fcp.n_filter_knots - 1)
    for c in range(3):
        k_att = fcp.k_att[gi, c] + gw * (fcp.k_att[g1, c] - fcp.k_att[gi, c])
        k_int = fcp.k_int[gi, c] + gw * (fcp.k_int[g1, c] - fcp.k_int[gi, c])
        k_rate = fcp.k_rate[gi, c] + gw * (fcp.k_rate[g1, c] - fcp.k_rate[gi, c])
        integral = z[c] + 0.5 * fcp.dt * (err[c] + z[3 + c])
        z_next[c] = integral
        z_next[3 + c] = err[c]
        raw = k_att * (err[c] + k_int * integral) - k_rate * omega_meas[c]
        base = N_FC_FIXED + c * n_sec * 2
        y = sos_step_scheduled(fcp.filter_sos_table, fi, f1, fw, c, z_next, base, raw)
        for k in range(n_tab, n_sec):  # appended fixed sections (sos_step's recursion)
            sos = fcp.filter_sos
            i = base + 2 * k
            out = sos[c, k, 0] * y + z_next[i]
            z_next[i] = sos[c, k, 1] * y - sos[c, k, 4] * out + z_next[i + 1]
            z_next[i + 1] = sos[c, k, 2] * y - sos[c, k, 5] * out
            y = out
        v[c] = min(max(y, -fcp.virtual_limit), fcp.virtual_limit)


@njit(cache=True)
def flight_computer_step(
    t: float, q_meas: np.ndarray, omega_meas: np.ndarray, z: np.ndarray,
    fcp: FlightComputerParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One flight-computer cycle at time ``t`` [s] (:func:`flight_computer_step_into`,
    returning new arrays).

    Parameters
    ----------
    t : float
        Time [s].
    q_meas : ndarray
        Measured attitude quaternion.
    omega_meas : ndarray
        Measured body rates [rad/s].
    z : ndarray
        Flight-computer state (not modified).
    fcp : FlightComputerParams
        Frozen flight-computer parameters.

    Returns
    -------
    gimbal_cmd, virtual_cmd, z_next, error : ndarray
        Gimbal commands [rad], virtual commands [rad], next state, attitude error [rad].
    """
    gimbal = np.empty(fcp.allocation.shape[0])
    v = np.empty(3)
    z_next = np.empty(z.shape[0])
    err = np.empty(3)
    flight_computer_step_into(gimbal, v, z_next, err, t, q_meas, omega_meas, z, fcp,
                              fcp.filter_times)
    return gimbal, v, z_next, err


@njit(cache=True, inline="always")
def flight_computer_step_into(
    gimbal: np.ndarray, v: np.ndarray, z_next: np.ndarray, err: np.ndarray, t: float,
    q_meas: np.ndarray, omega_meas: np.ndarray, z: np.ndarray, fcp: FlightComputerParams,
    scheduled: np.ndarray | None,
) -> None:
    """One flight-computer cycle at time ``t`` [s], written into ``gimbal``, ``v``,
    ``z_next`` and ``err`` (allocates nothing: the compiled flight loop runs without
    reference counting, :func:`flexlv.core.engine.fly_kernel`).

    Per channel (roll, pitch, yaw), with ``e`` the quaternion attitude error (reference
    minus measured, body axes) and ``omega_m`` the measured rate:
    ``v = F(z) [ k_att (e + k_int * integral(e)) - k_rate omega_m ]`` (PI on the attitude
    error, P on the rate, bending filter ``F`` in the forward path; the integral is
    trapezoidal, i.e. Tustin); the gains are interpolated in time on ``fcp.gain_times``
    (gain scheduling; one node: fixed gains); a scheduled filter's sections likewise on
    ``fcp.filter_times`` (:func:`sos_step_scheduled`; ``n_filter_knots = 0``: the fixed
    ``filter_sos``, the same code as before the schedule existed). The virtual commands
    (delta_A, delta_E, delta_R) are allocated to the gimbals by ``delta = G^+ v`` (Eq.
    G-dagger) and limited; ``G^+`` is that of the engines the computer knows to be
    gimballed and burning
    (:func:`allocation_at`: it switches when an engine is cut off or detected failed).

    Parameters
    ----------
    gimbal, v, z_next, err : ndarray
        Outputs: gimbal commands [rad] (2 n_eng), virtual commands [rad] (3), next
        flight-computer state (as ``z``), attitude error [rad] (3).
    t : float
        Time [s].
    q_meas : ndarray
        Measured attitude quaternion.
    omega_meas : ndarray
        Measured body rates [rad/s].
    z : ndarray
        Flight-computer state (not modified; not the same array as ``z_next``).
    fcp : FlightComputerParams
        Frozen flight-computer parameters.
    scheduled : ndarray or None
        ``fcp.filter_times`` where the filter may be scheduled; None for a fixed filter
        (``fcp.n_filter_knots == 0``). The scheduled law runs only when this is an array
        and the record has knots; with None numba prunes it before typing, so a flight
        with a fixed filter never compiles :func:`scheduled_law_into` (#102).
    """
    for i in range(z.shape[0]):
        z_next[i] = z[i]
    e = guidance_euler_t(t, fcp)
    q_ref = quat_from_euler_zyx_t(e[0], e[1], e[2])
    err[0], err[1], err[2] = attitude_error_t(q_ref, q_meas)
    n_sec = fcp.filter_sos.shape[1]
    gi, gw = grid_index(fcp.gain_times, t)
    g1 = min(gi + 1, fcp.gain_times.shape[0] - 1)
    # a scheduled filter: the knots' sections blended in time
    if scheduled is not None and fcp.n_filter_knots > 0:
        scheduled_law_into(v, z_next, t, err, omega_meas, z, gi, gw, g1, fcp)
    else:  # (the fixed filter's loop apart: the flight's hot path as it was)
        for c in range(3):
            k_att = fcp.k_att[gi, c] + gw * (fcp.k_att[g1, c] - fcp.k_att[gi, c])
            k_int = fcp.k_int[gi, c] + gw * (fcp.k_int[g1, c] - fcp.k_int[gi, c])
            k_rate = fcp.k_rate[gi, c] + gw * (fcp.k_rate[g1, c] - fcp.k_rate[gi, c])
            integral = z[c] + 0.5 * fcp.dt * (err[c] + z[3 + c])
            z_next[c] = integral
            z_next[3 + c] = err[c]
            raw = k_att * (err[c] + k_int * integral) - k_rate * omega_meas[c]
            base = N_FC_FIXED + c * n_sec * 2
            filtered = sos_step(fcp.filter_sos[c], z_next, base, raw)
            v[c] = min(max(filtered, -fcp.virtual_limit), fcp.virtual_limit)
    alloc = fcp.allocation
    if fcp.n_alloc > 0:  # reallocated (an engine cut off or failed): its own loop
        alloc = allocation_at(t, fcp)
    for j in range(alloc.shape[0]):  # G^+ v, written out (a BLAS call costs more here)
        g = alloc[j, 0] * v[0] + alloc[j, 1] * v[1] + alloc[j, 2] * v[2]
        gimbal[j] = min(max(g, -fcp.gimbal_limit), fcp.gimbal_limit)
