"""Is a slow growth of the bending a divergence, or the response to a growing forcing?

The slow-divergence criterion of :func:`flexlv.flight.outcome.classify_flight` (3b) sees
an exponential growth of the oscillating part of the bending over 30 s or more. A loop
that is unstable makes such a growth from any seed; a stable loop makes one too when the
forcing itself grows. Measured on the heavy vehicle's phase-stabilised design (first mode
1.1 Hz): through the transonic region the quasi-static deflection of mode 1 rises 20x in
30 s (0.18 to 3.9 m kg^0.5, Mach 0.5 to 1.2) and the Mach tables' slopes change at their
nodes; the oscillating part that this forcing leaves, 1e-5 to 1e-3 m kg^0.5 (1e-3 deg at
the sensor), grew 198x over 41-70 s and decayed after max q, in the design wind and, with
a narrower chunk measure, in the file's constant wind as well, while the time-varying
certificate of :mod:`flexlv.control.ltv_certificate` certifies the loop over 35-75 s
(decay 0.018-0.030 1/s). Holding the wind from the stretch's start did not remove it (the
re-flight grew 16x): the forcing is the vehicle's own ascent, not the air's motion.

The test therefore measures the loop, not the flight: the flight is flown a second time
with one small 1-cosine gust (:class:`flexlv.model.wind.Gust`, ``PROBE_GUST_MPS``)
met where the growth starts, lasting one period of the lowest bending mode, and the
difference of the two flights' modal coordinates is the response of the loop,
linearised along the flown trajectory, to that impulse: every forcing the two flights
share (profile, shear, turbulence, sensor noise, the transonic loads, guidance) cancels.
Up to the gust the two flights are the same (the table is the same function of altitude
below it, and an ascent only climbs). An unstable loop makes the difference grow; a
stable one lets it decay. Its growth over the stretch (the log-linear fit from the end
of the gust to the stretch's end), and the largest sustained growth after the gust (a
loop may turn unstable later than the envelope starts to grow: Falcon 9 flying a notch
its first mode walks out of, envelope from 91 s, loop unstable from 109 s), is
``free_growth_factor``; at most ``slow_growth_factor`` (3), the growth was forced and
the flight is judged by the other criteria.
"""

from __future__ import annotations

import math

import numpy as np

from flexlv.core.engine import STATUS_OK, run_flight
from flexlv.core.params import (
    IX_GIMBAL,
    IX_POS,
    FlightComputerParams,
    SimulationSettings,
    VehicleParams,
)
from flexlv.flight.outcome import (
    SLOW_DIVERGENCE,
    Outcome,
    OutcomeCriteria,
    classify_flight,
    oscillation_chunks,
    sustained_growth,
)
from flexlv.model.wind import Gust, wind_table
from flexlv.validation import checked_arguments

#: Peak speed [m/s] of the probing gust: small against the winds a flight meets (the
#: design profile reaches 60 m/s, a MIL-HDBK-1797 discrete gust 9-15 m/s), so that the
#: two flights differ by the loop's linear response; large against the rounding of the
#: states (the difference it makes, about 1e-6 of the modal coordinates' quasi-static
#: level on the heavy vehicle and Falcon 9, is ten orders of magnitude above it).
PROBE_GUST_MPS = 0.1
#: Direction the probing gust blows from [deg from north]: north-east, so that both the
#: pitch and the yaw plane of a vehicle flying east or north are excited.
PROBE_GUST_DIRECTION_DEG = 45.0


def probe_gust(altitude_m: float, climb_rate_mps: float, lowest_omega_rad_s: float) -> Gust:
    """The probing gust of a flight at ``altitude_m``: a 1-cosine of ``PROBE_GUST_MPS``
    whose passage lasts one period of the lowest bending mode (its spectrum peaks near
    that mode), starting at ``altitude_m``.

    Parameters
    ----------
    altitude_m : float
        Altitude [m] where the gust starts.
    climb_rate_mps : float
        Climb rate there [m/s] (> 0: an ascent).
    lowest_omega_rad_s : float
        Lowest bending frequency [rad/s].
    """
    half_length = 0.5 * max(climb_rate_mps, 1.0) * 2.0 * math.pi / lowest_omega_rad_s
    return Gust(PROBE_GUST_MPS, half_length, altitude_m + half_length,
                PROBE_GUST_DIRECTION_DEG)


