"""Benchmark: the first `flexlv simulate` with numba's cache empty, and the second.

Each repeat points numba's cache at a fresh empty directory (``NUMBA_CACHE_DIR``: the
package's ``cache=True`` functions write there instead of ``__pycache__`` beside the
sources), runs ``flexlv simulate`` (the default Falcon 9 flight, elliptic filter: the
flight, its CSV and netCDF files and three plots), then runs it again on the cache the
first run wrote. Wall time and CPU time (user + sys of the command and its children: the
first run compiles on two processes, docs/decisions.md #89) of each; medians of the
repeats; the load average beside them (the machine is shared: CPU time moves less with
the other work than wall time).

``--peer REV`` times the code of git revision ``REV`` the same way, interleaved repeat by
repeat with the working tree's (its sources exported by ``git archive`` into a temporary
folder put first on ``PYTHONPATH``, each side with its own empty cache per repeat; the
side that goes first alternates), so that a shared machine's load falls on both alike;
``--src FOLDER`` times the package in that source folder instead of the installed one.

Run: ``python benchmarks/bench_first_run.py [--repeats 3] [--peer HEAD~1] [--src FOLDER]
[--json out.json]``.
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

ROOT = Path(__file__).resolve().parents[1]


def _flexlv() -> list[str]:
    exe = Path(sys.executable).with_name("flexlv")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "flexlv.cli.main"]


def timed_run(cache_dir: str, out: str, src: Path | None = None) -> dict:
    """One ``flexlv simulate`` with numba's cache in ``cache_dir`` (the package from
    ``src`` when given): wall [s], CPU [s], load average before."""
    env = dict(os.environ, NUMBA_CACHE_DIR=cache_dir)
    if src is not None:
        env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    start = time.perf_counter()
    subprocess.run([*_flexlv(), "-q", "simulate", "--out", out, "--overwrite"], env=env,
                   check=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "load_1min_before": load}


def _repeat(src: Path | None) -> tuple[dict, dict]:
    """The first run on a fresh empty cache, then the second on the cache it wrote."""
    root = tempfile.mkdtemp(prefix="flexlv-first-run-")
    try:
        cache, out = os.path.join(root, "numba"), os.path.join(root, "out")
        os.mkdir(cache)
        return timed_run(cache, out, src), timed_run(cache, out, src)
    finally:
        shutil.rmtree(root, ignore_errors=True)


def _summary(first: list[dict], second: list[dict]) -> dict:
    def med(runs: list[dict], key: str) -> float:
        return statistics.median(r[key] for r in runs)

    return {"first_run_wall_median_s": med(first, "wall_s"),
            "first_run_cpu_median_s": med(first, "cpu_s"),
            "second_run_wall_median_s": med(second, "wall_s"),
            "second_run_cpu_median_s": med(second, "cpu_s"),
            "first": first, "second": second}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--peer", default=None, metavar="REV",
                        help="also time git revision REV, interleaved")
    parser.add_argument("--src", type=Path, default=None,
                        help="time the package in this source folder instead of the "
                             "installed one (e.g. a clean export of a commit)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="flexlv-first-run-peer-") as tmp:
        sides: dict[str, Path | None] = {
            "working tree" if args.src is None else str(args.src): args.src}
        if args.peer:
            peer_root = Path(tmp) / "peer"
            peer_root.mkdir()
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.peer],
                                     check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", str(peer_root)], input=archive, check=True)
            sides[f"peer {args.peer}"] = peer_root / "src"
        runs: dict[str, tuple[list[dict], list[dict]]] = {name: ([], []) for name in sides}
        for i in range(args.repeats):
            order = list(sides.items())
            for name, src in order if i % 2 == 0 else order[::-1]:
                first, second = _repeat(src)
                runs[name][0].append(first)
                runs[name][1].append(second)
                print(f"repeat {i + 1}, {name}: first {first['wall_s']:.1f} s wall "
                      f"{first['cpu_s']:.1f} s CPU (load {first['load_1min_before']:.2f}); "
                      f"second {second['wall_s']:.1f} s wall {second['cpu_s']:.1f} s CPU "
                      f"(load {second['load_1min_before']:.2f})", flush=True)
    report = {
        "machine": f"{platform.machine()} {os.cpu_count()} cores python "
                   f"{platform.python_version()}",
        "repeats": args.repeats,
        **{name: _summary(*r) for name, r in runs.items()},
        "load_1min_after": os.getloadavg()[0],
    }
    for name in runs:
        s = report[name]
        print(f"{name}: first run {s['first_run_wall_median_s']:.1f} s wall, "
              f"{s['first_run_cpu_median_s']:.1f} s CPU (median of {args.repeats}; target "
              f"<= 20 s wall); second {s['second_run_wall_median_s']:.1f} s wall, "
              f"{s['second_run_cpu_median_s']:.1f} s CPU (target <= 5 s)")
    if args.json is not None:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
