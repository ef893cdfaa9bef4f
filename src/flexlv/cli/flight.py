"""``flexlv simulate``, ``modes``, ``check`` and ``vehicles``: one flight and the vehicle."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.markup import escape

from flexlv.cli import disturbances as dist
from flexlv.cli.common import (
    FilterOpt,
    JsonOpt,
    OutOpt,
    OverwriteOpt,
    StrictOpt,
    VehicleOpt,
    console,
    design_and_say,
    err_console,
    fail,
    out_dir,
    prepare,
    resolve_filter,
    skip_final_collections,
    warn_rigid_loop,
    writing,
)
from flexlv.report.jsonfile import json_text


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
    bending_filter: FilterOpt = "elliptic",
    engine_out: dist.EngineOutOpt = None,
    engine_out_transient: dist.EngineOutTransientOpt = 0.2,
    engine_out_latency: dist.EngineOutLatencyOpt = 0.1,
    wind_profile: dist.WindProfileOpt = None,
    gust: dist.GustOpt = None,
    turbulence: dist.TurbulenceOpt = "none",
    turbulence_intensity: dist.TurbulenceIntensityOpt = "moderate",
    sensor_noise: dist.SensorNoiseOpt = None,
    seed: dist.SeedOpt = 0,
    delay_ms: Annotated[float, typer.Option(
        "--delay-ms", help="Transport delay added to every attitude command \\[ms] (a "
        "time-domain margin's probe; flexlv margins --time-domain).")] = 0.0,
    loop_gain_db: Annotated[float, typer.Option(
        "--loop-gain-db", help="Factor on every attitude command \\[dB] (a time-domain "
        "margin's probe).")] = 0.0,
    as_json: JsonOpt = False,
    strict: StrictOpt = False,
) -> None:
    """Fly the nonlinear 6-DOF ascent and write timeseries.csv, summary.json and plots."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.flight.precompile import LoopCompiler, compile_flight
    from flexlv.flight.simulate import SimulationOptions, flight_records
    from flexlv.flight.simulate import simulate as run_simulation

    if t_final is not None and not (0.0 < t_final <= 3600.0):
        fail(f"--t-final {t_final}: must be in (0, 3600] s")
    if wind_knots is not None and not (abs(wind_knots) <= 500.0):
        fail(f"--wind-knots {wind_knots}: must be within +/-500 knots")
    if integrator not in ("exponential", "rk4"):
        fail(f"--integrator {integrator}: must be exponential or rk4")
    if not (0.0 <= delay_ms <= 10_000.0):
        fail(f"--delay-ms {delay_ms}: must be in [0, 10000] ms")
    if not (-60.0 <= loop_gain_db <= 60.0):
        fail(f"--loop-gain-db {loop_gain_db}: must be within +/-60 dB")
    skip_final_collections()  # the exit without the last collections: 1-2 s -> 0.2 s
    # a cold numba cache: the loop's compile child starts now (numba's own start-up while
    # the vehicle is prepared, decision #99); the figures' child imports matplotlib
    loop = LoopCompiler()
    plotter = _Plotter()
    try:
        v = prepare(vehicle)
        vf = v.file
        filt = resolve_filter(v, bending_filter)
        if not rigid and vf.modes is None:
            err_console.print("note: this vehicle has no bending modes; flying it rigid",
                              highlight=False)
        try:
            opts = SimulationOptions(t_final=t_final, wind_knots=wind_knots, substeps=substeps,
                                     integrator=integrator, rigid=rigid, bending_filter=filt,
                                     command_delay_s=delay_ms * 1e-3,
                                     loop_gain=10.0 ** (loop_gain_db / 20.0),
                                     **dist.disturbance_options(
                                         engine_out, engine_out_transient, engine_out_latency,
                                         wind_profile, gust, turbulence, turbulence_intensity,
                                         sensor_noise, seed))
            if opts.engine_out:
                # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
                from flexlv.model.engines import check_failures

                check_failures(opts.engine_out, len(vf.propulsion.engines))
        except ValueError as exc:
            fail(str(exc))
        out = out_dir(out, "simulate", overwrite)  # every input checked before any work
        if not rigid and filt.name not in v.declared_filters:
            # a built-in filter (designed on the modes by a rule, not by the user): said
            # before the flight when it makes the rigid loop unstable
            warn_rigid_loop(v, filt)
        with console.status(f"simulating {escape(vf.vehicle.name)} (compiling on first use)"):
            # a cold numba cache: the core compiled on two processes at once (decision #89)
            compile_flight(*flight_records(v, opts), meanwhile=_import_writers, loop=loop)
            result = run_simulation(v, opts)
        # start-up: the writers imported once the flight is flown (xarray: 0.4 s)
        from flexlv.interop.csvfile import write_float_csv
        from flexlv.interop.netcdf import flight_dataset, write_netcdf

        df = result.to_pandas()
        summary = result.summary()
        title = vf.vehicle.name.replace("$", r"\$") + ": "  # no mathtext from user text
        with writing(out):
            plotter.start(df, title, out)  # the figures on the other core meanwhile
            write_float_csv(df, out / "timeseries.csv")  # pandas' bytes, 0.6 s not 2.2 s
            write_netcdf(flight_dataset(result), out / "timeseries.nc")
            (out / "summary.json").write_text(json_text(summary))
            plotter.finish()
        if as_json:
            typer.echo(json_text(summary | {"out": str(out)}))
        else:
            _print_flight_line(result, summary, out)
        if strict and result.status != "ok":
            raise typer.Exit(1)
    finally:
        loop.close()
        plotter.close()


