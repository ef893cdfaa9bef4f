"""The nonlinear robustness search: the largest modal spread for which every run of a level
is stable (:func:`robustness_threshold`, bisection).

The paper (end of Nonlinear Simulation) varies "the modal frequencies and mode shapes" and
finds the elliptic filter stable up to +-34 %, the double notch only up to +-3 %.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from flexlv.model.filters import BendingFilter
from flexlv.model.prepared import Vehicle, as_vehicle
from flexlv.validation import checked_arguments, count_argument

if TYPE_CHECKING:
    from flexlv.campaigns.linear_robustness import LinearRobustnessResult
    from flexlv.linear.linearize import TrajectoryLinearization
from flexlv.campaigns.campaign import run_campaign, step_check
from flexlv.campaigns.factors import factor_columns, mode_numbers
from flexlv.campaigns.linear_robustness import linear_robustness_threshold
from flexlv.campaigns.runs import campaign_setup_of, register_vehicle
from flexlv.campaigns.sensitivity import sensitivity_record
from flexlv.campaigns.spec import CampaignSpec, paper_dispersions


@dataclass(frozen=True)
class RobustnessResult:
    """Largest modal variation for which every run of a level is stable.

    Attributes
    ----------
    bending_filter : str
    threshold_fraction : float
        Largest spread tried with all runs stable (relative, 0.34 = +-34 %).
    first_unstable_fraction : float
        Smallest spread tried with an unstable run (NaN if none was).
    levels : tuple of dict
        Per level tried, in order: ``spread``, ``runs``, ``stable``, ``all_stable``,
        ``first_unstable_index`` (or None).
    linear : LinearRobustnessResult or None
        The same corner dispersions on the linear flight loop along the trajectory
        (:func:`flexlv.campaigns.linear_robustness.linear_robustness_threshold`).
    step_check : dict or None
        Per spread (the threshold and the first unstable level) the :func:`step_check` of
        that level's runs at half the step.
    sensitivity : dict or None
        Which factor drives the failures: the runs of every level with a failing run,
        pooled, each factor as a fraction of its level's spread (the corners at +-1), ranked
        by :func:`flexlv.campaigns.sensitivity.sensitivity_record`; ``driving_factor``
        names the first (:func:`failure_drivers`).
    """

    bending_filter: str
    threshold_fraction: float
    first_unstable_fraction: float
    levels: tuple = field(repr=False)
    runs_per_level: int = 0
    wall_time_s: float = 0.0
    linear: LinearRobustnessResult | None = field(default=None, repr=False)
    step_check: dict | None = None
    sensitivity: dict | None = field(default=None, repr=False)

    def to_dict(self) -> dict:
        """``robustness.json`` content: the nonlinear threshold, the linear one beside it
        (``linear_threshold_fraction``, ``linear_critical_time_s``, ``linear``)."""
        lin = self.linear
        return {"bending_filter": self.bending_filter,
                "threshold_fraction": self.threshold_fraction,
                "first_unstable_fraction": (None if np.isnan(self.first_unstable_fraction)
                                            else self.first_unstable_fraction),
                "linear_threshold_fraction": None if lin is None else lin.threshold_fraction,
                "linear_critical_time_s": (None if lin is None or not np.isfinite(
                    lin.critical_time_s) else lin.critical_time_s),
                "runs_per_level": self.runs_per_level, "levels": list(self.levels),
                "linear": None if lin is None else lin.to_dict(),
                "step_check": self.step_check,
                "sensitivity": self.sensitivity,
                "wall_time_s": self.wall_time_s}


def failure_drivers(flown: dict[float, tuple[CampaignSpec, tuple]]) -> dict:
    """The factor that drives the failures of a robustness search: the runs of every level
    flown (``{spread: (spec, records)}``) that has a failing run, pooled, each factor as
    ``value / spread`` (its place in the box, the faces at -1 and +1, so that levels of
    different spreads pool), ranked by
    :func:`flexlv.campaigns.sensitivity.sensitivity_record` (KS distance between the
    failing and the passing runs, then the signed Spearman correlation: its sign says
    which side fails). Signed rather than ``|value|``: the failing corners then still say
    which face fails (Falcon 9, elliptic: mode 1's frequency lowered, KS 0.77; on
    ``|value|`` every factor of a corner is 1 and the four tie at 0.47); a factor that
    fails on both faces (a mode pushed out of a notch either way) still separates.

    Parameters
    ----------
    flown : dict
        Spread [-] -> (the level's spec, its run records).

    Returns
    -------
    dict
        The ``sensitivity_record`` of the pooled runs, with ``levels`` (the spreads pooled).
    """
    failing = [(x, spec, records) for x, (spec, records) in sorted(flown.items())
               if x > 0.0 and any(r["status"] not in ("ok", "error") for r in records)]
    if not failing:
        return {"failure": [], "driving_factor": None, "metrics": {}, "levels": []}
    # the levels of one search differ by their spread only: one set of factor columns
    # (from one setup: a nominal flight in this process, not one per level)
    setup = campaign_setup_of(failing[0][1])
    columns = factor_columns(failing[0][1], setup.n_modes_per_plane, setup.n_engines)
    pooled = [{"status": r["status"]} | {c: float(r[c]) / x for c in columns if c in r}
              for x, _, records in failing for r in records]
    return sensitivity_record(pooled, columns) | {"levels": [float(x) for x, _, _ in failing]}


@checked_arguments(minimum={"runs_per_level": 0, "workers": 1, "seed": 0})
def robustness_threshold(vehicle: Vehicle | str = "falcon9",
                         bending_filter: BendingFilter | str = "elliptic", *,
                         runs_per_level: int = 16, seed: int = 0, lower: float = 0.0,
                         upper: float = 0.6, tolerance: float = 0.01, workers: int = 1,
                         scheduler=None, on_level: Callable[[dict], None] | None = None,
                         linear: bool = True, linearization: TrajectoryLinearization | None = None,
                         on_dashboard: Callable[[str], None] | None = None,
                         check_step: bool = True) -> RobustnessResult:
    """Bisection on the spread X of the paper's campaign (modal frequencies and mode shapes
    uniform in +-X, varied together) for the largest X whose runs are all stable.

    Each level flies the ``2^(2 n)`` corners of the box (n bending modes per plane) and
    ``runs_per_level`` random points. ``upper`` is tried first; if it is stable the
    threshold is reported as at least ``upper``. ``vehicle`` (a prepared vehicle, or a
    name or path prepared once) and ``bending_filter`` (a value, or one of the vehicle's
    filter names) are resolved once, here. With ``linear`` (default) the same corners are
    also applied to the linear flight loop along the trajectory (``linearization``: the
    models, default linearised here) and its threshold reported beside. A multi-worker
    search starts a local Dask cluster on 127.0.0.1 without a dashboard; with
    ``on_dashboard`` it gets a dashboard on 127.0.0.1 and the callable its address.
    ``scheduler`` may be an address or a ``distributed.Client`` (TLS: a client made with a
    ``distributed.Security``, docs/campaigns.md "Security").

    Parameters
    ----------
    vehicle : Vehicle or str, optional
        Prepared vehicle, or a bundled vehicle name or file path (default ``"falcon9"``).
    bending_filter : BendingFilter or str, optional
        Bending filter, or the name of one of the vehicle's filters (default ``"elliptic"``).
    runs_per_level : int, optional
        Random runs flown per level, beside the corners (default 16).
    seed : int, optional
        Seed of the random draws (default 0).
    lower : float, optional
        Lower bound of the bisection on the relative spread [-] (default 0).
    upper : float, optional
        Upper bound of the bisection on the relative spread [-], tried first (default 0.6).
    tolerance : float, optional
        Width of the final bisection bracket on the relative spread [-] (default 0.01).
    workers : int, optional
        Number of local worker processes (default 1).
    scheduler : str or distributed.Client, optional
        Dask scheduler address or client; default none (local).
    on_level : callable, optional
        Called with each level's record (spread, runs, stable, ...) once flown.
    linear : bool, optional
        Also search the threshold of the linear flight loop (default True).
    linearization : TrajectoryLinearization, optional
        Linear models along the trajectory for the linear search; default: linearised here.
    on_dashboard : callable, optional
        Called with the Dask dashboard address; with it the local cluster gets a dashboard.
    check_step : bool, optional
        Re-fly the two levels that set the threshold at half the step (default True;
        ``step_check`` in the result, empty without).
    """
    start = time.perf_counter()
    levels: list[dict] = []
    workers = count_argument(workers, "workers")
    runs_per_level = count_argument(runs_per_level, "runs_per_level", minimum=0)
    v = as_vehicle(vehicle)
    register_vehicle(v)
    filt = v.filter(bending_filter)
    planes = v.modes.planes if v.modes is not None else ()
    n_pp = int(mode_numbers(planes).max()) if planes else 0
    n_corners = 2 ** (2 * n_pp)

    def level(x: float) -> bool:
        spec = CampaignSpec(vehicle=v, bending_filter=filt,
                            runs=n_corners + runs_per_level, seed=seed,
                            dispersions=paper_dispersions(x))
        # the step check of a robustness search is made once, on its two last levels
        res = run_campaign(spec, workers=workers, scheduler=scheduler, check_step=False)
        flown[x] = (spec, res.records)
        bad = [r["index"] for r in res.records if r["status"] != "ok"]
        rec = {"spread": x, "runs": spec.runs, "stable": spec.runs - len(bad),
               "all_stable": not bad, "first_unstable_index": bad[0] if bad else None}
        levels.append(rec)
        if on_level:
            on_level(rec)
        return not bad

    cluster = None
    if scheduler is None and workers > 1:
        # one set of worker processes for all levels (a process pool per level would pay
        # the worker start-up, about 2 s, at every level): a local Dask cluster
        from distributed import LocalCluster

        # loopback only: scheduler and workers on 127.0.0.1, and no dashboard unless asked
        # (Dask's ":0" would bind its unauthenticated dashboard to every interface)
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1",
                               dashboard_address="127.0.0.1:0" if on_dashboard else None,
                               silence_logs=logging.ERROR)
        if on_dashboard is not None:
            on_dashboard(str(cluster.dashboard_link))
        scheduler = cluster
    flown: dict[float, tuple] = {}
    try:
        res = _bisect(level, lower, upper, tolerance, filt.name, runs_per_level, levels,
                      start)
        # the step check: the corners (and a few runs) of the two levels that set the
        # threshold, re-flown at half the step
        checks = {}
        for x in (res.threshold_fraction, res.first_unstable_fraction) if check_step else ():
            if x in flown:
                spec_x, recs = flown[x]
                checks[f"{x:g}"] = step_check(spec_x, recs, workers=workers,
                                              scheduler=scheduler)
        res = dataclasses.replace(res, step_check=checks, sensitivity=failure_drivers(flown))
    finally:
        if cluster is not None:
            cluster.close()
    if not linear or v.modes is None:
        return res
    lin = linear_robustness_threshold(v, filt, linearization=linearization, lower=lower,
                                      upper=upper)
    return dataclasses.replace(res, linear=lin, wall_time_s=time.perf_counter() - start)


def _bisect(level: Callable[[float], bool], lower: float, upper: float, tolerance: float,
            bending_filter: str, runs_per_level: int, levels: list, start: float
            ) -> RobustnessResult:
    lo, hi = lower, upper
    if level(hi):
        lo, hi = upper, float("nan")  # stable at the largest spread tried
    else:
        while hi - lo > tolerance:
            mid = round(0.5 * (lo + hi), 6)
            if level(mid):
                lo = mid
            else:
                hi = mid
    return RobustnessResult(bending_filter=bending_filter, threshold_fraction=lo,
                            first_unstable_fraction=hi, levels=tuple(levels),
                            runs_per_level=runs_per_level,
                            wall_time_s=time.perf_counter() - start)
