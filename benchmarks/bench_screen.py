"""Benchmark: ``flexlv screen --filter elliptic --cases 100000 --spread 0.34`` end to end.

The command as a user runs it (a fresh process each repeat: imports, vehicle preparation,
the linearisation along the trajectory, the screen of every case, the threshold bisected
on the screen, the confirmation flights, screen.json, cases.parquet and the figures; the
numba cache warm). Target: under 60 s on a 2-core machine. Median of ``--repeats`` runs;
the machine's load average before and after each is recorded (the time is shared with
whatever else runs).

Run: ``python benchmarks/bench_screen.py [--cases N] [--filter F] [--spread X]
[--repeats R]``; prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def one_run(cases: int, filt: str, spread: float) -> dict:
    """One screen in a fresh process: wall time [s] and the job's stage times."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "screen"
        load0 = os.getloadavg()[0]
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "flexlv.cli.main", "screen", "--filter", filt,
                        "--cases", str(cases), "--spread", str(spread), "--out", str(out)],
                       check=True, capture_output=True)
        wall = time.perf_counter() - start
        d = json.loads((out / "screen.json").read_text())
        return {"wall_s": wall, "load_before": load0, "load_after": os.getloadavg()[0],
                "stages_s": d["job_timings_s"], "stable_fraction": d["stable_fraction"],
                "threshold_fraction": d["threshold_fraction"],
                "confirmation": [d["confirmation"]["agreed"], d["confirmation"]["flown"]]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=100_000)
    ap.add_argument("--filter", default="elliptic")
    ap.add_argument("--spread", type=float, default=0.34)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    runs = [one_run(a.cases, a.filter, a.spread) for _ in range(a.repeats)]
    walls = [r["wall_s"] for r in runs]
    print(json.dumps({"benchmark": "flexlv screen", "cases": a.cases, "filter": a.filter,
                      "spread": a.spread, "median_wall_s": statistics.median(walls),
                      "walls_s": walls, "target_s": 60.0, "cores": os.cpu_count(),
                      "machine": platform.platform(), "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
