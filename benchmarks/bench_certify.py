"""Benchmark of ``flexlv certify`` (issue 34): the time-varying certificate of Falcon 9's
pitch loop along the whole flight (1-165 s, one window per pair of consecutive models) for
both of the paper's filters, with the certified gain bounds in both directions, as the
command runs it (process start to exit: linearisation, the certificate, the gain search,
the files), median of several runs. In the same run, the frozen-time analysis of the same
loops (``flexlv analyze --filter F --no-flights``) as the peer a user compares with.

Target: the whole flight's analysis (both filters) within 5 minutes on the 2-core
machine. Usage: ``python benchmarks/bench_certify.py [--runs N] [--workers W]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLEXLV = [str(Path(sys.executable).with_name("flexlv"))]


def timed(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(FLEXLV + args, check=True, capture_output=True, text=True)
    return time.perf_counter() - start


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    walls, peers = [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "certify"
        for _ in range(args.runs):
            walls.append(timed(["certify", "--filter", "elliptic", "--filter", "notch",
                                "--workers", str(args.workers), "--out", str(out),
                                "--overwrite"]))
            peers.append(sum(timed(["analyze", "--filter", f, "--no-flights", "--out",
                                    str(Path(tmp) / f"analyze_{f}"), "--overwrite"])
                             for f in ("elliptic", "notch")))
        record = json.loads((out / "certificate.json").read_text())
    print(f"flexlv certify, falcon9 pitch, elliptic + notch, whole flight, gain bounds, "
          f"{args.workers} workers: median {statistics.median(walls):.1f} s of {args.runs} "
          f"({', '.join(f'{w:.1f}' for w in walls)}); peer analyze (both filters, no "
          f"flights): median {statistics.median(peers):.1f} s")
    for loop in record["loops"]:
        g = loop["gain"]
        print(f"  {loop['bending_filter']}: {loop['counts']}; gain increase certified "
              f"{g['increase']['certified_db']:.2f} dB (frozen {g['increase']['frozen_db']:.2f}"
              f" dB at {g['increase']['frozen_time_s']:g} s), reduction "
              f"{g['reduction']['certified_db']:.2f} dB (frozen "
              f"{g['reduction']['frozen_db']:.2f} dB at {g['reduction']['frozen_time_s']:g} "
              f"s); solver {loop['solve_time_s']:.1f} s, windows wall "
              f"{loop['wall_time_s']:.1f} s; chained contraction "
              f"{loop['chained_contraction']}")


if __name__ == "__main__":
    main()
