"""``screen.json``, the per-case table and the report fragment of a linear screen
(:mod:`flexlv.campaigns.screen`): the summary table as HTML and the figures, for the study
report or a notebook."""

from __future__ import annotations

import html
import math

import numpy as np

from flexlv.campaigns.screen import SEED_LEVEL
from flexlv.campaigns.sensitivity import failure_sensitivity, metric_sensitivity
from flexlv.campaigns.statistics import (
    DEFAULT_PERCENTILES,
    bootstrap_percentiles,
    order_statistic_percentiles,
)
from flexlv.campaigns.statistics import stable_fraction_record as _sf
from flexlv.flight.outcome import OutcomeCriteria

__all__ = ["explain_disagreement", "screen_figures", "screen_html", "screen_statistics",
           "screen_summary"]


def _fin(x):
    return float(x) if x is not None and np.isfinite(x) else None


def _json_stability(record: dict) -> dict:
    """The nominal loop's frozen-time stability with strict-JSON numbers."""
    out = dict(record)
    if "max_growth_rate_per_s" in out:
        out["max_growth_rate_per_s"] = _fin(out["max_growth_rate_per_s"])
    return out


def screen_statistics(result, *, confidence: float = 0.95, worst: int = 10) -> dict:
    """The parts of ``screen.json`` that follow from the cases alone (the stable fraction
    and its interval, the factors' sensitivity, the percentiles, the worst cases and the
    critical times): what :func:`screen_summary` adds to the threshold and the
    confirmation flights, so that a command can work them out while those run.

    Parameters
    ----------
    result : ScreenResult
        The screen (:func:`flexlv.campaigns.screen.run_screen`).
    confidence : float
        Confidence level of the intervals [-].
    worst : int
        Worst cases listed.

    Returns
    -------
    dict
        ``stable_fraction`` (:func:`flexlv.campaigns.statistics.stable_fraction_record`),
        ``sensitivity``, ``percentiles``, ``worst_cases``, ``critical_times_s``.
    """
    n = result.cases
    k = int(result.stable.sum())
    failed = ~result.stable
    fail = failure_sensitivity(result.factors, failed, result.columns)
    metrics = {"growth": result.growth, "max_abs_z": result.max_abs_z}
    by_metric = metric_sensitivity(result.factors, metrics, result.columns)
    if failed.any() and not failed.all():
        driving, basis = fail[0]["factor"], "failure"
    elif np.ptp(result.growth) > 0.0:
        # no case fails: the factor that brings the cases nearest failure (the largest
        # rank correlation with the growth exponent)
        driving, basis = by_metric["growth"][0]["factor"], "growth"
    else:
        driving, basis = None, None
    order = np.argsort(-result.growth, kind="stable")[:worst]
    worst_cases = [{"index": int(i),
                    **{c: float(result.factors[i, j]) for j, c in enumerate(result.columns)},
                    "status": "ok" if result.stable[i] else "unstable",
                    "growth": float(result.growth[i]),
                    "amplification": float(math.exp(min(result.growth[i], 700.0))),
                    "max_abs_z": float(result.max_abs_z[i]),
                    "critical_time_s": float(result.critical_time_s[i]),
                    "growth_stretch_s": [float(result.growth_start_s[i]),
                                         float(result.growth_end_s[i])]}
                   for i in order]
    crit_t, counts = np.unique(result.critical_time_s[failed], return_counts=True)
    o = np.argsort(-counts, kind="stable")[:10]
    critical = [{"time_s": float(crit_t[i]), "cases": int(counts[i])} for i in o]
    return {"stable_fraction": _sf(k, n, confidence),
            "sensitivity": {"failure": fail, "driving_factor": driving,
                            "driving_factor_basis": basis, "metrics": by_metric},
            "percentiles": {m: _percentiles(v, confidence, int(result.spec.seed))
                            for m, v in metrics.items()},
            "worst_cases": worst_cases, "critical_times_s": critical}


