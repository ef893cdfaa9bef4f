"""What slosh, tail-wags-dog and jet damping do to a vehicle's loop: :func:`coupling_study`.

For each coupling switched on alone and all together (:meth:`Vehicle.with_couplings`), the
pitch-loop margins at the design point and the loop's stability along the trajectory with
the vehicle's controller and filters (:func:`flexlv.control.loop_analysis.analyze`),
the nominal nonlinear flight, and the smallest slosh damping ratio that keeps the flight
loop stable at each time (bisection on the closed-loop eigenvalues). Pure: no file I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from flexlv.control.batched_loops import closed_loop_eigenvalues
from flexlv.control.loop_analysis import analyze
from flexlv.control.loops import (
    closed_loop,
    flight_loop_elements,
    pitch_gain_table,
    vehicle_pitch_controller,
)
from flexlv.control.stability import classify_roots, frozen_time_stability
from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.linear.linearize import (
    linearize_point,
    linearize_trajectory,
    pitch_channel,
    with_modes_at_rest,
)
from flexlv.linear.slosh import slosh_analysis
from flexlv.model.prepared import as_vehicle
from flexlv.validation import checked_arguments

if TYPE_CHECKING:
    from pathlib import Path

    from flexlv.model.prepared import Vehicle
    from flexlv.model.vehicle import VehicleFile

#: The cases of the study: name -> with_couplings switches.
CASES: dict[str, dict] = {
    "paper (none)": {"slosh": False, "tail_wags_dog": False, "rotational_equation": "paper"},
    "slosh": {"slosh": True, "tail_wags_dog": False, "rotational_equation": "paper"},
    "tail-wags-dog": {"slosh": False, "tail_wags_dog": True, "rotational_equation": "paper"},
    "jet damping": {"slosh": False, "tail_wags_dog": False,
                    "rotational_equation": "variable_mass"},
    "all three": {"slosh": True, "tail_wags_dog": True, "rotational_equation": "variable_mass"},
}


@dataclass(frozen=True)
class CouplingStudy:
    """Margins, flights and the minimum slosh damping of a vehicle with its couplings.

    Attributes
    ----------
    vehicle : str
        Vehicle name.
    margins : tuple of dict
        Per case and filter: ``case``, ``filter``, ``design_point_t_s``, flight-loop
        ``stable``, ``upper_gain_margin_db``, ``phase_margin_deg``, ``phase_crossover_rad_s``,
        the same in the paper's convention (``paper_*``), ``unstable_times_s`` along the
        trajectory (flight loop).
    flights : tuple of dict
        Per case and filter: ``case``, ``filter``, ``status``, ``cause``, ``t_end_s``,
        ``max_slosh_m`` (largest slosh displacement, 0 without slosh).
    damping_times_s : ndarray
        Times of the minimum-damping curve [s].
    minimum_damping : dict
        Filter name -> ndarray of the smallest slosh damping ratio with a stable flight loop
        at each time (0: stable without damping; nan: unstable at ``max_damping``).
    max_damping : float
        Upper end of the search.
    slosh_frequency_hz : dict
        Tank name -> its slosh frequency at each time of the curve [Hz].
    """

    vehicle: str
    margins: tuple = field(repr=False)
    flights: tuple = field(repr=False)
    damping_times_s: np.ndarray = field(repr=False)
    minimum_damping: dict = field(repr=False)
    max_damping: float = 0.2
    slosh_frequency_hz: dict = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        """``couplings.json`` content."""
        return {"vehicle": self.vehicle, "margins": list(self.margins),
                "flights": list(self.flights),
                "minimum_slosh_damping": {
                    "t_s": self.damping_times_s.tolist(), "max_searched": self.max_damping,
                    "by_filter": {k: v.tolist() for k, v in self.minimum_damping.items()},
                    "slosh_frequency_hz": {k: list(v) for k, v in
                                           self.slosh_frequency_hz.items()}}}


def _flight_loop_stable(v, bf, t: float, x: np.ndarray, u: np.ndarray, zeta: float) -> bool:
    """Whether the pitch flight loop (servo, hold, digital law and filter) at ``t`` is
    stable with every slosh damping ratio set to ``zeta``."""
    p = v.params._replace(slosh_zeta=np.full(v.params.n_slosh, float(zeta)))
    fcp = v.flight_computer("none")
    planes = v.modes.planes if v.modes is not None else ()
    lm = linearize_point(p, fcp.allocation, t, x, u, actuator=False)
    ch = pitch_channel(lm, planes)
    cl = closed_loop(ch, vehicle_pitch_controller(v.file, bf, t), flight_loop_elements(v.file))
    return classify_roots(np.linalg.eigvals(cl.A), float(cl.dt or 0.0)).stable


def minimum_slosh_damping(vehicle, bending_filter, times: np.ndarray, *,
                          max_damping: float = 0.2, tolerance: float = 1e-4
                          ) -> np.ndarray:
    """The smallest slosh damping ratio (all tanks alike) for which the pitch flight loop is
    stable, at each time.

    Stability is judged on the eigenvalues of the closed flight loop
    (:func:`flexlv.control.loops.closed_loop` with the vehicle's servo and hold);
    the ratio is bisected to ``tolerance`` between 0 and ``max_damping`` (stability grows
    with damping: the slosh poles move left).

    Parameters
    ----------
    vehicle : Vehicle
        The vehicle with slosh coupled (``with_couplings(slosh=True)``).
    bending_filter : BendingFilter or str
        The loop's filter.
    times : ndarray
        Times [s].
    max_damping : float, optional
        Largest damping ratio searched [-] (default 0.2).
    tolerance : float, optional
        Bisection tolerance on the damping ratio [-] (default 1e-4).

    Returns
    -------
    ndarray
        0 where the loop is stable without slosh damping, nan where it is unstable even at
        ``max_damping``.
    """
    v = vehicle
    bf = v.filter(bending_filter)
    nominal = simulate(v, SimulationOptions(rigid=True, bending_filter=v.trim_filter))
    dt = float(nominal.times[1] - nominal.times[0])
    out = []
    for t in np.asarray(times, float):
        k = min(int(round(t / dt)), nominal.times.shape[0] - 1)
        x = with_modes_at_rest(nominal.states[k], v.params)
        u = nominal.commands[k]

        def stable(z: float, t=t, x=x, u=u) -> bool:
            return _flight_loop_stable(v, bf, float(t), x, u, z)

        if stable(0.0):
            out.append(0.0)
            continue
        if not stable(max_damping):
            out.append(float("nan"))
            continue
        lo, hi = 0.0, max_damping
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if stable(mid) else (mid, hi)
        out.append(hi)
    return np.asarray(out)


@checked_arguments
def coupling_study(vehicle: Vehicle | VehicleFile | str | Path,
                   filters: tuple[str, ...] = ("elliptic", "notch"),
                   damping_times: np.ndarray | None = None) -> CouplingStudy:
    """Margins with and without slosh, tail-wags-dog and jet damping, the flights, and the
    minimum slosh damping along the flight (the report's couplings section).

    Parameters
    ----------
    vehicle : Vehicle, VehicleFile, str or Path
        A vehicle that declares ``[[slosh.tanks]]`` and engine inertia (switched on or off:
        each case switches them itself).
    filters : tuple of str
        The vehicle's filters to analyse.
    damping_times : ndarray, optional
        Times of the minimum-damping curve; default every 10 s from 10 s to the burn end.
    """
    v0 = as_vehicle(vehicle)
    margins, flights = [], []
    for case, switches in CASES.items():
        v = v0.with_couplings(**switches)
        lin = linearize_trajectory(v)  # one set of models per case, for every filter
        times = np.asarray(lin.times, float)
        elements = flight_loop_elements(v.file)
        # the margins at the design point (the models there and at burnout only: their
        # margins along the flight are not reported here), the stability at every time
        # by the batched eigenvalues of the same flight loop and the one stability
        # decision (analyze's along-trajectory verdicts, at a fraction of the cost)
        at_design = lin.every(float(times[-1] - times[0]) + 1.0)
        for name in filters:
            a = analyze(v, name, axes=("pitch",), actuator_loops=False,  # pitch only
                        linearization=at_design)
            r = a.margins_record()
            bf = v.filter(name)
            roots = closed_loop_eigenvalues(lin.pitch, bf, elements,
                                            pitch_gain_table(v.file, bf, times))[0]
            along = frozen_time_stability(times, roots, float(elements.sample_time_s))
            pc = r["paper_convention"]
            margins.append({
                "case": case, "filter": name, "design_point_t_s": r["design_point_t_s"],
                "stable": r["flexible_closed_loop_stable"],
                "upper_gain_margin_db": r["upper_gain_margin_db"],
                "phase_margin_deg": r["phase_margin_deg"],
                "phase_crossover_rad_s": r["phase_crossover_rad_s"],
                "paper_stable": pc["flexible_closed_loop_stable"],
                "paper_upper_gain_margin_db": pc["upper_gain_margin_db"],
                "paper_phase_margin_deg": pc["phase_margin_deg"],
                "unstable_times_s": [float(t) for t in along["unstable_times_s"]]})
            f = simulate(v, SimulationOptions(bending_filter=name))
            ns = v.params.n_slosh
            slosh_max = float(np.max(np.abs(f.states[:, -4 * ns:-2 * ns]))) if ns else 0.0
            flights.append({"case": case, "filter": name, "status": f.status,
                            "cause": f.cause, "t_end_s": f.t_end, "max_slosh_m": slosh_max})
    vs = v0.with_couplings(slosh=True, tail_wags_dog=False, rotational_equation="paper")
    if damping_times is None:
        damping_times = np.arange(10.0, vs.params.burn_time - 1e-9, 10.0)
    damping_times = np.asarray(damping_times, float)
    mins = {name: minimum_slosh_damping(vs, name, damping_times) for name in filters}
    sa = slosh_analysis(vs)
    freq = {n: np.interp(damping_times, sa.times, sa.frequency_hz[:, k]).tolist()
            for k, n in enumerate(sa.names)}
    return CouplingStudy(vehicle=v0.name, margins=tuple(margins), flights=tuple(flights),
                         damping_times_s=damping_times, minimum_damping=mins,
                         slosh_frequency_hz=freq)
