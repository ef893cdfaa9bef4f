"""Linear screen (flexlv.campaigns.screen, flexlv screen): every dispersed case's discrete
flight loop along the trajectory, its growth verdict, the threshold bisected on it, the
confirmation flights, and the kept run histories of a campaign.

References: issue 20; the corner machinery of flexlv.campaigns.linear_robustness (its dispersion of
the models is checked against a re-linearisation in tests/campaigns/test_linear_robustness.py);
Falcon 9's nonlinear robustness thresholds, notch +-4.7 % and elliptic +-35.6 %
(docs/decisions.md #29), which the screen's threshold must meet within 2 points.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from scipy.stats import binomtest

from flexlv.campaigns.campaign import run_campaign
from flexlv.campaigns.factors import draw_factors
from flexlv.campaigns.histories import history_channels, read_histories
from flexlv.campaigns.runs import error_history
from flexlv.campaigns.screen import (
    ScreenInputError,
    confirm,
    draw_cases,
    growth_exponent,
    run_screen,
    screen_threshold,
)
from flexlv.campaigns.spec import CampaignSpec, Dispersion, paper_dispersions
from flexlv.control.batched_loops import closed_loop_eigenvalues, mode_numbers_from_planes
from flexlv.control.loops import flight_loop_elements, vehicle_pitch_controller
from flexlv.linear.linearize import linearize_trajectory
from flexlv.model.prepared import prepare_vehicle


@pytest.fixture(scope="module")
def falcon9():
    v = prepare_vehicle("falcon9")
    return v, linearize_trajectory(v)


def test_growth_exponent_is_the_largest_integrated_growth_of_any_stretch() -> None:
    t = np.arange(0.0, 11.0)
    sigma, dt = 0.3, 0.01
    rate = np.where((t >= 3) & (t <= 7), sigma, -sigma)
    a, t0, t1 = growth_exponent(t, np.exp(rate * dt), dt)
    # trapezoids: the segments 2-3 and 7-8 average to zero, 3..7 grow at sigma for 4 s
    assert a == pytest.approx(4 * sigma, rel=1e-12)
    assert t1 in (7.0, 8.0) and t0 in (2.0, 3.0)  # zero-growth edge segments: either end
    # two growing stretches with a shorter decay between: one stretch over both, the decay
    # counted (segments sigma, sigma, 0, -sigma, sigma/2, then 2 sigma for 5 s)
    rate2 = np.r_[[sigma] * 3, [-sigma] * 2, [2 * sigma] * 6]
    a2, t0, t1 = growth_exponent(t, np.exp(rate2 * dt), dt)
    assert a2 == pytest.approx(11.5 * sigma, rel=1e-12)
    assert (t0, t1) == (0.0, 10.0)
    a3, _, _ = growth_exponent(t, np.full(t.size, 0.999), dt)
    assert a3 == 0.0  # stable throughout: no growth


def test_cases_start_with_the_corners_of_the_campaign_and_are_pure_in_the_seed() -> None:
    spec = CampaignSpec(runs=40, seed=3, dispersions=paper_dispersions(0.2))
    cols, X = draw_cases(spec, 2, 1)
    assert cols == ["mode1_frequency_rel", "mode2_frequency_rel", "mode1_shape_rel",
                    "mode2_shape_rel"]
    for i in range(16):  # the corners: the campaign's runs 0..15
        _, fac = draw_factors(spec, i, 2, 1)
        assert list(fac.values()) == list(X[i])
    assert np.all(np.abs(X[16:]) < 0.2)
    np.testing.assert_array_equal(draw_cases(spec, 2, 1)[1], X)
    other = draw_cases(dataclasses.replace(spec, seed=4), 2, 1)[1]
    assert not np.array_equal(other[16:], X[16:])


def _eig_max(v, lin, bf, el, f, s):
    gains = np.array([[c.k_att, c.k_int, c.k_rate] for c in
                      (vehicle_pitch_controller(v.file, bf, float(t)) for t in lin.times)])
    z = closed_loop_eigenvalues(lin.pitch, bf, el, gains, f, s)
    return np.abs(z).max(axis=(1, 2))


def test_screen_carries_the_dispersions_exactly(falcon9) -> None:
    """The screen's largest root modulus equals the robustness module's closed loop for
    the same modal factors, and an actuator-frequency factor equals a loop built with
    that servo frequency (both exact rescalings: equal to round-off)."""
    v, lin = falcon9
    bf = v.filter("elliptic")
    el = flight_loop_elements(v.file)
    spec = CampaignSpec(vehicle=v, bending_filter="elliptic", runs=20,
                        dispersions=paper_dispersions(0.36))
    res = run_screen(spec, linearization=lin, coarse_step_s=0.0)
    numbers = np.asarray(mode_numbers_from_planes(lin.planes))
    f = 1.0 + res.factors[:, numbers - 1]
    s = 1.0 + res.factors[:, 2 + numbers - 1]
    np.testing.assert_allclose(res.max_abs_z, _eig_max(v, lin, bf, el, f, s), rtol=0,
                               atol=1e-12)
    assert res.refined.all() and res.channel_check["verdict_differences"] == 0
    act = CampaignSpec(vehicle=v, bending_filter="elliptic", runs=1, dispersions=(
        Dispersion("actuator_frequency", "list", values=(0.2,)),))
    r_act = run_screen(act, linearization=lin, coarse_step_s=0.0)
    el2 = dataclasses.replace(el, actuator_wn_rad_s=1.2 * el.actuator_wn_rad_s)
    ones = np.ones((1, numbers.size))
    assert r_act.max_abs_z[0] == pytest.approx(_eig_max(v, lin, bf, el2, ones, ones)[0],
                                               abs=1e-12)


def test_coarse_grid_gives_the_verdicts_of_every_time(falcon9) -> None:
    v, lin = falcon9
    spec = CampaignSpec(vehicle=v, bending_filter="elliptic", runs=400, seed=1,
                        dispersions=paper_dispersions(0.37))
    coarse = run_screen(spec, linearization=lin, pilot_cases=32)
    full = run_screen(spec, linearization=lin, coarse_step_s=0.0)
    assert 0 < (~full.stable).sum() < spec.runs  # both verdicts present
    np.testing.assert_array_equal(coarse.stable, full.stable)
    ref = coarse.refined
    np.testing.assert_allclose(coarse.growth[ref], full.growth[ref], rtol=0, atol=1e-12)
    assert coarse.coarse_times_s.size < lin.times.size
    assert coarse.grid_check["missed"] == 0


def test_verdicts_do_not_depend_on_the_batch_size_or_the_threads(falcon9, monkeypatch) -> None:
    """Every per-case output bit for bit equal whatever the batch size and the number of
    threads (each case judged from its own matrices alone), on a spread where cases are
    refined (medium grid and every time) and some fail."""
    import flexlv.campaigns.screen as screen

    v, lin = falcon9
    spec = CampaignSpec(vehicle=v, bending_filter="elliptic", runs=160, seed=2,
                        dispersions=paper_dispersions(0.38))
    runs = []
    for batch, threads in ((8192, 1), (97, 2), (13 * 165, 2)):
        monkeypatch.setattr(screen, "BATCH_MATRICES", batch)
        runs.append(run_screen(spec, linearization=lin, pilot_cases=8, threads=threads))
    ref = runs[0]
    assert 0 < ref.stable.sum() < spec.runs and ref.refined[16:].any()
    for r in runs[1:]:
        for name in ("stable", "growth", "max_abs_z", "critical_index", "growth_start_index",
                     "growth_end_index", "refined"):
            np.testing.assert_array_equal(getattr(r, name), getattr(ref, name), err_msg=name)
    assert ref.growth.dtype == np.float32 and ref.critical_index.dtype == np.int16


def _numpy_rho(loop, st, rows):  # noqa: ANN001, ANN202
    """The screen's radii by the numpy path (stacked closed loops, then their radii)."""
    from flexlv.campaigns.dispersed_loops import closed_loop_cases
    from flexlv.control.batched_loops import expm_each, spectral_radius

    return spectral_radius(closed_loop_cases(st, loop.scales(rows), np.arange(rows.size),
                                             loop.wn, loop.zeta_a, loop.servo,
                                             expm=expm_each))


