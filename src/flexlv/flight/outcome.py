"""Outcome classes of a flight from its physics: ``ok``, ``limit_cycle`` or ``diverged``.

:func:`classify_flight` is a pure post-flight function of the logged states. The compiled
engine (:func:`flexlv.core.engine.run_flight`) stops a flight only on a hard failure (its
status codes: non-finite state, attitude or rate runaway, modal runaway, ground impact,
gimbal command saturation held); those stay ``diverged`` with their cause, onset at the
sample where the check fired. A flight that rides its actuator rate limit is flown on to
its end, so that the oscillation can be measured over a trailing window and judged here.

Criteria (thresholds in :class:`OutcomeCriteria`), in this order:

1. **Engine failure** -> ``diverged`` (cause from ``STATUS_CAUSES``, onset when it fired;
   a runaway out of a limit cycle says so in the cause: past the onset of a limit cycle
   the trajectory is chaotic, and whether it runs away before the end of the flight can
   depend on the step, so compare ``status != "ok"`` rather than the failure class).
2. **Riding the rate (or position) limit** -> ``limit_cycle``: the fraction of samples of
   a sliding window (``window_s`` = 2 s) on which some gimbal-rate state sits on its
   limit exceeds ``riding_fraction`` (0.2) without a break for ``riding_hold_s`` (2 s). A
   fraction, not an unbroken stretch: in a bending limit cycle the servo rate reverses
   every half period (the longest unbroken stretch measured was 0.06 s with the notch).
   Onset: the first sample on the limit in the first window of that stretch.
3. **Growing bending oscillation** -> ``diverged``: the log envelope of the largest mode
   in the trailing window (``trailing_window_s`` = 20 s, at most half the flight) grows
   faster than ``growth_rate_per_s`` (0.1 1/s), with the amplitude above
   ``growth_min_ratio`` (3) times the reference when a reference is given.
3b. **Slow divergence** -> ``diverged`` (issue 28): the oscillating part of the bending
   (each 1-s chunk detrended, so the quasi-static deflection that follows the dynamic
   pressure is not growth) grows exponentially over a stretch of at least
   ``slow_min_window_s`` (30 s; log-linear fit explaining ``slow_min_r2`` = 0.8 of it: a
   gust's step is not exponential) by more than ``slow_growth_factor`` (3) and ends
   large (as criterion 3), or by more than ``slow_unbounded_factor`` (10) at any level:
   a mode walking out of its notch with fuel at 0.02-0.19 1/s, which the trailing-window
   rate misses (Falcon 9 with a 30-dB notch of width 0.34 on its design-point modes:
   linear loop unstable from 110 s, envelope 108x over 114-165 s). Onset: where that
   growth started. A growth is only a divergence if the loop makes it: when the caller
   flies the flight again with a small probe gust where the stretch starts
   (:func:`flexlv.flight.free_response.judge_flight`) and the difference of the two
   flights, the loop's own response, grows by at most ``slow_growth_factor``
   (``free_growth_factor``), the growth was the response to a growing forcing (the
   transonic loads of a 1.1-Hz mode, decision #94) and the flight is judged by the
   criteria below instead.
4. **Sustained bending oscillation** -> ``limit_cycle``: the trailing-window modal
   amplitude exceeds ``amplitude_ratio`` (10) times the reference (the nominal flight's
   :attr:`Outcome.oscillation_amplitude`), or the bending rotation at the sensor exceeds
   ``sensor_limit_deg``.
5. **Sustained oscillation of the gimbals at a bending frequency** -> ``limit_cycle``:
   the median detrended oscillation of the gimbal rate over the trailing window exceeds
   ``gimbal_oscillation_fraction`` (10 %) of the rate limit at a frequency of at least
   ``gimbal_bending_ratio`` (0.7) of the lowest bending mode's. The actuator is its own
   yardstick, so a single flight without a campaign's reference is judged too (Falcon 9,
   titan2 and the heavy vehicle's filtered flights: 1e-8 to 6e-6 of the limit; with
   sensor noise 1e-3).

The frequency reported for a failed flight (:attr:`Outcome.oscillation_frequency_hz`) is
the oscillation that started it, measured around the onset; the late-flight one is
:attr:`Outcome.trailing_frequency_hz`.

Why one long module: the criteria share one pass over the flight (its limit flags, windows,
trailing window, fuel fractions and chunked bending, the whole-flight series computed
only to date a failure), and each measurement is pinned to the bit by the campaign's
records (the compiled passes of :mod:`flexlv.core.outputs` repeat numpy's sums); split,
the measurements would pass those arrays between modules for one caller.

Measured on Falcon 9 (flight computer 100 Hz, step from :func:`flexlv.flight.step.plant_substeps`):
the nominal flights (notch, elliptic) never touch the 15 deg/s limit (largest rate 1.3
deg/s); their trailing-20-s modal amplitude is 2.18e-3 and their envelope decays at
0.08 1/s. The unfiltered flight first rides its rate limit at 2.63 s, its 2-s windowed
fraction passes 0.2 at 3.2 s and stays at 0.85-0.89: caught, onset 2.63 s. The four
failing corners at notch +-5.6 % ride the limit 51-55 % of every 2-s window from about
136 s to the end (bending amplitude 6,300 times nominal); the three at elliptic
+-39.4 %, 38-80 % from 154 s (8,200-8,600 times). Stable dispersed corners stay within
0.3-1.7 times the nominal amplitude and never touch the limit.
"""

from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from flexlv.core.engine import STATUS_CAUSES, STATUS_NONFINITE, STATUS_OK
from flexlv.core.outputs import (
    PAIRWISE_BLOCK,
    chunk_oscillation,
    fuel_fractions,
    limit_flags,
    window_fractions,
)
from flexlv.core.params import IX_GIMBAL, IX_OMEGA, VehicleParams
from flexlv.units import R2D
from flexlv.validation import checked_arguments

STATUS_NAMES = ("ok", "limit_cycle", "diverged")
#: How the cause of a slow divergence (criterion 3b) begins.
SLOW_DIVERGENCE = "slow divergence"


