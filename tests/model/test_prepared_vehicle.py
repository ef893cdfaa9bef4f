"""The prepared vehicle (issue 11): one value per job, filters designed on each vehicle's own
modes or declared in its file, modes addressed by label, ``check`` = what ``simulate`` builds.
"""

from __future__ import annotations

import dataclasses
import json
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from cli_helpers import run_in_process
from flexlv.campaigns.factors import Factor, apply_factors, mode_numbers
from flexlv.errors import VehicleFileError
from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.model.designed_filters import bundled_design_file
from flexlv.model.filters import elliptic_lowpass, notch_from_modes, paper_double_notch
from flexlv.model.prepared import as_vehicle, prepare_vehicle
from flexlv.model.vehicle import resolve_vehicle_path
from flexlv.paper import ELLIPTIC_EDGE_TO_FIRST_MODE

VEHICLES = resolve_vehicle_path("falcon9").parent
DOCS = Path(__file__).resolve().parents[2] / "docs"


def _falcon9_data() -> dict:
    return tomllib.loads(resolve_vehicle_path("falcon9").read_text())


def _write(tmp_path: Path, data: dict, name: str = "v.toml") -> Path:
    path = tmp_path / name
    path.write_text(tomli_w.dumps(data))
    return path


def test_falcon9_declares_the_papers_filters_exactly() -> None:
    # the paper's G_N and G_E (section Control Design), bit for bit: Falcon 9's numbers
    # (margins, flights, campaigns) are those of the paper's filters, not of a redesign
    v = prepare_vehicle("falcon9")
    assert v.filters["notch"] == paper_double_notch()
    assert v.filters["elliptic"] == elliptic_lowpass()
    assert v.declared_filters == ("notch", "elliptic", "butterworth")


def test_titan2_builtin_filters_are_designed_on_its_own_modes() -> None:
    """titan2 declares no filters: its built-ins are designed on its own modes (decision
    #92): each notch's zero pair has |z| = its centre, the designed ratio times titan2's
    own mode (28.27 / 76.66 rad/s; Falcon 9's notch at 26.97 / 72.63 rad/s would be 5.3 %
    off), and the elliptic's edge is the designed one, not the paper's ratio rule."""
    v = prepare_vehicle("titan2")
    w = np.unique(np.round(v.bending_frequencies_rad_s(), 9))
    designed = json.loads(bundled_design_file("titan2").read_text())["designs"]
    zeros = np.sort(np.abs(np.roots(v.filter("notch").num)))
    for k, wk in enumerate(w):
        centre = designed["notch"]["variables"][f"mode{k + 1}_centre_ratio"] * wk
        assert np.min(np.abs(zeros - centre) / centre) < 1e-6  # root-finding accuracy
    assert v.filter("elliptic").prewarp_rad_s == pytest.approx(
        designed["elliptic"]["variables"]["passband_rad_s"], rel=1e-12)
    assert v.filter("elliptic").prewarp_rad_s != pytest.approx(
        ELLIPTIC_EDGE_TO_FIRST_MODE * w[0], rel=1e-3)


def test_analyze_cli_writes_titan2s_own_notch(tmp_path: Path) -> None:
    code, _, err = run_in_process("analyze", "--vehicle", "titan2", "--filter", "notch",
                                  "--no-flights", "--out", str(tmp_path))
    assert code == 0, err
    rec = json.loads((tmp_path / "margins.json").read_text())
    assert rec["filter"]["num"] == list(prepare_vehicle("titan2").filter("notch").num)


def test_unknown_filter_is_one_message_naming_the_choices(tmp_path: Path) -> None:
    code, _, err = run_in_process("simulate", "--filter", "chebyshev", "--t-final", "1",
                                  "--out", str(tmp_path))
    assert code == 2
    assert "--filter chebyshev" in err and "notch" in err and "Traceback" not in err


