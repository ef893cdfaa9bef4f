"""Flights and campaigns as :class:`xarray.Dataset` with units and long names (CF
conventions), and their netCDF files.

Every flexlv column names its unit in its suffix (``_m``, ``_mps``, ``_deg_s``...); this
module turns the suffix into a CF/UDUNITS unit string in the variable's ``units``
attribute, so that ``xarray.open_dataset("timeseries.nc")`` gives labelled arrays whose
units a reader (or ``pint-xarray``) can use.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from flexlv import __version__
from flexlv.validation import checked_arguments

if TYPE_CHECKING:
    from flexlv.flight.simulate import SimulationResult

__all__ = ["campaign_dataset", "flight_dataset", "units_of", "write_netcdf"]

#: Column suffix -> CF unit string, longest suffix first.
_SUFFIX_UNITS = (
    ("_deg_s", "degree s-1"), ("_rad_s", "rad s-1"), ("_mps2", "m s-2"), ("_mps", "m s-1"),
    ("_pa_deg", "Pa degree"), ("_per_s", "s-1"), ("_kgm2", "kg m2"), ("_hz", "Hz"),
    ("_deg", "degree"), ("_rad", "rad"), ("_pa", "Pa"), ("_kg", "kg"), ("_n", "N"),
    ("_m", "m"), ("_s", "s"), ("_rel", "1"), ("_fraction", "1"),
)
#: Columns without a unit suffix.
_NAMED_UNITS = {"mach": "1", "index": "1", "seed": "1", "substeps": "1",
                "oscillation_amplitude": "m kg0.5", "status": "", "cause": ""}


def units_of(name: str) -> str:
    """The CF unit string of a flexlv column name.

    Modal coordinates of mass-normalised modes (``xi_<mode>``) are in m kg^0.5, their rates
    in m kg^0.5 s^-1.

    Parameters
    ----------
    name : str
        Column name, unit suffix included (e.g. ``altitude_m``).

    Raises
    ------
    KeyError
        A column whose unit flexlv does not know (every column must have one).
    """
    if name.startswith("xi_"):
        return "m kg0.5 s-1" if name.endswith("_rate") else "m kg0.5"
    if name in _NAMED_UNITS:
        return _NAMED_UNITS[name]
    for suffix, unit in _SUFFIX_UNITS:
        if name.endswith(suffix):
            return unit
    raise KeyError(f"no unit known for column {name!r}")


def _long_name(name: str) -> str:
    """The column name without its unit suffix, in words (``pitch_error_deg`` ->
    ``pitch error``)."""
    for suffix, _ in _SUFFIX_UNITS:
        if name.endswith(suffix) and len(name) > len(suffix):
            name = name[: -len(suffix)]
            break
    return name.replace("_", " ")


def _with_units(ds):
    for name in ds.variables:
        ds[name].attrs.setdefault("units", units_of(str(name)))
        ds[name].attrs.setdefault("long_name", _long_name(str(name)))
    return ds


@checked_arguments
def flight_dataset(result: SimulationResult):
    """A flight's time histories as a Dataset on the ``time_s`` coordinate.

    Parameters
    ----------
    result : SimulationResult
        Result of :func:`flexlv.flight.simulate.simulate`.

    Returns
    -------
    xarray.Dataset
        One variable per ``timeseries.csv`` column, ``units`` and ``long_name`` on each;
        global attributes: vehicle, status, cause, end time, plant step, flexlv version.
    """
    df = result.to_pandas().set_index("time_s")
    ds = _with_units(df.to_xarray())
    ds.attrs.update({"Conventions": "CF-1.8", "title": f"flexlv flight of {result.vehicle}",
                     "source": f"flexlv {__version__}", "vehicle": str(result.vehicle),
                     "status": result.status, "cause": result.cause,
                     "t_end_s": float(result.t_end), "plant_step_s": float(result.plant_step_s)})
    return ds


def campaign_dataset(result):
    """A campaign's runs as a Dataset on the ``run`` dimension (one row of ``runs.csv``
    per run; text columns as strings).

    Parameters
    ----------
    result : CampaignResult
        Result of :func:`flexlv.campaigns.campaign.run_campaign`.
    """
    df = result.to_pandas().rename(columns={"index": "run"}).set_index("run")
    ds = _with_units(df.to_xarray())
    ds.attrs.update({"Conventions": "CF-1.8", "source": f"flexlv {__version__}",
                     "bending_filter": result.spec.filter_name, "seed": int(result.spec.seed)})
    return ds


def write_netcdf(ds, path: str | os.PathLike) -> Path:
    """Write a Dataset as netCDF (version 3, scipy's writer: no HDF5 library needed).

    Parameters
    ----------
    ds : xarray.Dataset
        The dataset to write.
    path : str or os.PathLike
        Path of the netCDF file written.
    """
    out = Path(path)
    ds.to_netcdf(out, engine="scipy")
    return out
