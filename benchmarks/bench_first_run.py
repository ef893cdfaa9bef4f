"""Benchmark: the first `flexlv simulate` with numba's cache empty, and the second.

Each repeat points numba's cache at a fresh empty directory (``NUMBA_CACHE_DIR``: the
package's ``cache=True`` functions write there instead of ``__pycache__`` beside the
sources), runs ``flexlv simulate`` (the default Falcon 9 flight, elliptic filter: the
flight, its CSV and netCDF files and three plots), then runs it again on the cache the
first run wrote. Wall time and CPU time (user + sys of the command and its children: the
first run compiles on two processes, docs/decisions.md #89) of each; medians of the
repeats; the load average beside them (the machine is shared: CPU time moves less with
the other work than wall time).

Run: ``python benchmarks/bench_first_run.py [--repeats 3] [--json out.json]``.
Target (issue 32): the first run <= 20 s wall, the second <= 5 s, on the idle 2-core
machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def _flexlv() -> list[str]:
    exe = Path(sys.executable).with_name("flexlv")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "flexlv.cli.main"]


def timed_run(cache_dir: str, out: str) -> dict:
    """One ``flexlv simulate`` with numba's cache in ``cache_dir``: wall [s], CPU [s]."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    start = time.perf_counter()
    subprocess.run([*_flexlv(), "-q", "simulate", "--out", out, "--overwrite"], env=env,
                   check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "load_1min_before": load}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    first, second = [], []
    for i in range(args.repeats):
        root = tempfile.mkdtemp(prefix="flexlv-first-run-")
        try:
            cache, out = os.path.join(root, "numba"), os.path.join(root, "out")
            os.mkdir(cache)
            first.append(timed_run(cache, out))
            second.append(timed_run(cache, out))
        finally:
            shutil.rmtree(root, ignore_errors=True)
        print(f"repeat {i + 1}: first {first[-1]['wall_s']:.1f} s wall "
              f"{first[-1]['cpu_s']:.1f} s CPU (load {first[-1]['load_1min_before']:.2f}); "
              f"second {second[-1]['wall_s']:.1f} s wall {second[-1]['cpu_s']:.1f} s CPU "
              f"(load {second[-1]['load_1min_before']:.2f})", flush=True)

    def med(runs: list[dict], key: str) -> float:
        return statistics.median(r[key] for r in runs)

    report = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores python "
                   f"{platform.python_version()}",
        "first_run_wall_median_s": med(first, "wall_s"),
        "first_run_cpu_median_s": med(first, "cpu_s"),
        "second_run_wall_median_s": med(second, "wall_s"),
        "second_run_cpu_median_s": med(second, "cpu_s"),
        "first": first,
        "second": second,
        "load_1min_after": os.getloadavg()[0],
    }
    print(f"first run: {report['first_run_wall_median_s']:.1f} s wall, "
          f"{report['first_run_cpu_median_s']:.1f} s CPU (median of {args.repeats}; target "
          f"<= 20 s wall); second: {report['second_run_wall_median_s']:.1f} s wall, "
          f"{report['second_run_cpu_median_s']:.1f} s CPU (target <= 5 s)")
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
