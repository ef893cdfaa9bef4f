"""What a design to requirements varies (:mod:`flexlv.studies.design`): the filter's
blocks (elliptic, Butterworth, notches on the vehicle's modes, lead-lag sections, and
cascades of them), the factors on the attitude and rate gains (constant or on schedule
knots), their bounds, and the filter and the gain schedule a variable vector makes
(docs/theory.md "Requirements and design")."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from flexlv.control.loops import pitch_gain_table
from flexlv.model.filters import (
    BendingFilter,
    butterworth_lowpass,
    cascade,
    elliptic_lowpass,
    multi_notch,
)
from flexlv.model.prepared import Vehicle
from flexlv.model.schema import ChannelGains, VehicleFile
from flexlv.units import DEG

#: Filter blocks :func:`design_filter` designs; a structure is one block or a cascade of
#: distinct blocks joined by "+" (e.g. "notch+lead_lag").
STRUCTURES = ("elliptic", "butterworth", "notch", "lead_lag")
#: Bounds of the gain factors on the vehicle's attitude and rate gains [-].
GAIN_SCALE_BOUNDS = (0.5, 2.0)


@dataclass(frozen=True)
class GainSchedule:
    """The pitch/yaw law's gains on schedule nodes (SI), interpolated linearly in time and
    held beyond the ends, as the flight computer does (``[control.pitch_yaw]``).

    Attributes
    ----------
    times_s : tuple of float
        Node times [s], increasing.
    k_att : tuple of float
        Attitude gain [rad of command per rad of error] at each node.
    k_int : tuple of float
        Integral-to-proportional ratio [1/s] at each node.
    k_rate : tuple of float
        Rate gain [rad of command per rad/s] at each node.
    """

    times_s: tuple
    k_att: tuple
    k_int: tuple
    k_rate: tuple

    def node_gains(self) -> np.ndarray:
        """``(n, 3)``: ``k_att, k_int, k_rate`` at the nodes."""
        return np.column_stack([self.k_att, self.k_int, self.k_rate])

    def channel_gains(self) -> ChannelGains:
        """The schedule as a vehicle file's ``[control.pitch_yaw]`` (deg per rad)."""
        att = [k / DEG for k in self.k_att]
        rate = [k / DEG for k in self.k_rate]
        if len(self.times_s) == 1:
            return ChannelGains(attitude_gain_deg_per_rad=att[0],
                                integral_ratio_per_s=self.k_int[0],
                                rate_gain_deg_per_rad_s=rate[0])
        return ChannelGains(attitude_gain_deg_per_rad=att,
                            integral_ratio_per_s=list(self.k_int),
                            rate_gain_deg_per_rad_s=rate,
                            schedule_time_s=list(self.times_s))

    def vehicle_file(self, vf: VehicleFile) -> VehicleFile:
        """``vf`` with its pitch/yaw gains replaced by this schedule.

        Parameters
        ----------
        vf : VehicleFile
            The validated vehicle file.
        """
        control = vf.control.model_copy(update={"pitch_yaw": self.channel_gains()})
        return vf.model_copy(update={"control": control})

    def to_dict(self) -> dict:
        """JSON-able record in the vehicle file's units."""
        g = self.channel_gains()
        return {"schedule_time_s": list(self.times_s),
                "attitude_gain_deg_per_rad": g.table("attitude_gain_deg_per_rad").tolist(),
                "integral_ratio_per_s": g.table("integral_ratio_per_s").tolist(),
                "rate_gain_deg_per_rad_s": g.table("rate_gain_deg_per_rad_s").tolist()}


