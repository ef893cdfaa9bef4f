"""Margin requirements as data, and their verdict on the flight loop along the flight.

A :class:`Requirements` value (from a TOML file, :func:`load_requirements`, or the
documented defaults, :data:`DEFAULT_REQUIREMENTS`) says what the loop as it flies (servo,
zero-order hold, the flight computer's Tustin law and filter sections) must meet at every
judged time: rigid-body gain margins (increase and reduction) and phase margin, optionally
a disk margin, and for every bending mode gain stabilisation (the loop's peak near the
mode at most ``-bending_attenuation_db``) or, for the modes named phase-stabilised, a
phase margin at the mode's own crossover. The judged times are the lift-off and every
linearisation time where the dynamic pressure is at least ``qbar_fraction`` of its
maximum; with ``modal_dispersion`` the requirements (or, with ``dispersed_loops =
"stability"``, the closed loop's stability only) must hold at every corner of the modal
frequency and shape box as well (the corners of the robustness search).
:meth:`LoopSet.stable_dispersion` finds the largest such box a filter keeps stable.

:func:`requirement_table` evaluates them fast, on the loop's frequency response
``L(e^{j w T})`` over a dense grid (the plant's response under the hold computed once per
time, the law and the filter as their exact discrete transfer functions), with the
closed-loop stability from the batched eigenvalues (:mod:`flexlv.control.stability`):
the same evaluation that the design optimiser (:mod:`flexlv.studies.design`) calls
thousands of times. A crossing within a bending band (0.8 to 1.25 times a mode's
frequency at that time) is the mode's, every other the rigid body's;
tests/control/test_requirements.py checks the figures against python-control's margins
of the same loop.

Equations (docs/theory.md "Requirements"): ``L(z) = F(z) [K_theta(z) P_theta(z) + k_rate
P_q(z)]`` with ``K_theta(z) = k_att (1 + k_int dt / 2) + k_att k_int dt / (z - 1)`` (the
flight computer's Tustin integral), ``P(z) = C (zI - Phi)^-1 G`` the servo and plant under
the hold; gain margins ``-20 log10 |L|`` at the phase crossovers (``Im L = 0``, ``Re L <
0``), positive an allowed increase, negative an allowed reduction; phase margins ``180 +
arg L`` at ``|L| = 1``; the disk margin ``alpha = 1 / max |1 / (1 + L) - 1/2|``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, NamedTuple

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from flexlv.control.batched_loops import (
    corner_scales,
    corner_signs,
    disperse_channel,
    eigenvalues_of_stack,
    mode_numbers_from_planes,
    stack_loops,
)
from flexlv.control.loops import (
    actuated_plant,
    flight_loop_elements,
    pitch_gain_table,
    zoh_discretize,
)
from flexlv.control.stability import classify_roots
from flexlv.errors import RequirementsFileError
from flexlv.linear.linearize import pitch_channel, yaw_channel
from flexlv.model.filters import BendingFilter
from flexlv.model.scheduled_filters import ScheduledFilter
from flexlv.model.vehicle import validation_error
from flexlv.tomlfile import load_toml
from flexlv.validation import checked_arguments

if TYPE_CHECKING:
    from flexlv.linear.linearize import TrajectoryLinearization
    from flexlv.model.prepared import Vehicle
    from flexlv.model.vehicle import VehicleFile


class Requirements(BaseModel):
    """What the flight loop must meet (frozen; SI and labelled units in the names).

    Every default is a convention, stated as such: 6 dB of gain margin both ways and 30
    deg of phase margin on the rigid body are the figures launch-vehicle flight-control
    reviews commonly ask (issue 29's reviewer: "6 dB / 30 deg"); 6 dB of attenuation on
    each gain-stabilised bending mode likewise. 10 % of max q bounds the judged flight the
    way the linear analysis of the paper does around its design point; lift-off is
    judged because the loop must close there too.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    gain_increase_db: float = Field(6.0, ge=0.0, le=40.0)
    gain_reduction_db: float = Field(6.0, ge=0.0, le=40.0)
    phase_margin_deg: float = Field(30.0, ge=0.0, le=90.0)
    disk_margin_alpha: float | None = Field(None, gt=0.0, le=2.0)
    bending_attenuation_db: float = Field(6.0, ge=0.0, le=60.0)
    phase_stabilised_modes: tuple[int, ...] = ()
    bending_phase_margin_deg: float = Field(30.0, ge=0.0, le=90.0)
    qbar_fraction: float = Field(0.1, ge=0.0, le=1.0)
    include_liftoff: bool = True
    modal_dispersion: float = Field(0.0, ge=0.0, lt=0.9)
    dispersed_loops: Literal["requirements", "stability"] = "requirements"
    channels: tuple[Literal["pitch", "yaw"], ...] = ("pitch", "yaw")


#: The documented default requirements (conventions: :class:`Requirements`).
DEFAULT_REQUIREMENTS = Requirements()


class _File(BaseModel):
    model_config = ConfigDict(extra="forbid")
    requirements: Requirements


@checked_arguments
def load_requirements(path: str | Path) -> Requirements:
    """Read and validate a requirements file (one ``[requirements]`` table).

    Parameters
    ----------
    path : str or Path
        The TOML file.

    Raises
    ------
    RequirementsFileError
        Naming the file and the first offending field.
    """
    p = Path(path)
    data = load_toml(p, RequirementsFileError)
    try:
        return _File.model_validate(data).requirements
    except ValidationError as exc:
        err = validation_error(exc, str(p), "docs/design.md")
        raise RequirementsFileError(str(p), err.field, err.reason) from None


# ------------------------------------------------------------------------------------------
# The loop's frequency response, fast
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlantResponse:
    """The servo-actuated plant under the hold at one time, as a frequency response.

    Attributes
    ----------
    t_s : float
        Linearisation time [s].
    omega_rad_s : ndarray (n_w,)
        Frequencies [rad/s], below the Nyquist frequency.
    p_theta, p_q : ndarray (n_w,) complex
        Measured attitude and rate per rad of gimbal command at ``z = exp(j w dt)``.
    bending_rad_s : ndarray
        The channel's bending natural frequencies at that time [rad/s].
    """

    t_s: float
    omega_rad_s: np.ndarray = field(repr=False)
    p_theta: np.ndarray = field(repr=False)
    p_q: np.ndarray = field(repr=False)
    bending_rad_s: np.ndarray = field(repr=False)


def bending_frequencies(model) -> np.ndarray:
    """Natural frequencies [rad/s] of a channel model's bending modes (``xi_rate' = -w^2 xi
    + ...`` rows).

    Parameters
    ----------
    model : LinearModel
        A channel model.
    """
    return np.array(sorted(float(np.sqrt(max(-model.A[i + 1, i], 0.0)))
                           for i, name in enumerate(model.states)
                           if name.startswith("xi") and "_" not in name))


def frequency_grid_for(bending_rad_s: np.ndarray, dt_s: float, n: int = 1500) -> np.ndarray:
    """A log grid from 0.02 rad/s to just below Nyquist, densified (+-25 %, 400 points)
    around every bending frequency, where the lightly damped peaks are.

    Parameters
    ----------
    bending_rad_s : ndarray
        Bending frequencies [rad/s].
    dt_s : float
        Sample time [s].
    n : int, optional
        Points of the base grid.
    """
    nyq = math.pi / dt_s
    parts = [np.geomspace(0.02, 0.999 * nyq, n)]
    for w in bending_rad_s:
        if 0.0 < w < nyq:
            parts.append(np.linspace(0.75 * w, min(1.25 * w, 0.999 * nyq), 400))
    return np.unique(np.concatenate(parts))


def plant_response(model, elements, omega_rad_s: np.ndarray | None = None) -> PlantResponse:
    """Frequency response of the servo-actuated plant under the zero-order hold.

    Parameters
    ----------
    model : LinearModel
        Channel model (pitch or yaw; outputs: measured attitude, true attitude, rate).
    elements : LoopElements
        The discrete flight loop's elements.
    omega_rad_s : ndarray, optional
        Frequencies [rad/s]; default :func:`frequency_grid_for` the model's modes.
    """
    dt = float(elements.sample_time_s)
    A, B, C = actuated_plant(model, elements)
    Phi, G0, _ = zoh_discretize(A, B, dt, float(elements.computation_delay_s))
    bend = bending_frequencies(model)
    w = frequency_grid_for(bend, dt) if omega_rad_s is None else np.asarray(omega_rad_s)
    z = np.exp(1j * w * dt)
    # x = (zI - Phi)^-1 G0 for every z at once: eigen-decomposition of Phi (diagonalisable
    # for the distinct modes of a flight model), exact to rounding
    lam, V = np.linalg.eig(Phi)
    g = np.linalg.solve(V, G0[:, 0])
    x = (V[None, :, :] * (g[None, :] / (z[:, None] - lam[None, :]))[:, None, :]).sum(-1)
    y = x @ C.T  # (n_w, outputs)
    return PlantResponse(float(model.t), w, y[:, 0], y[:, 2], bend)


def flown_sections(bending_filter: BendingFilter, dt_s: float, t_s: float) -> np.ndarray:
    """The sections (n_sec, 6) the flight computer flies at ``t_s`` [s]: a fixed filter's
    Tustin sections, or a scheduled filter's knots interpolated at ``t_s``
    (:meth:`~flexlv.model.scheduled_filters.ScheduledFilter.sos_at`, the compiled flight computer's
    coefficients to the bit; docs/decisions.md #90).

    Parameters
    ----------
    bending_filter : BendingFilter
        The filter.
    dt_s : float
        Flight-computer period [s].
    t_s : float
        Flight time [s].
    """
    if isinstance(bending_filter, ScheduledFilter):
        return bending_filter.sos_at(t_s, dt_s)
    return np.asarray(bending_filter.discrete_sos(dt_s), float)


def filter_response(bending_filter: BendingFilter, dt_s: float, omega_rad_s: np.ndarray,
                    t_s: float = 0.0) -> np.ndarray:
    """The filter as the flight computer runs it (Tustin sections at ``dt_s``; a scheduled
    filter's at ``t_s``, :func:`flown_sections`) at ``z = exp(j w dt)``.

    Parameters
    ----------
    bending_filter : BendingFilter
        The filter.
    dt_s : float
        Flight-computer period [s].
    omega_rad_s : ndarray
        Frequencies [rad/s].
    t_s : float, optional
        Flight time [s] (a scheduled filter's; default 0).
    """
    z = np.exp(1j * np.asarray(omega_rad_s) * dt_s)
    out = np.ones(z.shape, complex)
    for s in flown_sections(bending_filter, dt_s, t_s):
        out *= np.polyval(s[:3], z) / np.polyval(s[3:], z)
    return out


def loop_response(plant: PlantResponse, bending_filter: BendingFilter, k_att: float,
                  k_int: float, k_rate: float, dt_s: float) -> np.ndarray:
    """``L(e^{j w dt})`` of the flight loop broken at the gimbal command (negative feedback).

    Parameters
    ----------
    plant : PlantResponse
        The plant at one time.
    bending_filter : BendingFilter
        The filter.
    k_att, k_int, k_rate : float
        The law's gains [rad/rad], [1/s], [rad/(rad/s)].
    dt_s : float
        Flight-computer period [s].
    """
    z = np.exp(1j * plant.omega_rad_s * dt_s)
    k_theta = k_att * (1.0 + 0.5 * k_int * dt_s) + k_att * k_int * dt_s / (z - 1.0)
    F = filter_response(bending_filter, dt_s, plant.omega_rad_s, plant.t_s)
    return F * (k_theta * plant.p_theta + k_rate * plant.p_q)


class LoopFigures(NamedTuple):
    """Margins of one loop response (fields documented in :func:`loop_figures`)."""

    gain_increase_db: float
    gain_reduction_db: float
    phase_margin_deg: float
    disk_alpha: float
    mode_peaks_db: tuple
    mode_phase_margins_deg: tuple


def _crossings(x: np.ndarray) -> np.ndarray:
    """Indices i with a sign change between x[i] and x[i + 1]."""
    s = np.signbit(x)
    return np.nonzero(s[:-1] != s[1:])[0]


def _in_bending_band(w: float, bending_rad_s: np.ndarray) -> bool:
    return bool(np.any((w >= 0.8 * bending_rad_s) & (w <= 1.25 * bending_rad_s)))


def loop_figures(w: np.ndarray, L: np.ndarray, bending_rad_s: np.ndarray) -> LoopFigures:
    """Rigid-body margins, disk margin and each bending mode's peak and crossing phase
    margin of a loop response.

    A crossing within a bending band (0.8 to 1.25 times a mode's frequency) belongs to
    that mode and is judged by its requirement (peak or phase margin); every other
    crossing is the rigid body's.

    Parameters
    ----------
    w : ndarray
        Frequencies [rad/s].
    L : ndarray complex
        Loop response on ``w``.
    bending_rad_s : ndarray
        Bending frequencies [rad/s] (one per mode of the channel).

    Returns
    -------
    LoopFigures
        ``gain_increase_db`` (smallest allowed increase, inf if none), ``gain_reduction_db``
        (smallest allowed reduction, inf if none), ``phase_margin_deg`` (smallest at a
        rigid gain crossover, inf if none), ``disk_alpha``, ``mode_peaks_db`` (max
        ``20 log10 |L|`` within +-20 % of each mode), ``mode_phase_margins_deg`` (smallest
        phase margin at a gain crossover in each mode's band, inf if none).
    """
    inc = red = pm = math.inf
    im = L.imag
    for i in _crossings(im):
        f = im[i] / (im[i] - im[i + 1])
        re = L.real[i] + f * (L.real[i + 1] - L.real[i])
        wc = w[i] + f * (w[i + 1] - w[i])
        if re >= 0.0 or _in_bending_band(wc, bending_rad_s):
            continue
        gm = -20.0 * math.log10(abs(re))
        if gm > 0.0:
            inc = min(inc, gm)
        else:
            red = min(red, -gm)
    mag = np.log(np.abs(L))
    phase_at = []
    for i in _crossings(mag):
        f = mag[i] / (mag[i] - mag[i + 1])
        Lc = L[i] + f * (L[i + 1] - L[i])
        wc = w[i] + f * (w[i + 1] - w[i])
        margin = 180.0 - abs(math.degrees(math.atan2(Lc.imag, Lc.real)))
        phase_at.append((wc, margin))
        if not _in_bending_band(wc, bending_rad_s):
            pm = min(pm, margin)
    S = 1.0 / (1.0 + L)
    disk = 1.0 / float(np.max(np.abs(S - 0.5)))
    peaks, mode_pm = [], []
    for wb in bending_rad_s:
        band = (w >= 0.8 * wb) & (w <= 1.2 * wb)
        peaks.append(float(20.0 * np.max(mag[band]) / math.log(10)) if band.any()
                     else -math.inf)
        near = [m for wc, m in phase_at if 0.8 * wb <= wc <= 1.25 * wb]
        mode_pm.append(min(near) if near else math.inf)
    return LoopFigures(gain_increase_db=inc, gain_reduction_db=red, phase_margin_deg=pm,
                       disk_alpha=disk, mode_peaks_db=tuple(peaks),
                       mode_phase_margins_deg=tuple(mode_pm))


# ------------------------------------------------------------------------------------------
# The requirement table
# ------------------------------------------------------------------------------------------


def judged_indices(lin, req: Requirements) -> np.ndarray:
    """Indices of the linearisation times judged: lift-off (the first) if asked, and every
    time where the dynamic pressure is at least ``qbar_fraction`` of its maximum.

    Parameters
    ----------
    lin : TrajectoryLinearization
        The models along the flight.
    req : Requirements
        The requirements.
    """
    qbar = np.asarray(lin.qbar, float)
    idx = set(np.nonzero(qbar >= req.qbar_fraction * float(np.max(qbar)))[0].tolist())
    if req.include_liftoff:
        idx.add(0)
    return np.array(sorted(idx), dtype=int)


@dataclass(frozen=True)
class RequirementRow:
    """One requirement's verdict: its worst value along the flight and where.

    Attributes
    ----------
    name : str
        What is required (e.g. ``"rigid gain increase margin [dB]"``).
    required : float
        The bound.
    worst : float
        The worst value over the judged times, channels and corners (``inf``: no such
        crossing anywhere, which meets a margin requirement).
    sense : str
        ``">="`` (a margin) or ``"<="`` (a peak).
    t_s : float
        Where the worst is [s] (NaN when nowhere).
    channel : str
        Its channel.
    corner : int
        Its dispersion corner (-1: the nominal models).
    """

    name: str
    required: float
    worst: float
    sense: str
    t_s: float
    channel: str
    corner: int

    @property
    def passed(self) -> bool:
        """Whether the requirement holds."""
        if self.sense == ">=":
            return bool(self.worst >= self.required - 1e-9)
        return bool(self.worst <= self.required + 1e-9)

    @property
    def slack(self) -> float:
        """Distance to the bound in the requirement's unit, positive when met (capped at
        +60 for an absent crossing)."""
        s = (self.worst - self.required) if self.sense == ">=" else (self.required
                                                                      - self.worst)
        return float(min(s, 60.0)) if math.isfinite(s) else (60.0 if s > 0 else -60.0)

    def to_dict(self) -> dict:
        """JSON-able record."""
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        return {"requirement": self.name, "required": self.required, "sense": self.sense,
                "worst": num(self.worst), "passed": self.passed, "t_s": num(self.t_s),
                "channel": self.channel, "corner": self.corner}


@dataclass(frozen=True)
class RequirementTable:
    """The requirements' verdict on a filter and gains along the flight (immutable).

    Attributes
    ----------
    rows : tuple of RequirementRow
        One per requirement.
    stable : bool
        The closed loop stable (or neutral) at every judged time, channel and corner.
    unstable_times_s : tuple of float
        Where it is not.
    times_s : tuple of float
        The judged times.
    """

    rows: tuple
    stable: bool
    unstable_times_s: tuple
    times_s: tuple

    @property
    def passed(self) -> bool:
        """Every requirement met and the loop stable."""
        return self.stable and all(r.passed for r in self.rows)

    @property
    def min_slack(self) -> float:
        """The smallest slack over the rows, each divided by its bound (a fraction: 0.1 =
        10 % beyond the requirement); -1 and below when the loop is unstable somewhere."""
        if not self.stable:
            return -1.0 - len(self.unstable_times_s) / max(len(self.times_s), 1)
        return min((r.slack / max(abs(r.required), 1.0) for r in self.rows), default=0.0)

    def to_dict(self) -> dict:
        """JSON-able record."""
        return {"passed": self.passed, "stable": self.stable,
                "unstable_times_s": list(self.unstable_times_s),
                "times_s": list(self.times_s), "min_slack": self.min_slack,
                "rows": [r.to_dict() for r in self.rows]}


class LoopSet:
    """The plants a requirement table judges, built once (each channel, judged time and
    dispersion corner): a filter and gains are then evaluated on them in milliseconds.

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle.
    lin : TrajectoryLinearization
        Its models along the flight.
    req : Requirements
        The requirements (times, channels, corners).
    """

    def __init__(self, vehicle, lin, req: Requirements = DEFAULT_REQUIREMENTS) -> None:
        self.vehicle, self.lin, self.req = vehicle, lin, req
        self.elements = flight_loop_elements(vehicle.file)
        self.dt = float(self.elements.sample_time_s)
        self.indices = judged_indices(lin, req)
        self.times = np.asarray(lin.times, float)[self.indices]
        # the schedule does not depend on the filter: read once, scaled per candidate
        self.base_gains = pitch_gain_table(vehicle.file, "none", self.times)
        numbers = mode_numbers_from_planes(lin.planes)
        if req.modal_dispersion > 0.0 and numbers:
            f, s = corner_scales(corner_signs(max(numbers)), req.modal_dispersion, numbers)
            self.omega_scale = np.vstack([np.ones((1, f.shape[1])), f])
            self.shape_scale = np.vstack([np.ones((1, s.shape[1])), s])
        else:
            self.omega_scale = self.shape_scale = None
        self.mode_numbers = numbers
        # corner plants only where the corners are judged by the requirements: with
        # "stability" the eigenvalues need the models, not their responses
        n_corners = (1 if self.omega_scale is None or req.dispersed_loops == "stability"
                     else self.omega_scale.shape[0])
        #: (channel, time index, corner, PlantResponse); corner 0 the nominal models
        self.plants: list[tuple[str, int, int, PlantResponse]] = []
        self.models: dict[str, list] = {}
        for ch in req.channels:
            models = [getattr(lin, ch)[k] for k in self.indices]
            self.models[ch] = models
            for j, m in enumerate(models):
                for c in range(n_corners):
                    mc = m if c == 0 else disperse_channel(m, self.omega_scale[c],
                                                           self.shape_scale[c])
                    self.plants.append((ch, j, c, plant_response(mc, self.elements)))

    def gains(self, gain_scale: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
        """``(k_att, k_int, k_rate)`` at each judged time: the vehicle's schedule (read
        once, in the constructor), the attitude and rate gains scaled by ``gain_scale``.

        Parameters
        ----------
        gain_scale : tuple of float, optional
            Factors on ``k_att`` and ``k_rate`` [-] (default none).
        """
        return self.base_gains * np.array([gain_scale[0], 1.0, gain_scale[1]])

    def scheduled_gains(self, node_times_s, node_gains) -> np.ndarray:
        """``(k_att, k_int, k_rate)`` at each judged time of a schedule given on nodes,
        interpolated as the flight computer does (linear in time, held beyond the ends).

        Parameters
        ----------
        node_times_s : array_like (n,)
            Schedule times [s], increasing.
        node_gains : array_like (n, 3)
            ``k_att`` [rad/rad], ``k_int`` [1/s], ``k_rate`` [rad/(rad/s)] on them.
        """
        t = np.asarray(node_times_s, float)
        g = np.asarray(node_gains, float).reshape(t.size, 3)
        return np.column_stack([np.interp(self.times, t, g[:, k]) for k in range(3)])

    def subset(self, positions) -> LoopSet:
        """The same plants on some of the judged times only (``positions`` into
        :attr:`times`): the design search's cheaper copy, nothing recomputed.

        Parameters
        ----------
        positions : sequence of int
            Positions of the judged times kept, increasing.
        """
        keep = [int(j) for j in positions]
        where = {j: n for n, j in enumerate(keep)}
        out = copy.copy(self)
        out.indices, out.times = self.indices[keep], self.times[keep]
        out.base_gains = self.base_gains[keep]
        out.models = {ch: [m[j] for j in keep] for ch, m in self.models.items()}
        out.plants = [(ch, where[j], c, pr) for ch, j, c, pr in self.plants if j in where]
        return out

    def _gains(self, gain_scale, gains) -> np.ndarray:
        return self.gains(gain_scale) if gains is None else np.asarray(gains, float)

    def unstable_times(self, bending_filter: BendingFilter,
                       gain_scale: tuple[float, float] = (1.0, 1.0), *, gains=None,
                       omega_scale=None, shape_scale=None) -> set[float]:
        """The judged times at which a closed loop (any channel, any corner) is unstable
        (:func:`flexlv.control.stability.classify_roots`; a neutral root is not).

        Parameters
        ----------
        bending_filter : BendingFilter
            The filter.
        gain_scale : tuple of float, optional
            Factors on the vehicle's attitude and rate gains [-].
        gains : ndarray (n_times, 3), optional
            The gains at each judged time instead (:meth:`scheduled_gains`).
        omega_scale, shape_scale : ndarray (n_corners, n_modes), optional
            Corners to judge (default: the requirements' own, nominal first).
        """
        if omega_scale is None:
            omega_scale, shape_scale = self.omega_scale, self.shape_scale
        return self._unstable_in(self._stacks(bending_filter, self._gains(gain_scale, gains)),
                                 omega_scale, shape_scale)

    def _stacks(self, bending_filter: BendingFilter, gains: np.ndarray) -> list:
        """The stacked closed loops of every channel (they do not depend on the corner)."""
        return [stack_loops(models, self.elements, gains, bending_filter)
                for models in self.models.values()]

    def _unstable_in(self, stacks: list, omega_scale, shape_scale) -> set[float]:
        """The judged times at which a corner of ``stacks`` is unstable."""
        bad: set[float] = set()
        for st in stacks:
            z = eigenvalues_of_stack(st, omega_scale, shape_scale)
            for c in range(z.shape[0]):
                for j in range(z.shape[1]):
                    if not classify_roots(z[c, j], self.dt).stable:
                        bad.add(float(self.times[j]))
        return bad

    def stable_dispersion(self, bending_filter: BendingFilter,
                          gain_scale: tuple[float, float] = (1.0, 1.0), *, gains=None,
                          upper: float = 0.8, resolution: float = 0.01) -> float:
        """The largest modal dispersion ``X`` (a fraction) for which the closed loop is
        stable at every judged time, channel and corner of the frequency and shape box
        ``1 +- X`` (the robustness search's corners), by bisection on ``[0, upper]``.

        Stability need not be monotone in ``X`` (a mode can pass over a notch and out of
        it); the bisection returns a level at which every corner is stable and one within
        ``resolution`` above it at which one is not (or ``upper``), the linear analogue of
        the robustness threshold's bisection. Returns -1 when the nominal loop is unstable.

        Parameters
        ----------
        bending_filter : BendingFilter
            The filter.
        gain_scale : tuple of float, optional
            Factors on the vehicle's attitude and rate gains [-].
        gains : ndarray (n_times, 3), optional
            The gains at each judged time instead (:meth:`scheduled_gains`).
        upper : float, optional
            The largest level tried (default 0.8).
        resolution : float, optional
            Bisection width [-] (default 0.01).
        """
        if not self.mode_numbers:
            return upper
        # the stacked loops are the same at every level: built once, dispersed per level
        stacks = self._stacks(bending_filter, self._gains(gain_scale, gains))
        one = np.ones((1, len(self.mode_numbers)))
        if self._unstable_in(stacks, one, one):
            return -1.0
        signs = corner_signs(max(self.mode_numbers))

        def stable(level: float) -> bool:
            f, s = corner_scales(signs, level, self.mode_numbers)
            return not self._unstable_in(stacks, f, s)

        if stable(upper):
            return upper
        lo, hi = 0.0, upper
        while hi - lo > resolution:
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if stable(mid) else (lo, mid)
        return lo

    def loop_figures(self, bending_filter: BendingFilter,
                     gain_scale: tuple[float, float] = (1.0, 1.0), *, gains=None
                     ) -> list[tuple[float, str, int, LoopFigures]]:
        """The margins of every judged loop: ``(t_s, channel, corner, LoopFigures)``,
        corner -1 the nominal models (the figures behind :meth:`table`, and the margins
        along the flight that ``flexlv design`` plots).

        Parameters
        ----------
        bending_filter : BendingFilter
            The filter.
        gain_scale : tuple of float, optional
            Factors on the vehicle's attitude and rate gains [-].
        gains : ndarray (n_times, 3), optional
            The gains at each judged time instead (:meth:`scheduled_gains`).
        """
        g = self._gains(gain_scale, gains)
        out = []
        for ch, j, c, pr in self.plants:
            k_att, k_int, k_rate = g[j]
            L = loop_response(pr, bending_filter, k_att, k_int, k_rate, self.dt)
            out.append((float(self.times[j]), ch, c - 1,
                        loop_figures(pr.omega_rad_s, L, pr.bending_rad_s)))
        return out

    def response(self, bending_filter: BendingFilter, position: int, channel: str = "pitch",
                 gain_scale: tuple[float, float] = (1.0, 1.0), *, gains=None
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The nominal loop response at one judged time (what the Bode and Nichols figures
        draw).

        Parameters
        ----------
        bending_filter : BendingFilter
            The filter.
        position : int
            Position of the judged time in :attr:`times`.
        channel : str, optional
            ``"pitch"`` (default) or ``"yaw"``.
        gain_scale : tuple of float, optional
            Factors on the vehicle's attitude and rate gains [-].
        gains : ndarray (n_times, 3), optional
            The gains at each judged time instead (:meth:`scheduled_gains`).

        Returns
        -------
        omega_rad_s, L, bending_rad_s : ndarray
            Frequencies [rad/s], ``L(e^{j w dt})``, the channel's bending frequencies then.
        """
        g = self._gains(gain_scale, gains)
        pr = next(pr for ch, j, c, pr in self.plants
                  if ch == channel and j == position and c == 0)
        k_att, k_int, k_rate = g[position]
        return (pr.omega_rad_s, loop_response(pr, bending_filter, k_att, k_int, k_rate,
                                              self.dt), pr.bending_rad_s)

    def table(self, bending_filter: BendingFilter,
              gain_scale: tuple[float, float] = (1.0, 1.0), *, gains=None
              ) -> RequirementTable:
        """The requirement table of a filter and gains on these plants.

        Parameters
        ----------
        bending_filter : BendingFilter
            The filter, run as its Tustin sections at the flight-computer rate.
        gain_scale : tuple of float, optional
            Factors on the vehicle's attitude and rate gains [-].
        gains : ndarray (n_times, 3), optional
            The gains at each judged time instead (:meth:`scheduled_gains`).
        """
        req = self.req
        g = self._gains(gain_scale, gains)
        # stability: the batched closed-loop eigenvalues, every channel, time and corner
        unstable = self.unstable_times(bending_filter, gains=g)
        worst: dict[str, tuple] = {}

        def keep(name: str, required: float, value: float, sense: str, where: tuple) -> None:
            bad = (lambda v: v) if sense == ">=" else (lambda v: -v)
            if name not in worst or bad(value) < bad(worst[name][2]):
                worst[name] = (required, sense, value, where)

        for t, ch, corner, fig in self.loop_figures(bending_filter, gains=g):
            where = (t, ch, corner)
            keep("rigid gain increase margin [dB]", req.gain_increase_db,
                 fig.gain_increase_db, ">=", where)
            keep("rigid gain reduction margin [dB]", req.gain_reduction_db,
                 fig.gain_reduction_db, ">=", where)
            keep("rigid phase margin [deg]", req.phase_margin_deg, fig.phase_margin_deg,
                 ">=", where)
            if req.disk_margin_alpha is not None:
                keep("disk margin alpha [-]", req.disk_margin_alpha, fig.disk_alpha, ">=",
                     where)
            for m, (peak, pm) in enumerate(zip(fig.mode_peaks_db,
                                               fig.mode_phase_margins_deg, strict=True)):
                if m + 1 in req.phase_stabilised_modes:
                    keep(f"mode {m + 1} phase margin [deg]", req.bending_phase_margin_deg,
                         pm, ">=", where)
                else:
                    keep(f"mode {m + 1} loop peak [dB]", -req.bending_attenuation_db, peak,
                         "<=", where)
        rows = tuple(RequirementRow(name, float(r), float(v), s, *w)
                     for name, (r, s, v, w) in worst.items())
        return RequirementTable(rows=rows, stable=not unstable,
                                unstable_times_s=tuple(sorted(unstable)),
                                times_s=tuple(float(t) for t in self.times))


@checked_arguments
def requirement_table(vehicle: Vehicle | VehicleFile | str | Path,
                      bending_filter: BendingFilter | str, lin: TrajectoryLinearization,
                      req: Requirements = DEFAULT_REQUIREMENTS,
                      gain_scale: tuple[float, float] = (1.0, 1.0)) -> RequirementTable:
    """The requirements' verdict on a vehicle's filter and gains along its flight.

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle.
    bending_filter : BendingFilter or str
        The filter, or the name of one of the vehicle's filters.
    lin : TrajectoryLinearization
        The vehicle's models along the flight.
    req : Requirements, optional
        The requirements (default :data:`DEFAULT_REQUIREMENTS`).
    gain_scale : tuple of float, optional
        Factors on the attitude and rate gains [-] (default none).
    """
    return LoopSet(vehicle, lin, req).table(vehicle.filter(bending_filter), gain_scale)


def rigid_loop_unstable_times(vehicle, bending_filter: BendingFilter | str, lin,
                              channels: tuple[str, ...] = ("pitch", "yaw")) -> list[float]:
    """The linearisation times at which the filter leaves the *rigid* flight loop (the
    channel models without their bending modes, servo, hold and law as flown) unstable:
    a filter with so much phase lag at the rigid crossover that no bending model can be
    blamed (the warning of ``check``, ``simulate`` and ``analyze``).

    Parameters
    ----------
    vehicle : Vehicle
        The prepared vehicle.
    bending_filter : BendingFilter or str
        The filter, or the name of one of the vehicle's filters.
    lin : TrajectoryLinearization
        Its models along the flight.
    channels : tuple of str, optional
        The channels judged (default pitch and yaw).
    """
    bf = vehicle.filter(bending_filter)
    el = flight_loop_elements(vehicle.file)
    times = np.asarray(lin.times, float)
    gains = pitch_gain_table(vehicle.file, bf, times)
    bad: set[float] = set()
    for ch in channels:
        extract = pitch_channel if ch == "pitch" else yaw_channel
        rigid = [extract(m, ()) for m in getattr(lin, ch)]
        z = eigenvalues_of_stack(stack_loops(rigid, el, gains, bf))[0]
        for t, roots in zip(times, z, strict=True):
            if not classify_roots(roots, el.sample_time_s).stable:
                bad.add(float(t))
    return sorted(bad)
