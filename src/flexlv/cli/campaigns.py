"""``flexlv montecarlo`` and ``robustness``: campaigns and the robustness search
(``flexlv screen`` is in :mod:`flexlv.cli.screen`)."""

from __future__ import annotations

import contextlib
import threading
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from flexlv.cli.common import (
    FilterOpt,
    JsonOpt,
    OutOpt,
    OverwriteOpt,
    SchedulerOpt,
    StrictOpt,
    TlsCaOpt,
    TlsCertOpt,
    TlsKeyOpt,
    VehicleOpt,
    WorkersOpt,
    alert_console,
    campaign_spec_from_options,
    cluster_client,
    console,
    err_console,
    fail,
    out_dir,
    prepare,
    refuse_options_a_campaign_sets,
    resolve_filter,
    skip_final_collections,
    warn_step_check,
    worker_count,
    writing,
)
from flexlv.report.jsonfile import json_text


def _with_turbulence(spec, form: str):  # noqa: ANN001, ANN202
    """``spec`` flying the turbulence form ``form`` (``--turbulence``); refused, naming the
    option, for an unknown form or a campaign without a ``turbulence_intensity``
    dispersion (the option would change nothing)."""
    import dataclasses

    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.model.turbulence import FORMS

    if form not in FORMS:
        fail(f"--turbulence {form}: give one of {', '.join(FORMS)}")
    if not any(d.name == "turbulence_intensity" for d in spec.dispersions):
        fail(f"--turbulence {form}: the campaign has no turbulence_intensity dispersion, "
             "the one that flies turbulence")
    return dataclasses.replace(spec, turbulence=form)


def montecarlo(
    ctx: typer.Context,
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    bending_filter: FilterOpt = "elliptic",
    runs: Annotated[int, typer.Option("--runs", min=1, max=10_000_000,
                                      help="Number of runs.")] = 100,
    spread: Annotated[float | None, typer.Option(
        "--spread", help="Required unless --campaign. The paper's campaign: modal frequencies "
        "and mode shapes uniform within +-spread (relative, 0.34 = +-34 %), corners of the "
        "box first.")] = None,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Campaign seed (>= 0); run i "
                                      "uses the stream (seed, i).")] = 0,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    tls_ca: TlsCaOpt = None,
    tls_cert: TlsCertOpt = None,
    tls_key: TlsKeyOpt = None,
    resume: Annotated[bool, typer.Option(
        "--resume", help="Continue the interrupted campaign in --out (same options).")] = False,
    campaign: Annotated[Path | None, typer.Option(
        "--campaign", help="Campaign TOML (\\[campaign] and \\[\\[dispersion]] tables) instead of "
        "--vehicle/--filter/--runs/--spread/--seed (given with it, those are refused).")
    ] = None,
    envelope_runs: Annotated[int, typer.Option(
        "--envelope-runs", min=0, help="Stable runs re-flown for the error-envelope plot.")
    ] = 50,
    confidence: Annotated[float, typer.Option(
        "--confidence", min=0.5, max=0.999999, help="Confidence level of summary.json's "
        "stable-fraction interval, runs-needed figures and percentile intervals.")] = 0.95,
    percentile: Annotated[list[float] | None, typer.Option(
        "--percentile", min=0.0, max=100.0, help="A percentile [%] of every metric to report "
        "beside 1, 50 and 99 (repeat the option for more).")] = None,
    keep_histories: Annotated[bool, typer.Option(
        "--keep-histories", help="Keep every run's time histories in --out/histories "
        "(one Parquet file per run: run x time x channel).")] = False,
    method: Annotated[str, typer.Option(
        "--method", metavar="NAME", help="plain (default): independent runs, stored; subset: "
        "the failure probability by subset simulation (--runs samples per level, Markov "
        "chains between levels; normal or uniform dispersions), summary.json only.")
    ] = "plain",
    turbulence: Annotated[str | None, typer.Option(
        "--turbulence", metavar="FORM", help="Form of the turbulence the campaign's "
        "turbulence_intensity dispersion flies: dryden (default) or von-karman (MIL-F-8785C; "
        "give it again with --resume).")] = None,
    as_json: JsonOpt = False,
    strict: StrictOpt = False,
) -> None:
    """Monte-Carlo campaign of the nonlinear flexible flight: campaign.sqlite (one row per
    finished run), runs.csv, runs.parquet, summary.json and plots; with --method subset,
    the failure probability by subset simulation (summary.json)."""
    refuse_options_a_campaign_sets(ctx, campaign, {
        "vehicle": "--vehicle", "bending_filter": "--filter", "runs": "--runs",
        "spread": "--spread", "seed": "--seed"})
    skip_final_collections()  # the exit without the last collections (#100)
    # the local workers start first (interpreter, imports), beside this process's own
    # start-up, and are handed the prepared vehicle when it is ready (decision #100)
    # (not for input refused before any run: a missing or bad --spread)
    n_workers = (worker_count(workers, runs) if method == "plain" and scheduler is None
                 and campaign is None and not resume and spread is not None
                 and 0.0 <= spread < 1.0 else None)
    with contextlib.ExitStack() as early:
        started = None
        if n_workers is not None and n_workers > 1:
            # start-up: imported when the command runs (flexlv starts in 0.44 s)
            from flexlv.campaigns.execution import WorkerPool

            started = early.enter_context(WorkerPool(n_workers).start_early(
                ("flexlv.campaigns.runs",)))
        _montecarlo(ctx, out, overwrite, spread, workers, scheduler, tls_ca, tls_cert,
                    tls_key, resume, campaign, envelope_runs, confidence, percentile,
                    keep_histories, method, turbulence, as_json, strict, vehicle,
                    bending_filter, runs, seed, n_workers, started)


