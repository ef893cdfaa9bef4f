"""The linear screen as the surrogate of a nonlinear search (issue 31; docs/decisions.md
#80): the frozen-time flight loops of a campaign's nominal trajectory, both lateral
channels, judge points of its dispersion box by the largest growth rate of their
*oscillatory* closed-loop roots. It carries what the screen carries
(:data:`flexlv.campaigns.screen.CARRIED`, exactly, as rescalings of the nominal models)
and holds every other dispersion at nominal. The worst-case search and the subset
levels order ok flights by it (:func:`flexlv.campaigns.worst_case.badness`); the
failure event stays the nonlinear verdict.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from flexlv.campaigns.dispersed_loops import (
    CARRIED,
    case_scales,
    closed_loop_cases,
    sub_stack,
)
from flexlv.campaigns.factors import dispersion_factors
from flexlv.campaigns.runs import campaign_vehicle
from flexlv.campaigns.screen import screen_setup, usable_cores
from flexlv.control.batched_loops import mode_numbers_from_planes, stack_loops

if TYPE_CHECKING:
    from flexlv.campaigns.spec import CampaignSpec
    from flexlv.linear.linearize import TrajectoryLinearization

__all__ = ["OSCILLATORY_FRACTION", "LinearSurrogate", "linear_surrogate"]


#: Fraction of the lowest nominal bending frequency above which a closed-loop root counts
#: as oscillatory for the surrogate (0.5: a mode dispersed down by half is still counted;
#: the rigid-body, integrator and drift roots sit well below, and a neutral one would
#: otherwise hold the largest growth rate flat at zero whatever the dispersion).
OSCILLATORY_FRACTION = 0.5


@dataclass(frozen=True)
class LinearSurrogate:
    """The frozen-time flight loops of a campaign's nominal trajectory, both lateral
    channels, ready to judge points of its dispersion box by their largest oscillatory
    growth rate (:meth:`growth_rates`), in the process that searches (immutable; made by
    :func:`linear_surrogate`).

    Attributes
    ----------
    spec : CampaignSpec
        The campaign restricted to the :data:`CARRIED` dispersions.
    columns : tuple of str
        The factor columns the surrogate carries (the others are held at nominal).
    stacks : tuple of LoopStack
        Pitch and yaw loops along the trajectory.
    mode_numbers : tuple of int
        Mode numbers of the channels' modes.
    n_modes_per_plane, n_engines : int
        The vehicle's bending modes per plane and gimballed engines.
    actuator_wn_rad_s, actuator_zeta : float
        The servo's natural frequency [rad/s] and damping [-] (0: no servo).
    cutoff_rad_s : float
        Roots below this damped frequency [rad/s] are not counted
        (:data:`OSCILLATORY_FRACTION` of the lowest nominal bending frequency).
    nominal_rate_per_s : float
        The nominal loops' largest oscillatory growth rate [1/s].
    """

    spec: object = field(repr=False)
    columns: tuple
    stacks: tuple = field(repr=False)
    mode_numbers: tuple
    n_modes_per_plane: int
    n_engines: int
    actuator_wn_rad_s: float
    actuator_zeta: float
    cutoff_rad_s: float
    nominal_rate_per_s: float = math.nan

    def growth_rates(self, columns: Sequence[str], values: np.ndarray) -> np.ndarray:
        """Largest growth rate ``max Re(ln z) / T_s`` [1/s] of the oscillatory closed-loop
        roots of each point, over both channels and every linearisation time (< 0: every
        bending loop damped at every frozen time; it rises continuously towards 0 as a
        dispersion nears the frozen-time stability boundary, where the nonlinear flight's
        measures are still the nominal's).

        Parameters
        ----------
        columns : sequence of str
            Factor column of each coordinate of ``values`` (columns the surrogate does not
            carry are ignored: held at nominal).
        values : ndarray (k, len(columns))
            Factor values of the points (relative, as a campaign's).
        """
        return self.growth_rate_history(columns, values).max(axis=(-1, -2))

    def growth_rate_history(self, columns: Sequence[str], values: np.ndarray
                            ) -> np.ndarray:
        """:meth:`growth_rates` before the maximum: (points, channel (pitch, yaw), time)
        [1/s].

        Parameters
        ----------
        columns : sequence of str
            Factor column of each coordinate of ``values``.
        values : ndarray (k, len(columns))
            Factor values of the points.
        """
        values = np.atleast_2d(np.asarray(values, float))
        mine = np.zeros((values.shape[0], len(self.columns)))
        for j, c in enumerate(self.columns):
            if c in columns:
                mine[:, j] = values[:, list(columns).index(c)]
        sc = case_scales(self.spec, list(self.columns), mine, self.mode_numbers,
                     self.n_modes_per_plane, self.n_engines)
        rows = np.arange(values.shape[0])
        servo = bool(self.actuator_wn_rad_s)
        out = np.empty((rows.size, len(self.stacks), self.stacks[0].A.shape[0]))

        def part_rates(st, part: np.ndarray) -> np.ndarray:
            z = np.linalg.eigvals(closed_loop_cases(st, sc, part, self.actuator_wn_rad_s,
                                                    self.actuator_zeta, servo))
            lam = np.log(z) / st.dt
            return np.where(np.abs(lam.imag) >= self.cutoff_rad_s, lam.real, -np.inf
                            ).max(axis=-1)

        n_parts = max(2, rows.size * self.stacks[0].A.shape[0] // 12_000)
        parts = [p for p in np.array_split(rows, n_parts) if p.size]
        # the batched LAPACK calls release the interpreter lock: a thread per core
        with concurrent.futures.ThreadPoolExecutor(usable_cores()) as ex:
            for c, st in enumerate(self.stacks):
                for part, r in zip(parts, ex.map(lambda q, st=st: part_rates(st, q), parts),
                                   strict=True):
                    out[part, c] = r
        return out


def linear_surrogate(spec: CampaignSpec, *,
                     linearization: TrajectoryLinearization | None = None,
                     columns: Sequence[str] | None = None) -> LinearSurrogate | None:
    """The linear surrogate of a campaign's box (:class:`LinearSurrogate`), or None where
    it carries none of the campaign's dispersions (no bending modes, a continuous loop,
    or only dispersions that move the trajectory or the aerodynamics), or none of
    ``columns``.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    linearization : TrajectoryLinearization, optional
        Models along the nominal trajectory (default: linearised here, every second).
    columns : sequence of str, optional
        The factor columns a search varies (default: every factor of the campaign).
    """
    if not any(d.name in CARRIED for d in spec.dispersions):
        return None  # decided before the linearisation it would otherwise pay for
    v = campaign_vehicle(spec)
    if v.modes is None:
        return None
    v, bf, lin, el, times, gains = screen_setup(v, spec.bending_filter, linearization)
    stacks = tuple(stack_loops(getattr(lin, c), el, gains, bf) for c in ("pitch", "yaw"))
    if spec.t_final_s is not None:  # the campaign's flights end there
        flown = np.flatnonzero(times <= float(spec.t_final_s) + 1e-9)
        stacks = tuple(sub_stack(st, flown if flown.size else np.array([0])) for st in stacks)
    twd = getattr(lin.pitch[0], "E", None) is not None
    kept = tuple(d for d in spec.dispersions if d.name in CARRIED and not (
        twd and d.name.startswith("actuator_")))
    if not el.discrete or not kept:
        return None
    numbers = mode_numbers_from_planes(lin.planes)
    n_pp = max(numbers, default=0)
    n_eng = int(v.params.engine_lambda.shape[0])
    carried = tuple(f.column for d in kept for f in dispersion_factors(d, n_pp, n_eng))
    if columns is not None and not set(columns) & set(carried):
        return None
    ks, ix, ir = stacks[0].positions
    omega = np.sqrt(np.maximum(-stacks[0].A[:, ir, ix], 0.0))
    cutoff = OSCILLATORY_FRACTION * float(omega.min()) if omega.size else 0.0
    sur = LinearSurrogate(spec=dataclasses.replace(spec, dispersions=kept), columns=carried,
                          stacks=stacks, mode_numbers=tuple(numbers), n_modes_per_plane=n_pp,
                          n_engines=n_eng, actuator_wn_rad_s=float(el.actuator_wn_rad_s or 0),
                          actuator_zeta=float(el.actuator_zeta or 0), cutoff_rad_s=cutoff)
    nominal = float(sur.growth_rates(carried, np.zeros((1, len(carried))))[0])
    return dataclasses.replace(sur, nominal_rate_per_s=nominal)
