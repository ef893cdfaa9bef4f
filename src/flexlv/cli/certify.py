"""``flexlv certify``: the LMI certificate of the time-varying attitude loop along the
flight, per window, with the certified gain bounds beside the frozen-time gain margins
(docs/theory.md, "LTV certificate")."""

from __future__ import annotations

from typing import Annotated

import typer

from flexlv.cli.common import (
    FILTER_HELP,
    JsonOpt,
    OutOpt,
    OverwriteOpt,
    StrictOpt,
    VehicleOpt,
    WorkersOpt,
    console,
    fail,
    out_dir,
    prepare,
    resolve_filter,
    worker_count,
    writing,
)
from flexlv.report.jsonfile import json_text


def certify(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    bending_filters: Annotated[list[str] | None, typer.Option(
        "--filter", metavar="NAME",
        help=FILTER_HELP + " Repeat the option for more (default: elliptic).")] = None,
    axes: Annotated[list[str] | None, typer.Option(
        "--axis", metavar="pitch|yaw", help="Channel certified; repeat for both "
        "(default: pitch).")] = None,
    loop: Annotated[str, typer.Option(
        "--loop", metavar="continuous|paper", help="The loop certified: the flight loop's "
        "continuous check (TVC servo and the hold's half period as a Pade delay, as "
        "analyze's continuous margins) or the paper's convention (gimbal following the "
        "command).")] = "continuous",
    window: Annotated[tuple[float, float] | None, typer.Option(
        "--window", metavar="T0 T1", help="Span certified [s] (default: the whole "
        "linearised flight).")] = None,
    window_length: Annotated[float | None, typer.Option(
        "--window-length", min=0.0, help="Length of each certified window [s] (default: "
        "one piece, between consecutive linear models; longer windows give the Lyapunov "
        "matrix more knots to span and cost more per window).")] = None,
    gain: Annotated[bool, typer.Option(
        "--gain/--no-gain", help="Also the certified gain bounds (increase and reduction "
        "of the actuator command) beside the frozen-time gain margins.")] = True,
    tolerance_db: Annotated[float, typer.Option(
        "--tolerance-db", min=0.01, max=3.0, help="Width of the gain bounds' bisection "
        "[dB].")] = 0.1,
    workers: WorkersOpt = None,
    as_json: JsonOpt = False,
    strict: StrictOpt = False,
) -> None:
    """Stability of the time-varying loop: the closed loop linear in time between the
    frozen-time models, certified per window by a Lyapunov matrix linear in time (LMIs,
    cvxpy with Clarabel; every candidate checked in double precision), and the largest gain
    change for which the certificate still holds: certificate.json, certificate.csv,
    certificate.png. --strict: exit 1 if a window is not certified (neutral is allowed)."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    import pandas as pd

    from flexlv.control.loop_certificate import LOOPS, certify_loop
    from flexlv.linear.linearize import linearize_trajectory
    from flexlv.plots.certificate import plot_certificates
    from flexlv.plots.flight import save_figure

    if loop not in LOOPS:
        fail(f"--loop {loop}: expected one of {', '.join(LOOPS)}")
    chosen_axes = list(dict.fromkeys(axes or ["pitch"]))
    for a in chosen_axes:
        if a not in ("pitch", "yaw"):
            fail(f"--axis {a}: expected pitch or yaw")
    v = prepare(vehicle)
    filters = [resolve_filter(v, n) for n in dict.fromkeys(bending_filters or ["elliptic"])]
    out = out_dir(out, "certify", overwrite)
    with console.status("linearising along the trajectory"):
        lin = linearize_trajectory(v)
    times = lin.times
    if window is not None:
        t0, t1 = window
        if not (times[0] - 1e-9 <= t0 < t1 <= times[-1] + 1e-9):
            fail(f"--window {t0:g} {t1:g}: must be increasing and within the linear "
                 f"models' {times[0]:g}-{times[-1]:g} s")
    n_workers = worker_count(workers)
    results = []
    for bf in filters:
        for a in chosen_axes:
            with console.status(f"certifying the {bf.name} {a} loop"):
                results.append(certify_loop(v, bf, lin, axis=a, loop=loop, window_s=window,
                                            window_length_s=window_length, gain_bound=gain,
                                            tolerance_db=tolerance_db, workers=n_workers))
    record = {"vehicle": v.name, "loop": loop, "workers": n_workers,
              "loops": [r.to_dict() for r in results]}
    frames = []
    for r in results:
        df = r.to_pandas()
        df.insert(0, "axis", r.axis)
        df.insert(0, "bending_filter", r.bending_filter)
        frames.append(df)
    with writing(out):
        (out / "certificate.json").write_text(json_text(record))
        pd.concat(frames, ignore_index=True).to_csv(out / "certificate.csv", index=False)
        save_figure(plot_certificates(results, {
            r.label: (r.times_s, r.frozen_increase_db, r.frozen_reduction_db)
            for r in results}), str(out / "certificate.png"))
    if as_json:
        typer.echo(json_text(record | {"out": str(out)}))
    else:
        for r in results:
            console.print(r.line(), highlight=False, markup=False)
        console.print(f"-> {out}", highlight=False, markup=False)
    if strict and any(w.verdict == "not certified" for r in results
                      for w in r.certificate.windows):
        raise typer.Exit(1)
