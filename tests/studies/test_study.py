"""The whole study in one command (`flexlv reproduce`): the report sets the paper's numbers
beside flexlv's, every figure and table is written, and a second vehicle runs through it."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from flexlv.report.study import comparison_rows, write_study
from flexlv.studies.reproduce import StudySettings, reproduce_study

FIGURES = ("bending_shapes.png", "bode_rigid_vs_flexible.png", "step_comparison.png",
           "loop_bode_comparison.png", "nichols.png", "euler_angles_notch.png",
           "euler_angles_elliptic.png", "controller_commands_elliptic.png",
           "outcome_scatter.png", "metric_histograms.png", "robustness_levels.png",
           "error_envelope.png", "certificate.png")
TABLES = ("inertial_data.csv", "mode_frequencies.csv", "mode_shapes.csv", "design_point.json",
          "linear_models.json", "margins_notch.json", "margins_elliptic.json", "flights.json",
          "runs.csv", "robustness_elliptic.json", "robustness_notch.json",
          "certificate.json")


# Tolerance of each numeric row of the report's paper comparison (relative to the paper's
# value), the reason in tests/linear/test_linearize.py and tests/model/test_filters.py: independent
# rows (rigid gain: the paper's mass table and thrust law), calibration rows (the
# short-period poles and zero: the aerodynamic calibration, decision #85; frequencies,
# residues and what follows from them: the fit's error), G_E (4 printed figures).
ROW_TOLERANCE = (
    ("bending mode", 1e-6),                     # calibration target
    ("TFrigid unstable pole, paper form", 5e-3),  # calibration target (0.05 %, #85)
    ("TFrigid stable pole, paper form", 5e-3),    # calibration target (0.06 %)
    ("TFrigid low zero", 0.01),                   # calibration; numerical zero +0.5 %
    ("TFrigid unstable pole, full model", 0.04),  # + the gravity term (+2.9 %, #40)
    ("TFrigid stable pole, full model", 0.04),    # (+2.7 %)
    ("TFrigid gain", 0.01),                     # independent
    ("TFflex high-frequency gain", 0.01),       # calibration
    ("TFflex zero", 5e-3),                      # calibration
    ("TFflex bending pole: wn", 1e-3),          # calibration
    ("TFflex bending pole: zeta", 3e-3),        # copied; the TF's 2.14 is rounded (2.3e-3)
    ("TFflex modal gain", 1e-4),                # calibration
    ("G_E", 5e-4),                              # independent (scipy's ellip), 4 figures
)


@pytest.mark.slow
def test_quick_falcon9_study_report(tmp_path: Path) -> None:
    res = reproduce_study("falcon9", StudySettings.quick(workers=2))
    report = write_study(res, tmp_path)
    for name in FIGURES + TABLES:
        assert (tmp_path / name).exists(), name
    text = report.read_text()
    # self-contained: every figure embedded, no external references
    assert text.count("data:image/png;base64,") >= len(FIGURES)
    assert not re.search(r'src="(?!data:)', text)
    # the paper's numbers stand beside flexlv's (Eqs. TFrigid, TFflex, G_E, thresholds)
    assert "The paper's numbers beside flexlv's" in text
    # ... and flexlv's column agrees with them to what each comparison supports; the paper
    # column is the report's constant, so only flexlv's column can fail
    rows = [r for r in comparison_rows(res)
            if isinstance(r[1], float | int) and isinstance(r[2], float | int)]
    assert len(rows) >= 20
    for quantity, ref, mine, _ in rows:
        tol = next((t for prefix, t in ROW_TOLERANCE if quantity.startswith(prefix)), None)
        assert tol is not None, f"no stated tolerance for the report row {quantity!r}"
        assert mine == pytest.approx(ref, rel=tol), quantity
    # the JSON the report is written from holds the same design point
    dp = json.loads((tmp_path / "design_point.json").read_text())
    assert dp["t_s"] == res.linearization.design_point()["t_s"]
    assert dp["rigid"]["gain"] == pytest.approx(-0.017725, rel=0.01)
    # the study's verdicts (the paper's findings)
    assert res.flights["elliptic"].status == "ok" and res.flights["notch"].status == "ok"
    assert res.flights["none"].status != "ok"
    assert (res.robustness["elliptic"].threshold_fraction
            > 5 * res.robustness["notch"].threshold_fraction)
    # issue 31: the time-domain margins of the campaign's filter (elliptic) in pitch, beside
    # the flight loop's frequency-domain margins, bracketed to the quick study's 0.5 dB
    tdm = json.loads((tmp_path / "time_domain_margins.json").read_text())["elliptic"]
    (pitch,) = tdm["axes"]
    for key, width in (("gain_increase_db", 0.5), ("gain_reduction_db", 0.5),
                       ("delay_s", 0.01)):
        b = pitch["time_domain"][key]
        assert 0.0 < b["ok"] < b["not_ok"] <= b["ok"] + width + 1e-9, key
    assert "<h2>Time-domain margins</h2>" in text and "gain increase [dB]" in text
    # issue 34: the time-varying certificate of the campaign's filter from the design point
    # (the quick study's one second), beside the frozen-time gain margins in
    # robustness.json
    assert "<h2>Time-varying certificate</h2>" in text
    assert "Per window, grouped by 10 s of flight" in text and "elliptic: windows" in text
    for name in ("elliptic",):
        cert = json.loads((tmp_path / f"robustness_{name}.json").read_text())["certificate"]
        assert cert["counts"]["not certified"] == 0 and cert["windows"] == 1
        for g in cert["gain"].values():
            assert 0.0 < g["certified_db"] <= g["frozen_db"] + 1e-9
    # issue 17: the loop broken at each of the nine engines' 18 gimbal commands
    assert "The loop broken at each engine's actuator" in text
    for k in range(9):
        assert f"<td>mu{k}_rad</td>" in text and f"<td>eta{k}_rad</td>" in text


def test_paper_comparison_follows_the_vehicle_files_flag(tmp_path: Path) -> None:
    """The report's paper comparison is chosen by the file's ``[reference] paper`` flag, not
    by the vehicle's name: the bundled Falcon 9 by name and a copy of it by path both
    declare it; titan2, and the copy with the flag removed, do not."""
    from flexlv.model.vehicle import load_vehicle, resolve_vehicle_path
    from flexlv.studies.reproduce import _declares_paper

    assert _declares_paper(load_vehicle("falcon9"))
    copy = tmp_path / "my_rocket.toml"
    shutil.copy(resolve_vehicle_path("falcon9"), copy)
    assert _declares_paper(load_vehicle(copy))
    assert not _declares_paper(load_vehicle("titan2"))
    text = copy.read_text(encoding="utf-8")
    assert 'paper = "arXiv 2309.13032"' in text
    copy.write_text(text.replace('paper = "arXiv 2309.13032"', 'paper = "another paper"'),
                    encoding="utf-8")
    assert not _declares_paper(load_vehicle(copy))
