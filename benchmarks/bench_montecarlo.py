"""Benchmark: a 1000-run Monte-Carlo campaign of the 165-s flexible Falcon 9 flight.

The paper's campaign (modal frequencies and shapes uniform within +-34 %, elliptic filter)
two ways, the numba cache warm (compilation excluded):

* **the command** as a user types it, ``flexlv montecarlo --filter elliptic --runs N
  --spread 0.34 --workers W --out D``, from process start to exit (start-up, worker pool,
  the runs and their store, the step check, runs.csv / runs.parquet / summary.json with
  its statistics and bootstrap, the figures and the error envelope). Target (issue 32,
  item 2): at most 10 s on a 2-core machine. ``--command-only`` skips the rest;
* **the function** :func:`flexlv.campaigns.campaign.run_campaign` with a campaign store on
  disk and all local cores (worker start-up and the store included). Target: at most
  25 s on a 2-core machine (issue 20).

Medians of ``--repeats``, the load average before each (the machine is shared). In the
same run, the peer: JSBSim's J246 rocket flown 1000 times for 165 s, one process per
core (its wall time as a campaign of the same size). The command's time outside the
campaign is its wall time less the campaign's own (summary.json's ``wall_time_s``: the
runs, their store and the step check; the start of the workers too before decision
#100, which starts them before the campaign, so compare the walls across that change).

``--code-peer REV`` (a git revision, exported and its numba cache filled by an untimed
run) or ``--code-peer-src FOLDER`` (a source folder whose cache is warm) times the
command of that code too, interleaved run by run, and compares every file the two write
(runs.csv, runs.parquet, the figures, summary.json but its wall time).

Run: ``make bench`` or ``python benchmarks/bench_montecarlo.py [--runs N] [--repeats R]
[--command-only] [--no-peer] [--code-peer REV | --code-peer-src FOLDER]``.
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
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import flexlv  # noqa: E402
from flexlv.campaigns.execution import default_workers  # noqa: E402
from flexlv.campaigns.runs import warm_up  # noqa: E402


def jsbsim_campaign(runs: int, workers: int) -> float:
    """Wall time of ``runs`` J246 flights of 165 s spread over ``workers`` processes [s]
    (each process also flies one untimed warm-up flight, as flexlv's workers warm up)."""
    per_worker = [runs // workers + (1 if i < runs % workers else 0) for i in range(workers)]
    start = time.perf_counter()
    with ProcessPoolExecutor(workers) as pool:
        list(pool.map(_jsbsim_batch, per_worker))
    return time.perf_counter() - start


def _jsbsim_batch(n: int) -> None:
    from jsbsim_peer import time_jsbsim_j246

    time_jsbsim_j246(165.0, n)


def _flexlv() -> list[str]:
    exe = Path(sys.executable).with_name("flexlv")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "flexlv.cli.main"]


def command_run(runs: int, workers: int, out: Path, src: Path | None = None) -> dict:
    """One ``flexlv montecarlo`` of the paper's campaign into ``out``, process start to
    exit (the package in ``src`` if given, else the installed one): wall [s], CPU of the
    command and its workers [s], the campaign's own wall time and the rest [s], load
    average before."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    load = os.getloadavg()[0]
    env = None
    exe = _flexlv()
    if src is not None:
        env = os.environ | {"PYTHONPATH": str(src)}
        exe = [sys.executable, "-m", "flexlv.cli.main"]
    start = time.perf_counter()
    subprocess.run([*exe, "-q", "montecarlo", "--filter", "elliptic", "--runs",
                    str(runs), "--spread", "0.34", "--workers", str(workers), "--out",
                    str(out), "--overwrite"], check=True, stdout=subprocess.DEVNULL, env=env)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    campaign = json.loads((out / "summary.json").read_text())["wall_time_s"]
    return {"wall_s": wall, "cpu_s": cpu, "campaign_wall_s": campaign,
            "outside_campaign_s": wall - campaign, "load_1min_before": load}


def same_files(a: Path, b: Path) -> bool:
    """Whether two campaign folders hold the same files: runs.csv, runs.parquet and the
    figures byte for byte, summary.json but its wall time."""
    for name in ("runs.csv", "runs.parquet", "outcome_scatter.png", "metric_histograms.png",
                 "error_envelope.png"):
        if (a / name).read_bytes() != (b / name).read_bytes():
            return False
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    sa.pop("wall_time_s")
    sb.pop("wall_time_s")
    return sa == sb


def _line(name: str, runs: list[dict], n: int, workers: int) -> str:
    walls = ", ".join(f"{r['wall_s']:.1f}" for r in runs)
    loads = ", ".join(f"{r['load_1min_before']:.1f}" for r in runs)
    outside = ", ".join(f"{r['outside_campaign_s']:.1f}" for r in runs)
    return (f"{name}: flexlv montecarlo --runs {n} --spread 0.34 --workers {workers} (process "
            f"start to exit): {statistics.median(r['wall_s'] for r in runs):6.1f} s (median "
            f"of {len(runs)}: {walls} s; outside the campaign {outside} s; CPU "
            f"{statistics.median(r['cpu_s'] for r in runs):.1f} s; load {loads}; target "
            "<= 10 s)")


def _code_peer(args: argparse.Namespace, tmp: Path) -> Path | None:
    """The source folder of the code peer (exported from git and its numba cache filled
    by an untimed run, or given), None without one."""
    if args.code_peer_src is not None:
        return args.code_peer_src
    if args.code_peer is None:
        return None
    root = tmp / "peer"
    root.mkdir()
    archive = subprocess.run(["git", "-C", str(Path(__file__).resolve().parents[1]),
                              "archive", args.code_peer], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(root)], input=archive, check=True)
    command_run(2, 1, tmp / "peer-warm", root / "src")  # untimed: compiles into its cache
    return root / "src"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, default=default_workers())
    parser.add_argument("--no-peer", action="store_true", help="skip the JSBSim peer")
    parser.add_argument("--command-only", action="store_true",
                        help="time the command only (not the function, no peer)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    peer = parser.add_mutually_exclusive_group()
    peer.add_argument("--code-peer", default=None, metavar="REV",
                      help="also time the command of git revision REV, interleaved")
    peer.add_argument("--code-peer-src", type=Path, default=None, metavar="FOLDER",
                      help="also time the command of the package in FOLDER, interleaved")
    args = parser.parse_args()
    warm_up()  # compile once (or load the cache) before timing
    command, peer_runs, identical = [], [], None
    with tempfile.TemporaryDirectory() as tmp:
        peer_src = _code_peer(args, Path(tmp))
        for i in range(args.repeats):
            command.append(command_run(args.runs, args.workers, Path(tmp) / f"mc{i}"))
            if peer_src is not None:
                peer_runs.append(command_run(args.runs, args.workers, Path(tmp) / f"peer{i}",
                                             peer_src))
                identical = (identical is not False) and same_files(Path(tmp) / f"mc{i}",
                                                                    Path(tmp) / f"peer{i}")
    command_wall = statistics.median(r["wall_s"] for r in command)
    print(_line("this code", command, args.runs, args.workers))
    if peer_src is not None:
        print(_line(f"code peer {args.code_peer or peer_src}", peer_runs, args.runs,
                    args.workers))
        print(f"every file identical to the code peer's in every run: {identical}")
    figures = {"runs": args.runs, "workers": args.workers,
               "command_wall_s_median": command_wall, "command_runs": command}
    if peer_src is not None:
        figures |= {"code_peer": str(args.code_peer or peer_src),
                    "code_peer_wall_s_median": statistics.median(r["wall_s"]
                                                                 for r in peer_runs),
                    "code_peer_runs": peer_runs, "files_identical_to_code_peer": identical}
    if args.command_only:
        if args.json:
            args.json.write_text(json.dumps(figures, indent=2) + "\n")
        return
    spec = flexlv.CampaignSpec(bending_filter="elliptic", runs=args.runs, seed=1,
                               dispersions=flexlv.paper_dispersions(0.34))
    walls, stable = [], 0
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            res = flexlv.run_campaign(spec, Path(tmp) / "campaign.sqlite", workers=args.workers)
            walls.append(time.perf_counter() - start)
            stable = res.summary()["stable"]
    wall = statistics.median(walls)
    report = {"machine": f"{platform.machine()} python {platform.python_version()}",
              "runs": args.runs, "workers": args.workers, "repeats": args.repeats,
              "campaign_wall_s_median": wall, "campaign_walls_s": walls,
              "per_run_ms": 1e3 * wall * args.workers / args.runs, "stable": stable,
              **figures}
    print(f"flexlv campaign, {args.runs} x 165-s flexible flights, {args.workers} workers: "
          f"{wall:6.1f} s (median of {args.repeats}; {stable} stable; target <= 25 s)")
    if not args.no_peer:
        peer = jsbsim_campaign(args.runs, args.workers)
        report["jsbsim_j246_campaign_wall_s"] = peer
        report["ratio_flexlv_over_jsbsim"] = wall / peer
        print(f"JSBSim J246, {args.runs} x 165-s flights, {args.workers} processes: "
              f"{peer:6.1f} s; ratio flexlv / JSBSim {wall / peer:.2f}")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
