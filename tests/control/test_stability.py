"""The one stability decision (flexlv.control.stability, issue 28): a root is judged by its
growth rate with a tolerance derived from the flight's time scale, and every linear verdict
(analyze, the linear robustness, the screen, the coupling study) takes it."""

from __future__ import annotations

import math
from pathlib import Path

import control
import numpy as np
import pytest

from flexlv.control.batched_loops import closed_loop_eigenvalues
from flexlv.control.loops import flight_loop_elements, vehicle_pitch_controller
from flexlv.control.margins import loop_margins
from flexlv.control.stability import (
    NEUTRAL_GROWTH_RATE_PER_S,
    classify_roots,
    frozen_time_stability,
    growth_rates,
    neutral_kind,
)

DT = 0.01  # Falcon 9's flight-computer period [s]


def test_the_tolerance_is_two_percent_over_a_first_stage_flight() -> None:
    # ln(1.02) / 200 s: a neutral root grows its mode by at most 2 % over 200 s
    assert NEUTRAL_GROWTH_RATE_PER_S == pytest.approx(math.log(1.02) / 200.0, rel=1e-12)
    assert math.exp(NEUTRAL_GROWTH_RATE_PER_S * 200.0) == pytest.approx(1.02, rel=1e-12)


@pytest.mark.parametrize("modulus", [1.0 - 8.5e-9, 1.0, 1.0 + 5e-9, 1.0 - 9e-7, 1.0 + 9e-7])
def test_a_root_on_the_unit_circle_to_rounding_is_neutral(modulus: float) -> None:
    # the Atlas-class drift root of the issue: |z| - 1 = -8.5e-9 at 100 Hz; and either side
    # of 1 by less than the tolerance (9.9e-7 in |z| at 100 Hz)
    v = classify_roots(np.array([modulus, 0.5 + 0.1j]), DT)
    assert v.status == "neutral" and v.stable
    assert v.neutral_roots == (complex(modulus),) and v.unstable_roots == ()
    assert neutral_kind(v.neutral_roots[0], DT) == "drift or integrator"


def test_slow_bending_growth_is_unstable_and_a_decaying_root_stable() -> None:
    # the slowest real instability of the issue: 0.02 1/s, a bending mode at 15.6 rad/s
    z = np.exp((0.02 + 15.6j) * DT)
    v = classify_roots(np.array([z, np.conj(z), 0.9]), DT)
    assert v.status == "unstable" and not v.stable
    assert v.max_growth_rate_per_s == pytest.approx(0.02, rel=1e-9)
    assert classify_roots(np.array([np.exp((-0.02 + 15.6j) * DT)]), DT).status == "stable"


def test_continuous_roots_by_their_real_part() -> None:
    assert classify_roots(np.array([-1e-6, -3.0 + 2.0j])).status == "neutral"
    assert classify_roots(np.array([0.3618])).status == "unstable"  # the paper's rigid pole
    assert classify_roots(np.array([-0.4557, -2.0])).status == "stable"
    np.testing.assert_allclose(growth_rates(np.array([np.exp(0.1 * DT)]), DT), 0.1)
    kind = neutral_kind(complex(0.0, 2.0 * math.pi * 1.5))
    assert kind == "neutral oscillation at 1.5 Hz"
    # an undamped oscillation is no drift: a loop exactly at its gain margin is unstable
    v = classify_roots(np.array([complex(1e-12, 1.414), complex(1e-12, -1.414), -3.0]))
    assert v.status == "unstable" and v.neutral_roots == ()


def test_a_loop_with_a_neutral_drift_is_stable_in_the_margins() -> None:
    # L = k / (s (s + 1)) with an extra uncontrolled drift state (a pole at s = 0 the loop
    # does not see): closed-loop poles -0.5 +- j... and 0; before, any pole not strictly
    # left of -1e-8 |p| made the loop unstable
    plant = control.ss([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.0]],
                       [[0.0], [1.0], [0.0]], [[1.0, 0.0, 0.0]], [[0.0]])
    m = loop_margins(plant)
    assert m.closed_loop_stable
    assert len(m.neutral_poles) == 1 and abs(m.neutral_poles[0]) < 1e-12
    # the same with a slowly unstable drift (0.01 1/s): unstable
    unstable = control.ss([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 0.01]],
                          [[0.0], [1.0], [0.0]], [[1.0, 0.0, 0.0]], [[0.0]])
    assert not loop_margins(unstable).closed_loop_stable


def test_frozen_time_record_lists_neutral_and_unstable_times() -> None:
    roots = np.array([[0.5, 1.0 - 1e-9], [0.5, 1.0 + 0.02 * DT], [0.5, 0.9]])
    rec = frozen_time_stability(np.array([10.0, 20.0, 30.0]), roots, DT)
    assert rec["unstable_times_s"] == [20.0] and rec["neutral_times_s"] == [10.0]
    assert rec["neutral"][0]["kind"] == "drift or integrator"
    assert rec["max_growth_rate_per_s"] == pytest.approx(math.log(1.0 + 0.02 * DT) / DT)


DATA = Path(__file__).resolve().parents[1] / "data"
#: Every test vehicle, unfiltered (unstable bending near lift-off, neutral drift roots
#: near burnout where there are any): the bundled two and the three of tests/data.
VEHICLES = {"falcon9": "falcon9", "titan2": "titan2", "heavy": str(DATA / "heavy_1hz.toml"),
            "small": str(DATA / "small_launcher.toml")}


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", list(VEHICLES))
def test_analyze_and_the_batched_eigenvalues_agree_at_every_time(vehicle) -> None:
    """analyze (python-control's closed loop, loop_margins) and the linear robustness /
    screen (the batched closed-loop matrices) give the same verdict, unstable or neutral,
    at every time in both channels on every test vehicle (one stability decision, issue 28:
    Falcon 9 and the small launcher with neutral drift roots near burnout)."""
    import flexlv

    name = "none"
    v = flexlv.prepare_vehicle(VEHICLES[vehicle])
    lin = flexlv.linearize_trajectory(v)
    loops = flexlv.analyze(v, name, linearization=lin, actuator_loops=False,
                           axes=("pitch", "yaw"))
    bf = v.filter(name)
    el = flight_loop_elements(v.file)
    times = np.asarray(lin.times, float)
    gains = np.array([[c.k_att, c.k_int, c.k_rate] for c in
                      (vehicle_pitch_controller(v.file, bf, float(t)) for t in times)])
    for axis, models in (("pitch", lin.pitch), ("yaw", lin.yaw)):
        rec = frozen_time_stability(times, closed_loop_eigenvalues(models, bf, el, gains)[0],
                                    el.sample_time_s)
        along = (loops if axis == "pitch" else loops.axes[axis]).along_trajectory
        unstable = [p.t_s for p in along if not p.closed_loop_stable]
        neutral = [p.t_s for p in along if p.neutral_poles]
        assert unstable == rec["unstable_times_s"], (vehicle, axis)
        assert neutral == rec["neutral_times_s"], (vehicle, axis)
        if vehicle in ("falcon9", "small") and axis == "yaw":
            # drift roots within the tolerance near burnout: listed, not unstable
            assert neutral and min(neutral) > 100.0, (vehicle, neutral)
        assert unstable and min(unstable) < 5.0, (vehicle, axis)  # unfiltered bending