def test_compiled_radii_are_the_numpy_closed_loops_radii(falcon9) -> None:
    """One compiled pass per matrix (dispersion, hold, closed loop, radius) gives the
    numpy path's radii to the bit without a computation delay, with every carried
    dispersion; with a delay (the hold's two halves multiplied in a loop, not by BLAS)
    to 1e-13."""
    from flexlv.campaigns.dispersed_loops import case_scales, closed_loop_cases, loop_radii
    from flexlv.control.batched_loops import expm_each, spectral_radius, stack_loops
    from flexlv.control.loops import pitch_gain_table

    v, lin = falcon9
    bf = v.filter("notch")
    disp = paper_dispersions(0.3) + (
        Dispersion("mode_damping", "uniform", half_width=0.3),
        Dispersion("actuator_frequency", "uniform", half_width=0.2),
        Dispersion("actuator_damping", "uniform", half_width=0.2))
    spec = CampaignSpec(vehicle=v, bending_filter=bf, runs=60, dispersions=disp)
    cols, X = draw_cases(spec, 2, 1)
    sc = case_scales(spec, cols, X, mode_numbers_from_planes(lin.planes), 2, 1)
    rows = np.arange(spec.runs)
    gains = pitch_gain_table(v.file, bf, np.asarray(lin.times))
    for delay in (0.0, 0.004):
        el = flight_loop_elements(v.file, computation_delay_s=delay)
        st = stack_loops(lin.pitch, el, gains, bf)
        args = (st, sc, rows, el.actuator_wn_rad_s, el.actuator_zeta, True)
        old = spectral_radius(closed_loop_cases(*args, expm=expm_each))
        new = loop_radii(*args)
        if delay == 0.0:
            np.testing.assert_array_equal(new, old)
        else:
            np.testing.assert_allclose(new, old, rtol=1e-13, atol=0)


