"""Faults a hostile run provokes (issue 30, item 6), each made to happen here: a store whose
disk fills mid-campaign, an ``--out`` on a read-only file system, results that cannot be
written after the work, a malformed scheduler address, worker processes killed as they
start. The guarantees checked are the README's: one line on stderr and no traceback; exit
status 2 for what the user gives (an unwritable ``--out``, a bad address) and 3 for a job
the machine stopped (a full disk, workers that cannot start); every committed run kept; the
folder still that job's, so the same command without ``--resume`` is refused there and with
``--resume`` finishes the campaign.

The disk fills in two ways: a real 256-KB tmpfs where this machine lets the test mount one
(root with CAP_SYS_ADMIN, as the CI machine), and everywhere SQLite's own page limit
(``PRAGMA max_page_count``), which fails a write with SQLITE_FULL ("database or disk is
full"), the result code a full disk gives (sqlite.org/rescode.html#full).
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from cli_helpers import run_cli, run_in_process
from flexlv.campaigns.execution import WorkerStartError, execute
from flexlv.campaigns.store import CampaignStore, StoreWriteError
from flexlv.errors import JobStoppedError

TESTS_DIR = str(Path(__file__).resolve().parents[1])
if TESTS_DIR not in sys.path:
    sys.path.insert(0, TESTS_DIR)

import campaign_fakes  # noqa: E402
from campaign_fakes import fake_run, flaky_run  # noqa: E402

RUNS = 12
MC = ("montecarlo", "--runs", str(RUNS), "--spread", "0.05", "--workers", "1")


def _one_line(err: str, *needles: str, progress: bool = False) -> str:
    """The single ``error:`` line of stderr: nothing else (no traceback) but, with
    ``progress``, the progress bar of the runs flown before the fault."""
    assert "Traceback" not in err, err
    lines = err.strip().splitlines()
    if progress:
        assert all(line.startswith("runs ") for line in lines[:-1]), err
        lines = lines[-1:]
    message = "\n".join(lines)
    assert message.startswith("error:") and "\n" not in message, err
    for n in needles:
        assert n in message, (n, message)
    return message


def _stored(path: Path) -> list[dict]:
    conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return [json.loads(r[0]) for r in conn.execute("SELECT record FROM runs ORDER BY idx")]
    finally:
        conn.close()


@pytest.fixture
def page_limited_sqlite(monkeypatch):
    """Every writable SQLite connection limited to ``limit[0]`` pages of 4 KB (None: no
    limit): the store's disk is full past that."""
    limit: list[int | None] = [None]
    real = sqlite3.connect

    def connect(database, *args, **kwargs):
        conn = real(database, *args, **kwargs)
        if limit[0] is not None and "mode=ro" not in str(database):
            conn.execute(f"PRAGMA max_page_count = {int(limit[0])}")
        return conn

    monkeypatch.setattr(sqlite3, "connect", connect)
    return limit


def test_a_store_that_fills_mid_campaign_keeps_its_runs_and_resumes(tmp_path,
                                                                     page_limited_sqlite
                                                                     ) -> None:
    out = tmp_path / "mc"
    page_limited_sqlite[0] = 5  # 20 KB: the schema (3 pages) and a few runs
    code, _, err = run_in_process(*MC, "--out", str(out))
    assert code == 3, err
    message = _one_line(err, "campaign.sqlite", "cannot write the campaign store",
                        "disk is full", "--resume", progress=True)
    kept = _stored(out / "campaign.sqlite")
    assert 0 < len(kept) < RUNS, len(kept)
    assert f"the {len(kept)} runs committed are kept" in message
    # the folder is still this job's: a second start is refused, --resume finishes it
    page_limited_sqlite[0] = None
    code, _, err = run_in_process(*MC, "--out", str(out))
    assert code == 2 and "--overwrite" in _one_line(err, "already holds")
    code, _, err = run_in_process(*MC, "--resume", "--out", str(out))
    assert code == 0, err
    after = _stored(out / "campaign.sqlite")
    assert [r["index"] for r in after] == list(range(RUNS))
    assert after[:len(kept)] == kept  # no committed run lost or re-flown differently
    assert (out / "runs.csv").read_text().count("\n") == RUNS + 1


