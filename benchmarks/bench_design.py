"""Benchmark of ``flexlv design`` (issue 29): the Falcon 9 elliptic filter and gain factors
designed for the widest stable modal dispersion with 6 dB / 30 deg met at every judged time
(``flexlv design --objective dispersion``: differential evolution, 15 generations),
median of several runs, the linearisation and the verification flights (nominal,
turbulence, 16 corners) included (as the user waits for them), numba's cache warm.

Target: at most 5 minutes on the 2-core machine. Usage: ``python
benchmarks/bench_design.py [--runs N]``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import flexlv


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    v = flexlv.prepare_vehicle("falcon9")
    flexlv.simulate(v, flexlv.SimulationOptions(t_final=0.5))  # compile / load the core
    walls, last = [], None
    for _ in range(args.runs):
        t0 = time.perf_counter()
        last = flexlv.design_filter(v, structure="elliptic", objective="dispersion",
                                    maxiter=15)
        walls.append(time.perf_counter() - t0)
    median = statistics.median(walls)
    corners = last.verification.get("corners", {})
    print(f"falcon9 design (elliptic + gains, objective dispersion, 15 generations): median "
          f"{median:.1f} s of {args.runs} ({', '.join(f'{w:.1f}' for w in walls)}); "
          f"{last.evaluations} evaluations; requirements "
          f"{'met' if last.after.passed else 'NOT met'}, smallest slack "
          f"{100 * last.after.min_slack:+.0f} %; linear stable dispersion +-"
          f"{100 * last.stable_dispersion_after:.1f} %; corner flights "
          f"{corners.get('ok')}/{corners.get('flights')} ok")


if __name__ == "__main__":
    main()
