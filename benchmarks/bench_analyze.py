"""Benchmark: ``flexlv analyze`` on Falcon 9, from process start to exit, cache warm.

Runs ``flexlv analyze --vehicle falcon9 --filter F --out D`` (the default flights
included: the command as a user types it) ``--repeats`` times, after one untimed run
that fills (or loads) numba's cache, so that compilation is excluded. Wall time and CPU
time (user + sys of the command) of each; medians; the load average before each run
(the machine is shared: CPU time moves less with the other work than wall time).

``--peer REV`` times the code of git revision ``REV`` the same way, interleaved run by
run with the working tree's (its sources exported by ``git archive`` into a temporary
folder put first on ``PYTHONPATH``; its own numba cache is filled by its untimed run),
and checks that both write the same ``margins.json`` bytes.

Run: ``python benchmarks/bench_analyze.py [--filter elliptic] [--repeats 3]
[--peer HEAD~1] [--src FOLDER] [--json out.json]``. Target (issue 32, item 4): at most 15 s on the
2-core machine, cache warm.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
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


def timed_run(out: Path, bending_filter: str, src: Path | None) -> dict:
    """One ``flexlv analyze`` into ``out`` (sources from ``src`` when given): wall [s],
    CPU [s], load average before."""
    env = dict(os.environ)
    if src is not None:
        env["PYTHONPATH"] = str(src) + os.pathsep + env.get("PYTHONPATH", "")
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    start = time.perf_counter()
    subprocess.run([*_flexlv(), "-q", "analyze", "--vehicle", "falcon9", "--filter",
                    bending_filter, "--out", str(out), "--overwrite"], env=env, check=True,
                   stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "load_1min_before": load}


def _summary(runs: list[dict]) -> dict:
    return {"wall_s_median": statistics.median(r["wall_s"] for r in runs),
            "cpu_s_median": statistics.median(r["cpu_s"] for r in runs), "runs": runs}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--filter", default="elliptic")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--peer", default=None, metavar="REV",
                        help="also time git revision REV, interleaved")
    parser.add_argument("--src", type=Path, default=None,
                        help="time the package in this source folder instead of the "
                             "installed one (e.g. a clean export of a commit)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="flexlv-bench-analyze-") as tmp:
        tmp_path = Path(tmp)
        sides: dict[str, Path | None] = {
            "working tree" if args.src is None else str(args.src): args.src}
        if args.peer:
            peer_root = tmp_path / "peer"
            peer_root.mkdir()
            archive = subprocess.run(["git", "-C", str(ROOT), "archive", args.peer],
                                     check=True, capture_output=True).stdout
            subprocess.run(["tar", "-x", "-C", str(peer_root)], input=archive, check=True)
            sides[f"peer {args.peer}"] = peer_root / "src"
        for name, src in sides.items():  # untimed: numba's cache filled or loaded
            timed_run(tmp_path / f"warm-{len(name)}", args.filter, src)
        results: dict[str, list[dict]] = {name: [] for name in sides}
        for i in range(args.repeats):
            for k, (name, src) in enumerate(sides.items()):
                results[name].append(timed_run(tmp_path / f"run-{k}-{i}", args.filter, src))
        same = None
        if args.peer:
            same = all((tmp_path / f"run-0-{i}" / "margins.json").read_bytes()
                       == (tmp_path / f"run-1-{i}" / "margins.json").read_bytes()
                       for i in range(args.repeats))
    report = {"machine": f"{platform.machine()} python {platform.python_version()}, "
                         f"{os.cpu_count()} cores",
              "command": f"flexlv analyze --vehicle falcon9 --filter {args.filter} --out D",
              "repeats": args.repeats, "margins_json_identical_to_peer": same,
              **{name: _summary(runs) for name, runs in results.items()}}
    for name, runs in results.items():
        s = _summary(runs)
        loads = ", ".join(f"{r['load_1min_before']:.1f}" for r in runs)
        walls = ", ".join(f"{r['wall_s']:.1f}" for r in runs)
        print(f"{name}: analyze --filter {args.filter} {s['wall_s_median']:.1f} s wall, "
              f"{s['cpu_s_median']:.1f} s CPU (median of {args.repeats}; walls "
              f"{walls}; load {loads}; "
              "target <= 15 s)")
    if same is not None:
        print(f"margins.json identical to the peer's in every run: {same}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
