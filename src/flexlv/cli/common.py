"""What every ``flexlv`` command shares: the consoles, the common options, and the helpers
that turn bad input into one message and exit status 2 (the vehicle, the filter, the
output folder, the worker count, the cluster, a campaign's options).
"""

from __future__ import annotations

import atexit
import gc
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape

from flexlv.errors import one_line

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
SchedulerOpt = Annotated[str | None, typer.Option(
    "--scheduler", metavar="ADDRESS",
    help="Dask scheduler address: run on that cluster (tls://HOST:PORT with --tls-ca/"
    "--tls-cert/--tls-key; tcp:// is clear text: loopback or a network you trust, "
    "docs/campaigns.md Security).")]
WorkersOpt = Annotated[int | None, typer.Option(
    "--workers", min=1, help="Local worker processes (default: all cores).")]


_FREEZE_AT_EXIT = False


def skip_final_collections() -> None:
    """At this process's exit, freeze the heap (``gc.freeze``, registered once with
    ``atexit``) so that the interpreter's last garbage collections, which walk every
    object of numba, matplotlib, pandas and xarray, skip it: the exit of ``flexlv
    simulate`` 1.1-2.0 s -> 0.2 s at load 4-6 (docs/decisions.md #99; #100 did the same
    for ``montecarlo``). Objects are still freed by their reference counts; only
    reference cycles are left to the operating system, and the files a command writes
    are closed by then (``with`` blocks, ``write_text``)."""
    global _FREEZE_AT_EXIT
    if not _FREEZE_AT_EXIT:
        atexit.register(gc.freeze)
        _FREEZE_AT_EXIT = True


def fail(message: str) -> None:
    alert_console.print(f"[bold red]error:[/bold red] {escape(one_line(message))}",
                      highlight=False)
    raise typer.Exit(code=2)


def stop(message: str) -> None:
    """The job stopped for a cause outside its input (a full or read-only disk): one line,
    exit status 3 (what was finished is kept)."""
    alert_console.print(f"[bold red]error:[/bold red] {escape(one_line(message))}",
                      highlight=False)
    raise typer.Exit(code=3)


@contextmanager
def writing(out: Path) -> Iterator[None]:
    """Turn a failure to write results into the one-line message and exit status 3 (the
    folder took the job's manifest when it started, so the disk failed mid-job); once
    they are all written, mark the job in ``out`` complete."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.cli.outdir import finish_output_folder

    try:
        yield
        finish_output_folder(out)
    except OSError as exc:
        stop(f"--out {out}: cannot write results ({exc.strerror or exc}); the job's folder "
             "keeps what was written: free space or make it writable and run the command "
             "again with --overwrite (a campaign: --resume)")


def prepare(vehicle: str):
    """The prepared vehicle of ``--vehicle`` (bad input: one message, exit 2); a built-in
    filter of a vehicle without declared filters is designed when a command first asks
    for it (:func:`design_and_say`)."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.model.prepared import prepare_vehicle

    return prepare_vehicle(vehicle, designer=design_and_say)


def design_and_say(v, kind: str):
    """Design a built-in filter of ``v`` against the default requirements (kept, so once
    per vehicle), saying so on stderr: the designer of the command line's vehicles
    (:data:`flexlv.model.prepared.Designer`)."""
    # start-up: imported when a built-in is first designed (the design machinery is large)
    from flexlv.model.designed_filters import cache_folder, stored_designs
    from flexlv.studies.builtin_filters import design_builtin

    kept = stored_designs(v.design_key, v.name).get(kind)
    if kept is not None:
        return kept
    alert_console.print(f"{escape(v.name)}: designing its built-in {kind} filter against "
                        "the default requirements (once: kept in "
                        f"{escape(str(cache_folder()))})", highlight=False)
    d = design_builtin(v, kind, reuse=False)  # not kept: looked up just above
    verdict = (f"designed, smallest requirement slack {d.min_slack:+.0%}" if d.passed
               else f"refused: the best found misses {d.worst}")
    alert_console.print(f"  built-in {kind}: {escape(verdict)} ({d.evaluations} "
                        f"evaluations, {d.wall_time_s:.0f} s)", highlight=False)
    return d


