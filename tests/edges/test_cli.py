"""The ``flexlv`` command line: bad input gives one clear message and exit status 2.

A few cases go through the installed entry point in a subprocess (what a user runs); the
property test calls ``flexlv.cli.main.main`` in-process on mutated vehicle files.
"""

from __future__ import annotations

import copy
import json
import math
import tempfile
from pathlib import Path

import pytest
from hypothesis import given, settings

from cli_helpers import assert_clear_error, run_cli, run_in_process
from vehicle_mutations import BASE, must_be_refused, mutate, mutations, write_toml


@pytest.fixture
def bad_file(tmp_path: Path) -> Path:
    """A vehicle file with a CG behind the tail."""
    data = copy.deepcopy(BASE)
    data["mass_properties"]["cg_from_nose_mm"][1] = 80000.0
    return write_toml(data, tmp_path, "bad_vehicle.toml")


# --------------------------------------------------------------------------------------------
# Through the installed entry point
# --------------------------------------------------------------------------------------------


def test_check_bad_file(bad_file: Path) -> None:
    proc = run_cli("check", "--vehicle", str(bad_file))
    assert_clear_error(proc, str(bad_file), "field 'mass_properties.cg_from_nose_mm'")


def test_simulate_bad_file(bad_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = run_cli("simulate", "--vehicle", str(bad_file), "--out", str(out))
    assert_clear_error(proc, str(bad_file), "mass_properties.cg_from_nose_mm")
    assert not out.exists()  # refused before anything is written


def test_nonexistent_vehicle(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_vehicle.toml"
    proc = run_cli("check", "--vehicle", str(missing))
    assert_clear_error(proc, str(missing), "no such vehicle file")


def test_negative_t_final(tmp_path: Path) -> None:
    proc = run_cli("simulate", "--rigid", "--t-final", "-5", "--out", str(tmp_path / "o"))
    assert_clear_error(proc, "--t-final")


def test_unwritable_out(tmp_path: Path) -> None:
    regular = tmp_path / "a_file"
    regular.write_text("not a folder\n")
    out = regular / "results"
    proc = run_cli("simulate", "--rigid", "--t-final", "1", "--out", str(out))
    assert_clear_error(proc, "--out", str(out))


def test_markup_in_path_and_name_is_printed_verbatim(tmp_path: Path) -> None:
    """User text ([/b], $...$) is neither rich markup nor mathtext: no crash, shown as is."""
    folder = tmp_path / "odd[/b]dir[red]"
    folder.mkdir(parents=True)
    data = copy.deepcopy(BASE)
    data["geometry"]["length_mm"] = data["geometry"].pop("length_m")
    bad = write_toml(data, folder, "v[bold].toml")
    assert_clear_error(run_cli("check", "--vehicle", str(bad)), str(bad),
                       "field 'geometry.length_mm'", "unknown field")

    data = copy.deepcopy(BASE)
    data["vehicle"]["name"] = "f9 [/b] $\\frac{a$"
    good = write_toml(data, folder, "named.toml")
    code, out, err = run_in_process("check", "--vehicle", str(good))
    assert code == 0, err
    assert "f9 [/b] $\\frac{a$" in out and str(good) in out
    proc = run_cli("simulate", "--rigid", "--t-final", "0.5", "--vehicle", str(good),
                   "--out", str(folder / "out"))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert (folder / "out" / "euler_angles.png").stat().st_size > 1000


def test_help() -> None:
    proc = run_cli("--help")
    assert proc.returncode == 0, proc.stderr
    for word in ("simulate", "check", "vehicles"):
        assert word in proc.stdout
    proc = run_cli("simulate", "--help")
    assert proc.returncode == 0, proc.stderr
    for option in ("--out", "--vehicle", "--rigid", "--wind-knots", "--t-final", "--substeps",
                   "--integrator", "[knots]", "[s]"):
        assert option in proc.stdout, option


def test_simulate_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = run_cli("simulate", "--rigid", "--t-final", "20", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "status ok" in proc.stdout

    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    for column in ("time_s", "altitude_m", "pitch_deg", "roll_deg", "yaw_deg", "speed_mps",
                   "qbar_pa", "mass_kg"):
        assert column in header, column
    rows = (out / "timeseries.csv").read_text().splitlines()[1:]
    assert len(rows) > 100
    assert math.isclose(float(rows[-1].split(",")[header.index("time_s")]), 20.0, abs_tol=0.02)

    summary = json.loads((out / "summary.json").read_text())
    for key in ("status", "t_final_s", "final_euler_deg", "max_abs_attitude_error_deg",
                "final_altitude_m", "final_speed_mps", "max_qbar_pa", "max_gimbal_deg",
                "wall_time_s"):
        assert key in summary, key
    assert summary["status"] == "ok"
    assert math.isclose(summary["t_final_s"], 20.0, abs_tol=0.02)
    for key in ("final_euler_deg", "max_abs_attitude_error_deg"):
        assert set(summary[key]) >= {"roll", "pitch", "yaw"}
        assert all(math.isfinite(v) for v in summary[key].values())
    assert summary["final_altitude_m"] > 100.0
    assert summary["final_speed_mps"] > 10.0
    # the summary's maxima are the time series' maxima (the CSV's printed precision, 1e-6):
    # the largest gimbal angle over the nine engines' mu and eta, and the dynamic pressure
    import pandas as pd

    ts = pd.read_csv(out / "timeseries.csv")
    gimbal_cols = [c for c in ts.columns if c[:2] in ("mu", "et") and c[-4:] == "_deg"
                   and "cmd" not in c]
    assert len(gimbal_cols) == 18
    assert summary["max_gimbal_deg"] == pytest.approx(ts[gimbal_cols].abs().max().max(),
                                                      rel=1e-6)
    assert summary["max_qbar_pa"] == pytest.approx(ts["qbar_pa"].max(), rel=1e-6)
    assert summary["final_altitude_m"] == pytest.approx(ts["altitude_m"].iloc[-1], rel=1e-6)
    # the wind (10 kt) and the pitch-over make the loop work; the servo limit bounds it
    assert 0.0 < summary["max_gimbal_deg"] <= 6.0

    for png in ("euler_angles.png", "controller_commands.png"):
        data = (out / png).read_bytes()
        assert data.startswith(b"\x89PNG\r\n\x1a\n"), png
        assert len(data) > 5000, png


# --------------------------------------------------------------------------------------------
# In-process
# --------------------------------------------------------------------------------------------


def test_in_process_check_and_vehicles() -> None:
    code, out, err = run_in_process("check")
    assert code == 0, err
    assert "falcon9" in out and "9 engines" in out
    code, out, err = run_in_process("vehicles")
    assert code == 0, err
    assert "falcon9" in out


def test_simulate_integrator_option(tmp_path: Path) -> None:
    # the plant integrator at the command line: classical RK4 at its own 5-ms step, the
    # default (modes on their exact flow) at 10 ms; an unknown name is refused by option
    runs = {}
    for name in ("rk4", "exponential"):
        code, out, err = run_in_process("simulate", "--t-final", "2", "--integrator", name,
                                        "--json", "--out", str(tmp_path / name))
        assert code == 0, err
        runs[name] = json.loads(out)
    assert runs["rk4"]["plant_step_s"] == pytest.approx(0.005)
    assert runs["exponential"]["plant_step_s"] == pytest.approx(0.01)
    code, out, err = run_in_process("simulate", "--integrator", "euler", "--out",
                                    str(tmp_path / "bad"))
    assert code == 2 and "--integrator euler" in err and "Traceback" not in out + err


def test_in_process_bad_option_is_a_usage_error() -> None:
    code, out, err = run_in_process("simulate", "--out", "x", "--substeps", "0")
    assert code == 2
    assert "Traceback" not in out + err
    code, out, err = run_in_process("no-such-command")
    assert code == 2


# Brackets in the folder name exercise the escaping of user text in the messages.
_CLI_TMP = Path(tempfile.mkdtemp(prefix="flexlv_cli_[bold]_")) / "x[/b]y"
_CLI_TMP.mkdir(parents=True)


@settings(max_examples=40, deadline=None)
@given(mutations)
def test_check_on_mutated_files(mutation: tuple) -> None:
    place, kind, choice = mutation
    path = write_toml(mutate(BASE, place, kind, choice), _CLI_TMP, "mutated.toml")
    code, out, err = run_in_process("check", "--vehicle", str(path))
    assert code in (0, 2), (code, out, err)
    if must_be_refused(place, kind):  # a value known to be invalid must not pass
        assert code == 2, (place, kind, out)
    assert "Traceback" not in out + err
    if code == 2:
        message = err.strip()
        assert message.startswith("error:") and "\n" not in message, message
        assert str(path) in message, message
        assert "field '" in message, message
    else:
        assert "ok" in out


def test_linearize_writes_the_design_point_record(tmp_path: Path) -> None:
    # issue (linearisation) point 5: design_point.json keys, complex numbers as [re, im]
    code, out, err = run_in_process("linearize", "--times", "60,71,80", "--out", str(tmp_path))
    assert code == 0, err
    dp = json.loads((tmp_path / "design_point.json").read_text())
    for key in ("t_s", "mach", "input_unit", "output_unit", "rigid", "flexible"):
        assert key in dp, key
    assert dp["t_s"] == 71.0
    for tf in (dp["rigid"], dp["flexible"]):
        for key in ("num", "den", "poles", "zeros", "gain"):
            assert key in tf, key
        assert all(len(p) == 2 for p in tf["poles"] + tf["zeros"])
    record = json.loads((tmp_path / "linear_models.json").read_text())
    models = record["models"]
    assert [m["t_s"] for m in models] == [60.0, 71.0, 80.0]
    # the channels' signals and contents, the same models the .mat export writes (Falcon 9:
    # two bending modes per plane, no slosh, no tail-wags-dog)
    pitch = record["channels"]["pitch"]
    assert pitch["states"][:2] == ["w_mps", "q_radps"] and "xi2" in pitch["states"]
    assert pitch["includes"][1].startswith("bending modes") and len(pitch["includes"]) == 2
    assert "m_alpha" in models[0]["pitch_coefficients"] and "l_p" in models[0]["roll_coefficients"]
    for png in ("bode_rigid_vs_flexible.png", "poles_along_trajectory.png",
                "coefficients_along_trajectory.png"):
        assert (tmp_path / png).read_bytes().startswith(b"\x89PNG")


# regression: 42.6 deg / 8.92 dB recorded from flexlv's margins.json (e80b4f1)
@pytest.mark.regression
def test_analyze_writes_margins(tmp_path: Path) -> None:
    # issue (control design) point 5: margins.json keys
    code, out, err = run_in_process("analyze", "--filter", "notch", "--no-flights", "--out",
                                    str(tmp_path))
    assert code == 0, err
    m = json.loads((tmp_path / "margins.json").read_text())
    for key in ("filter", "design_point_t_s", "rigid_closed_loop_stable",
                "flexible_closed_loop_stable", "gain_margins_db", "phase_margin_deg",
                "phase_crossover_rad_s", "bending_peaks_db", "along_trajectory"):
        assert key in m, key
    assert m["filter"]["name"] == "notch" and m["filter"]["num"] and m["filter"]["den"]
    assert m["flexible_closed_loop_stable"] is True
    assert all({"db", "rad_s"} <= set(g) for g in m["gain_margins_db"])
    assert len(m["bending_peaks_db"]) == 2  # two pitch-plane modes
    assert {"t_s", "closed_loop_stable", "worst_gain_margin_db", "phase_margin_deg"} <= set(
        m["along_trajectory"][0])
    for png in ("step_comparison.png", "loop_bode_comparison.png", "nichols.png",
                "margins_along_trajectory.png"):
        assert (tmp_path / png).read_bytes().startswith(b"\x89PNG")
    assert "notch:\n  pitch flight loop: stable" in out and "paper's convention: stable" in out
    # issue 17: the three channels, each engine's loop and the margin conventions
    assert "  yaw flight loop: stable" in out and "  roll flight loop: stable" in out
    assert "margins: gain increase / reduction [dB, positive]" in out
    assert "loop broken at each of 18 gimbal commands: stable" in out
    assert {"pitch", "yaw", "roll", "actuator_loops", "conventions"} <= set(m)
    assert m["pitch"]["gain_increase_margin_db"] > 0 and m["roll"]["filter"]["name"] == "none"
    # the paper's convention beside the flight loop keeps the paper's notch margins; the
    # top level is the loop as it flies: a different, smaller phase margin
    paper = m["paper_convention"]
    assert paper["phase_margin_deg"] == pytest.approx(42.6, abs=0.1)
    assert min(g["db"] for g in paper["gain_margins_db"] if g["db"] > 0) == pytest.approx(
        8.92, abs=0.02)
    assert m["convention"] == "flight" and m["phase_margin_deg"] < paper["phase_margin_deg"]


def test_bad_filter_name_is_a_clear_error(tmp_path: Path) -> None:
    assert_clear_error(run_cli("analyze", "--filter", "chebyshev", "--out", str(tmp_path)),
                       "--filter", "elliptic")
    # a comparison filter is named by its own option, before any linearisation
    assert_clear_error(run_cli("analyze", "--filter", "notch", "--compare", "chebyshev",
                               "--out", str(tmp_path / "compare")), "--compare chebyshev",
                       "elliptic")


def test_every_command_has_a_help_that_explains_its_options() -> None:
    # issue (reproduce) "Done when": every CLI command has a --help explaining its options;
    # each option declared with a help text, and the help page lists it
    import typer.main

    from flexlv.cli.main import app

    group = typer.main.get_command(app)
    assert set(group.commands) >= {"simulate", "modes", "linearize", "analyze", "montecarlo",
                                   "robustness", "reproduce", "check", "vehicles"}
    for name, command in group.commands.items():
        assert command.help, name
        for param in command.params:
            if param.param_type_name == "option" and param.name != "help":
                assert param.help, (name, param.name)
        code, out, err = run_in_process(name, "--help")
        assert code == 0, (name, err)
        for param in command.params:
            if param.param_type_name == "option":
                assert param.opts[0] in out, (name, param.opts[0])
