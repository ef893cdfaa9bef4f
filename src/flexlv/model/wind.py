"""Wind along the ascent, as a function of altitude (issue 15): profiles, the discrete
1-cosine gust, and the sum with continuous turbulence that the core looks up.

Launch-vehicle practice writes the wind a vehicle meets as a function of altitude (design
and measured Jimsphere profiles, embedded discrete gusts: NASA TM-X-64589, NASA-HDBK-1001,
NASA/TM-2008-215633); so does flexlv: every model here becomes one table of the wind
velocity (north, east, down) against altitude, ``VehicleParams.wind_alt`` and
``wind_ned``, linear between nodes (:func:`flexlv.core.dynamics.wind_velocity`).

Profile files (TOML, ``--wind-profile FILE``)::

    # speed and the direction it blows FROM (meteorological, deg clockwise from north)
    altitude_m = [0, 1000, 5000, 12000, 20000]
    speed_mps = [5, 15, 40, 70, 20]          # or speed_knots
    direction_deg = [270, 270, 270, 270, 270]
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flexlv.errors import FlexlvInputError
from flexlv.units import DEG, KNOT_MPS

#: The bundled design profile (``--wind-profile design``).
DESIGN_PROFILE = Path(__file__).with_name("winds") / "design_95pct.toml"


@dataclass(frozen=True)
class WindProfile:
    """A horizontal wind profile: speed and the direction it blows from, vs altitude.

    Attributes
    ----------
    altitude_m : ndarray
        Ascending altitudes [m].
    speed_mps : ndarray
        Wind speed [m/s].
    direction_deg : ndarray
        Direction the wind blows from [deg], clockwise from north (meteorological).
    name : str
        Where it came from.
    """

    altitude_m: np.ndarray
    speed_mps: np.ndarray
    direction_deg: np.ndarray
    name: str = ""

    def ned(self, scale: float = 1.0) -> np.ndarray:
        """Wind velocity (n, 3) north, east, down [m/s] at the nodes (speed x ``scale``).

        Parameters
        ----------
        scale : float, optional
            Factor on the speed (a campaign's ``wind_profile_scale``; default 1).
        """
        return profile_ned(self.speed_mps * scale, self.direction_deg)


def profile_ned(speed_mps: np.ndarray, direction_from_deg: np.ndarray) -> np.ndarray:
    """Wind velocity north, east, down [m/s] of a wind of ``speed_mps`` blowing from
    ``direction_from_deg`` [deg, clockwise from north]: ``-V (cos d, sin d, 0)``.

    Parameters
    ----------
    speed_mps : ndarray
        Wind speed [m/s].
    direction_from_deg : ndarray
        Direction the wind blows from [deg].
    """
    d = np.asarray(direction_from_deg, float) * DEG
    v = np.asarray(speed_mps, float)
    return np.column_stack([-v * np.cos(d), -v * np.sin(d), np.zeros_like(v)])


def load_wind_profile(path: str | Path) -> WindProfile:
    """Read a wind-profile file (TOML, module docstring); ``"design"``: the bundled one.

    Parameters
    ----------
    path : str or Path
        The file, or ``"design"``.
    """
    p = DESIGN_PROFILE if str(path) == "design" else Path(path)
    where = str(path)
    try:
        d = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise FlexlvInputError(f"{where}: cannot read the wind profile ({exc.strerror})"
                               ) from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise FlexlvInputError(f"{where}: not a TOML wind profile ({exc})") from None

    def arr(name: str) -> np.ndarray | None:
        if name not in d:
            return None
        try:
            a = np.asarray(d[name], float)
        except (TypeError, ValueError):
            raise FlexlvInputError(f"{where}: field '{name}' must be a list of numbers"
                                   ) from None
        if a.ndim != 1 or a.size == 0 or not np.all(np.isfinite(a)):
            raise FlexlvInputError(f"{where}: field '{name}' must be a non-empty list of "
                                   "finite numbers")
        return a

    unknown = set(d) - {"altitude_m", "speed_mps", "speed_knots", "direction_deg",
                        "description", "source"}
    if unknown:
        raise FlexlvInputError(f"{where}: unknown field '{sorted(unknown)[0]}' (fields: "
                               "altitude_m, speed_mps or speed_knots, direction_deg)")
    alt = arr("altitude_m")
    if alt is None:
        raise FlexlvInputError(f"{where}: field 'altitude_m' is missing")
    speed = arr("speed_mps")
    knots = arr("speed_knots")
    if (speed is None) == (knots is None):
        raise FlexlvInputError(f"{where}: give one of 'speed_mps' or 'speed_knots'")
    name = "speed_mps" if speed is not None else "speed_knots"
    speed = speed if speed is not None else knots * KNOT_MPS
    direction = arr("direction_deg")
    if direction is None:
        raise FlexlvInputError(f"{where}: field 'direction_deg' is missing")
    for field, a in ((name, speed), ("direction_deg", direction)):
        if a.size != alt.size:
            raise FlexlvInputError(f"{where}: field '{field}' has {a.size} values but "
                                   f"altitude_m has {alt.size}")
    if alt.size > 1 and not np.all(np.diff(alt) > 0):
        raise FlexlvInputError(f"{where}: field 'altitude_m' must be strictly increasing")
    if np.any(speed < 0) or np.any(speed > 250.0):
        raise FlexlvInputError(f"{where}: field '{name}' must lie in 0 .. 250 m/s")
    return WindProfile(alt, speed, direction, name=where)


@dataclass(frozen=True)
class Gust:
    """A discrete 1-cosine gust met at an altitude (MIL-F-8785C, 3.7.4; MIL-HDBK-1797).

    Attributes
    ----------
    amplitude_mps : float
        Peak gust speed V_m [m/s].
    length_m : float
        Gust half-length d_m [m]: the altitude band from the start of the gust to its peak
        (the gust spans 2 d_m).
    altitude_m : float
        Altitude of the peak [m].
    direction_deg : float
        Direction the gust blows from [deg], clockwise from north (horizontal gust).
    """

    amplitude_mps: float
    length_m: float
    altitude_m: float
    direction_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, lo in (("amplitude_mps", None), ("length_m", 0.0), ("altitude_m", None),
                         ("direction_deg", None)):
            v = getattr(self, name)
            if not np.isfinite(v) or (lo is not None and v <= lo):
                raise ValueError(f"Gust.{name} must be a finite number"
                                 + (" > 0" if lo is not None else "") + f", got {v!r}")


def one_minus_cosine(h: np.ndarray, amplitude: float, half_length: float,
                     peak_altitude: float) -> np.ndarray:
    """Speed [m/s] of the 1-cosine gust at altitudes ``h`` [m] (MIL-F-8785C, 3.7.4):
    ``v = (V_m / 2) (1 - cos(pi x / d_m))`` for ``0 <= x <= 2 d_m``, 0 elsewhere, with
    ``x = h - (h_peak - d_m)``.

    Parameters
    ----------
    h : ndarray
        Altitudes [m].
    amplitude : float
        Peak speed V_m [m/s].
    half_length : float
        Half-length d_m [m].
    peak_altitude : float
        Altitude of the peak [m].
    """
    x = np.asarray(h, float) - (peak_altitude - half_length)
    inside = (x >= 0.0) & (x <= 2.0 * half_length)
    return np.where(inside, 0.5 * amplitude * (1.0 - np.cos(np.pi * x / half_length)), 0.0)


def gust_nodes(g: Gust, points: int = 64) -> np.ndarray:
    """Altitude nodes [m] that resolve the gust: ``points`` intervals over its 2 d_m.

    Parameters
    ----------
    g : Gust
        The gust.
    points : int, optional
        Intervals over the gust (default 64: the linear table is within
        ``V_m (pi / 64)^2 / 8 = 0.03 %`` of V_m).
    """
    start = g.altitude_m - g.length_m
    return np.linspace(start, start + 2.0 * g.length_m, points + 1)


def wind_table(base_alt: np.ndarray, base_ned: np.ndarray, *, gust: Gust | None = None,
               turbulence: tuple[np.ndarray, np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """The core's wind table: the base profile (``base_alt`` [m], ``base_ned`` (n, 3)
    [m/s]) plus the gust and the turbulence (altitudes [m], velocities (m, 3) [m/s]),
    on the union of their altitude nodes (each part linear between its own nodes).

    Parameters
    ----------
    base_alt, base_ned : ndarray
        Base profile nodes [m] and wind (n, 3) [m/s].
    gust : Gust, optional
        Discrete gust.
    turbulence : tuple of ndarray, optional
        Turbulence altitude nodes [m] and velocities (m, 3) [m/s]
        (:func:`flexlv.model.turbulence.turbulence_profile`).
    """
    if gust is None and turbulence is None:
        return base_alt, base_ned
    nodes = [np.asarray(base_alt, float)]
    if gust is not None:
        nodes.append(gust_nodes(gust))
    if turbulence is not None:
        nodes.append(np.asarray(turbulence[0], float))
    alt = np.unique(np.concatenate(nodes))
    ned = np.column_stack([np.interp(alt, base_alt, base_ned[:, j]) for j in range(3)])
    if gust is not None:
        v = one_minus_cosine(alt, gust.amplitude_mps, gust.length_m, gust.altitude_m)
        ned += profile_ned(v, np.full_like(v, gust.direction_deg))
    if turbulence is not None:
        th, tv = turbulence
        ned += np.column_stack([np.interp(alt, th, tv[:, j], left=0.0, right=0.0)
                                for j in range(3)])
    return alt, np.ascontiguousarray(ned)