def test_declared_filters_of_every_kind(tmp_path: Path) -> None:
    data = _falcon9_data()
    data["filters"] = [
        {"name": "n2", "kind": "notch", "centers_rad_s": [27.0, 72.6], "depth_db": 40.0,
         "width": 1.2},
        {"name": "e4", "kind": "elliptic", "order": 4, "passband_rad_s": 8.0, "ripple_db": 0.5,
         "stopband_attenuation_db": 50.0},
        {"name": "b3", "kind": "butterworth", "order": 3, "cutoff_rad_s": 9.0},
        {"name": "lead", "kind": "transfer_function", "num": [0.5, 10.0], "den": [1.0, 10.0]},
    ]
    v = prepare_vehicle(_write(tmp_path, data))
    assert v.declared_filters == ("n2", "e4", "b3", "lead")
    assert v.filter("N2") == dataclasses.replace(
        notch_from_modes([27.0, 72.6], depth_db=40.0, width=1.2), name="n2")
    assert v.filter("e4").order == 4 and v.filter("b3").order == 3
    assert v.filter("lead").num == (0.5, 10.0)
    # built-ins are still there, designed on Falcon 9's modes
    assert "notch" in v.filters and "none" in v.filters


@pytest.mark.parametrize("entry, field", [
    ({"name": "x", "kind": "notch", "centers_rad_s": [27.0], "depth_db": 40.0}, "width"),
    ({"name": "x", "kind": "notch", "centers_rad_s": [27.0], "depth_db": 40.0, "width": 1.0,
      "order": 3}, "order"),
    ({"name": "x", "kind": "transfer_function", "num": [1.0], "den": [1.0, -2.0]}, "den"),
    ({"name": "x", "kind": "transfer_function", "num": [1.0, 0.0, 1.0], "den": [1.0, 1.0]},
     "num"),
    ({"name": "x", "kind": "lowpass"}, "kind"),
    ({"name": "none", "kind": "butterworth", "order": 2, "cutoff_rad_s": 5.0}, "name"),
])
def test_bad_filter_entries_are_refused_with_the_field(tmp_path: Path, entry: dict,
                                                       field: str) -> None:
    data = _falcon9_data()
    data["filters"] = [entry]
    with pytest.raises(VehicleFileError) as info:
        prepare_vehicle(_write(tmp_path, data))
    assert info.value.field.startswith("filters[0]") and field in info.value.field


def test_a_filter_that_cannot_run_at_the_flight_computer_rate_is_refused(tmp_path) -> None:
    data = _falcon9_data()
    # a notch above Nyquist (pi * 100 Hz = 314 rad/s) cannot be prewarped
    data["filters"] = [{"name": "hf", "kind": "notch", "centers_rad_s": [400.0],
                        "depth_db": 20.0, "width": 1.0}]
    path = _write(tmp_path, data)
    code, _, err = run_in_process("check", "--vehicle", str(path))
    assert code == 2 and "filters[0]" in err and "Nyquist" in err


def test_check_refuses_a_missing_modes_file(tmp_path: Path) -> None:
    data = _falcon9_data()
    data["modes"] = {"source": "file", "file": "nowhere.toml", "damping": [0.0145, 0.0147]}
    path = _write(tmp_path, data)
    code, _, err = run_in_process("check", "--vehicle", str(path))
    assert code == 2
    assert "modes.file" in err and "nowhere.toml" in err and "Traceback" not in err


def test_check_refuses_a_mass_layout_with_a_gap(tmp_path: Path) -> None:
    # deleting the 13-27 m segment leaves part of the body without mass: modes cannot be
    # computed, so check refuses it exactly as simulate would (before: check passed it)
    data = _falcon9_data()
    seg = data["structure"]["segment"]
    data["structure"]["segment"] = [seg[0], *seg[2:]]
    path = _write(tmp_path, data)
    code, _, err = run_in_process("check", "--vehicle", str(path))
    assert code == 2 and "structure.segment" in err and "no mass between" in err
    code2, _, err2 = run_in_process("simulate", "--vehicle", str(path), "--t-final", "1",
                                    "--out", str(tmp_path / "o"))
    assert code2 == 2 and err2.strip() == err.strip()


