"""The ``flexlv`` command line.

Bad input (a vehicle file, an option, an output folder) ends with one clear message on
standard error and exit status 2, never a traceback.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from flexlv.cli import disturbances as dist
from flexlv.errors import FlexlvInputError, one_line
from flexlv.report.jsonfile import json_text

app = typer.Typer(
    name="flexlv",
    help="Flight dynamics and attitude control of flexible launch vehicles.",
    epilog="Exit status: 0 done; 1 with --strict when a flight or a run does not end ok; "
    "2 bad input (one line naming the file, field or option); 130 interrupted (every "
    "finished run kept).",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)
# progress, notes and the result line (stdout) are muted by --quiet; errors and warnings
# go to alert_console, which never is
err_console = Console(stderr=True, soft_wrap=True)
console = Console(soft_wrap=True)
alert_console = Console(stderr=True, soft_wrap=True)

VehicleOpt = Annotated[str, typer.Option(
    "--vehicle", "-v", metavar="NAME|FILE",
    help="Bundled vehicle name (e.g. falcon9) or path of a vehicle TOML file.")]
OutOpt = Annotated[Path, typer.Option("--out", "-o", help="Output folder (created if missing).")]
JsonOpt = Annotated[bool, typer.Option(
    "--json", help="Print one JSON object (the summary and the output folder) on stdout "
    "instead of the text line.")]
StrictOpt = Annotated[bool, typer.Option(
    "--strict", help="Exit with status 1 when the flight (or any run) does not end ok: for "
    "CI pipelines.")]
OverwriteOpt = Annotated[bool, typer.Option(
    "--overwrite", help="Replace the results of an earlier job in --out (its files are "
    "removed first, so old and new never mix).")]
# a TLS cluster (montecarlo, robustness: --scheduler tls://HOST:PORT)
TlsCaOpt = Annotated[Path | None, typer.Option(
    "--tls-ca", help="CA certificate (PEM) that signed the cluster's certificates "
    "(with --scheduler tls://HOST:PORT).")]
TlsCertOpt = Annotated[Path | None, typer.Option(
    "--tls-cert", help="This client's certificate (PEM) for a TLS cluster.")]
TlsKeyOpt = Annotated[Path | None, typer.Option(
    "--tls-key", help="This client's private key (PEM) for a TLS cluster.")]


def _print_version(value: bool) -> None:
    if value:
        from flexlv import __version__

        console.print(f"flexlv {__version__}", highlight=False)
        raise typer.Exit()


def _quiet_first(argv: list[str]) -> list[str]:
    """``argv`` with ``--quiet``/``-q`` moved before the command (the root option may then
    follow any command: ``flexlv simulate --quiet``); tokens after ``--`` are left alone."""
    end = argv.index("--") if "--" in argv else len(argv)
    flags = [a for a in argv[1:end] if a in ("--quiet", "-q")]
    if not flags:
        return argv
    rest = [a for a in argv[1:end] if a not in ("--quiet", "-q")]
    return [argv[0], "--quiet", *rest, *argv[end:]]


@app.callback()
def _root(version: Annotated[bool, typer.Option(
        "--version", callback=_print_version, is_eager=True,
        help="Print the version and exit.")] = False,
        quiet: Annotated[bool, typer.Option(
            "--quiet", "-q", help="No progress, notes or result line: only errors and "
            "warnings (stderr) and, with --json, the JSON object (stdout). Before or after "
            "the command.")] = False) -> None:
    """flexlv: ascent flight dynamics and attitude control of flexible launch vehicles.

    Exit status: 0 done; 1 with --strict when a flight or a run is not ok; 2 bad input
    (one line naming the file, field or option); 130 interrupted (finished runs kept).
    """
    console.quiet = err_console.quiet = quiet


def _fail(message: str) -> None:
    alert_console.print(f"[bold red]error:[/bold red] {escape(one_line(message))}",
                      highlight=False)
    raise typer.Exit(code=2)


@contextmanager
def _writing(out: Path) -> Iterator[None]:
    """Turn a failure to write results into the one-line message and exit status 2; once
    they are all written, mark the job in ``out`` complete."""
    from flexlv.cli.outdir import finish_output_folder

    try:
        yield
        finish_output_folder(out)
    except OSError as exc:
        _fail(f"--out {out}: cannot write results ({exc.strerror})")


def _prepare(vehicle: str):
    """The prepared vehicle of ``--vehicle`` (bad input: one message, exit 2)."""
    from flexlv.model.prepared import prepare_vehicle

    return prepare_vehicle(vehicle)


def _filter(v, name: str):
    """The vehicle's filter named by ``--filter`` (unknown: one message, exit 2)."""
    from flexlv.errors import VehicleFileError

    try:
        return v.filter(name)
    except VehicleFileError:
        _fail(f"--filter {name}: {v.name} has the filters {', '.join(v.filters)}")


FILTER_HELP = ("Bending filter of the pitch and yaw channels: one the vehicle file declares "
               "([[filters]]; Falcon 9: the paper's notch G_N and elliptic G_E) or a built-in "
               "designed on the vehicle's own modes: notch, elliptic, butterworth, none "
               "(flexlv check lists them).")


def _warn_step_check(checks: dict) -> None:
    """A warning for every step check whose verdicts changed at half the step."""
    for where, check in checks.items():
        if check and check.get("verdict_flips"):
            alert_console.print(f"[bold yellow]warning:[/bold yellow] step check ({where}): "
                              f"{len(check['verdict_flips'])} of {check['runs']} runs change "
                              "verdict at half the step (runs "
                              f"{', '.join(map(str, check['verdict_flips'][:10]))}); force a "
                              "finer step with substeps", highlight=False)