@dataclass(frozen=True)
class OutcomeCriteria:
    """Thresholds and windows of :func:`classify_flight` (frozen).

    Attributes
    ----------
    window_s : float
        Length of the sliding window of the limit-riding fraction [s].
    riding_fraction : float
        Fraction [-] of a window's samples on the rate (or position) limit above which
        the window counts as riding the limit.
    riding_hold_s : float
        How long [s] consecutive windows must ride the limit for a limit cycle.
    limit_tolerance : float
        Relative tolerance [-]: a gimbal rate is on its limit when ``|rate| >= limit (1 -
        limit_tolerance)`` (the integrator projects it exactly onto the limit), a gimbal
        angle likewise on its position limit.
    trailing_window_s : float
        Trailing window [s] of the amplitude, frequency and growth-rate measurements.
    trailing_max_fraction : float
        The trailing window is at most this fraction [-] of the flight's duration.
    amplitude_ratio : float
        Trailing modal amplitude over the reference above which a sustained oscillation
        is a limit cycle [-].
    growth_rate_per_s : float
        Growth rate of the bending envelope [1/s] above which the flight is diverging.
    growth_min_ratio : float
        With a reference, the growth criterion needs the trailing amplitude above this
        ratio to the reference [-] (a growing but tiny forced response is not a failure).
    growth_min_sensor_deg : float
        Without a reference, the growth criterion needs the bending rotation at the sensor
        above this [deg] instead.
    growth_min_factor : float
        The fitted growth over the trailing window, ``exp(growth T)``, must exceed this
        factor [-] (evidence of growth, not a slope fitted on a short window).
    growth_min_window_s : float
        No growth verdict on a trailing window shorter than this [s] (a short flight is
        judged on its limits and amplitudes only).
    sensor_limit_deg : float
        Bending rotation at the sensor [deg] above which a sustained oscillation is a
        limit cycle whatever the reference: the size of the attitude errors the loop
        controls (Falcon 9's largest pitch error after lift-off is 0.25 deg).
    envelope_chunks : int
        Number of chunks of the trailing window whose envelope maxima the growth rate is
        fitted on (>= 3).
    onset_chunk_s : float
        Chunk length [s] of the amplitude history used to date the onset of an
        amplitude-based verdict.
    onset_before_s, onset_after_s : float
        The onset window, ``[onset - onset_before_s, onset + onset_after_s]`` [s], in
        which the oscillation that started the failure is measured (its growth before
        the onset, a second of it after).
    slow_min_window_s : float
        Shortest stretch [s] of sustained envelope growth judged as a slow divergence.
    slow_growth_factor : float
        Growth of the bending envelope over such a stretch [-] (fitted, ``exp(slope T)``)
        above which the flight is a slow divergence.
    slow_min_r2 : float
        Smallest coefficient of determination [-] of the log-linear fit over the stretch:
        growth that is exponential, not a step (a gust or an engine-out transient).
    slow_unbounded_factor : float
        A sustained exponential growth by more than this factor [-] is a slow divergence
        whatever the level it ends at (an order of magnitude over 30 s or more is no
        forced response of a stable loop); below it, the growth must also end large.
    gimbal_oscillation_fraction : float
        Oscillation amplitude of the gimbal rate [-], as a fraction of the rate limit
        (median over the trailing window's chunks, each detrended), above which a
        sustained oscillation at a bending frequency is a limit cycle: the judgement a
        single flight gets without a campaign's nominal reference.
    gimbal_bending_ratio : float
        That oscillation counts as bending when its frequency is at least this fraction
        [-] of the lowest bending frequency (a rigid-body motion is slower).
    """

    window_s: float = 2.0
    riding_fraction: float = 0.2
    riding_hold_s: float = 2.0
    limit_tolerance: float = 1e-6
    trailing_window_s: float = 20.0
    trailing_max_fraction: float = 0.5
    amplitude_ratio: float = 10.0
    growth_rate_per_s: float = 0.1
    growth_min_ratio: float = 3.0
    growth_min_sensor_deg: float = 0.05
    growth_min_factor: float = 3.0
    growth_min_window_s: float = 10.0
    sensor_limit_deg: float = 0.5
    envelope_chunks: int = 10
    onset_chunk_s: float = 1.0
    onset_before_s: float = 2.0
    onset_after_s: float = 1.0
    slow_min_window_s: float = 30.0
    slow_growth_factor: float = 3.0
    slow_min_r2: float = 0.8
    slow_unbounded_factor: float = 10.0
    gimbal_oscillation_fraction: float = 0.1
    gimbal_bending_ratio: float = 0.7

    def __post_init__(self) -> None:
        positive = ("window_s", "riding_hold_s", "trailing_window_s", "amplitude_ratio",
                    "growth_min_ratio", "growth_min_sensor_deg", "growth_min_factor",
                    "growth_min_window_s", "sensor_limit_deg", "onset_chunk_s",
                    "onset_before_s", "onset_after_s", "slow_min_window_s",
                    "gimbal_oscillation_fraction", "gimbal_bending_ratio")
        for name in positive:
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"OutcomeCriteria.{name} must be positive and finite, "
                                 f"got {v!r}")
        if not 0.0 < self.riding_fraction < 1.0:
            raise ValueError("OutcomeCriteria.riding_fraction must be in (0, 1)")
        if not 0.0 < self.trailing_max_fraction <= 1.0:
            raise ValueError("OutcomeCriteria.trailing_max_fraction must be in (0, 1]")
        if not 0.0 <= self.limit_tolerance < 0.1:
            raise ValueError("OutcomeCriteria.limit_tolerance must be in [0, 0.1)")
        if not math.isfinite(self.growth_rate_per_s):
            raise ValueError("OutcomeCriteria.growth_rate_per_s must be finite")
        if int(self.envelope_chunks) < 3:
            raise ValueError("OutcomeCriteria.envelope_chunks must be >= 3")
        if not (math.isfinite(self.slow_growth_factor) and self.slow_growth_factor > 1.0):
            raise ValueError("OutcomeCriteria.slow_growth_factor must be > 1")
        if not self.slow_unbounded_factor > self.slow_growth_factor:
            raise ValueError("OutcomeCriteria.slow_unbounded_factor must exceed "
                             "slow_growth_factor")
        if not 0.0 < self.slow_min_r2 < 1.0:
            raise ValueError("OutcomeCriteria.slow_min_r2 must be in (0, 1)")


