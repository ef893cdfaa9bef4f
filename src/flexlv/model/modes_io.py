"""Bending modes from outside flexlv: a plain modes file (TOML), Ansys and NASTRAN importers.

The modes file lists lateral bending modes, one ``[[mode]]`` table each::

    [[mode]]
    frequency_hz = 4.293        # natural frequency [Hz], > 0
    damping = 0.0145            # modal damping ratio, 0 <= damping < 1
    plane = "y"                 # "y": displacement along body y; "z": along body z
    station_m = [0.0, 5.0, ...] # stations from the nose [m], strictly increasing, on the body
    phi = [...]                 # mass-normalised displacement at the stations [1/kg^0.5]
    slope = [...]               # optional d(phi)/d(station) [1/(m kg^0.5)]

Shapes are mass-normalised (``Phi^T M Phi = I``), in SI units. A vehicle uses such a file
with ``[modes] source = "file"`` and ``file = "path"`` (relative to the vehicle file). The
modes are fixed along the flight (one fuel node). :func:`mode_file_text` writes the format,
:func:`read_ansys_modes` reads the modal results of an Ansys MAPDL ``.rst`` file and
:func:`ansys_modes_to_file_text` converts them once into a modes file;
:func:`read_op2_modes` reads the eigenvectors of a NASTRAN SOL 103 ``.op2`` file, which a
vehicle uses directly with ``[modes] source = "op2"`` (:func:`load_op2_mode_set`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from flexlv.errors import FlexlvInputError, VehicleFileError
from flexlv.model.schema import FieldError, Op2Mapping, VehicleFile
from flexlv.model.structure import ModeSet, plane_vectors
from flexlv.model.vehicle import validation_error
from flexlv.tomlfile import parse_toml

#: Largest bending frequency a modes file may give [Hz] (see ModeEntry.frequency_hz).
MAX_MODE_FREQUENCY_HZ = 1.0e5
#: A station [m]: within 10 km of the reference (a launch vehicle is < 200 m long).
Station = Annotated[float, Field(allow_inf_nan=False, ge=-1e4, le=1e4)]
#: A mass-normalised shape value [m/kg^0.5 or rad/kg^0.5]: ~1e-3 for a 500-t vehicle,
#: 1/sqrt(m) in general; |value| <= 1e3 admits any structure heavier than a microgram and
#: keeps every product (slopes, generalised forces) finite.
Shape = Annotated[float, Field(allow_inf_nan=False, ge=-1e3, le=1e3)]

_NON_SI_UNITS = ("CSG", "U.S. Customary units (feet)", "U.S. Customary units (inches)", "MPA",
                 "uMKS")


# --------------------------------------------------------------------------------------------
# The modes file
# --------------------------------------------------------------------------------------------


class ModeEntry(BaseModel):
    """One ``[[mode]]`` table of a modes file (units in the field names)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    # a bound against nonsense (1e307 Hz overflows 2 pi f): a launch vehicle's control-
    # relevant modes lie below 100 Hz, while converted FE test models reach kHz (the ANSYS
    # example beam of the tests: 7.4 kHz); 100 kHz admits both
    frequency_hz: Annotated[float, Field(gt=0.0, le=MAX_MODE_FREQUENCY_HZ,
                                         allow_inf_nan=False)]
    damping: Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)]
    plane: Literal["y", "z"]
    station_m: list[Station] = Field(min_length=2)
    phi: list[Shape]
    slope: list[Shape] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> ModeEntry:
        n = len(self.station_m)
        for name in ("phi", "slope"):
            values = getattr(self, name)
            if values is not None and len(values) != n:
                raise FieldError(name, f"{name} has {len(values)} values but station_m has {n}")
        if not np.all(np.diff(np.asarray(self.station_m)) > 0.0):
            raise FieldError("station_m", "station_m must be strictly increasing")
        return self