def _worker_count(requested: int | None, runs: int | None = None) -> int:
    """Local worker processes: the request (default all cores), capped at the cores this
    process may use and at the number of runs (more processes than either only slow a
    campaign down); a capped request is said."""
    from flexlv.analysis.execution import default_workers

    cores = default_workers()
    n = min(requested or cores, cores, max(1, runs) if runs is not None else cores)
    if requested is not None and n < requested:
        of_runs = "" if runs is None else f", {runs} runs"
        err_console.print(f"note: --workers {requested} capped at {n} ({cores} cores"
                          f"{of_runs})", highlight=False)
    return n


def _out_dir(path: Path, command: str, overwrite: bool, *, resume: bool = False) -> Path:
    """The output folder claimed for this job (:func:`flexlv.cli.outdir.claim_output_folder`:
    created if missing; refused if it is or holds a link, or holds another job's results
    without --overwrite); bad folder: one message, exit 2."""
    from flexlv.cli.outdir import OutputFolderError, claim_output_folder

    try:
        return claim_output_folder(path, command, overwrite=overwrite, resume=resume)
    except OutputFolderError as exc:
        _fail(str(exc))
    raise AssertionError("unreachable")  # _fail raises


@contextmanager
def _cluster_client(scheduler: str | None, ca: Path | None, cert: Path | None,
                    key: Path | None) -> Iterator:
    """``--scheduler`` as what the campaign functions take: None (local), the address
    (tcp://), or a ``distributed.Client`` over TLS (tls:// with the three PEM files)."""
    given = [x for x in (ca, cert, key) if x is not None]
    if scheduler is None:
        if given:
            _fail("--tls-ca/--tls-cert/--tls-key need --scheduler tls://HOST:PORT")
        yield None
        return
    if scheduler.startswith("tls://"):
        if len(given) != 3:
            _fail(f"--scheduler {scheduler}: a TLS cluster needs --tls-ca, --tls-cert and "
                  "--tls-key")
        for opt, f in (("--tls-ca", ca), ("--tls-cert", cert), ("--tls-key", key)):
            if not f.is_file():
                _fail(f"{opt} {f}: no such file")
        from distributed import Client, Security

        sec = Security(tls_ca_file=str(ca), tls_client_cert=str(cert),
                       tls_client_key=str(key), require_encryption=True)
        try:
            client = Client(scheduler, security=sec, set_as_default=False, timeout=30)
        except (OSError, TimeoutError) as exc:
            _fail(f"--scheduler {scheduler}: cannot connect over TLS ({exc})")
        try:
            yield client
        finally:
            client.close()
        return
    if given:
        _fail(f"--scheduler {scheduler}: --tls-* options need a tls:// address")
    if not scheduler.startswith("tcp://") or scheduler.split("://", 1)[1].split(":")[0] not in (
            "127.0.0.1", "localhost", "[::1]"):
        alert_console.print(f"[bold yellow]warning:[/bold yellow] --scheduler {scheduler}: clear "
                          "text, and its workers run what the scheduler sends; use tls:// "
                          "with certificates beyond a network you trust", highlight=False)
    # connect first: an unreachable scheduler is one message before any store is created
    from distributed import Client

    try:
        client = Client(scheduler, set_as_default=False, timeout=15)
    except (OSError, TimeoutError, ValueError) as exc:
        _fail(f"--scheduler {scheduler}: cannot connect ({exc})")
    try:
        yield client
    finally:
        client.close()


@app.command()
def simulate(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    rigid: Annotated[bool, typer.Option(
        "--rigid", help="Rigid vehicle: turn the bending modes off (default: flexible when "
        "the vehicle file has modes).")] = False,
    wind_knots: Annotated[float | None, typer.Option(
        "--wind-knots", help="Constant wind \\[knots] along north and the same along east "
        "(the paper: 10). Default: the vehicle file's wind.")] = None,
    t_final: Annotated[float | None, typer.Option(
        "--t-final", help="End time \\[s]. Default: the end of the vehicle's fuel "
        "schedule.")] = None,
    substeps: Annotated[int | None, typer.Option(
        "--substeps", min=1, max=100,
        help="Plant steps per flight-computer period. Default: chosen for accuracy on the "
        "fastest dynamics RK4 integrates (exponential: the servo, omega h <= 0.5; rk4: "
        "bending modes and servo, omega h <= 0.4).")] = None,
    integrator: Annotated[str, typer.Option(
        "--integrator", metavar="NAME",
        help="Plant integrator: exponential (the bending modes on their exact flow, RK4 "
        "on the rest; default) or rk4 (classical RK4 on the whole state).")] = "exponential",
    bending_filter: Annotated[str, typer.Option(
        "--filter", metavar="NAME", help=FILTER_HELP)] = "elliptic",
    engine_out: dist.EngineOutOpt = None,
    engine_out_transient: dist.EngineOutTransientOpt = 0.2,
    engine_out_latency: dist.EngineOutLatencyOpt = 0.1,
    wind_profile: dist.WindProfileOpt = None,
    gust: dist.GustOpt = None,
    turbulence: dist.TurbulenceOpt = "none",
    turbulence_intensity: dist.TurbulenceIntensityOpt = "moderate",
    sensor_noise: dist.SensorNoiseOpt = None,
    seed: dist.SeedOpt = 0,
    as_json: JsonOpt = False,
    strict: StrictOpt = False,
) -> None:
    """Fly the nonlinear 6-DOF ascent and write timeseries.csv, summary.json and plots."""
    from flexlv.analysis.simulate import SimulationOptions
    from flexlv.analysis.simulate import simulate as run_simulation
    from flexlv.interop.netcdf import flight_dataset, write_netcdf
    from flexlv.plots.flight import (
        plot_controller_commands,
        plot_euler_angles,
        plot_trajectory,
        save_figure,
    )

    if t_final is not None and not (0.0 < t_final <= 3600.0):
        _fail(f"--t-final {t_final}: must be in (0, 3600] s")
    if wind_knots is not None and not (abs(wind_knots) <= 500.0):
        _fail(f"--wind-knots {wind_knots}: must be within +/-500 knots")
    if integrator not in ("exponential", "rk4"):
        _fail(f"--integrator {integrator}: must be exponential or rk4")
    v = _prepare(vehicle)
    vf = v.file
    filt = _filter(v, bending_filter)
    if not rigid and vf.modes is None:
        err_console.print("note: this vehicle has no bending modes; flying it rigid",
                          highlight=False)
    try:
        opts = SimulationOptions(t_final=t_final, wind_knots=wind_knots, substeps=substeps,
                                 integrator=integrator, rigid=rigid, bending_filter=filt,
                                 **dist.disturbance_options(
                                     engine_out, engine_out_transient, engine_out_latency,
                                     wind_profile, gust, turbulence, turbulence_intensity,
                                     sensor_noise, seed))
        if opts.engine_out:
            from flexlv.model.engines import check_failures

            check_failures(opts.engine_out, len(vf.propulsion.engines))
    except ValueError as exc:
        _fail(str(exc))
    out = _out_dir(out, "simulate", overwrite)  # every input checked before any work
    with console.status(f"simulating {escape(vf.vehicle.name)} (compiling on first use)"):
        result = run_simulation(v, opts)
    df = result.to_pandas()
    summary = result.summary()
    with _writing(out):
        df.to_csv(out / "timeseries.csv", index=False, float_format="%.9g")
        write_netcdf(flight_dataset(result), out / "timeseries.nc")
        (out / "summary.json").write_text(json_text(summary))
        title = vf.vehicle.name.replace("$", r"\$") + ": "  # no mathtext from user text
        save_figure(plot_euler_angles(df, title + "Euler angles and attitude errors"),
                    str(out / "euler_angles.png"))
        save_figure(plot_controller_commands(df, title + "controller commands"),
                    str(out / "controller_commands.png"))
        save_figure(plot_trajectory(df, title + "trajectory"), str(out / "trajectory.png"))
    if as_json:
        typer.echo(json_text(summary | {"out": str(out)}))
    else:
        _print_flight_line(result, summary, out)
    if strict and result.status != "ok":
        raise typer.Exit(1)