def resolve_filter(v, name: str, option: str = "--filter"):
    """The vehicle's filter named by ``option`` (unknown: one message naming the option,
    exit 2)."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.errors import VehicleFileError

    if str(name).strip().lower() not in {n.lower() for n in v.filter_names}:
        fail(f"{option} {name}: {v.name} has the filters {', '.join(v.filter_names)}")
    try:
        return v.filter(name)
    except VehicleFileError as exc:
        fail(f"{option} {name}: {exc}")


FILTER_HELP = ("Bending filter of the pitch and yaw channels: one the vehicle file declares "
               "([[filters]]; Falcon 9: the paper's notch G_N and elliptic G_E) or a built-in "
               "designed on the vehicle's own modes: notch, elliptic, butterworth, none "
               "(flexlv check lists them).")
FilterOpt = Annotated[str, typer.Option("--filter", metavar="NAME", help=FILTER_HELP)]


def warn_step_check(checks: dict) -> None:
    """A warning for every step check whose verdicts changed at half the step."""
    for where, check in checks.items():
        if check and check.get("verdict_flips"):
            alert_console.print(f"[bold yellow]warning:[/bold yellow] step check ({where}): "
                              f"{len(check['verdict_flips'])} of {check['runs']} runs change "
                              "verdict at half the step (runs "
                              f"{', '.join(map(str, check['verdict_flips'][:10]))}); force a "
                              "finer step with substeps", highlight=False)


def worker_count(requested: int | None, runs: int | None = None) -> int:
    """Local worker processes: the request (default all cores), capped at the cores this
    process may use and at the number of runs (more processes than either only slow a
    campaign down); a capped request is said."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.campaigns.execution import default_workers

    cores = default_workers()
    n = min(requested or cores, cores, max(1, runs) if runs is not None else cores)
    if requested is not None and n < requested:
        of_runs = "" if runs is None else f", {runs} runs"
        err_console.print(f"note: --workers {requested} capped at {n} ({cores} cores"
                          f"{of_runs})", highlight=False)
    return n