def test_screen_verdicts_are_the_numpy_paths(falcon9, monkeypatch) -> None:
    """Every per-case output of a screen of 2,000 cases (some failing, some refined to
    the medium grid and to every time) equals the one the numpy path gives, to the
    bit."""
    import flexlv.campaigns.screen as screen

    v, lin = falcon9
    spec = CampaignSpec(vehicle=v, bending_filter="elliptic", runs=2000, seed=5,
                        dispersions=paper_dispersions(0.37))
    new = run_screen(spec, linearization=lin, pilot_cases=16)
    monkeypatch.setattr(screen, "_rho", _numpy_rho)
    old = run_screen(spec, linearization=lin, pilot_cases=16)
    assert 0 < new.stable.sum() < spec.runs and new.refined[16:].any()
    for name in ("stable", "growth", "max_abs_z", "critical_index", "growth_start_index",
                 "growth_end_index", "refined"):
        np.testing.assert_array_equal(getattr(new, name), getattr(old, name), err_msg=name)


def test_the_full_grid_budget_names_the_cases_it_leaves(falcon9) -> None:
    """With a budget smaller than the cases the refinement sends to every time, the
    nearest the limit are judged there (their outputs those of the unbudgeted screen, to
    the bit), the others keep the medium grid's verdict and are reported unresolved."""
    v, lin = falcon9
    spec = CampaignSpec(vehicle=v, bending_filter="notch", runs=400, seed=3,
                        dispersions=paper_dispersions(0.3))
    full = run_screen(spec, linearization=lin, pilot_cases=8)
    part = run_screen(spec, linearization=lin, pilot_cases=8, full_grid_budget=0.0,
                      full_grid_cases=5)
    b = part.grid_check["full_grid_budget"]
    assert full.grid_check["full_grid_budget"]["unresolved"] == 0 and not full.unresolved.any()
    assert b["cases"] == 5 and b["wanted"] > 5 and b["unresolved"] == b["wanted"] - 5
    left = part.unresolved
    assert left.sum() == b["unresolved"] and not (left & part.refined).any()
    assert (part.refined.sum() == full.refined.sum() - b["unresolved"])
    same = ~left
    for name in ("stable", "growth", "max_abs_z", "critical_index", "refined"):
        np.testing.assert_array_equal(getattr(part, name)[same], getattr(full, name)[same],
                                      err_msg=name)
    # the five judged on every time (beside the pilot) were the nearest the limit on the
    # medium grid (a budget of none: every such case keeps its medium-grid growth)
    zero = run_screen(spec, linearization=lin, pilot_cases=8, full_grid_budget=0.0,
                      full_grid_cases=0)
    judged = part.refined & ~zero.refined
    assert judged.sum() == 5 and zero.unresolved.sum() == b["wanted"]
    dist = np.abs(zero.growth.astype(float) - np.log(part.amplitude_ratio))
    assert dist[judged].max() <= dist[left].min()
    df = part.to_pandas()
    assert int(df["unresolved"].sum()) == b["unresolved"]


