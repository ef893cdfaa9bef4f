"""The second bundled vehicle, ``titan2`` (Titan II GLV first-stage ascent, two thrust chambers).

Checks that the file validates and loads by name, that its nominal rigid and
elliptic-filtered flexible flights reach burnout (156 s) with small attitude errors, that its
beam modes are the ones its file documents (the first is a calibration target; both are
checked against an independent solver), that it has two engines, and that the trajectory
linearisation finds a design point. The burnout state is a marked regression: flexlv's
numbers, not published ones. The figures quoted in ``titan2.toml`` are the ones measured
here (tools/titan2_tables.py derives the file's numbers).
"""

from __future__ import annotations

import numpy as np
import pytest

from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.linear.linearize import linearize_trajectory
from flexlv.model.build import vehicle_modes
from flexlv.model.prepared import prepare_vehicle
from flexlv.model.structure import mass_distribution
from flexlv.model.vehicle import bundled_vehicles, load_vehicle, resolve_vehicle_path

NAME = "titan2"
BURN_S = 156.0  # [fuel_schedule] burn_time_s (Wikipedia "Titan II GLV": 156 s)
# Measured nominal maxima (after the first 10 s) with the scheduled gains: pitch 0.53 deg,
# yaw 0.04 deg, roll < 0.001 deg. The bound is the "about 1 deg" of the vehicle's brief with
# headroom.
MAX_PITCH_YAW_ERROR_DEG = 1.2
MAX_ROLL_ERROR_DEG = 0.05


@pytest.fixture(scope="module")
def vf():
    return load_vehicle(NAME)


def test_bundled_and_valid(vf) -> None:
    assert NAME in bundled_vehicles()
    assert resolve_vehicle_path(NAME).name == "titan2.toml"
    assert vf.vehicle.name == NAME
    assert vf.geometry.length_m == pytest.approx(33.22)   # 109 ft
    assert vf.geometry.diameter_m == pytest.approx(3.05)  # 10 ft
    assert max(vf.mass_properties.mass_kg) == pytest.approx(154221.4, rel=1e-6)  # 340,000 lb
    assert vf.fuel_schedule.burn_time_s == BURN_S


def test_two_engines(vf) -> None:
    engines = vf.propulsion.engines
    assert len(engines) == 2
    # the two LR87 chambers, symmetric about the axis on the body Y axis
    assert [e.radius_m for e in engines] == [engines[0].radius_m] * 2
    assert abs(engines[0].lambda_deg - engines[1].lambda_deg) == pytest.approx(180.0)
    # sea-level thrust of the pair: 430,000 lbf = 1,912.7 kN
    t_sl = 2 * (vf.propulsion.vacuum_thrust_kN - vf.propulsion.exit_area_m2 * 101.325)
    assert t_sl == pytest.approx(1912.7, rel=1e-3)
    fcp = prepare_vehicle(NAME).flight_computer("none")
    assert fcp.allocation.shape == (4, 3)


def test_mass_layout_matches_table(vf) -> None:
    """The [structure] layout is the distribution the mass table was computed from: flexlv's
    correction factor stays within 1 % at every node of the table."""
    for f in vf.mass_properties.fuel_fraction:
        lo, hi = mass_distribution(vf, f).correction_range
        assert 0.99 < lo <= hi < 1.01, (f, lo, hi)


@pytest.mark.calibration
def test_first_mode_is_the_calibration_target(vf) -> None:
    """Calibration check: the uniform EI was fitted (tools/titan2_tables.py --calibrate)
    so that the first bending mode at 50 % fuel is 4.5 Hz (an assumption, the file's
    [structure] comment); EI is kept to 7 digits, so 1e-6. Damping: copied from the file."""
    modes = vehicle_modes(vf, str(resolve_vehicle_path(NAME)))
    assert modes.n_modes == 4                       # 2 per plane
    assert sorted(modes.planes) == ["y", "y", "z", "z"]
    f_hz = np.sort(modes.omega[0]) / (2 * np.pi)
    np.testing.assert_allclose(f_hz[:2], [4.5, 4.5], rtol=1e-6)
    np.testing.assert_allclose(np.sort(modes.damping), [0.015] * 4)
    # first bending mode well above the elliptic filter's 10-rad/s passband
    assert f_hz[0] * 2 * np.pi > 2.5 * 10.0