def out_dir(path: Path, command: str, overwrite: bool, *, resume: bool = False) -> Path:
    """The output folder claimed for this job (:func:`flexlv.cli.outdir.claim_output_folder`:
    created if missing; refused if it is or holds a link, or holds another job's results
    without --overwrite); bad folder: one message, exit 2."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.cli.outdir import OutputFolderError, claim_output_folder

    try:
        return claim_output_folder(path, command, overwrite=overwrite, resume=resume)
    except OutputFolderError as exc:
        fail(str(exc))
    raise AssertionError("unreachable")  # fail raises


def check_scheduler_address(address: str) -> None:
    """Refuse a ``--scheduler`` that is not ``tcp://HOST:PORT`` or ``tls://HOST:PORT`` (one
    line, exit 2) before any client is made: a client built on a malformed address fails
    late and leaves a thread that times out after the command ends."""
    scheme, sep, location = address.partition("://")
    host, colon, port = location.rpartition(":")
    if (not sep or scheme not in ("tcp", "tls") or not colon or not host
            or any(c.isspace() or c in "/?#@" for c in host)
            or not port.isdigit() or not 0 < int(port) < 65536):
        fail(f"--scheduler {address}: expected tcp://HOST:PORT or tls://HOST:PORT (e.g. "
             "tcp://127.0.0.1:8786)")


@contextmanager
def cluster_client(scheduler: str | None, ca: Path | None, cert: Path | None,
                    key: Path | None) -> Iterator:
    """``--scheduler`` as what the campaign functions take: None (local), the address
    (tcp://), or a ``distributed.Client`` over TLS (tls:// with the three PEM files)."""
    given = [x for x in (ca, cert, key) if x is not None]
    if scheduler is not None:
        check_scheduler_address(scheduler)
    if scheduler is None:
        if given:
            fail("--tls-ca/--tls-cert/--tls-key need --scheduler tls://HOST:PORT")
        yield None
        return
    if scheduler.startswith("tls://"):
        if len(given) != 3:
            fail(f"--scheduler {scheduler}: a TLS cluster needs --tls-ca, --tls-cert and "
                  "--tls-key")
        for opt, f in (("--tls-ca", ca), ("--tls-cert", cert), ("--tls-key", key)):
            if not f.is_file():
                fail(f"{opt} {f}: no such file")
        from distributed import Client, Security

        sec = Security(tls_ca_file=str(ca), tls_client_cert=str(cert),
                       tls_client_key=str(key), require_encryption=True)
        try:
            client = Client(scheduler, security=sec, set_as_default=False, timeout=30)
        except (OSError, TimeoutError) as exc:
            fail(f"--scheduler {scheduler}: cannot connect over TLS ({exc})")
        try:
            yield client
        finally:
            client.close()
        return
    if given:
        fail(f"--scheduler {scheduler}: --tls-* options need a tls:// address")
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
        fail(f"--scheduler {scheduler}: cannot connect ({exc})")
    try:
        yield client
    finally:
        client.close()



def refuse_options_a_campaign_sets(ctx: typer.Context, campaign: Path | None,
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
        fail(f"--campaign {campaign} sets {', '.join(options.values())} itself: "
              f"{', '.join(given)} would be ignored; drop {'it' if len(given) == 1 else 'them'}"
              " or edit the campaign file")


def campaign_spec_from_options(vehicle: str, bending_filter: str, runs: int,
                               spread: float | None, seed: int, campaign: Path | None):
    """The campaign of the montecarlo options (a TOML file, or the paper's modal spread)."""
    # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.campaigns.campaign_file import read_campaign_file
    from flexlv.campaigns.spec import CampaignSpec, paper_dispersions

    if campaign is not None:
        # validated and checked against its vehicle and filter; a CampaignFileError names
        # the file and field (exit 2 in main)
        return read_campaign_file(campaign)
    v = prepare(vehicle)  # bad vehicle input -> one message, exit 2
    filt = resolve_filter(v, bending_filter)
    if spread is None:
        fail("--spread is required without --campaign: give the relative modal variation "
              "in [0, 1) (0.34 = +-34 %)")
    if not (0.0 <= spread < 1.0):
        fail(f"--spread {spread}: give the relative modal variation in [0, 1) (0.34 = +-34 %)"
              " or a --campaign file")
    try:
        return CampaignSpec(vehicle=v, bending_filter=filt, runs=runs, seed=seed,
                            dispersions=paper_dispersions(spread))
    except ValueError as exc:
        fail(str(exc))




def warn_rigid_loop(v, bending_filter, lin=None) -> bool:
    """Warn (stderr, never muted) when ``bending_filter`` leaves the vehicle's *rigid*
    flight loop unstable at some time of the flight: its phase lag at the rigid
    crossover, which no bending model excuses (issue 29, item 2). ``lin``: the models
    along the flight (default: linearised here, about 1-3 s). Returns whether it warned.
    """
    if v.modes is None:
        return False
    bf = v.filter(bending_filter)
    if bf.name == "none":
        return False
    # start-up: imported when the check runs (flexlv starts in 0.44 s, not about 5 s)
    from flexlv.control.requirements import rigid_loop_unstable_times
    from flexlv.linear.linearize import linearize_trajectory

    lin = linearize_trajectory(v) if lin is None else lin
    bad = rigid_loop_unstable_times(v, bf, lin)
    if not bad:
        return False
    alert_console.print(
        f"[bold yellow]warning:[/bold yellow] filter {escape(bf.name)} leaves the rigid "
        f"flight loop UNSTABLE at {len(bad)} of {len(lin.times)} times ({bad[0]:g}-"
        f"{bad[-1]:g} s): its phase lag at the rigid crossover; choose another filter "
        "or design one (flexlv design)", highlight=False)
    return True