def test_the_store_refuses_a_full_disk_by_name_and_counts_what_it_kept(tmp_path,
                                                                       page_limited_sqlite
                                                                       ) -> None:
    """The API's view of the same fault: :class:`StoreWriteError` (a JobStoppedError),
    the failed transaction left nothing behind, the earlier ones all there."""
    page_limited_sqlite[0] = 6
    path = tmp_path / "s.sqlite"
    added = 0
    with CampaignStore.open(path, {"seed": 1}) as st, pytest.raises(StoreWriteError) as info:
        for i in range(500):
            st.add(fake_run({"seed": 1}, i) | {"pad": "x" * 1500})
            added += 1
    assert isinstance(info.value, JobStoppedError)
    assert info.value.committed == added > 0
    assert [r["index"] for r in _stored(path)] == list(range(added))


def _can_mount() -> bool:
    if sys.platform != "linux" or shutil.which("mount") is None:
        return False
    probe = Path("/tmp") / f"flexlv-mount-probe-{time.monotonic_ns()}"
    probe.mkdir()
    try:
        ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(probe)],
                            capture_output=True, check=False).returncode == 0
        if ok:
            subprocess.run(["umount", str(probe)], check=False)
        return ok
    finally:
        probe.rmdir()


MOUNT = _can_mount()
needs_mount = pytest.mark.skipif(not MOUNT, reason="this machine does not let the test mount "
                                 "a tmpfs (root with CAP_SYS_ADMIN); the page-limit tests "
                                 "above make the same fault")


@pytest.fixture
def tmpfs(tmp_path):
    """A mount point with a 96-KB tmpfs on it (unmounted after the test): the store's WAL
    index (32 KB) and a few runs."""
    point = tmp_path / "fs"
    point.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=96k", "tmpfs", str(point)],
                   check=True)
    try:
        yield point
    finally:
        subprocess.run(["umount", "-l", str(point)], check=False)


