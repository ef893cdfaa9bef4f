"""Linear screen of a dispersion campaign: every case's flight loop, closed around the
frozen-time linear models along the nominal trajectory, judged at every time, vectorised.

Case ``i`` of a screen is run ``i`` of the nonlinear campaign with the same spec (the
same per-run random stream, :func:`flexlv.campaigns.factors.draw_factors`), so a screened
case is confirmed by flying exactly that run (:func:`confirm`).

Dispersions carried (exactly, as rescalings of the nominal models, as in
:mod:`flexlv.campaigns.linear_robustness`): modal frequencies and mode shapes, modal damping
(the ``-2 zeta omega`` entry), the TVC servo's natural frequency and damping (its two
rows). The other dispersions change the trajectory or the aerodynamic derivatives and
need a re-linearisation per case: a screen refuses them (fly them with ``flexlv
montecarlo``).

Stability test (decision "The linear screen"): the eigenvalues of the discrete closed-loop
matrix (``numpy.linalg.eigvals``, batched; the zero-order hold by the batched matrix
exponential) at each linearisation time. The verdict is the one the nonlinear judge
(:func:`flexlv.flight.outcome.classify_flight`) would give a linear oscillation: a case
*fails* when the largest growth of its loop over any stretch of the flight,
``max_{t1<t2} integral_{t1}^{t2} ln(rho(t)) / T_s dt`` (``rho``: spectral radius,
``T_s``: the flight computer's period), reaches ``ln(amplitude_ratio)``: the amplitude
ratio at which the judge calls a sustained oscillation a limit cycle (10), divided by
the level an unstable mode starts from (:data:`SEED_LEVEL`). A case with ``rho >= 1``
only in the last seconds of the burn, where an oscillation has no time to grow, is
therefore not a failure, as in flight (decision #29).

Time grid: every case is first judged on a coarse sub-grid of the linearisation times
(``coarse_step_s``); every case with any ``rho >= 1`` there, or a coarse growth above
``refine_fraction`` of the limit, is judged again on a medium grid (every
``refine_step_s``), and on every linearisation time when its medium growth lies within a
band about the limit that the pilot sets (twice the medium grid's largest error on the
pilot's cases); a refined case's verdict and growth are those of the finest grid it was
judged on (decision #87: the refinement's cost then follows the cases at the verdict's
boundary, not those merely near a root modulus of 1).

Batches (decision #87): the cases are judged in batches of :data:`BATCH_MATRICES`
closed-loop matrices on ``threads`` threads (compiled kernels of
:mod:`flexlv.core.eigen`, which release the interpreter lock), each matrix's exponential
and spectral radius from its own entries alone, so that the verdicts are bit for bit
those of any other batch size or thread count; the per-case outputs are compact
(:class:`ScreenResult`), so a screen's memory is its batches' plus about 50 bytes a case.

Why one long module: the screen's stages (pilot, coarse grid, medium grid, every time),
its batches and its result share one definition of a case's verdict and the pilot's
state; the threshold and the confirmation are the screen run again or flown, and split
apart they would import each other's private pieces. A split of the batch machinery into
its own module is the next step when the file grows again.
"""

from __future__ import annotations

import concurrent.futures
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from flexlv.campaigns.dispersed_loops import (
    CARRIED,
    ScreenInputError,
    case_scales,
    loop_radii,
    sub_stack,
)
from flexlv.campaigns.execution import execute
from flexlv.campaigns.factors import corner_factors, dispersion_factors
from flexlv.campaigns.runs import (
    campaign_setup_of,
    campaign_vehicle,
    dispersed_outcome,
    fly_dispersed,
    register_vehicle,
    warm_up,
)
from flexlv.campaigns.spec import CampaignSpec, paper_dispersions
from flexlv.control.batched_loops import (
    closed_loop_eigenvalues,
    mode_numbers_from_planes,
    stack_loops,
)
from flexlv.control.loops import flight_loop_elements, pitch_gain_table
from flexlv.control.stability import (
    NEUTRAL_GROWTH_RATE_PER_S,
    frozen_time_stability,
    growth_rates,
    is_growing,
)
from flexlv.flight.outcome import OutcomeCriteria
from flexlv.linear.linearize import linearize_trajectory
from flexlv.model.prepared import Vehicle, as_vehicle
from flexlv.validation import checked_arguments

if TYPE_CHECKING:
    from pathlib import Path

    from flexlv.linear.linearize import TrajectoryLinearization
    from flexlv.model.filters import BendingFilter
    from flexlv.model.vehicle import VehicleFile

__all__ = [
    "CARRIED",
    "SEED_LEVEL",
    "ScreenInputError",
    "ScreenResult",
    "confirm",
    "corner_count",
    "draw_cases",
    "fly_case",
    "growth_exponent",
    "run_screen",
    "screen_setup",
    "screen_threshold",
    "usable_cores",
]

#: Second word of the seed sequence of a screen's random stream ("screen" in ASCII).
SCREEN_STREAM = 0x73637265

#: Level [-] at which an unstable closed-loop mode starts, relative to the nominal flight's
#: trailing bending amplitude (the judge's reference): the nominal oscillation is mostly
#: the forced response at other frequencies. With it a case fails at an amplification of
#: ``OutcomeCriteria.amplitude_ratio / SEED_LEVEL`` = 100, inside the bracket both of
#: Falcon 9's nonlinear thresholds allow (decision "The linear screen").
SEED_LEVEL = 0.1

def usable_cores() -> int:
    """The cores this process may use."""
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
               else (os.cpu_count() or 1))


