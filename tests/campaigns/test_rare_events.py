"""Subset simulation (issue 31, item 3): the estimator on closed-form failure
probabilities, the map from standard normals to the dispersions, the chains' correlation
factor, and ``flexlv montecarlo --method subset`` on Falcon 9."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import stats

from cli_helpers import run_in_process
from flexlv.campaigns.rare_events import (
    chain_correlation_factor,
    subset_simulation,
    unit_normal_to_factors,
)


@pytest.mark.parametrize(("beta", "max_flights"), [(2.326, 1500), (3.719, 3000)])
def test_subset_simulation_on_a_linear_limit_state(beta, max_flights) -> None:
    """``P(a . u >= beta) = Phi(-beta)`` for a unit vector ``a`` and ``u`` standard normal
    in 6 dimensions (1.0e-2 and 1.0e-4): over 10 seeds the mean estimate within 3
    standard errors of the truth (the estimates' spread, measured), every interval but
    at most two covering it (95 % intervals: 9.5 of 10 expected), and at most 1,500 and
    3,000 evaluations (measured about 1,100 and 2,050)."""
    a = np.ones(6) / np.sqrt(6.0)
    truth = float(stats.norm.sf(beta))
    runs = [subset_simulation(lambda u: u @ a / beta, 6, samples_per_level=500, seed=s)
            for s in range(10)]
    est = np.array([r.probability for r in runs])
    assert abs(est.mean() - truth) <= 3.0 * est.std(ddof=1) / np.sqrt(est.size)
    covered = sum(r.interval[0] <= truth <= r.interval[1] for r in runs)
    assert covered >= 8, [r.interval for r in runs]
    assert max(r.evaluations for r in runs) <= max_flights
    # the predicted coefficient of variation is the estimates' own within a factor 2
    cv = est.std(ddof=1) / est.mean()
    assert 0.5 * cv <= np.mean([r.coefficient_of_variation for r in runs]) <= 2.0 * cv


def test_the_same_seed_gives_the_same_estimate() -> None:
    def f(u):
        return u[:, 0] / 3.0

    a = subset_simulation(f, 3, samples_per_level=200, seed=5)
    b = subset_simulation(f, 3, samples_per_level=200, seed=5)
    assert a.probability == b.probability and a.evaluations == b.evaluations
    np.testing.assert_array_equal(a.samples, b.samples)


def test_standard_normals_map_onto_the_dispersions() -> None:
    u = np.random.default_rng(1).standard_normal((4000, 2))
    x = unit_normal_to_factors(u, [("normal", 0.1, 0.02), ("uniform", 0.05, 0.0)])
    np.testing.assert_allclose(x[:, 0], 0.1 + 0.02 * u[:, 0])
    assert np.all(np.abs(x[:, 1]) <= 0.05)
    assert stats.kstest(x[:, 1], stats.uniform(loc=-0.05, scale=0.1).cdf).pvalue > 0.01


def test_chain_correlation_factor_limits() -> None:
    """Au and Beck eq. (29): independent indicators give gamma near 0; chains whose
    states never change give ``gamma = n_steps - 1`` (every state repeats its seed)."""
    rng = np.random.default_rng(2)
    iid = rng.uniform(size=(200, 10)) < 0.3
    assert abs(chain_correlation_factor(iid, float(iid.mean()))) < 0.3
    frozen = np.repeat(rng.uniform(size=(200, 1)) < 0.3, 10, axis=1)
    assert chain_correlation_factor(frozen, float(frozen.mean())) == pytest.approx(9.0, rel=0.05)


def test_montecarlo_method_subset_on_falcon9(tmp_path) -> None:
    """The command a user types: Falcon 9's double notch at +-6 % (beyond its threshold,
    so failures are common: one level), 20 samples per level; summary.json says the
    method and how the interval was made. ``--resume`` is refused for it."""
    out = tmp_path / "ss"
    code, stdout, err = run_in_process("montecarlo", "--method", "subset", "--filter", "notch",
                                       "--spread", "0.06", "--runs", "20", "--workers", "1",
                                       "--out", str(out))
    assert code == 0, err
    rec = json.loads((out / "summary.json").read_text())
    assert rec["method"].startswith("subset simulation")
    assert "Au and Beck" in rec["interval_method"]
    assert 0.0 < rec["failure_probability"] <= 1.0
    lo, hi = rec["interval"]
    assert lo <= rec["failure_probability"] <= hi
    assert rec["flights"] >= 20 and "failure probability" in stdout
    code, _, err = run_in_process("montecarlo", "--method", "subset", "--resume", "--spread",
                                  "0.06", "--runs", "20", "--out", str(out))
    assert code == 2 and "--resume" in err