@dataclass(frozen=True)
class DesignProblem:
    """What is designed: the structure's variables, their bounds and the filter and gain
    schedule they make.

    Attributes
    ----------
    structure : str
        A block of :data:`STRUCTURES` or a cascade of them (``"notch+lead_lag"``).
    names : tuple of str
        Variable names (units in the names), filter first, then the gain factors.
    lower, upper : tuple of float
        Bounds.
    modes_rad_s : tuple of float
        The vehicle's distinct bending frequencies at its reference fuel [rad/s].
    design_gains : bool
        Whether the gain factors are variables.
    knots_s : tuple of float
        Times of the gain factors [s] (empty: one factor on each schedule, constant).
    node_times_s : tuple of float
        The designed schedule's nodes: the vehicle's own schedule times and the knots [s].
    base_gains : tuple of tuple
        The vehicle's ``(k_att, k_int, k_rate)`` at each node (SI).
    blocks : tuple of (str, int)
        The structure's blocks and how many variables each takes, in order.
    """

    structure: str
    names: tuple
    lower: tuple
    upper: tuple
    modes_rad_s: tuple
    design_gains: bool
    knots_s: tuple = ()
    node_times_s: tuple = (0.0,)
    base_gains: tuple = ((1.0, 0.0, 1.0),)
    blocks: tuple = ()

    @property
    def n_filter(self) -> int:
        """Number of filter variables."""
        return sum(n for _, n in self.blocks)

    def filter_of(self, x: np.ndarray) -> BendingFilter:
        """The filter of a variable vector.

        Parameters
        ----------
        x : ndarray
            Variables in the order of :attr:`names`.
        """
        parts, i = [], 0
        for kind, n in self.blocks:
            parts.append(block_filter(kind, np.asarray(x[i:i + n], float), self.modes_rad_s))
            i += n
        if len(parts) == 1:
            return parts[0]
        # a cascade: every section prewarped at its own frequency (notch centres exact)
        return cascade(*(dataclasses.replace(f, prewarp_each_section=True) for f in parts))

    def factors_of(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The attitude and rate gain factors (one each, or one per knot) of a vector.

        Parameters
        ----------
        x : ndarray
            Variables in the order of :attr:`names`.
        """
        if not self.design_gains:
            return np.ones(1), np.ones(1)
        g = np.asarray(x[self.n_filter:], float)
        return g[:g.size // 2], g[g.size // 2:]

    def schedule_of(self, x: np.ndarray) -> GainSchedule:
        """The designed gain schedule of a vector: the vehicle's gains at each node times
        the factors interpolated there (linear between knots, held beyond them).

        Parameters
        ----------
        x : ndarray
            Variables in the order of :attr:`names`.
        """
        att, rate = self.factors_of(x)
        t = np.asarray(self.node_times_s, float)
        if self.knots_s:
            fa = np.interp(t, self.knots_s, att)
            fr = np.interp(t, self.knots_s, rate)
        else:
            fa, fr = np.full(t.size, att[0]), np.full(t.size, rate[0])
        g = np.asarray(self.base_gains, float)
        return GainSchedule(tuple(t.tolist()), tuple((g[:, 0] * fa).tolist()),
                            tuple(g[:, 1].tolist()), tuple((g[:, 2] * fr).tolist()))


def structure_blocks(structure: str) -> tuple[str, ...]:
    """The blocks of a structure (``"elliptic"``, ``"notch+lead_lag"``...).

    Parameters
    ----------
    structure : str
        Block names of :data:`STRUCTURES` joined by "+".

    Raises
    ------
    ValueError
        An unknown or repeated block.
    """
    blocks = tuple(b.strip() for b in structure.split("+"))
    bad = [b for b in blocks if b not in STRUCTURES]
    if bad or len(set(blocks)) != len(blocks):
        raise ValueError(f"structure must be one of {', '.join(STRUCTURES)} or a cascade of "
                         f"distinct ones joined by '+', got {structure!r}")
    return blocks


def block_variables(kind: str, modes_rad_s: tuple) -> tuple[list, list, list]:
    """Names and bounds of one block's variables, scaled to the first bending frequency
    ``w1``: a low-pass edge 0.1-0.8 ``w1``; a notch per distinct mode (centre 0.8-1.2
    times it, width 0.3-2, depth 10-45 dB); a lead-lag section's centre 0.02-0.5 ``w1``
    and pole/zero ratio 0.2-5 (below 1 a lag, above a lead).

    Parameters
    ----------
    kind : str
        A block of :data:`STRUCTURES`.
    modes_rad_s : tuple of float
        Distinct bending frequencies [rad/s], increasing.
    """
    w1 = modes_rad_s[0]
    if kind == "elliptic":
        return (["passband_rad_s", "ripple_db", "stopband_attenuation_db"],
                [0.1 * w1, 0.1, 15.0], [0.8 * w1, 3.0, 50.0])
    if kind == "butterworth":
        return ["cutoff_rad_s"], [0.1 * w1], [0.8 * w1]
    if kind == "lead_lag":
        return (["lead_lag_centre_rad_s", "lead_lag_ratio"], [0.02 * w1, 0.2],
                [0.5 * w1, 5.0])
    n = len(modes_rad_s)
    return ([f"mode{i + 1}_centre_ratio" for i in range(n)]
            + [f"mode{i + 1}_width" for i in range(n)]
            + [f"mode{i + 1}_depth_db" for i in range(n)],
            [0.8] * n + [0.3] * n + [10.0] * n, [1.2] * n + [2.0] * n + [45.0] * n)


def lead_lag(centre_rad_s: float, ratio: float) -> BendingFilter:
    """A unit-DC-gain lead (``ratio > 1``) or lag (``ratio < 1``) section centred (its
    phase extreme) at ``centre_rad_s``: ``(s / w_z + 1) / (s / w_p + 1)`` with ``w_z =
    w_c / sqrt(a)`` and ``w_p = w_c sqrt(a)``; its largest phase is ``asin((a - 1) / (a +
    1))`` (Ogata, Modern Control Engineering, 5th ed., sec. 7-11).

    Parameters
    ----------
    centre_rad_s : float
        Frequency of the largest phase lead or lag [rad/s].
    ratio : float
        Pole/zero ratio ``a`` [-].
    """
    r = math.sqrt(float(ratio))
    wz, wp = centre_rad_s / r, centre_rad_s * r
    return BendingFilter("lead_lag", (1.0 / wz, 1.0), (1.0 / wp, 1.0), float(centre_rad_s))


def block_filter(kind: str, x: np.ndarray, modes_rad_s: tuple) -> BendingFilter:
    """One block's filter from its variables (:func:`block_variables`' order).

    Parameters
    ----------
    kind : str
        A block of :data:`STRUCTURES`.
    x : ndarray
        Its variables.
    modes_rad_s : tuple of float
        Distinct bending frequencies [rad/s].
    """
    if kind == "elliptic":
        return elliptic_lowpass(3, float(x[0]), float(x[1]), float(x[2]))
    if kind == "butterworth":
        return butterworth_lowpass(2, float(x[0]))
    if kind == "lead_lag":
        return lead_lag(float(x[0]), float(x[1]))
    n = len(modes_rad_s)
    centres = [w * float(c) for w, c in zip(modes_rad_s, x[:n], strict=True)]
    return multi_notch(centres, [float(d) for d in x[2 * n:3 * n]],
                       [float(b) for b in x[n:2 * n]])


def design_problem(vehicle: Vehicle, structure: str, design_gains: bool = True,
                   knots_s=()) -> DesignProblem:
    """The variables and bounds of a structure on a vehicle, scaled to its first bending
    frequency ``w1`` (reference fuel): a low-pass edge between 0.1 and 0.8 ``w1``; a
    notch per distinct mode, centre 0.8-1.2 times the mode, width 0.3-2.0, depth 10-45 dB;
    gain factors 0.5-2 (one pair, or one pair per knot).

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle (with modes).
    structure : str
        A block of :data:`STRUCTURES` or a cascade (``"notch+lead_lag"``).
    design_gains : bool, optional
        Design the gain factors too (default True).
    knots_s : sequence of float, optional
        Flight times [s] of the gain factors (a schedule of factors, interpolated
        linearly); empty (default): one constant factor on each gain.
    """
    kinds = structure_blocks(structure)
    knots = tuple(float(k) for k in knots_s)
    if any(b <= a for a, b in zip(knots, knots[1:], strict=False)) or any(
            k < 0.0 for k in knots):
        raise ValueError(f"schedule knots must be non-negative and increasing, got {knots}")
    if knots and not design_gains:
        raise ValueError("schedule knots need the gains designed")
    w = vehicle.bending_frequencies_rad_s()
    if w.size == 0:
        raise ValueError(f"{vehicle.name} is rigid: there is no bending filter to design")
    modes = tuple(sorted({round(float(x), 6) for x in w}))
    names, lo, hi, blocks = [], [], [], []
    for kind in kinds:
        n, a, b = block_variables(kind, modes)
        names += n
        lo += a
        hi += b
        blocks.append((kind, len(n)))
    if design_gains:
        if knots:
            names += [f"attitude_gain_factor_at_{k:g}s" for k in knots]
            names += [f"rate_gain_factor_at_{k:g}s" for k in knots]
        else:
            names += ["attitude_gain_factor", "rate_gain_factor"]
        n_f = 2 * max(len(knots), 1)
        lo += [GAIN_SCALE_BOUNDS[0]] * n_f
        hi += [GAIN_SCALE_BOUNDS[1]] * n_f
    own = vehicle.file.control.pitch_yaw.times()
    nodes = np.unique(np.concatenate([own, np.asarray(knots, float)]))
    base = pitch_gain_table(vehicle.file, "none", nodes)
    return DesignProblem(structure, tuple(names), tuple(lo), tuple(hi), modes, design_gains,
                         knots, tuple(nodes.tolist()), tuple(map(tuple, base.tolist())),
                         tuple(blocks))
