"""The flight loop's margins against a loop assembled in this test (issue 30, item 2).

Only the frozen-time linear models (``flexlv.linearize_trajectory``: plant A, B, C, D from
gimbal angle to measured attitude and rate) and the filter sections the flight computer
runs (``vehicle.flight_computer(filter).filter_sos``, what flies) come from flexlv; the
loop is assembled in tests/flight_loop_oracle.py, which imports nothing of flexlv, from
the vehicle file (read with tomllib) and the textbook (servo, exact zero-order hold, the
law with its trapezoidal integral, the loop broken at the command; its docstring), and its
margins come from a dense grid on the unit circle polished by brentq.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest

import flexlv
from flexlv.control.loop_analysis import analyze
from flexlv.control.requirements import LoopSet, Requirements
from flexlv.model.prepared import prepare_vehicle
from flexlv.model.vehicle import resolve_vehicle_path
from flight_loop_oracle import FlightLoop, readable

# (vehicle, filter, linearisation times [s]): lift-off region, max q / design point, late
# burn; titan2's 100 s lies between two nodes of its gain schedule (90 and 110 s)
CASES = [("falcon9", "elliptic", (30.0, 71.0, 120.0)),
         ("falcon9", "notch", (30.0, 71.0, 120.0)),
         ("titan2", "elliptic", (20.0, 60.0, 100.0))]
# Tolerances. margins.json (analyze): flexlv polishes every crossing on the exact
# response as the oracle does (to 1e-14 relative in frequency), so what separates the two
# is round-off: two ZOH computations (scipy's Pade expm against flexlv's scaled Taylor
# series, both ~1e-13 relative) and two response evaluations; observed 1e-9 dB / deg.
# 1e-6 leaves three orders for another platform's round-off (issue 30 asks 0.05 dB /
# 0.1 deg). LoopSet.loop_figures (the requirement table's fast path) interpolates L
# linearly between the points of its own log grid (1500 points, spacing d = 6.4e-3 in
# ln w; the bending bands, where it is denser, hold no rigid crossing): the error in ln L
# is at most d^2 / 8 max |d^2 ln L / d(ln w)^2|, and each first-order factor of L
# contributes at most 1/2 to that curvature, about a dozen of them (servo, plant, law,
# filter): 3e-5, i.e. 2.6e-4 dB and 1.7e-3 deg (observed 1.9e-4 dB, 2.7e-4 deg);
# tolerances about twice that.
MARGIN_TOL = 1e-6
FAST_TOL_DB, FAST_TOL_DEG = 5e-4, 3e-3


def _toml(name: str) -> dict:
    return tomllib.loads(resolve_vehicle_path(name).read_text())


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[0]}-{c[1]}")
def case(request):
    name, filt, times = request.param
    vehicle = prepare_vehicle(name)
    lin = flexlv.linearize_trajectory(vehicle, np.array(times))
    record = analyze(vehicle, filt, linearization=lin, actuator_loops=False,
                     axes=("pitch",)).margins_record()
    fcp = vehicle.flight_computer(filt)
    doc = _toml(name)
    # the flight computer's channels are (roll, pitch, yaw): pitch is 1
    loops = [FlightLoop(m, doc, float(t), fcp.filter_sos[1])
             for m, t in zip(lin.pitch, lin.times, strict=True)]
    return name, filt, vehicle, lin, record, fcp, doc, loops


def test_law_gains_and_rate_are_the_flight_computers(case) -> None:
    """The gains the test reads from the file are the flight computer's (linear in its
    schedule's time), and so is its period: to round-off (1e-12)."""
    _, _, _, lin, _, fcp, doc, loops = case
    assert fcp.dt == pytest.approx(loops[0].T, rel=1e-12)
    for t, loop in zip(lin.times, loops, strict=True):
        fc = [float(np.interp(t, fcp.gain_times, table[:, 1]))
              for table in (fcp.k_att, fcp.k_int, fcp.k_rate)]
        assert (loop.k_att, loop.k_int, loop.k_rate) == pytest.approx(tuple(fc), rel=1e-12)