def _print_flight_line(result, summary: dict, out: Path) -> None:
    """The one-line human summary of a flight."""
    colour = "green" if result.status == "ok" else "red"
    err = summary["max_abs_attitude_error_deg"]
    onset = summary.get("onset_s")
    console.print(
        f"[{colour}]status {result.status}[/{colour}]"
        + (f" ({result.cause}, onset t = {onset:.2f} s)" if result.cause and onset is not None
           else (f" ({result.cause})" if result.cause else ""))
        + f"  t = {result.t_end:.1f} s  altitude {summary['final_altitude_m'] / 1000:.1f} km"
        f"  speed {summary['final_speed_mps']:.0f} m/s  max q {summary['max_qbar_pa'] / 1000:.1f}"
        f" kPa  max |error| roll/pitch/yaw {err['roll']:.3f}/{err['pitch']:.3f}/{err['yaw']:.3f}"
        f" deg  (wall {result.wall_time_s:.3f} s)  -> {escape(str(out))}",
        highlight=False,
    )


@app.command()
def modes(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    fuel: Annotated[float | None, typer.Option(
        "--fuel", help="Fuel fraction 0..1 of the analysis. Default: the vehicle's "
        "modes.reference_fuel_fraction.")] = None,
) -> None:
    """Free-free modal analysis: writes modes.json, modes.csv and the mode-shape plots."""
    from flexlv.analysis.modal import modal_analysis
    from flexlv.plots.flight import save_figure
    from flexlv.plots.modes import plot_bending_shapes, plot_displacement_and_slope

    if fuel is not None and not (0.0 <= fuel <= 1.0):
        _fail(f"--fuel {fuel}: must be a fraction in [0, 1]")
    v = _prepare(vehicle)
    out = _out_dir(out, "modes", overwrite)  # every input checked before any work
    res = modal_analysis(v, fuel)
    data = res.to_dict()
    with _writing(out):
        (out / "modes.json").write_text(json_text(data))
        res.to_pandas().to_csv(out / "modes.csv", index=False, float_format="%.9g")
        save_figure(plot_bending_shapes(res), str(out / "bending_shapes.png"))
        save_figure(plot_displacement_and_slope(res), str(out / "displacement_slope.png"))
    freqs = ", ".join(f"{m['frequency_hz']:.3f}" for m in data["modes"] if m["plane"] == "y")
    console.print(f"{res.vehicle} at fuel {res.fuel_fraction:g}: bending modes {freqs} Hz "
                  f"(each in y and z), orthonormality error {res.orthonormality_error:.1e}"
                  f"  -> {out}", highlight=False, markup=False)


