"""Derived output channels of a flight, computed from logged states (compiled, pure).

``OUTPUT_NAMES`` (with units) gives the column order of :func:`flight_outputs`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from flexlv.core.dynamics import (
    air_data,
    air_data_t,
    modal_value,
    vehicle_fuel,
    vehicle_mass_properties,
    vehicle_thrust,
)
from flexlv.core.flight_computer import guidance_euler, guidance_quaternion
from flexlv.core.interpolation import grid_index
from flexlv.core.params import (
    IX_GIMBAL,
    IX_QUAT,
    IX_VEL,
    FlightComputerParams,
    VehicleParams,
)
from flexlv.core.rotations import attitude_error, dcm_tuple, euler_zyx_display, quat_to_dcm

OUTPUT_NAMES = (
    "altitude_m", "downrange_m", "vel_north_mps", "vel_east_mps", "vel_down_mps", "speed_mps",
    "airspeed_mps", "mach", "qbar_pa", "alpha_deg", "beta_deg", "alpha_total_deg",
    "yaw_deg", "pitch_deg", "roll_deg", "yaw_ref_deg", "pitch_ref_deg", "roll_ref_deg",
    "mass_kg", "xcg_m", "thrust_per_engine_n", "max_abs_gimbal_deg",
    "delta_a_actual_deg", "delta_e_actual_deg", "delta_r_actual_deg",
    "roll_true_error_deg", "pitch_true_error_deg", "yaw_true_error_deg",
    "nozzle_deflection_y_m", "nozzle_deflection_z_m",
    "sensor_deflection_y_m", "sensor_deflection_z_m",
    "sensor_bending_rotation_y_deg", "sensor_bending_rotation_z_deg",
)


@njit(cache=True)
def flight_outputs(times: np.ndarray, states: np.ndarray, p: VehicleParams,
                   fcp: FlightComputerParams, G: np.ndarray) -> np.ndarray:
    """Derived quantities per sample, columns as ``OUTPUT_NAMES``.

    Parameters
    ----------
    times : ndarray (n,)
        [s]
    states : ndarray (n, n_x)
        Plant states.
    G : ndarray (3, 2 n_eng)
        Normalised control effectiveness; ``G delta`` gives the achieved virtual commands.
    """
    n = times.shape[0]
    n_eng = p.engine_lambda.shape[0]
    out = np.empty((n, len(OUTPUT_NAMES)))
    r2d = 180.0 / np.pi
    for k in range(n):
        t = times[k]
        x = states[k]
        C = quat_to_dcm(x[IX_QUAT : IX_QUAT + 4])
        v_i = C @ x[IX_VEL : IX_VEL + 3]
        (vx, vy, vz), alt, pressure, rho, a = air_data(x, C, p.wind_alt, p.wind_ned)
        v_air = np.array([vx, vy, vz])
        airspeed = np.sqrt(vx * vx + vy * vy + vz * vz)
        if airspeed > 1e-9:
            alpha = np.arctan2(v_air[2], v_air[0])
            beta = np.arcsin(min(max(v_air[1] / airspeed, -1.0), 1.0))
            alpha_t = np.arctan2(np.sqrt(v_air[1] ** 2 + v_air[2] ** 2), v_air[0])
        else:
            alpha = beta = alpha_t = 0.0
        ref = guidance_euler(t, fcp)
        eul = euler_zyx_display(x[IX_QUAT : IX_QUAT + 4], ref[2], 0.02)
        # unwrap the displayed yaw next to its reference (e.g. 180 / -180)
        if eul[0] - ref[0] > np.pi:
            eul[0] -= 2.0 * np.pi
        elif eul[0] - ref[0] < -np.pi:
            eul[0] += 2.0 * np.pi
        m, xcg, _, _ = vehicle_mass_properties(t, p)
        gim = x[IX_GIMBAL : IX_GIMBAL + 2 * n_eng]
        achieved = G @ gim
        out[k, 0] = alt
        out[k, 1] = np.sqrt(x[0] ** 2 + x[1] ** 2)
        out[k, 2] = v_i[0]
        out[k, 3] = v_i[1]
        out[k, 4] = v_i[2]
        out[k, 5] = np.sqrt(v_i[0] ** 2 + v_i[1] ** 2 + v_i[2] ** 2)
        out[k, 6] = airspeed
        out[k, 7] = airspeed / a
        out[k, 8] = 0.5 * rho * airspeed * airspeed
        out[k, 9] = alpha * r2d
        out[k, 10] = beta * r2d
        out[k, 11] = alpha_t * r2d
        out[k, 12] = eul[0] * r2d
        out[k, 13] = eul[1] * r2d
        out[k, 14] = eul[2] * r2d
        out[k, 15] = ref[0] * r2d
        out[k, 16] = ref[1] * r2d
        out[k, 17] = ref[2] * r2d
        out[k, 18] = m
        out[k, 19] = xcg
        f, _, tau = vehicle_fuel(t, p)
        out[k, 20] = vehicle_thrust(pressure, t, tau, p)
        out[k, 21] = np.max(np.abs(gim)) * r2d
        out[k, 22] = achieved[0] * r2d
        out[k, 23] = achieved[1] * r2d
        out[k, 24] = achieved[2] * r2d
        true_err = attitude_error(guidance_quaternion(t, fcp), x[IX_QUAT : IX_QUAT + 4])
        out[k, 25] = true_err[0] * r2d
        out[k, 26] = true_err[1] * r2d
        out[k, 27] = true_err[2] * r2d
        mi, mw = grid_index(p.mode_fuel_nodes, f)
        ix_xi = IX_GIMBAL + 4 * n_eng
        ny = nz = sy = sz = ry = rz = 0.0
        for j in range(p.n_modes):
            xi = x[ix_xi + j]
            ny += modal_value(p.phi_nozzle, mi, mw, j, 1) * xi
            nz += modal_value(p.phi_nozzle, mi, mw, j, 2) * xi
            sy += modal_value(p.phi_sensor, mi, mw, j, 1) * xi
            sz += modal_value(p.phi_sensor, mi, mw, j, 2) * xi
            ry += modal_value(p.sigma_sensor, mi, mw, j, 1) * xi
            rz += modal_value(p.sigma_sensor, mi, mw, j, 2) * xi
        out[k, 28] = ny
        out[k, 29] = nz
        out[k, 30] = sy
        out[k, 31] = sz
        out[k, 32] = ry * r2d
        out[k, 33] = rz * r2d
    return out


@njit(cache=True)
def fuel_fractions(times: np.ndarray, p: VehicleParams) -> np.ndarray:
    """Fuel fraction [-] at each of ``times`` [s], as the dynamics see it
    (:func:`flexlv.core.dynamics.vehicle_fuel`: the fuel schedule on the burn clock, which
    runs slower with an engine out or cut off)."""
    out = np.empty(times.shape[0])
    for k in range(times.shape[0]):
        out[k], _, _ = vehicle_fuel(times[k], p)
    return out


@njit(cache=True)
def limit_flags(states: np.ndarray, ix_rate: int, ix_angle: int, n_ax: int,
                rate_threshold: float, angle_threshold: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per logged sample: whether the state is finite, and whether some gimbal axis sits
    on its rate or angle limit (one pass over the states, for
    :func:`flexlv.flight.outcome.classify_flight`).

    Parameters
    ----------
    states : ndarray (n, n_x)
        Logged plant states.
    ix_rate, ix_angle : int
        Index of the first gimbal-rate and first gimbal-angle state.
    n_ax : int
        Number of gimbal axes.
    rate_threshold, angle_threshold : float
        ``|rate| >= rate_threshold`` [rad/s] (``|angle| >= angle_threshold`` [rad]) flags
        a sample as on the limit.

    Returns
    -------
    finite, rate_on, angle_on : ndarray of bool (n,)
        A non-finite sample is on neither limit.
    """
    n, n_x = states.shape
    finite = np.empty(n, dtype=np.bool_)
    rate_on = np.zeros(n, dtype=np.bool_)
    angle_on = np.zeros(n, dtype=np.bool_)
    for k in range(n):
        ok = True
        for i in range(n_x):  # no early exit: the loop vectorises
            ok &= np.isfinite(states[k, i])
        finite[k] = ok
        if not ok:
            continue
        on_rate = on_angle = False
        for j in range(n_ax):
            on_rate |= abs(states[k, ix_rate + j]) >= rate_threshold
            on_angle |= abs(states[k, ix_angle + j]) >= angle_threshold
        rate_on[k] = on_rate
        angle_on[k] = on_angle
    return finite, rate_on, angle_on


