"""Benchmark: ``flexlv screen --filter elliptic --cases 100000 --spread 0.34`` end to end.

The command as a user runs it (a fresh process each repeat: imports, vehicle preparation,
the linearisation along the trajectory, the screen of every case, the threshold bisected
on the screen, the confirmation flights, screen.json, cases.parquet and the figures; the
numba cache warm). Target: under 60 s on a 2-core machine. Median of ``--repeats`` runs;
the machine's load average before and after each is recorded (the time is shared with
whatever else runs).

Each run's peak resident memory is read from ``/usr/bin/time -v`` (the job's process and
its threads). ``--cases`` takes several sizes (``--cases 100000 1000000``: memory flat in
the number of cases, time linear); ``--ratio`` adds the 20,000-case run at +-2 % and at
+-30 % on ``--ratio-vehicle`` (the refinement's cost where many cases sit near the
boundary).

Run: ``python benchmarks/bench_screen.py [--cases N ...] [--filter F] [--spread X]
[--repeats R] [--vehicle V] [--ratio] [--ratio-vehicle V]``; prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def one_run(cases: int, filt: str, spread: float, vehicle: str = "falcon9") -> dict:
    """One screen in a fresh process: wall time [s], peak resident memory [MB] and the
    job's stage times."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "screen"
        load0 = os.getloadavg()[0]
        cmd = [sys.executable, "-m", "flexlv.cli.main", "screen", "--vehicle", vehicle,
               "--filter", filt, "--cases", str(cases), "--spread", str(spread),
               "--out", str(out)]
        timer = ["/usr/bin/time", "-v"] if Path("/usr/bin/time").exists() else []
        start = time.perf_counter()
        p = subprocess.run(timer + cmd, check=True, capture_output=True, text=True)
        wall = time.perf_counter() - start
        rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", p.stderr)
        d = json.loads((out / "screen.json").read_text())
        return {"wall_s": wall, "peak_rss_mb": int(rss.group(1)) / 1024 if rss else None,
                "load_before": load0, "load_after": os.getloadavg()[0],
                "stages_s": d["job_timings_s"], "screen_stages_s": d["timings_s"],
                "stable_fraction": d["stable_fraction"],
                "refined_cases": d["definition"]["refined_cases"],
                "threshold_fraction": d["threshold_fraction"],
                "confirmation": [d["confirmation"]["agreed"], d["confirmation"]["flown"]]}


def summary(runs: list[dict]) -> dict:
    """Median wall time and the largest peak memory of repeated runs."""
    walls = [r["wall_s"] for r in runs]
    return {"median_wall_s": statistics.median(walls), "walls_s": walls,
            "peak_rss_mb": max((r["peak_rss_mb"] or 0.0) for r in runs), "runs": runs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, nargs="+", default=[100_000])
    ap.add_argument("--filter", default="elliptic")
    ap.add_argument("--spread", type=float, default=0.34)
    ap.add_argument("--vehicle", default="falcon9")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ratio", action="store_true",
                    help="also 20,000 cases at +-2 %% and +-30 %% on --ratio-vehicle")
    ap.add_argument("--ratio-vehicle", default="titan2")
    ap.add_argument("--ratio-filter", default=None)
    a = ap.parse_args()
    sizes = {}
    for n in a.cases:
        # a million cases once or twice is enough
        reps = a.repeats if n <= 200_000 else min(a.repeats, 2)
        sizes[str(n)] = summary([one_run(n, a.filter, a.spread, a.vehicle)
                                 for _ in range(reps)])
    result = {"benchmark": "flexlv screen", "filter": a.filter, "spread": a.spread,
              "vehicle": a.vehicle, "sizes": sizes, "target_s": 60.0,
              "cores": os.cpu_count(), "machine": platform.platform()}
    if len(sizes) > 1:
        rss = [s["peak_rss_mb"] for s in sizes.values()]
        result["peak_rss_spread"] = max(rss) / min(rss) - 1.0
    if a.ratio:
        filt = a.ratio_filter or a.filter
        near = summary([one_run(20_000, filt, 0.02, a.ratio_vehicle)
                        for _ in range(a.repeats)])
        wide = summary([one_run(20_000, filt, 0.30, a.ratio_vehicle)
                        for _ in range(a.repeats)])
        result["ratio"] = {"vehicle": a.ratio_vehicle, "filter": filt, "cases": 20_000,
                           "spread_0.02": near, "spread_0.30": wide,
                           "ratio": near["median_wall_s"] / wide["median_wall_s"],
                           "target": 2.0}
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
