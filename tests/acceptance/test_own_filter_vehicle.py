"""Acceptance (issue 11): a vehicle of its own, first bending mode 1.1 Hz, 25-Hz flight
computer and a ``[[filters]]`` entry of its own (tests/data/heavy_1hz.toml, ``heavy_notch``)
is run in a 20-run campaign (1 worker, 2 workers and Dask give identical runs.csv) and
through ``reproduce --quick`` (which flies and analyses it), all with that filter."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import run_in_process
from flexlv.model.prepared import prepare_vehicle

HEAVY = Path(__file__).resolve().parents[1] / "data" / "heavy_1hz.toml"


def test_the_declared_filter_is_its_own_and_sits_on_its_modes() -> None:
    v = prepare_vehicle(HEAVY)
    assert v.declared_filters == ("heavy_notch", "heavy_elliptic")
    zeros = np.abs(np.roots(v.filter("heavy_notch").num))
    for w in np.unique(np.round(v.bending_frequencies_rad_s(), 6)):
        assert np.min(np.abs(zeros - w) / w) < 0.01  # 6.91 and 15.04 rad/s


@pytest.mark.slow
def test_campaign_with_its_filter_is_the_same_on_1_2_workers_and_dask(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    common = ["montecarlo", "--vehicle", str(HEAVY), "--filter", "heavy_notch", "--runs", "20",
              "--spread", "0.05", "--seed", "4", "--envelope-runs", "0"]
    csv = {}
    for label, extra in (("one", ["--workers", "1"]), ("two", ["--workers", "2"])):
        code, _, err = run_in_process(*common, *extra, "--out", str(tmp_path / label))
        assert code == 0, err
        csv[label] = (tmp_path / label / "runs.csv").read_bytes()
    cluster = distributed.LocalCluster(host="127.0.0.1", n_workers=2, threads_per_worker=1,
                                       processes=True, dashboard_address="127.0.0.1:0",
                                       silence_logs=logging.ERROR)
    try:
        code, _, err = run_in_process(*common, "--scheduler", cluster.scheduler_address,
                                      "--out", str(tmp_path / "dask"))
    finally:
        cluster.close()
    assert code == 0, err
    csv["dask"] = (tmp_path / "dask" / "runs.csv").read_bytes()
    assert csv["one"] == csv["two"] == csv["dask"]
    assert csv["one"].count(b"\n") == 21


@pytest.mark.slow
def test_reproduce_quick_studies_its_own_filter(tmp_path: Path) -> None:
    code, out, err = run_in_process("reproduce", "--vehicle", str(HEAVY), "--quick", "--out",
                                    str(tmp_path))
    assert code == 0, err
    assert "heavy_notch" in out
    html = (tmp_path / "report.html").read_text()
    assert "heavy_notch" in html
    # the study judged the file's own filter, not a namesake: the loop analysis's sections
    # are heavy_notch's coefficients (1e-12: the same numbers written to JSON and read back)
    f = prepare_vehicle(HEAVY).filter("heavy_notch")
    rec = json.loads((tmp_path / "margins_heavy_notch.json").read_text())
    assert rec["filter"]["name"] == "heavy_notch"
    np.testing.assert_allclose(rec["filter"]["num"], f.num, rtol=1e-12)
    np.testing.assert_allclose(rec["filter"]["den"], f.den, rtol=1e-12)
    rob = json.loads((tmp_path / "robustness_heavy_notch.json").read_text())
    assert rob["bending_filter"] == "heavy_notch"
    assert (tmp_path / "flight_heavy_notch.csv").exists()
    # flown and analysed with it (the study's flight with the file's wind, and its loop:
    # what a separate simulate + analyze of the filter gave, in one command)
    assert json.loads((tmp_path / "flights.json").read_text())["heavy_notch"]["status"] == "ok"
    assert rec["flexible_closed_loop_stable"] is True