@pytest.mark.parametrize("fuel", [1.0, 0.5, 0.1, 0.0])
def test_modes_match_an_independent_solver(vf, fuel: float) -> None:
    """Independent check: the first two bending frequencies (the second, 12.2 Hz at 50 %,
    was not fitted: it follows from the mass layout) at the reference and at unfitted fuel
    fractions against the Rayleigh-Ritz solver of tests/beam_oracles.py, on the beam built
    in the test from titan2.toml's raw fields (segments, the tanks' aft fill, the LR87 point
    mass, the stiffness table, the correction to the mass table), not from flexlv's layout.

    Titan's layout breaks (3.45, 5.79, 31.4 m, ...) do not fall on the nodes of its
    140-element mesh (h = 0.237 m): a beam on that mesh holds each element's average
    density and the LR87 at its nearest node, 0.078 m forward. The oracle solves that
    sampled beam (``mesh_elements``), built from the raw fields by the test's own averaging;
    the gap to flexlv is then the FE's O(h^2) sampling of the smooth coefficients and the
    correction factor inside an element, (h / L)^2 = 5.1e-5 with an O(1) constant
    (measured at most 3.2e-5, mode 2 at 0 % fuel; as for Falcon 9, tests/model/
    test_structure.py, where the refinement shows the h^2): 5e-5. The mesh's sampling
    itself (up to 1.7e-3 in mode 2 at 0 % fuel, mostly the LR87's move) separates flexlv
    from the continuous beam of the file, and nothing else: flexlv must lie within that
    sampling effect (the oracle's own difference, sampled against continuous) plus the
    5e-5. The basis needs degree 60 for ten density steps (against 80 it moves the
    frequencies by at most 2e-6)."""
    from beam_oracles import ritz_modes, vehicle_beam
    from flexlv.model.structure import beam_modes

    path = resolve_vehicle_path(NAME)
    modes, _ = beam_modes(vf, fuel, n_elastic=2)
    sampled, _ = ritz_modes(vehicle_beam(path, fuel, vf.structure.n_elements), degree=60)
    continuous, _ = ritz_modes(vehicle_beam(path, fuel), degree=60)
    np.testing.assert_allclose(modes.omega[2:4], sampled[2:4], rtol=5e-5)
    sampling = np.abs(sampled[2:4] / continuous[2:4] - 1.0)
    assert np.all(np.abs(modes.omega[2:4] / continuous[2:4] - 1.0) <= sampling + 5e-5)
    if fuel == 0.5:
        assert sampled[3] / (2 * np.pi) == pytest.approx(12.2, abs=0.05)  # the file's 12.2 Hz


@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "flexible-elliptic"])
def test_nominal_flight_reaches_burnout(rigid: bool) -> None:
    res = simulate(NAME, SimulationOptions(rigid=rigid, bending_filter="elliptic"))
    s = res.summary()
    assert res.status == "ok", res.cause
    assert s["t_final_s"] == pytest.approx(BURN_S)
    assert s["n_modes"] == (0 if rigid else 4)
    err = s["max_abs_attitude_error_deg"]
    assert err["pitch"] < MAX_PITCH_YAW_ERROR_DEG
    assert err["yaw"] < MAX_PITCH_YAW_ERROR_DEG
    assert err["roll"] < MAX_ROLL_ERROR_DEG
    # it follows the programme (90 -> 30 deg) and heads along the 72-deg azimuth
    assert s["final_euler_deg"]["pitch"] == pytest.approx(30.0, abs=MAX_PITCH_YAW_ERROR_DEG)
    assert s["final_euler_deg"]["yaw"] == pytest.approx(72.0, abs=MAX_PITCH_YAW_ERROR_DEG)


# flexlv's burnout state of the nominal flight (elliptic filter), as measured when recorded:
# rigid 83.680 km, 2610.2 m/s, max q 30.995 kPa; flexible 83.674 km, 2610.2 m/s, 30.997 kPa
BURNOUT = {"rigid": (83680.0, 2610.2, 30995.0), "flexible-elliptic": (83674.0, 2610.2, 30997.0)}


@pytest.mark.regression
@pytest.mark.parametrize("rigid", [True, False], ids=["rigid", "flexible-elliptic"])
def test_burnout_state_regression(rigid: bool) -> None:
    """Regression, not a comparison with the real vehicle: the altitude, speed and peak
    dynamic pressure at burnout flexlv computes for titan2, recorded. They are not checked
    against published Gemini-Titan staging conditions: the figures this file's sources
    give (Wikipedia, the Gemini press kits' fact sheets) do not include a BECO state we
    are sure of, and flexlv's guidance is a linear pitch programme, not Titan's. The band,
    1e-3, is far above platform round-off and below any change of the trajectory's
    physics (the flexible flight differs from the rigid one by 7e-5)."""
    s = simulate(NAME, SimulationOptions(rigid=rigid, bending_filter="elliptic")).summary()
    alt, speed, qbar = BURNOUT["rigid" if rigid else "flexible-elliptic"]
    assert s["final_altitude_m"] == pytest.approx(alt, rel=1e-3)
    assert s["final_speed_mps"] == pytest.approx(speed, rel=1e-3)
    assert s["max_qbar_pa"] == pytest.approx(qbar, rel=1e-3)


def test_linearisation_gives_a_design_point() -> None:
    lin = linearize_trajectory(NAME, times=np.arange(10, 150, 10.0))
    dp = lin.design_point()
    # the most unstable rigid pitch dynamics are near max q (measured 1.27 1/s at 65-70 s)
    assert 50.0 <= dp["t_s"] <= 90.0
    assert 0.8 < dp["mach"] < 2.0
    up = max(p[0] for p in dp["rigid"]["poles"])
    assert 1.0 < up < 1.6
    # the flexible TF carries the pitch-plane bending poles, the beam's modes (4.5 and 12.2
    # Hz), shifted by their coupling with the rigid dynamics (measured < 1e-4): 1e-3
    w = sorted(np.hypot(re, im) for re, im in dp["flexible"]["poles"] if im > 1.0)
    modes = vehicle_modes(load_vehicle(NAME))
    np.testing.assert_allclose(w, np.sort(modes.omega[0])[[0, 2]], rtol=1e-3)
    # a positive delta_E gives a negative pitch moment: negative high-frequency gain
    assert dp["rigid"]["gain"] < 0.0 and dp["flexible"]["gain"] < 0.0
