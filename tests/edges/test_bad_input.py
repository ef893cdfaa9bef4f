"""Regression tests for bad input (issue 13, the cases fixed so far): each gives one clear
message naming the input and exit status 2 (CLI) or a ValueError/TypeError naming the
argument (Python), never a traceback or a silently wrong result."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from cli_helpers import run_in_process
from flexlv.campaigns.spec import CampaignSpec, Dispersion
from flexlv.errors import VehicleFileError
from flexlv.flight.simulate import SimulationOptions, simulate
from flexlv.model.vehicle import load_vehicle
from flexlv.report.jsonfile import json_text


def _clear(code: int, err: str, *needles: str) -> None:
    assert code == 2, err
    assert "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)


def test_linearize_after_burnout_is_refused(tmp_path: Path) -> None:
    code, _, err = run_in_process("linearize", "--times", "170", "--out", str(tmp_path))
    _clear(code, err, "--times 170", "165")


def test_a_negative_seed_is_refused(tmp_path: Path) -> None:
    code, _, err = run_in_process("montecarlo", "--seed", "-1", "--runs", "2", "--spread",
                                  "0.1", "--out", str(tmp_path))
    _clear(code, err, "--seed")
    assert not (tmp_path / "campaign.sqlite").exists()


@pytest.mark.parametrize("bad", ["seed = 1.5", "seed = -3", "runs = 1.5", "runs = 0",
                                 "t_final_s = -1.0", "t_final_s = nan",
                                 'vehicle = "nosuch"', 'filter = "nosuch"', "bogus = 1"])
def test_campaign_file_numbers_are_checked(tmp_path: Path, bad: str) -> None:
    # issue 13: these gave tracebacks (t_final_s), runs stored as error (filter) or a
    # silently truncated value (1.5); each is refused naming the file and the field
    f = tmp_path / "c.toml"
    key = bad.split(" =")[0]
    f.write_text("[campaign]\n" + bad + "\n" + ("" if key == "runs" else "runs = 2\n")
                 + '[[dispersion]]\nname = "thrust"\nhalf_width = 0.01\n')
    code, _, err = run_in_process("montecarlo", "--campaign", str(f), "--out",
                                  str(tmp_path / "o"))
    _clear(code, err, "c.toml", f"campaign.{key}")
    assert not (tmp_path / "o" / "campaign.sqlite").exists()


def test_a_campaign_file_that_is_a_folder_or_too_deep_is_refused(tmp_path: Path) -> None:
    code, _, err = run_in_process("montecarlo", "--campaign", str(tmp_path), "--out",
                                  str(tmp_path / "o"))
    _clear(code, err, "not a campaign file")
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 2000 + "]" * 2000 + "\n")
    code, _, err = run_in_process("montecarlo", "--campaign", str(deep), "--out",
                                  str(tmp_path / "o2"))
    _clear(code, err, "nested too deeply")


def test_a_vehicle_file_nested_too_deeply_is_refused(tmp_path: Path) -> None:
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 2000 + "]" * 2000 + "\n")
    with pytest.raises(VehicleFileError, match="nested too deeply"):
        load_vehicle(deep)
    code, _, err = run_in_process("check", "--vehicle", str(deep))
    _clear(code, err, "deep.toml", "nested too deeply")


def test_resume_without_a_store_is_refused(tmp_path: Path) -> None:
    code, _, err = run_in_process("montecarlo", "--resume", "--runs", "2", "--spread", "0.1",
                                  "--out", str(tmp_path))
    _clear(code, err, "--resume", "no campaign.sqlite")


def test_more_workers_than_cores_or_runs_are_capped_and_said(tmp_path: Path) -> None:
    from flexlv.campaigns.execution import default_workers

    code, out, err = run_in_process("montecarlo", "--workers", "1000", "--runs", "2",
                                    "--spread", "0.05", "--envelope-runs", "0", "--out",
                                    str(tmp_path))
    assert code == 0, err
    n = min(default_workers(), 2)
    assert f"--workers 1000 capped at {n}" in err
    assert f"on {n} workers" in out


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"t_final": -5.0}, "t_final"), ({"wind_knots": math.nan}, "wind_knots"),
    ({"substeps": "2"}, "substeps"), ({"substeps": 0}, "substeps"),
    ({"max_rate_deg_s": 0.0}, "max_rate_deg_s"), ({"bending_filter": 3}, "bending_filter"),
])
def test_simulation_options_name_the_bad_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=f"SimulationOptions.{field}"):
        SimulationOptions(**kwargs)


def test_simulate_names_a_wrong_options_argument() -> None:
    with pytest.raises(TypeError, match="options"):
        simulate("falcon9", options="fast")


@pytest.mark.parametrize(("kwargs", "field"), [
    ({"runs": "5"}, "runs"), ({"seed": 1.5}, "seed"), ({"seed": -1}, "seed"),
    ({"substeps": 2.0}, "substeps"),
])
def test_campaign_spec_names_the_bad_field(kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        CampaignSpec(**kwargs)


@pytest.mark.parametrize("disp", [
    dict(name="inertia", distribution="list", values=(-2.0,)),
    dict(name="thrust", distribution="list", values=(0.1, -1.0)),
    dict(name="mode_frequencies", distribution="normal", sigma=0.5),
])
def test_scale_dispersions_that_could_turn_a_quantity_negative_are_refused(disp) -> None:
    with pytest.raises(ValueError, match="positive"):
        Dispersion(**disp)


def test_json_outputs_are_strict_json(tmp_path: Path) -> None:
    text = json_text({"a": math.nan, "b": [math.inf, 1.0], "c": {"d": -math.inf}})
    assert json.loads(text) == {"a": None, "b": [None, 1.0], "c": {"d": None}}
    # an ok flight has no onset: summary.json says null, not the bare token NaN
    code, _, err = run_in_process("simulate", "--rigid", "--t-final", "2", "--out",
                                  str(tmp_path))
    assert code == 0, err
    raw = (tmp_path / "summary.json").read_text()
    assert "NaN" not in raw and json.loads(raw)["onset_s"] is None


def _falcon9_with(tmp_path: Path, name: str, **control) -> Path:
    import tomllib

    import tomli_w

    from flexlv.model.vehicle import resolve_vehicle_path

    data = tomllib.loads(resolve_vehicle_path("falcon9").read_text())
    for dotted, value in control.items():
        section, key = dotted.split("__")
        data[section][key] = value
    path = tmp_path / name
    path.write_text(tomli_w.dumps(data))
    return path


def test_a_flight_computer_too_slow_for_its_filters_is_refused_at_check(tmp_path) -> None:
    path = _falcon9_with(tmp_path, "fc3.toml", control__flight_computer_rate_hz=3.0)
    code, _, err = run_in_process("check", "--vehicle", str(path))
    _clear(code, err, "fc3.toml", "filters[0]", "Nyquist")


def test_a_flight_that_would_not_fit_in_memory_is_refused_at_check(tmp_path) -> None:
    path = _falcon9_with(tmp_path, "fc10k.toml", control__flight_computer_rate_hz=10000.0,
                         fuel_schedule__burn_time_s=3600.0)
    code, _, err = run_in_process("check", "--vehicle", str(path))
    _clear(code, err, "control.flight_computer_rate_hz", "36,000,000 samples")


def test_a_modes_file_that_is_not_a_regular_file_is_refused(tmp_path: Path) -> None:
    import os

    fifo = tmp_path / "modes.fifo"
    os.mkfifo(fifo)
    path = _falcon9_with(tmp_path, "v.toml")
    text = path.read_text()
    start = text.index("[modes]")
    end = text.find("\n[", start + 1)
    block = ('[modes]\nsource = "file"\nfile = "modes.fifo"\ndamping = [0.0145, 0.0147]\n')
    path.write_text(text[:start] + block + (text[end + 1:] if end != -1 else ""))
    code, _, err = run_in_process("check", "--vehicle", str(path))
    _clear(code, err, "modes.fifo")


@pytest.mark.parametrize("content", [b"\x00garbage" * 100, b"SQLite format 3\x00" + b"x" * 50])
def test_a_damaged_store_is_refused_and_left_untouched(tmp_path: Path, content: bytes) -> None:
    store = tmp_path / "campaign.sqlite"
    store.write_bytes(content)
    code, _, err = run_in_process("montecarlo", "--resume", "--runs", "2", "--spread", "0.1",
                                  "--out", str(tmp_path))
    _clear(code, err, "campaign.sqlite", "not a readable flexlv campaign store")
    # the store is checked before the progress bar is drawn: the error line only
    assert err.strip().startswith("error:") and "\n" not in err.strip(), err
    assert store.read_bytes() == content


def test_a_store_of_another_schema_is_refused_and_left_untouched(tmp_path: Path) -> None:
    import sqlite3

    store = tmp_path / "campaign.sqlite"
    conn = sqlite3.connect(store)
    conn.execute("CREATE TABLE other (x)")
    conn.commit()
    conn.close()
    before = store.read_bytes()
    code, _, err = run_in_process("montecarlo", "--resume", "--runs", "2", "--spread", "0.1",
                                  "--out", str(tmp_path))
    _clear(code, err, "no meta and runs tables")
    assert store.read_bytes() == before


def test_an_unreachable_scheduler_is_one_message_and_no_store(tmp_path: Path) -> None:
    code, _, err = run_in_process("montecarlo", "--scheduler", "tcp://127.0.0.1:1", "--runs",
                                  "2", "--spread", "0.1", "--out", str(tmp_path))
    _clear(code, err, "--scheduler tcp://127.0.0.1:1", "cannot connect")
    assert not (tmp_path / "campaign.sqlite").exists()


def test_runs_that_raised_are_counted_apart_and_flown_again_on_resume(tmp_path: Path) -> None:
    from flexlv.campaigns.campaign import campaign_inputs, run_campaign
    from flexlv.campaigns.execution import error_record
    from flexlv.campaigns.spec import paper_dispersions
    from flexlv.campaigns.store import CampaignStore

    spec = CampaignSpec(runs=3, seed=2, dispersions=paper_dispersions(0.05), t_final_s=5.0)
    store = tmp_path / "campaign.sqlite"
    with CampaignStore.open(store, spec.to_dict(), campaign_inputs(spec)) as st:
        st.add(error_record(1, "RuntimeError: worker lost"))
    res = run_campaign(spec, store, resume=True, check_step=False)
    assert [r["status"] for r in res.records] == ["ok", "ok", "ok"]
    # and a summary with an error counts it apart, naming the first one
    from flexlv.campaigns.campaign import CampaignResult

    mixed = CampaignResult(spec=spec, records=(res.records[0], error_record(1, "boom"),
                                               res.records[2]))
    summary = mixed.summary()
    assert summary["error"] == 1 and summary["diverged"] == 0 and summary["stable"] == 2
    assert summary["first_error"] == "run 1: boom"


def test_a_second_campaign_on_a_held_store_is_refused(tmp_path: Path) -> None:
    from flexlv.campaigns.campaign import store_lock

    with store_lock(tmp_path / "campaign.sqlite"):  # a campaign running on this store
        code, _, err = run_in_process("montecarlo", "--runs", "2", "--spread", "0.1",
                                      "--workers", "2", "--out", str(tmp_path))
    _clear(code, err, "a campaign is running in this folder")
    assert not (tmp_path / "campaign.sqlite").exists()


def test_a_failed_write_reports_its_own_cause_not_a_rollback_error(tmp_path: Path) -> None:
    # SQLite rolls a transaction back by itself after some errors (a full disk); the
    # store's own ROLLBACK must not then raise "cannot rollback" over the real cause
    import sqlite3

    from flexlv.campaigns.store import CampaignStore

    with CampaignStore.open(tmp_path / "s.sqlite", {"a": 1}) as st:
        st.add({"index": 0, "status": "ok"})

        class Boom(sqlite3.OperationalError):
            pass

        real = st._conn

        class Conn:
            """The store's connection, failing its insert as a full disk would, after
            SQLite has already rolled back."""

            in_transaction = False
            total_changes = 0

            def execute(self, sql, *args):
                if sql.startswith("ROLLBACK"):
                    raise sqlite3.OperationalError("cannot rollback - no transaction is active")
                return real.execute(sql, *args) if sql.startswith("SELECT") else None

            def executemany(self, *args):
                raise Boom("database or disk is full")

        st._conn = Conn()
        with pytest.raises(Boom, match="disk is full"):
            st.add({"index": 1, "status": "ok"})
        st._conn = real


# -- what a store was made from -----------------------------------------------------------
def _vehicle_with_modes_file(tmp_path: Path) -> Path:
    """A Falcon 9 copy whose modes come from the bundled example modes file (copied)."""
    import shutil

    from flexlv.model.vehicle import resolve_vehicle_path

    src = resolve_vehicle_path("falcon9")
    shutil.copy(src.parent / "modes" / "example_modes.toml", tmp_path / "modes.toml")
    text = src.read_text(encoding="utf-8")
    start = text.index("\n[modes]")
    end = text.index("\n[", start + 1)
    block = '\n[modes]\nsource = "file"\nfile = "modes.toml"\ndamping = [0.0145, 0.0147]\n'
    vehicle = tmp_path / "vehicle.toml"
    vehicle.write_text(text[:start] + block + text[end:], encoding="utf-8")
    return vehicle


@pytest.mark.parametrize("edited", ["vehicle", "modes"])
def test_resume_after_an_input_file_changed_is_refused_naming_it(tmp_path: Path,
                                                                 edited: str) -> None:
    # issue 13: --resume after the vehicle file was edited mixed two vehicles in one
    # runs.csv; the store records each input file's SHA-256 and refuses the changed one
    from flexlv.campaigns.campaign import run_campaign
    from flexlv.campaigns.spec import paper_dispersions
    from flexlv.campaigns.store import CampaignMismatchError

    vehicle = _vehicle_with_modes_file(tmp_path)
    spec = CampaignSpec(vehicle=str(vehicle), runs=2, dispersions=paper_dispersions(0.1),
                        t_final_s=2.0)
    store = tmp_path / "out" / "campaign.sqlite"
    run_campaign(spec, store, check_step=False)
    run_campaign(spec, store, resume=True, check_step=False)  # unchanged: accepted
    target = vehicle if edited == "vehicle" else tmp_path / "modes.toml"
    target.write_text(target.read_text(encoding="utf-8") + "\n# edited\n", encoding="utf-8")
    with pytest.raises(CampaignMismatchError, match=f"{edited} file: .*changed"):
        run_campaign(spec, store, resume=True, check_step=False)


def test_resume_of_a_store_without_input_records_is_refused(tmp_path: Path) -> None:
    from flexlv.campaigns.campaign import run_campaign
    from flexlv.campaigns.spec import paper_dispersions
    from flexlv.campaigns.store import CampaignMismatchError, CampaignStore

    spec = CampaignSpec(runs=2, dispersions=paper_dispersions(0.1), t_final_s=2.0)
    store = tmp_path / "campaign.sqlite"
    CampaignStore.open(store, spec.to_dict()).close()  # as an older flexlv made it
    with pytest.raises(CampaignMismatchError, match="records no input files"):
        run_campaign(spec, store, resume=True, check_step=False)


def test_resume_after_the_campaign_file_changed_is_refused(tmp_path: Path) -> None:
    camp = tmp_path / "c.toml"
    camp.write_text('[campaign]\nruns = 2\nt_final_s = 2.0\n[[dispersion]]\nname = "thrust"\n'
                    'half_width = 0.01\n')
    out = tmp_path / "o"
    code, _, err = run_in_process("montecarlo", "--campaign", str(camp), "--envelope-runs",
                                  "0", "--out", str(out))
    assert code == 0, err
    camp.write_text(camp.read_text() + "# a comment changes the file, not the spec\n")
    code, _, err = run_in_process("montecarlo", "--campaign", str(camp), "--resume",
                                  "--envelope-runs", "0", "--out", str(out))
    _clear(code, err, "campaign file", "changed since the store was made")


# -- one job per output folder ------------------------------------------------------------
def test_out_holding_another_jobs_results_is_refused_unless_overwrite(tmp_path: Path) -> None:
    # issue 13: --out already holding another job's results was overwritten silently and
    # old and new files mixed
    out = tmp_path / "o"
    code, _, err = run_in_process("modes", "--out", str(out))
    assert code == 0, err
    made = json.loads((out / "flexlv-job.json").read_text())
    assert made["command"] == "modes" and made["status"] == "complete"
    assert "modes.json" in made["files"]
    code, _, err = run_in_process("simulate", "--rigid", "--out", str(out))
    _clear(code, err, f"--out {out}", "flexlv modes", "--overwrite")
    assert not (out / "summary.json").exists()
    (out / "notes.txt").write_text("mine")  # a file no flexlv job made is kept
    code, _, err = run_in_process("simulate", "--rigid", "--overwrite", "--out", str(out))
    assert code == 0, err
    names = {p.name for p in out.iterdir()}
    assert "summary.json" in names and "notes.txt" in names
    assert not names & {"modes.json", "modes.csv", "bending_shapes.png"}  # nothing mixed
    assert json.loads((out / "flexlv-job.json").read_text())["command"] == "simulate"


def test_out_holding_files_of_no_flexlv_job_is_refused(tmp_path: Path) -> None:
    (tmp_path / "thesis.tex").write_text("x")
    code, _, err = run_in_process("modes", "--out", str(tmp_path))
    _clear(code, err, "already holds 1 other entries (thesis.tex)")


def test_overwrite_of_an_unfinished_job_removes_what_it_wrote(tmp_path: Path) -> None:
    from flexlv.cli.outdir import claim_output_folder

    (tmp_path / "keep.txt").write_text("x")
    claim_output_folder(tmp_path, "simulate", overwrite=True)  # keep.txt was there before
    (tmp_path / "timeseries.csv").write_text("partial")  # then the job stopped
    claim_output_folder(tmp_path, "modes", overwrite=True)
    assert {p.name for p in tmp_path.iterdir()} == {"keep.txt", "flexlv-job.json"}


def test_resume_of_another_commands_folder_is_refused(tmp_path: Path) -> None:
    from flexlv.cli.outdir import OutputFolderError, claim_output_folder, finish_output_folder

    claim_output_folder(tmp_path, "robustness")
    (tmp_path / "campaign.sqlite").write_bytes(b"")
    finish_output_folder(tmp_path)
    with pytest.raises(OutputFolderError, match="flexlv robustness"):
        claim_output_folder(tmp_path, "montecarlo", resume=True)


def test_campaign_figures_without_factor_columns_or_rows(tmp_path: Path) -> None:
    # issue 13: a campaign whose dispersions give no factor column (none at all), or a
    # frame without runs, raised IndexError in plots/campaign.py; one whose runs all raised
    # (no metric columns, as here) a KeyError. The figures drawn must hold the frame's
    # values: the outcome against the run index, the stable runs' metric histogram
    import numpy as np
    import pandas as pd

    from flexlv.core.outputs import METRIC_NAMES
    from flexlv.plots.campaign import plot_metric_histograms, plot_outcome_scatter
    from flexlv.plots.flight import save_figure

    plain = pd.DataFrame({"index": [0, 1], "status": ["ok", "diverged"],
                          "max_pitch_error_deg": [0.2, 40.0]})
    for df in (plain, plain.iloc[:0]):
        ok = df["status"] == "ok"
        fig = plot_outcome_scatter(df)
        ax = fig.axes[0]
        stable, diverged = (c.get_offsets() for c in ax.collections[:2])
        run = df["index"].to_numpy(float)
        np.testing.assert_array_equal(np.reshape(stable, (-1, 2)),
                                      np.column_stack([run[ok], run[ok]]))
        np.testing.assert_array_equal(np.reshape(diverged, (-1, 2)),
                                      np.column_stack([run[~ok], run[~ok]]))
        assert ax.get_xlabel() == "run" == ax.get_ylabel()
        assert fig._suptitle.get_text() == (
            f"Outcome of {len(df)} runs: {int(ok.sum())} stable, {int((~ok).sum())} diverged")
        save_figure(fig, str(tmp_path / "scatter.png"))

        fig = plot_metric_histograms(df)
        counts = {a.get_xlabel(): sum(b.get_height() for b in a.patches) for a in fig.axes}
        assert set(counts) == set(METRIC_NAMES)
        # the one stable run's 0.2 deg in its metric's histogram, nothing elsewhere
        assert counts == {n: float(ok.sum()) if n == "max_pitch_error_deg" else 0
                          for n in METRIC_NAMES}
        if ok.any():
            ax = next(a for a in fig.axes if a.get_xlabel() == "max_pitch_error_deg")
            lo = min(b.get_x() for b in ax.patches)
            hi = max(b.get_x() + b.get_width() for b in ax.patches)
            assert lo <= 0.2 <= hi  # the diverged run's 40 deg is not drawn
            assert hi < 40.0
        assert fig._suptitle.get_text() == f"Metrics of the {int(ok.sum())} stable runs"
        save_figure(fig, str(tmp_path / "hist.png"))
        assert (tmp_path / "scatter.png").stat().st_size > 0
        assert (tmp_path / "hist.png").stat().st_size > 0


@pytest.mark.parametrize("kwargs,needle", [({"vehicle": "nosuch"}, "nosuch"),
                                           ({"bending_filter": "nosuch"}, "nosuch")])
def test_a_campaign_of_a_missing_vehicle_or_filter_is_refused_before_flying(
        tmp_path: Path, kwargs: dict, needle: str) -> None:
    # issue 13: run_campaign(CampaignSpec(vehicle="nosuch")) silently returned only error
    # records (and a bad filter flew every run into an error); both are refused up front
    from flexlv.campaigns.campaign import run_campaign

    spec = CampaignSpec(runs=2, t_final_s=1.0, **kwargs)
    with pytest.raises(VehicleFileError, match=needle):
        run_campaign(spec, tmp_path / "campaign.sqlite", check_step=False)
    assert not (tmp_path / "campaign.sqlite").exists()


@pytest.mark.parametrize("command, extra, named", [
    ("montecarlo", ["--runs", "1000"], "--runs"),
    ("montecarlo", ["--filter", "notch", "--seed", "3"], "--filter, --seed"),
    ("screen", ["--spread", "0.2"], "--spread"),
])
def test_options_a_campaign_file_sets_are_refused_not_ignored(tmp_path: Path, command: str,
                                                               extra: list[str],
                                                               named: str) -> None:
    # with --campaign the file sets vehicle, filter, runs, spread and seed: an option given
    # beside it used to be ignored silently (a campaign of the file's 2 runs for --runs
    # 1000); it is refused, named, before any run flies
    f = tmp_path / "c.toml"
    f.write_text('[campaign]\nruns = 2\n[[dispersion]]\nname = "thrust"\nhalf_width = 0.01\n')
    code, _, err = run_in_process(command, "--campaign", str(f), *extra, "--out",
                                  str(tmp_path / "o"))
    _clear(code, err, named, "c.toml")
    assert not (tmp_path / "o").exists()