# regression: 4.7 % / 35.6 % are flexlv's recorded nonlinear thresholds (35d8894)
@pytest.mark.regression
@pytest.mark.parametrize(("name", "nonlinear"), [("notch", 0.047), ("elliptic", 0.356)])
def test_screen_threshold_is_within_two_points_of_the_nonlinear_one(falcon9, name,
                                                                    nonlinear) -> None:
    """The nonlinear thresholds (#29: 16 corners + 16 random runs per level, flown) are
    notch +-4.7 % and elliptic +-35.6 %; the screen's, defined the same way (corners +
    16 random cases per level, the largest level all pass), within 2 points; both set
    at the end of the burn, by mode 1's frequency."""
    v, lin = falcon9
    th = screen_threshold(v, name, linearization=lin)
    assert abs(th["threshold_fraction"] - nonlinear) <= 0.02
    assert th["first_unstable_fraction"] - th["threshold_fraction"] <= th["tolerance"] + 1e-12
    assert th["critical"]["time_s"] == 165.0
    stable = [lv["spread"] for lv in th["levels"] if lv["stable"] == lv["cases"]]
    unstable = [lv["spread"] for lv in th["levels"] if lv["stable"] < lv["cases"]]
    assert max(stable) < min(unstable)


def test_dispersions_the_linear_models_cannot_carry_are_refused(falcon9) -> None:
    v, lin = falcon9
    spec = CampaignSpec(vehicle=v, runs=4, dispersions=(
        Dispersion("thrust", "uniform", half_width=0.01),))
    with pytest.raises(ScreenInputError, match="thrust"):
        run_screen(spec, linearization=lin)


def test_confirmation_flies_the_screens_cases(falcon9) -> None:
    """The confirmation must fly cases on both sides of the screen's boundary, so that it
    could disagree: the double notch's threshold is +-4.7 % (docs/decisions.md #29), so the
    nominal modes (0 %) are stable and +15 % on every modal frequency, three times beyond
    it, moves the notches off the modes and is unstable, both in the screen and in flight
    (the flight ends in a limit cycle on the actuator's rate limit). Each case's
    ``agree`` is the comparison of the two verdicts."""
    v, lin = falcon9
    spec = CampaignSpec(vehicle=v, bending_filter="notch", runs=2, dispersions=(
        Dispersion("mode_frequencies", "list", values=(0.0, 0.15)),))
    res = run_screen(spec, linearization=lin)
    assert res.stable.tolist() == [True, False]  # one case on each side
    conf = confirm(res, boundary=1, random=1, workers=1)
    assert conf["flown"] == 2 and conf["boundary_flown"] == 1
    by_index = {c["index"]: c for c in conf["cases"]}
    assert by_index[0]["screen"] == "ok" and by_index[0]["flight"] == "ok"
    assert by_index[1]["screen"] == "unstable" and by_index[1]["flight"] != "ok"
    for c in conf["cases"]:
        assert c["agree"] == ((c["screen"] == "ok") == (c["flight"] == "ok"))
    assert conf["agreed"] == 2 and not conf["disagreements"]