def screen_summary(result, *, threshold: dict | None = None, confirmation: dict | None =
                   None, confidence: float = 0.95, spread: float | None = None,
                   worst: int = 10, wall_time_s: float | None = None,
                   statistics: dict | None = None) -> dict:
    """``screen.json`` content.

    Parameters
    ----------
    result : ScreenResult
        The screen (:func:`flexlv.campaigns.screen.run_screen`).
    threshold : dict, optional
        :func:`flexlv.campaigns.screen.screen_threshold`.
    confirmation : dict, optional
        :func:`flexlv.campaigns.screen.confirm`.
    confidence : float
        Confidence level of the intervals [-].
    spread : float, optional
        The paper box's spread screened [-] (recorded).
    worst : int
        Worst cases listed.
    wall_time_s : float, optional
        Wall time of the whole job [s] (default the screen's own).
    statistics : dict, optional
        :func:`screen_statistics` of ``result`` at this ``confidence`` and ``worst``,
        already worked out (default: worked out here).

    Returns
    -------
    dict
        ``cases``, ``stable_fraction``, ``stable_fraction_ci``, ``threshold_fraction``,
        ``critical_times_s``, ``worst_cases``, ``confirmation`` (``flown``, ``agreed``, ...),
        ``wall_time_s``, and ``confidence``, ``runs_needed``, ``sensitivity``,
        ``percentiles`` (growth and largest root modulus), ``definition``, the checks.
    """
    if statistics is None:
        statistics = screen_statistics(result, confidence=confidence, worst=worst)
    n = result.cases
    stats = statistics["stable_fraction"]
    conf = None
    if confirmation is not None:
        conf = {key: confirmation[key] for key in ("flown", "agreed", "agreement",
                                                    "boundary_flown", "boundary_agreed",
                                                    "disagreements")}
        conf["cases"] = [dict(c, explanation=explain_disagreement(c, result.amplitude_ratio))
                         if not c["agree"] else c for c in confirmation["cases"]]
    return {
        "cases": n, "stable": int(result.stable.sum()),
        "stable_fraction": stats["stable_fraction"],
        "stable_fraction_ci": stats["stable_fraction_ci"], "confidence": stats["confidence"],
        "demonstrated_reliability": stats["demonstrated_reliability"],
        "runs_needed": stats["runs_needed"],
        "threshold_fraction": None if threshold is None else threshold["threshold_fraction"],
        "threshold": threshold,
        "critical_times_s": statistics["critical_times_s"],
        "worst_cases": statistics["worst_cases"],
        "confirmation": conf,
        "sensitivity": statistics["sensitivity"],
        "percentiles": statistics["percentiles"],
        "percentiles_ci_method": ("bootstrap" if n <= BOOTSTRAP_CASES
                                  else "order statistics"),
        "definition": {
            "verdict": "fails when the loop's largest growth over any stretch of the flight, "
                       "max integral ln(rho)/T_s dt, reaches ln(amplitude_ratio)",
            "amplitude_ratio": result.amplitude_ratio, "channel": result.channel,
            "times": int(result.times_s.size),
            "coarse_times_s": [float(t) for t in result.coarse_times_s],
            "refined_cases": int(result.refined.sum()),
            "unresolved_cases": (0 if result.unresolved is None
                                 else int(result.unresolved.sum()))},
        "channel_check": result.channel_check, "grid_check": result.grid_check,
        "nominal_stability": _json_stability(result.nominal_stability),
        "bending_filter": result.bending_filter, "spread": spread,
        "seed": int(result.spec.seed),
        "timings_s": {kk: float(v) for kk, v in result.timings.items()},
        "wall_time_s": float(result.wall_time_s if wall_time_s is None else wall_time_s),
    }


#: Cases up to which the percentiles' intervals are bootstrapped (200 resamples); beyond,
#: the exact order-statistic interval (the bootstrap of a million cases took 9 s of the
#: write, the partition 0.1 s; at that size the two agree to a rank or so).
BOOTSTRAP_CASES = 100_000


def _percentiles(values: np.ndarray, confidence: float, seed: int) -> list[dict]:
    """The percentiles of a metric with their intervals (bootstrap up to
    :data:`BOOTSTRAP_CASES` values, order statistics beyond)."""
    if np.asarray(values).size <= BOOTSTRAP_CASES:
        return bootstrap_percentiles(values, DEFAULT_PERCENTILES, confidence, resamples=200,
                                     seed=seed)
    return order_statistic_percentiles(values, DEFAULT_PERCENTILES, confidence)


