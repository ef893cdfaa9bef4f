"""Exceptions that the command line turns into one clear message and exit status 2."""

from __future__ import annotations


def one_line(text: str) -> str:
    """``text`` with every non-printable character (a newline in a field name a file
    smuggled in, a NUL) escaped, so that an error message stays one line.

    Parameters
    ----------
    text : str
        Text to escape.
    """
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in str(text))


class FlexlvInputError(Exception):
    """Bad user input: a file or an option that cannot be used. The message says why, on
    one line (non-printable characters from the input are escaped)."""

    def __str__(self) -> str:
        return one_line(super().__str__())


class InputFileError(FlexlvInputError):
    """An input file (vehicle, modes, campaign) that cannot be read or used.

    Attributes
    ----------
    path : str
        The file.
    field : str
        Dotted path of the offending field ("" when the file as a whole is unreadable).
    """

    def __init__(self, path: str, field: str, reason: str) -> None:
        self.path = path
        self.field = field
        self.reason = reason
        where = f"field '{one_line(field)}': " if field else ""
        super().__init__(one_line(f"{path}: {where}{reason}"))


class VehicleFileError(InputFileError):
    """A vehicle (or its modes) file that cannot be read or is not physically possible
    (attributes as :class:`InputFileError`)."""


class CampaignFileError(InputFileError):
    """A campaign file that cannot be read or describes no campaign flexlv can fly
    (attributes as :class:`InputFileError`)."""


class RequirementsFileError(InputFileError):
    """A requirements file (``flexlv design --requirements``) that cannot be read or holds
    an impossible requirement (attributes as :class:`InputFileError`)."""


class JobStoppedError(Exception):
    """A job that stopped for a cause outside its input: the disk filled, the file system
    became read-only, worker processes that cannot be started. What was finished is kept
    (a campaign's committed runs); the message says what to fix, and ``--resume``
    continues. The command line prints it on one line and exits with status 3."""

    def __str__(self) -> str:
        return one_line(super().__str__())


class ArgumentError(FlexlvInputError, TypeError, ValueError):
    """A public function's argument of the wrong kind or out of its range, named
    (``workers: expected an integer >= 1, got '2'``). Also a ``TypeError`` and a
    ``ValueError``, so that code catching what Python raises for a bad argument still
    catches it."""
