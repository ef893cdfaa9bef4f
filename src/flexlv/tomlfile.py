"""Reading the TOML input files (vehicle, modes, campaign) with one mapping of every parse
failure to the file's own error type, so that each says the same thing the same way."""

from __future__ import annotations

import tomllib
from pathlib import Path

from flexlv.errors import InputFileError

__all__ = ["load_toml", "parse_toml"]


def parse_toml(text: str, source: str, error: type[InputFileError]) -> dict:
    """Parse TOML text; a decoding error or a document nested too deeply for the parser
    (``RecursionError``) becomes ``error(source, "", "not valid TOML: ...")``.

    Parameters
    ----------
    text : str
        The file's content.
    source : str
        The file, as error messages name it.
    error : type
        The :class:`~flexlv.errors.InputFileError` subclass to raise.
    """
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(source, "", f"not valid TOML: {exc}") from None
    except RecursionError:
        raise error(source, "", "not valid TOML: nested too deeply") from None


def load_toml(path: Path, error: type[InputFileError]) -> dict:
    """Read and parse a TOML file; an unreadable file (OS error, not UTF-8) becomes
    ``error(path, "", "cannot be read: ...")``, a parse failure as :func:`parse_toml`.

    Parameters
    ----------
    path : Path
        The file.
    error : type
        The :class:`~flexlv.errors.InputFileError` subclass to raise.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise error(str(path), "", f"cannot be read: {exc}") from None
    return parse_toml(text, str(path), error)