def explain_disagreement(case: dict, limit: float) -> str:
    """Why a confirmation flight and the screen disagree, from the flight's measured
    oscillation: the screen assumes an unstable mode starts at ``SEED_LEVEL`` of the
    nominal flight's reference amplitude; the flight's own start level is its amplitude
    ratio over the predicted amplification.

    Parameters
    ----------
    case : dict
        A ``confirmation.cases`` entry of :func:`flexlv.campaigns.screen.confirm`.
    limit : float
        The screen's amplification limit [-].

    Returns
    -------
    str
        One sentence.
    """
    amp = float(case["amplification"])
    ratio = case.get("flight_amplitude_ratio")
    t0, t1 = case.get("growth_stretch_s", [float("nan")] * 2)
    judge = OutcomeCriteria().amplitude_ratio
    if ratio is None or not np.isfinite(ratio) or amp <= 1.0:
        return (f"predicted amplification {amp:.3g} against the limit {limit:.3g}: the "
                f"flight is {case['flight']} ({case['cause']}); no growth to compare with")
    seed = ratio / amp
    return (f"predicted amplification {amp:.3g} over {t0:g}-{t1:g} s against the limit "
            f"{limit:.3g}; the flight's oscillation reached {ratio:.3g} x the nominal "
            f"({case['flight']}), i.e. it started at {seed:.2g} of the reference where the "
            f"screen assumes {SEED_LEVEL:g}: for this case the judge's {judge:g} x is an "
            f"amplification of {judge / seed:.3g}, so a case this near the boundary is "
            "decided by the start level, which the linear models do not give")


def screen_html(summary: dict) -> str:
    """The screen's summary table as an HTML fragment (escaped), for a report section.

    Parameters
    ----------
    summary : dict
        :func:`screen_summary`.

    Returns
    -------
    str
        A ``<table>`` (and a warning paragraph when a confirmation flight disagreed).
    """
    def row(name: str, value) -> str:
        return f"<tr><th>{html.escape(name)}</th><td>{html.escape(str(value))}</td></tr>"

    lo, hi = summary["stable_fraction_ci"] or (float("nan"), float("nan"))
    c = summary["confidence"]
    rows = [row("cases", summary["cases"]),
            row("stable fraction", f"{summary['stable_fraction']:.5f} "
                f"({100 * c:g} % exact interval {lo:.5f} .. {hi:.5f})")]
    if summary.get("threshold_fraction") is not None:
        rows.append(row("threshold (bisection on the screen)",
                        f"+-{100 * summary['threshold_fraction']:.2f} %"))
    drv = summary["sensitivity"]["driving_factor"]
    basis = summary["sensitivity"].get("driving_factor_basis")
    rows.append(row("factor driving failure", "none" if drv is None else (
        drv if basis == "failure" else f"{drv} (no case fails: nearest to failing)")))
    if summary["critical_times_s"]:
        rows.append(row("critical times [s]", ", ".join(
            f"{t['time_s']:g} ({t['cases']})" for t in summary["critical_times_s"][:5])))
    conf = summary.get("confirmation")
    if conf:
        rows.append(row("confirmation flights", f"{conf['agreed']} of {conf['flown']} agree "
                        f"({conf['boundary_agreed']} of {conf['boundary_flown']} boundary)"))
    for rn in summary["runs_needed"]:
        rows.append(row(f"runs for R = {rn['reliability']:g} at {100 * c:g} %",
                        f"{rn['zero_failures']} with no failure"))
    rows.append(row("wall time [s]", f"{summary['wall_time_s']:.1f}"))
    out = "<table class='flexlv-screen'>" + "".join(rows) + "</table>"
    if conf and conf["disagreements"]:
        items = "".join(
            f"<li>case {d['index']}: screen {html.escape(d['screen'])}, flight "
            f"{html.escape(d['flight'])} ({html.escape(str(d['cause']))}), margin "
            f"{d['margin']:+.3f}: {html.escape(d.get('explanation', ''))}</li>"
            for d in conf["cases"] if not d["agree"])
        out += ("<p class='flexlv-warning'>Confirmation flights that disagree with the "
                f"screen:</p><ul>{items}</ul>")
    return out


def screen_figures(df, summary: dict) -> dict:
    """The screen's figures: ``sensitivity`` (factors' influence on failure) and
    ``failure_boundary`` (cases in the plane of the two most influential factors).

    Parameters
    ----------
    df : pandas.DataFrame
        :meth:`flexlv.campaigns.screen.ScreenResult.to_pandas`.
    summary : dict
        :func:`screen_summary`.

    Returns
    -------
    dict of str to matplotlib.figure.Figure
    """
    # start-up: imported when drawing (screen.json is written without pandas)
    from flexlv.plots.campaign import plot_failure_boundary, plot_sensitivity

    fail = summary["sensitivity"]["failure"]
    figs = {"sensitivity": plot_sensitivity(
        fail, f"Linear screen, {summary['bending_filter']}: sensitivity of failure")}
    if len(fail) >= 2:
        x, y = fail[0]["factor"], fail[1]["factor"]
        figs["failure_boundary"] = plot_failure_boundary(
            df, x, y, f"Linear screen, {summary['bending_filter']}: failure boundary")
    return figs