def _montecarlo(ctx: typer.Context, out: Path, overwrite: bool, spread: float | None,  # noqa: PLR0913
                workers: int | None, scheduler, tls_ca, tls_cert, tls_key,  # noqa: ANN001
                resume: bool, campaign: Path | None, envelope_runs: int, confidence: float,
                percentile: list[float] | None, keep_histories: bool, method: str,
                turbulence: str | None, as_json: bool, strict: bool, vehicle: str,
                bending_filter: str, runs: int, seed: int, n_workers: int | None,
                started) -> None:  # noqa: ANN001
    """The body of :func:`montecarlo` (its options; ``n_workers`` and the workers
    ``started`` early, or None)."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.campaigns.campaign import campaign_on, stable_error_histories
    from flexlv.campaigns.store import CampaignMismatchError

    spec = campaign_spec_from_options(vehicle, bending_filter, runs, spread, seed, campaign)
    if turbulence is not None:
        spec = _with_turbulence(spec, turbulence)
    if method not in ("plain", "subset"):
        fail(f"--method {method}: give plain or subset")
    if method == "subset":
        if resume:
            fail("--method subset: a subset simulation is not stored run by run; --resume "
                 "applies to plain campaigns")
        with cluster_client(scheduler, tls_ca, tls_cert, tls_key) as cluster:
            _subset_campaign(spec, out, overwrite, workers if scheduler is None else 1,
                             cluster, confidence, as_json, strict)
        return
    store = out / "campaign.sqlite"
    if resume and overwrite:
        fail("--resume continues the campaign in --out and --overwrite replaces it: give one")
    if resume and not store.exists():
        fail(f"--resume: there is no campaign to continue in {out} (no campaign.sqlite); "
              "run without --resume to start one")
    out = out_dir(out, "montecarlo", overwrite, resume=resume)
    if store.exists() and not resume:
        fail(f"{store} exists: add --resume to continue that campaign, or use another --out")
    if n_workers is None:
        n_workers = worker_count(workers, spec.runs) if scheduler is None else 1
    extra_inputs = {"campaign": campaign} if campaign is not None else None
    done: list[dict] = []
    if store.exists():
        # the store is checked before any progress is drawn: a damaged or foreign store
        # ends with its one line only
        # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
        from flexlv.campaigns.campaign import campaign_inputs
        from flexlv.campaigns.store import CampaignStore

        try:
            with CampaignStore.open(store, spec.to_dict(),
                                    campaign_inputs(spec, extra_inputs)) as st:
                done = st.records()
        except CampaignMismatchError as exc:
            fail(str(exc))
    stable = [sum(r["status"] == "ok" for r in done)]
    # the cluster is reached before the progress bar too (a bad address: one line)
    with cluster_client(scheduler, tls_ca, tls_cert, tls_key) as cluster, Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
            TextColumn("stable {task.fields[stable]}"), TimeRemainingColumn(),
            console=err_console) as progress:
        task = progress.add_task("runs", total=spec.runs, completed=len(done),
                                 stable=stable[0])

        figure_modules = threading.Thread(target=_import_figure_modules, daemon=True)

        def tick(rec: dict) -> None:
            stable[0] += rec["status"] == "ok"
            progress.update(task, advance=1, stable=stable[0])
            if not figure_modules.is_alive() and figure_modules.ident is None:
                # the figures' modules (matplotlib, pandas: about 1 s) imported while the
                # workers fly, not before they start nor after they end
                figure_modules.start()

        try:
            # the first --envelope-runs runs that end ok send their error histories back
            # with their records: the envelope is drawn from them, not re-flown
            result = campaign_on(started, spec, store, workers=n_workers, scheduler=cluster,
                                 resume=resume, on_record=tick, input_files=extra_inputs,
                                 keep_histories=(out / "histories" if keep_histories
                                                 else None), envelope_runs=envelope_runs)
        except KeyboardInterrupt:
            alert_console.print(f"interrupted: the finished runs are in {escape(str(store))}; "
                              "continue with --resume", highlight=False)
            raise typer.Exit(130) from None
        except CampaignMismatchError as exc:
            fail(str(exc))
    try:
        # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
        from flexlv.campaigns.statistics import DEFAULT_PERCENTILES
        from flexlv.campaigns.store import write_runs_csv, write_runs_parquet
        from flexlv.plots.campaign import (
            ForkedFigures,
            plot_error_envelope,
            plot_metric_histograms,
            plot_outcome_scatter,
        )
        from flexlv.plots.flight import save_figure

        df = result.to_pandas()
        envelope = stable_error_histories(result, envelope_runs)

        def draw_scatter_and_envelope() -> None:
            save_figure(plot_outcome_scatter(df), str(out / "outcome_scatter.png"))
            if envelope is not None:
                save_figure(plot_error_envelope(*envelope), str(out / "error_envelope.png"))

        # the figures drawn by two forked processes (about the same time each) while this
        # one computes the statistics and writes the tables (decisions #91, #100)
        figures = [ForkedFigures(lambda: save_figure(plot_metric_histograms(df), str(
            out / "metric_histograms.png"))), ForkedFigures(draw_scatter_and_envelope)]
        summary = result.summary(confidence=confidence, percentiles=tuple(sorted(
            set(DEFAULT_PERCENTILES) | set(percentile or ()))))
        with writing(out):
            # the tables from the records the campaign read back from its store (the
            # store's rows in index order: the bytes of the store's own exports)
            write_runs_csv(result.records, out / "runs.csv")
            write_runs_parquet(result.records, out / "runs.parquet")
            (out / "summary.json").write_text(json_text(summary))
            for fig in figures:
                fig.finish()
    except (KeyboardInterrupt, SystemError) as exc:
        # Ctrl-C inside compiled code (re-flying the envelope runs) surfaces as a
        # SystemError whose context is the KeyboardInterrupt
        if isinstance(exc, SystemError) and not isinstance(exc.__context__, KeyboardInterrupt):
            raise
        alert_console.print(f"interrupted while writing the results: every finished run is in "
                          f"{escape(str(store))}; rerun with --resume to write them",
                          highlight=False)
        raise typer.Exit(130) from None
    warn_step_check({"campaign": summary["step_check"]})
    if summary["error"]:
        alert_console.print(f"[bold yellow]warning:[/bold yellow] {summary['error']} runs raised "
                          f"(first: {escape(summary['first_error'])}); --resume flies them "
                          "again", highlight=False)
    if as_json:
        typer.echo(json_text(summary | {"out": str(out)}))
    else:
        _print_campaign_line(summary, n_workers, scheduler, out)
    if strict and summary["stable"] != summary["runs"]:
        raise typer.Exit(1)


def _import_figure_modules() -> None:
    """Import what the campaign's figures need (run in a thread while the workers fly;
    an import that fails here is simply tried again where the figures are drawn)."""
    try:
        # start-up: imported while the runs fly (matplotlib and pandas: about 1 s)
        import flexlv.plots.campaign  # noqa: F401
        import flexlv.plots.flight  # noqa: F401
    except Exception:  # noqa: BLE001, S110 - the command imports them again and reports
        pass


def _print_campaign_line(summary: dict, n_workers: int, scheduler, out: Path) -> None:
    """The one-line human summary of a campaign."""
    console.print(f"{summary['runs']} runs: {summary['stable']} stable, "
                  f"{summary['limit_cycle']} limit cycle, {summary['diverged']} "
                  f"diverged (stable fraction {summary['stable_fraction']:.3f}); wall "
                  f"{summary['wall_time_s']:.1f} s on {n_workers if scheduler is None else 'the'}"
                  f" {'workers' if scheduler is None else 'cluster'}  -> {out}",
                  highlight=False, markup=False)


def robustness(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    bending_filter: FilterOpt = "elliptic",
    runs_per_level: Annotated[int, typer.Option(
        "--runs-per-level", min=0, help="Random runs per level, besides the 16 corners of "
        "the box.")] = 16,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the random runs (>= 0)."
                                      )] = 0,
    upper: Annotated[float, typer.Option(
        "--upper", min=0.0, max=0.95, help="Largest variation tried (relative).")] = 0.6,
    tolerance: Annotated[float, typer.Option(
        "--tolerance", min=1e-4, max=0.5, help="Bisection stops at this width (relative).")
    ] = 0.01,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    tls_ca: TlsCaOpt = None,
    tls_cert: TlsCertOpt = None,
    tls_key: TlsKeyOpt = None,
    dashboard: Annotated[bool, typer.Option(
        "--dashboard", help="Start the local cluster's Dask dashboard (on 127.0.0.1 only) "
        "and print its address; default: no dashboard.")] = False,
    certify: Annotated[bool, typer.Option(
        "--certify", help="Also certify the time-varying pitch loop along the flight and "
        "its certified gain bounds beside the frozen-time margins (flexlv certify; about "
        "a minute on two cores): robustness.json 'certificate'.")] = False,
    as_json: JsonOpt = False,
) -> None:
    """Largest variation of the modal frequencies and shapes (varied together, the paper's
    Monte Carlo) for which every run stays stable, by bisection: robustness.json."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.campaigns.robustness import robustness_threshold
    from flexlv.plots.campaign import plot_robustness_levels
    from flexlv.plots.flight import save_figure

    v = prepare(vehicle)
    filt = resolve_filter(v, bending_filter)
    out = out_dir(out, "robustness", overwrite)

    def show(level: dict) -> None:
        verdict = "all stable" if level["all_stable"] else "unstable runs"
        err_console.print(f"  +-{100 * level['spread']:.2f} %: {level['stable']}/"
                          f"{level['runs']} stable ({verdict})", highlight=False)

    def show_dashboard(link: str) -> None:
        err_console.print(f"dashboard (this machine only): {link}", highlight=False)

    with cluster_client(scheduler, tls_ca, tls_cert, tls_key) as cluster:
        res = robustness_threshold(v, filt, runs_per_level=runs_per_level, seed=seed,
                                   upper=upper, tolerance=tolerance,
                                   workers=worker_count(workers), scheduler=cluster,
                                   on_level=show,
                                   on_dashboard=show_dashboard if dashboard else None)
    record = res.to_dict()
    cert = None
    if certify:
        # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
        from flexlv.control.loop_certificate import certify_loop
        from flexlv.linear.linearize import linearize_trajectory

        with console.status(f"certifying the {filt.name} pitch loop"):
            cert = certify_loop(v, filt, linearize_trajectory(v),
                                workers=worker_count(workers))
        record["certificate"] = cert.summary()
    with writing(out):
        (out / "robustness.json").write_text(json_text(record))
        save_figure(plot_robustness_levels({filt.name: list(res.levels)}),
                    str(out / "robustness_levels.png"))
    warn_step_check(res.step_check or {})
    if as_json:
        typer.echo(json_text(record | {"out": str(out)}))
        return
    if cert is not None:
        console.print(f"certificate: {cert.line()}", highlight=False, markup=False)
    lin = res.linear
    linear = ("" if lin is None else f"; linear flight loop stable up to "
              f"+-{100 * lin.threshold_fraction:.1f} % (set at t = {lin.critical_time_s:g} s, "
              f"{lin.critical_channel})")
    console.print(f"{filt.name}: stable up to +-{100 * res.threshold_fraction:.1f} % of "
                  f"modal frequency and shape variation (first unstable level "
                  f"+-{100 * res.first_unstable_fraction:.1f} %){linear}; {len(res.levels)} "
                  f"levels in {res.wall_time_s:.1f} s  -> {out}", highlight=False, markup=False)




