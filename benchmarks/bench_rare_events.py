"""Benchmark of subset simulation against brute force (issue 31, item 3).

Falcon 9 with the double notch, its modal frequencies and shapes dispersed normally (four
factors, zero mean): with ``--sigma-common`` (default 0.025) the failure probability is
near 1e-2, which brute force measures with ``--brute`` runs (default 5,000: a Clopper-
Pearson interval of about +-30 % at that level); subset simulation estimates it with its
own interval from ``--samples`` per level (default 500). With ``--sigma-rare`` (default
0.015) it is near 1e-4, where only subset simulation is affordable: the flights it used
are the figure (issue target: at most 3,000). Both on ``--workers`` local workers, numba's
cache warm; prints one JSON object.

Usage: ``python benchmarks/bench_rare_events.py [--workers N] [--brute N] [--samples N]``.
"""

from __future__ import annotations

import argparse
import json
import time

from flexlv.campaigns.campaign import run_campaign
from flexlv.campaigns.rare_events import failure_probability
from flexlv.campaigns.spec import CampaignSpec, Dispersion
from flexlv.campaigns.statistics import clopper_pearson


def campaign(sigma: float, runs: int) -> CampaignSpec:
    return CampaignSpec(bending_filter="notch", runs=runs, seed=0, dispersions=(
        Dispersion("mode_frequencies", "normal", sigma=sigma),
        Dispersion("mode_shapes", "normal", sigma=sigma)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--brute", type=int, default=5000)
    ap.add_argument("--samples", type=int, default=500)
    ap.add_argument("--sigma-common", type=float, default=0.025)
    ap.add_argument("--sigma-rare", type=float, default=0.015)
    args = ap.parse_args()
    out: dict = {}
    t0 = time.perf_counter()
    if args.brute:
        brute = run_campaign(campaign(args.sigma_common, args.brute), workers=args.workers,
                             check_step=False)
        fails = sum(r["status"] != "ok" for r in brute.records)
        lo, hi = clopper_pearson(fails, args.brute, 0.95)
        out["brute_force"] = {"sigma": args.sigma_common, "runs": args.brute,
                              "failures": fails, "probability": fails / args.brute,
                              "interval_95": [lo, hi], "wall_s": time.perf_counter() - t0}
    for name, sigma in (("subset_common", args.sigma_common), ("subset_rare", args.sigma_rare)):
        t0 = time.perf_counter()
        r = failure_probability(campaign(sigma, 10), samples_per_level=args.samples,
                                workers=args.workers)
        out[name] = {"sigma": sigma, "probability": r.probability,
                     "interval_95": list(r.interval), "flights": r.evaluations,
                     "levels": [round(lv["threshold"], 4) for lv in r.levels],
                     "cov": r.coefficient_of_variation,
                     "wall_s": time.perf_counter() - t0}
    if args.brute:
        b, s = out["brute_force"], out["subset_common"]
        out["intervals_overlap"] = bool(s["interval_95"][0] <= b["interval_95"][1]
                                        and b["interval_95"][0] <= s["interval_95"][1])
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