def test_cli_screen_writes_screen_json_and_every_case(falcon9, tmp_path, monkeypatch) -> None:
    from typer.testing import CliRunner

    import flexlv.linear.linearize as linearize
    from flexlv.cli.main import app

    v, lin = falcon9
    monkeypatch.setattr(linearize, "linearize_trajectory", lambda *a, **k: lin)
    out = tmp_path / "scr"
    r = CliRunner().invoke(app, ["screen", "--filter", "elliptic", "--cases", "300",
                                 "--spread", "0.37", "--no-threshold", "--confirm-boundary",
                                 "0", "--confirm-random", "0", "--confidence", "0.9",
                                 "--out", str(out)])
    assert r.exit_code == 0, r.output
    d = json.loads((out / "screen.json").read_text())
    for key in ("cases", "stable_fraction", "stable_fraction_ci", "threshold_fraction",
                "critical_times_s", "worst_cases", "confirmation", "wall_time_s"):
        assert key in d
    k = d["stable"]
    ci = binomtest(k, 300).proportion_ci(confidence_level=0.9, method="exact")
    assert d["stable_fraction_ci"] == [ci.low, ci.high] and k < 300
    assert d["sensitivity"]["driving_factor"] == "mode1_frequency_rel"
    import pandas as pd

    df = pd.read_parquet(out / "cases.parquet")
    assert len(df) == 300 and (df["status"] == "ok").sum() == k
    assert (out / "screen_failure_boundary.png").exists()
    from flexlv.report.screen import screen_html

    frag = screen_html(d)
    assert frag.startswith("<table") and "mode1_frequency_rel" in frag
    assert f"{d['stable_fraction']:.5f}" in frag


class _InThisProcess:
    """``ForkedCall`` without the fork: ``fn()`` computed when its result is asked for."""

    def __init__(self, fn) -> None:  # noqa: ANN001
        self.fn = fn

    def cancel(self) -> None:
        pass

    def result(self):  # noqa: ANN201
        return self.fn()


def test_cli_screen_files_do_not_depend_on_the_forked_child(falcon9, tmp_path,
                                                            monkeypatch) -> None:
    """cases.parquet, the figures and screen.json (but its timings) are the same bytes
    whether the forked child or the command itself writes the per-case products
    (decision #103)."""
    from typer.testing import CliRunner

    import flexlv.cli.screen as cli_screen
    import flexlv.linear.linearize as linearize
    from flexlv.cli.main import app

    _, lin = falcon9
    monkeypatch.setattr(linearize, "linearize_trajectory", lambda *a, **k: lin)
    args = ["screen", "--filter", "elliptic", "--cases", "400", "--spread", "0.37",
            "--no-threshold", "--confirm-boundary", "1", "--confirm-random", "1"]
    outs = []
    for name in ("forked", "here"):
        if name == "here":
            monkeypatch.setattr(cli_screen, "ForkedCall", _InThisProcess)
        out = tmp_path / name
        r = CliRunner().invoke(app, [*args, "--out", str(out)])
        assert r.exit_code == 0, r.output
        outs.append(out)
    a, b = (json.loads((o / "screen.json").read_text()) for o in outs)
    for d in (a, b):
        for key in ("timings_s", "job_timings_s", "wall_time_s"):
            d.pop(key)
    assert a == b
    for f in ("cases.parquet", "screen_sensitivity.png", "screen_failure_boundary.png"):
        assert (outs[0] / f).read_bytes() == (outs[1] / f).read_bytes(), f


def test_kept_histories_are_the_flights_histories(tmp_path) -> None:
    spec = CampaignSpec(runs=2, t_final_s=2.0, dispersions=paper_dispersions(0.1))
    run_campaign(spec, check_step=False, keep_histories=tmp_path / "h")
    idx, times, channels, data = read_histories(tmp_path / "h")
    p = prepare_vehicle("falcon9").params
    assert idx.tolist() == [0, 1]
    assert channels == history_channels(p.engine_lambda.shape[0], p.n_modes)
    assert data.shape == (2, times.size, len(channels))
    t, err = error_history(spec, 1)
    k = np.searchsorted(t, times)
    np.testing.assert_allclose(data[1, :, 1], err[k, 1], rtol=1e-6, atol=1e-9)