def test_check_lists_the_vehicles_filters() -> None:
    code, out, _ = run_in_process("check", "--vehicle", "titan2")
    assert code == 0
    assert re.search(r"filter notch \(built-in", out) and "filter elliptic" in out


def _modes_file_in_order(tmp_path: Path, order: list[int], name: str) -> Path:
    """The example modes file (y1, z1, y2, z2 of the Falcon 9 beam) reordered."""
    src = tomllib.loads((VEHICLES / "modes" / "example_modes.toml").read_text())
    modes = src["mode"]
    assert [m["plane"] for m in modes] == ["y", "z", "y", "z"]
    (tmp_path / name).write_text(tomli_w.dumps({"mode": [modes[k] for k in order]}))
    data = _falcon9_data()
    data["modes"] = {"source": "file", "file": name, "damping": [0.0145, 0.0147]}
    return _write(tmp_path, data, f"vehicle_{name}")


def test_a_modes_file_in_any_order_flies_the_same(tmp_path: Path) -> None:
    a = prepare_vehicle(_modes_file_in_order(tmp_path, [0, 1, 2, 3], "yzyz.toml"))
    b = prepare_vehicle(_modes_file_in_order(tmp_path, [0, 2, 1, 3], "yyzz.toml"))
    c = prepare_vehicle(_modes_file_in_order(tmp_path, [3, 2, 1, 0], "reverse.toml"))
    assert a.modes.labels == b.modes.labels == c.modes.labels == ("y1", "z1", "y2", "z2")
    opts = SimulationOptions(bending_filter="notch", t_final=20.0)
    fa, fb, fc = (simulate(v, opts) for v in (a, b, c))
    np.testing.assert_array_equal(fa.states, fb.states)
    np.testing.assert_array_equal(fa.states, fc.states)
    assert "xi_z1" in fa.to_pandas().columns


def test_a_mode_1_dispersion_moves_mode_1_in_both_planes(tmp_path: Path) -> None:
    v = prepare_vehicle(_modes_file_in_order(tmp_path, [0, 2, 1, 3], "yyzz.toml"))
    numbers = mode_numbers(v.modes.planes)
    assert list(numbers) == [1, 1, 2, 2]
    p = apply_factors(v.params, {Factor("mode_frequencies", 1, "mode1_frequency_rel"): 0.5},
                      numbers)
    ratio = p.mode_omega[0] / v.params.mode_omega[0]
    np.testing.assert_allclose(ratio, [1.5, 1.5, 1.0, 1.0])


def test_jobs_take_the_prepared_vehicle_and_resolve_the_path_once(monkeypatch) -> None:
    # a prepared vehicle goes through every job without another read of its file
    import flexlv.model.prepared as prepared

    v = prepare_vehicle("falcon9")
    calls = []
    real = prepared.resolve_vehicle_path
    monkeypatch.setattr(prepared, "resolve_vehicle_path",
                        lambda x: calls.append(x) or real(x))
    assert as_vehicle(v) is v
    simulate(v, SimulationOptions(t_final=1.0))
    from flexlv.model.modal import modal_analysis

    modal_analysis(v)
    assert calls == []
    simulate("falcon9", SimulationOptions(t_final=1.0))
    assert calls == ["falcon9"]  # a name is prepared once per job


def test_own_vehicle_doc_filter_block_runs_as_written(tmp_path: Path, monkeypatch) -> None:
    # docs/own-vehicle.md: the block that designs, analyses and flies a custom filter; run
    # on titan2 copied as my_rocket.toml, as the guide's step 1 does
    text = (DOCS / "own-vehicle.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    block = next(b for b in blocks if "prepare_vehicle" in b and "run_campaign" in b)
    assert block.startswith("import flexlv\n")  # the public API, no module paths
    (tmp_path / "my_rocket.toml").write_text(resolve_vehicle_path("titan2").read_text())
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "own-vehicle.md", "exec"), {})
