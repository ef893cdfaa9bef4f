"""Monte-Carlo campaigns of the real flight: reproducible draws, dispersions that act on the
right parameters, identical runs.csv whatever the execution, resume after a killed driver,
and the paper's robustness thresholds.

Reference: the paper (arXiv 2309.13032), end of Nonlinear Simulation and Conclusion: "the
elliptic filter remains stable up to +-34 % variation of modal frequencies and mode shapes,
the double notch only up to +-3 %". flexlv's thresholds are checked exactly (regression)
beside the paper's in tests/acceptance/test_verdicts.py and
tests/campaigns/test_linear_robustness.py.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from flexlv.campaigns.campaign import run_campaign
from flexlv.campaigns.campaign_file import read_campaign_file
from flexlv.campaigns.factors import apply_factors, dispersion_factors, draw_factors, mode_numbers
from flexlv.campaigns.runs import campaign_setup_of, error_history, fly_dispersed, run_member
from flexlv.campaigns.spec import DISPERSIONS, CampaignSpec, Dispersion, paper_dispersions
from flexlv.core.params import IX_GIMBAL
from flexlv.errors import CampaignFileError
from flexlv.model.build import vehicle_modes, vehicle_params
from flexlv.model.vehicle import load_vehicle

FLEXLV = Path(sys.executable).with_name("flexlv")
COMMAND = [str(FLEXLV)] if FLEXLV.exists() else [sys.executable, "-m", "flexlv.cli.main"]


def small_spec(runs: int = 12, spread: float = 0.3, seed: int = 5, t_final: float = 30.0
               ) -> CampaignSpec:
    return CampaignSpec(runs=runs, seed=seed, dispersions=paper_dispersions(spread),
                        t_final_s=t_final)


def test_draws_are_pure_in_seed_and_index_and_corners_come_first() -> None:
    spec = small_spec(runs=40)
    a = [draw_factors(spec, i, 2, 9) for i in range(40)]
    b = [draw_factors(spec, i, 2, 9) for i in reversed(range(40))][::-1]
    assert a == b  # order does not matter
    # the 16 corners of the 4-factor box first (bit j of the index -> sign of factor j)
    corners = {tuple(np.sign(list(f.values()))) for _, f in a[:16]}
    assert len(corners) == 16 and all(abs(v) == 0.3 for _, f in a[:16] for v in f.values())
    rest = np.array([list(f.values()) for _, f in a[16:]])
    assert np.all(np.abs(rest) < 0.3) and len({s for s, _ in a}) == 40
    other = [draw_factors(CampaignSpec(runs=40, seed=6, dispersions=spec.dispersions), i, 2, 9)
             for i in range(16, 40)]
    assert [f for _, f in other] != [f for _, f in a[16:]]  # the seed matters


def test_dispersions_act_on_the_parameters_they_name() -> None:
    vf = load_vehicle("falcon9")
    p = vehicle_params(vf, modes=vehicle_modes(vf))
    by_column = {"mode1_frequency_rel": 0.1, "mode2_shape_rel": -0.2, "cg_m": 0.5,
                 "thrust_rel": 0.05, "wind_direction_deg": 90.0, "misalign_eta3_deg": 0.2,
                 "gyro_bias_q_deg_s": 0.01, "actuator_rate_limit_rel": -0.5,
                 "normal_force_rel": 0.1}
    # the typed factors of every dispersion, picked by their runs.csv column
    factors = {f: by_column[f.column] for name in DISPERSIONS
               for f in dispersion_factors(Dispersion(name), 2, 9) if f.column in by_column}
    assert len(factors) == len(by_column)
    q = apply_factors(p, factors, mode_numbers(vehicle_modes(vf).planes))
    # modes 0, 1 are the first bending mode in y and z; 2, 3 the second
    np.testing.assert_allclose(q.mode_omega[:, :2], 1.1 * p.mode_omega[:, :2])
    np.testing.assert_allclose(q.mode_omega[:, 2:], p.mode_omega[:, 2:])
    np.testing.assert_allclose(q.phi_sensor[:, 2:], 0.8 * p.phi_sensor[:, 2:])
    np.testing.assert_allclose(q.sigma_nozzle[:, :2], p.sigma_nozzle[:, :2])
    np.testing.assert_allclose(q.xcg_nodes, p.xcg_nodes + 0.5)
    assert q.thrust_vac == pytest.approx(1.05 * p.thrust_vac)
    # wind turned by 90 deg about down: north -> east
    np.testing.assert_allclose(q.wind_ned[0, :2], [-p.wind_ned[0, 1], p.wind_ned[0, 0]])
    assert q.gimbal_offset[7] == pytest.approx(np.radians(0.2))
    assert np.count_nonzero(q.gimbal_offset) == 1
    assert q.gyro_bias[1] == pytest.approx(np.radians(0.01))
    assert q.act_rate_limit == pytest.approx(0.5 * p.act_rate_limit)
    np.testing.assert_allclose(q.aero_cn, 1.1 * p.aero_cn)
    # the nominal record is untouched (immutable inputs)
    assert np.all(p.gimbal_offset == 0.0)


def test_misalignment_is_trimmed_out_and_gyro_bias_changes_the_flight() -> None:
    """A 0.2-deg misalignment of every gimbal axis (mu and eta of all nine engines: the
    ``misalign_*`` columns) turns every thrust line by 0.2 deg; the flight computer's
    integral action must trim it out: in steady state the engines' effective angles
    (gimbal + offset) give the nominal flight's commands, i.e. the commands of the
    difference, G (delta_tilted - delta_nominal + offset) with G = (G^+)^+ the inverse of
    the allocation (Eq. G-dagger), vanish, while the offset alone is G offset = (-0.2, 0.022,
    0.022) deg in (delta_A, delta_E, delta_R). Checked 15 s and 20 s after lift-off: the
    residual must be below 2 % of G offset in each channel (a transient of the PI loop that
    decays with the integrator; measured 0.02 % roll, 0.7 % pitch and yaw at 20 s), where a
    loop that did not trim (or applied the offset with the wrong sign) leaves 100 % (200 %).
    A 0.05-deg/s bias of every gyro axis changes the flight's errors (max pitch error
    0.253 -> 0.244 deg)."""
    base = dict(runs=1, seed=0, t_final_s=20.0)

    def fly(spec: CampaignSpec):
        setup = campaign_setup_of(spec.to_dict())
        _, factors = draw_factors(setup.spec, 0, setup.n_modes_per_plane, setup.n_engines)
        return fly_dispersed(setup, factors, 0), setup

    nominal, setup = fly(CampaignSpec(**base))
    tilted, _ = fly(CampaignSpec(dispersions=(Dispersion(
        "engine_misalignment_deg", "list", values=(0.2,)),), **base))
    offset = tilted.params.gimbal_offset
    np.testing.assert_allclose(offset, np.radians(0.2), rtol=1e-15)
    G = np.linalg.pinv(setup.flight_computer.allocation)  # gimbal angles -> (dA, dE, dR)
    g_offset = G @ offset
    gimbals = slice(IX_GIMBAL, IX_GIMBAL + offset.size)
    for t in (15.0, 20.0):
        k = int(np.argmin(np.abs(nominal.times - t)))
        shift = tilted.states[k, gimbals] - nominal.states[k, gimbals]
        assert np.all(np.abs(G @ (shift + offset)) < 0.02 * np.abs(g_offset)), t
    nominal_rec = run_member(CampaignSpec(**base).to_dict(), 0)
    biased = run_member(CampaignSpec(dispersions=(Dispersion(
        "gyro_bias_deg_s", "list", values=(0.05,)),), **base).to_dict(), 0)
    assert abs(biased["max_pitch_error_deg"] - nominal_rec["max_pitch_error_deg"]) > 0.005


def test_a_run_is_identical_at_one_and_two_substeps_in_outcome() -> None:
    # docs/decisions.md #26: campaigns fly 1 RK4 step per 10-ms period; outcome and metrics
    # agree with 2 steps to 4 digits on stable runs (here a corner at +-30 %)
    one = run_member(small_spec(t_final=60.0).to_dict(), 6)
    spec2 = CampaignSpec(**(small_spec(t_final=60.0).__dict__ | {"substeps": 2}))
    two = run_member(spec2.to_dict(), 6)
    assert one["status"] == two["status"] == "ok"
    for key in ("max_pitch_error_deg", "max_gimbal_deg", "max_sensor_deflection_m"):
        assert one[key] == pytest.approx(two[key], rel=1e-3)


def test_spec_round_trips_through_toml(tmp_path: Path) -> None:
    text = """
