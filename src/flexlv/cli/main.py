"""The ``flexlv`` command line.

Bad input (a vehicle file, an option, an output folder) ends with one clear message on
standard error and exit status 2, never a traceback.
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer
from rich.markup import escape

from flexlv.cli import campaigns, certify, design, flight, linear, studies
from flexlv.cli.common import alert_console, console, err_console
from flexlv.cli.screen import screen
from flexlv.errors import FlexlvInputError, JobStoppedError, one_line

app = typer.Typer(
    name="flexlv",
    help="Flight dynamics and attitude control of flexible launch vehicles.",
    epilog="Exit status: 0 done; 1 with --strict when a flight or a run does not end ok; "
    "2 bad input (one line naming the file, field or option); 3 stopped by the machine "
    "(a full or read-only disk, workers that cannot start: one line, every finished run "
    "kept, --resume continues); 130 interrupted (every finished run kept).",
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)

def _print_version(value: bool) -> None:
    if value:
        # start-up: imported when the command runs (flexlv starts in 0.44 s, not about 5 s)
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
    (one line naming the file, field or option); 3 stopped by the machine (a full or
    read-only disk, workers that cannot start; finished runs kept); 130 interrupted
    (finished runs kept).
    """
    console.quiet = err_console.quiet = quiet



# registered in the order `flexlv --help` lists them
for _command in (flight.simulate, flight.modes, linear.linearize, linear.calibrate_aero,
                 linear.slosh, studies.couplings,
                 linear.analyze, campaigns.montecarlo, campaigns.robustness,
                 campaigns.worst_case, studies.reproduce, studies.telemetry, flight.check,
                 flight.vehicles,
                 screen, design.design, studies.margins, certify.certify):
    # typer's own name for worst_case would be the same; said here so that every
    # command's name is the one `flexlv --help` shows
    app.command(name=_command.__name__.replace("_", "-"))(_command)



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
    except JobStoppedError as exc:
        alert_console.print(f"[bold red]error:[/bold red] {escape(one_line(str(exc)))}",
                          highlight=False)
        sys.exit(3)


if __name__ == "__main__":
    main()