def worst_case(
    ctx: typer.Context,
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    bending_filter: FilterOpt = "elliptic",
    spread: Annotated[float | None, typer.Option(
        "--spread", help="Required unless --campaign: the box of the paper's campaign, modal "
        "frequencies and shapes within +-spread (0.04 = +-4 %).")] = None,
    campaign: Annotated[Path | None, typer.Option(
        "--campaign", help="Campaign TOML whose uniform dispersions are the box searched "
        "(its --vehicle/--filter/--seed; given with it, those options are refused).")
    ] = None,
    budget: Annotated[int, typer.Option(
        "--budget", min=2, max=100_000, help="Nonlinear flights the search may spend.")] = 300,
    monte_carlo: Annotated[int | None, typer.Option(
        "--monte-carlo", min=0, help="Random runs of the same box flown beside the search "
        "(default: as many as the budget; 0: none).")] = None,
    linear_budget: Annotated[int, typer.Option(
        "--linear-budget", min=0, max=1_000_000, help="Evaluations of the linear surrogate "
        "searched first where the screen carries the box's dispersions (its worst point is "
        "flown first and the nonlinear search starts there; its growth rate also orders "
        "the ok flights); 0: nonlinear flights only.")] = 600,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the search and of the "
                                      "Monte Carlo.")] = 0,
    workers: WorkersOpt = None,
    scheduler: SchedulerOpt = None,
    tls_ca: TlsCaOpt = None,
    tls_cert: TlsCertOpt = None,
    tls_key: TlsKeyOpt = None,
    as_json: JsonOpt = False,
    strict: StrictOpt = False,
) -> None:
    """Worst-case search of the box of a campaign's uniform dispersions by CMA-ES on
    nonlinear flights, with a Monte Carlo of the same box beside it: worst_case.json,
    worst_case_search.png, worst_case_flight.csv (the worst flight re-flown)."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    import dataclasses

    from flexlv.campaigns.worst_case import check_box, worst_case_history, worst_case_search
    from flexlv.plots.campaign import plot_worst_case_search
    from flexlv.plots.flight import save_figure

    refuse_options_a_campaign_sets(ctx, campaign, {
        "vehicle": "--vehicle", "bending_filter": "--filter", "spread": "--spread",
        "seed": "--seed"})
    spec = campaign_spec_from_options(vehicle, bending_filter, 1, spread, seed, campaign)
    n_mc = budget if monte_carlo is None else monte_carlo
    # the runs set first: the box check's nominal setup is then the search's (one setup)
    spec = dataclasses.replace(spec, runs=max(1, n_mc))
    try:
        check_box(spec)
    except ValueError as exc:
        fail(f"{campaign or '--spread'}: {exc}")
    out = out_dir(out, "worst-case", overwrite)
    n_workers = worker_count(workers, budget) if scheduler is None else 1

    def show(n: int, best: float) -> None:
        err_console.print(f"  {n} flights: worst badness {best:.3f}", highlight=False)

    with cluster_client(scheduler, tls_ca, tls_cert, tls_key) as cluster:
        res = worst_case_search(spec, budget=budget, seed=seed, workers=n_workers,
                                scheduler=cluster, monte_carlo_runs=n_mc,
                                linear_budget=linear_budget, on_generation=show)
    rec = res.to_dict()
    with writing(out):
        (out / "worst_case.json").write_text(json_text(rec))
        mc_worst = (rec["monte_carlo"] or {}).get("worst_badness")
        save_figure(plot_worst_case_search(res.trace.values, res.trace.generation, mc_worst),
                    str(out / "worst_case_search.png"))
        t, e = worst_case_history(spec, res.worst)
        lines = ["t_s,roll_error_deg,pitch_error_deg,yaw_error_deg"]
        lines += [f"{a!r},{b!r},{c!r},{d!r}" for a, (b, c, d) in zip(t.tolist(), e.tolist(),
                                                                      strict=True)]
        (out / "worst_case_flight.csv").write_text("\n".join(lines) + "\n")
    if as_json:
        typer.echo(json_text(rec | {"out": str(out)}))
    else:
        w = res.worst
        mc = rec["monte_carlo"]
        mc_text = ("" if mc is None else f"; Monte Carlo of the same box: {mc['not_ok']} of "
                   f"{mc['runs']} runs not ok, worst badness {mc['worst_badness']:.3f}")
        console.print(f"worst case after {rec['evaluations']} flights: {w['status']}"
                      f"{' (' + w['cause'] + ')' if w.get('cause') else ''}, badness "
                      f"{w['badness']:.3f}{mc_text}  -> {out}", highlight=False, markup=False)
    if strict and res.worst.get("status") != "ok":
        raise typer.Exit(1)


def _subset_campaign(spec, out: Path, overwrite: bool, workers: int | None,  # noqa: ANN001
                     scheduler, confidence: float, as_json: bool, strict: bool) -> None:  # noqa: ANN001
    """``montecarlo --method subset``: the failure probability of the campaign's
    dispersions by subset simulation (``spec.runs`` samples per level)."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.campaigns.rare_events import failure_probability, random_factors

    try:
        random_factors(spec)
        if spec.runs < 10 or spec.runs % 10:
            raise ValueError(f"--runs {spec.runs}: subset simulation needs a multiple of 10 "
                             "(samples per level, p0 = 0.1)")
    except ValueError as exc:
        fail(str(exc))
    out = out_dir(out, "montecarlo", overwrite)
    res = failure_probability(spec, samples_per_level=spec.runs, seed=spec.seed,
                              workers=worker_count(workers, spec.runs), scheduler=scheduler,
                              confidence=confidence)
    rec = res.to_dict()
    with writing(out):
        (out / "summary.json").write_text(json_text(rec))
    if as_json:
        typer.echo(json_text(rec | {"out": str(out)}))
    else:
        lo, hi = rec["interval"]
        console.print(f"failure probability {rec['failure_probability']:.3g} ("
                      f"{100 * confidence:g} % interval {lo:.3g} - {hi:.3g}, subset "
                      f"simulation, {len(rec['levels'])} levels, {rec['flights']} flights, "
                      f"{rec['wall_time_s']:.1f} s)  -> {out}", highlight=False, markup=False)
    if strict and rec["failure_probability"] > 0.0:
        raise typer.Exit(1)
