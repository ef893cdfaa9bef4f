"""Where a vehicle's designed built-in filters are kept: bundled with flexlv, or cached.

A vehicle file that declares no ``[[filters]]`` flies built-in ``notch``, ``elliptic`` and
``butterworth`` filters designed for it against the default requirements by
:mod:`flexlv.studies.builtin_filters` (docs/decisions.md #92). A design costs a search
(10-60 s per filter), so it is kept, keyed by a digest of everything it depends on:

- the validated vehicle file (every field, as :meth:`VehicleFile.model_dump` gives it,
  so an ``extends`` chain and its defaults are part of it) and its modes file's bytes;
- :data:`BUILTIN_DESIGN_VERSION`, which names the design settings (the default
  requirements, the search's budget and seed) and changes when they do.

A design is found first among the bundled vehicles' designs
(``model/vehicles/designed/<name>.json``, made by ``python -m
flexlv.studies.builtin_filters``), then in the user's cache (``$FLEXLV_CACHE_DIR``, else
``$XDG_CACHE_HOME/flexlv``, else ``~/.cache/flexlv``; ``builtin-filters/<digest>.json``).
The design is deterministic (a fixed seed), so whether it came from the cache or was
designed now changes only the time a command takes, never its result. This module only
reads and writes those records (the model room does no design).
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

from flexlv.model.filters import BendingFilter

if TYPE_CHECKING:
    from flexlv.model.vehicle import VehicleFile

#: The built-in filters designed for a vehicle without declared filters.
DESIGNED_KINDS: tuple[str, ...] = ("notch", "elliptic", "butterworth")
#: Names the design settings (default requirements, search budget, seed); a record made
#: with other settings is not used. Changed with them (test: the bundled records' settings
#: equal :func:`flexlv.studies.builtin_filters.builtin_design_settings`).
BUILTIN_DESIGN_VERSION = "2"
#: Environment variable naming the cache folder.
CACHE_ENV = "FLEXLV_CACHE_DIR"


@dataclass(frozen=True)
class BuiltinDesign:
    """One built-in filter as designed for a vehicle (or refused).

    Attributes
    ----------
    kind : str
        ``"notch"``, ``"elliptic"`` or ``"butterworth"``.
    bending_filter : BendingFilter or None
        The designed filter; None when refused.
    passed : bool
        Whether it meets the default requirements at every judged time.
    min_slack : float
        Its smallest requirement slack (a fraction of the bound; negative: missed).
    worst : str
        The worst requirement, its value and where (a sentence; "" when passed).
    evaluations : int
        Requirement tables the search evaluated.
    wall_time_s : float
        How long the design took [s].
    variables : dict
        The designed variables (units in the names).
    """

    kind: str
    bending_filter: BendingFilter | None
    passed: bool
    min_slack: float
    worst: str
    evaluations: int
    wall_time_s: float
    variables: dict

    @property
    def refused(self) -> bool:
        """Whether the kind is refused (no filter of it meets the requirements)."""
        return self.bending_filter is None

    def to_dict(self) -> dict[str, Any]:
        """JSON-able record (:meth:`from_dict` inverts it)."""
        return {"kind": self.kind, "passed": self.passed, "min_slack": self.min_slack,
                "worst": self.worst, "evaluations": self.evaluations,
                "wall_time_s": self.wall_time_s, "variables": dict(self.variables),
                "filter": (self.bending_filter.to_dict() if self.bending_filter is not None
                           else None)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BuiltinDesign:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            A record as :meth:`to_dict` writes it.
        """
        f = d.get("filter")
        return cls(kind=str(d["kind"]),
                   bending_filter=BendingFilter.from_dict(f) if f is not None else None,
                   passed=bool(d["passed"]), min_slack=float(d["min_slack"]),
                   worst=str(d.get("worst", "")), evaluations=int(d.get("evaluations", 0)),
                   wall_time_s=float(d.get("wall_time_s", 0.0)),
                   variables=dict(d.get("variables", {})))