def test_flight_loop_margins_equal_margins_json(case) -> None:
    """Independent check of `flexlv analyze`'s margins.json: at every linearisation time
    the readable gain increase / reduction and phase margin of the flight loop, and their
    closed-loop verdict, equal the test's loop (module docstring) to MARGIN_TOL; at the
    design point every phase crossover margins.json lists is one of the test's, at the
    same frequency (1e-8 relative), except where the test's Nyquist-frequency crossover
    (z = -1) sits, which flexlv's grid, ending below pi / T, does not report."""
    name, filt, _, lin, record, _, _, loops = case
    along = {p["t_s"]: p for p in record["along_trajectory"]}
    for t, loop in zip(lin.times, loops, strict=True):
        gms, pms = loop.margins()
        mine = readable(gms, pms)
        ref = along[float(t)]
        for key, value in mine.items():
            assert value is not None and ref[key] is not None, (name, filt, t, key)
            assert value == pytest.approx(ref[key], abs=MARGIN_TOL), (name, filt, t, key)
        poles = loop.closed_loop_poles()
        assert ref["closed_loop_stable"] == bool(np.max(np.abs(poles)) < 1.0)
        if float(t) == lin.design_time:
            nyq = math.pi / loop.T
            inner = sorted(g for g in gms if g[1] < nyq)
            listed = sorted((g["db"], g["rad_s"]) for g in record["gain_margins_db"])
            assert len(listed) == len(inner), (inner, listed)
            for (a_db, a_w), (b_db, b_w) in zip(inner, listed, strict=True):
                assert a_db == pytest.approx(b_db, abs=MARGIN_TOL)
                assert a_w == pytest.approx(b_w, rel=1e-8)
            assert mine["gain_increase_margin_db"] == pytest.approx(
                record["gain_increase_margin_db"], abs=MARGIN_TOL)
            assert mine["phase_margin_abs_deg"] == pytest.approx(
                record["phase_margin_abs_deg"], abs=MARGIN_TOL)


def test_flight_loop_margins_mean_what_they_say(case) -> None:
    """The oracle checks itself on its own closed loop: stable at nominal gain (every pole
    decays at 5e-4 1/s at least, five times flexlv's neutral tolerance ln(1.02) / 200 s,
    so the verdict is no matter of round-off; the slowest, a real drift pole of the late
    burn, decays at 9.6e-4 1/s),
    and the loop gain raised by the increase margin plus 0.05 dB, or lowered by the
    reduction margin plus 0.05 dB, puts a pole outside the unit circle, while 0.05 dB
    less keeps every pole inside (a gain margin is where a closed-loop pole crosses the
    circle, at ``k L = -1``). 0.05 dB moves a crossing pole by ~1e-3 in |z| here."""
    _, _, _, _, _, _, _, loops = case
    for loop in loops:
        gms, pms = loop.margins()
        r = readable(gms, pms)
        z = np.abs(loop.closed_loop_poles())
        assert np.max(np.log(z[z > 0.0])) / loop.T < -5e-4
        for db in (r["gain_increase_margin_db"], -r["gain_reduction_margin_db"]):
            outward = math.copysign(0.05, db)
            assert np.max(np.abs(loop.closed_loop_poles(10 ** ((db - outward) / 20)))) < 1.0
            assert np.max(np.abs(loop.closed_loop_poles(10 ** ((db + outward) / 20)))) > 1.0


def test_requirement_tables_fast_figures_equal_the_oracle(case) -> None:
    """The requirement table's fast path (``LoopSet.loop_figures``: the loop's response on
    its own grid, the plant under the hold by eigen-decomposition) gives the same rigid
    margins, within FAST_TOL_DB / FAST_TOL_DEG (its linear interpolation, module
    constants). It judges the rigid body only: crossings within 0.8-1.25 of a bending
    frequency are the mode's, so the oracle's figures are taken without those (none of
    the readable ones lies there in these cases: checked)."""
    _, filt, vehicle, lin, _, _, _, loops = case
    loop_set = LoopSet(vehicle, lin, Requirements(qbar_fraction=0.0, channels=("pitch",)))
    figures = {t: f for t, ch, corner, f in loop_set.loop_figures(vehicle.filter(filt))
               if corner == -1}
    assert sorted(figures) == sorted(float(t) for t in lin.times)
    for t, loop, model in zip(lin.times, loops, lin.pitch, strict=True):
        bend = np.array([math.sqrt(-model.A[i + 1, i]) for i, s in enumerate(model.states)
                         if s.startswith("xi") and "_" not in s])

        def rigid(w: float, bend=bend) -> bool:
            return not np.any((w >= 0.8 * bend) & (w <= 1.25 * bend))

        gms, pms = loop.margins()
        mine = readable([g for g in gms if rigid(g[1])], [p for p in pms if rigid(p[1])])
        assert readable(gms, pms) == mine  # the readable figures are rigid-body ones
        fig = figures[float(t)]
        assert fig.gain_increase_db == pytest.approx(mine["gain_increase_margin_db"],
                                                     abs=FAST_TOL_DB)
        assert fig.gain_reduction_db == pytest.approx(mine["gain_reduction_margin_db"],
                                                      abs=FAST_TOL_DB)
        assert fig.phase_margin_deg == pytest.approx(mine["phase_margin_abs_deg"],
                                                     abs=FAST_TOL_DEG)
