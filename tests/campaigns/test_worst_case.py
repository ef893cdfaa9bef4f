"""Worst-case search (issue 31, item 1): CMA-ES on a function with a known maximum and on
one with a narrow failure region random runs miss, the badness scale, the box refused when
it is not one, and the Falcon 9 search deterministic on one and two workers and through
the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cli_helpers import run_in_process
from flexlv.campaigns.spec import CampaignSpec, Dispersion, paper_dispersions
from flexlv.campaigns.worst_case import badness, check_box, cma_search, worst_case_search

X_STAR = np.array([0.3, -0.7, 0.5, 0.9, -0.2])


def test_cma_search_finds_a_known_maximum_deterministically() -> None:
    """``-|x - x*|^2`` on [-1, 1]^5: the best of 300 evaluations within 0.05 of x* in
    every coordinate (CMA-ES converges linearly on a sphere: about 1e-3 here), the same
    trace for the same seed."""
    def f(x: np.ndarray) -> np.ndarray:
        return -np.sum((x - X_STAR) ** 2, axis=1)

    lo, hi = -np.ones(5), np.ones(5)
    a = cma_search(f, lo, hi, 300, seed=4)
    b = cma_search(f, lo, hi, 300, seed=4)
    assert a.values.size == 300
    np.testing.assert_array_equal(a.values, b.values)
    best = a.points[int(np.argmax(a.values))]
    np.testing.assert_allclose(best, X_STAR, atol=0.05)
    assert np.all(a.points >= lo) and np.all(a.points <= hi)


def test_the_search_finds_a_narrow_failure_region_random_runs_miss() -> None:
    """Failure (badness 1.5) only inside a ball of radius 0.08 about x* in [-1, 1]^6, a
    smooth approach outside it (``0.9 exp(-|x - x*|^2 / 0.5)``): the ball is ``(pi^3 / 6)
    0.08^6 / 2^6 = 2.1e-8`` of the box, so 300 random runs find it with probability 6e-6
    (none here), while the search climbs the approach and lands in it within 300."""
    centre = np.array([0.6, -0.6, 0.6, -0.6, 0.6, -0.6])

    def f(x: np.ndarray) -> np.ndarray:
        r2 = np.sum((x - centre) ** 2, axis=1)
        return np.where(r2 < 0.08 ** 2, 1.5, 0.9 * np.exp(-r2 / 0.5))

    lo, hi = -np.ones(6), np.ones(6)
    found = cma_search(f, lo, hi, 300, seed=0)
    assert found.values.max() > 1.0
    first = int(np.argmax(found.values > 1.0)) + 1
    assert first <= 300
    random = np.random.default_rng(0).uniform(lo, hi, size=(300, 6))
    assert f(random).max() < 1.0
    assert math.pi ** 3 / 6 * 0.08 ** 6 / 2 ** 6 == pytest.approx(2.1e-8, rel=0.05)


def test_badness_orders_failures_above_every_ok_flight() -> None:
    """0 at the nominal flight, 1 at a bound, failures above every ok flight."""
    limits = {"amplitude_ratio": 20.0, "reference_amplitude": 1e-4, "max_error_deg": 30.0,
              "gimbal_limit_deg": 5.0, "nominal_error_deg": 0.25, "nominal_gimbal_deg": 0.5}
    nominal = {"status": "ok", "max_roll_error_deg": 0.0, "max_pitch_error_deg": 0.25,
               "max_yaw_error_deg": 0.1, "max_gimbal_deg": 0.5, "oscillation_amplitude": 1e-4}
    assert badness(nominal, limits) == 0.0
    ok = nominal | {"max_pitch_error_deg": 3.0, "max_gimbal_deg": 1.0}
    # 1 - exp(-p), p the largest of (3 - 0.25) / 29.75 and (1 - 0.5) / 4.5
    assert badness(ok, limits) == pytest.approx(1.0 - math.exp(-0.5 / 4.5))
    near = nominal | {"oscillation_amplitude": 1.9e-3}  # 19 times the nominal: close to 20
    assert badness(near, limits) == pytest.approx(1.0 - 19.0 ** (-1.0 / math.log(20.0)))
    beyond = nominal | {"oscillation_amplitude": 4e-3}  # 40 times, yet ok: still below 1
    assert badness(near, limits) < badness(beyond, limits) < 1.0
    # the envelope's growth rate from the nominal's decay (-0.08 1/s) to the divergence
    # criterion (0.1 1/s): a flight near the stability boundary decays at only 0.006 1/s
    growth = limits | {"nominal_growth_per_s": -0.08, "growth_limit_per_s": 0.1}
    slow = nominal | {"growth_rate_per_s": -0.006}
    assert badness(slow, growth) == pytest.approx(1.0 - math.exp(-0.074 / 0.18))
    # the linear surrogate's oscillatory growth rate, from the nominal loops' (-0.36 1/s,
    # Falcon 9's notch) to 0, the frozen-time boundary: 1 - 1/e there, still below 1 past it
    linear = limits | {"nominal_linear_growth_per_s": -0.36}
    assert badness(nominal | {"linear_growth_per_s": -0.36}, linear) == 0.0
    half = nominal | {"linear_growth_per_s": -0.18}
    edge = nominal | {"linear_growth_per_s": 0.0}
    past = nominal | {"linear_growth_per_s": 0.05}
    assert badness(half, linear) == pytest.approx(1.0 - math.exp(-0.5))
    assert badness(edge, linear) == pytest.approx(1.0 - math.exp(-1.0))
    assert badness(edge, linear) < badness(past, linear) < 1.0
    assert badness(past, limits) == 0.0  # without the surrogate's nominal: not counted
    early = {"status": "diverged", "onset_s": 20.0, "t_end_s": 100.0}
    late = {"status": "limit_cycle", "onset_s": 90.0, "t_end_s": 165.0}
    assert badness(early, limits) == pytest.approx(1.8)
    assert 1.0 < badness(late, limits) < badness(early, limits)


def test_a_campaign_that_is_not_a_box_is_refused_by_name() -> None:
    spec = CampaignSpec(runs=4, dispersions=(
        Dispersion("mode_frequencies", "list", values=(0.0, 0.1)),))
    with pytest.raises(ValueError, match="mode_frequencies"):
        check_box(spec)
    assert check_box(CampaignSpec(runs=4, dispersions=paper_dispersions(0.05))) == 4


@pytest.mark.slow
def test_falcon9_search_is_the_same_on_one_and_two_workers_and_the_cli(tmp_path) -> None:
    """Falcon 9, double notch, +-6 % on modal frequencies and shapes (beyond its +-4.7 %
    threshold): 12 flights find a failing combination, identically with one worker and
    through ``flexlv worst-case`` on two (each generation one batch)."""
    spec = CampaignSpec(bending_filter="notch", runs=4, seed=0,
                        dispersions=paper_dispersions(0.06))
    # a short linear stage (60 surrogate evaluations): the test is the determinism and the
    # command, not the surrogate's convergence
    one = worst_case_search(spec, budget=12, seed=3, workers=1, linear_budget=60)
    assert one.worst["status"] != "ok" and one.worst["badness"] > 1.0
    assert one.trace.values.size == 12
    # the linear stage's worst point is the first flight (generation -1), and fails here
    assert one.trace.generation[0] == -1 and one.linear["evaluations"] == 60
    assert one.linear["worst_growth_per_s"] > 0.0 > one.linear["nominal_growth_per_s"]
    out = tmp_path / "wc"
    code, stdout, err = run_in_process("worst-case", "--filter", "notch", "--spread", "0.06",
                                       "--budget", "12", "--seed", "3", "--monte-carlo", "4",
                                       "--linear-budget", "60",
                                       "--workers", "2", "--json", "--out", str(out))
    assert code == 0, err
    rec = json.loads((out / "worst_case.json").read_text())
    assert rec["evaluations"] == 12 and rec["found_failure"]
    assert rec["convergence"]["best_badness"] == pytest.approx(
        list(np.maximum.accumulate(one.trace.values)), abs=0.0)
    for column in one.columns:
        assert rec["worst"][column] == one.worst[column]
    assert rec["monte_carlo"]["runs"] == 4
    lines = (out / "worst_case_flight.csv").read_text().splitlines()
    assert lines[0].startswith("t_s,") and len(lines) > 100
    assert (out / "worst_case_search.png").stat().st_size > 10_000
    assert json.loads(stdout)["out"] == str(out)
