"""Fake campaign run functions for the execution tests (top level, so workers can import them).

Worker processes and Dask workers import this module by name: the tests put ``tests/`` on
``PYTHONPATH`` before starting them.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np


def fake_run(spec: dict, index: int) -> dict:
    """Deterministic record from ``default_rng([spec["seed"], index])``.

    Takes ``spec.get("delay", 0.005)`` seconds. The values depend only on the seed and the
    index (not on the other spec keys); every 7th run has status "diverged", every 11th a
    NaN and every 13th an infinite miss distance.
    """
    rng = np.random.default_rng([int(spec["seed"]), int(index)])
    delay = float(spec.get("delay", 0.005))
    if delay > 0:
        time.sleep(delay)
    x = rng.normal(size=3)
    miss = float(np.hypot(x[0], x[1]))
    if index % 13 == 5:
        miss = float("inf")
    return {
        "index": int(index),
        "status": "diverged" if index % 7 == 3 else "ok",
        "q_max": float(rng.uniform(20e3, 40e3)),
        "miss": miss,
        "peak": float("nan") if index % 11 == 4 else float(x[2] / 3.0),
        "n_steps": int(rng.integers(1000, 2000)),
        "tag": f"run-{index}",
    }


def flaky_run(spec: dict, index: int) -> dict:
    """Like :func:`fake_run`, but kills its own process for indices in ``spec["crash_on"]``.

    It crashes (``os._exit(1)``) the first ``spec.get("crash_times", 1)`` times it runs such an
    index, counted by marker files in ``spec["marker_dir"]``.
    """
    if index in spec.get("crash_on", ()):
        marker_dir = Path(spec["marker_dir"])
        times = int(spec.get("crash_times", 1))
        done = len(list(marker_dir.glob(f"crash-{index}-*")))
        if done < times:
            (marker_dir / f"crash-{index}-{done}").touch()
            if spec.get("kill_next_start"):
                (marker_dir / "kill-start").touch()  # see dies_once_on_start
            os._exit(1)
    return fake_run(spec, index)


def raising_run(spec: dict, index: int) -> dict:
    """Like :func:`fake_run`, but raises ``ValueError`` for indices in ``spec["fail_on"]``."""
    if index in spec.get("fail_on", ()):
        raise ValueError(f"bad run {index}")
    return fake_run(spec, index)


def warm_up(marker_dir: str) -> None:
    """Worker initializer: leaves a file named after the worker's pid."""
    (Path(marker_dir) / f"init-{os.getpid()}").touch()


def dies_once_on_start(marker_dir: str) -> None:
    """Worker initializer: the first worker that finds ``kill-start`` in ``marker_dir`` takes
    it (an atomic rename, so only one) and kills its own process, as if killed while the pool
    was starting."""
    try:
        os.rename(Path(marker_dir) / "kill-start", Path(marker_dir) / f"killed-start-{os.getpid()}")
    except FileNotFoundError:
        return
    os._exit(1)


def run_member_reporting_imports(spec: dict, index: int) -> dict:
    """:func:`flexlv.campaigns.runs.run_member`, with whether this worker has imported
    ``scipy.signal`` and ``pandas`` (a seeded campaign worker needs neither)."""
    import sys

    from flexlv.campaigns.runs import run_member

    record = run_member(spec, index)
    record["imported_scipy_signal"] = "scipy.signal" in sys.modules
    record["imported_pandas"] = "pandas" in sys.modules
    return record


def dies_on_start(marker_dir: str, times: int) -> None:
    """Worker initializer: the first ``times`` worker processes to start kill themselves, as
    if killed (by an operator, the OOM killer) while the pool starts. Each takes a ticket
    ``start-k`` created exclusively (atomic), so exactly ``times`` die, whatever the order."""
    for k in range(int(times)):
        try:
            fd = os.open(Path(marker_dir) / f"start-{k}", os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            continue
        os.close(fd)
        os._exit(1)