def _write_plots(df, title: str, out: Path) -> None:
    """The flight's three figures (euler_angles.png, controller_commands.png,
    trajectory.png)."""
    # start-up: matplotlib (0.7 s), imported by the process that draws
    from flexlv.plots.flight import (
        plot_controller_commands,
        plot_euler_angles,
        plot_trajectory,
        save_figure,
    )

    save_figure(plot_euler_angles(df, title + "Euler angles and attitude errors"),
                str(out / "euler_angles.png"))
    save_figure(plot_controller_commands(df, title + "controller commands"),
                str(out / "controller_commands.png"))
    save_figure(plot_trajectory(df, title + "trajectory"), str(out / "trajectory.png"))


def _plot_worker(conn) -> None:  # noqa: ANN001
    code = 1
    try:
        # start-up: matplotlib (0.7 s), imported in this child while the flight runs
        import flexlv.plots.flight  # noqa: F401

        job = conn.recv()
        if job is not None:
            _write_plots(*job)
            code = 0
    except BaseException:  # noqa: BLE001 - the parent plots again and reports the error
        code = 1
    os._exit(code)  # no interpreter teardown in a forked child


class _Plotter:
    """The flight's figures drawn by a forked process: started with the command, it imports
    matplotlib while this one prepares and flies the vehicle, and draws while this one
    writes the tables (0.7 s of imports and 1.4 s of figures off the command's path on
    two cores: docs/decisions.md #89). Without fork or a second core, or when the child
    fails, the figures are drawn here."""

    def __init__(self) -> None:
        import multiprocessing

        self.proc = self.conn = None
        self.job = None
        if sys.platform == "win32" or (os.cpu_count() or 1) < 2:
            return
        try:
            ctx = multiprocessing.get_context("fork")
            recv, self.conn = ctx.Pipe(duplex=False)
            self.proc = ctx.Process(target=_plot_worker, args=(recv,), daemon=True)
            self.proc.start()
        except (OSError, ValueError):
            self.proc = self.conn = None

    def start(self, df, title: str, out: Path) -> None:
        """Hand the table over (the figures are drawn meanwhile)."""
        self.job = (df, title, out)
        if self.proc is not None:
            try:
                self.conn.send(self.job)
            except (OSError, ValueError):
                self.close()

    def finish(self) -> None:
        """Wait for the figures; draw them here if the child did not."""
        ok = False
        if self.proc is not None:
            self.proc.join()
            ok = self.proc.exitcode == 0
            self.proc = None
        if not ok:
            _write_plots(*self.job)

    def close(self) -> None:
        """Stop the child without figures (the command ended early)."""
        if self.proc is not None:
            try:
                self.conn.send(None)
            except (OSError, ValueError):
                self.proc.terminate()
            self.proc.join()
            self.proc = None