@app.command()
def linearize(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    times: Annotated[str | None, typer.Option(
        "--times", metavar="T1,T2,...", help="Comma-separated linearisation times \\[s]. "
        "Default: every second "
        "from 1 s to the end of the burn.")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Linear pitch models along the trajectory and the design point (transfer functions
    theta/delta_E in rad per deg, rigid and flexible): linear_models.json, design_point.json
    and plots."""
    import numpy as np

    from flexlv.analysis.linearize import linearize_trajectory
    from flexlv.interop.matlab import write_linear_models_mat
    from flexlv.plots.flight import save_figure
    from flexlv.plots.linear import (
        plot_coefficients_along_trajectory,
        plot_poles_along_trajectory,
        plot_rigid_vs_flexible_bode,
    )

    grid = None
    if times is not None:
        try:
            grid = np.array([float(v) for v in times.split(",") if v.strip()])
        except ValueError:
            _fail(f"--times {times}: not a comma-separated list of numbers")
        if grid.size == 0 or not np.all(np.isfinite(grid)) or np.any(grid < 0):
            _fail(f"--times {times}: times must be finite and >= 0 s")
    v = _prepare(vehicle)
    if grid is not None and np.any(grid > v.params.burn_time):
        _fail(f"--times {times}: times must lie within the flight (0 .. "
              f"{v.params.burn_time:g} s, the end of the fuel schedule)")
    out = _out_dir(out, "linearize", overwrite)  # every input checked before any work
    res = linearize_trajectory(v, grid)
    with _writing(out):
        (out / "linear_models.json").write_text(json_text(
            {"units": {"poles": "1/s", "qbar": "Pa", "coefficients": "SI: z_* m/s^2 per rad "
                       "(or per unit xi), m_* and l_* 1/s^2 per rad, m_q and l_p 1/s, inputs rad"},
             "models": res.models()}))
        (out / "design_point.json").write_text(json_text(res.design_point()))
        write_linear_models_mat(res, out / "linear_models.mat")
        save_figure(plot_rigid_vs_flexible_bode(res), str(out / "bode_rigid_vs_flexible.png"))
        save_figure(plot_poles_along_trajectory(res), str(out / "poles_along_trajectory.png"))
        save_figure(plot_coefficients_along_trajectory(res),
                    str(out / "coefficients_along_trajectory.png"))
    dp = res.design_point()
    if as_json:
        typer.echo(json_text(dp | {"out": str(out)}))
        return
    up = max(p[0] for p in dp["rigid"]["poles"])
    console.print(f"design point t = {dp['t_s']:g} s (Mach {dp['mach']:.2f}): unstable rigid pole "
                  f"{up:.4f} 1/s, gain rigid {dp['rigid']['gain']:.6f} / flexible "
                  f"{dp['flexible']['gain']:.6f} rad/deg; {len(res.times)} models in "
                  f"{res.wall_time_s:.2f} s  -> {out}", highlight=False, markup=False)


@app.command()
def slosh(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    time: Annotated[float | None, typer.Option(
        "--time", help="Time of the snapshot [s]. Default: maximum dynamic pressure.")] = None,
) -> None:
    """Propellant slosh of the vehicle's tanks (equivalent spring-mass model): slosh.json at
    --time and slosh_along_flight.png (frequency and sloshing mass along the flight)."""
    import math

    from flexlv.analysis.slosh import slosh_analysis
    from flexlv.plots.flight import save_figure
    from flexlv.plots.linear import plot_slosh_along_flight

    if time is not None and not (math.isfinite(time) and time >= 0.0):
        _fail(f"--time {time}: must be a finite time >= 0 s")
    v = _prepare(vehicle)
    if v.file.slosh is None or not v.file.slosh.tanks:
        _fail(f"--vehicle {vehicle}: {v.name} declares no [[slosh.tanks]]")
    if time is not None and time > v.params.burn_time:
        _fail(f"--time {time}: must lie within the flight (0 .. {v.params.burn_time:g} s)")
    res = slosh_analysis(v, time)
    out = _out_dir(out, "slosh", overwrite)
    with _writing(out):
        (out / "slosh.json").write_text(json_text(res.to_dict()))
        save_figure(plot_slosh_along_flight(res), str(out / "slosh_along_flight.png"))
    tanks = ", ".join(f"{s.name} {s.frequency_hz:.3f} Hz ({s.slosh_mass_kg / 1000:.2f} t)"
                      for s in res.tanks)
    console.print(f"{res.vehicle} at t = {res.t_s:g} s, axial {res.axial_acceleration_mps2:.2f}"
                  f" m/s^2: {tanks}  -> {out}", highlight=False, markup=False)


@app.command()
def couplings(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
) -> None:
    """Slosh, tail-wags-dog and jet damping switched on alone and together: pitch-loop
    margins, nominal flights and the minimum slosh damping along the flight
    (couplings.json, couplings.html, minimum_slosh_damping.png)."""
    import base64

    from flexlv.analysis.couplings import coupling_study
    from flexlv.plots.flight import save_figure
    from flexlv.report.couplings import couplings_html, write_coupling_figures

    v = _prepare(vehicle)
    if (v.file.slosh is None or not v.file.slosh.tanks) and \
            v.file.propulsion.engine_inertia_kgm2 <= 0.0:
        _fail(f"--vehicle {vehicle}: {v.name} declares no [[slosh.tanks]] and no engine "
              "inertia")
    names = tuple(n for n in ("elliptic", "notch") if n in v.filters)
    res = coupling_study(v, names)
    out = _out_dir(out, "couplings", overwrite)
    with _writing(out):
        (out / "couplings.json").write_text(json_text(res.to_dict()))
        imgs = ""
        for name, figure, caption in write_coupling_figures(res):
            save_figure(figure, str(out / name))
            data = base64.b64encode((out / name).read_bytes()).decode("ascii")
            imgs += f'<figure><img alt="{caption}" src="data:image/png;base64,{data}"></figure>'
        (out / "couplings.html").write_text(
            "<!DOCTYPE html><html><head><meta charset='utf-8'><title>flexlv couplings"
            "</title></head><body>" + "\n".join(couplings_html(res, imgs)) + "</body></html>\n")
    for m in res.margins:
        console.print(f"{m['case']:>14} {m['filter']:>9}: stable {m['stable']}, GM "
                      f"{m['upper_gain_margin_db']} dB, PM {m['phase_margin_deg']} deg",
                      highlight=False, markup=False)
    console.print(f"-> {out}", highlight=False, markup=False)


@app.command()
def analyze(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    bending_filter: Annotated[str, typer.Option(
        "--filter", metavar="NAME",
        help=FILTER_HELP + " Its margins go to margins.json; the comparison "
        "plots show notch and elliptic (and this one).")] = "elliptic",
    flights: Annotated[bool, typer.Option(
        "--flights/--no-flights", help="Also fly the nonlinear flight with wind for each "
        "compared filter and plot their errors and commands.")] = True,
    as_json: JsonOpt = False,
    strict: StrictOpt = False,
) -> None:
    """Pitch, yaw and roll loop analysis at the design point and along the trajectory, of
    the loop as it flies (TVC servo and the flight computer's hold, discrete) and in the
    paper's convention (gimbal following the command), with disk margins and the loop
    broken at each engine's gimbal: margins.json, step / loop-shape comparisons of the
    filters, Nichols chart, margins vs time."""
    from flexlv.analysis.control_design import analyze as analyze_loop
    from flexlv.analysis.linearize import linearize_trajectory
    from flexlv.analysis.simulate import SimulationOptions
    from flexlv.analysis.simulate import simulate as run_simulation
    from flexlv.plots.control import (
        plot_loop_bode_comparison,
        plot_margins_along_trajectory,
        plot_nichols,
        plot_nominal_flights,
        plot_step_comparison,
    )
    from flexlv.plots.flight import save_figure

    v = _prepare(vehicle)
    chosen_filter = _filter(v, bending_filter)
    out = _out_dir(out, "analyze", overwrite)
    names = list(dict.fromkeys([n for n in ("notch", "elliptic") if n in v.filters]
                               + [chosen_filter.name]))
    with console.status("linearising along the trajectory"):
        lin = linearize_trajectory(v)
    results = {}
    for name in names:
        with console.status(f"loop analysis with the {name} filter"):
            # the chosen filter: three channels and each engine's loop (margins.json);
            # the compared ones: pitch, for the comparison plots
            chosen_one = name == chosen_filter.name
            results[name] = analyze_loop(v, name, linearization=lin,
                                         axes=("pitch", "yaw", "roll") if chosen_one
                                         else ("pitch",), actuator_loops=chosen_one)
    flown = {}
    if flights:
        for name in names:
            with console.status(f"nonlinear flight with the {name} filter"):
                flown[name] = run_simulation(v, SimulationOptions(bending_filter=name))
    chosen = results[chosen_filter.name]
    record = chosen.margins_record()
    shown = [results[n] for n in names]
    with _writing(out):
        (out / "margins.json").write_text(json_text(record))
        save_figure(plot_step_comparison(shown), str(out / "step_comparison.png"))
        save_figure(plot_loop_bode_comparison(shown), str(out / "loop_bode_comparison.png"))
        save_figure(plot_nichols(shown), str(out / "nichols.png"))
        save_figure(plot_margins_along_trajectory(shown),
                    str(out / "margins_along_trajectory.png"))
        if flown:
            save_figure(plot_nominal_flights({n: r.to_pandas() for n, r in flown.items()}),
                        str(out / "nominal_flights.png"))
            (out / "nominal_flights.json").write_text(json_text(
                {n: r.summary() for n, r in flown.items()}))
    chosen_ok = (all(record[a]["flexible_closed_loop_stable"]
                     and all(p["closed_loop_stable"] for p in record[a]["along_trajectory"])
                     for a in ("pitch", "yaw", "roll") if a in record)
                 and all(f.status == "ok" for n, f in flown.items() if n == chosen_filter.name))
    if as_json:
        typer.echo(json_text(record | {"out": str(out)}))
    else:
        _print_loops(names, results, flown, out)
    if strict and not chosen_ok:
        raise typer.Exit(1)


def _loop_text(r: dict) -> str:
    """One channel's margins.json block as a line, in the readable convention
    (flexlv.analysis.control_design.MARGIN_CONVENTIONS)."""
    parts = []
    if r.get("gain_increase_margin_db") is not None:
        parts.append(f"increase {r['gain_increase_margin_db']:.2f} dB at "
                     f"{r['gain_increase_rad_s']:.3g} rad/s")
    if r.get("gain_reduction_margin_db") is not None:
        parts.append(f"reduction {r['gain_reduction_margin_db']:.2f} dB at "
                     f"{r['gain_reduction_rad_s']:.3g} rad/s")
    verdict = "stable" if r["flexible_closed_loop_stable"] else "UNSTABLE"
    text = f"{verdict}; gain margins {', '.join(parts) or 'none'}; phase margin "
    if r.get("phase_margin_abs_deg") is None:
        text += "none"
    else:
        text += (f"{r['phase_margin_abs_deg']:.1f} deg ({r['phase_margin_direction']}) at "
                 f"{r['phase_margin_crossover_rad_s']:.3g} rad/s")
    dm = r.get("disk_margin")
    if dm and dm.get("alpha") is not None and dm["closed_loop_stable"]:
        text += (f"; disk margin {dm['alpha']:.3f} (+/-{dm['gain_increase_db']:.2f} dB, "
                 f"+/-{dm['phase_deg']:.1f} deg)")
    return text


def _print_loops(names: list[str], results: dict, flown: dict, out: Path) -> None:
    """The human summary of analyze: each filter's loop verdict per channel, margins and
    flight, in the readable margin convention."""
    console.print("margins: gain increase / reduction [dB, positive], phase margin [deg, "
                  "positive; lag or lead] at its crossover, disk margin alpha (balanced); "
                  "loops broken at the actuator command", highlight=False, markup=False)
    for name in names:
        rec = results[name].margins_record()
        lines = [f"{name}:"]
        along_all = True
        for axis in ("pitch", "yaw", "roll"):
            r = rec.get(axis) or (rec if axis == "pitch" else None)
            if r is None:
                continue
            along = all(p["closed_loop_stable"] for p in r["along_trajectory"])
            along_all = along_all and along
            lines.append(f"  {axis} flight loop: {_loop_text(r)}"
                         + ("" if along else " (UNSTABLE somewhere along the trajectory)"))
            if r.get("paper_convention"):
                lines.append(f"    paper's convention: {_loop_text(r['paper_convention'])}")
        loops = rec.get("actuator_loops") or []
        if loops:
            inc = [a["gain_increase_margin_db"] for a in loops
                   if a["gain_increase_margin_db"] is not None]
            ok = all(a["closed_loop_stable"] for a in loops)
            lines.append(f"  loop broken at each of {len(loops)} gimbal commands: "
                         f"{'stable' if ok else 'UNSTABLE'}, smallest gain increase margin "
                         + (f"{min(inc):.2f} dB" if inc else "none"))
        if name in flown:
            f = flown[name]
            s = f.summary()
            err = s["max_abs_attitude_error_deg"]
            onset = s.get("onset_s")
            why = (f" ({f.cause}, onset {onset:.2f} s)" if f.cause and onset is not None
                   else (f" ({f.cause})" if f.cause else ""))
            lines.append(f"  nonlinear flight {f.status}{why}, max error roll/pitch/yaw "
                         f"{err['roll']:.3f}/{err['pitch']:.3f}/{err['yaw']:.3f} deg")
            if (f.status == "ok") != (rec["flexible_closed_loop_stable"] and along_all):
                lines[-1] += "  [linear and nonlinear verdicts DISAGREE]"
        console.print("\n".join(lines), highlight=False, markup=False)
    console.print(f"-> {out}", highlight=False, markup=False)


def _refuse_options_a_campaign_sets(ctx: typer.Context, campaign: Path | None,
                                    options: dict[str, str]) -> None:
    """With ``--campaign``, the file sets ``options`` (parameter name -> option): one given
    on the command line would be ignored, so it is refused instead (exit 2, named)."""
    if campaign is None:
        return
    # by the source's name: typer may carry its own copy of click's ParameterSource
    given = [flag for name, flag in options.items()
             if getattr(ctx.get_parameter_source(name), "name", "") in ("COMMANDLINE",
                                                                       "ENVIRONMENT")]
    if given:
        _fail(f"--campaign {campaign} sets {', '.join(options.values())} itself: "
              f"{', '.join(given)} would be ignored; drop {'it' if len(given) == 1 else 'them'}"
              " or edit the campaign file")


def _campaign_spec(vehicle: str, bending_filter: str, runs: int, spread: float | None,
                   seed: int, campaign: Path | None):
    """The campaign of the montecarlo options (a TOML file, or the paper's modal spread)."""
    from flexlv.analysis.campaign import CampaignSpec, paper_dispersions

    if campaign is not None:
        # validated and checked against its vehicle and filter; a CampaignFileError names
        # the file and field (exit 2 in main)
        return CampaignSpec.from_toml(campaign)
    v = _prepare(vehicle)  # bad vehicle input -> one message, exit 2
    filt = _filter(v, bending_filter)
    if spread is None:
        _fail("--spread is required without --campaign: give the relative modal variation "
              "in [0, 1) (0.34 = +-34 %)")
    if not (0.0 <= spread < 1.0):
        _fail(f"--spread {spread}: give the relative modal variation in [0, 1) (0.34 = +-34 %)"
              " or a --campaign file")
    try:
        return CampaignSpec(vehicle=v, bending_filter=filt, runs=runs, seed=seed,
                            dispersions=paper_dispersions(spread))
    except ValueError as exc:
        _fail(str(exc))


@app.command()
def montecarlo(
    ctx: typer.Context,
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    bending_filter: Annotated[str, typer.Option(
        "--filter", metavar="NAME", help=FILTER_HELP)] = "elliptic",
    runs: Annotated[int, typer.Option("--runs", min=1, max=10_000_000,
                                      help="Number of runs.")] = 100,
    spread: Annotated[float | None, typer.Option(
        "--spread", help="Required unless --campaign. The paper's campaign: modal frequencies "
        "and mode shapes uniform within +-spread (relative, 0.34 = +-34 %), corners of the "
        "box first.")] = None,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Campaign seed (>= 0); run i "
                                      "uses the stream (seed, i).")] = 0,
    workers: Annotated[int | None, typer.Option(
        "--workers", min=1, help="Local worker processes (default: all cores).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", metavar="ADDRESS",
        help="Dask scheduler address: run on that cluster (tls://HOST:PORT "
        "with --tls-ca/--tls-cert/--tls-key; tcp:// is clear text: loopback or a network "
        "you trust, docs/campaigns.md Security).")] = None,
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
    as_json: JsonOpt = False,
    strict: StrictOpt = False,
) -> None:
    """Monte-Carlo campaign of the nonlinear flexible flight: campaign.sqlite (one row per
    finished run), runs.csv, runs.parquet, summary.json and plots."""
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    from flexlv.analysis.campaign import run_campaign, stable_error_histories
    from flexlv.analysis.store import CampaignMismatchError
    from flexlv.plots.campaign import (
        plot_error_envelope,
        plot_metric_histograms,
        plot_outcome_scatter,
    )
    from flexlv.plots.flight import save_figure

    _refuse_options_a_campaign_sets(ctx, campaign, {
        "vehicle": "--vehicle", "bending_filter": "--filter", "runs": "--runs",
        "spread": "--spread", "seed": "--seed"})
    spec = _campaign_spec(vehicle, bending_filter, runs, spread, seed, campaign)
    store = out / "campaign.sqlite"
    if resume and overwrite:
        _fail("--resume continues the campaign in --out and --overwrite replaces it: give one")
    if resume and not store.exists():
        _fail(f"--resume: there is no campaign to continue in {out} (no campaign.sqlite); "
              "run without --resume to start one")
    out = _out_dir(out, "montecarlo", overwrite, resume=resume)
    if store.exists() and not resume:
        _fail(f"{store} exists: add --resume to continue that campaign, or use another --out")
    n_workers = _worker_count(workers, spec.runs) if scheduler is None else 1
    stable = [0]
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("stable {task.fields[stable]}"), TimeRemainingColumn(),
                  console=err_console) as progress:
        task = progress.add_task("runs", total=spec.runs, stable=0)
        extra_inputs = {"campaign": campaign} if campaign is not None else None
        if store.exists():
            from flexlv.analysis.campaign import campaign_inputs
            from flexlv.analysis.store import CampaignStore

            try:
                with CampaignStore.open(store, spec.to_dict(),
                                        campaign_inputs(spec, extra_inputs)) as st:
                    done = st.records()
            except CampaignMismatchError as exc:
                _fail(str(exc))
            stable[0] = sum(r["status"] == "ok" for r in done)
            progress.update(task, completed=len(done), stable=stable[0])

        def tick(rec: dict) -> None:
            stable[0] += rec["status"] == "ok"
            progress.update(task, advance=1, stable=stable[0])

        try:
            with _cluster_client(scheduler, tls_ca, tls_cert, tls_key) as cluster:
                result = run_campaign(spec, store, workers=n_workers, scheduler=cluster,
                                      resume=resume, on_record=tick,
                                      input_files=extra_inputs,
                                      keep_histories=(out / "histories" if keep_histories
                                                      else None))
        except KeyboardInterrupt:
            alert_console.print(f"interrupted: the finished runs are in {escape(str(store))}; "
                              "continue with --resume", highlight=False)
            raise typer.Exit(130) from None
        except CampaignMismatchError as exc:
            _fail(str(exc))
    try:
        df = result.to_pandas()
        from flexlv.campaigns.statistics import DEFAULT_PERCENTILES

        summary = result.summary(confidence=confidence, percentiles=tuple(sorted(
            set(DEFAULT_PERCENTILES) | set(percentile or ()))))
        with _writing(out):
            from flexlv.analysis.store import CampaignStore

            with CampaignStore.open(store, spec.to_dict()) as st:
                st.export_csv(out / "runs.csv")
                st.export_parquet(out / "runs.parquet")
            (out / "summary.json").write_text(json_text(summary))
            save_figure(plot_outcome_scatter(df), str(out / "outcome_scatter.png"))
            save_figure(plot_metric_histograms(df), str(out / "metric_histograms.png"))
            envelope = stable_error_histories(result, envelope_runs)
            if envelope is not None:
                save_figure(plot_error_envelope(*envelope), str(out / "error_envelope.png"))
    except (KeyboardInterrupt, SystemError) as exc:
        # Ctrl-C inside compiled code (re-flying the envelope runs) surfaces as a
        # SystemError whose context is the KeyboardInterrupt
        if isinstance(exc, SystemError) and not isinstance(exc.__context__, KeyboardInterrupt):
            raise
        alert_console.print(f"interrupted while writing the results: every finished run is in "
                          f"{escape(str(store))}; rerun with --resume to write them",
                          highlight=False)
        raise typer.Exit(130) from None
    _warn_step_check({"campaign": summary["step_check"]})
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


def _print_campaign_line(summary: dict, n_workers: int, scheduler, out: Path) -> None:
    """The one-line human summary of a campaign."""
    console.print(f"{summary['runs']} runs: {summary['stable']} stable, "
                  f"{summary['limit_cycle']} limit cycle, {summary['diverged']} "
                  f"diverged (stable fraction {summary['stable_fraction']:.3f}); wall "
                  f"{summary['wall_time_s']:.1f} s on {n_workers if scheduler is None else 'the'}"
                  f" {'workers' if scheduler is None else 'cluster'}  -> {out}",
                  highlight=False, markup=False)


@app.command()
def robustness(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    bending_filter: Annotated[str, typer.Option(
        "--filter", metavar="NAME", help=FILTER_HELP)] = "elliptic",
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
    workers: Annotated[int | None, typer.Option(
        "--workers", min=1, help="Local worker processes (default: all cores).")] = None,
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", metavar="ADDRESS",
        help="Dask scheduler address (tls://HOST:PORT with --tls-ca/"
        "--tls-cert/--tls-key, or tcp://HOST:PORT on a network you trust).")] = None,
    tls_ca: TlsCaOpt = None,
    tls_cert: TlsCertOpt = None,
    tls_key: TlsKeyOpt = None,
    dashboard: Annotated[bool, typer.Option(
        "--dashboard", help="Start the local cluster's Dask dashboard (on 127.0.0.1 only) "
        "and print its address; default: no dashboard.")] = False,
    as_json: JsonOpt = False,
) -> None:
    """Largest variation of the modal frequencies and shapes (varied together, the paper's
    Monte Carlo) for which every run stays stable, by bisection: robustness.json."""
    from flexlv.analysis.campaign import robustness_threshold
    from flexlv.plots.campaign import plot_robustness_levels
    from flexlv.plots.flight import save_figure

    v = _prepare(vehicle)
    filt = _filter(v, bending_filter)
    out = _out_dir(out, "robustness", overwrite)

    def show(level: dict) -> None:
        verdict = "all stable" if level["all_stable"] else "unstable runs"
        err_console.print(f"  +-{100 * level['spread']:.2f} %: {level['stable']}/"
                          f"{level['runs']} stable ({verdict})", highlight=False)

    def show_dashboard(link: str) -> None:
        err_console.print(f"dashboard (this machine only): {link}", highlight=False)

    with _cluster_client(scheduler, tls_ca, tls_cert, tls_key) as cluster:
        res = robustness_threshold(v, filt, runs_per_level=runs_per_level, seed=seed,
                                   upper=upper, tolerance=tolerance,
                                   workers=_worker_count(workers), scheduler=cluster,
                                   on_level=show,
                                   on_dashboard=show_dashboard if dashboard else None)
    with _writing(out):
        (out / "robustness.json").write_text(json_text(res.to_dict()))
        save_figure(plot_robustness_levels({filt.name: list(res.levels)}),
                    str(out / "robustness_levels.png"))
    _warn_step_check(res.step_check or {})
    if as_json:
        typer.echo(json_text(res.to_dict() | {"out": str(out)}))
        return
    lin = res.linear
    linear = ("" if lin is None else f"; linear flight loop stable up to "
              f"+-{100 * lin.threshold_fraction:.1f} % (set at t = {lin.critical_time_s:g} s, "
              f"{lin.critical_channel})")
    console.print(f"{filt.name}: stable up to +-{100 * res.threshold_fraction:.1f} % of "
                  f"modal frequency and shape variation (first unstable level "
                  f"+-{100 * res.first_unstable_fraction:.1f} %){linear}; {len(res.levels)} "
                  f"levels in {res.wall_time_s:.1f} s  -> {out}", highlight=False, markup=False)