def _growing(rho: np.ndarray, sample_time_s: float) -> np.ndarray:
    """Which spectral radii are an instability (the one decision of
    :func:`flexlv.control.stability.is_growing`, on ``ln(rho) / T_s``)."""
    return np.asarray(is_growing(growth_rates(rho, sample_time_s)))


def growth_exponent(times_s: np.ndarray, rho: np.ndarray, sample_time_s: float,
                    start_level: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Largest growth of the loop over any stretch of the flight, from the level the
    oscillation has where the stretch starts (maximum-subarray of the growth rate
    integrated in time, trapezoidal rule).

    Equation: ``a = max_{t1 <= t2} [ln(E(t1)) + integral_{t1}^{t2} sigma(t) dt]`` with the
    frozen-time growth rate ``sigma = ln(rho) / T_s`` [1/s] and ``ln(E(t1))`` the log
    level at the start (``start_level``; 0 without: the pure growth exponent).
    ``exp(integral sigma)`` bounds the amplification of any mode of the loop over the
    stretch (``rho`` is the largest modulus: a slower-decaying root than the growing
    mode's own in a stable stretch makes the bound conservative).

    Parameters
    ----------
    times_s : ndarray (T,)
        Linearisation times [s], increasing.
    rho : ndarray (..., T)
        Spectral radius of the discrete closed loop at each time [-].
    sample_time_s : float
        Flight-computer period T_s [s].
    start_level : ndarray (T,), optional
        ``ln(E(t))`` [-]: log of the oscillation's level at each time relative to the
        reference the verdict compares with (default 0).

    Returns
    -------
    a, t_start, t_end : ndarray (...)
        Exponent [-] and the stretch [s].
    """
    t = np.asarray(times_s, float)
    a, i0, j = _growth_indices(t, rho, sample_time_s, start_level)
    return a, t[i0], t[j]


def _growth_indices(t: np.ndarray, rho: np.ndarray, sample_time_s: float,
                    start_level: np.ndarray | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`growth_exponent` with the stretch as indices into ``t``."""
    sigma = np.log(np.asarray(rho, float)) / float(sample_time_s)
    # a neutral root (a drift, an integrator: flexlv.control.stability) neither grows nor
    # decays: its rounding either side of |z| = 1 is not integrated
    sigma = np.where(np.abs(sigma) <= NEUTRAL_GROWTH_RATE_PER_S, 0.0, sigma)
    b = np.zeros(t.size) if start_level is None else np.asarray(start_level, float)
    if t.size == 1:
        a = np.broadcast_to(b[0], sigma.shape[:-1]).astype(float)
        return a, np.zeros(a.shape, int), np.zeros(a.shape, int)
    seg = 0.5 * (sigma[..., 1:] + sigma[..., :-1]) * np.diff(t)
    S = np.concatenate([np.zeros((*seg.shape[:-1], 1)), np.cumsum(seg, axis=-1)], axis=-1)
    entry = S - b  # a = S(t2) - min_{t1 <= t2} (S(t1) - b(t1))
    run_min = np.minimum.accumulate(entry, axis=-1)
    gain = S - run_min
    j = np.argmax(gain, axis=-1)
    a = np.take_along_axis(gain, j[..., None], axis=-1)[..., 0]
    emin = np.take_along_axis(run_min, j[..., None], axis=-1)
    idx = np.arange(S.shape[-1])
    i0 = np.argmax((idx <= j[..., None]) & (entry == emin), axis=-1)
    return a, i0, j


# ------------------------------------------------------------------------------------------
# Cases
# ------------------------------------------------------------------------------------------


def draw_cases(spec, n_modes_per_plane: int, n_engines: int) -> tuple[list[str], np.ndarray]:
    """Factor values of a screen's cases, as a matrix, drawn at once.

    The corners of the "uniform, corners" factors come first (case ``i < 2^m``: bit j of
    ``i`` picks the sign of factor j, as in a campaign); the other values come from one
    stream, ``default_rng(SeedSequence([seed, SCREEN_STREAM]))``, in one call per
    dispersion (a campaign's per-run streams cost about 40 us a run to set up, 4 s for
    100,000 cases). Case ``i`` is therefore not run ``i`` of the campaign beyond the
    corners; :func:`confirm` flies the screen's own factor values.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (``spec.runs`` cases).
    n_modes_per_plane : int
        Bending modes per lateral plane.
    n_engines : int
        Gimballed engines.

    Returns
    -------
    columns : list of str
        Factor columns (:func:`flexlv.campaigns.factors.factor_columns`).
    values : ndarray (cases, columns)
        Relative (scale) or unit-of-the-name (offset) factor values.
    """
    n = int(spec.runs)
    rng = np.random.default_rng(np.random.SeedSequence([int(spec.seed), SCREEN_STREAM]))
    factors = [(d, f) for d in spec.dispersions
               for f in dispersion_factors(d, n_modes_per_plane, n_engines)]
    columns = [f.column for _, f in factors]
    out = np.empty((n, len(factors)))
    for j, (d, _) in enumerate(factors):
        if d.distribution == "uniform":
            out[:, j] = rng.uniform(-d.half_width, d.half_width, n)
        elif d.distribution == "normal":
            out[:, j] = rng.normal(d.mean, d.sigma, n)
        else:
            vals = np.asarray(d.values, float)
            out[:, j] = vals[np.arange(n) % vals.size]
    corner = corner_factors(spec, n_modes_per_plane, n_engines)
    if corner:
        m = min(n, 2 ** len(corner))
        i = np.arange(m)
        for j, f in enumerate(corner):
            p = columns.index(f.column)
            hw = next(d.half_width for d, g in factors if g == f)
            out[:m, p] = np.where((i >> j) & 1, hw, -hw)
    return columns, out


def corner_count(spec, n_modes_per_plane: int, n_engines: int) -> int:
    """Number of corner cases at the start of a screen (``2^m``, at most ``runs``).

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    n_modes_per_plane : int
        Bending modes per lateral plane.
    n_engines : int
        Gimballed engines.
    """
    m = len(corner_factors(spec, n_modes_per_plane, n_engines))
    return min(int(spec.runs), 2 ** m) if m else 0


# ------------------------------------------------------------------------------------------
# Batched spectral radius
# ------------------------------------------------------------------------------------------


#: Closed-loop matrices per batch: a batch's memory (about 40 MB with its temporaries) is
#: fixed whatever the number of cases; each case of a batch is judged from its own matrices
#: alone (:func:`flexlv.control.batched_loops.expm_each`, ``spectral_radius``), so the
#: verdicts do not depend on the batch size or on the threads.
BATCH_MATRICES = 8192


@dataclass(frozen=True)
class _Loop:
    """What a batch of cases needs: the channel's loops, the cases' scales, the servo."""

    st: object
    scales: Callable  # rows -> case_scales of those cases (made per batch: memory)
    wn: float
    zeta_a: float
    servo: bool
    dt: float


def _rho(loop: _Loop, st, rows: np.ndarray) -> np.ndarray:  # noqa: ANN001
    """Spectral radius (rows, T) of the closed loop of the cases ``rows`` on the loops
    ``st`` (one compiled pass per matrix: :func:`loop_radii`)."""
    sc = loop.scales(rows)
    return loop_radii(st, sc, np.arange(rows.size), loop.wn, loop.zeta_a, loop.servo)


def _batches(rows: np.ndarray, times: int) -> list[np.ndarray]:
    """``rows`` in batches of at most :data:`BATCH_MATRICES` matrices."""
    per = max(1, BATCH_MATRICES // max(int(times), 1))
    return [rows[i:i + per] for i in range(0, rows.size, per)]


def _run_batches(fn: Callable, batches, threads: int):  # noqa: ANN202
    """``fn`` of each batch, in order, on ``threads`` threads (the compiled kernels and the
    batched numpy calls release the interpreter lock)."""
    if threads <= 1:
        yield from map(fn, batches)
        return
    with concurrent.futures.ThreadPoolExecutor(threads) as ex:
        # a bounded window of batches in flight: memory stays that of 2 x threads batches
        pending: list = []
        for b in batches:
            pending.append(ex.submit(fn, b))
            if len(pending) >= 2 * threads:
                yield pending.pop(0).result()
        for f in pending:
            yield f.result()


def _rho_cases(loop: _Loop, st, rows: np.ndarray, threads: int) -> np.ndarray:  # noqa: ANN001
    """:func:`_rho` in batches (for the pilot and the checks: small sets of cases)."""
    T = st.A.shape[0]
    parts = list(_run_batches(lambda c: _rho(loop, st, c), _batches(rows, T), threads))
    return np.concatenate(parts) if parts else np.empty((0, T))


@dataclass
class _Verdicts:
    """The per-case outputs of a screen, compact: verdict and refinement flags (bool), growth
    (float32: 7 digits, the verdict itself is decided in float64 before it is stored),
    largest root modulus (float64: its distance to 1, 1e-7 for a drift, needs the digits),
    the times as indices into the linearisation times (exact)."""

    stable: np.ndarray
    growth: np.ndarray
    max_abs_z: np.ndarray
    critical: np.ndarray
    start: np.ndarray
    end: np.ndarray
    refined: np.ndarray
    unresolved: np.ndarray

    @classmethod
    def empty(cls, n: int, T: int) -> _Verdicts:
        it = np.int16 if T < 2**15 else np.int32
        return cls(stable=np.zeros(n, bool), growth=np.zeros(n, np.float32),
                   max_abs_z=np.zeros(n), critical=np.full(n, T - 1, it),
                   start=np.zeros(n, it), end=np.zeros(n, it), refined=np.zeros(n, bool),
                   unresolved=np.zeros(n, bool))


def _judge(loop: _Loop, st, times: np.ndarray, idx: np.ndarray, rows: np.ndarray,  # noqa: ANN001
           limit: float) -> tuple:
    """The cases ``rows`` judged on the linearisation times ``idx``: rows, growth (float64),
    verdict, largest modulus, and the times (indices into all times) of that modulus and
    of the stretch of largest growth."""
    rho = _rho(loop, sub_stack(st, idx), rows)
    g, i0, i1 = _growth_indices(times[idx], rho, loop.dt)
    k = np.argmax(rho, axis=1)
    return rows, g, g < limit, rho[np.arange(rows.size), k], idx[k], idx[i0], idx[i1]


def _store(out: _Verdicts, res: tuple) -> np.ndarray:
    """Write a batch's :func:`_judge` into ``out``; returns its growth (float64)."""
    rows, g, ok, z, k, a, b = res
    out.stable[rows] = ok
    out.growth[rows] = g
    out.max_abs_z[rows] = z
    out.critical[rows] = k
    out.start[rows] = a
    out.end[rows] = b
    return g


# ------------------------------------------------------------------------------------------
# Result
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScreenResult:
    """A linear screen (immutable).

    Attributes
    ----------
    spec : CampaignSpec
        The campaign screened (case i is its run i).
    columns : tuple of str
        Factor columns.
    factors : ndarray (cases, columns)
        Factor values.
    stable : ndarray of bool (cases,)
        Verdict: the loop's growth stays below ``ln(amplitude_ratio)`` (decided on the
        float64 growth).
    growth : ndarray of float32 (cases,)
        Growth exponent g [-] (:func:`growth_exponent`; 7 digits).
    max_abs_z : ndarray (cases,)
        Largest closed-loop root modulus over the times judged [-].
    critical_index, growth_start_index, growth_end_index : ndarray of int16 (cases,)
        Index into ``times_s`` of that largest modulus and of the stretch of largest
        growth (``critical_time_s``, ``growth_start_s``, ``growth_end_s``: the times [s]).
    refined : ndarray of bool (cases,)
        Judged on every linearisation time (the pilot and the refined cases; else on the
        coarse or the medium grid).
    unresolved : ndarray of bool (cases,)
        Sent to every time by the refinement but left on the medium (or coarse) grid by
        its budget (``full_grid_budget``): the verdict is that grid's, within the band of
        the limit the pilot sets (``grid_check["medium"]["band"]``); the screen does not
        resolve these cases, it names them.
    channel : str
        Channel of the bulk screen ("pitch"); ``channel_check`` compares the other.
    amplitude_ratio : float
        Amplification that fails a case [-].
    times_s : ndarray
        Linearisation times [s].
    coarse_times_s : ndarray
        The coarse sub-grid [s].
    wall_time_s : float
        Screen time [s] (linearisation included when made here).
    timings : dict
        Wall time of each stage [s].
    channel_check : dict or None
        The other channel on the refined cases: ``cases``, ``max_abs_z_difference``,
        ``verdict_differences``.
    grid_check : dict or None
        The coarse rule checked on the pilot's random cases (judged on every time):
        ``cases``, ``failing``, ``missed`` (failing but not refined by the rule),
        ``refined``; None without a coarse grid.
    bending_filter : str
        Filter name.
    nominal_stability : dict
        The nominal loop at every linearisation time
        (:func:`flexlv.control.stability.frozen_time_stability`: ``unstable_times_s``,
        ``neutral_times_s``, ``neutral``, ``max_growth_rate_per_s``).
    """

    spec: object = field(repr=False)
    columns: tuple
    factors: np.ndarray = field(repr=False)
    stable: np.ndarray = field(repr=False)
    growth: np.ndarray = field(repr=False)
    max_abs_z: np.ndarray = field(repr=False)
    critical_index: np.ndarray = field(repr=False)
    growth_start_index: np.ndarray = field(repr=False)
    growth_end_index: np.ndarray = field(repr=False)
    refined: np.ndarray = field(repr=False)
    channel: str
    amplitude_ratio: float
    times_s: np.ndarray = field(repr=False)
    coarse_times_s: np.ndarray = field(repr=False)
    wall_time_s: float
    timings: dict
    channel_check: dict | None
    grid_check: dict | None
    bending_filter: str
    nominal_stability: dict = field(default_factory=dict, repr=False)
    unresolved: np.ndarray | None = field(default=None, repr=False)

    @property
    def cases(self) -> int:
        """Number of cases."""
        return int(self.stable.size)

    @property
    def critical_time_s(self) -> np.ndarray:
        """Time [s] of each case's largest root modulus."""
        return self.times_s[self.critical_index]

    @property
    def growth_start_s(self) -> np.ndarray:
        """Start [s] of each case's stretch of largest growth."""
        return self.times_s[self.growth_start_index]

    @property
    def growth_end_s(self) -> np.ndarray:
        """End [s] of each case's stretch of largest growth."""
        return self.times_s[self.growth_end_index]

    @property
    def margin(self) -> np.ndarray:
        """``ln(amplitude_ratio) - growth`` [-]: > 0 stable; near 0 at the boundary."""
        return math.log(self.amplitude_ratio) - self.growth

    def to_pandas(self, rows: slice | None = None):  # noqa: ANN201
        """One row per case: index, factors, status ("ok"/"unstable"), growth,
        amplification, max_abs_z, critical_time_s, the growth stretch, refined.

        Parameters
        ----------
        rows : slice, optional
            The cases (default all; a file of a million cases is written a slice at a time).
        """
        import pandas as pd

        r = slice(None) if rows is None else rows
        g = self.growth[r].astype(float)
        d = {"index": np.arange(self.cases)[r]}
        for j, c in enumerate(self.columns):
            d[c] = self.factors[r, j]
        d["status"] = pd.Categorical.from_codes((~self.stable[r]).astype(np.int8),
                                                ["ok", "unstable"])
        d["growth"] = g
        d["amplification"] = np.exp(np.minimum(g, 700.0))
        d["margin"] = math.log(self.amplitude_ratio) - g
        d["max_abs_z"] = self.max_abs_z[r]
        d["critical_time_s"] = self.times_s[self.critical_index[r]]
        d["growth_start_s"] = self.times_s[self.growth_start_index[r]]
        d["growth_end_s"] = self.times_s[self.growth_end_index[r]]
        d["refined"] = self.refined[r]
        d["unresolved"] = (np.zeros(self.cases, bool) if self.unresolved is None
                           else self.unresolved)[r]
        return pd.DataFrame(d)

    def boundary_cases(self, n: int) -> np.ndarray:
        """Indices of the ``n`` cases nearest the stability boundary (smallest
        ``|margin|``).

        Parameters
        ----------
        n : int
            Number of cases.
        """
        n = min(int(n), self.cases)
        return np.argsort(np.abs(self.margin), kind="stable")[:n]


# ------------------------------------------------------------------------------------------
# Screen
# ------------------------------------------------------------------------------------------


def screen_setup(vehicle, bending_filter, linearization):  # noqa: ANN001, ANN201
    """The prepared vehicle, its filter, the linear models, the loop's elements, the
    linearisation times [s] and the gains at each (what a screen judges on).

    Parameters
    ----------
    vehicle : Vehicle, VehicleFile, str or Path
        The vehicle (with bending modes).
    bending_filter : BendingFilter or str
        The filter.
    linearization : TrajectoryLinearization or None
        Models along the nominal trajectory (None: linearised here, every second).
    """
    v = as_vehicle(vehicle)
    if v.modes is None:
        raise ScreenInputError(f"{v.name}: the linear screen needs bending modes")
    bf = v.filter(bending_filter)
    lin = linearization if linearization is not None else linearize_trajectory(v)
    el = flight_loop_elements(v.file)
    times = np.asarray(lin.times, float)
    gains = pitch_gain_table(v.file, bf, times)
    return v, bf, lin, el, times, gains


@checked_arguments(minimum={"pilot_cases": 0, "threads": 1, "refine_step_s": 0.0,
                            "medium_band_fraction": 0.0, "full_grid_budget": 0.0,
                            "full_grid_cases": 0})
def run_screen(spec: CampaignSpec, *, linearization: TrajectoryLinearization | None = None,
               coarse_step_s: float = 80.0, pilot_cases: int = 256, refine_fraction: float = 0.25,
               refine_step_s: float = 10.0, medium_band_fraction: float = 0.1,
               full_grid_budget: float = 3.0, full_grid_cases: int = 1024,
               amplitude_ratio: float | None = None, threads: int | None = None,
               channel: str = "pitch", on_stage: Callable[[str], None] | None = None
               ) -> ScreenResult:
    """Screen every case of a campaign on the linear flight loop along the trajectory.

    Stages: (1) a *pilot* (the corners of the box and ``pilot_cases`` random cases) is
    judged on every linearisation time; (2) the *coarse grid* is every ``coarse_step_s``
    (with the last time) plus the two times of the pilot's largest root modulus (a
    quarter step apart at least); every
    other case is judged there; (3) a case with a root on or outside the unit circle on
    the coarse grid, or a coarse growth above ``refine_fraction`` of the limit, is judged
    again on a *medium grid* (every ``refine_step_s`` and the coarse times), and on every
    time when its medium growth lies within a band about the limit (twice the medium
    grid's largest error on the pilot, ``medium_band_fraction`` of the limit at least);
    (4) the cases sent to every time are judged there nearest the limit first, within a
    *budget*: ``full_grid_budget`` times the coarse pass's matrices, ``full_grid_cases``
    cases at least; those beyond it keep the medium grid's verdict and are reported
    (``unresolved``), so that the cost stays bounded however many cases sit near the
    boundary. Cases are judged in batches of a fixed number of matrices on ``threads`` threads, each
    case from its own matrices: the verdicts do not depend on the batch or the threads.
    The pilot's random cases check the coarse rule:
    ``grid_check["missed"]`` counts those failing on the full grid that the coarse rule
    would not have refined.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (its vehicle, filter, seed, runs and dispersions; only
        :data:`CARRIED` dispersions).
    linearization : TrajectoryLinearization, optional
        Models along the nominal trajectory (default: linearised here, every second).
    coarse_step_s : float
        Spacing of the regular part of the coarse grid [s]; 0 judges every case on every
        time.
    pilot_cases : int
        Random cases of the pilot (besides the corners).
    refine_fraction : float
        Coarse growth, as a fraction of ``ln(amplitude_ratio)``, above which a case is
        refined [-].
    refine_step_s : float
        Spacing of the medium grid a refined case is judged on first [s] (with the coarse
        times); 0, or a medium grid of more than half the times, judges it on every time
        at once.
    medium_band_fraction : float
        Smallest half-width of the band about the limit, as a fraction of
        ``ln(amplitude_ratio)``, inside which a case's medium-grid growth sends it to
        every time [-]; the band is at least twice the medium grid's largest error on
        the pilot.
    full_grid_budget : float
        Matrices the refinement may judge on every time, as a multiple of the coarse
        pass's [-] (the cases nearest the limit first).
    full_grid_cases : int
        Cases the refinement may always judge on every time, whatever the budget.
    amplitude_ratio : float, optional
        Amplification that fails a case [-] (default: the nonlinear judge's
        ``OutcomeCriteria.amplitude_ratio`` over :data:`SEED_LEVEL`, 10 / 0.1 = 100).
    threads : int, optional
        Threads of the batched eigenvalue calls (default: the cores this process may use).
    channel : str
        Channel of the bulk screen ("pitch" or "yaw"); the other one is checked on the
        cases nearest the boundary.
    on_stage : callable, optional
        Called with the name of each stage as it starts (progress).

    Returns
    -------
    ScreenResult
    """
    start = time.perf_counter()
    timings: dict[str, float] = {}

    def stage(name: str) -> None:
        timings[name] = time.perf_counter()
        if on_stage:
            on_stage(name)

    stage("linearize")
    v = campaign_vehicle(spec)
    v, bf, lin, el, times, gains = screen_setup(v, spec.bending_filter, linearization)
    if not el.discrete:
        raise ScreenInputError("the linear screen closes the discrete flight loop")
    if channel not in ("pitch", "yaw"):
        raise ScreenInputError(f"channel {channel!r}: pitch or yaw")
    ratio = (OutcomeCriteria().amplitude_ratio / SEED_LEVEL if amplitude_ratio is None
             else float(amplitude_ratio))
    limit = math.log(ratio)
    threads = threads or usable_cores()
    numbers = mode_numbers_from_planes(lin.planes)
    n_pp = max(numbers, default=0)
    n_eng = int(v.params.engine_lambda.shape[0])
    stage("draw")
    columns, values = draw_cases(spec, n_pp, n_eng)
    # the scales of a batch's cases are made with the batch (a million cases' scales
    # would be 90 MB); whether the campaign disperses the damping or the servo is decided
    # once, from every case, so that every batch's matrices are made alike
    flags = {"zeta_dispersed": False, "actuator_dispersed": False}
    for i in range(0, values.shape[0], 65536):
        part = case_scales(spec, columns, values[i:i + 65536], numbers, n_pp, n_eng)
        for key in flags:
            flags[key] |= part[key]

    def scales(rows: np.ndarray) -> dict:
        return case_scales(spec, columns, values[rows], numbers, n_pp, n_eng) | flags

    st = stack_loops(getattr(lin, channel), el, gains, bf)
    servo = bool(el.actuator_wn_rad_s)
    if servo and getattr(lin.pitch[0], "E", None) is not None and flags["actuator_dispersed"]:
        raise ScreenInputError("actuator dispersions with tail-wags-dog coupling are not "
                               "carried by the linear screen")
    dt = float(el.sample_time_s)
    loop = _Loop(st=st, scales=scales, wn=float(el.actuator_wn_rad_s or 0.0),
                 zeta_a=float(el.actuator_zeta or 0.0), servo=servo, dt=dt)
    n = values.shape[0]
    T = times.size
    out = _Verdicts.empty(n, T)
    every = np.arange(T)

    def judge(rows: np.ndarray, idx: np.ndarray) -> tuple:
        return _judge(loop, st, times, idx, rows, limit)

    def judge_all(row_batches, idx: np.ndarray, then=None) -> None:  # noqa: ANN001
        for res in _run_batches(lambda r: judge(r, idx), row_batches, threads):
            g = _store(out, res)
            if then is not None:
                then(res[0], g)

    stage("pilot")
    n_corner = corner_count(spec, n_pp, n_eng)
    coarse = coarse_step_s > 0.0 and T > 1
    medium_check = None
    if coarse:
        rng = np.random.default_rng(np.random.SeedSequence([int(spec.seed), SCREEN_STREAM, 1]))
        rest = np.arange(n_corner, n)
        rand = np.sort(rng.choice(rest, size=min(int(pilot_cases), rest.size), replace=False))
        pilot = np.r_[np.arange(n_corner), rand].astype(int)
        rho_p = _rho_cases(loop, st, pilot, threads)
        g_p, i0, i1 = _growth_indices(times, rho_p, dt)
        k = np.argmax(rho_p, axis=1)
        _store(out, (pilot, g_p, g_p < limit, rho_p[np.arange(pilot.size), k], k, i0, i1))
        out.refined[pilot] = True
        step = max(1, int(round(coarse_step_s / max(float(np.median(np.diff(times))), 1e-9))))
        regular = np.arange(T - 1, -1, -step)[::-1]
        # the pilot's two hottest times, apart from each other and from the grid by a
        # quarter of the step at least (neighbouring frozen-time models are alike)
        chosen = list(regular)
        for kk in np.argsort(rho_p.max(axis=0), kind="stable")[::-1]:
            if len(chosen) >= regular.size + 2:
                break
            if min(abs(int(kk) - c) for c in chosen) >= max(1, step // 4):
                chosen.append(int(kk))
        ci = np.unique(np.r_[chosen, T - 1]).astype(int)
        # the medium grid of the refinement: every refine_step_s and the coarse times
        mstep = (max(1, int(round(refine_step_s / max(float(np.median(np.diff(times))),
                                                        1e-9)))) if refine_step_s > 0 else 1)
        mi = np.unique(np.r_[np.arange(T - 1, -1, -mstep)[::-1], ci]).astype(int)
        medium = 2 * mi.size < T
        # the check of the coarse rule on the pilot's random cases
        rr = np.searchsorted(pilot, rand)
        gc, _, _ = _growth_indices(times[ci], rho_p[rr][:, ci], dt)
        flagged = (_growing(rho_p[rr][:, ci].max(axis=1), dt)
                   | (gc >= refine_fraction * limit))
        failing = g_p[rr] >= limit
        grid_check = {"cases": int(rand.size), "failing": int(failing.sum()),
                      "missed": int(np.sum(failing & ~flagged)),
                      "refined": int(flagged.sum())}
        # the medium grid's error on the pilot (every pilot case: corners included) sets
        # the band about the limit inside which a case is judged on every time
        band = 0.0
        if medium:
            gm, _, _ = _growth_indices(times[mi], rho_p[:, mi], dt)
            err = float(np.max(np.abs(gm - g_p), initial=0.0))
            band = max(2.0 * err, medium_band_fraction * limit)
            medium_check = {"times": int(mi.size), "pilot_error": err, "band": band}
        stage("coarse")
        in_pilot = np.zeros(n, bool)
        in_pilot[pilot] = True
        flag = np.zeros(n, bool)

        def mark(rows: np.ndarray, g: np.ndarray) -> None:
            flag[rows] = (_growing(out.max_abs_z[rows], dt)
                          | (g >= refine_fraction * limit))

        per = max(1, BATCH_MATRICES // ci.size)
        ranges = (np.arange(i, min(i + per, n)) for i in range(0, n, per))
        judge_all((b for b in (r[~in_pilot[r]] for r in ranges) if b.size), ci, mark)
        refine = np.flatnonzero(flag)
        if medium and refine.size:
            stage("refine (medium grid)")
            near = np.zeros(n, bool)

            def mark_near(rows: np.ndarray, g: np.ndarray) -> None:
                near[rows] = np.abs(g - limit) <= band

            judge_all(_batches(refine, mi.size), mi, mark_near)
            refine = np.flatnonzero(near)
        # the budget of the full grid: the cases nearest the limit first (by the growth of
        # the finest grid they were judged on, float32 as stored; ties by index), the
        # others keep that grid's verdict and are reported unresolved
        cap = max(int(full_grid_cases),
                  int(full_grid_budget * (n - pilot.size) * ci.size) // T)
        wanted = int(refine.size)
        if refine.size > cap:
            dist = np.abs(out.growth[refine].astype(float) - limit)
            order = np.argsort(dist, kind="stable")
            out.unresolved[refine[order[cap:]]] = True
            refine = np.sort(refine[order[:cap]])
        budget = {"cases": cap, "wanted": wanted, "unresolved": wanted - int(refine.size)}
        if medium_check is not None:
            medium_check.update(cases=int(flag.sum()), full=int(refine.size))
        stage("refine")
        if refine.size:
            judge_all(_batches(refine, T), every)
            out.refined[refine] = True
        if medium_check is not None and grid_check is not None:
            grid_check["medium"] = medium_check
        if grid_check is not None:
            grid_check["full_grid_budget"] = budget
    else:
        ci = np.arange(T)
        grid_check = None
        stage("full")
        judge_all(_batches(np.arange(n), T), every)
        out.refined[:] = True
    check = None
    if n and T:
        stage("channel check")
        near = np.flatnonzero(out.refined)
        gnear = out.growth[near].astype(float)
        sample = near[np.argsort(np.abs(limit - gnear), kind="stable")[:64]]
        other = "yaw" if channel == "pitch" else "pitch"
        st_o = stack_loops(getattr(lin, other), el, gains, bf)
        rho_o = _rho_cases(loop, st_o, sample, threads)
        go, _, _ = _growth_indices(times, rho_o, dt)
        check = {"channel": other, "cases": int(sample.size),
                 "max_abs_z_difference": float(np.max(np.abs(rho_o.max(axis=1)
                                                              - out.max_abs_z[sample]),
                                                       initial=0.0)),
                 "verdict_differences": int(np.sum((go < limit) != out.stable[sample]))}
    # the nominal loop at every time, by the one stability decision (as analyze and the
    # linear robustness judge it): neutral roots listed, never called unstable
    nominal = frozen_time_stability(times, closed_loop_eigenvalues(
        getattr(lin, channel), bf, el, gains)[0], dt)
    stage("done")
    names = list(timings)
    tim = {k: timings[names[i + 1]] - timings[k] for i, k in enumerate(names[:-1])}
    return ScreenResult(
        spec=spec, columns=tuple(columns), factors=values, stable=out.stable,
        growth=out.growth, max_abs_z=out.max_abs_z, critical_index=out.critical,
        growth_start_index=out.start, growth_end_index=out.end, refined=out.refined,
        channel=channel, amplitude_ratio=ratio, times_s=times, coarse_times_s=times[ci],
        wall_time_s=time.perf_counter() - start, timings=tim, channel_check=check,
        grid_check=grid_check, bending_filter=bf.name, nominal_stability=nominal,
        unresolved=out.unresolved)


@checked_arguments(minimum={"random_cases": 0, "threads": 1, "seed": 0})
def screen_threshold(vehicle: Vehicle | VehicleFile | str | Path,
                     bending_filter: BendingFilter | str, *,
                     linearization: TrajectoryLinearization | None = None, random_cases: int = 16,
                     seed: int = 0, lower: float = 0.0, upper: float = 0.6,
                     tolerance: float = 0.0025, amplitude_ratio: float | None = None,
                     threads: int | None = None) -> dict:
    """Robustness threshold on the screen: bisection on the spread X of the paper's box
    (modal frequencies and shapes at +-X), a level stable when its corners and
    ``random_cases`` random cases all pass the screen's verdict (the definition of
    :func:`flexlv.campaigns.robustness.robustness_threshold`, judged on the linear loop).

    Parameters
    ----------
    vehicle : Vehicle or str
        Prepared vehicle, or a name or path.
    bending_filter : BendingFilter or str
        The filter.
    linearization : TrajectoryLinearization, optional
        Models along the trajectory (default: linearised here).
    random_cases : int
        Random cases per level beside the corners.
    seed : int
        Seed of the levels' campaigns.
    lower, upper : float
        Bisection bracket on the spread [-]; ``upper`` tried first.
    tolerance : float
        Bracket width at which the bisection stops [-].
    amplitude_ratio : float, optional
        Amplification that fails a case [-] (default 100, as :func:`run_screen`).
    threads : int, optional
        Threads of the eigenvalue calls.

    Returns
    -------
    dict
        ``threshold_fraction``, ``first_unstable_fraction`` (None if ``upper`` is stable),
        ``levels`` (``spread``, ``cases``, ``stable``, ``max_growth``), ``critical_time_s``
        (largest-growth stretch end at the first unstable level), ``cases_per_level``.
    """
    v = as_vehicle(vehicle)
    register_vehicle(v)
    bf = v.filter(bending_filter)
    if linearization is None:
        linearization = linearize_trajectory(v)
    n_pp = max(mode_numbers_from_planes(linearization.planes), default=0)
    runs = 2 ** (2 * n_pp) + int(random_cases)
    levels: list[dict] = []
    worst: dict[float, ScreenResult] = {}

    def level(x: float) -> bool:
        spec = CampaignSpec(vehicle=v, bending_filter=bf, runs=runs, seed=seed,
                            dispersions=paper_dispersions(x))
        # the corners on every time, the random cases on the coarse grid (refined when
        # near the limit, as in a screen)
        res = run_screen(spec, linearization=linearization, pilot_cases=0,
                         amplitude_ratio=amplitude_ratio, threads=threads)
        worst[x] = res
        ok = bool(res.stable.all())
        levels.append({"spread": float(x), "cases": runs, "stable": int(res.stable.sum()),
                       "max_growth": float(res.growth.max())})
        return ok

    lo, hi = float(lower), float(upper)
    if not level(lo):
        hi = lo
    elif level(hi):
        lo, hi = hi, float("nan")
    else:
        while hi - lo > tolerance:
            mid = round(0.5 * (lo + hi), 8)
            if level(mid):
                lo = mid
            else:
                hi = mid
    crit = None
    if hi in worst:
        r = worst[hi]
        k = int(np.argmax(r.growth))
        crit = {"time_s": float(r.critical_time_s[k]),
                "growth_stretch_s": [float(r.growth_start_s[k]), float(r.growth_end_s[k])],
                "case": {c: float(r.factors[k, j]) for j, c in enumerate(r.columns)}}
    return {"threshold_fraction": lo,
            "first_unstable_fraction": None if not np.isfinite(hi) else hi,
            "cases_per_level": runs, "tolerance": tolerance, "levels": levels,
            "critical": crit}


def fly_case(payload: dict, index: int) -> dict:
    """Fly one screened case nonlinearly (the campaign's flight and judge, with the
    screen's factor values): the run function of :func:`confirm` for the executor.

    Parameters
    ----------
    payload : dict
        ``spec`` (:meth:`CampaignSpec.to_dict`), ``columns`` (factor columns) and
        ``cases`` (case index as a string -> factor values, in column order).
    index : int
        Case index.

    Returns
    -------
    dict
        ``index``, ``status``, ``cause`` and ``onset_s`` of the flight's outcome.
    """
    setup = campaign_setup_of(payload["spec"])
    by_column = {f.column: f for d in setup.spec.dispersions
                 for f in dispersion_factors(d, setup.n_modes_per_plane, setup.n_engines)}
    values = payload["cases"][str(int(index))]
    factors = {by_column[c]: float(x) for c, x in zip(payload["columns"], values, strict=True)}
    fl = fly_dispersed(setup, factors)
    out = dispersed_outcome(setup, fl).to_dict()  # as a campaign's run is judged
    ref = float(setup.reference_modal_amplitude)
    return {"index": int(index), "status": out["status"], "cause": out.get("cause", ""),
            "onset_s": out.get("onset_s"),
            "amplitude_ratio": (out["oscillation_amplitude"] / ref if ref > 0.0
                                else float("nan"))}


def confirm(result: ScreenResult, *, boundary: int = 16, random: int = 8, seed: int = 0,
            workers: int = 1) -> dict:
    """Fly the cases nearest the boundary and a random sample nonlinearly (the campaign's
    flight and outcome judge, with each case's factor values) and compare the verdicts.

    Parameters
    ----------
    result : ScreenResult
        The screen.
    boundary : int
        Cases nearest the boundary flown.
    random : int
        Further random cases flown.
    seed : int
        Seed of the random pick.
    workers : int
        Local worker processes.

    Returns
    -------
    dict
        ``flown``, ``agreed``, ``agreement`` (fraction), ``boundary_flown``,
        ``boundary_agreed``, ``cases`` (per flown case: ``index``, ``kind``, ``screen``,
        ``flight``, ``cause``, ``margin``, ``amplification``, ``agree``),
        ``disagreements`` (the indices).
    """
    b = [int(i) for i in result.boundary_cases(boundary)]
    # the other cases, ascending (as np.setdiff1d gives them, without its sort of a
    # million indices: 0.6 s)
    others = np.ones(result.cases, dtype=bool)
    others[b] = False
    rest = np.flatnonzero(others)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), SCREEN_STREAM, 2]))
    r = [int(i) for i in rng.choice(rest, size=min(int(random), rest.size), replace=False)]
    kinds = {i: "boundary" for i in b} | {i: "random" for i in r}
    indices = sorted(kinds)
    spec = result.spec
    if isinstance(spec.vehicle, Vehicle):
        register_vehicle(spec.vehicle)
    payload = {"spec": spec.to_dict(), "columns": list(result.columns),
               "cases": {str(i): [float(x) for x in result.factors[i]] for i in indices}}
    flown: dict[int, dict] = {}
    if indices:
        execute(fly_case, payload, indices, workers=min(int(workers), len(indices)),
                on_result=lambda rec: flown.__setitem__(rec["index"], rec),
                initializer=warm_up if workers > 1 else None)
    cases = []
    for i in indices:
        rec = flown.get(i)
        if rec is None:
            continue
        screen_ok = bool(result.stable[i])
        flight_ok = rec["status"] == "ok"
        cases.append({"index": i, "kind": kinds[i],
                      "screen": "ok" if screen_ok else "unstable",
                      "flight": rec["status"], "cause": rec.get("cause", ""),
                      "flight_amplitude_ratio": rec.get("amplitude_ratio"),
                      "growth_stretch_s": [float(result.growth_start_s[i]),
                                           float(result.growth_end_s[i])],
                      "margin": float(result.margin[i]),
                      "amplification": math.exp(min(float(result.growth[i]), 700.0)),
                      "factors": {c: float(result.factors[i, j])
                                  for j, c in enumerate(result.columns)},
                      "agree": screen_ok == flight_ok})
    bcases = [c for c in cases if c["kind"] == "boundary"]
    agreed = sum(c["agree"] for c in cases)
    return {"flown": len(cases), "agreed": agreed,
            "agreement": agreed / len(cases) if cases else None,
            "boundary_flown": len(bcases), "boundary_agreed": sum(c["agree"] for c in bcases),
            "cases": cases, "disagreements": [c["index"] for c in cases if not c["agree"]]}
