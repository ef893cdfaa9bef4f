"""Bending filters scheduled along the flight (issue 29 item 3, docs/decisions.md #90): one
filter structure at knot times, each knot discretised as a fixed filter is (Tustin at the
flight-computer rate, :func:`flexlv.model.filters.flight_computer_sos`), and the discrete
coefficients blended linearly in time between knots, held beyond the ends (Eq. SchedSOS,
docs/theory.md "Scheduled bending filters"): what the compiled flight computer flies
(:func:`flexlv.core.flight_computer.sos_step_scheduled`) and what the analyses judge
(:meth:`ScheduledFilter.sos_at`, the same operations).

The stable second-order denominators ``1 + a1 z^-1 + a2 z^-2`` form the triangle ``|a2| <
1``, ``|a1| < 1 + a2``, a convex set: a blend of stable knots is stable at every time
(:func:`section_stable`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from flexlv.model.filters import PLAIN_DATA_FORMS, BendingFilter, multi_notch
from flexlv.validation import checked_arguments

__all__ = [
    "SampledFilter",
    "ScheduledFilter",
    "flight_computer_grid_index",
    "flight_computer_sos_table",
    "interpolated_sections",
    "sampled_filter",
    "scheduled_filter",
    "scheduled_notch",
    "section_stable",
]


def flight_computer_grid_index(times_s: np.ndarray, t_s: float) -> tuple[int, float]:
    """Interval ``i`` and fraction ``w`` of ``t_s`` [s] on increasing knot times, clamped
    to the ends: the Python twin of :func:`flexlv.core.interpolation.grid_index` (the same
    comparisons and the same one division, so the same ``(i, w)`` to the bit; a test
    checks it against the compiled one).

    Parameters
    ----------
    times_s : ndarray
        Increasing knot times [s].
    t_s : float
        Time [s].
    """
    n = times_s.shape[0]
    t = float(t_s)
    if n == 1 or t <= times_s[0]:
        return 0, 0.0
    if t >= times_s[n - 1]:
        return n - 2, 1.0
    i = int(np.searchsorted(times_s, t, side="right")) - 1  # times[i] <= t < times[i + 1]
    return i, (t - float(times_s[i])) / (float(times_s[i + 1]) - float(times_s[i]))


def interpolated_sections(table: np.ndarray, times_s: np.ndarray, t_s: float) -> np.ndarray:
    """The discrete coefficients a scheduled filter flies at ``t_s`` [s]: linear in time
    between the knots' sections, held beyond the ends, ``c(t) = c_i + w (c_{i+1} - c_i)``
    with ``(i, w)`` of :func:`flight_computer_grid_index` (Eq. SchedSOS, docs/theory.md;
    :func:`flexlv.core.flight_computer.filter_sos_at` computes the same in the compiled
    flight computer, operation for operation).

    Parameters
    ----------
    table : ndarray (m, ..., 6)
        Sections at the ``m`` knots (any layout after the knot axis).
    times_s : ndarray (m,)
        Knot times [s], increasing.
    t_s : float
        Time [s].
    """
    i, w = flight_computer_grid_index(times_s, t_s)
    i1 = min(i + 1, table.shape[0] - 1)
    return table[i] + w * (table[i1] - table[i])


def _section_frequency(sec: np.ndarray, dt_s: float) -> float:
    """Natural frequency [rad/s] of a discrete section's poles, ``|ln p| / dt`` (geometric
    mean over its poles; 0 for a section without poles)."""
    a = sec[3:] / sec[3]
    poles = np.roots(a[:3] if a[2] != 0.0 else a[:2]) if np.any(a[1:] != 0.0) else []
    poles = [p for p in np.atleast_1d(poles) if p != 0.0]
    if not poles:
        return 0.0
    return float(np.exp(np.mean([np.log(abs(np.log(complex(p))) / dt_s) for p in poles])))


def _match_sections(previous: np.ndarray, sos: np.ndarray, dt_s: float) -> np.ndarray:
    """``sos`` with its sections reordered to follow ``previous``'s (the same filter
    structure at the last knot): among the sections of one order (first or second), the
    one of rank ``r`` in pole frequency goes where the previous knot has its rank ``r``
    (``scipy.signal.zpk2sos`` orders sections by pole radius, which two knots can order
    differently; the notches of a schedule keep their order, as the modes do)."""

    def order(s: np.ndarray) -> int:
        return 2 if s[5] != 0.0 or s[2] != 0.0 else 1

    perm = np.arange(sos.shape[0])
    for kind in (1, 2):
        old = [i for i in range(previous.shape[0]) if order(previous[i]) == kind]
        new = [i for i in range(sos.shape[0]) if order(sos[i]) == kind]
        if len(old) != len(new):
            raise ValueError("the knots' filters differ in their first- and second-order "
                             "sections: a scheduled filter keeps one structure")
        old_ranked = sorted(old, key=lambda i: _section_frequency(previous[i], dt_s))
        new_ranked = sorted(new, key=lambda i: _section_frequency(sos[i], dt_s))
        for a, b in zip(old_ranked, new_ranked, strict=True):
            perm[a] = b
    if np.array_equal(perm, np.arange(sos.shape[0])):
        return sos
    return np.ascontiguousarray(sos[perm])


@dataclass(frozen=True)
class ScheduledFilter(BendingFilter):
    """A bending filter scheduled along the flight: the same structure (as many sections)
    at knot times ``t_1 < ... < t_m``, each knot's filter discretised as a fixed filter is
    (:func:`flexlv.model.filters.flight_computer_sos`, Tustin prewarped at the
    flight-computer rate), and the discrete coefficients linear in time between knots,
    held beyond the ends (Eq.
    SchedSOS, docs/theory.md; docs/decisions.md #90). Linear interpolation of stable
    sections is stable: the stable denominators ``1 + a1 z^-1 + a2 z^-2`` form a convex
    triangle (``|a2| < 1``, ``|a1| < 1 + a2``).

    A :class:`BendingFilter` whose continuous ``num`` / ``den`` (and prewarp) are the
    first knot's, so everything that takes a filter takes it; what judges it along the
    flight (the flight computer, the requirement table, the loops at a time) asks it for
    :meth:`filter_at` or :meth:`sos_at`.

    Parameters
    ----------
    name : str
        Label.
    num, den, prewarp_rad_s, prewarp_each_section
        The first knot's (set by :func:`scheduled_filter`).
    times_s : tuple of float
        Knot times [s], strictly increasing (at least two).
    knots : tuple of BendingFilter
        The filter at each knot, every one with the same number of discrete sections.
    notch_centers_rad_s, notch_depths_db, notch_widths : tuple
        For a scheduled notch (:func:`scheduled_notch`): the centres [rad/s] at each knot,
        and the depths [dB] and widths [-] of its notches (what a vehicle file writes);
        empty for other filters.
    """

    times_s: tuple[float, ...] = ()
    knots: tuple[BendingFilter, ...] = ()
    notch_centers_rad_s: tuple = ()
    notch_depths_db: tuple = ()
    notch_widths: tuple = ()
    # the discrete tables by period, built once (the design evaluates thousands of times)
    _tables: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        t = tuple(float(x) for x in self.times_s)
        if len(t) < 2 or len(t) != len(self.knots):
            raise ValueError(f"a scheduled filter needs at least two knots and one filter "
                             f"per knot time, got {len(t)} times and {len(self.knots)} "
                             "filters")
        if not all(np.isfinite(t)) or any(b <= a for a, b in zip(t, t[1:], strict=False)):
            raise ValueError(f"knot times must be finite and strictly increasing, got {t}")
        object.__setattr__(self, "times_s", t)
        object.__setattr__(self, "knots", tuple(self.knots))

    def discrete_table(self, dt_s: float) -> np.ndarray:
        """The knots' sections, ``(m, n_sec, 6)``, normalised to ``a0 = 1``: what the
        flight computer interpolates (its pitch and yaw channels).

        Parameters
        ----------
        dt_s : float
            Flight-computer period [s].

        Raises
        ------
        ValueError
            Knots of different section counts, or an unstable knot section.
        """
        key = float(dt_s)
        if key in self._tables:
            return self._tables[key]
        rows: list[np.ndarray] = []
        for t, f in zip(self.times_s, self.knots, strict=True):
            sos = np.asarray(f.discrete_sos(dt_s), float)
            sos = sos / sos[:, 3:4]
            if rows and sos.shape != rows[0].shape:
                raise ValueError(f"the filter at {t:g} s has {sos.shape[0]} sections, the "
                                 f"first knot {rows[0].shape[0]}: a scheduled filter keeps "
                                 "one structure")
            if not np.all(section_stable(sos)):
                raise ValueError(f"the filter at {t:g} s has an unstable discrete section")
            rows.append(sos if not rows else _match_sections(rows[-1], sos, dt_s))
        table = np.ascontiguousarray(np.stack(rows))
        table.setflags(write=False)
        self._tables[key] = table
        return table

    def sos_at(self, t_s: float, dt_s: float) -> np.ndarray:
        """The sections (``n_sec, 6``) the flight computer flies at ``t_s`` [s]
        (:func:`interpolated_sections` of :meth:`discrete_table`).

        Parameters
        ----------
        t_s : float
            Flight time [s].
        dt_s : float
            Flight-computer period [s].
        """
        return interpolated_sections(self.discrete_table(dt_s),
                                     np.asarray(self.times_s, float), t_s)

    def filter_at(self, t_s: float, dt_s: float) -> SampledFilter:
        """The filter flown at ``t_s`` [s], as a :class:`SampledFilter` (its discrete
        sections those of :meth:`sos_at`).

        Parameters
        ----------
        t_s : float
            Flight time [s].
        dt_s : float
            Flight-computer period [s].
        """
        return sampled_filter(self, float(t_s), float(dt_s))

    def to_dict(self) -> dict[str, Any]:
        """Plain data: :meth:`BendingFilter.to_dict` of the first knot, ``times_s``,
        ``knots`` (each knot's :meth:`BendingFilter.to_dict`) and a notch's centres,
        depths and widths; :meth:`from_dict` (and :meth:`BendingFilter.from_dict`)
        invert it."""
        return {**super().to_dict(), "times_s": list(self.times_s),
                "knots": [k.to_dict() for k in self.knots],
                "notch_centers_rad_s": [list(c) for c in self.notch_centers_rad_s],
                "notch_depths_db": list(self.notch_depths_db),
                "notch_widths": list(self.notch_widths)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ScheduledFilter:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            A scheduled filter as written by :meth:`to_dict`.
        """
        knots = tuple(BendingFilter.from_dict(k) for k in d["knots"])
        f = scheduled_filter(str(d["name"]), tuple(d["times_s"]), knots)
        return dataclasses.replace(
            f, notch_centers_rad_s=tuple(tuple(c) for c in d.get("notch_centers_rad_s", ())),
            notch_depths_db=tuple(d.get("notch_depths_db", ())),
            notch_widths=tuple(d.get("notch_widths", ())))


@dataclass(frozen=True)
class SampledFilter(BendingFilter):
    """A scheduled filter at one time: :meth:`discrete_sos` gives the interpolated
    sections the flight computer flies then; ``num`` / ``den`` are their continuous
    image by the inverse of plain Tustin at ``dt_s`` (``z = (1 + s dt/2) / (1 - s
    dt/2)``: exact at ``dt_s``, for a continuous-time analysis such as the paper's
    convention). Built by :meth:`ScheduledFilter.filter_at`.

    Parameters
    ----------
    name, num, den, prewarp_rad_s, prewarp_each_section
        As :class:`BendingFilter` (no prewarp).
    schedule : ScheduledFilter or None
        The scheduled filter.
    t_s : float
        The time [s].
    dt_s : float
        The period [s] of the continuous image.
    """

    schedule: ScheduledFilter | None = None
    t_s: float = 0.0
    dt_s: float = 0.0

    def discrete_sos(self, dt_s: float) -> np.ndarray:
        """The sections flown at :attr:`t_s` at period ``dt_s`` [s]
        (:meth:`ScheduledFilter.sos_at`).

        Parameters
        ----------
        dt_s : float
            Flight-computer period [s].
        """
        if self.schedule is None:
            return super().discrete_sos(dt_s)
        return self.schedule.sos_at(self.t_s, dt_s)


def section_stable(sos: np.ndarray) -> np.ndarray:
    """Whether each section's denominator ``1 + a1 z^-1 + a2 z^-2`` (normalised) has both
    roots inside the unit circle: the stability triangle ``|a2| < 1``, ``|a1| < 1 + a2``
    (Jury's test for a second-order polynomial; a first-order section ``a2 = 0`` reduces
    to ``|a1| < 1``). The triangle is convex, so a linear blend of stable sections is
    stable.

    Parameters
    ----------
    sos : ndarray (..., 6)
        Sections ``(b0, b1, b2, a0, a1, a2)``.
    """
    s = np.asarray(sos, float)
    a1, a2 = s[..., 4] / s[..., 3], s[..., 5] / s[..., 3]
    return (np.abs(a2) < 1.0) & (np.abs(a1) < 1.0 + a2)


def _inverse_tustin(sec: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``(num, den)`` of one discrete section under ``z = (1 + c s) / (1 - c
    s)``, ``c = dt / 2`` (Eq. InvTustin: ``b0 (1 + cs)^2 + b1 (1 + cs)(1 - cs) + b2 (1 -
    cs)^2`` over the same in ``a``; a first-order section with ``(1 - cs)`` once)."""
    c = 0.5 * dt_s
    b, a = sec[:3], sec[3:]
    if b[2] == 0.0 and a[2] == 0.0:
        return (np.array([c * (b[0] - b[1]), b[0] + b[1]]),
                np.array([c * (a[0] - a[1]), a[0] + a[1]]))

    def poly(x: np.ndarray) -> np.ndarray:
        return np.array([c * c * (x[0] - x[1] + x[2]), 2.0 * c * (x[0] - x[2]),
                         x[0] + x[1] + x[2]])

    return poly(b), poly(a)


def sampled_filter(schedule: ScheduledFilter, t_s: float, dt_s: float) -> SampledFilter:
    """The :class:`SampledFilter` of ``schedule`` at ``t_s`` [s] (period ``dt_s`` [s]).

    Parameters
    ----------
    schedule : ScheduledFilter
        The scheduled filter.
    t_s : float
        Flight time [s].
    dt_s : float
        Flight-computer period [s].
    """
    num, den = np.array([1.0]), np.array([1.0])
    for sec in schedule.sos_at(t_s, dt_s):
        n, d = _inverse_tustin(sec, dt_s)
        num, den = np.polymul(num, n), np.polymul(den, d)
    return SampledFilter(f"{schedule.name}@{t_s:g}s", tuple(num / den[0]),
                         tuple(den / den[0]), None, False, schedule, t_s, dt_s)


def scheduled_filter(name: str, times_s: Sequence[float],
                     knots: Sequence[BendingFilter]) -> ScheduledFilter:
    """A :class:`ScheduledFilter` of knot filters (its continuous fields the first knot's).

    Parameters
    ----------
    name : str
        Label.
    times_s : sequence of float
        Knot times [s], strictly increasing.
    knots : sequence of BendingFilter
        The filter at each knot (the same section count at the flight-computer rate).
    """
    k = tuple(knots)
    if not k:
        raise ValueError("a scheduled filter needs knot filters")
    f0 = k[0]
    return ScheduledFilter(name, f0.num, f0.den, f0.prewarp_rad_s, f0.prewarp_each_section,
                           tuple(float(t) for t in times_s), k)


@checked_arguments
def scheduled_notch(times_s: Sequence[float], centers_rad_s: Sequence[Sequence[float]],
                    depths_db: float | Sequence[float], widths: float | Sequence[float],
                    name: str = "notch") -> ScheduledFilter:
    """Notches whose centres follow the flight: at knot ``i`` (time ``times_s[i]``) the
    cascade :func:`multi_notch` of ``centers_rad_s[i]`` with the shared depths and widths.

    Parameters
    ----------
    times_s : sequence of float
        Knot times [s], strictly increasing.
    centers_rad_s : sequence of sequence of float
        Notch centres [rad/s] at each knot (as many at every knot).
    depths_db : float or sequence of float
        Centre attenuation of each notch [dB], shared by the knots.
    widths : float or sequence of float
        Relative width ``2 zeta_p`` of each notch [-], shared by the knots.
    name : str, optional
        Label (default ``"notch"``).
    """
    rows = [list(map(float, c)) for c in centers_rad_s]
    if len(rows) != len(times_s) or len({len(r) for r in rows}) != 1:
        raise ValueError("centers_rad_s needs one list of centres per knot time, each as "
                         "long as the first")
    f = scheduled_filter(name, times_s, [multi_notch(r, depths_db, widths) for r in rows])
    n = len(rows[0])
    depth = np.broadcast_to(np.asarray(depths_db, float), (n,))
    width = np.broadcast_to(np.asarray(widths, float), (n,))
    return dataclasses.replace(f, notch_centers_rad_s=tuple(tuple(r) for r in rows),
                               notch_depths_db=tuple(depth.tolist()),
                               notch_widths=tuple(width.tolist()))


def flight_computer_sos_table(bending_filter: ScheduledFilter, dt_s: float) -> np.ndarray:
    """The knots' sections of the three flight-computer channels, ``(m, 3, n_sec, 6)``
    (roll identity, pitch and yaw :meth:`ScheduledFilter.discrete_table`): the layout of
    ``FlightComputerParams.filter_sos_table``.

    Parameters
    ----------
    bending_filter : ScheduledFilter
        The scheduled filter.
    dt_s : float
        Flight-computer period [s].
    """
    table = bending_filter.discrete_table(dt_s)
    identity = np.zeros_like(table)
    identity[..., 0] = identity[..., 3] = 1.0
    return np.ascontiguousarray(np.stack([identity, table, table], axis=1))


PLAIN_DATA_FORMS["knots"] = ScheduledFilter.from_dict