class Outcome(NamedTuple):
    """Verdict and oscillation measurements of one flight (immutable).

    Attributes
    ----------
    status : str
        ``"ok"``, ``"limit_cycle"`` or ``"diverged"``.
    cause : str
        Why it is not ok ("" when ok).
    onset_s : float
        When the failure began [s] (NaN when ok).
    oscillation_frequency_hz : float
        Frequency of the oscillation [Hz]: for a failed flight the one that started the
        failure (dominant frequency of the largest mode's coordinate in the onset window,
        ``OutcomeCriteria.onset_before_s`` before to ``onset_after_s`` after the onset);
        for an ok flight the trailing window's (:attr:`trailing_frequency_hz`). Of the
        pitch/yaw body rate for a rigid vehicle; NaN if the window is too short.
    oscillation_amplitude : float
        Peak ``|xi_k|`` of the largest mode in the trailing window [m kg^0.5] (0 rigid):
        the level a campaign's runs are compared with.
    oscillation_amplitude_sensor_deg : float
        Peak bending rotation at the sensor in the trailing window,
        ``|(sum_k sigma_sensor_y,k xi_k, sum_k sigma_sensor_z,k xi_k)|`` [deg].
    rate_limited_fraction : float
        Largest fraction [-] over the sliding windows of samples with some gimbal-rate
        state on its limit.
    position_limited_fraction : float
        The same for the gimbal angles on their position limit [-].
    (see also :attr:`gimbal_oscillation_fraction`, the last field)
    growth_rate_per_s : float
        Slope of the log envelope of the largest mode in the trailing window [1/s] (NaN
        rigid).
    trailing_frequency_hz : float
        Dominant frequency in the trailing window [Hz] (late in the flight, whatever
        happened at the onset).
    onset_amplitude : float
        Peak ``|xi_k|`` of the largest mode in the onset window [m kg^0.5] (NaN when ok).
    slow_growth_factor : float
        Largest sustained growth of the bending envelope over the flight [-]: the fitted
        ``exp(slope T)`` of the best stretch of at least ``slow_min_window_s`` whose
        log-linear fit explains ``slow_min_r2`` of it (1 when none grows; NaN rigid).
    slow_growth_start_s, slow_growth_end_s : float
        That stretch [s] (NaN when none).
    gimbal_oscillation_fraction : float
        Oscillation amplitude of the gimbal rate in the trailing window over the rate
        limit [-] (median of the detrended 1-s chunks; NaN rigid).
    gimbal_oscillation_hz : float
        Its dominant frequency [Hz] (NaN rigid).
    free_growth_factor : float
        When a slow growth was tested for a forced response
        (:func:`flexlv.flight.free_response.judge_flight`): the growth [-] over the
        stretch of the loop's response to a probe gust met at its start (NaN when not
        tested). At most ``OutcomeCriteria.slow_growth_factor``: the growth was the
        response to a growing forcing, not a slow divergence.
    """

    status: str
    cause: str
    onset_s: float
    oscillation_frequency_hz: float
    oscillation_amplitude: float
    oscillation_amplitude_sensor_deg: float
    rate_limited_fraction: float
    position_limited_fraction: float
    growth_rate_per_s: float
    trailing_frequency_hz: float = math.nan
    onset_amplitude: float = math.nan
    slow_growth_factor: float = math.nan
    slow_growth_start_s: float = math.nan
    slow_growth_end_s: float = math.nan
    gimbal_oscillation_fraction: float = math.nan
    gimbal_oscillation_hz: float = math.nan
    free_growth_factor: float = math.nan

    def to_dict(self) -> dict:
        """JSON-ready dict (NaN kept as float NaN; the caller chooses its JSON policy)."""
        return {k: (v if isinstance(v, str) else float(v)) for k, v in self._asdict().items()}


# ------------------------------------------------------------------------------------------
# measurements
# ------------------------------------------------------------------------------------------


def _on_fuel(table: np.ndarray, nodes: np.ndarray, f: np.ndarray) -> np.ndarray:
    """A (n_n, ...) modal table at the fuel fractions ``f``, linear between the nodes and
    held beyond them (the core's ``grid_index`` convention): shape (len(f), ...)."""
    if table.shape[0] == 1:
        return np.broadcast_to(table[0], (f.shape[0], *table.shape[1:]))
    flat = table.reshape(table.shape[0], -1)
    out = np.empty((f.shape[0], flat.shape[1]))
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(f, nodes, flat[:, j])
    return out.reshape(f.shape[0], *table.shape[1:])