@needs_mount
def test_a_real_disk_that_fills_mid_campaign(tmpfs) -> None:
    """The hostile run's case: `flexlv montecarlo` on a full tmpfs (the process as a
    user starts it). Before: a sqlite3.OperationalError traceback, exit 1."""
    out = tmpfs / "mc"
    proc = run_cli(*MC[:2], "24", *MC[3:], "--out", str(out), timeout=300)
    assert proc.returncode == 3, proc.stderr[-2000:]
    _one_line(proc.stderr, "cannot write the campaign store", "--resume", progress=True)
    kept = _stored(out / "campaign.sqlite")
    assert kept and len(kept) < 24
    refused = run_cli(*MC[:2], "24", *MC[3:], "--out", str(out))
    assert refused.returncode == 2 and "already holds" in refused.stderr
    subprocess.run(["mount", "-o", "remount,size=16m", str(tmpfs)], check=True)
    proc = run_cli(*MC[:2], "24", *MC[3:], "--resume", "--out", str(out), timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    after = _stored(out / "campaign.sqlite")
    assert len(after) == 24 and after[:len(kept)] == kept


@needs_mount
def test_out_on_a_read_only_file_system_is_one_line(tmpfs) -> None:
    """Before: an OSError [Errno 30] traceback, exit 1, for both commands."""
    (tmpfs / "out").mkdir()
    subprocess.run(["mount", "-o", "remount,ro", str(tmpfs)], check=True)
    for args in (("simulate",), MC):
        proc = run_cli(*args, "--out", str(tmpfs / "out"))
        assert proc.returncode == 2, proc.stderr
        _one_line(proc.stderr, f"--out {tmpfs / 'out'}", "cannot write in the folder",
                  "Read-only file system")


def test_an_unwritable_out_is_refused_before_any_work(tmp_path, monkeypatch) -> None:
    """The same refusal where no file system can be mounted: the folder's first write (the
    job's manifest) fails as on a read-only file system."""
    out = tmp_path / "ro"
    out.mkdir()
    real = Path.write_text

    def write_text(self, *args, **kwargs):
        if self.parent == out:
            raise OSError(errno.EROFS, "Read-only file system", str(self))
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", write_text)
    started = time.perf_counter()
    code, _, err = run_in_process("simulate", "--out", str(out))
    assert code == 2
    _one_line(err, "cannot write in the folder", "Read-only file system")
    assert time.perf_counter() - started < 5.0  # refused before the flight (about 1 s)
    assert list(out.iterdir()) == []


def test_results_that_cannot_be_written_after_the_work_stop_the_job(tmp_path,
                                                                    monkeypatch) -> None:
    """The disk fills between the claim and the results: one line, exit 3."""
    import flexlv.plots.flight as plots

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(plots, "save_figure", full)
    code, _, err = run_in_process("simulate", "--rigid", "--out", str(tmp_path / "s"))
    assert code == 3, err
    _one_line(err, "cannot write results", "No space left on device")


@pytest.mark.parametrize("address", ["not a url", "tcp://", "tcp://127.0.0.1",
                                     "tcp://127.0.0.1:port", "http://127.0.0.1:8786",
                                     "tcp://127.0.0.1:99999"])
def test_a_malformed_scheduler_address_is_one_line_before_anything(tmp_path,
                                                                   address) -> None:
    """Before: exit 2 but the progress bar drawn and, 30 s later, a Client.__del__
    traceback. Now refused before a client is made (well under the 15-s connect
    timeout), nothing else on stderr, no store created."""
    started = time.perf_counter()
    code, _, err = run_in_process(*MC, "--scheduler", address, "--out", str(tmp_path))
    assert code == 2
    _one_line(err, f"--scheduler {address}", "tcp://HOST:PORT")
    assert time.perf_counter() - started < 10.0
    assert not (tmp_path / "campaign.sqlite").exists()


@pytest.fixture
def workers_import_fakes(monkeypatch):
    """tests/ on the workers' PYTHONPATH, so that they import ``campaign_fakes``."""
    old = os.environ.get("PYTHONPATH", "")
    monkeypatch.setenv("PYTHONPATH", TESTS_DIR + (os.pathsep + old if old else ""))


def test_workers_killed_as_the_pool_starts_and_while_running(tmp_path,
                                                             workers_import_fakes) -> None:
    """Five worker processes die as they start (an operator's kills, the OOM killer) and
    one run kills its worker every time it runs: the pool is started again each time, the
    killing run is retried ``max_retries`` times alone and then recorded as ``error``, and
    every other run equals the clean campaign. Before: 'campaign worker processes could
    not start' (three consecutive starts), a traceback."""
    markers = tmp_path / "markers"
    markers.mkdir()
    spec = {"seed": 9, "crash_on": [4], "crash_times": 99, "marker_dir": str(markers)}
    got: dict[int, dict] = {}

    def keep(record: dict) -> None:
        got[record["index"]] = record

    execute(flaky_run, spec, range(16), on_result=keep, workers=2, max_retries=2,
            initializer=campaign_fakes.dies_on_start, initargs=(str(markers), 5))
    assert len(list(markers.glob("start-*"))) == 5  # all five start deaths happened
    assert sorted(got) == list(range(16))
    assert got[4]["status"] == "error" and "died 3 times" in got[4]["cause"]
    assert all(json.dumps(got[i]) == json.dumps(fake_run(spec, i)) for i in got if i != 4)


def test_workers_that_never_start_stop_the_job_by_name(tmp_path, workers_import_fakes,
                                                        monkeypatch) -> None:
    """Workers killed at every start: after the consecutive attempts (8 in use, about 10 s
    of pauses; 3 here, to keep the test short) a WorkerStartError, the job stopped."""
    import flexlv.campaigns.execution as execution

    monkeypatch.setattr(execution, "POOL_START_ATTEMPTS", 3)
    markers = tmp_path / "markers"
    markers.mkdir()
    with pytest.raises(WorkerStartError) as info:
        execute(fake_run, {"seed": 1}, range(4), on_result=lambda r: None, workers=2,
                initializer=campaign_fakes.dies_on_start, initargs=(str(markers), 10_000))
    assert isinstance(info.value, JobStoppedError)
    assert "could not start" in str(info.value) and "3 attempts" in str(info.value)