def _import_writers() -> None:
    """The module that writes a flight's netCDF file (xarray: 0.4 s), imported while numba's
    cold cache is being filled by the other process."""
    # start-up: xarray (0.4 s), imported while this process would wait for the child
    import flexlv.interop.netcdf  # noqa: F401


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



def modes(
    out: OutOpt,
    overwrite: OverwriteOpt = False,
    vehicle: VehicleOpt = "falcon9",
    fuel: Annotated[float | None, typer.Option(
        "--fuel", help="Fuel fraction 0..1 of the analysis. Default: the vehicle's "
        "modes.reference_fuel_fraction.")] = None,
) -> None:
    """Free-free modal analysis: writes modes.json, modes.csv and the mode-shape plots."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.model.modal import modal_analysis
    from flexlv.plots.flight import save_figure
    from flexlv.plots.modes import plot_bending_shapes, plot_displacement_and_slope

    if fuel is not None and not (0.0 <= fuel <= 1.0):
        fail(f"--fuel {fuel}: must be a fraction in [0, 1]")
    v = prepare(vehicle)
    out = out_dir(out, "modes", overwrite)  # every input checked before any work
    res = modal_analysis(v, fuel)
    data = res.to_dict()
    with writing(out):
        (out / "modes.json").write_text(json_text(data))
        res.to_pandas().to_csv(out / "modes.csv", index=False, float_format="%.9g")
        save_figure(plot_bending_shapes(res), str(out / "bending_shapes.png"))
        save_figure(plot_displacement_and_slope(res), str(out / "displacement_slope.png"))
    freqs = ", ".join(f"{m['frequency_hz']:.3f}" for m in data["modes"] if m["plane"] == "y")
    console.print(f"{res.vehicle} at fuel {res.fuel_fraction:g}: bending modes {freqs} Hz "
                  f"(each in y and z), orthonormality error {res.orthonormality_error:.1e}"
                  f"  -> {out}", highlight=False, markup=False)



def check(vehicle: VehicleOpt = "falcon9") -> None:
    """Validate a vehicle file by building everything a flight builds (modes, filters,
    flight computer, allocation) and print its key figures (exit status 2 if invalid)."""
    v = prepare(vehicle)
    vf = v.file
    mp = vf.mass_properties
    bending = v.bending_frequencies_rad_s()
    modes = (", ".join(f"{w / (2 * 3.141592653589793):.3f}" for w in
                       sorted(set(round(float(x), 9) for x in bending)))
             + " Hz" if bending.size else "rigid")
    if bending.size:
        # the flight's mode tables at the reference fuel: said where they are interpolated
        # (flexlv modes solves the beam at that fuel and may differ by the interpolation)
        ref = vf.modes.reference_fuel_fraction if vf.modes else 1.0
        nodes = np.asarray(v.modes.fuel_nodes, float)
        at_node = bool(np.any(np.isclose(nodes, ref, rtol=0.0, atol=1e-9)))
        modes += f" at fuel {ref:g}" + ("" if at_node else (
            " (interpolated between the mode tables' fuel nodes "
            + ", ".join(f"{x:g}" for x in nodes) + ")"))
    verdicts: dict[str, str] = {}
    if v.pending_filters:
        v = v.with_designs({k: design_and_say(v, k) for k in v.pending_filters})
    if v.modes is not None:
        # start-up: imported when the check runs (flexlv starts in 0.44 s, not about 5 s)
        from flexlv.control.requirements import DEFAULT_REQUIREMENTS, LoopSet
        from flexlv.linear.linearize import linearize_trajectory

        lin = linearize_trajectory(v)  # the filters' rigid loops judged along the flight
        for name in v.filters:
            warn_rigid_loop(v, name, lin)
        # each filter with the vehicle's gains against the default requirements (a
        # built-in beside declared filters is a rule on the modes, not a design)
        loops = LoopSet(v, lin)
        for name in v.filters:
            if name != "none":
                verdicts[name] = requirement_verdict(loops.table(v.filter(name)))
    console.print(
        f"{v.source}: ok - {vf.vehicle.name}, {len(vf.propulsion.engines)} engines, lift-off "
        f"mass {max(mp.mass_kg) / 1000:.1f} t, length {vf.geometry.length_m:g} m, bending "
        f"modes {modes}", highlight=False, markup=False)
    _print_propellant(vf)
    _print_filters(v, verdicts)
    if any(x.startswith("misses") for x in verdicts.values()):
        console.print(f"  (default requirements: {DEFAULT_REQUIREMENTS.summary()}; flexlv "
                      "design finds a filter and gains that meet them)", highlight=False,
                      markup=False)


def _print_propellant(vf) -> None:
    """The specific impulse the file gives or implies, and the propellant budget."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.model.engines import PLAUSIBLE_VACUUM_ISP_S, propellant_summary

    s = propellant_summary(vf)
    lo, hi = PLAUSIBLE_VACUUM_ISP_S
    if s.from_thrust:
        line = (f"  propellant {s.propellant_kg / 1000:.1f} t, mass flow from the thrust "
                f"(Isp {s.vacuum_isp_s:.1f} s vacuum, {s.sea_level_isp_s:.1f} s sea level): "
                + (f"runs out at {s.exhausted_s:.1f} s, before the end of the burn "
                   f"({vf.fuel_schedule.burn_time_s:g} s): the engines stop there"
                   if s.exhausted_s is not None else
                   f"{s.left_at_end_kg / 1000:.1f} t left at {vf.fuel_schedule.burn_time_s:g} s"))
    else:
        line = (f"  propellant {s.propellant_kg / 1000:.1f} t burnt evenly over "
                f"{vf.fuel_schedule.burn_time_s:g} s: with the thrust that implies an Isp of "
                f"{s.vacuum_isp_s:.1f} s vacuum ({s.sea_level_isp_s:.1f} s sea level)")
        if not lo <= s.vacuum_isp_s <= hi:
            line += (f"; warning: outside {lo:g}-{hi:g} s, no chemical engine: give "
                     "propulsion.vacuum_specific_impulse_s (and a throttle) for a mass flow "
                     "that follows the thrust")
    console.print(line, highlight=False, markup=False)


