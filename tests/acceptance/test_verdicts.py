"""Acceptance (issue 12): verdicts that limit cycles cannot fool, a step chosen for accuracy
on any vehicle, the loop judged as it flies, linear and nonlinear robustness side by side.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_in_process
from flexlv.campaigns.campaign import run_campaign
from flexlv.campaigns.robustness import robustness_threshold
from flexlv.campaigns.spec import CampaignSpec, paper_dispersions
from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.model.prepared import prepare_vehicle

HEAVY = Path(__file__).resolve().parents[1] / "data" / "heavy_1hz.toml"


@pytest.fixture(scope="module")
def falcon9():
    return prepare_vehicle("falcon9")


def test_unfiltered_flight_is_caught_within_seconds_of_riding_the_rate_limit(tmp_path) -> None:
    # The unfiltered loop is unstable (paper); its servo first rides the 15-deg/s rate limit
    # at 2.6 s. Before, it was declared diverged only at 17.0 s (an unbroken 5 s on the
    # limit); the windowed fraction catches it at the onset (the flight flies on).
    code, out, err = run_in_process("simulate", "--filter", "none", "--out", str(tmp_path))
    assert code == 0, err
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] != "ok"
    assert s["onset_s"] is not None and s["onset_s"] <= 8.0
    assert s["rate_limited_fraction"] > 0.5
    assert "onset" in out


def test_nominal_filtered_flights_are_ok_and_off_the_rate_limit(falcon9) -> None:
    for name in ("notch", "elliptic"):
        r = simulate(falcon9, SimulationOptions(bending_filter=name))
        assert r.status == "ok", (name, r.cause)
        assert r.outcome.rate_limited_fraction == 0.0
        # the step chosen for accuracy: one per 10-ms flight-computer period (the modes on
        # their exact flow; the 50-rad/s servo at omega h = 0.5, decision #65)
        assert r.plant_step_s == pytest.approx(0.01)


def test_corners_past_the_notch_threshold_are_limit_cycles(falcon9) -> None:
    # at +-5.6 % (the old notch threshold, counted all stable) four corners ride the rate
    # limit in a bending limit cycle from about 136 s: now failures
    spec = CampaignSpec(vehicle=falcon9, bending_filter="notch", runs=16, seed=0,
                        dispersions=paper_dispersions(0.056))
    res = run_campaign(spec, check_step=False)
    statuses = [r["status"] for r in res.records]
    assert statuses.count("limit_cycle") >= 3
    worst = max(res.records, key=lambda r: r["oscillation_amplitude"])
    assert worst["status"] == "limit_cycle" and worst["rate_limited_fraction"] > 0.2
    assert 4.0 < worst["oscillation_frequency_hz"] < 5.0  # the first bending mode, 4.3 Hz


@pytest.mark.slow
def test_heavy_vehicle_verdicts_do_not_depend_on_the_step() -> None:
    # 25-Hz flight computer, first bending mode 1.1 Hz, 5-deg/s servo: before, one RK4 step
    # per 40-ms period blew the rate limit up (1e46 deg/s) and 9 of 50 verdicts flipped
    # between one and two steps. Now each run takes the step chosen for its own dispersed
    # modes, and a 4-times finer step gives the same verdicts.
    v = prepare_vehicle(HEAVY)
    spec = CampaignSpec(vehicle=v, bending_filter="heavy_notch", runs=50, seed=2,
                        dispersions=paper_dispersions(0.12))
    coarse = run_campaign(spec, check_step=False)
    fine = run_campaign(dataclasses.replace(spec, step_refinement=4), check_step=False)
    # pass / fail identical; the class of a failure may differ past its onset (a limit cycle
    # that later runs away in attitude at one step and not at the other: past the onset of
    # a limit cycle the flight is chaotic)
    a = [r["status"] == "ok" for r in coarse.records]
    b = [r["status"] == "ok" for r in fine.records]
    assert a == b
    assert 0 < sum(a) < 50  # the spread mixes stable and failing runs
    limit = v.file.actuator.rate_limit_deg_s
    for rec in (*coarse.records, *fine.records):
        assert rec["max_gimbal_rate_deg_s"] <= 1.5 * limit
    assert all(r["substeps"] * 4 == f["substeps"]
               for r, f in zip(coarse.records, fine.records, strict=True))


def test_campaign_summary_reports_the_step_check(falcon9) -> None:
    spec = CampaignSpec(vehicle=falcon9, bending_filter="elliptic", runs=6, seed=1,
                        dispersions=paper_dispersions(0.1), t_final_s=40.0)
    res = run_campaign(spec)
    check = res.summary()["step_check"]
    assert check["runs"] == 6 and check["verdict_flips"] == []
    assert 0.0 <= check["max_metric_change"] < 1e-2


# paper, end of Nonlinear Simulation and Conclusion: the elliptic filter stays stable to
# +-34 % of modal frequency and shape variation, the double notch to +-3 %
PAPER_THRESHOLD = {"notch": 0.03, "elliptic": 0.34}
# flexlv's bisection from [0, 0.6] halves the bracket each level, so a threshold can only be
# 0.6 k / 2^n: these are the values it finds (stable level, first unstable level) with 16
# corners + 8 seeded random runs per level, recorded when the outcome classes settled
# (docs/decisions.md #29); one run changing its verdict moves them by a bracket (>= 0.9 %)
FLEXLV_THRESHOLD = {"notch": (0.046875, 0.05625), "elliptic": (0.35625, 0.365625)}


@pytest.mark.slow
@pytest.mark.regression
@pytest.mark.parametrize("name", ["notch", "elliptic"])
def test_robustness_thresholds_linear_beside_nonlinear(falcon9, name) -> None:
    """Regression with the paper beside it. flexlv's thresholds are exactly the recorded
    bisection levels (the draws are seeded, the bisection grid is discrete, so the band is
    the value itself). Against the paper: notch +-4.7 % for its 3 %, elliptic +-35.6 % for
    its 34 %; the finding the paper draws, an elliptic tolerance an order of magnitude
    above the notch's, is checked independently of the exact numbers in test_study. The
    difference is what the paper does not publish (its mode shapes, actuator, sampling and
    run count; docs/decisions.md #29). The elliptic threshold is set at the end of the
    burn, where flexlv's control moment is largest (the linear loop at the design point
    alone tolerates 41 %); the notch's is the same at the design point (4.45 %). The
    linear threshold (corner dispersions on the linear flight loop along the trajectory)
    must lie within 5 points of the nonlinear one (measured 0.2 and 4.7)."""
    res = robustness_threshold(falcon9, name, runs_per_level=8, workers=2, tolerance=0.01)
    stable, unstable = FLEXLV_THRESHOLD[name]
    assert res.threshold_fraction == pytest.approx(stable, abs=1e-12), res.levels
    assert res.first_unstable_fraction == pytest.approx(unstable, abs=1e-12), res.levels
    assert abs(res.threshold_fraction - PAPER_THRESHOLD[name]) < 0.02  # 1.7 and 1.6 points
    rec = res.to_dict()
    assert rec["linear_threshold_fraction"] == pytest.approx(res.linear.threshold_fraction)
    assert abs(rec["linear_threshold_fraction"] - res.threshold_fraction) <= 0.05
    assert np.isfinite(rec["linear_critical_time_s"])
