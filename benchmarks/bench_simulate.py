"""Benchmark: the nominal 165-s Falcon 9 ascent against JSBSim's J246 rocket (the peer).

Both are timed in the same process, compile and set-up excluded, as the median of several
runs. flexlv: :func:`flexlv.core.engine.run_flight` (the compiled loop that
:func:`flexlv.analysis.simulate.simulate` times as ``wall_time_s``) for the rigid vehicle
at the default plant step (flight computer 100 Hz, RK4 at 200 Hz). Peer: JSBSim's bundled
J246 script stepped to 165 s at its own 120 Hz (see ``jsbsim_peer.py``).

Run: ``make bench`` (installs the ``bench`` extra: jsbsim) or
``python benchmarks/bench_simulate.py [--repeats N] [--json out.json]``.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from flexlv.analysis.simulate import (  # noqa: E402
    SimulationOptions,
    initial_conditions,
    simulation_settings,
)
from flexlv.core.engine import run_flight  # noqa: E402
from flexlv.model.prepared import prepare_vehicle  # noqa: E402


def time_flexlv(repeats: int, substeps: int | None = 2, t_final: float = 165.0,
                flexible: bool = False) -> dict:
    """Median wall time of the compiled 165-s flight (compile excluded by a warm-up).

    Both fly the default flight computer: the paper's elliptic bending filter in pitch and
    yaw (``simulate``'s default); the flexible run adds the four bending modes.
    ``substeps=None`` takes the step ``simulate`` chooses for accuracy (omega h <= 0.4).
    """
    v = prepare_vehicle("falcon9")
    p = v.plant(rigid=not flexible)
    fcp = v.flight_computer("elliptic")
    s = simulation_settings(SimulationOptions(substeps=substeps), t_final, p, fcp.dt)
    substeps = s.substeps
    x0, z0 = initial_conditions(p, fcp)
    run_flight(x0, z0, p, fcp, s)  # warm-up: compile or load the cache
    runs = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = run_flight(x0, z0, p, fcp, s)
        runs.append(time.perf_counter() - start)
    return {"median_s": statistics.median(runs), "runs_s": runs, "status": out.status,
            "plant_dt_s": fcp.dt / substeps, "t_final_s": t_final}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args()
    from jsbsim_peer import time_jsbsim_j246

    flex = time_flexlv(args.repeats)
    bend = time_flexlv(args.repeats, flexible=True)
    bend_auto = time_flexlv(args.repeats, substeps=None, flexible=True)
    peer = time_jsbsim_j246(165.0, args.repeats)
    ratio = flex["median_s"] / peer["median_s"]
    ratio_bend = bend["median_s"] / peer["median_s"]
    report = {
        "machine": f"{platform.machine()} python {platform.python_version()}",
        "flexlv_rigid_165s_median_s": flex["median_s"],
        "flexlv_flexible_165s_median_s": bend["median_s"],
        "ratio_flexible_over_jsbsim": ratio_bend,
        "flexlv_flexible_auto_step_165s_median_s": bend_auto["median_s"],
        "flexlv_flexible_auto_plant_dt_s": bend_auto["plant_dt_s"],
        "flexlv_plant_dt_s": flex["plant_dt_s"],
        "jsbsim_j246_165s_median_s": peer["median_s"],
        "jsbsim_dt_s": peer["dt_s"],
        "jsbsim_version": peer["jsbsim_version"],
        "ratio_flexlv_over_jsbsim": ratio,
        "repeats": args.repeats,
    }
    print(f"flexlv rigid 165-s ascent : {flex['median_s'] * 1e3:8.1f} ms (median of "
          f"{args.repeats}, plant step {flex['plant_dt_s'] * 1e3:g} ms)")
    print(f"flexlv flexible 165-s     : {bend['median_s'] * 1e3:8.1f} ms (4 bending modes)")
    print(f"JSBSim J246 165-s         : {peer['median_s'] * 1e3:8.1f} ms (median of "
          f"{args.repeats}, step {peer['dt_s'] * 1e3:.3f} ms, JSBSim {peer['jsbsim_version']})")
    print(f"flexlv flexible, own step : {bend_auto['median_s'] * 1e3:8.1f} ms (plant step "
          f"{bend_auto['plant_dt_s'] * 1e3:g} ms, chosen for accuracy as simulate does)")
    print(f"ratio rigid / JSBSim      : {ratio:8.2f}  (target <= 1)")
    print(f"ratio flexible / JSBSim   : {ratio_bend:8.2f}  (target <= 1)")
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")


if __name__ == "__main__":
    main()