def windowed_fraction(times: np.ndarray, flags: np.ndarray, window_s: float
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Fraction of flagged samples in each sliding window ``(t_end - window_s, t_end]``.

    Parameters
    ----------
    times : ndarray (n,)
        Increasing sample times [s].
    flags : ndarray of bool (n,)
    window_s : float
        Window length [s].

    Returns
    -------
    ends : ndarray of int
        Index of the last sample of each full window (the whole record as one window if
        it is shorter than ``window_s``).
    fraction : ndarray
        Fraction [-] of flagged samples in each window.
    """
    ends, starts = _window_bounds(times, window_s)
    return ends, _flagged_fraction(flags, ends, starts)


def _window_bounds(times: np.ndarray, window_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The windows of :func:`windowed_fraction`: index of the last and of the first sample
    of each (the whole record as one window if shorter than ``window_s``; none if empty).
    They depend on the times only, so a flight's rate and position flags share them."""
    n = times.shape[0]
    if n == 0:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    if times[-1] - times[0] < window_s:
        return np.array([n - 1]), np.array([0])
    ends = np.nonzero(times - times[0] >= window_s * (1.0 - 1e-9))[0]
    starts = np.searchsorted(times, times[ends] - window_s * (1.0 - 1e-9), side="right")
    return ends, starts


def _flagged_fraction(flags: np.ndarray, ends: np.ndarray, starts: np.ndarray
                      ) -> np.ndarray:
    """Fraction of flagged samples between ``starts`` and ``ends`` (both included)."""
    if ends.size == 0:
        return np.zeros(0)
    count = np.concatenate(([0], np.cumsum(flags.astype(np.int64))))
    return (count[ends + 1] - count[starts]) / (ends + 1 - starts)


def _riding_onset(times: np.ndarray, flags: np.ndarray, ends: np.ndarray, frac: np.ndarray,
                  c: OutcomeCriteria) -> float:
    """Onset [s] of the first stretch of windows riding the limit for ``riding_hold_s``
    (NaN if none): the first flagged sample of the first window of that stretch
    (``ends``, ``frac``: :func:`windowed_fraction` of ``flags``)."""
    above = frac > c.riding_fraction
    if not np.any(above):
        return math.nan
    # runs of consecutive windows above the threshold
    edges = np.diff(np.concatenate(([0], above.astype(np.int8), [0])))
    run_start = np.nonzero(edges == 1)[0]
    run_stop = np.nonzero(edges == -1)[0] - 1
    for a, b in zip(run_start, run_stop, strict=True):
        if times[ends[b]] - times[ends[a]] >= c.riding_hold_s * (1.0 - 1e-9):
            first = times[ends[a]] - c.window_s
            idx = np.nonzero(flags & (times > first - 1e-9))[0]
            return float(times[idx[0]]) if idx.size else float(times[ends[a]])
    return math.nan


def _line_fit(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``np.polyfit(x, y, 1)`` (slope, intercept), numpy's operations one by one with its
    design matrix written out: ``np.vander``'s accumulate over a single column cost 0.1
    ms of each fit, for the copy of ``x`` it makes (the same matrix, the same bits)."""
    x = np.asarray(x) + 0.0
    y = np.asarray(y) + 0.0
    if x.ndim != 1 or x.size == 0 or y.ndim != 1 or x.shape[0] != y.shape[0]:
        return np.polyfit(x, y, 1)  # numpy's own errors
    lhs = np.empty((x.shape[0], 2), dtype=np.promote_types(x.dtype, int))
    lhs[:, 0] = x
    lhs[:, 1] = 1
    scale = np.sqrt((lhs * lhs).sum(axis=0))
    lhs /= scale
    c, _, rank, _ = np.linalg.lstsq(lhs, y, len(x) * np.finfo(x.dtype).eps)
    c = (c.T / scale).T
    if rank != 2:
        warnings.warn("Polyfit may be poorly conditioned", np.exceptions.RankWarning,
                      stacklevel=2)
    return c


@functools.lru_cache(maxsize=8)
def _hann(n: int) -> np.ndarray:
    """``np.hanning(n)`` (read-only), computed once per length: a campaign's trailing
    windows all have the same number of samples."""
    w = np.hanning(n)
    w.flags.writeable = False
    return w


def _dominant_frequency(times: np.ndarray, signal: np.ndarray) -> float:
    """Frequency [Hz] of the largest peak of the detrended, Hann-windowed spectrum.

    Peaks below two cycles per record (``2 / duration``) are ignored: they are what is
    left of a slow trend, not an oscillation. Parabolic interpolation between bins; NaN
    with fewer than 8 samples or no signal.
    """
    n = signal.shape[0]
    if n < 8:
        return math.nan
    dt = (times[-1] - times[0]) / (n - 1)
    if not dt > 0.0:
        return math.nan
    tt = times - times[0]
    y = signal - np.polyval(_line_fit(tt, signal), tt)
    if not np.any(y):
        return math.nan
    m = 1 << int(math.ceil(math.log2(8 * n)))
    spec = np.abs(np.fft.rfft(y * _hann(n), m))
    k_min = int(math.ceil(2.0 * m * dt / (times[-1] - times[0])))
    spec[: min(k_min, spec.shape[0])] = 0.0
    if not np.any(spec):
        return math.nan
    k = int(np.argmax(spec))
    shift = 0.0
    if 0 < k < spec.shape[0] - 1:
        a, b, g = spec[k - 1], spec[k], spec[k + 1]
        den = a - 2.0 * b + g
        if den != 0.0:
            shift = 0.5 * (a - g) / den
    return float((k + shift) / (m * dt))


def _onset_of_amplitude(times: np.ndarray, amp: np.ndarray, level: float, chunk_s: float,
                        fallback: float) -> float:
    """Start [s] of the last stretch, reaching the end of the flight, over which the
    per-chunk peak of ``amp`` stays above ``level`` (``fallback`` if none)."""
    t0, t1 = times[0], times[-1]
    n_chunks = max(1, int(math.ceil((t1 - t0) / chunk_s)))
    idx = np.minimum(((times - t0) / chunk_s).astype(int), n_chunks - 1)
    peaks = np.zeros(n_chunks)
    np.maximum.at(peaks, idx, amp)
    below = np.nonzero(peaks <= level)[0]
    if below.size == 0:
        return float(t0)
    last = int(below[-1])
    if last == n_chunks - 1:
        return fallback
    return float(t0 + (last + 1) * chunk_s)


class _FlightSeries:
    """Per-sample series of a flight's bending that :func:`classify_flight` needs over the
    whole flight only to date a failure: the largest ``|xi|`` over the modes and the
    bending rotation at the sensor [deg]. Each is computed over the rows asked for (the
    same values, sample by sample, as over the whole flight), the whole flight's once."""

    def __init__(self, xi: np.ndarray, fuel: np.ndarray, p: VehicleParams, nf: int) -> None:
        self.xi, self.fuel, self.p, self.nf = xi, fuel, p, nf
        self._sensor: np.ndarray | None = None
        self._envelope: np.ndarray | None = None

    def envelope(self) -> np.ndarray:
        """``max_k |xi_k|`` at every sample."""
        if self._envelope is None:
            # per-sample reductions over the few modes, one column at a time (numpy's
            # row reductions over a short axis cost several times more)
            axi = np.abs(self.xi)
            self._envelope = functools.reduce(np.maximum,
                                              (axi[:, j] for j in range(self.nf)))
        return self._envelope

    def sensor(self, rows: slice | None = None) -> np.ndarray:
        """Bending rotation at the sensor [deg] at the samples ``rows`` (default all)."""
        if rows is None:
            if self._sensor is None:
                self._sensor = self.sensor(slice(None))
            return self._sensor
        xi, p = self.xi[rows], self.p
        sig = _on_fuel(p.sigma_sensor[:, :, 1:3], p.mode_fuel_nodes, self.fuel[rows])
        ry, rz = sig[:, 0, 0] * xi[:, 0], sig[:, 0, 1] * xi[:, 0]
        for j in range(1, self.nf):
            ry = ry + sig[:, j, 0] * xi[:, j]
            rz = rz + sig[:, j, 1] * xi[:, j]
        return np.hypot(ry, rz) * R2D


@checked_arguments
def classify_flight(times: np.ndarray, states: np.ndarray, p: VehicleParams,
                    criteria: OutcomeCriteria, engine_status: int,
                    reference_modal_amplitude: float | None = None,
                    free_growth_factor: float | None = None,
                    compiled_passes: bool = False) -> Outcome:
    """Judge a flown trajectory: ``ok``, ``limit_cycle`` or ``diverged`` (pure).

    Parameters
    ----------
    times : ndarray (n,)
        Sample times [s] (the flight-computer samples of ``run_flight``).
    states : ndarray (n, n_x)
        Plant states (layout of :mod:`flexlv.core.params`).
    p : VehicleParams
        The record the flight was flown with (dispersions applied).
    criteria : OutcomeCriteria
        Thresholds and windows.
    engine_status : int
        Status code of ``run_flight`` (``STATUS_*`` of :mod:`flexlv.core.engine`).
    reference_modal_amplitude : float, optional
        Trailing-window modal amplitude of the nominal flight [m kg^0.5] (its
        :attr:`Outcome.oscillation_amplitude`); without it the amplitude-ratio criterion
        is skipped and the growth criterion needs no minimum amplitude.
    free_growth_factor : float, optional
        The growth [-] over the slow-growth stretch of the loop's response to a probe gust
        (:func:`flexlv.flight.free_response.free_response_growth`); at most
        ``criteria.slow_growth_factor``, the stretch is a forced response and not a slow
        divergence (criterion 3b). None: not tested (criterion 3b as the growth alone).
    compiled_passes : bool, optional
        Take the limit windows and the detrended chunks by the compiled passes of
        :mod:`flexlv.core.outputs` (about 2 ms less a flight, compiled on first use: 1-3
        s with numba's cache empty) instead of numpy (default): the same verdict to the
        bit either way (tests/flight/test_verdict_passes.py). A campaign's runs take
        them; a single flight does not, so that its first run compiles nothing more.

    Returns
    -------
    Outcome
        Verdict, cause, onset and the oscillation measurements (module docstring).
    """
    c = criteria
    free = math.nan if free_growth_factor is None else float(free_growth_factor)
    # C-contiguous (no copy of a flight's logs): the compiled passes take one layout
    times = np.ascontiguousarray(times, dtype=float)
    states = np.ascontiguousarray(states, dtype=float)
    n = times.shape[0]
    if n == 0 or states.shape[0] != n:
        raise ValueError("times and states must be non-empty and of the same length")
    n_ax = 2 * p.engine_lambda.shape[0]
    ig_rate = IX_GIMBAL + n_ax
    ix_xi = IX_GIMBAL + 2 * n_ax
    nf = int(p.n_modes)
    # --- limit riding, over the whole flight -------------------------------------------
    finite, rate_on, pos_on = limit_flags(
        states, ig_rate, IX_GIMBAL, n_ax, p.act_rate_limit * (1.0 - c.limit_tolerance),
        p.act_pos_limit * (1.0 - c.limit_tolerance))
    all_finite = bool(np.all(finite))
    # one set of windows for both flags (the same times), compiled: both fractions in
    # one pass, the windows' starts by a merge, not a search of every sample (0.5 ->
    # 0.05 ms a Falcon 9 flight; numpy's forms where the times do not increase)
    done = False
    if compiled_passes and times[-1] - times[0] >= c.window_s:
        rate_ends, _, rate_frac, pos_frac, done = window_fractions(
            times, rate_on, pos_on, c.window_s * (1.0 - 1e-9))
    if not done:
        rate_ends, starts = _window_bounds(times, c.window_s)
        rate_frac = _flagged_fraction(rate_on, rate_ends, starts)
        pos_frac = _flagged_fraction(pos_on, rate_ends, starts)
    pos_ends = rate_ends
    rate_limited = float(np.max(rate_frac)) if rate_frac.size else 0.0
    pos_limited = float(np.max(pos_frac)) if pos_frac.size else 0.0

    # --- trailing window (finite samples only; no copy when all are) -------------------
    tf, xf = (times, states) if all_finite else (times[finite], states[finite])
    freq = amp = amp_sensor = math.nan
    growth = math.nan
    still_growing = False
    series = None
    if tf.size:
        span = tf[-1] - tf[0]
        length = min(c.trailing_window_s, c.trailing_max_fraction * span)
        # the trailing window is a suffix of the increasing times: a slice (a view), the
        # same samples as the mask ``tf >= tf[-1] - length - 1e-9`` would copy
        w = slice(int(np.searchsorted(tf, tf[-1] - length - 1e-9, side="left")), None)
        tw, xw = tf[w], xf[w]
        if nf > 0:
            fuel = fuel_fractions(np.ascontiguousarray(tf), p)  # on the burn clock, as flown
            xi = xf[:, ix_xi : ix_xi + nf]
            k = int(np.argmax(np.max(np.abs(xi[w]), axis=0)))
            amp = float(np.max(np.abs(xi[w, k])))
            # the energy envelope of mode k, sqrt(xi^2 + (xi'/omega)^2), in the window
            omega_k = _on_fuel(p.mode_omega[:, k], p.mode_fuel_nodes, fuel[w])
            env_k = np.sqrt(xi[w, k] ** 2 + (xf[w, ix_xi + nf + k] / omega_k) ** 2)
            # the whole flight's largest |xi| and sensor rotation are needed only to date
            # a failure: computed then (:class:`_FlightSeries`), the window's alone here
            series = _FlightSeries(xi, fuel, p, nf)
            amp_sensor = float(np.max(series.sensor(w)))
            freq = _dominant_frequency(tw, xi[w, k])
            growth, still_growing = _growth_rate(tw, env_k, int(c.envelope_chunks))
        else:
            amp = amp_sensor = 0.0
            j = IX_OMEGA + 1 + int(np.argmax(np.ptp(xw[:, IX_OMEGA + 1 : IX_OMEGA + 3],
                                                     axis=0)))
            freq = _dominant_frequency(tw, xw[:, j])

    if series is not None:
        # the chunks of the modal coordinates read in place (no copy of the columns)
        chunk_t, chunk_amp = _chunks_of_columns(tf, xf, 0, ix_xi, nf, c.onset_chunk_s,
                                                compiled_passes)
        slow = sustained_growth(chunk_t, chunk_amp, c)
        gimbal = _gimbal_oscillation(tf, xf, w.start, ig_rate, n_ax,
                                     float(np.min(p.act_rate_limit)), c, compiled_passes)
        # the lowest bending frequency late in the flight [Hz], where the window is
        f_bend = float(np.min(_on_fuel(p.mode_omega, p.mode_fuel_nodes, fuel[w][-1:])))
        f_bend /= 2.0 * math.pi
    else:
        chunk_t = chunk_amp = None
        slow = (math.nan, math.nan, math.nan)
        gimbal = (math.nan, math.nan)
        f_bend = math.nan

    def outcome(status: str, cause: str, onset: float, started: float | None = None
                ) -> Outcome:
        # the oscillation is measured where it started (``started``: a limit cycle that
        # preceded a runaway), the verdict dated when it fired
        at = onset if started is None else started
        f_on, a_on = (_onset_oscillation(tf, xf, ix_xi, nf, at, c) if status != "ok"
                      else (math.nan, math.nan))
        f_main = f_on if math.isfinite(f_on) else freq
        return Outcome(status, cause, float(onset), float(f_main), float(amp),
                       float(amp_sensor), rate_limited, pos_limited, float(growth),
                       float(freq), float(a_on), *map(float, slow), *map(float, gimbal),
                       free)

    onset_rate = _riding_onset(times, rate_on, rate_ends, rate_frac, c)
    onset_pos = _riding_onset(times, pos_on, pos_ends, pos_frac, c)
    # 1. hard failures of the engine (onset: when the check fired; a limit cycle that
    # preceded the runaway is named in the cause)
    if int(engine_status) != STATUS_OK or not all_finite:
        if int(engine_status) != STATUS_OK:
            cause = STATUS_CAUSES.get(int(engine_status), f"engine status {engine_status}")
            fired = float(times[-1])
        else:
            cause, fired = STATUS_CAUSES[STATUS_NONFINITE], float(times[int(np.argmin(finite))])
        if onset_rate < fired:
            cause += f" after riding the actuator rate limit from {onset_rate:.2f} s"
            return outcome("diverged", cause, fired, onset_rate)
        return outcome("diverged", cause, fired)
    # 2. riding the rate or position limit
    if not (math.isnan(onset_rate) and math.isnan(onset_pos)):
        if math.isnan(onset_pos) or (not math.isnan(onset_rate) and onset_rate <= onset_pos):
            return outcome("limit_cycle",
                           f"actuator rate limit ridden ({100 * rate_limited:.0f} % of a "
                           f"{c.window_s:g}-s window)", onset_rate)
        return outcome("limit_cycle",
                       f"gimbal position limit ridden ({100 * pos_limited:.0f} % of a "
                       f"{c.window_s:g}-s window)", onset_pos)
    if nf == 0 or series is None:
        return outcome("ok", "", math.nan)
    ref = reference_modal_amplitude
    has_ref = ref is not None and math.isfinite(ref) and ref > 0.0
    ratio = amp / ref if has_ref else math.nan
    trailing_start = float(tw[0])
    # 3. growing bending oscillation: a fitted growth over a long enough trailing window,
    # still growing at its end, and large enough to matter
    big_enough = (ratio > c.growth_min_ratio) if has_ref else (
        amp_sensor > c.growth_min_sensor_deg)
    window = float(tw[-1] - tw[0])
    if (math.isfinite(growth) and growth > c.growth_rate_per_s and big_enough
            and window >= c.growth_min_window_s * (1.0 - 1e-9)
            and growth * window > math.log(c.growth_min_factor) and still_growing):
        onset = (_onset_of_amplitude(tf, series.envelope(), c.growth_min_ratio * ref,
                                     c.onset_chunk_s, trailing_start) if has_ref
                 else trailing_start)
        text = f" ({ratio:.0f} x nominal)" if has_ref else ""
        return outcome("diverged",
                       f"bending oscillation growing at {growth:.3g} 1/s{text}", onset)
    # 3b. slow divergence: a sustained, exponential growth of the envelope over a long
    # stretch of the flight (a mode walking out of its notch with fuel), ending large
    slow_factor, slow_t0, slow_t1 = slow
    if math.isfinite(slow_factor) and slow_factor > c.slow_growth_factor:
        at_end = float(chunk_amp[np.argmin(np.abs(chunk_t - (slow_t1 - 0.5 * c.onset_chunk_s)))])
        sensor_end = float(np.max(series.sensor()[(tf >= slow_t1 - c.onset_chunk_s)
                                             & (tf <= slow_t1)]))
        large = (at_end > c.growth_min_ratio * ref) if has_ref else (
            sensor_end > c.growth_min_sensor_deg)
        # a growth that the loop's own response to a probe does not repeat is the
        # response to a growing forcing (decision #94)
        forced = not math.isnan(free) and free <= c.slow_growth_factor
        if (large or slow_factor > c.slow_unbounded_factor) and not forced:
            return outcome("diverged",
                           f"{SLOW_DIVERGENCE}: bending envelope grew {slow_factor:.3g}x over "
                           f"{slow_t0:.0f}-{slow_t1:.0f} s", slow_t0)
    # 4. sustained bending oscillation well above the nominal, or large at the sensor
    if has_ref and ratio > c.amplitude_ratio:
        onset = _onset_of_amplitude(tf, series.envelope(), c.amplitude_ratio * ref, c.onset_chunk_s,
                                    trailing_start)
        return outcome("limit_cycle",
                       f"sustained bending oscillation ({ratio:.0f} x nominal amplitude)",
                       onset)
    if amp_sensor > c.sensor_limit_deg:
        onset = _onset_of_amplitude(tf, series.sensor(), c.sensor_limit_deg, c.onset_chunk_s,
                                    trailing_start)
        return outcome("limit_cycle",
                       f"sustained bending oscillation ({amp_sensor:.2g} deg at the sensor)",
                       onset)
    # 5. a sustained oscillation of the gimbals at a bending frequency (judged with or
    # without a reference: the actuator itself is the yardstick)
    g_frac, g_hz = gimbal
    if (math.isfinite(g_frac) and g_frac > c.gimbal_oscillation_fraction
            and g_hz >= c.gimbal_bending_ratio * f_bend):
        return outcome("limit_cycle",
                       f"sustained bending oscillation in the gimbals ({100 * g_frac:.0f} % of "
                       f"the rate limit at {g_hz:.3g} Hz)", trailing_start)
    return outcome("ok", "", math.nan)


def _gimbal_oscillation(times: np.ndarray, states: np.ndarray, row0: int, ix_rate: int,
                        n_ax: int, rate_limit: float, c: OutcomeCriteria,
                        compiled: bool = False) -> tuple[float, float]:
    """Oscillation amplitude of the gimbal rate that moves most over the trailing window
    (the rows ``row0:`` of ``states``, rates from column ``ix_rate``), as a fraction of
    the rate limit [-] (median over its chunks of the detrended amplitude, so a steady
    manoeuvre does not count), and its dominant frequency [Hz]; ``compiled``: by
    :func:`flexlv.core.outputs.chunk_oscillation` (the same bits)."""
    tw = times[row0:]
    if tw.size < 8 or not rate_limit > 0.0:
        return math.nan, math.nan
    # the gimbal rate that moves most (the engines of a channel move alike): one column
    # detrended, not every engine's two (2.4 -> 0.3 ms a Falcon 9 flight), picked and
    # detrended in one compiled pass (0.3 -> 0.03 ms)
    m = _chunk_samples(tw, c.onset_chunk_s)
    if tw.shape[0] // m == 0:
        return math.nan, math.nan
    if compiled and m <= PAIRWISE_BLOCK:
        _, amp, j = chunk_oscillation(times, states, row0, ix_rate, n_ax, m, True)
    else:
        rates = states[row0:, ix_rate:ix_rate + n_ax]
        j = int(np.argmax(np.ptp(rates, axis=0)))
        _, amp = _numpy_chunks(tw, rates[:, j:j + 1], m)
    return (float(np.median(amp)) / rate_limit,
            _dominant_frequency(tw, states[row0:, ix_rate + j]))


def _growth_rate(times: np.ndarray, envelope: np.ndarray, chunks: int) -> tuple[float, bool]:
    """Least-squares slope [1/s] of the log of the chunk maxima of ``envelope`` against
    the chunk mid-times (NaN with fewer than ``chunks`` samples or a zero envelope), and
    whether it is still growing at the end (last chunk at least half the largest)."""
    if times.shape[0] < chunks:
        return math.nan, False
    # the chunks of ``np.array_split``, their maxima at once (the same maxima)
    each, extra = divmod(times.shape[0], chunks)
    bounds = np.concatenate(([0], np.cumsum([each + 1] * extra + [each] * (chunks - extra))))
    first, last = bounds[:-1], bounds[1:] - 1
    tc = 0.5 * (times[first] + times[last])
    peak = np.maximum.reduceat(envelope, first)
    if not np.all(peak > 0.0):
        return math.nan, False
    slope = float(_line_fit(tc - tc[0], np.log(peak))[0])
    return slope, bool(peak[-1] >= 0.5 * np.max(peak))


def _onset_oscillation(times: np.ndarray, states: np.ndarray, ix_xi: int, n_modes: int,
                       onset: float, c: OutcomeCriteria) -> tuple[float, float]:
    """Frequency [Hz] and peak ``|xi|`` of the oscillation that started a failure: the
    largest mode's coordinate (the pitch/yaw body rate, rigid) in the onset window
    ``[onset - onset_before_s, onset + onset_after_s]``; NaN without an onset."""
    if not math.isfinite(onset) or times.size == 0:
        return math.nan, math.nan
    w = (times >= onset - c.onset_before_s) & (times <= onset + c.onset_after_s)
    if np.count_nonzero(w) < 8:
        return math.nan, math.nan
    if n_modes > 0:
        xi = states[w, ix_xi:ix_xi + n_modes]
        k = int(np.argmax(np.max(np.abs(xi), axis=0)))
        return _dominant_frequency(times[w], xi[:, k]), float(np.max(np.abs(xi[:, k])))
    rates = states[w, IX_OMEGA + 1:IX_OMEGA + 3]
    j = int(np.argmax(np.ptp(rates, axis=0)))
    return _dominant_frequency(times[w], rates[:, j]), 0.0


def oscillation_chunks(times: np.ndarray, xi: np.ndarray, chunk_s: float,
                       compiled: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The oscillating part of the bending, chunk by chunk: in each ``chunk_s`` chunk the
    largest ``|xi_k - (a_k + b_k t)|`` over the modes (each coordinate detrended by its
    own least-squares line), so that the quasi-static deflection, which follows the
    dynamic pressure and the thrust over tens of seconds, is not taken for growth.

    Parameters
    ----------
    times : ndarray (n,)
        Sample times [s], evenly spaced.
    xi : ndarray (n, n_modes)
        Modal coordinates [m kg^0.5].
    chunk_s : float
        Chunk length [s].
    compiled : bool, optional
        By :func:`flexlv.core.outputs.chunk_oscillation` (compiled on first use) instead
        of numpy (default); the same bits.

    Returns
    -------
    t_mid, amplitude : ndarray (n_chunks,)
        Chunk mid-times [s] and oscillation amplitudes [m kg^0.5] (full chunks only).
    """
    xi = np.ascontiguousarray(xi, dtype=float)  # a copy only of a strided view
    return _chunks_of_columns(np.ascontiguousarray(times, dtype=float), xi, 0, 0,
                              xi.shape[1], chunk_s, compiled)


def _chunk_samples(times: np.ndarray, chunk_s: float) -> int:
    """Samples per chunk of :func:`oscillation_chunks` (at least 4; the whole record if
    the times do not advance)."""
    n = times.shape[0]
    dt = (times[-1] - times[0]) / max(n - 1, 1)
    return max(4, int(round(chunk_s / dt))) if dt > 0.0 else n


def _chunks_of_columns(times: np.ndarray, x: np.ndarray, row0: int, col0: int, n_cols: int,
                       chunk_s: float, compiled: bool) -> tuple[np.ndarray, np.ndarray]:
    """:func:`oscillation_chunks` of the columns ``col0 .. col0 + n_cols - 1`` of ``x``
    (C-contiguous) from row ``row0``, read in place: the compiled
    :func:`flexlv.core.outputs.chunk_oscillation`, numpy's arithmetic to the bit (the
    numpy form: tests/flight/test_verdict_passes.py); ``compiled`` False: numpy's form."""
    tt = times[row0:]
    m = _chunk_samples(tt, chunk_s)
    if tt.shape[0] // m == 0:
        return np.zeros(0), np.zeros(0)
    if not compiled or m > PAIRWISE_BLOCK:
        return _numpy_chunks(tt, x[row0:, col0:col0 + n_cols], m)
    t_mid, amp, _ = chunk_oscillation(times, x, row0, col0, n_cols, m, False)
    return t_mid, amp


def _numpy_chunks(times: np.ndarray, xi: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The chunks of :func:`oscillation_chunks` in numpy, ``m`` samples each (at least
    one chunk): the form without ``compiled`` (a single flight's), and of chunks longer
    than the compiled pass takes."""
    k = times.shape[0] // m
    tt = times[: k * m].reshape(k, m)
    s = (np.arange(m) - 0.5 * (m - 1))[None, :]  # centred sample index
    amp = np.zeros(k)
    for j in range(xi.shape[1]):
        y = xi[: k * m, j].reshape(k, m)
        ym = y.mean(axis=1, keepdims=True)
        slope = ((y - ym) * s).sum(axis=1, keepdims=True) / (s * s).sum()
        amp = np.maximum(amp, np.max(np.abs(y - ym - slope * s), axis=1))
    return tt.mean(axis=1), amp


def sustained_growth(t_mid: np.ndarray, amp: np.ndarray, c: OutcomeCriteria
                 ) -> tuple[float, float, float]:
    """The largest sustained growth of the bending oscillation over the flight: over
    every stretch of at least ``slow_min_window_s`` of the chunk amplitudes
    (:func:`oscillation_chunks`; stretch ends on a 5-s grid), the log-linear
    least-squares fit, kept where it explains ``slow_min_r2`` of their variance; returns
    ``(exp(slope T), t_start, t_end)`` of the largest, ``(1, nan, nan)`` if none grows,
    NaN for a flight too short to judge.

    The integrated counterpart of the trailing-window growth rate (as the screen's
    ``max integral ln rho``): a mode that grows 6.5x over 70 s at 0.02-0.13 1/s stays
    below the instantaneous 0.1 1/s criterion and is caught here; a gust or an engine-out
    transient (a step in the amplitude, then decay) is not exponential and fails the fit.

    Parameters
    ----------
    t_mid : ndarray (n,)
        Chunk mid-times [s], evenly spaced.
    amp : ndarray (n,)
        Chunk oscillation amplitudes (any unit; only their ratios matter).
    c : OutcomeCriteria
        ``slow_min_window_s`` and ``slow_min_r2``.
    """
    n = t_mid.shape[0]
    step = float(t_mid[1] - t_mid[0]) if n > 1 else 0.0
    if n < 2 or t_mid[-1] - t_mid[0] + step < c.slow_min_window_s or not np.all(amp > 0.0):
        return math.nan, math.nan, math.nan
    y = np.log(amp)
    min_len = int(math.ceil(c.slow_min_window_s / step))
    stride = max(1, int(round(5.0 / step)))
    # prefix sums: every stretch's least-squares slope and R^2 in O(1)
    S1 = np.concatenate(([0.0], np.cumsum(t_mid)))
    S2 = np.concatenate(([0.0], np.cumsum(t_mid * t_mid)))
    Sy = np.concatenate(([0.0], np.cumsum(y)))
    Syy = np.concatenate(([0.0], np.cumsum(y * y)))
    Sty = np.concatenate(([0.0], np.cumsum(t_mid * y)))
    # every stretch at once, in the order a loop over the starts a (and, within a start,
    # over the ends b, the record's end last) would take them: the same arithmetic on
    # each stretch as that loop's, so the same bits, and the first largest growth kept
    # as it kept it (6 -> 1 ms a flight; tests/flight/test_outcome.py compares the two)
    starts = np.arange(0, n - min_len + 1, stride)
    ends = starts[:, None] + min_len + stride * np.arange((n - min_len) // stride + 1)
    on_grid = ends <= n
    last = starts + min_len + stride * ((n - min_len - starts) // stride)
    ends = np.concatenate((ends, np.full((starts.size, 1), n)), axis=1)
    keep = np.concatenate((on_grid, (last != n)[:, None]), axis=1)
    a = np.broadcast_to(starts[:, None], ends.shape)[keep]
    b = ends[keep]
    m = (b - a).astype(float)
    st, stt = S1[b] - S1[a], S2[b] - S2[a]
    sy, syy, sty = Sy[b] - Sy[a], Syy[b] - Syy[a], Sty[b] - Sty[a]
    vt = stt - st * st / m
    vy = syy - sy * sy / m
    cov = sty - st * sy / m
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = cov / vt
        r2 = np.where(vy > 0.0, cov * cov / (vt * vy), 0.0)
    factor = np.exp(slope * (t_mid[b - 1] - t_mid[a] + step))
    good = (slope > 0.0) & (r2 >= c.slow_min_r2)
    best = (1.0, math.nan, math.nan)
    if np.any(good):
        i = int(np.argmax(np.where(good, factor, 0.0)))
        if factor[i] > best[0]:
            best = (float(factor[i]), int(a[i]), int(b[i]))
    if not math.isfinite(best[1]) and best[0] == 1.0:
        return best
    factor, a, b = best
    # the growth starts where the oscillation was last at its lowest (within 20 %): a
    # stretch that begins on a plateau fits as well, and says nothing of when it began
    low = amp[a:b]
    start = a + int(np.nonzero(low <= 1.2 * np.min(low))[0][-1])
    if b - start >= 3:  # the growth of the trimmed stretch, fitted again
        slope = float(_line_fit(t_mid[start:b], y[start:b])[0])
        factor = math.exp(slope * (t_mid[b - 1] - t_mid[start] + step))
    return factor, float(t_mid[start] - 0.5 * step), float(t_mid[b - 1] + 0.5 * step)
