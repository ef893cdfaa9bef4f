"""Issue 29 item 5: the built-in filters of a vehicle without declared filters are
designed for it against the default requirements by the design machinery (or refused,
saying why and pointing to `flexlv design`), kept bundled or cached
(docs/decisions.md #92)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cli_helpers import run_in_process
from flexlv.control.requirements import LoopSet
from flexlv.errors import VehicleFileError
from flexlv.linear.linearize import linearize_trajectory
from flexlv.model.designed_filters import (
    BUILTIN_DESIGN_VERSION,
    DESIGNED_KINDS,
    bundled_design_file,
)
from flexlv.model.filters import elliptic_lowpass
from flexlv.model.prepared import prepare_vehicle
from flexlv.paper import ELLIPTIC_EDGE_TO_FIRST_MODE
from flexlv.studies.builtin_filters import BUILTIN_REQUIREMENTS, builtin_design_settings

BUNDLED_WITHOUT_FILTERS = ("titan2", "falcon9_ft")
HEAVY = Path(__file__).resolve().parents[1] / "data" / "heavy_1hz.toml"


@pytest.mark.parametrize("name", BUNDLED_WITHOUT_FILTERS)
def test_bundled_designs_are_for_the_bundled_file_and_settings(name: str) -> None:
    """A bundled design is used only for the file it was designed for: its digest is the
    bundled vehicle's, and it was made with today's settings (default requirements,
    budget, seed). A stale record (the vehicle or the settings edited without `python -m
    flexlv.studies.builtin_filters NAME`) fails here, not silently in a user's flight."""
    v = prepare_vehicle(name)
    data = json.loads(bundled_design_file(name).read_text())
    assert data["digest"] == v.design_key
    assert data["version"] == BUILTIN_DESIGN_VERSION
    assert data["settings"] == builtin_design_settings()
    assert set(data["designs"]) == set(DESIGNED_KINDS)
    assert v.pending_filters == ()
    assert v.trim_filter == "none"


def test_titan2_built_ins_meet_the_default_requirements_or_are_refused() -> None:
    """titan2's designed notch and elliptic meet 6 dB / 6 dB / 30 deg and 6 dB of bending
    attenuation at every judged time and keep every corner of the +-25 % modal box
    stable, judged afresh on its linear models (not read from the record); its
    Butterworth (order 2: -12 dB per octave from the cutoff) cannot attenuate mode 1 by
    6 dB without the rigid phase, and is refused with the requirement it misses and the
    way out."""
    v = prepare_vehicle("titan2")
    lin = linearize_trajectory(v)
    nominal, box = LoopSet(v, lin), LoopSet(v, lin, BUILTIN_REQUIREMENTS)
    for kind in ("notch", "elliptic"):
        assert nominal.table(v.filter(kind)).passed, kind
        assert box.table(v.filter(kind)).passed, kind  # the 16 corners too
        assert v.filter(kind).name == kind
    with pytest.raises(VehicleFileError) as e:
        v.filter("butterworth")
    msg = str(e.value)
    assert "no built-in butterworth meets the default requirements" in msg
    assert "mode 1 loop peak" in msg and "flexlv design" in msg
    # the designed elliptic is not the Falcon 9 ratio rule any more (edge 10.48 rad/s)
    assert v.filter("elliptic").prewarp_rad_s != pytest.approx(10.0 / 26.97 * 28.274, 1e-3)


def test_a_new_vehicle_designs_on_first_use_and_keeps_it(tmp_path, monkeypatch) -> None:
    """A vehicle file of one's own without filters: a built-in is designed when a command
    first asks for it (said on stderr), kept in the cache, and the next command reads it.
    The design is deterministic: a titan2 under another name gets the bundled titan2
    design (here the Butterworth, the one-variable search, refused on both)."""
    monkeypatch.setenv("FLEXLV_CACHE_DIR", str(tmp_path / "cache"))
    path = tmp_path / "mine.toml"
    path.write_text('extends = "titan2"\n[vehicle]\nname = "mine"\ndescription = "x"\n')
    without = prepare_vehicle(path)
    assert set(without.pending_filters) == set(DESIGNED_KINDS)
    with pytest.raises(VehicleFileError, match="flexlv check --vehicle"):
        without.filter("elliptic")  # no designer: says how
    args = ("simulate", "--vehicle", str(path), "--filter", "butterworth", "--out")
    code, out, err = run_in_process(*args, str(tmp_path / "sim"))
    assert code == 2
    assert "designing its built-in butterworth filter" in err
    assert "no built-in butterworth meets the default requirements" in err
    assert "modal stability on mine" in err
    kept = list((tmp_path / "cache" / "builtin-filters").glob("*.json"))
    assert len(kept) == 1
    again = prepare_vehicle(path)
    assert again.pending_filters == ("notch", "elliptic")
    assert "butterworth" in again.refused_filters
    mine = json.loads(kept[0].read_text())["designs"]["butterworth"]
    bundled = json.loads(bundled_design_file("titan2").read_text())["designs"]["butterworth"]
    # the same search on the same models: equal to rounding (the JSON round trip of
    # doubles is exact; the tolerance allows for a BLAS that sums in another order)
    assert mine["variables"]["cutoff_rad_s"] == pytest.approx(
        bundled["variables"]["cutoff_rad_s"], rel=1e-9)
    assert mine["min_slack"] == pytest.approx(bundled["min_slack"], rel=1e-9)
    code, out, err = run_in_process(*args, str(tmp_path / "sim2"))
    assert code == 2 and "designing" not in err and "no built-in butterworth" in err


def test_declared_filters_keep_the_rules_beside_them() -> None:
    """A vehicle that declares filters keeps the rule built-ins beside them (the heavy
    vehicle's elliptic at the paper's 10/26.97 of its first mode, what the rigid-loop
    warning of tests/edges/test_rigid_loop_warning.py flies), and Falcon 9 flies the
    paper's G_N and G_E as declared, its trajectory trimmed with G_E as before."""
    heavy = prepare_vehicle(HEAVY)
    assert heavy.design_key == "" and heavy.trim_filter == "elliptic"
    assert heavy.pending_filters == () and not heavy.refused_filters
    rule = elliptic_lowpass(3, ELLIPTIC_EDGE_TO_FIRST_MODE
                            * float(heavy.bending_frequencies_rad_s().min()), 1.0, 40.0)
    assert heavy.filter("elliptic").den == rule.den
    f9 = prepare_vehicle("falcon9")
    assert f9.design_key == "" and f9.declared_filters == ("notch", "elliptic", "butterworth")
    assert f9.filter("elliptic").den == elliptic_lowpass(3, 10.0, 1.0, 40.0).den
