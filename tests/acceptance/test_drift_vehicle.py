"""Acceptance (issue 28, first "Done when"): a vehicle of our own with a neutral drift root
near burnout, judged alike by every verdict.

The vehicle: the Electron-class small launcher of tests/data/small_launcher.toml, written
for the issues from public figures (first bending mode 7.9 Hz at lift-off to 15.5 Hz at
5 % fuel: fuel-varying beam modes; the burn ends at about 160 km, in near vacuum; its own
Butterworth filter ``sl_lowpass`` and gains scheduled on M_delta). Near burnout, with no
aerodynamic restoring moment left, the yaw channel's lateral drift is a closed-loop root
on the unit circle to within flexlv's neutral tolerance (``ln(1.02) / 200 s``) from 117 s
to 162 s. Before the one stability decision (docs/decisions.md #71) such a root, rounded
a hair outside the circle, made the linear threshold +-0 % and analyze print UNSTABLE
with a DISAGREE flag (the Atlas V case of issue 28).

Measured (2026-12-23): nonlinear threshold +-47.8 % (first unstable level +-48.75 %: 16
corners + 8 random runs per level, seed 0), linear +-48.3 % (set at 29 s, pitch), screen
+-48.5 %: within 1 point of each other, inside the issue's 3.
"""

from __future__ import annotations

from pathlib import Path

import pytest

import flexlv
from flexlv.campaigns.campaign import run_campaign
from flexlv.campaigns.linear_robustness import linear_robustness_threshold
from flexlv.campaigns.screen import screen_threshold
from flexlv.campaigns.spec import CampaignSpec, paper_dispersions

SMALL = Path(__file__).resolve().parents[1] / "data" / "small_launcher.toml"
FILTER = "sl_lowpass"
# regression: flexlv's nonlinear bisection levels for this vehicle and filter (stable level,
# first unstable level; robustness_threshold(runs_per_level=8, tolerance=0.01), seed 0,
# recorded at 5b8f192 + this file)
NONLINEAR = (0.478125, 0.4875)


@pytest.fixture(scope="module")
def small():
    v = flexlv.prepare_vehicle(SMALL)
    return v, flexlv.linearize_trajectory(v)


def test_the_drift_root_is_neutral_listed_and_the_flight_agrees(small) -> None:
    v, lin = small
    loops = flexlv.analyze(v, FILTER, linearization=lin, actuator_loops=False,
                           axes=("pitch", "yaw"))
    for axis in ("pitch", "yaw"):
        la = loops if axis == "pitch" else loops.axes[axis]
        assert all(p.closed_loop_stable for p in la.along_trajectory), axis
    yaw = loops.axes["yaw"].along_trajectory
    neutral = [p.t_s for p in yaw if p.neutral_poles]
    assert neutral and min(neutral) > 100.0 and max(neutral) == lin.times[-1]
    kinds = {d["kind"] for p in yaw for d in p.to_dict()["neutral_poles"]}
    assert kinds == {"drift or integrator"}
    # the nominal flight is ok: the linear and nonlinear verdicts agree (no DISAGREE flag)
    flight = flexlv.simulate(v, flexlv.SimulationOptions(bending_filter=FILTER))
    assert flight.status == "ok", flight.cause


@pytest.mark.regression
def test_linear_screen_and_nonlinear_thresholds_within_three_points(small) -> None:
    """The linear and screen thresholds within 3 points of the nonlinear one, which is
    flown here on both sides (every run ok at its stable level, a run not ok one level
    up)."""
    v, lin = small
    linear = linear_robustness_threshold(v, FILTER, linearization=lin)
    assert linear.levels[0]["stable"]  # the nominal loop, drift root and all
    screen = screen_threshold(v, FILTER, linearization=lin)
    stable, unstable = NONLINEAR
    for level, all_ok in ((stable, True), (unstable, False)):
        spec = CampaignSpec(vehicle=v, bending_filter=FILTER, runs=16 + 8, seed=0,
                            dispersions=paper_dispersions(level))
        statuses = [r["status"] for r in run_campaign(spec, workers=2,
                                                       check_step=False).records]
        assert (set(statuses) == {"ok"}) == all_ok, (level, statuses)
    assert abs(linear.threshold_fraction - stable) <= 0.03, linear.threshold_fraction
    assert abs(screen["threshold_fraction"] - stable) <= 0.03, screen["threshold_fraction"]