def design_digest(vf: VehicleFile, modes_file: Path | None) -> str:
    """The key of a vehicle's built-in designs: SHA-256 of the validated file's every
    field, its modes file's bytes and :data:`BUILTIN_DESIGN_VERSION`.

    Parameters
    ----------
    vf : VehicleFile
        The validated vehicle file.
    modes_file : pathlib.Path or None
        Its modes file (None: the beam model or a rigid vehicle).
    """
    h = hashlib.sha256()
    h.update(BUILTIN_DESIGN_VERSION.encode())
    h.update(json.dumps(vf.model_dump(mode="json"), sort_keys=True, default=str).encode())
    if modes_file is not None and modes_file.is_file():
        h.update(modes_file.read_bytes())
    return h.hexdigest()


def cache_folder() -> Path:
    """The user's cache folder for designed filters (``$FLEXLV_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/flexlv``, else ``~/.cache/flexlv``; ``builtin-filters`` in it)."""
    root = os.environ.get(CACHE_ENV)
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME")
        root = str(Path(xdg) / "flexlv") if xdg else str(Path.home() / ".cache" / "flexlv")
    return Path(root) / "builtin-filters"


def bundled_design_file(name: str) -> Path:
    """Where a bundled vehicle's designs are kept (``model/vehicles/designed/<name>.json``).

    Parameters
    ----------
    name : str
        The bundled vehicle's name.
    """
    return Path(str(resources.files("flexlv") / "model" / "vehicles" / "designed"
                    / f"{name}.json"))


def _records_in(path: Path, digest: str) -> dict[str, BuiltinDesign]:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}  # absent or unreadable (a half-written cache file): designed again
    if not isinstance(data, dict) or data.get("digest") != digest:
        return {}
    try:
        return {k: BuiltinDesign.from_dict(d) for k, d in data.get("designs", {}).items()}
    except (KeyError, TypeError, ValueError):
        return {}


def stored_designs(digest: str, name: str) -> dict[str, BuiltinDesign]:
    """The designs kept for a digest: the bundled vehicle's of ``name`` if its digest
    matches, and the cache's (the cache's override none of the bundled ones).

    Parameters
    ----------
    digest : str
        :func:`design_digest` of the vehicle.
    name : str
        The vehicle's name (``[vehicle] name``).
    """
    out = _records_in(cache_folder() / f"{digest}.json", digest)
    out.update(_records_in(bundled_design_file(name), digest))
    return out


def write_designs(path: Path, digest: str, vehicle_name: str,
                  designs: dict[str, BuiltinDesign], settings: dict) -> None:
    """Write a vehicle's designs atomically (a reader never sees half a file).

    Parameters
    ----------
    path : pathlib.Path
        The file.
    digest : str
        The vehicle's :func:`design_digest`.
    vehicle_name : str
        Its name.
    designs : dict of str to BuiltinDesign
        The designs by kind.
    settings : dict
        The design settings they were made with.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"digest": digest, "vehicle": vehicle_name,
                       "version": BUILTIN_DESIGN_VERSION, "settings": settings,
                       "designs": {k: d.to_dict() for k, d in sorted(designs.items())}},
                      indent=1, sort_keys=True) + "\n"
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cache_design(digest: str, vehicle_name: str, design: BuiltinDesign,
                 settings: dict) -> Path:
    """Add one design to the user's cache (merged with the kinds already there).

    Parameters
    ----------
    digest : str
        The vehicle's :func:`design_digest`.
    vehicle_name : str
        Its name.
    design : BuiltinDesign
        The design.
    settings : dict
        The design settings it was made with.

    Returns
    -------
    pathlib.Path
        The cache file.
    """
    path = cache_folder() / f"{digest}.json"
    designs = _records_in(path, digest)
    designs[design.kind] = design
    write_designs(path, digest, vehicle_name, designs, settings)
    return path