[campaign]
vehicle = "falcon9"
filter = "notch"
runs = 20
seed = 3

[[dispersion]]
name = "mode_frequencies"
distribution = "uniform"
half_width = 0.05
corners = true

[[dispersion]]
name = "cg_m"
distribution = "normal"
sigma = 0.1
"""
    path = tmp_path / "c.toml"
    path.write_text(text)
    spec = read_campaign_file(path)
    assert spec.bending_filter == "notch" and spec.runs == 20
    assert spec.dispersions[1] == Dispersion("cg_m", "normal", sigma=0.1)
    assert CampaignSpec.from_dict(spec.to_dict()) == spec
    assert spec.turbulence == "dryden"  # the default, left out of the stored spec
    with pytest.raises(ValueError, match="choose one of"):
        Dispersion("mode_frequency")
    # the turbulence form a turbulence_intensity dispersion flies (decision #84)
    path.write_text(text.replace("seed = 3\n", 'seed = 3\nturbulence = "von-karman"\n'))
    spec = read_campaign_file(path)
    assert spec.turbulence == "von-karman"
    assert CampaignSpec.from_dict(spec.to_dict()) == spec
    path.write_text(text.replace("seed = 3\n", 'seed = 3\nturbulence = "karman"\n'))
    with pytest.raises(CampaignFileError, match="campaign.turbulence"):
        read_campaign_file(path)


@pytest.fixture(scope="module")
def dask_address():
    distributed = pytest.importorskip("distributed")
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=":0")
    yield cluster.scheduler_address
    cluster.close()


def test_runs_csv_is_identical_for_one_two_workers_and_dask(tmp_path: Path,
                                                            dask_address) -> None:
    # issue "Done when": the same seed gives runs.csv identical row for row, to the last
    # digit, with --workers 1, --workers 2 and a Dask scheduler with two workers (loopback)
    from flexlv.campaigns.store import CampaignStore

    spec = small_spec(runs=10, t_final=20.0)
    texts, kept = [], []
    # two of the three keep the first runs' error histories (the command's error envelope,
    # docs/decisions.md #91): the records, the store and runs.csv must not notice
    for name, kw in (("w1", {"workers": 1}), ("w2", {"workers": 2, "envelope_runs": 3}),
                     ("dask", {"scheduler": dask_address, "envelope_runs": 3})):
        store = tmp_path / f"{name}.sqlite"
        kept.append(run_campaign(spec, store, **kw).error_histories)
        with CampaignStore.open(store, spec.to_dict()) as st:
            texts.append(st.export_csv(tmp_path / f"{name}.csv").read_text())
    assert texts[0] == texts[1] == texts[2]
    assert texts[0].count("\n") == 11  # header + 10 rows
    # the histories sent back are the ones a re-flight gives, to the bit
    assert kept[0] == {} and set(kept[1]) == set(kept[2]) == {0, 1, 2}
    for i in range(3):
        times, errors = error_history(spec, i)
        for k in (1, 2):
            assert np.array_equal(kept[k][i][0], times)
            assert np.array_equal(kept[k][i][1], errors)


def test_worst_case_and_subset_are_the_same_on_one_two_workers_and_dask(dask_address
                                                                        ) -> None:
    # issue 31 "Done when": determinism on 1 / 2 workers / Dask as for campaigns. Each
    # CMA-ES generation and each Markov-chain step is one batch on the executor, and the
    # linear surrogate runs in this process: the same seed gives the same flights, the
    # same trace and the same estimate to the last digit wherever the flights run
    from flexlv.campaigns.rare_events import failure_probability
    from flexlv.campaigns.worst_case import worst_case_search

    spec = small_spec(runs=2, t_final=20.0)
    searches, estimates = [], []
    for kw in ({"workers": 1}, {"workers": 2}, {"scheduler": dask_address}):
        wc = worst_case_search(spec, budget=6, seed=1, linear_budget=30, **kw)
        searches.append((wc.trace.values.tolist(), wc.trace.points.tolist(),
                         wc.linear["worst_growth_per_s"]))
        sub = failure_probability(spec, samples_per_level=10, seed=1, max_levels=3, **kw)
        estimates.append((sub.probability, sub.evaluations, sub.samples.tolist()))
    assert searches[0] == searches[1] == searches[2]
    assert estimates[0] == estimates[1] == estimates[2]
    assert len(searches[0][0]) == 6 and estimates[0][1] >= 10


@pytest.mark.slow
def test_killed_campaign_resumes_without_losing_or_repeating_runs(tmp_path: Path) -> None:
    # issue "Done when": kill a campaign mid-way (SIGKILL of the driver), resume it, and get
    # the same runs.csv as an uninterrupted campaign, no run lost or repeated
    # 24 runs: enough that the kill (after >= 6 stored) lands mid-campaign with work left
    args = ["montecarlo", "--runs", "24", "--spread", "0.3", "--seed", "2", "--workers", "2",
            "--envelope-runs", "0"]
    env = dict(os.environ, MPLBACKEND="Agg")
    killed = tmp_path / "killed"
    proc = subprocess.Popen([*COMMAND, *args, "--out", str(killed)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    db = killed / "campaign.sqlite"
    deadline = time.monotonic() + 120.0
    rows = 0
    while time.monotonic() < deadline and proc.poll() is None:
        if db.exists():
            try:
                with sqlite3.connect(db, timeout=1.0) as con:
                    rows = con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
            except sqlite3.Error:
                rows = 0
            if rows >= 6:
                break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)  # the driver and its workers
    proc.wait()
    assert 6 <= rows < 24, rows
    resumed = subprocess.run([*COMMAND, *args, "--resume", "--out", str(killed)], env=env,
                             capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    fresh = tmp_path / "fresh"
    done = subprocess.run([*COMMAND, *args, "--out", str(fresh)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    a = (killed / "runs.csv").read_text()
    assert a == (fresh / "runs.csv").read_text()
    index = [int(line.split(",")[0]) for line in a.splitlines()[1:]]
    assert index == list(range(24))
