"""Engine-out study (issue 15): does the vehicle keep control with one engine lost at a
given time, and what does it cost? One function, :func:`engine_out_table`, returning the
table that README, docs/ and (later) the report show."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from flexlv.flight.simulate import SimulationOptions, SimulationResult, simulate
from flexlv.model.engines import DETECTION_LATENCY_S, FAILURE_TRANSIENT_S, EngineFailure
from flexlv.model.prepared import Vehicle, as_vehicle
from flexlv.units import R2D
from flexlv.validation import checked_arguments

COLUMNS = ("case", "status", "max_attitude_error_deg", "max_gimbal_deg", "altitude_km",
           "speed_mps", "t_end_s")


def _row(case: str, r: SimulationResult, t_from: float) -> dict:
    keep = r.times >= t_from
    err = float(np.max(np.abs(r.errors[keep]))) * R2D if np.any(keep) else float("nan")
    return {"case": case, "status": r.status + (f" ({r.cause})" if r.cause else ""),
            "max_attitude_error_deg": err,
            "max_gimbal_deg": float(np.max(r.channel("max_abs_gimbal_deg")[keep])),
            "altitude_km": float(r.channel("altitude_m")[-1]) / 1000.0,
            "speed_mps": float(r.channel("speed_mps")[-1]), "t_end_s": float(r.t_end)}


@checked_arguments(minimum={"engine": 0})
def engine_out_table(vehicle: Vehicle | str = "falcon9", engine: int = 1,
                     times_s: Sequence[float] = (0.0, 70.0, 140.0),
                     bending_filter: str = "elliptic",
                     transient_s: float = FAILURE_TRANSIENT_S,
                     latency_s: float = DETECTION_LATENCY_S) -> pd.DataFrame:
    """The nominal flight and one flight per failure time of ``engine``: status, peak
    attitude error (any axis, from the failure on; the nominal from 0 s) [deg], peak gimbal
    angle [deg], altitude [km] and speed [m/s] at the end of the flight.

    Parameters
    ----------
    vehicle : Vehicle or str, optional
        The vehicle (default the paper's Falcon 9).
    engine : int, optional
        Engine that fails (0-based; Falcon 9's engine 1 is an outer engine).
    times_s : sequence of float, optional
        Failure times [s] (default lift-off, max q at 70 s, 140 s).
    bending_filter : str, optional
        Bending filter of the flight computer (default "elliptic", simulate's default).
    transient_s : float, optional
        Thrust decay of the failed engine [s].
    latency_s : float, optional
        Detection latency [s].
    """
    v = as_vehicle(vehicle)
    rows = [_row("nominal", simulate(v, SimulationOptions(bending_filter=bending_filter)),
                 0.0)]
    for t in times_s:
        opts = SimulationOptions(bending_filter=bending_filter,
                                 engine_out=(EngineFailure(int(engine), float(t)),),
                                 engine_out_transient_s=transient_s,
                                 engine_out_latency_s=latency_s)
        rows.append(_row(f"engine {engine} out at {t:g} s", simulate(v, opts), float(t)))
    return pd.DataFrame(rows, columns=list(COLUMNS))


def markdown_table(df: pd.DataFrame) -> str:
    """The table of :func:`engine_out_table` as Markdown (units in the header).

    Parameters
    ----------
    df : pandas.DataFrame
        From :func:`engine_out_table`.
    """
    lines = ["| case | status | peak attitude error [deg] | peak gimbal [deg] | "
             "altitude at end [km] | speed at end [m/s] |", "|---|---|---|---|---|---|"]
    for r in df.itertuples():
        lines.append(f"| {r.case} | {r.status} | {r.max_attitude_error_deg:.3f} | "
                     f"{r.max_gimbal_deg:.3f} | {r.altitude_km:.1f} | {r.speed_mps:.0f} |")
    return "\n".join(lines)