#: Most terms :func:`pairwise_sum` (and so the chunks of :func:`chunk_oscillation`) takes:
#: numpy's block, beyond which it sums halves (left to numpy: a walk of the halves cost
#: 0.8 s of a cold compile for chunks of more than 1.28 s at 100 Hz, which no flight has).
PAIRWISE_BLOCK = 128


@njit(cache=True)  # called, not inlined: four inlined copies cost 0.8 s of compile
def pairwise_sum(a: np.ndarray, n: int) -> float:
    """numpy's pairwise sum of ``a[:n]`` (1-D, contiguous; ``n <= PAIRWISE_BLOCK``), to
    the bit: below 8 terms a running sum, else eight partial sums
    combined as ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))`` and the rest added
    in turn (``numpy/_core/src/umath/loops_utils.h.src``). A numpy reduction adds this to
    its identity: ``np.add.reduce(x) == 0.0 + pairwise_sum(x, x.size)``.

    Parameters
    ----------
    a : ndarray (m,)
        Terms (any unit).
    n : int
        Number of terms (at most ``PAIRWISE_BLOCK``).
    """
    if n < 8:
        res = -0.0
        for i in range(n):
            res += a[i]
        return res
    r0, r1, r2, r3, r4, r5, r6, r7 = a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7]
    i = 8
    while i < n - n % 8:
        r0 += a[i]
        r1 += a[i + 1]
        r2 += a[i + 2]
        r3 += a[i + 3]
        r4 += a[i + 4]
        r5 += a[i + 5]
        r6 += a[i + 6]
        r7 += a[i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[i]
        i += 1
    return res


@njit(cache=True, error_model="numpy")  # a zero divisor gives inf/NaN, as numpy
def chunk_oscillation(times: np.ndarray, x: np.ndarray, row0: int, col0: int, n_cols: int,
                      m: int, pick: bool) -> tuple[np.ndarray, np.ndarray, int]:
    """The detrended oscillation of columns of ``x`` chunk by chunk (for
    :func:`flexlv.flight.outcome.oscillation_chunks`), with numpy's arithmetic to the bit:
    over the rows ``row0:`` in chunks of ``m`` samples (full chunks only), the chunk
    mean-time and the largest ``|y - mean(y) - slope s|`` over the columns, ``s`` the
    centred sample index and ``slope`` the least-squares one, the sums pairwise as numpy's
    (:func:`pairwise_sum`).

    Parameters
    ----------
    times : ndarray (n,)
        Sample times [s].
    x : ndarray (n, n_x)
        Samples (any unit; C-contiguous).
    row0 : int
        First row taken.
    col0, n_cols : int
        The columns ``col0 .. col0 + n_cols - 1``.
    m : int
        Samples per chunk, 1 to ``PAIRWISE_BLOCK``.
    pick : bool
        Take only the one of those columns whose range (max - min) over the rows is the
        largest (the first such), numpy's ``argmax(ptp(x, axis=0))``.

    Returns
    -------
    t_mid : ndarray (n_chunks,)
        Chunk mean-times [s].
    amplitude : ndarray (n_chunks,)
        Largest detrended deviation in each chunk [unit of ``x``] (NaN if any is NaN).
    picked : int
        Offset from ``col0`` of the column taken with ``pick`` (0 otherwise).
    """
    n = times.shape[0] - row0
    k = n // m
    picked = 0
    if pick and n_cols > 1 and n > 0:
        best = 0.0
        for j in range(n_cols):
            hi = lo = x[row0, col0 + j]
            for r in range(row0 + 1, row0 + n):
                v = x[r, col0 + j]
                if v != v:  # numpy's max and min propagate a NaN
                    hi = lo = v
                    break
                if v > hi:
                    hi = v
                elif v < lo:
                    lo = v
            spread = hi - lo
            if j == 0 or spread > best or spread != spread:  # argmax: the first NaN
                best = spread
                picked = j
            if best != best:
                break
    first, count = (col0 + picked, 1) if pick else (col0, n_cols)
    s = np.empty(m)
    buf = np.empty(m)
    dev = np.empty(m)
    for i in range(m):
        s[i] = i - 0.5 * (m - 1)
        buf[i] = s[i] * s[i]
    s2 = 0.0 + pairwise_sum(buf, m)
    t_mid = np.empty(k)
    amp = np.zeros(k)
    for c in range(k):
        base = row0 + c * m
        for i in range(m):
            buf[i] = times[base + i]
        t_mid[c] = (0.0 + pairwise_sum(buf, m)) / m
        a = amp[c]
        for j in range(first, first + count):
            for i in range(m):
                buf[i] = x[base + i, j]
            mean = (0.0 + pairwise_sum(buf, m)) / m
            for i in range(m):
                dev[i] = (buf[i] - mean) * s[i]
            slope = (0.0 + pairwise_sum(dev, m)) / s2
            for i in range(m):
                v = abs(buf[i] - mean - slope * s[i])
                if v != v or a != a:
                    a = np.nan
                elif v > a:
                    a = v
        amp[c] = a
    return t_mid, amp, picked


@njit(cache=True)
def window_fractions(times: np.ndarray, rate_on: np.ndarray, angle_on: np.ndarray,
                     window: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]:
    """The sliding windows of :func:`flexlv.flight.outcome.windowed_fraction` and the
    fraction of both flags in each, in one pass (increasing times; numpy's
    ``nonzero(times - times[0] >= window)`` and ``searchsorted(times, times[ends] -
    window, side="right")``, the count quotients as numpy's).

    Parameters
    ----------
    times : ndarray (n,)
        Sample times [s].
    rate_on, angle_on : ndarray of bool (n,)
        The flags (:func:`limit_flags`).
    window : float
        Window length [s] (with the caller's tolerance applied).

    Returns
    -------
    ends, starts : ndarray of int
        Last and first sample of each window.
    rate_fraction, angle_fraction : ndarray
        Fraction [-] of flagged samples in each window.
    done : bool
        False (and the arrays empty) when the times do not increase: the caller takes
        numpy's search then.
    """
    n = times.shape[0]
    none_i = np.empty(0, dtype=np.int64)
    none_f = np.empty(0)
    for i in range(n - 1):
        if not times[i] <= times[i + 1]:
            return none_i, none_i, none_f, none_f, False
    if n == 0 or not times[n - 1] == times[n - 1]:
        return none_i, none_i, none_f, none_f, False
    e0 = n
    for i in range(n):
        if times[i] - times[0] >= window:
            e0 = i
            break
    count_r = np.empty(n + 1, dtype=np.int64)  # one allocation form: less to compile
    count_a = np.empty(n + 1, dtype=np.int64)
    count_r[0] = count_a[0] = 0
    for i in range(n):
        count_r[i + 1] = count_r[i] + rate_on[i]
        count_a[i + 1] = count_a[i] + angle_on[i]
    ne = n - e0
    ends = np.empty(ne, dtype=np.int64)
    starts = np.empty(ne, dtype=np.int64)
    frac_r = np.empty(ne)
    frac_a = np.empty(ne)
    j = 0
    for q in range(ne):
        e = e0 + q
        key = times[e] - window
        while j < n and times[j] <= key:
            j += 1
        ends[q] = e
        starts[q] = j
        width = float(e + 1 - j)
        frac_r[q] = float(count_r[e + 1] - count_r[j]) / width
        frac_a[q] = float(count_a[e + 1] - count_a[j]) / width
    return ends, starts, frac_r, frac_a, True


METRIC_NAMES = (
    "max_roll_error_deg", "max_pitch_error_deg", "max_yaw_error_deg", "max_gimbal_deg",
    "max_gimbal_rate_deg_s", "max_sensor_deflection_m", "max_qbar_alpha_pa_deg",
    "max_qbar_pa",
)


@njit(cache=True)
def run_metrics(times: np.ndarray, states: np.ndarray, errors: np.ndarray, p: VehicleParams,
                check_after: float) -> np.ndarray:
    """Scalar outcome metrics of one flight, in the order of ``METRIC_NAMES``.

    Maximum absolute measured attitude error per axis after ``check_after`` [s] (deg), gimbal
    angle (deg) and rate (deg/s), lateral bending deflection at the sensor (m), dynamic
    pressure times total angle of attack (Pa deg) and dynamic pressure (Pa): the quantities
    a Monte-Carlo campaign keeps per run, without the full output table.

    The maxima are those of the per-sample values, to the bit, taken the short way: a
    maximum of ``|x|`` scaled to degrees once (``a -> a c``, ``c > 0``, and the square root
    are monotone in floating point, so the largest scaled value is the scaled largest;
    NaNs are passed over either way), the fuel fraction only for modal tables of more
    than one node, and ``arctan2`` only where its bound ``r / v_x`` could still raise the
    maximum (``atan(z) <= z``).

    Parameters
    ----------
    times : ndarray (n,)
        Sample times [s].
    states : ndarray (n, n_x)
        Plant states.
    errors : ndarray (n, 3)
        Measured attitude errors [rad].
    p : VehicleParams
        The record the flight was flown with.
    check_after : float
        Start [s] of the attitude-error maxima.
    """
    n = times.shape[0]
    n_eng = p.engine_lambda.shape[0]
    n_ax = 2 * n_eng
    ig_rate = IX_GIMBAL + n_ax
    ix_xi = IX_GIMBAL + 4 * n_eng
    r2d = 180.0 / np.pi
    nodes = p.mode_fuel_nodes.shape[0]
    # the largest |error|, |gimbal angle|, |gimbal rate|, squared deflection (unscaled)
    e0 = e1 = e2 = ga0 = ga1 = gr0 = gr1 = dmax = 0.0
    qa = qmax = 0.0
    for k in range(n):
        x = states[k]
        if times[k] >= check_after:
            e0 = max(e0, abs(errors[k, 0]))
            e1 = max(e1, abs(errors[k, 1]))
            e2 = max(e2, abs(errors[k, 2]))
        # two running maxima a kind: the comparisons of one chain do not wait on each other
        j = 0
        while j + 1 < n_ax:
            ga0 = max(ga0, abs(x[IX_GIMBAL + j]))
            ga1 = max(ga1, abs(x[IX_GIMBAL + j + 1]))
            gr0 = max(gr0, abs(x[ig_rate + j]))
            gr1 = max(gr1, abs(x[ig_rate + j + 1]))
            j += 2
        if j < n_ax:
            ga0 = max(ga0, abs(x[IX_GIMBAL + j]))
            gr0 = max(gr0, abs(x[ig_rate + j]))
        if p.n_modes > 0:
            mi, mw = 0, 0.0  # grid_index of a one-node table, whatever the fuel
            if nodes > 1:
                f, _, _ = vehicle_fuel(times[k], p)
                mi, mw = grid_index(p.mode_fuel_nodes, f)
            sy = sz = 0.0
            for j in range(p.n_modes):
                sy += modal_value(p.phi_sensor, mi, mw, j, 1) * x[ix_xi + j]
                sz += modal_value(p.phi_sensor, mi, mw, j, 2) * x[ix_xi + j]
            dmax = max(dmax, sy * sy + sz * sz)
        # the rotation as a tuple: no array allocated per sample
        c = dcm_tuple(x[IX_QUAT], x[IX_QUAT + 1], x[IX_QUAT + 2], x[IX_QUAT + 3])
        (vx, vy, vz), _, _, rho, _ = air_data_t(x, c, p.wind_alt, p.wind_ned)
        speed2 = vx * vx + vy * vy + vz * vz
        qbar = 0.5 * rho * speed2
        if speed2 > 1e-18:
            r = np.sqrt(vy * vy + vz * vz)
            # arctan2(r, vx) <= r / vx (vx > 0) within its rounding (1e-12 covers it a
            # thousand times), so with qbar >= 0 a sample whose bound cannot raise the
            # maximum cannot raise it: passed
            if not (vx > 0.0 and qbar >= 0.0 and qbar * (r / vx * (1.0 + 1e-12)) * r2d <= qa):
                qa = max(qa, qbar * np.arctan2(r, vx) * r2d)
        else:
            qa = max(qa, qbar * 0.0 * r2d)
        qmax = max(qmax, qbar)
    out = np.zeros(len(METRIC_NAMES))
    out[0] = e0 * r2d
    out[1] = e1 * r2d
    out[2] = e2 * r2d
    out[3] = max(ga0, ga1) * r2d
    out[4] = max(gr0, gr1) * r2d
    out[5] = np.sqrt(dmax)
    out[6] = qa
    out[7] = qmax
    return out
