"""Monte-Carlo campaigns: :func:`run_campaign` (local workers or Dask, the store, resume),
:class:`CampaignResult`, the store lock and the step check.

A campaign is a :class:`~flexlv.campaigns.spec.CampaignSpec`. Run ``i`` draws its factors from
the random stream ``numpy.random.default_rng(SeedSequence([seed, i]))`` and flies the
nonlinear flexible vehicle with them (:func:`flexlv.campaigns.runs.run_member`): its record
depends on ``(spec, i)`` only, never on the worker, the order or the machine. Execution
and the on-disk store live in :mod:`flexlv.campaigns.execution` and
:mod:`flexlv.campaigns.store`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fcntl
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from flexlv.core.outputs import METRIC_NAMES
from flexlv.errors import FlexlvInputError
from flexlv.flight.outcome import Outcome
from flexlv.model.prepared import Vehicle
from flexlv.validation import checked_arguments, count_argument

if TYPE_CHECKING:
    pass
from flexlv.campaigns.execution import WorkerPool, execute
from flexlv.campaigns.factors import corner_factors
from flexlv.campaigns.runs import (
    ENVELOPE_RUNS,
    ERROR_HISTORY,
    KEEP_HISTORIES,
    campaign_flight_computer,
    campaign_shape,
    campaign_vehicle,
    error_history,
    register_vehicle,
    run_member,
    seed_worker,
    warm_up,
)
from flexlv.campaigns.sensitivity import sensitivity_record
from flexlv.campaigns.spec import CampaignSpec
from flexlv.campaigns.statistics import DEFAULT_PERCENTILES, summary_statistics
from flexlv.campaigns.store import CampaignStore, input_record
from flexlv.display import summary_html


def stable_error_histories(result: CampaignResult, max_runs: int
                           ) -> tuple[np.ndarray, np.ndarray] | None:
    """Time [s] and measured attitude errors [deg] (runs, n, 3) of the first ``max_runs``
    stable runs of a campaign (for the error envelope); None without any. A run's history
    kept by the campaign (``run_campaign(..., envelope_runs=N)``) is used as it is, the
    others are re-flown: the same arrays either way (a run is a pure function of its spec
    and index).

    Parameters
    ----------
    result : CampaignResult
        A finished campaign.
    max_runs : int
        Largest number of stable runs re-flown.
    """
    stable = [r["index"] for r in result.records if r["status"] == "ok"][:max_runs]
    if not stable:
        return None
    kept = result.error_histories
    hist = [kept[i] if i in kept else error_history(result.spec, int(i)) for i in stable]
    n = min(h[0].shape[0] for h in hist)
    return hist[0][0][:n], np.stack([h[1][:n] for h in hist])


# ------------------------------------------------------------------------------------------
# Campaigns
# ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CampaignResult:
    """Outcome of a campaign (immutable).

    Attributes
    ----------
    spec : CampaignSpec
    records : tuple of dict
        One per run, sorted by index.
    wall_time_s : float
        Wall time of this execution (a resumed campaign counts only its own part) [s].
    step_check : dict or None
        The sample re-flown at half the step (:func:`step_check`): ``runs``,
        ``verdict_flips`` (indices), ``max_metric_change``; None if not checked.
    error_histories : dict
        ``index -> (times [s], measured attitude errors [deg])`` of the runs flown with an
        index below ``run_campaign``'s ``envelope_runs`` that ended ok (for
        :func:`stable_error_histories`); empty by default.
    """

    spec: CampaignSpec
    records: tuple = field(repr=False)
    wall_time_s: float = 0.0
    step_check: dict | None = None
    error_histories: dict = field(default_factory=dict, repr=False, compare=False)

    def to_pandas(self):
        """One row per run: index, seed, factors, status, cause, t_end_s, metrics."""
        import pandas as pd

        return pd.DataFrame(list(self.records))

    def _repr_html_(self) -> str:
        return summary_html(f"flexlv campaign: {self.spec.runs} runs", self.summary())

    def summary(self, confidence: float = 0.95,
                percentiles: tuple[float, ...] | None = None) -> dict:
        """``summary.json`` content, with the statistics of
        :func:`flexlv.campaigns.statistics.summary_statistics` (``stable_fraction_ci`` at
        ``confidence``, ``runs_needed``, bootstrap ``percentiles`` of every metric) and
        the ``sensitivity`` of failure and metrics to the factors
        (:func:`flexlv.campaigns.sensitivity.sensitivity_record`).

        Parameters
        ----------
        confidence : float, optional
            Confidence level of the intervals [-] (default 0.95).
        percentiles : tuple of float, optional
            Percentiles of the metrics [%] (default 1, 50, 99).
        """
        n = len(self.records)
        count = {k: sum(r["status"] == k for r in self.records)
                 for k in ("ok", "limit_cycle", "diverged", "error")}
        stats = summary_statistics(self.records, METRIC_NAMES, confidence=confidence,
                                   percentiles=percentiles or DEFAULT_PERCENTILES,
                                   seed=self.spec.seed)
        stats.pop("stable_fraction")
        columns = [c for c in (self.records[0] if self.records else {})
                   if c not in _NON_FACTORS]
        return {"runs": n, "stable": count["ok"], "limit_cycle": count["limit_cycle"],
                "diverged": count["diverged"], "error": count["error"],
                "stable_fraction": count["ok"] / n if n else float("nan"),
                **stats,
                "sensitivity": sensitivity_record(self.records, columns, METRIC_NAMES),
                "first_error": next((f"run {r['index']}: {r.get('cause', '')}"
                                     for r in self.records if r["status"] == "error"), None),
                "wall_time_s": self.wall_time_s, "bending_filter": self.spec.filter_name,
                "seed": self.spec.seed, "step_check": self.step_check}


#: Record keys that are not dispersed factors (identity, outcome, step, metrics).
_NON_FACTORS = {"index", "seed", "status", "cause", "t_end_s", "substeps", *METRIC_NAMES,
                *Outcome._fields}


@checked_arguments(minimum={"workers": 1, "envelope_runs": 0})
def run_campaign(spec: CampaignSpec, store_path: str | Path | None = None, *,
                 workers: int = 1, scheduler=None, resume: bool = False,
                 on_record: Callable[[dict], None] | None = None,
                 check_step: bool = True,
                 input_files: dict[str, str | Path] | None = None,
                 keep_histories: str | Path | None = None,
                 envelope_runs: int = 0) -> CampaignResult:
    """Run (or resume) a campaign; every finished run is committed to the store at once.

    Parameters
    ----------
    spec : CampaignSpec
    store_path : str or Path, optional
        SQLite campaign store; None keeps the runs in memory only.
    workers : int
        Local worker processes (1: in this process).
    scheduler : str or distributed.Client, optional
        Dask scheduler address (``tcp://host:port``): run on that cluster instead.
    resume : bool
        Continue the campaign of an existing store (its spec must be the same); without it
        an existing store is an error.
    on_record : callable, optional
        Called with each new record (progress display).
    check_step : bool
        Re-fly a sample at half the step afterwards (:func:`step_check`); a verdict that
        flips is logged as a warning and reported in ``summary()["step_check"]``.
    input_files : dict, optional
        Further files the campaign was made from (the CLI: ``{"campaign": path}``); with the
        vehicle's own files (vehicle, modes) and the flexlv version their digests are
        recorded in a new store and must match on resume
        (:func:`flexlv.campaigns.store.input_record`).
    keep_histories : str or Path, optional
        Folder where every run flown writes its time histories
        (:func:`flexlv.campaigns.histories.read_histories` reads them back); default none.
    envelope_runs : int, optional
        The runs flown here with an index below this that end ok send their error
        histories back with their records (``CampaignResult.error_histories``), so that
        :func:`stable_error_histories` need not fly them again (default 0: none; the
        records, the store and runs.csv are the same either way).

    Raises
    ------
    CampaignMismatchError
        Resuming a store made for another spec or from other input files (named).
    StoreInUseError
        The store exists without ``resume``, or another campaign holds it.
    FlexlvInputError
        ``workers`` not an integer >= 1 (named).
    """
    return campaign_on(None, spec, store_path, workers=workers, scheduler=scheduler,
                       resume=resume, on_record=on_record, check_step=check_step,
                       input_files=input_files, keep_histories=keep_histories,
                       envelope_runs=envelope_runs)


def campaign_on(started: WorkerPool | None, spec: CampaignSpec,
                store_path: str | Path | None = None, *, workers: int = 1, scheduler=None,
                resume: bool = False, on_record: Callable[[dict], None] | None = None,
                check_step: bool = True, input_files: dict[str, str | Path] | None = None,
                keep_histories: str | Path | None = None,
                envelope_runs: int = 0) -> CampaignResult:
    """:func:`run_campaign` on local workers the caller started beforehand
    (:meth:`~flexlv.campaigns.execution.WorkerPool.start_early`: the command line starts
    them before it prepares the vehicle, docs/decisions.md #100): seeded here with the
    campaign's vehicle and flight computer, used for the runs and the step check, and
    closed at the end. The records, the store and every file are those of
    :func:`run_campaign`.

    Parameters
    ----------
    started : WorkerPool or None
        Workers started and not yet seeded, ``workers`` of them; None (or a pool of
        another size, left to its caller): the campaign starts its own.
    spec : CampaignSpec
    store_path, workers, scheduler, resume, on_record
        As :func:`run_campaign`.
    check_step, input_files, keep_histories, envelope_runs
        As :func:`run_campaign`.
    """
    workers = count_argument(workers, "workers")
    if isinstance(spec.vehicle, Vehicle):
        register_vehicle(spec.vehicle)
    vehicle = campaign_vehicle(spec)
    vehicle.filter(spec.bending_filter)  # refused before any run flies
    spec_dict = spec.to_dict()
    run_dict = (spec_dict if keep_histories is None
                else spec_dict | {KEEP_HISTORIES: str(Path(keep_histories).resolve())})
    if envelope_runs > 0:
        run_dict = run_dict | {ENVELOPE_RUNS: int(envelope_runs)}
    histories: dict[int, tuple] = {}
    start = time.perf_counter()
    if workers > 1 and scheduler is None:
        # compile here once and fill numba's cache, so that the workers load it instead of
        # all compiling at the same time
        warm_up()
    # one set of local workers for the runs and the step check (their start is paid once)
    with contextlib.ExitStack() as stack:
        # each worker gets the prepared vehicle and the flight computer of a named filter
        # as values (decision #67)
        worker_start, worker_args = warm_up, ()
        if isinstance(spec.bending_filter, str) and vehicle.key:
            worker_start, worker_args = seed_worker, (
                vehicle, spec.bending_filter,
                campaign_flight_computer(vehicle, spec.bending_filter))
        pool = None
        if workers > 1 and scheduler is None:
            if started is not None and started.waiting and started.workers == workers:
                started.seed(worker_start, worker_args)
                pool = stack.enter_context(started)
            else:
                pool = stack.enter_context(WorkerPool(workers, initializer=worker_start,
                                                      initargs=worker_args))
        if store_path is None:
            records: dict[int, dict] = {}

            def keep(rec: dict) -> None:
                _take_history(rec, histories)
                records[rec["index"]] = rec
                if on_record:
                    on_record(rec)

            execute(run_member, run_dict, list(range(spec.runs)), workers=workers,
                    scheduler=scheduler, on_result=keep, initializer=warm_up, pool=pool)
            ordered = tuple(records[i] for i in sorted(records))
            check = (step_check(spec, ordered, workers=workers, scheduler=scheduler,
                                pool=pool) if check_step else None)
            return CampaignResult(spec=spec, records=ordered,
                                  wall_time_s=time.perf_counter() - start, step_check=check,
                                  error_histories=histories)
        path = Path(store_path)
        inputs = campaign_inputs(spec, input_files)
        with store_lock(path):
            if path.exists() and not resume:
                raise StoreInUseError(f"{path} exists: resume it with resume=True (--resume) "
                                      "or choose another output folder")
            return _run_stored(spec, spec_dict, path, start, workers, scheduler, on_record,
                               check_step, inputs, run_dict, pool, histories)


def _take_history(rec: dict, histories: dict[int, tuple]) -> None:
    """Move a record's error history (:data:`ERROR_HISTORY`) into ``histories``."""
    hist = rec.pop(ERROR_HISTORY, None)
    if hist is not None:
        histories[int(rec["index"])] = hist


def campaign_inputs(spec: CampaignSpec, extra: dict[str, str | Path] | None = None) -> dict:
    """The :func:`~flexlv.campaigns.store.input_record` of a campaign: its vehicle's files
    (vehicle, modes) and ``extra`` (e.g. the campaign file), with the flexlv version.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    extra : dict of str to str or pathlib.Path, optional
        Further input files recorded by role (e.g. the campaign file); default none.
    """
    return input_record(campaign_vehicle(spec).input_files() | dict(extra or {}))



class StoreInUseError(FlexlvInputError, FileExistsError):
    """A campaign store that exists (without resume) or that another campaign holds."""


@contextlib.contextmanager
def store_lock(path: Path):
    """Hold an exclusive lock on ``path``'s campaign for the whole campaign (a lock file
    beside it, ``flock``): a second campaign on the same store is refused at once.

    Parameters
    ----------
    path : pathlib.Path
        Path of the campaign store (the lock file is made beside it).
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    lock = path.with_name(path.name + ".lock")
    fh = open(lock, "a+")  # noqa: SIM115 - held for the campaign, closed below
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreInUseError(f"{path}: another campaign is running on this store; "
                                  "wait for it or choose another output folder") from None
        yield
    finally:
        fh.close()


def _run_stored(spec: CampaignSpec, spec_dict: dict, path: Path, start: float, workers: int,
                scheduler, on_record, check_step: bool, inputs: dict,
                run_dict: dict | None = None, pool=None,
                histories: dict[int, tuple] | None = None) -> CampaignResult:
    histories = {} if histories is None else histories
    with CampaignStore.open(path, spec_dict, inputs) as store:
        done = store.finished()
        # runs that raised (status "error": a worker died, an exception) are flown again
        # on resume; a finished run, ok or not, is never flown twice
        failed = {r["index"] for r in store.records() if r.get("status") == "error"}
        todo = sorted(i for i in range(spec.runs) if i not in done or i in failed)

        def save(rec: dict) -> None:
            _take_history(rec, histories)
            if rec["index"] in failed:
                store.replace_error(rec)
            else:
                store.add(rec)
            if on_record:
                on_record(rec)

        if todo:
            execute(run_member, spec_dict if run_dict is None else run_dict, todo,
                    workers=workers, scheduler=scheduler, on_result=save,
                    initializer=warm_up, pool=pool)
        ordered = tuple(store.records())
    check = (step_check(spec, ordered, workers=workers, scheduler=scheduler, pool=pool)
             if check_step else None)
    return CampaignResult(spec=spec, records=ordered, wall_time_s=time.perf_counter() - start,
                          step_check=check, error_histories=histories)


def step_check_indices(spec: CampaignSpec, fraction: float = 0.03) -> list[int]:
    """The runs a step check re-flies: every corner of the box (the worst cases of the
    dispersions with ``corners``) plus ``fraction`` of the other runs (at least 2, evenly
    spread over the indices), deterministic in the spec.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    fraction : float, optional
        Fraction of the non-corner runs re-flown (default 0.03).
    """
    # the vehicle's mode count and engines, not its nominal flight: the driver of a
    # campaign flies nothing itself (decision #100)
    n_modes_per_plane, n_engines = campaign_shape(spec)
    n_corner_factors = len(corner_factors(spec, n_modes_per_plane, n_engines))
    corners = list(range(min(spec.runs, 2 ** n_corner_factors))) if n_corner_factors else []
    rest = [i for i in range(len(corners), spec.runs)]
    k = min(len(rest), max(2, math.ceil(fraction * len(rest))))
    picked = [rest[int(j)] for j in np.linspace(0, len(rest) - 1, k).round()] if k else []
    return sorted(set(corners + picked))


def step_check(spec: CampaignSpec, records: tuple, *, workers: int = 1, scheduler=None,
               fraction: float = 0.03, pool=None) -> dict:
    """Re-fly a sample of a campaign at half each run's step and compare.

    Parameters
    ----------
    spec : CampaignSpec
        The campaign.
    records : tuple of dict
        The campaign's run records (as flown at the nominal step).
    workers : int, optional
        Number of local worker processes (default 1).
    scheduler : str or distributed.Client, optional
        Dask scheduler address or client; default none (local).
    fraction : float, optional
        Fraction of the non-corner runs re-flown (default 0.03).
    pool : flexlv.campaigns.execution.WorkerPool, optional
        Local workers already started (the campaign's own); default: start them.

    Returns
    -------
    dict
        ``runs`` (re-flown), ``indices``, ``verdict_flips`` (indices whose status changed),
        ``max_metric_change`` (largest relative change of a :data:`METRIC_NAMES` metric
        among runs ok at both steps), ``refinement`` (2). A flip is logged as a warning:
        the campaign's verdicts depend on the step.
    """
    by_index = {r["index"]: r for r in records}
    indices = [i for i in step_check_indices(spec, fraction) if i in by_index]
    fine_spec = dataclasses.replace(spec, step_refinement=2 * spec.step_refinement)
    fine: dict[int, dict] = {}
    if indices:
        execute(run_member, fine_spec.to_dict(), indices, workers=workers, scheduler=scheduler,
                on_result=lambda rec: fine.__setitem__(rec["index"], rec),
                initializer=warm_up, pool=pool)
    flips, change = [], 0.0
    for i in indices:
        a, b = by_index[i], fine.get(i)
        if b is None:
            continue
        if a["status"] != b["status"]:
            flips.append(int(i))
        elif a["status"] == "ok":
            for m in METRIC_NAMES:
                x, y = float(a[m]), float(b[m])
                scale = max(abs(x), abs(y))
                if scale > 0.0:
                    change = max(change, abs(x - y) / scale)
    if flips:
        logging.getLogger(__name__).warning(
            "step check: %d of %d runs change verdict at half the step (%s)", len(flips),
            len(indices), ", ".join(map(str, flips[:10])))
    return {"runs": len(indices), "indices": [int(i) for i in indices],
            "verdict_flips": flips, "max_metric_change": change, "refinement": 2}


