"""Campaign files (``--campaign FILE``): read, validated field by field, and checked against
the vehicle they name before a single run is flown.

A campaign file is TOML::

    [campaign]
    vehicle = "falcon9"        # bundled name, or a vehicle file (relative: to this file)
    filter = "elliptic"        # one of the vehicle's filters
    runs = 200                 # >= 1
    seed = 1                   # >= 0
    t_final_s = 120.0          # optional, > 0 [s]
    substeps = 4               # optional, >= 1
    check_after_s = 10.0       # >= 0 [s]
    integrator = "exponential" # optional: exponential (default) | rk4

    [[dispersion]]
    name = "mode_frequencies"  # docs/campaigns.md lists the names
    distribution = "uniform"   # uniform | normal | list
    half_width = 0.34          # (relative for scale quantities)
    corners = true

Every field is checked for its type (``runs = 1.5`` is refused, not truncated), range and
finiteness; an unknown key is refused; the first error is reported as
:class:`flexlv.errors.CampaignFileError` naming the file and the dotted field
(``dispersion[1].half_width``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictFloat,
    StrictInt,
    StrictStr,
    ValidationError,
)

from flexlv.campaigns.runs import campaign_vehicle
from flexlv.campaigns.spec import CampaignSpec, Dispersion
from flexlv.errors import CampaignFileError, FlexlvInputError
from flexlv.model.vehicle import bundled_vehicles, validation_error
from flexlv.tomlfile import load_toml
from flexlv.validation import checked_arguments

__all__ = ["MAX_CAMPAIGN_FILE_BYTES", "read_campaign_file"]

#: Largest campaign file read (a campaign file is a few hundred bytes; a bigger one is a
#: mistake, e.g. a data file given by accident).
MAX_CAMPAIGN_FILE_BYTES = 1 << 20


def _finite(x: float) -> float:
    if not math.isfinite(x):
        raise ValueError("must be a finite number")
    return x


#: A finite number: an int or float, never a bool or a string (strict), nan/inf refused.
Number = Annotated[StrictFloat, AfterValidator(_finite)]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CampaignTable(_Table):
    """``[campaign]``: what is flown (defaults as
    :class:`~flexlv.campaigns.spec.CampaignSpec`)."""

    vehicle: StrictStr = "falcon9"
    filter: StrictStr = "elliptic"
    runs: Annotated[StrictInt, Field(ge=1, le=10**9)] = 100
    seed: Annotated[StrictInt, Field(ge=0, lt=2**63)] = 0
    t_final_s: Annotated[Number, Field(gt=0.0)] | None = None
    substeps: Annotated[StrictInt, Field(ge=1, le=10**4)] | None = None
    check_after_s: Annotated[Number, Field(ge=0.0)] = 10.0
    integrator: Literal["exponential", "rk4"] = "exponential"
    # the form a turbulence_intensity dispersion flies (flexlv.model.turbulence.FORMS)
    turbulence: Literal["dryden", "von-karman"] = "dryden"


class DispersionEntry(_Table):
    """One ``[[dispersion]]`` (meaning as :class:`~flexlv.campaigns.spec.Dispersion`)."""

    name: StrictStr
    distribution: StrictStr = "uniform"
    half_width: Annotated[Number, Field(ge=0.0)] = 0.0
    sigma: Annotated[Number, Field(ge=0.0)] = 0.0
    mean: Number = 0.0
    values: tuple[Number, ...] = ()
    corners: StrictBool = False


class CampaignFile(_Table):
    """A whole campaign file."""

    campaign: CampaignTable = CampaignTable()
    dispersion: tuple[DispersionEntry, ...] = ()


def _read_toml(path: Path) -> dict:
    if not path.is_file():
        raise CampaignFileError(str(path), "", "not a campaign file (no such file, or not a "
                                "regular file)")
    try:
        too_big = path.stat().st_size > MAX_CAMPAIGN_FILE_BYTES
    except OSError as exc:
        raise CampaignFileError(str(path), "", f"cannot be read: {exc}") from None
    if too_big:
        raise CampaignFileError(str(path), "", f"larger than {MAX_CAMPAIGN_FILE_BYTES:,} "
                                "bytes: not a campaign file")
    return load_toml(path, CampaignFileError)


def _vehicle_reference(text: str, base: Path) -> str:
    """A bundled name as it is; a relative vehicle path against the campaign file's folder."""
    if text in bundled_vehicles() or Path(text).is_absolute():
        return text
    return str((base / text).resolve())


@checked_arguments
def read_campaign_file(path: str | Path):
    """Read, validate and check a campaign file.

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Returns
    -------
    CampaignSpec
        The campaign, its vehicle prepared (and cached for the workers) and its filter
        resolved, so that nothing in it can fail once runs are flying.

    Raises
    ------
    CampaignFileError
        Naming the file and the first offending field: an unreadable or unknown-keyed file,
        a wrong type or range, a dispersion that is not possible, a vehicle that does not
        load (``campaign.vehicle``, with the vehicle file's own message) or a filter it does
        not have (``campaign.filter``).
    """
    p = Path(path)
    where = str(p)
    try:
        data = CampaignFile.model_validate(_read_toml(p))
    except ValidationError as exc:
        err = validation_error(exc, where, "docs/campaigns.md")
        raise CampaignFileError(where, err.field, err.reason) from None
    dispersions = []
    for i, d in enumerate(data.dispersion):
        try:
            dispersions.append(Dispersion(**d.model_dump()))
        except ValueError as exc:
            raise CampaignFileError(where, f"dispersion[{i}]", str(exc)) from None
    c = data.campaign
    try:
        spec = CampaignSpec(vehicle=_vehicle_reference(c.vehicle, p.parent),
                            bending_filter=c.filter, runs=c.runs, seed=c.seed,
                            dispersions=tuple(dispersions), t_final_s=c.t_final_s,
                            substeps=c.substeps, check_after_s=c.check_after_s,
                            integrator=c.integrator, turbulence=c.turbulence)
    except ValueError as exc:
        raise CampaignFileError(where, "campaign", str(exc)) from None
    try:
        vehicle = campaign_vehicle(spec)
    except FlexlvInputError as exc:
        raise CampaignFileError(where, "campaign.vehicle", str(exc)) from None
    try:
        vehicle.filter(c.filter)
    except FlexlvInputError:
        raise CampaignFileError(where, "campaign.filter", (
            f"{c.filter!r} is not a filter of {vehicle.name} (it has "
            f"{', '.join(vehicle.filter_names)})")) from None
    return spec
