"""Loading a vehicle file by bundled name or by path."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from pydantic import ValidationError

from flexlv.errors import VehicleFileError
from flexlv.model.schema import FieldError, VehicleFile
from flexlv.tomlfile import load_toml
from flexlv.validation import checked_arguments

_BUNDLED = "flexlv.model.vehicles"


def bundled_vehicles() -> list[str]:
    """Names of the vehicle files shipped with flexlv."""
    files = resources.files(_BUNDLED).iterdir()
    return sorted(f.name[:-5] for f in files if f.name.endswith(".toml"))


def resolve_vehicle_path(name_or_path: str | Path) -> Path:
    """Path of a bundled vehicle (by name) or of a user file.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        Bundled vehicle name (e.g. ``falcon9``) or path of a vehicle file.

    Raises
    ------
    VehicleFileError
        If neither a bundled name nor an existing file.
    """
    text = str(name_or_path)
    if text in bundled_vehicles():
        return Path(str(resources.files(_BUNDLED).joinpath(f"{text}.toml")))
    path = Path(text)
    if not path.is_file():
        raise VehicleFileError(text, "", "no such vehicle file, and not a bundled vehicle "
                               f"({', '.join(bundled_vehicles())})")
    return path


def _field_path(loc: tuple) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif str(part).startswith(("function-", "constrained-", "list[", "literal[")):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out


def validation_error(exc: ValidationError, source: str, reference: str = "") -> VehicleFileError:
    """The first error of a pydantic validation as a :class:`VehicleFileError` naming the
    file and the dotted field (``reference``: where the fields are documented).

    Parameters
    ----------
    exc : pydantic.ValidationError
        The validation error.
    source : str
        Name of the file in error messages.
    reference : str, optional
        Where the fields are documented, appended to the message (default empty).
    """
    errors = exc.errors(include_url=False)
    # A renamed field (other unit suffix) is both unknown and missing: name the unknown one.
    err = next((e for e in errors if e["type"] == "extra_forbidden"), errors[0])
    field = _field_path(err["loc"])
    cause = err.get("ctx", {}).get("error")
    if isinstance(cause, FieldError):
        field = f"{field}.{cause.field}" if field else cause.field
    msg = err["msg"]
    if err["type"] == "extra_forbidden":
        msg = "unknown field (check its name and unit suffix" + (
            f", {reference})" if reference else ")")
    elif err["type"] == "missing":
        msg = "required field is missing"
    elif msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if "input" in err and err["type"] != "missing" and not isinstance(err["input"], dict | list):
        msg += f" (got {err['input']!r})"
    return VehicleFileError(source, field, msg)


def parse_vehicle(data: dict, source: str) -> VehicleFile:
    """Validate a vehicle description already read into a dict.

    Parameters
    ----------
    data : dict
        Content of the vehicle file.
    source : str
        Name of the file in error messages.

    Raises
    ------
    VehicleFileError
        Naming ``source`` and the first offending field.
    """
    try:
        return VehicleFile.model_validate(data)
    except ValidationError as exc:
        raise validation_error(exc, source, "docs/vehicle-file.md") from None


@checked_arguments
def load_vehicle(name_or_path: str | Path) -> VehicleFile:
    """Read and validate a vehicle file.

    Parameters
    ----------
    name_or_path : str or Path
        A bundled vehicle name (``"falcon9"``) or the path of a TOML file.

    Returns
    -------
    VehicleFile
        The validated, immutable vehicle description (file units, as written).

    Raises
    ------
    VehicleFileError
        The file is missing, not TOML, or fails validation; the message names the file and
        the field.
    """
    return read_vehicle_file(resolve_vehicle_path(name_or_path))


def read_vehicle_file(path: Path) -> VehicleFile:
    """Read and validate the vehicle file at ``path`` (already resolved: no name look-up).

    Parameters
    ----------
    path : pathlib.Path
        Path of the vehicle TOML file.

    Raises
    ------
    VehicleFileError
        The file is not TOML, cannot be read, or fails validation.
    """
    return parse_vehicle(load_toml(path, VehicleFileError), str(path))
