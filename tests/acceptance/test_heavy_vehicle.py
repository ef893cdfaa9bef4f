"""The heavy test vehicle (tests/data/heavy_1hz.toml): a Saturn-V-class first stage with its
first bending mode near 1 Hz and a 25-Hz flight computer, the vehicle of the acceptance tests
of issues 11 and 12. The file validates, its modal analysis puts the first
bending mode in 0.9-1.3 Hz, and its rigid flight ends ok at burnout with a speed between the
rocket equation's floor and ceiling (its burnout state recorded: regression)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cli_helpers import run_in_process
from flexlv.flight.simulate import SimulationOptions, simulate

HEAVY = Path(__file__).resolve().parents[1] / "data" / "heavy_1hz.toml"


def test_check_accepts_the_heavy_vehicle() -> None:
    code, out, err = run_in_process("check", "--vehicle", str(HEAVY))
    assert code == 0, (out, err)
    assert "heavy_1hz" in out


def test_first_bending_mode_near_1_hz(tmp_path: Path) -> None:
    code, out, err = run_in_process("modes", "--vehicle", str(HEAVY), "--out", str(tmp_path))
    assert code == 0, (out, err)
    modes = json.loads((tmp_path / "modes.json").read_text())["modes"]
    freqs = sorted(m["frequency_hz"] for m in modes)
    assert len(freqs) == 4  # 2 modes per plane, y and z
    assert 0.9 <= freqs[0] <= 1.3, freqs
    assert freqs[0] == pytest.approx(freqs[1], rel=1e-6)  # the same first mode in y and z
    assert freqs[2] > 1.5 * freqs[0], freqs


@pytest.fixture(scope="module")
def rigid_flight():
    return simulate(HEAVY, SimulationOptions(rigid=True))


def test_rigid_flight_is_ok(rigid_flight) -> None:
    r = rigid_flight
    assert r.status == "ok", r.cause
    assert r.t_end == pytest.approx(150.0)  # the file's burn_time_s: it flies to burnout
    s = r.summary()
    # the rocket equation's ceiling: the file's 2,900 t -> 823 t at 13,850 kg/s for 150 s,
    # on 5 x 7,957.25 kN vacuum thrust (no gravity, no drag, vacuum all the way), plus at
    # most the Earth's equatorial rotation, 465 m/s; and its floor with sea-level thrust
    # (34,500 kN [W-SV]) less a vertical flight's whole gravity loss g0 t_b and the rotation
    # (drag is not bounded; it has ~500 m/s of slack)
    c_vac, c_sl = 5 * 7957.25e3 / 13850.0, 34500e3 / 13850.0
    ratio = math.log(2900e3 / 823e3)
    assert s["final_speed_mps"] < c_vac * ratio + 465.0
    assert s["final_speed_mps"] > c_sl * ratio - 9.80665 * 150.0 - 465.0


@pytest.mark.regression
def test_rigid_flight_recorded_burnout_state(rigid_flight) -> None:
    # recorded from flexlv's own output at HEAD e1310a2 (no earlier commit holds them): burnout
    # altitude 71,430 m, speed 2,193.5 m/s, max pitch error 1.458 deg; catches drift only
    s = rigid_flight.summary()
    assert s["final_altitude_m"] == pytest.approx(71430.3, rel=1e-3)
    assert s["final_speed_mps"] == pytest.approx(2193.46, rel=1e-3)
    assert s["max_abs_attitude_error_deg"]["pitch"] == pytest.approx(1.458, rel=1e-2)