@app.command()
def reproduce(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    quick: Annotated[bool, typer.Option(
        "--quick", help="A smaller study (Monte Carlo on the corners only, 4 %-wide "
        "robustness bisection, 32-run campaign): under a minute.")] = False,
    workers: Annotated[int | None, typer.Option(
        "--workers", min=1, help="Local worker processes for the Monte Carlo (default: all "
        "cores).")] = None,
) -> None:
    """The paper's whole study in one command: vehicle data, modes, linear models and the
    design point, loop analysis of both filters, nominal flights with wind, Monte-Carlo
    robustness; every table and figure in its own file, and report.html."""
    import time

    from flexlv.analysis.study import StudySettings, reproduce_study, study_steps
    from flexlv.report.study import write_study

    v = _prepare(vehicle)  # bad input: one message, exit 2, before any work
    n_steps = len(study_steps(v))
    out = _out_dir(out, "reproduce", overwrite)
    n = _worker_count(workers)
    settings = StudySettings.quick(n) if quick else StudySettings(workers=n)
    start = time.perf_counter()
    state = {"k": 0, "t": start}

    def on_step(name: str) -> None:
        now = time.perf_counter()
        if state["k"]:
            err_console.print(f"      done in {now - state['t']:.1f} s", highlight=False)
        state["k"] += 1
        state["t"] = now
        if name != "done":
            err_console.print(f"[{state['k']}/{n_steps}] {name}", highlight=False,
                              markup=False)

    res = reproduce_study(v, settings, on_step=on_step)
    err_console.print("[writing] tables, figures and report.html", highlight=False,
                      markup=False)
    with _writing(out):
        report = write_study(res, out)
    rob = ", ".join(f"{name} +-{100 * r.threshold_fraction:.1f} %"
                    for name, r in res.robustness.items())
    console.print(f"study of {res.vehicle_file.vehicle.name} in {time.perf_counter() - start:.0f}"
                  f" s: design point t = {res.linearization.design_time:g} s; robustness "
                  f"{rob}  -> {report}", highlight=False, markup=False)


