"""``flexlv screen``: the linear screen of a dispersion campaign, with its confirmation
flights (registered from :mod:`flexlv.cli.main`)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from flexlv.cli.common import (
        campaign_spec_from_options,
        console,
        err_console,
        fail,
        out_dir,
        refuse_options_a_campaign_sets,
        skip_final_collections,
        worker_count,
        writing,
    )
from flexlv.cli.forked import ForkedCall
from flexlv.report.jsonfile import json_text

__all__ = ["screen"]


def screen(
    ctx: typer.Context,
    out: Annotated[Path, typer.Option("--out", "-o", help="Output folder (created if missing).")],
    overwrite: Annotated[bool, typer.Option(
        "--overwrite", help="Replace the results of an earlier job in --out.")] = False,
    vehicle: Annotated[str, typer.Option(
        "--vehicle", "-v", metavar="NAME|FILE",
        help="Bundled vehicle name (e.g. falcon9) or path of a vehicle TOML file.")] = "falcon9",
    bending_filter: Annotated[str, typer.Option(
        "--filter", metavar="NAME", help="Bending filter (flexlv check lists them).")
    ] = "elliptic",
    cases: Annotated[int, typer.Option("--cases", min=1, max=10_000_000,
                                       help="Number of cases screened.")] = 100_000,
    spread: Annotated[float | None, typer.Option(
        "--spread", help="Required unless --campaign: modal frequencies and mode shapes "
        "uniform within +-spread (relative, 0.34 = +-34 %), corners of the box first.")
    ] = None,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the cases.")] = 0,
    campaign: Annotated[Path | None, typer.Option(
        "--campaign", help="Campaign TOML instead of --vehicle/--filter/--spread/--seed "
        "(given with it, those are refused; its runs are overridden by --cases); only the "
        "dispersions the linear models carry.")
    ] = None,
    confidence: Annotated[float, typer.Option(
        "--confidence", min=0.5, max=0.999999,
        help="Confidence level of the intervals and of the runs-needed figures.")] = 0.95,
    confirm_boundary: Annotated[int, typer.Option(
        "--confirm-boundary", min=0, help="Cases nearest the boundary flown nonlinearly.")
    ] = 12,
    confirm_random: Annotated[int, typer.Option(
        "--confirm-random", min=0, help="Random cases flown nonlinearly.")] = 4,
    no_threshold: Annotated[bool, typer.Option(
        "--no-threshold", help="Skip the robustness threshold bisected on the screen.")
    ] = False,
    workers: Annotated[int | None, typer.Option(
        "--workers", min=1, help="Worker processes of the confirmation flights and threads "
        "of the screen (default: all cores).")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print screen.json on stdout.")
    ] = False,
    strict: Annotated[bool, typer.Option(
        "--strict", help="Exit 1 when a confirmation flight disagrees with the screen.")
    ] = False,
) -> None:
    """Linear screen: every case's flight loop on the frozen-time linear models along the
    trajectory, judged at every time (batched eigenvalues); the cases nearest the
    boundary and a random sample flown nonlinearly. Writes screen.json, cases.parquet
    and figures."""
    import dataclasses
    import time
    from functools import partial

    from rich.markup import escape


    start = time.perf_counter()
    refuse_options_a_campaign_sets(ctx, campaign, {
        "vehicle": "--vehicle", "bending_filter": "--filter", "spread": "--spread",
        "seed": "--seed"})
    skip_final_collections()  # the exit without the last collections (#99, #103)
    # campaign_spec_from_options prepares the vehicle and resolves the filter (bad input:
    # one message, exit 2), once
    spec = campaign_spec_from_options(vehicle, bending_filter, cases, spread, seed, campaign)
    spec = dataclasses.replace(spec, runs=int(cases))
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.campaigns.runs import campaign_vehicle, register_vehicle
    from flexlv.campaigns.screen import (
        CARRIED,
        ScreenInputError,
        confirm,
        run_screen,
        screen_threshold,
    )

    refused = [d.name for d in spec.dispersions if d.name not in CARRIED]
    if refused:  # before any output folder is claimed or model linearised
        fail(f"--campaign {campaign}: dispersion {refused[0]!r}: the linear screen carries "
              f"only {', '.join(CARRIED)} (fly the others with flexlv montecarlo)")
    v = campaign_vehicle(spec)
    register_vehicle(v)
    out = out_dir(out, "screen", overwrite)
    n = worker_count(workers)
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.linear.linearize import linearize_trajectory

    stages: dict[str, float] = {"prepare": time.perf_counter() - start}

    def lap(name: str, t0: float) -> float:
        t = time.perf_counter()
        stages[name] = t - t0
        return t

    err_console.print("linearising along the trajectory ...", highlight=False)
    t0 = time.perf_counter()
    lin = linearize_trajectory(v)
    t0 = lap("linearize", t0)
    try:
        err_console.print(f"screening {spec.runs} cases ...", highlight=False)
        result = run_screen(spec, linearization=lin, threads=n)
    except ScreenInputError as exc:
        fail(f"{'--campaign ' + str(campaign) if campaign else 'screen'}: {exc}")
    t0 = lap("screen", t0)
    # the per-case statistics, cases.parquet and the figures need neither the threshold
    # nor the flights: a forked child works them out while this process bisects and flies
    # (decision #103; computed here, the same files, where there is no fork or second core)
    cases_work = ForkedCall(partial(_case_products, result, out, confidence))
    try:
        th = None
        if not no_threshold:
            err_console.print("bisecting the threshold on the screen ...", highlight=False)
            th = screen_threshold(v, spec.bending_filter, linearization=lin, seed=spec.seed,
                                  threads=n)
        t0 = lap("threshold", t0)
        conf = None
        if confirm_boundary + confirm_random:
            err_console.print(f"flying {confirm_boundary + confirm_random} confirmation "
                              "cases ...", highlight=False)
            # a few flights fly faster in this process (its flight code is loaded by the
            # linearisation) than in a pool that pays its start-up (about 5 s)
            flights = confirm_boundary + confirm_random
            conf = confirm(result, boundary=confirm_boundary, random=confirm_random,
                           seed=spec.seed, workers=1 if flights <= 32 else n)
        t0 = lap("confirmation", t0)
    except BaseException:
        cases_work.cancel()
        raise
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.report.screen import screen_summary

    with writing(out):
        statistics = cases_work.result()  # cases.parquet and the figures written with it
        summary = screen_summary(result, threshold=th, confirmation=conf,
                                 confidence=confidence, spread=spread, statistics=statistics)
        lap("write", t0)
        summary["job_timings_s"] = stages
        summary["wall_time_s"] = time.perf_counter() - start
        (out / "screen.json").write_text(json_text(summary))
    if conf and conf["disagreements"]:
        err_console.print(f"[bold yellow]warning:[/bold yellow] {len(conf['disagreements'])} of "
                          f"{conf['flown']} confirmation flights disagree with the screen "
                          f"(cases {', '.join(map(str, conf['disagreements'][:10]))}); see "
                          "screen.json confirmation.cases", highlight=False)
    if as_json:
        typer.echo(json_text(summary | {"out": str(out)}))
    else:
        lo, hi = summary["stable_fraction_ci"]
        thr = ("" if summary["threshold_fraction"] is None
               else f"; threshold +-{100 * summary['threshold_fraction']:.2f} %")
        agree = "" if conf is None else f"; confirmation {conf['agreed']}/{conf['flown']} agree"
        left = summary["definition"]["unresolved_cases"]
        if left:
            agree += (f"; {left} cases near the limit left unresolved by the refinement's "
                      "budget (their medium-grid verdicts: screen.json grid_check)")
        console.print(f"{summary['cases']} cases: stable fraction "
                      f"{summary['stable_fraction']:.4f} ({100 * confidence:g} % CI "
                      f"{lo:.4f}..{hi:.4f}){thr}; driving factor "
                      f"{summary['sensitivity']['driving_factor'] or 'none'}{agree}; wall "
                      f"{summary['wall_time_s']:.1f} s  -> {escape(str(out))}",
                      highlight=False, markup=False)
    if strict and conf and conf["disagreements"]:
        raise typer.Exit(1)


def _case_products(result, out: Path, confidence: float) -> dict:  # noqa: ANN001
    """What a screen's files need from its cases alone: cases.parquet and the figures
    written into ``out``; returns :func:`flexlv.report.screen.screen_statistics` (at
    ``confidence``) for screen.json."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    import pandas as pd

    from flexlv.plots.flight import save_figure
    from flexlv.report.screen import screen_figures, screen_statistics

    statistics = screen_statistics(result, confidence=confidence)
    _write_cases(result, out / "cases.parquet")
    # the figures need the two most influential factors and the verdicts only (not the 15
    # columns of a million rows, nor every factor)
    drawn = {f["factor"] for f in statistics["sensitivity"]["failure"][:2]}
    df = pd.DataFrame({c: result.factors[:, j] for j, c in enumerate(result.columns)
                       if c in drawn})
    df["status"] = pd.Categorical.from_codes((~result.stable).astype("int8"),
                                             ["ok", "unstable"])
    drawing = {"sensitivity": statistics["sensitivity"],
               "bending_filter": result.bending_filter}
    for name, fig in screen_figures(df, drawing).items():
        save_figure(fig, str(out / f"screen_{name}.png"))
    return statistics


#: Cases per row group of cases.parquet (the file is written a slice at a time: its memory
#: is that of one slice whatever the number of cases).
PARQUET_ROWS = 131_072


def _write_cases(result, path: Path) -> None:  # noqa: ANN001
    """Write every case of a screen (:meth:`ScreenResult.to_pandas`) to a Parquet file, a
    slice of :data:`PARQUET_ROWS` rows at a time."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    writer = None
    try:
        for i in range(0, max(result.cases, 1), PARQUET_ROWS):
            table = pa.Table.from_pandas(result.to_pandas(slice(i, i + PARQUET_ROWS)),
                                         preserve_index=False)
            if writer is None:
                writer = pq.ParquetWriter(path, table.schema)
            writer.write_table(table)
    finally:
        if writer is not None:
            writer.close()
