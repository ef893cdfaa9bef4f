"""Time-domain margins: the loop gain (up and down) and the added command delay the
nonlinear flight tolerates, beside the frequency-domain margins of the same loop (issue
31, item 2).

The practice is NASA's for SLS (Kiefer et al., NTRS 20160001833): a probe is raised in
the nonlinear simulation, with the vehicle's wind, until the flight stops being ``ok``
(flexlv's verdict, docs/decisions.md #36). The probes (:mod:`flexlv.model.loop_probes`)
act where the frequency-domain margins break the loop, at the command of one axis at a
time: a gain factor ``g`` on the attitude law (throughout, or inside a window, e.g. around
max q) and a transport delay (throughout the flight). Each boundary is found by bisection
on flights (:func:`bisect_boundary`).

The frequency-domain figures beside them are the flight loop's (servo, zero-order hold,
digital law and filter; :func:`flexlv.control.loops.open_loop`, the loop `analyze`
judges) at every frozen-time model inside the window: the smallest gain increase and
reduction margins, and the smallest delay margin ``min_i phi_i / w_i`` over the gain
crossovers ``w_i``, with ``phi_i`` the phase margin wrapped to ``[0, 2 pi)`` (the lag a
delay ``tau`` adds there is ``w_i tau``). They differ from the time-domain ones by what
the frozen-time models leave out: the rate and position limits, the time variation of
the plant along the flight, and the time a marginally unstable loop needs to grow into
a failure.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from flexlv.control.loops import flight_loop_elements, open_loop, vehicle_pitch_controller
from flexlv.control.margins import loop_margins, readable_margins
from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.linear.linearize import linearize_trajectory
from flexlv.model.prepared import as_vehicle
from flexlv.validation import checked_arguments

if TYPE_CHECKING:
    from flexlv.linear.linearize import TrajectoryLinearization
    from flexlv.model.filters import BendingFilter
    from flexlv.model.prepared import Vehicle
    from flexlv.model.vehicle import VehicleFile

__all__ = ["AxisMargins", "Bisection", "TimeDomainMargins", "bisect_boundary",
           "frequency_domain_margins", "time_domain_margins"]


@dataclass(frozen=True)
class Bisection:
    """A boundary bracketed by bisection: ``ok`` at ``lower``, not at ``upper``.

    Attributes
    ----------
    lower, upper : float
        The last value that passed and the first that failed (``upper`` is None when even
        the search's limit passed: the margin is at least ``lower``).
    evaluations : int
        Predicate evaluations (flights) spent.
    """

    lower: float
    upper: float | None
    evaluations: int


def bisect_boundary(ok: Callable[[float], bool], lower: float, upper: float,
                    tolerance: float) -> Bisection:
    """The boundary of ``ok`` between ``lower`` (which must pass) and ``upper``, to within
    ``tolerance``: ``upper`` is tried first; if it passes the boundary lies beyond it.

    Parameters
    ----------
    ok : callable
        ``ok(x) -> bool``, True below the boundary (assumed monotonic).
    lower, upper : float
        Search interval; ``ok(lower)`` is taken as True (not evaluated).
    tolerance : float
        Final bracket width (same unit as ``lower``).
    """
    if not upper > lower or not tolerance > 0.0:
        raise ValueError("bisect_boundary needs upper > lower and tolerance > 0")
    n = 1
    if ok(upper):
        return Bisection(float(upper), None, n)
    lo, hi = float(lower), float(upper)
    while hi - lo > tolerance:
        mid = 0.5 * (lo + hi)
        n += 1
        if ok(mid):
            lo = mid
        else:
            hi = mid
    return Bisection(lo, hi, n)


@dataclass(frozen=True)
class AxisMargins:
    """Time- and frequency-domain margins of one axis.

    Attributes
    ----------
    axis : str
        "pitch" or "yaw" (or "roll").
    gain_increase_db, gain_reduction_db : Bisection
        Loop gain factor, in dB above and below 1, at which the flight stops being ok
        (``lower``: the largest that flew ok).
    delay_s : Bisection
        Added command delay [s] at which the flight stops being ok.
    failures : dict
        Status and cause of the first failing flight of each probe.
    frequency_domain : dict
        The flight loop's smallest margins inside the window: ``gain_increase_db``,
        ``gain_reduction_db``, ``delay_margin_s``, each with the time ``*_t_s`` it is set at.
    """

    axis: str
    gain_increase_db: Bisection
    gain_reduction_db: Bisection
    delay_s: Bisection
    failures: dict
    frequency_domain: dict

    def to_dict(self) -> dict:
        """JSON-able record."""
        def b(x: Bisection) -> dict:
            return {"ok": x.lower, "not_ok": x.upper, "flights": x.evaluations}

        td = {"gain_increase_db": b(self.gain_increase_db),
              "gain_reduction_db": b(self.gain_reduction_db), "delay_s": b(self.delay_s)}
        return {"axis": self.axis, "time_domain": td, "failures": self.failures,
                "frequency_domain": self.frequency_domain}


@dataclass(frozen=True)
class TimeDomainMargins:
    """Time-domain margins of a vehicle's loop, per axis, with the frequency-domain ones
    beside them (immutable; :meth:`to_dict`, :meth:`to_pandas`)."""

    vehicle: str
    bending_filter: str
    window_s: tuple[float, float] | None
    axes: tuple[AxisMargins, ...]
    nominal_status: str
    flights: int
    wall_time_s: float = field(compare=False)

    def to_dict(self) -> dict:
        """JSON-able record (``time_domain_margins.json``)."""
        return {"vehicle": self.vehicle, "filter": self.bending_filter,
                "window_s": None if self.window_s is None else list(self.window_s),
                "gain_window": "window" if self.window_s else "whole flight",
                "delay_window": "whole flight",
                "nominal_status": self.nominal_status, "flights": self.flights,
                "wall_time_s": self.wall_time_s,
                "axes": [a.to_dict() for a in self.axes]}

    def to_pandas(self):
        """One row per axis and margin: time-domain bracket and frequency-domain value."""
        import pandas as pd

        rows = []
        for a in self.axes:
            fd = a.frequency_domain
            for name, bis, unit in (("gain_increase", a.gain_increase_db, "dB"),
                                    ("gain_reduction", a.gain_reduction_db, "dB"),
                                    ("delay", a.delay_s, "s")):
                key = "delay_margin_s" if name == "delay" else f"{name}_db"
                rows.append({"axis": a.axis, "margin": name, "unit": unit,
                             "time_domain_ok": bis.lower, "time_domain_not_ok": bis.upper,
                             "frequency_domain": fd.get(key),
                             "frequency_domain_t_s": fd.get(f"{key}_t_s")})
        return pd.DataFrame(rows)


def frequency_domain_margins(vehicle: Vehicle, bending_filter: BendingFilter,
                             lin: TrajectoryLinearization, axis: str,
                             window_s: tuple[float, float] | None = None) -> dict:
    """The flight loop's smallest gain increase and gain reduction margins over the
    frozen-time models inside ``window_s`` (all of them without), and its smallest delay
    margin over the whole flight (the delay probe acts throughout), with the times they
    are set at (module docstring).

    Parameters
    ----------
    vehicle : Vehicle
        Prepared vehicle.
    bending_filter : BendingFilter
        The filter flown.
    lin : TrajectoryLinearization
        Linear models along the flight.
    axis : str
        "pitch" or "yaw".
    window_s : (float, float), optional
        Times [s] of the models whose gain margins are judged.
    """
    models = lin.pitch if axis == "pitch" else lin.yaw
    el = flight_loop_elements(vehicle.file)
    best: dict = {}

    def keep(key: str, value: float | None, t: float) -> None:
        if value is not None and math.isfinite(value) and (key not in best
                                                           or value < best[key]):
            best[key], best[f"{key}_t_s"] = float(value), float(t)

    for t, model in zip(lin.times, models, strict=True):
        t = float(t)
        m = loop_margins(open_loop(model, vehicle_pitch_controller(vehicle.file,
                                                                   bending_filter, t), el))
        delays = [math.radians(p.deg % 360.0) / p.rad_s for p in m.phase_margins
                  if p.rad_s > 0.0]
        keep("delay_margin_s", min(delays) if delays else None, t)
        if window_s is not None and not (window_s[0] <= t <= window_s[1]):
            continue
        r = readable_margins(m)
        keep("gain_increase_db", r["gain_increase_margin_db"], t)
        keep("gain_reduction_db", r["gain_reduction_margin_db"], t)
    return best


@checked_arguments
def time_domain_margins(vehicle: Vehicle | VehicleFile | str | Path,
                        bending_filter: BendingFilter | str = "elliptic", *,
                        axes: tuple[str, ...] = ("pitch", "yaw"),
                        window_s: tuple[float, float] | None = None,
                        gain_limit_db: float = 30.0, delay_limit_s: float = 2.0,
                        gain_tolerance_db: float = 0.05, delay_tolerance_s: float = 0.002,
                        options: SimulationOptions | None = None,
                        linearization: TrajectoryLinearization | None = None
                        ) -> TimeDomainMargins:
    """Time-domain margins of each axis (module docstring), with the frequency-domain
    margins of the flight loop beside them.

    Parameters
    ----------
    vehicle : Vehicle, VehicleFile, str or Path
        The vehicle (prepared once here).
    bending_filter : BendingFilter or str, optional
        The filter flown (default ``"elliptic"``).
    axes : tuple of str, optional
        Axes probed one at a time (default pitch and yaw).
    window_s : (float, float), optional
        The gain probe acts in ``t0 <= t <= t1`` only [s], and the frequency-domain
        margins are those of the models inside it; the delay acts throughout.
    gain_limit_db, delay_limit_s : float, optional
        Search limits: +-30 dB, 2 s.
    gain_tolerance_db, delay_tolerance_s : float, optional
        Final bracket widths: 0.05 dB, 2 ms.
    options : SimulationOptions, optional
        The nominal flight's options (wind, step...); the probes are set on a copy.
    linearization : TrajectoryLinearization, optional
        Models along the flight for the frequency-domain margins (default: made here).
    """
    start = time.perf_counter()
    v = as_vehicle(vehicle)
    bf = v.filter(bending_filter)
    base = replace(options or SimulationOptions(), bending_filter=bf)
    count = [0]

    def flies_ok(**probe) -> tuple[bool, object]:
        count[0] += 1
        r = simulate(v, replace(base, **probe))
        return r.status == "ok", r

    nominal_ok, nominal = flies_ok()
    lin = linearize_trajectory(v) if linearization is None else linearization
    out = []
    for axis in axes:
        first_failure: dict = {}

        def probe(name: str, axis: str = axis, first_failure: dict = first_failure,
                  **kw) -> bool:
            ok, r = flies_ok(probe_axes=(axis,), **kw)
            if not ok and name not in first_failure:
                first_failure[name] = {"status": r.status, "cause": r.cause}
            return ok

        if not nominal_ok:
            empty = Bisection(0.0, 0.0, 0)
            out.append(AxisMargins(axis, empty, empty, empty, {}, {}))
            continue
        up = bisect_boundary(lambda db: probe("gain_increase", loop_gain=10 ** (db / 20),
                                              loop_gain_window_s=window_s),
                             0.0, gain_limit_db, gain_tolerance_db)
        down = bisect_boundary(lambda db: probe("gain_reduction", loop_gain=10 ** (-db / 20),
                                                loop_gain_window_s=window_s),
                               0.0, gain_limit_db, gain_tolerance_db)
        delay = bisect_boundary(lambda d: probe("delay", command_delay_s=d), 0.0,
                                delay_limit_s, delay_tolerance_s)
        fd = frequency_domain_margins(v, bf, lin, axis, window_s) if axis != "roll" else {}
        out.append(AxisMargins(axis, up, down, delay, first_failure, fd))
    return TimeDomainMargins(vehicle=v.name, bending_filter=bf.name,
                             window_s=None if window_s is None else tuple(window_s),
                             axes=tuple(out), nominal_status=nominal.status,
                             flights=count[0], wall_time_s=time.perf_counter() - start)
