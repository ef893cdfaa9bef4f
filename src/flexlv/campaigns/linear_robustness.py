"""Linear robustness threshold: the corner dispersions of the nonlinear robustness search
applied to the frozen-time linear models along the nominal trajectory, closed with the
loop as it flies.

The nonlinear search (:func:`flexlv.campaigns.robustness.robustness_threshold`) flies the
``2^(2 n)`` corners of the box "modal frequency and mode shape of each bending mode number
(both planes together) at +-X" (n modes per plane). Here each corner is applied to the
pitch and yaw channel models of :func:`flexlv.linear.linearize.linearize_trajectory`
and closed with the flight loop of :mod:`flexlv.control.loop_analysis` (the vehicle's
TVC servo and the flight computer's zero-order hold under a discrete-time loop, the
Tustin PI integral, the rate gain and the bending filter's Tustin sections, the gains
scheduled at each time). The closed loop is unstable at a time when any eigenvalue of the
discrete closed-loop matrix has ``|z| >= 1``; the threshold is the largest level X at
which every corner, channel and time is stable, found by bisection.

How the dispersion enters the models (exact, checked against a re-linearisation with a
dispersed :class:`flexlv.core.params.VehicleParams` in tests/campaigns/test_linear_robustness.py):
the models are linearised about zero bending deflection, where mode ``k`` enters

* the rigid rows only through ``d/dxi_k`` of the engine force and moment, linear in the
  nozzle mode shape (``phi_nozzle``, ``sigma_nozzle``): that column scales by the shape
  factor ``s_k``;
* its own acceleration row through ``-omega_k^2 xi_k - 2 zeta_k omega_k xi_k'`` and the
  generalised force ``phi_nozzle_k . F`` (linear in ``s_k``): the row scales by ``s_k``,
  the stiffness by ``f_k^2`` and the damping by ``f_k`` (frequency factor ``f_k``);
* the sensor outputs through ``sigma_sensor_k`` (columns ``xi_k`` and ``xi_k'`` of C scale
  by ``s_k``).

So the nominal models are linearised once and each corner is a cheap rescaling; the
zero-order-hold discretisations (``scipy.linalg.expm``) and the eigenvalues
(``numpy.linalg.eigvals``) are batched over all times and corners.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from flexlv.control.batched_loops import (
    CHANNELS,
    corner_scales,
    corner_signs,
    eigenvalues_of_stack,
    mode_numbers_from_planes,
    stack_loops,
)
from flexlv.control.loops import (
    LoopElements,
    flight_loop_elements,
    pitch_gain_table,
)
from flexlv.control.stability import NEUTRAL_GROWTH_RATE_PER_S, growth_rates, is_growing
from flexlv.linear.linearize import TrajectoryLinearization, linearize_trajectory
from flexlv.model.filters import BendingFilter
from flexlv.model.prepared import as_vehicle
from flexlv.validation import checked_arguments

if TYPE_CHECKING:
    from pathlib import Path

    from flexlv.model.prepared import Vehicle
    from flexlv.model.vehicle import VehicleFile

__all__ = ["LinearRobustnessResult", "linear_robustness_threshold"]


@dataclass(frozen=True)
class LinearRobustnessResult:
    """Linear robustness threshold of one filter (immutable).

    Attributes
    ----------
    bending_filter : str
        Filter name.
    threshold_fraction : float
        Largest spread X [-] (fraction, 0.045 = +-4.5 %) at which the flight loop is stable
        at every corner, channel and time; 0.0 if the nominal loop is unstable somewhere.
    first_unstable_fraction : float
        Smallest spread found unstable [-] (``threshold + tolerance`` at most); ``nan`` when
        the largest spread tried is stable.
    critical_time_s : float
        Flight time [s] of the largest ``|z|`` at ``first_unstable_fraction``: where the
        loop first goes unstable (``nan`` when stable throughout).
    critical_channel : str or None
        "pitch" or "yaw".
    critical_corner : dict or None
        Factors of the critical corner (``mode{k}_frequency_rel``, ``mode{k}_shape_rel``).
    critical_frequency_hz : float
        Frequency of the critical closed-loop root, ``|arg z| / (2 pi dt)`` [Hz].
    levels : tuple of dict
        Every spread tried, in order: ``spread``, ``stable``, ``max_abs_z`` (largest
        eigenvalue modulus over corners, channels and times), ``worst_time_s``,
        ``worst_channel``.
    tolerance : float
        Bisection tolerance on the spread [-].
    n_corners, n_times : int
        Corners per level and linearisation times.
    channels : tuple of str
    wall_time_s : float
        Time of the search [s] (the linearisation excluded).
    """

    bending_filter: str
    threshold_fraction: float
    first_unstable_fraction: float
    critical_time_s: float
    critical_channel: str | None
    critical_corner: dict | None
    critical_frequency_hz: float
    levels: tuple[dict, ...] = field(repr=False)
    tolerance: float
    n_corners: int
    n_times: int
    channels: tuple[str, ...]
    wall_time_s: float

    def to_dict(self) -> dict:
        """JSON-able record (non-finite numbers become None)."""
        def fin(x):
            return float(x) if x is not None and np.isfinite(x) else None

        return {"bending_filter": self.bending_filter,
                "threshold_fraction": fin(self.threshold_fraction),
                "first_unstable_fraction": fin(self.first_unstable_fraction),
                "critical_time_s": fin(self.critical_time_s),
                "critical_channel": self.critical_channel,
                "critical_corner": self.critical_corner,
                "critical_frequency_hz": fin(self.critical_frequency_hz),
                "levels": [{k: (fin(v) if isinstance(v, float) else v) for k, v in lv.items()}
                           for lv in self.levels],
                "tolerance": self.tolerance, "n_corners": self.n_corners,
                "n_times": self.n_times, "channels": list(self.channels),
                "wall_time_s": self.wall_time_s}


@checked_arguments
def linear_robustness_threshold(vehicle: Vehicle | VehicleFile | str | Path = "falcon9",
                                bending_filter: BendingFilter | str = "elliptic", *,
                                linearization: TrajectoryLinearization | None = None,
                                lower: float = 0.0, upper: float = 0.6, tolerance: float = 0.0025,
                                channels: Sequence[str] = CHANNELS,
                                elements: LoopElements | None = None,
                                neutral_rate_per_s: float = NEUTRAL_GROWTH_RATE_PER_S
                                ) -> LinearRobustnessResult:
    """Smallest modal-dispersion spread at which the linear flight loop goes unstable.

    Parameters
    ----------
    vehicle : Vehicle, VehicleFile, str or Path
        The prepared vehicle (or a name or path, prepared once): gains, actuator,
        flight-computer rate.
    bending_filter : BendingFilter or str
        The filter, or the name of one of the vehicle's filters.
    linearization : TrajectoryLinearization, optional
        Models along the nominal trajectory (default: ``linearize_trajectory(vehicle)``).
    lower, upper : float
        Bisection bracket on the spread X [-]; ``upper`` is tried first.
    tolerance : float
        Bisection stops when the bracket is narrower [-] (default 0.25 %).
    channels : sequence of str
        "pitch" and/or "yaw".
    elements : LoopElements, optional
        The loop (default :func:`flight_loop_elements`; must be discrete).
    neutral_rate_per_s : float
        A root is unstable when its growth rate ``ln|z| / dt`` exceeds this [1/s]; within
        it, neutral (a drift, an integrator: :mod:`flexlv.control.stability`).

    Returns
    -------
    LinearRobustnessResult
    """
    v = as_vehicle(vehicle)
    vf = v.file
    bf = v.filter(bending_filter)
    lin = linearization if linearization is not None else linearize_trajectory(v)
    start = time.perf_counter()
    el = flight_loop_elements(vf) if elements is None else elements
    if not el.discrete:
        raise ValueError("the linear robustness search closes the discrete flight loop")
    times = np.asarray(lin.times, float)
    gains = pitch_gain_table(vf, bf, times)
    numbers = mode_numbers_from_planes(lin.planes)
    n_pp = max(numbers, default=0)
    signs = corner_signs(n_pp)
    stacks = {ch: stack_loops(getattr(lin, ch), el, gains, bf) for ch in channels}

    def worst(x: float) -> dict:
        f, s = corner_scales(signs, x, numbers)
        best = None
        for ch, st in stacks.items():
            z = eigenvalues_of_stack(st, f, s)  # (corners, T, N)
            rho = np.abs(z).max(axis=-1)
            c, k = np.unravel_index(int(np.argmax(rho)), rho.shape)
            if best is None or rho[c, k] > best["max_abs_z"]:
                zc = z[c, k][np.argmax(np.abs(z[c, k]))]
                best = {"max_abs_z": float(rho[c, k]), "worst_time_s": float(times[k]),
                        "worst_channel": ch, "corner": int(c),
                        "frequency_hz": float(abs(np.angle(zc)) / (2 * np.pi * el.sample_time_s))}
        best["spread"] = float(x)
        rate = float(growth_rates(np.array([best["max_abs_z"]]), el.sample_time_s)[0])
        best["max_growth_rate_per_s"] = rate
        best["stable"] = not bool(is_growing(rate, neutral_rate_per_s))
        return best

    levels: list[dict] = []

    def tried(x: float) -> dict:
        rec = worst(x)
        levels.append({k: rec[k] for k in ("spread", "stable", "max_abs_z",
                                           "max_growth_rate_per_s", "worst_time_s",
                                           "worst_channel")})
        return rec

    first_bad = None
    lo_rec = tried(lower)
    if not lo_rec["stable"]:
        lo, hi, first_bad = lower, lower, lo_rec
    else:
        hi_rec = tried(upper)
        if hi_rec["stable"]:
            lo, hi = upper, float("nan")
        else:
            lo, hi, first_bad = lower, upper, hi_rec
            while hi - lo > tolerance:
                mid = round(0.5 * (lo + hi), 8)
                rec = tried(mid)
                if rec["stable"]:
                    lo = mid
                else:
                    hi, first_bad = mid, rec
    corner = None
    if first_bad is not None:
        sg = signs[first_bad["corner"]]
        x = first_bad["spread"]
        corner = {}
        for m in range(n_pp):
            corner[f"mode{m + 1}_frequency_rel"] = float(sg[m] * x)
            corner[f"mode{m + 1}_shape_rel"] = float(sg[n_pp + m] * x)
    return LinearRobustnessResult(
        bending_filter=bf.name, threshold_fraction=float(lo), first_unstable_fraction=float(hi),
        critical_time_s=first_bad["worst_time_s"] if first_bad else float("nan"),
        critical_channel=first_bad["worst_channel"] if first_bad else None,
        critical_corner=corner,
        critical_frequency_hz=first_bad["frequency_hz"] if first_bad else float("nan"),
        levels=tuple(levels), tolerance=float(tolerance), n_corners=int(signs.shape[0]),
        n_times=int(times.size), channels=tuple(channels),
        wall_time_s=time.perf_counter() - start)