@checked_arguments
def free_response_growth(x0: np.ndarray, z0: np.ndarray, p: VehicleParams,
                         fcp: FlightComputerParams, settings: SimulationSettings,
                         times: np.ndarray, states: np.ndarray, start_s: float,
                         end_s: float, criteria: OutcomeCriteria) -> float:
    """The growth [-] of the loop's response to a gust probe met at ``start_s`` (module
    docstring): the larger of the log-linear fit's ``exp(slope T)`` over the gust's end to
    ``end_s`` and the largest sustained growth after the gust; infinite if the probed
    flight fails hard, NaN if it cannot be judged (no ascent there, too short).

    Parameters
    ----------
    x0, z0 : ndarray
        Initial plant and flight-computer states of the flight.
    p : VehicleParams
        Its plant record.
    fcp : FlightComputerParams
        Its flight-computer record.
    settings : SimulationSettings
        Its settings (the same step).
    times, states : ndarray
        The flight's samples [s] and plant states.
    start_s, end_s : float
        The stretch [s] (:attr:`Outcome.slow_growth_start_s`, ``slow_growth_end_s``).
    criteria : OutcomeCriteria
        Chunk length and sustained-growth thresholds.
    """
    nf = int(p.n_modes)
    i = int(np.clip(np.searchsorted(times, start_s), 1, times.shape[0] - 2))
    altitude = -states[:, IX_POS + 2]
    climb = float((altitude[i + 1] - altitude[i - 1]) / (times[i + 1] - times[i - 1]))
    if nf == 0 or climb <= 0.0:
        return math.nan
    omega = float(np.min(p.mode_omega))
    gust = probe_gust(float(altitude[i]), climb, omega)
    alt, ned = wind_table(p.wind_alt, p.wind_ned, gust=gust)
    probed = run_flight(x0, z0, p._replace(wind_alt=alt, wind_ned=ned), fcp, settings)
    n = min(probed.times.shape[0], times.shape[0])
    if int(probed.status) != STATUS_OK or not np.all(np.isfinite(probed.states)):
        return math.inf
    ix_xi = IX_GIMBAL + 4 * p.engine_lambda.shape[0]
    diff = probed.states[:n, ix_xi:ix_xi + nf] - states[:n, ix_xi:ix_xi + nf]
    t_mid, amp = oscillation_chunks(times[:n], diff, criteria.onset_chunk_s)
    gust_end = times[i] + 2.0 * math.pi / omega + 0.5 * criteria.onset_chunk_s
    after = t_mid >= gust_end
    # a chunk where the difference vanished has decayed below the rounding: floor it
    t_mid, amp = t_mid[after], np.maximum(amp[after], np.finfo(float).tiny)
    if t_mid.size < 3:
        return math.nan
    step = float(t_mid[1] - t_mid[0])
    over = t_mid <= end_s
    factor = 0.0
    if np.count_nonzero(over) >= 3:
        slope = float(np.polyfit(t_mid[over], np.log(amp[over]), 1)[0])
        factor = math.exp(slope * (float(t_mid[over][-1] - t_mid[over][0]) + step))
    later = sustained_growth(t_mid, amp, criteria)[0]
    return max(factor, later) if math.isfinite(later) else factor


@checked_arguments
def judge_flight(times: np.ndarray, states: np.ndarray, engine_status: int,
                 x0: np.ndarray, z0: np.ndarray, p: VehicleParams,
                 fcp: FlightComputerParams, settings: SimulationSettings,
                 criteria: OutcomeCriteria,
                 reference_modal_amplitude: float | None = None,
                 compiled_passes: bool = False) -> Outcome:
    """The verdict of a flight (:func:`flexlv.flight.outcome.classify_flight`), a slow
    divergence confirmed by the loop's response to a probe first (module docstring):
    flown once more, only when criterion 3b fires.

    Parameters
    ----------
    times, states : ndarray
        The flight's samples [s] and plant states.
    engine_status : int
        Its ``run_flight`` status.
    x0, z0 : ndarray
        Its initial plant and flight-computer states.
    p : VehicleParams
        Its plant record.
    fcp : FlightComputerParams
        Its flight-computer record.
    settings : SimulationSettings
        Its settings.
    criteria : OutcomeCriteria
        Thresholds.
    reference_modal_amplitude : float, optional
        The nominal flight's trailing modal amplitude [m kg^0.5].
    compiled_passes : bool, optional
        :func:`flexlv.flight.outcome.classify_flight`'s (a campaign's runs: True).
    """
    out = classify_flight(times, states, p, criteria, engine_status,
                          reference_modal_amplitude, compiled_passes=compiled_passes)
    if out.status != "diverged" or not out.cause.startswith(SLOW_DIVERGENCE):
        return out
    free = free_response_growth(x0, z0, p, fcp, settings, times, states,
                                out.slow_growth_start_s, out.slow_growth_end_s, criteria)
    if math.isnan(free):
        return out
    return classify_flight(times, states, p, criteria, engine_status,
                           reference_modal_amplitude, free_growth_factor=free,
                           compiled_passes=compiled_passes)
