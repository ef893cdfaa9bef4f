"""Rare-failure probabilities by subset simulation (issue 31, item 3).

A requirement such as 0.99865 at 90 % confidence needs about 1,700 clean runs by brute
force, and a failure probability of 1e-4 about 1e5 runs to be seen at all. Subset
simulation (Au and Beck, "Estimation of small failure probabilities in high dimensions
by subset simulation", Probabilistic Engineering Mechanics 16, 2001) writes the small
probability as a product of larger conditional ones, ``P_f = P(F_1) prod_j P(F_(j+1) |
F_j)``, with nested events ``F_j = {b(u) >= c_j}`` on the flight's badness ``b``
(:func:`flexlv.campaigns.worst_case.badness`; failure is ``b >= 1``) and thresholds
chosen so that each conditional probability is ``p0`` (0.1): ``N`` samples per level,
the ``p0 N`` largest seeding Markov chains (component-wise "modified Metropolis" in the
standard normal space, Au and Beck section 4) that fill the next level.

The dispersions are mapped from independent standard normals ``u``: a normal dispersion
is ``mean + sigma u``, a uniform one ``h (2 Phi(u) - 1)`` on ``[-h, h]`` (the corners of
a box are not special here: every draw is random).

The interval: the estimator's coefficient of variation ``delta`` is Au and Beck's eq.
(29)-(30), ``delta^2 = sum_j (1 - p_j) / (p_j N) (1 + gamma_j)``, with ``gamma_j`` from the
correlation of the failure indicators along the chains of level ``j``; the interval is
``P_f exp(+-z delta)`` (the estimate is a product of level estimates, so its logarithm is
the sum that is nearly normal), ``z`` the normal quantile of the confidence. Written
here rather than taken from OpenTURNS or UQpy: the algorithm is 60 lines, and it must
evaluate each step's chains as one batch of flights on the campaign executor (local
pool or Dask), which those libraries' sequential model calls do not allow.

The badness of an ok flight carries the linear surrogate's growth rate where the screen
carries the campaign's dispersions (:func:`flexlv.campaigns.worst_case.badness`): near a
bending loop's boundary every nonlinear measure is still the nominal's (no oscillation
has grown yet), so the levels have nothing to climb on; the frozen-time growth rate of
the oscillatory roots rises smoothly there. The failure event is unchanged (a flight not
ok), so the estimator is unchanged; only its efficiency depends on the surrogate.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from flexlv.campaigns.factors import dispersion_factors
from flexlv.campaigns.runs import campaign_setup_of
from flexlv.campaigns.spec import CampaignSpec
from flexlv.campaigns.surrogate import linear_surrogate
from flexlv.campaigns.worst_case import (
    badness_limits,
    campaign_pool,
    fly_points,
    score_with_surrogate,
)
from flexlv.validation import checked_arguments

__all__ = ["SubsetResult", "chain_correlation_factor", "failure_probability",
           "random_factors", "subset_simulation", "unit_normal_to_factors"]


def unit_normal_to_factors(u: np.ndarray, kinds: list[tuple[str, float, float]]
                           ) -> np.ndarray:
    """Dispersion factor values from independent standard normals (module docstring).

    Parameters
    ----------
    u : ndarray (n, d)
        Standard normal samples.
    kinds : list of (str, float, float)
        Per factor: ``("normal", mean, sigma)`` or ``("uniform", half_width, 0)``.
    """
    u = np.atleast_2d(np.asarray(u, float))
    out = np.empty_like(u)
    for j, (kind, a, b) in enumerate(kinds):
        out[:, j] = a + b * u[:, j] if kind == "normal" else a * (2.0 * stats.norm.cdf(
            u[:, j]) - 1.0)
    return out


@dataclass(frozen=True)
class SubsetResult:
    """A subset-simulation estimate of ``P(b >= threshold)``.

    Attributes
    ----------
    probability : float
        The estimate of the failure probability.
    interval : (float, float)
        Its interval at ``confidence`` (module docstring).
    coefficient_of_variation : float
        ``delta`` (Au and Beck eq. 29-30).
    levels : tuple of dict
        Per level: threshold, conditional probability, ``gamma``.
    evaluations : int
        Performance-function evaluations (flights) used.
    samples : ndarray
        Every sample's badness in evaluation order.
    """

    probability: float
    interval: tuple[float, float]
    coefficient_of_variation: float
    confidence: float
    levels: tuple[dict, ...]
    evaluations: int
    samples: np.ndarray = field(repr=False)
    wall_time_s: float = field(default=0.0, compare=False)

    def to_dict(self) -> dict:
        """JSON-able record."""
        return {"method": "subset simulation (Au and Beck 2001, modified Metropolis)",
                "failure_probability": self.probability,
                "interval": list(self.interval), "confidence": self.confidence,
                "interval_method": "P exp(+-z delta), delta^2 = sum (1 - p_j) / (p_j N) "
                                   "(1 + gamma_j) (Au and Beck eq. 29-30)",
                "coefficient_of_variation": self.coefficient_of_variation,
                "levels": list(self.levels), "flights": self.evaluations,
                "wall_time_s": self.wall_time_s}


def chain_correlation_factor(indicators: np.ndarray, p: float) -> float:
    """Au and Beck's eq. (29): the correlation factor ``gamma`` of the failure indicators
    along the chains of one level.

    Parameters
    ----------
    indicators : ndarray of bool (n_chains, n_steps)
        Whether each state of each chain lies in the next event.
    p : float
        That event's estimated conditional probability.
    """
    nc, ns = indicators.shape
    n = nc * ns
    if p <= 0.0 or p >= 1.0 or ns < 2:
        return 0.0
    var = p * (1.0 - p)
    g = 0.0
    for k in range(1, ns):
        r = float(np.sum(indicators[:, :ns - k] * indicators[:, k:])) / (n - k * nc) - p * p
        g += 2.0 * (1.0 - k * nc / n) * r / var
    return max(g, 0.0)


def subset_simulation(evaluate: Callable[[np.ndarray], np.ndarray], dimension: int, *,
                      samples_per_level: int = 500, p0: float = 0.1,
                      threshold: float = 1.0, seed: int = 0, max_levels: int = 10,
                      proposal_sigma: float = 1.0, confidence: float = 0.95
                      ) -> SubsetResult:
    """Estimate ``P(evaluate(u) >= threshold)`` for ``u`` standard normal (module
    docstring).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(u (k, d)) -> values (k,)``, called with batches.
    dimension : int
        ``d``.
    samples_per_level : int, optional
        ``N`` (``p0 N`` and ``1 / p0`` must be integers).
    p0 : float, optional
        Conditional probability of each level (default 0.1).
    threshold : float, optional
        Failure at ``value >= threshold``.
    seed : int, optional
        Seed of the samples and the chains (deterministic for it).
    max_levels : int, optional
        Levels at most (then the estimate is an upper bound of sorts: reported as is).
    proposal_sigma : float, optional
        Standard deviation of the component-wise proposal (1: Au and Beck's choice).
    confidence : float, optional
        Confidence of the interval.
    """
    start = time.perf_counter()
    n = int(samples_per_level)
    n_seeds = int(round(p0 * n))
    steps = int(round(1.0 / p0))
    if n_seeds < 1 or n_seeds * steps != n:
        raise ValueError("subset simulation: p0 N and 1 / p0 must be integers")
    rng = np.random.default_rng(seed)
    u = rng.standard_normal((n, dimension))
    b = np.asarray(evaluate(u), float)
    used = n
    history = [b.copy()]
    levels: list[dict] = []
    prob = 1.0
    delta2 = 0.0
    chains_ind: np.ndarray | None = None
    for level in range(max_levels):
        order = np.argsort(-b, kind="stable")
        c = float(b[order[n_seeds - 1]])  # the (1 - p0) quantile
        if c >= threshold or level == max_levels - 1:
            fails = b >= threshold
            p_last = float(np.mean(fails))
            gamma = (0.0 if chains_ind is None
                     else chain_correlation_factor(chains_ind >= threshold, p_last))
            prob *= p_last
            if p_last > 0.0:
                delta2 += (1.0 - p_last) / (p_last * n) * (1.0 + gamma)
            levels.append({"threshold": threshold, "conditional_probability": p_last,
                           "gamma": gamma, "samples": n})
            break
        gamma = 0.0 if chains_ind is None else chain_correlation_factor(chains_ind >= c, p0)
        prob *= p0
        delta2 += (1.0 - p0) / (p0 * n) * (1.0 + gamma)
        levels.append({"threshold": c, "conditional_probability": p0, "gamma": gamma,
                       "samples": n})
        # modified Metropolis: each seed's chain of 1 / p0 states conditional on b >= c
        cur_u, cur_b = u[order[:n_seeds]].copy(), b[order[:n_seeds]].copy()
        new_u, new_b = [cur_u.copy()], [cur_b.copy()]
        for _ in range(steps - 1):
            cand = cur_u + proposal_sigma * rng.standard_normal(cur_u.shape)
            ratio = np.exp(0.5 * (cur_u ** 2 - cand ** 2))
            keep = rng.uniform(size=cur_u.shape) < np.minimum(1.0, ratio)
            cand = np.where(keep, cand, cur_u)
            moved = np.any(keep, axis=1)
            vals = cur_b.copy()
            if np.any(moved):
                vals[moved] = np.asarray(evaluate(cand[moved]), float)
                used += int(moved.sum())
            inside = vals >= c
            cur_u = np.where(inside[:, None], cand, cur_u)
            cur_b = np.where(inside, vals, cur_b)
            new_u.append(cur_u.copy())
            new_b.append(cur_b.copy())
        u = np.concatenate(new_u)  # (n, d): step-major
        b = np.concatenate(new_b)
        chains_ind = np.stack(new_b, axis=1)  # (n_seeds, steps) of badness
        history.append(b.copy())
    delta = math.sqrt(delta2)
    z = float(stats.norm.ppf(0.5 + 0.5 * confidence))
    interval = (prob * math.exp(-z * delta), prob * math.exp(z * delta)) if prob > 0 else (
        0.0, float(p0 ** len(levels)))
    return SubsetResult(probability=prob, interval=interval, coefficient_of_variation=delta,
                        confidence=confidence, levels=tuple(levels), evaluations=used,
                        samples=np.concatenate(history),
                        wall_time_s=time.perf_counter() - start)


def random_factors(spec: CampaignSpec) -> list[tuple[str, tuple[str, float, float]]]:
    """The campaign's random factors: column and ``(kind, a, b)`` for
    :func:`unit_normal_to_factors` (normal: mean, sigma; uniform: half-width); list and
    engine-out dispersions are refused by name.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    """
    setup = campaign_setup_of(spec)
    out = []
    for d in setup.spec.dispersions:
        if d.distribution == "list" or d.name == "engine_out":
            raise ValueError(f"subset simulation: dispersion {d.name!r} ({d.distribution}) "
                             "has no density in a standard normal space; give normal or "
                             "uniform dispersions")
        kind = (("normal", float(d.mean), float(d.sigma)) if d.distribution == "normal"
                else ("uniform", float(d.half_width), 0.0))
        out.extend((f.column, kind) for f in dispersion_factors(
            d, setup.n_modes_per_plane, setup.n_engines))
    return out


@checked_arguments(minimum={"samples_per_level": 10, "seed": 0, "workers": 1,
                            "max_levels": 1})
def failure_probability(spec: CampaignSpec, *, samples_per_level: int = 500,
                        p0: float = 0.1, seed: int = 0, workers: int = 1, scheduler=None,
                        confidence: float = 0.95, linear: bool = True,
                        max_levels: int = 10) -> SubsetResult:
    """The probability that a flight of the campaign is not ok, by subset simulation on
    nonlinear flights (module docstring): failure is a badness of 1 or more
    (:func:`flexlv.campaigns.worst_case.badness`), each Markov-chain step of every chain
    one batch of flights on the executor.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign (normal and uniform dispersions).
    samples_per_level : int, optional
        ``N`` (default 500).
    p0 : float, optional
        Conditional probability per level (default 0.1).
    seed : int, optional
        Seed of the samples and chains.
    workers : int, optional
        Local worker processes.
    scheduler : str or distributed.Client, optional
        Dask scheduler.
    confidence : float, optional
        Confidence of the interval (default 0.95).
    linear : bool, optional
        Order the ok flights by the linear surrogate's growth rate too, where it carries
        dispersions of the campaign (default True; :func:`flexlv.campaigns.worst_case.
        score_with_surrogate`): failure is still the nonlinear verdict, but the levels
        between find their way to it where the nonlinear measures stay the nominal's.
    max_levels : int, optional
        Levels at most (default 10: a probability down to about ``p0^10``).
    """
    factors = random_factors(spec)
    columns = [c for c, _ in factors]
    kinds = [k for _, k in factors]
    base = spec.to_dict()
    surrogate = linear_surrogate(spec, columns=columns) if linear else None
    limits = badness_limits(campaign_setup_of(spec))
    with campaign_pool(spec, workers, scheduler) as pool:
        def evaluate(u: np.ndarray) -> np.ndarray:
            x = unit_normal_to_factors(u, kinds)
            recs = fly_points(base, x, columns, workers=workers, scheduler=scheduler,
                              pool=pool)
            return score_with_surrogate(recs, x, columns, surrogate, limits)

        return subset_simulation(evaluate, len(columns), samples_per_level=samples_per_level,
                                 p0=p0, seed=seed, confidence=confidence,
                                 max_levels=max_levels)