@app.command()
def check(vehicle: VehicleOpt = "falcon9") -> None:
    """Validate a vehicle file by building everything a flight builds (modes, filters,
    flight computer, allocation) and print its key figures (exit status 2 if invalid)."""
    v = _prepare(vehicle)
    vf = v.file
    mp = vf.mass_properties
    bending = v.bending_frequencies_rad_s()
    modes = (", ".join(f"{w / (2 * 3.141592653589793):.3f}" for w in
                       sorted(set(round(float(x), 9) for x in bending)))
             + " Hz" if bending.size else "rigid")
    console.print(
        f"{v.source}: ok - {vf.vehicle.name}, {len(vf.propulsion.engines)} engines, lift-off "
        f"mass {max(mp.mass_kg) / 1000:.1f} t, length {vf.geometry.length_m:g} m, bending "
        f"modes {modes}", highlight=False, markup=False)
    _print_filters(v)


def _print_filters(v) -> None:
    for f in v.describe_filters():
        console.print(f"  filter {f['name']} ({f['origin']}, order {f['order']})",
                      highlight=False, markup=False)


@app.command()
def vehicles() -> None:
    """List the bundled vehicle files and their bending filters."""
    from flexlv.model.prepared import prepare_vehicle
    from flexlv.model.vehicle import bundled_vehicles

    for name in bundled_vehicles():
        v = prepare_vehicle(name)
        console.print(f"{name}: {v.file.vehicle.description}", highlight=False, markup=False)
        _print_filters(v)


from flexlv.cli.screen import screen as _screen  # noqa: E402 - the helpers above first

app.command(name="screen")(_screen)


def main() -> None:
    """Entry point: run the app, turning input errors into exit status 2."""
    import matplotlib

    # the command line writes figures to files: a non-interactive backend, chosen here at
    # the edge (the plots modules leave a notebook's or an application's backend alone)
    matplotlib.use("Agg")
    # each invocation starts loud: an earlier `--quiet` call in the same process (a
    # notebook, a test) must not mute the eager `--version`, which runs before the root
    # callback sets the flag
    console.quiet = err_console.quiet = False
    try:
        app(args=_quiet_first(sys.argv)[1:], prog_name="flexlv", standalone_mode=True)
    except FlexlvInputError as exc:
        alert_console.print(f"[bold red]error:[/bold red] {escape(one_line(str(exc)))}",
                          highlight=False)
        sys.exit(2)


if __name__ == "__main__":
    main()