def requirement_verdict(table) -> str:
    """One line on a requirement table: met, or the worst failed requirement (the most
    negative slack relative to its bound) and where.

    Parameters
    ----------
    table : RequirementTable
        The table.
    """
    if table.passed:
        return "meets the default requirements"
    if not table.stable:
        t = table.unstable_times_s
        return (f"misses the default requirements: closed loop unstable at {len(t)} judged "
                f"times ({t[0]:g}-{t[-1]:g} s)")
    r = min((r for r in table.rows if not r.passed),
            key=lambda r: r.slack / max(abs(r.required), 1.0))
    return (f"misses the default requirements: {r.name} {r.worst:.2f} at {r.t_s:g} s "
            f"{r.channel} ({r.sense} {r.required:g})")


def _print_filters(v, verdicts: dict | None = None) -> None:
    for f in v.describe_filters():
        verdict = (verdicts or {}).get(f["name"]) or f.get("refused")
        order = f", order {f['order']}" if f["order"] is not None else ""
        console.print(f"  filter {f['name']} ({f['origin']}{order})"
                      + (f": {verdict}" if verdict else ""), highlight=False, markup=False)


def vehicles() -> None:
    """List the bundled vehicle files and their bending filters."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.model.prepared import prepare_vehicle
    from flexlv.model.vehicle import bundled_vehicles

    for name in bundled_vehicles():
        v = prepare_vehicle(name)
        console.print(f"{name}: {v.file.vehicle.description}", highlight=False, markup=False)
        _print_filters(v)