class ModeFile(BaseModel):
    """A whole modes file: at least one ``[[mode]]``."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    mode: list[ModeEntry] = Field(min_length=1)


#: Largest modes file read [bytes] (a 1000-mode, 1000-station table is about 40 MiB).
MAX_MODES_FILE_BYTES = 64 * 2**20

def _validation_error(exc: ValidationError, source: str) -> VehicleFileError:
    """The first error of a pydantic validation as a :class:`VehicleFileError`."""
    return validation_error(exc, source)


def _gradient(phi: np.ndarray, stations: np.ndarray) -> np.ndarray:
    """``d(phi)/ds`` by finite differences (second order at the ends when possible)."""
    return np.gradient(phi, stations, edge_order=2 if stations.shape[0] >= 3 else 1)


def parse_mode_file(data: dict, source: str) -> ModeFile:
    """Validate a modes file already read into a dict (no vehicle checks).

    Parameters
    ----------
    data : dict
        Content of the modes file.
    source : str
        Name of the file in error messages.

    Raises
    ------
    VehicleFileError
        Naming ``source`` and the first offending field (``mode[3].station_m``...).
    """
    try:
        return ModeFile.model_validate(data)
    except ValidationError as exc:
        raise _validation_error(exc, source) from None


def load_mode_file(path: str | Path, vf: VehicleFile) -> ModeSet:
    """Read a modes file and sample its modes at the vehicle's nozzle and sensor.

    Parameters
    ----------
    path : str or Path
        The modes file (TOML, format in the module docstring).
    vf : VehicleFile
        The validated vehicle the modes belong to: its length bounds the stations, its
        ``geometry.nozzle_station_m`` and ``geometry.sensor_station_m`` are where the
        shapes are sampled and ``modes.reference_fuel_fraction`` labels the one fuel node.

    Returns
    -------
    ModeSet
        The file's modes, in the file's order, fixed along the flight: ``fuel_nodes`` is
        ``[vf.modes.reference_fuel_fraction]`` (``[1.0]`` if the vehicle has no
        ``[modes]``); ``omega = 2 pi frequency_hz``; displacement and slope interpolated
        linearly between the tabulated stations (slope from finite differences of ``phi``
        where the file gives none) and turned into body vectors by
        :func:`flexlv.model.structure.plane_vectors`.

    Raises
    ------
    VehicleFileError
        The file is missing, unreadable, not TOML, or fails validation (frequency not
        positive, damping outside [0, 1), plane not y/z, unequal lengths, stations not
        strictly increasing or outside ``[0, length_m]``, fewer than 2 stations, a
        non-finite number, nozzle or sensor outside the tabulated stations). The message
        names the modes file and the field.
    """
    source = str(path)
    # a FIFO or a device (/dev/zero) would hang or fill memory: regular files only, capped
    if not Path(path).is_file():
        raise VehicleFileError(source, "", "cannot read the modes file: it does not exist or "
                               "is not a regular file")
    if Path(path).stat().st_size > MAX_MODES_FILE_BYTES:
        raise VehicleFileError(source, "", f"the modes file is larger than "
                               f"{MAX_MODES_FILE_BYTES // 2**20} MiB")
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise VehicleFileError(source, "", f"cannot read the modes file: {exc}") from None
    mf = parse_mode_file(parse_toml(text, source, VehicleFileError), source)

    return _sampled_mode_set(
        [(m.frequency_hz, m.damping, m.plane, np.asarray(m.station_m, float),
          np.asarray(m.phi, float), None if m.slope is None else np.asarray(m.slope, float))
         for m in mf.mode], vf, source)


def _sampled_mode_set(modes: Sequence[tuple[float, float, str, np.ndarray, np.ndarray,
                                            np.ndarray | None]],
                      vf: VehicleFile, source: str) -> ModeSet:
    """A fixed :class:`ModeSet` of tabulated modes ``(frequency_hz, damping, plane,
    station_m, phi, slope or None)``, sampled at the vehicle's nozzle and sensor (the
    rules of :func:`load_mode_file`; errors name ``source``)."""
    g = vf.geometry
    length = g.length_m
    eps = 1e-9 * max(length, 1.0)
    probes = (("geometry.nozzle_station_m", g.nozzle_station_m),
              ("geometry.sensor_station_m", g.sensor_station_m))
    n = len(modes)
    omega = np.zeros((1, n))
    damping = np.zeros(n)
    arrays = {name: np.zeros((1, n, 3)) for name in
              ("phi_nozzle", "sigma_nozzle", "phi_sensor", "sigma_sensor")}
    for k, (frequency_hz, zeta, plane, s, phi, slope) in enumerate(modes):
        if s[0] < -eps or s[-1] > length + eps:
            raise VehicleFileError(source, f"mode[{k}].station_m",
                                   f"stations {s[0]:g} .. {s[-1]:g} m leave the vehicle body "
                                   f"(0 .. {length:g} m, geometry.length_m)")
        for name, station in probes:
            if station < s[0] - eps or station > s[-1] + eps:
                raise VehicleFileError(source, f"mode[{k}].station_m",
                                       f"{name} = {station:g} m is outside the tabulated "
                                       f"stations ({s[0]:g} .. {s[-1]:g} m)")
        if slope is None:
            slope = _gradient(phi, s)
        omega[0, k] = 2.0 * math.pi * frequency_hz
        damping[k] = zeta
        for where, station in (("nozzle", g.nozzle_station_m), ("sensor", g.sensor_station_m)):
            w = float(np.interp(station, s, phi))
            t = float(np.interp(station, s, slope))
            arrays[f"phi_{where}"][0, k], arrays[f"sigma_{where}"][0, k] = plane_vectors(
                plane, w, t)
    ref = vf.modes.reference_fuel_fraction if vf.modes is not None else 1.0
    return ModeSet(fuel_nodes=np.array([float(ref)]), omega=omega, damping=damping,
                   planes=tuple(m[2] for m in modes), **arrays)


def _toml_array(values: np.ndarray, per_line: int = 5) -> str:
    items = [repr(float(v)) for v in values]
    lines = [", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return "[\n" + "".join(f"    {line},\n" for line in lines) + "]"


def mode_file_text(frequencies_hz: Sequence[float], dampings: Sequence[float],
                   planes: Sequence[str], stations: Sequence[float] | Sequence[Sequence[float]],
                   phis: Sequence[Sequence[float]],
                   slopes: Sequence[Sequence[float] | None] | None = None,
                   header: str = "") -> str:
    """Text of a modes file (the format of :func:`load_mode_file`).

    Parameters
    ----------
    frequencies_hz, dampings, planes : sequence, one entry per mode
        Natural frequency [Hz], damping ratio and plane (``"y"`` or ``"z"``).
    stations : sequence of float, or one sequence per mode
        Stations from the nose [m]: one grid shared by all modes, or one grid per mode.
    phis : sequence of sequences
        Mass-normalised displacement of each mode at its stations [1/kg^0.5].
    slopes : sequence of sequences (entries may be None), optional
        ``d(phi)/ds`` [1/(m kg^0.5)]; omitted (the loader then differentiates ``phi``) for
        a None entry or when not given.
    header : str, optional
        Comment lines written at the top (each prefixed with ``#``).

    Returns
    -------
    str
        The TOML text; floats are written with ``repr`` so they read back exactly.

    Raises
    ------
    ValueError
        Inconsistent lengths or values the loader would refuse (the first one is named).
    """
    n = len(frequencies_hz)
    if len(dampings) != n or len(planes) != n or len(phis) != n:
        raise ValueError(f"frequencies_hz, dampings, planes and phis must have one entry per "
                         f"mode; got {n}, {len(dampings)}, {len(planes)}, {len(phis)}")
    if slopes is not None and len(slopes) != n:
        raise ValueError(f"slopes has {len(slopes)} entries for {n} modes")
    shared = len(stations) > 0 and np.ndim(stations[0]) == 0
    if not shared and len(stations) != n:
        raise ValueError(f"stations has {len(stations)} grids for {n} modes")
    entries = []
    for k in range(n):
        entry = {"frequency_hz": float(frequencies_hz[k]), "damping": float(dampings[k]),
                 "plane": str(planes[k]),
                 "station_m": np.asarray(stations if shared else stations[k], float).tolist(),
                 "phi": np.asarray(phis[k], float).tolist()}
        if slopes is not None and slopes[k] is not None:
            entry["slope"] = np.asarray(slopes[k], float).tolist()
        entries.append(entry)
    try:
        ModeFile.model_validate({"mode": entries})
    except ValidationError as exc:
        raise ValueError(str(_validation_error(exc, "modes"))) from None

    out = [f"# {line}".rstrip() for line in header.splitlines()]
    out += ["# flexlv modes file: mass-normalised lateral bending modes (Phi^T M Phi = I), SI.",
            "# station_m from the nose [m]; phi [1/kg^0.5]; slope d(phi)/ds [1/(m kg^0.5)].",
            ""]
    for e in entries:
        out += ["[[mode]]",
                f"frequency_hz = {e['frequency_hz']!r}",
                f"damping = {e['damping']!r}",
                f'plane = "{e["plane"]}"',
                f"station_m = {_toml_array(np.asarray(e['station_m']))}",
                f"phi = {_toml_array(np.asarray(e['phi']))}"]
        if "slope" in e:
            out.append(f"slope = {_toml_array(np.asarray(e['slope']))}")
        out.append("")
    return "\n".join(out)


# --------------------------------------------------------------------------------------------
# Ansys MAPDL modal results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImportedMode:
    """One lateral bending mode read from an Ansys or NASTRAN modal result.

    Attributes
    ----------
    frequency_hz : float
        Natural frequency [Hz] (Ansys: the result set's time value; NASTRAN: from the
        eigenvalue).
    damping : float
        Modal damping ratio (not in the result file: the importer's ``damping`` argument).
    plane : str
        ``"y"`` or ``"z"``: the body axis of the larger lateral displacement.
    station_m : ndarray (n_stations,)
        Distinct node stations from the nose [m], ascending.
    phi : ndarray (n_stations,)
        Mean displacement along ``plane`` of the nodes at each station, as in the result
        file (mass-normalised: [1/kg^0.5] for a model in SI units).
    slope : ndarray (n_stations,)
        ``d(phi)/d(station)`` by finite differences [1/(m kg^0.5)].
    lateral_fraction : float
        Share of the mode's nodal displacement energy carried by the station-mean lateral
        displacement (1 for a pure beam bending mode, 0 for torsion or axial modes).
    """

    frequency_hz: float
    damping: float
    plane: str
    station_m: np.ndarray
    phi: np.ndarray
    slope: np.ndarray
    lateral_fraction: float


_AXES = {"x": 0, "y": 1, "z": 2}


def _station_means(values: np.ndarray, inverse: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Mean of ``values`` (n_nodes, ...) over the nodes of each station."""
    flat = values.reshape(values.shape[0], -1)
    out = np.stack([np.bincount(inverse, flat[:, j], minlength=counts.shape[0])
                    for j in range(flat.shape[1])], axis=-1) / counts[:, None]
    return out.reshape((counts.shape[0],) + values.shape[1:])


@dataclass(frozen=True)
class _ResultSet:
    """One result set grouped by station: nodal displacements (n_nodes, 3) and their
    station means along body y and z (n_stations, 2)."""

    frequency: float
    stations: np.ndarray
    inverse: np.ndarray
    counts: np.ndarray
    disp: np.ndarray
    body_axes: tuple[int, int]

    @property
    def lateral(self) -> np.ndarray:
        """Station means of the (body y, body z) displacement."""
        return _station_means(self.disp[:, list(self.body_axes)], self.inverse, self.counts)

    @property
    def fraction(self) -> float:
        """Lateral fraction: sum of squared lateral means over the sum over stations of the
        mean squared nodal displacement (all components); at most 1."""
        energy = float(np.sum(_station_means(np.sum(self.disp**2, axis=1), self.inverse,
                                             self.counts)))
        return float(np.sum(self.lateral**2)) / energy if energy > 0.0 else 0.0

    def with_disp(self, disp: np.ndarray) -> _ResultSet:
        """The same set with other nodal displacements."""
        return _ResultSet(self.frequency, self.stations, self.inverse, self.counts, disp,
                          self.body_axes)


def _align_pair(d_a: np.ndarray, d_b: np.ndarray, lat_a: np.ndarray, lat_b: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Rotate two modes of one frequency so the first has no station-mean body-z content.

    ``d_*`` are nodal displacements (n_nodes, 3), ``lat_*`` station means (n_stations, 2)
    of (body y, body z). A rotation within a degenerate eigenspace keeps both vectors mass
    orthonormal eigenvectors.
    """
    c, s = _pair_rotation(lat_a, lat_b)
    return c * d_a + s * d_b, -s * d_a + c * d_b


def _pair_rotation(lat_a: np.ndarray, lat_b: np.ndarray) -> tuple[float, float]:
    """Cosine and sine of the rotation of :func:`_align_pair` (station means
    (n_stations, 2) of (body y, body z) of the two modes)."""
    z = np.column_stack([lat_a[:, 1], lat_b[:, 1]])
    _, vecs = np.linalg.eigh(z.T @ z)
    return float(vecs[0, 0]), float(vecs[1, 0])


def _check_mapping(axis: str, lateral: Sequence[str], origin: float, direction: float,
                   min_lateral_fraction: float, damping: float) -> None:
    """Refuse an invalid axis mapping or importer option (arguments of
    :func:`read_ansys_modes`), naming the argument."""
    if axis not in _AXES:
        raise FlexlvInputError(f"axis must be 'x', 'y' or 'z' (got {axis!r})")
    if (len(lateral) != 2 or any(a not in _AXES for a in lateral) or lateral[0] == lateral[1]
            or axis in lateral):
        raise FlexlvInputError(f"lateral must be two distinct axes other than axis {axis!r} "
                               f"(got {lateral!r})")
    if direction not in (1.0, -1.0):
        raise FlexlvInputError(f"direction must be +1 or -1 (got {direction!r})")
    if not 0.0 < min_lateral_fraction <= 1.0:
        raise FlexlvInputError(f"min_lateral_fraction must be in (0, 1] "
                               f"(got {min_lateral_fraction!r})")
    if not (math.isfinite(damping) and 0.0 <= damping < 1.0):
        raise FlexlvInputError(f"damping must be in [0, 1) (got {damping!r})")
    if not math.isfinite(origin):
        raise FlexlvInputError(f"origin must be finite (got {origin!r})")


def read_ansys_modes(rst_path: str | Path, *, axis: str = "z",
                     lateral: tuple[str, str] = ("x", "y"), origin: float = 0.0,
                     direction: float = 1.0, min_lateral_fraction: float = 0.5,
                     damping: float = 0.02, align_pairs: bool = True,
                     pair_rtol: float = 1e-6) -> list[ImportedMode]:
    """Lateral bending modes of an Ansys MAPDL modal analysis (``.rst`` file).

    The vehicle's long axis is the model's ``axis``; a node's station from the nose is
    ``origin + direction * coordinate``. Nodes are grouped by station (rounded to 1e-6 m)
    and their displacements averaged, which turns a shell or solid model into a beam
    line. Each result set (one mode, its time value the frequency in Hz) is classified by
    its lateral fraction: the sum over stations of the squared mean lateral displacements
    (``lateral[0]`` is body y, ``lateral[1]`` body z) divided by the sum over stations of
    the mean squared nodal displacement (all three components). Modes below
    ``min_lateral_fraction`` (torsion, axial, shell breathing modes) are skipped. A kept
    mode's plane is the lateral component of larger RMS, ``phi`` that component's station
    means and ``slope = d(phi)/ds`` by finite differences. Each shape is signed so that
    ``phi`` at the first station is positive (as :func:`flexlv.model.beam.free_free_modes`).

    Ansys modal results are mass-normalised by default (``MODOPT`` with ``Nrmkey = OFF``,
    ``Phi^T M Phi = I``); this importer does **not** renormalise, so the analysis must
    use that default and consistent SI units (m, kg, s): the shapes are then in
    [1/kg^0.5]. Result files that declare a non-SI unit system are refused; "User
    Defined" units cannot be checked. No unit conversion is made.

    Parameters
    ----------
    rst_path : str or Path
        The MAPDL result file of a modal analysis.
    axis : {"x", "y", "z"}
        Model axis along the vehicle.
    lateral : tuple of two of "x", "y", "z"
        Model axes taken as body y and body z. The handedness of the mapping does not
        matter: each mode is taken in one plane and a mode's sign is arbitrary.
    origin : float
        Station of the model coordinate 0 [m].
    direction : {1.0, -1.0}
        +1 if the model coordinate grows from nose to tail, -1 otherwise.
    min_lateral_fraction : float
        Modes with a smaller lateral fraction are skipped (0 < value <= 1).
    damping : float
        Damping ratio given to every mode (the result file has none).
    align_pairs : bool
        Rotate each pair of consecutive kept modes of equal frequency (within
        ``pair_rtol``), the two planes of an axisymmetric vehicle's bending mode, so that
        the first lies in body y and the second in body z. An eigensolver returns such a
        pair in an arbitrary orientation; without this, a pair at 45 degrees would keep only
        the component of each mode in one plane (half its content). The rotation keeps the
        pair mass-normalised.
    pair_rtol : float
        Relative frequency difference below which two modes form a pair.

    Returns
    -------
    list of ImportedMode
        The kept modes in result-set order (ascending frequency).

    Raises
    ------
    FlexlvInputError
        ``ansys-mapdl-reader`` is not installed (``pip install flexlv[ansys]``), the file
        cannot be read or is not a modal analysis in SI units, or an argument is invalid.
    """
    _check_mapping(axis, lateral, origin, direction, min_lateral_fraction, damping)
    try:
        from ansys.mapdl.reader import read_binary
    except ImportError:
        raise FlexlvInputError("reading Ansys result files needs the optional dependency "
                               "ansys-mapdl-reader: pip install flexlv[ansys]") from None
    path = Path(rst_path)
    if not path.is_file():
        raise FlexlvInputError(f"{path}: no such Ansys result file")
    try:
        result = read_binary(str(path))
    except Exception as exc:  # the reader raises assorted errors on foreign files
        raise FlexlvInputError(f"{path}: cannot be read as an Ansys result file: {exc}"
                               ) from None
    header = getattr(result, "_resultheader", None) or {}
    if header.get("kan", 2) != 2:
        raise FlexlvInputError(f"{path}: not a modal analysis (ANTYPE {header.get('kan')})")
    if header.get("units") in _NON_SI_UNITS:
        raise FlexlvInputError(f"{path}: the model uses {header['units']} units; flexlv "
                               "needs SI (m, kg, s) mass-normalised shapes")
    if not hasattr(result, "time_values") or not hasattr(result, "nodal_solution"):
        raise FlexlvInputError(f"{path}: not a structural result file")

    nnum = np.asarray(result.mesh.nnum)
    coords = np.asarray(result.mesh.nodes, float)
    sorter = np.argsort(nnum)
    freqs = np.asarray(result.time_values, float)
    ia, iy, iz = _AXES[axis], _AXES[lateral[0]], _AXES[lateral[1]]

    sets: list[_ResultSet] = []
    for i in range(freqs.shape[0]):
        nodes, disp = result.nodal_solution(i)
        nodes = np.asarray(nodes)
        disp = np.asarray(disp, float)
        if disp.ndim != 2 or disp.shape[1] < 3:
            raise FlexlvInputError(f"{path}: result set {i} has no 3-component displacement")
        if np.array_equal(nodes, nnum):
            xyz = coords
        else:
            pos = np.clip(np.searchsorted(nnum, nodes, sorter=sorter), 0, nnum.shape[0] - 1)
            if not np.array_equal(nnum[sorter[pos]], nodes):
                raise FlexlvInputError(f"{path}: result set {i} has nodes without coordinates")
            xyz = coords[sorter[pos]]
        ok = np.all(np.isfinite(disp[:, :3]), axis=1)
        if not np.any(ok):
            raise FlexlvInputError(f"{path}: result set {i} has no finite displacement")
        station = np.round(origin + direction * xyz[ok, ia], 6)
        st, inverse, counts = np.unique(station, return_inverse=True, return_counts=True)
        if st.shape[0] < 2:
            raise FlexlvInputError(f"{path}: all nodes lie at one station along {axis!r}")
        rs = _ResultSet(float(freqs[i]), st, inverse, counts, disp[ok, :3], (iy, iz))
        if rs.fraction >= min_lateral_fraction:
            sets.append(rs)

    if align_pairs:
        k = 0
        while k + 1 < len(sets):
            a, b = sets[k], sets[k + 1]
            same_grid = np.array_equal(a.inverse, b.inverse) and np.array_equal(a.stations,
                                                                                 b.stations)
            if same_grid and abs(a.frequency - b.frequency) <= pair_rtol * b.frequency:
                da, db = _align_pair(a.disp, b.disp, a.lateral, b.lateral)
                sets[k], sets[k + 1] = a.with_disp(da), b.with_disp(db)
                k += 2
            else:
                k += 1

    out = []
    for rs in sets:
        j = int(np.argmax(np.sqrt(np.mean(rs.lateral**2, axis=0))))
        phi = rs.lateral[:, j].copy()
        first = phi[np.argmax(np.abs(phi) > 1e-9 * np.max(np.abs(phi)))]
        if first < 0.0:
            phi = -phi
        out.append(ImportedMode(frequency_hz=rs.frequency, damping=float(damping),
                                plane="yz"[j], station_m=rs.stations, phi=phi,
                                slope=_gradient(phi, rs.stations),
                                lateral_fraction=rs.fraction))
    return out


def ansys_modes_to_file_text(modes: Sequence[ImportedMode], header: str = "") -> str:
    """Modes file text of imported Ansys modes (convert once, then ``source = "file"``).

    Parameters
    ----------
    modes : sequence of ImportedMode
        From :func:`read_ansys_modes` (mass-normalised as Ansys wrote them, not
        renormalised).
    header : str, optional
        Comment lines for the top of the file (for instance the source ``.rst`` path).

    Returns
    -------
    str
        TOML text for :func:`load_mode_file`, slopes included.
    """
    head = header + ("\n" if header else "") + "Imported from Ansys MAPDL modal results."
    return mode_file_text([m.frequency_hz for m in modes], [m.damping for m in modes],
                          [m.plane for m in modes], [m.station_m for m in modes],
                          [m.phi for m in modes], [m.slope for m in modes], header=head)


# --------------------------------------------------------------------------------------------
# NASTRAN OP2 eigenvectors (pyNastran)
# --------------------------------------------------------------------------------------------

#: Default lowest frequency an OP2 mode may have to be kept [Hz]: a free-free model's six
#: rigid-body modes come out of the eigensolver at |f| ~ 1e-4 Hz or with a slightly negative
#: eigenvalue; a launch vehicle's first bending mode is above 0.5 Hz.
OP2_MIN_FREQUENCY_HZ = 0.01


def _in1d(ar1, ar2, assume_unique=False, invert=False, **kwargs):
    """numpy's ``in1d`` (removed in numpy 2.4), which pyNastran 1.4 still calls."""
    return np.isin(np.ravel(ar1), ar2, assume_unique=assume_unique, invert=invert, **kwargs)


def _op2_class(path: Path) -> type:
    """pyNastran's ``OP2Geom`` (the OP2 reader that also reads the grid geometry), or a
    :class:`FlexlvInputError` naming ``path`` where pyNastran is not installed."""
    if not hasattr(np, "in1d"):
        # pyNastran 1.4.1 (the newest release) binds np.in1d at import; the alias has
        # in1d's exact semantics (docs/decisions.md, the NASTRAN reader)
        setattr(np, "in1d", _in1d)  # noqa: B010 (a missing attribute of numpy)
    try:
        from pyNastran.op2.op2_geom import OP2Geom
    except ImportError:
        raise FlexlvInputError(f"{path}: reading a NASTRAN OP2 file needs the optional "
                               "dependency pyNastran: pip install 'flexlv[fe]'") from None
    return OP2Geom


def _quiet_log() -> object:
    """A pyNastran logger that prints errors only (its reader logs every table)."""
    from cpylog import SimpleLogger

    return SimpleLogger(level="error")


def read_op2_modes(op2_path: str | Path, *, axis: str = "x",
                   lateral: tuple[str, str] = ("y", "z"), origin: float = 0.0,
                   direction: float = 1.0, min_lateral_fraction: float = 0.5,
                   min_frequency_hz: float = OP2_MIN_FREQUENCY_HZ, damping: float = 0.02,
                   slope: Literal["rotations", "gradient"] = "rotations",
                   align_pairs: bool = True, pair_rtol: float = 1e-6,
                   subcase: int | None = None) -> list[ImportedMode]:
    """Lateral bending modes of a NASTRAN real eigenvalue analysis (SOL 103 ``.op2``).

    Reads the eigenvectors (table ``OUGV1``/``BOPHIG``: per grid point the translations
    T1-T3 and rotations R1-R3) and the grid coordinates (``GEOM1``, written with
    ``PARAM,POST,-1``) with pyNastran. The vehicle's long axis is the model's ``axis``; a
    grid point's station from the nose is ``origin + direction * coordinate``. Grid points
    are grouped by station (rounded to 1e-6 m) and averaged, so a stick model maps one
    grid to one station and a shell model becomes a beam line (as
    :func:`read_ansys_modes`). A mode is kept when its frequency ``sqrt(eigenvalue) / 2 pi``
    is at least ``min_frequency_hz`` (which drops a free-free model's rigid-body modes)
    and its lateral fraction (:func:`read_ansys_modes`, on the translations) is at least
    ``min_lateral_fraction``. Its plane is the lateral axis of larger RMS displacement,
    ``phi`` the station means of that translation and ``slope = d(phi)/ds`` the station
    means of the rotation ``theta . (e_axis x e_lateral)`` times ``direction`` (the
    small-rotation slope of the lateral displacement along the axis; exact for a beam
    model) or, with ``slope = "gradient"`` (solid models, whose grids carry no
    rotations), finite differences of ``phi``. Shapes are signed so that ``phi`` at the
    first station is positive.

    NASTRAN's default eigenvector normalisation is ``NORM=MASS`` (``Phi^T M Phi = I``);
    this reader does not renormalise, so the ``EIGRL`` card must keep that default and the
    model must be in SI units (m, kg, s): the shapes are then in [1/kg^0.5]. The OP2
    carries no unit system, so this cannot be checked.

    Parameters
    ----------
    op2_path : str or Path
        The OP2 file of a SOL 103 run (with its geometry: ``PARAM,POST,-1``).
    axis : {"x", "y", "z"}
        Basic-system axis along the vehicle.
    lateral : tuple of two of "x", "y", "z"
        Basic-system axes taken as body y and body z.
    origin : float
        Station of the basic coordinate 0 along ``axis`` [m].
    direction : {1.0, -1.0}
        +1 if the coordinate grows from nose to tail, -1 otherwise.
    min_lateral_fraction : float
        Modes with a smaller lateral fraction are skipped (0 < value <= 1).
    min_frequency_hz : float
        Modes below this frequency are skipped [Hz] (>= 0).
    damping : float
        Damping ratio given to every mode (the OP2 has none).
    slope : {"rotations", "gradient"}
        Where the slope comes from: the grid rotations, or finite differences of ``phi``.
    align_pairs : bool
        Rotate each pair of equal-frequency modes into the two body planes (as
        :func:`read_ansys_modes`); rotations are rotated with the translations.
    pair_rtol : float
        Relative frequency difference below which two modes form a pair.
    subcase : int, optional
        The subcase to read; needed only when the file holds several.

    Returns
    -------
    list of ImportedMode
        The kept modes, ascending frequency.

    Raises
    ------
    FlexlvInputError
        pyNastran is not installed (``pip install 'flexlv[fe]'``), the file cannot be
        read, holds no eigenvectors or no grid geometry, uses grid points in a local
        coordinate system, or an argument is invalid. The message names the file.
    """
    _check_mapping(axis, lateral, origin, direction, min_lateral_fraction, damping)
    if not (math.isfinite(min_frequency_hz) and min_frequency_hz >= 0.0):
        raise FlexlvInputError(f"min_frequency_hz must be >= 0 (got {min_frequency_hz!r})")
    if slope not in ("rotations", "gradient"):
        raise FlexlvInputError(f"slope must be 'rotations' or 'gradient' (got {slope!r})")
    path = Path(op2_path)
    op2_class = _op2_class(path)
    if not path.is_file():
        raise FlexlvInputError(f"{path}: no such NASTRAN OP2 file")
    model = op2_class(log=_quiet_log())
    try:
        with warnings.catch_warnings():  # pyNastran 1.4's np.chararray is deprecated
            warnings.simplefilter("ignore", DeprecationWarning)
            model.read_op2(str(path), build_dataframe=False)
    except Exception as exc:  # pyNastran raises assorted errors on foreign files
        raise FlexlvInputError(f"{path}: cannot be read as a NASTRAN OP2 file: "
                               f"{type(exc).__name__}: {exc}") from None
    vectors = dict(model.eigenvectors)
    if not vectors:
        raise FlexlvInputError(f"{path}: holds no eigenvectors (a SOL 103 run with "
                               "DISPLACEMENT(PLOT) = ALL writes them)")
    if subcase is None:
        if len(vectors) > 1:
            raise FlexlvInputError(f"{path}: holds the eigenvectors of subcases "
                                   f"{sorted(int(k) for k in vectors)}; choose one (subcase)")
        ev = next(iter(vectors.values()))
    else:
        match = [v for k, v in vectors.items() if int(k) == subcase]
        if not match:
            raise FlexlvInputError(f"{path}: has no eigenvectors of subcase {subcase} (it has "
                                   f"{sorted(int(k) for k in vectors)})")
        ev = match[0]
    if not model.nodes:
        raise FlexlvInputError(f"{path}: holds no grid geometry (GEOM1); write it with "
                               "PARAM,POST,-1")

    grids = np.asarray(ev.node_gridtype)[:, 1] == 1  # grid points (not scalar points)
    ids = np.asarray(ev.node_gridtype)[grids, 0]
    data = np.asarray(ev.data, float)[:, grids, :]
    if data.shape[0] == 0 or data.shape[2] < 6:
        raise FlexlvInputError(f"{path}: the eigenvector table has no 6-component grid data")
    xyz = np.zeros((ids.shape[0], 3))
    for j, nid in enumerate(ids):
        node = model.nodes.get(int(nid))
        if node is None:
            raise FlexlvInputError(f"{path}: grid {int(nid)} has an eigenvector but no "
                                   "coordinates")
        if node.cp != 0 or node.cd != 0:
            raise FlexlvInputError(f"{path}: grid {int(nid)} uses a local coordinate system "
                                   f"(CP = {node.cp}, CD = {node.cd}); flexlv reads grids in "
                                   "the basic system only")
        xyz[j] = np.asarray(node.xyz, float)
    eig = np.asarray(ev.eigns, float)
    freqs = np.sqrt(np.maximum(eig, 0.0)) / (2.0 * math.pi)
    ia, iy, iz = _AXES[axis], _AXES[lateral[0]], _AXES[lateral[1]]
    unit = np.eye(3)
    # slope of the displacement along e_l with the axis coordinate: theta . (e_a x e_l)
    tangent = np.stack([np.cross(unit[ia], unit[il]) for il in (iy, iz)], axis=1)  # (3, 2)

    station = np.round(origin + direction * xyz[:, ia], 6)
    st, inverse, counts = np.unique(station, return_inverse=True, return_counts=True)
    if st.shape[0] < 2:
        raise FlexlvInputError(f"{path}: all grid points lie at one station along {axis!r}")
    sets: list[tuple[_ResultSet, np.ndarray]] = []
    for i in range(data.shape[0]):
        disp, rot = data[i, :, :3], data[i, :, 3:6]
        if not np.all(np.isfinite(data[i])):
            raise FlexlvInputError(f"{path}: mode {i + 1} has a non-finite eigenvector value")
        rs = _ResultSet(float(freqs[i]), st, inverse, counts, disp, (iy, iz))
        if freqs[i] >= min_frequency_hz and rs.fraction >= min_lateral_fraction:
            sets.append((rs, rot))

    if align_pairs:
        k = 0
        while k + 1 < len(sets):
            (a, ra), (b, rb) = sets[k], sets[k + 1]
            if abs(a.frequency - b.frequency) <= pair_rtol * b.frequency:
                c, s = _pair_rotation(a.lateral, b.lateral)
                sets[k] = (a.with_disp(c * a.disp + s * b.disp), c * ra + s * rb)
                sets[k + 1] = (b.with_disp(-s * a.disp + c * b.disp), -s * ra + c * rb)
                k += 2
            else:
                k += 1

    out = []
    for rs, rot in sets:
        j = int(np.argmax(np.sqrt(np.mean(rs.lateral**2, axis=0))))
        phi = rs.lateral[:, j].copy()
        if slope == "rotations":
            dphi = direction * _station_means(rot @ tangent[:, j], rs.inverse, rs.counts)
        else:
            dphi = _gradient(phi, rs.stations)
        first = phi[np.argmax(np.abs(phi) > 1e-9 * np.max(np.abs(phi)))]
        if first < 0.0:
            phi, dphi = -phi, -dphi
        out.append(ImportedMode(frequency_hz=rs.frequency, damping=float(damping),
                                plane="yz"[j], station_m=rs.stations, phi=phi, slope=dphi,
                                lateral_fraction=rs.fraction))
    return out


def load_op2_mode_set(path: str | Path, vf: VehicleFile) -> ModeSet:
    """The bending modes of a vehicle file's OP2 (``[modes] source = "op2"``).

    Reads the file with :func:`read_op2_modes`, mapped by the vehicle's ``[modes.op2]``
    table, keeps the first ``modes.modes_per_plane`` modes of each plane (fewer where the
    file has fewer), gives the i-th mode of each plane the damping ``modes.damping[i]`` and
    samples the shapes at the nozzle and the sensor as :func:`load_mode_file` does.

    Parameters
    ----------
    path : str or Path
        The OP2 file (``modes.file`` resolved against the vehicle file).
    vf : VehicleFile
        The validated vehicle, with ``[modes] source = "op2"``.

    Returns
    -------
    ModeSet
        Fixed modes (one fuel node, ``modes.reference_fuel_fraction``).

    Raises
    ------
    VehicleFileError
        Naming the OP2 file: pyNastran missing, unreadable file, no lateral mode kept,
        nozzle or sensor outside the grid points' stations.
    """
    source = str(path)
    modes = vf.modes
    mapping = modes.op2 if modes is not None and modes.op2 is not None else Op2Mapping()
    try:
        imported = read_op2_modes(
            path, axis=mapping.axis, lateral=tuple(mapping.lateral), origin=mapping.origin_m,
            direction=float(mapping.direction), min_lateral_fraction=mapping.min_lateral_fraction,
            min_frequency_hz=mapping.min_frequency_hz, damping=0.0, slope=mapping.slope)
    except VehicleFileError:
        raise
    except FlexlvInputError as exc:
        raise VehicleFileError(source, "", str(exc).removeprefix(f"{source}: ")) from None
    per_plane = modes.modes_per_plane if modes is not None else 2
    dampings = modes.damping if modes is not None else [0.02]
    kept: list[tuple[float, float, str, np.ndarray, np.ndarray, np.ndarray | None]] = []
    rank = {"y": 0, "z": 0}
    for m in imported:
        if rank[m.plane] < per_plane:
            zeta = dampings[min(rank[m.plane], len(dampings) - 1)]
            kept.append((m.frequency_hz, float(zeta), m.plane, m.station_m, m.phi, m.slope))
            rank[m.plane] += 1
    if not kept:
        raise VehicleFileError(source, "", "no lateral bending mode above "
                               f"{mapping.min_frequency_hz:g} Hz with a lateral fraction of "
                               f"at least {mapping.min_lateral_fraction:g} (modes.op2)")
    return _sampled_mode_set(kept, vf, source)
