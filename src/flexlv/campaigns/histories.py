"""Kept run histories of a campaign (``--keep-histories``): run x time x channel.

Each run writes its own Parquet file ``run-NNNNNN.parquet`` in the histories folder (long
form: ``index``, ``time_s`` and one float32 column per channel, sampled every
``HISTORY_PERIOD_S``), from the worker that flew it, so no history passes through the
driver; the folder is one chunked Parquet data set (``pyarrow.dataset`` reads it whole).
:func:`read_histories` returns the ``(runs, time, channel)`` array: envelopes and any
later plot need no re-flight.

Channels: the measured attitude errors (deg), the body rates (deg/s), every gimbal angle
and rate, and every modal coordinate and rate of the plant state.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from flexlv.core.params import IX_GIMBAL, IX_OMEGA
from flexlv.units import DEG

__all__ = ["HISTORY_PERIOD_S", "history_channels", "read_histories", "write_history"]

#: Sample period of a kept history [s] (every 10th flight-computer sample of Falcon 9).
HISTORY_PERIOD_S = 0.1


def history_channels(n_engines: int, n_modes: int) -> tuple[str, ...]:
    """Channel names of a kept history, in column order.

    Parameters
    ----------
    n_engines : int
        Gimballed engines.
    n_modes : int
        Bending modes (both planes).
    """
    names = ["roll_error_deg", "pitch_error_deg", "yaw_error_deg", "p_deg_s", "q_deg_s",
             "r_deg_s"]
    names += [f"{a}{i}_deg" for i in range(n_engines) for a in ("mu", "eta")]
    names += [f"{a}{i}_rate_deg_s" for i in range(n_engines) for a in ("mu", "eta")]
    names += [f"xi{k + 1}" for k in range(n_modes)]
    names += [f"xi{k + 1}_rate" for k in range(n_modes)]
    return tuple(names)


def _history_matrix(times: np.ndarray, states: np.ndarray, errors: np.ndarray,
                    n_engines: int, n_modes: int, period_s: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    dt = float(np.median(np.diff(times))) if times.size > 1 else period_s
    step = max(1, int(round(period_s / dt)))
    k = np.arange(0, times.size, step)
    g = IX_GIMBAL
    cols = [errors[k] / DEG, states[k, IX_OMEGA:IX_OMEGA + 3] / DEG,
            states[k, g:g + 2 * n_engines] / DEG,
            states[k, g + 2 * n_engines:g + 4 * n_engines] / DEG,
            states[k, g + 4 * n_engines:g + 4 * n_engines + 2 * n_modes]]
    return times[k], np.hstack(cols).astype(np.float32)


def write_history(folder: str | os.PathLike, index: int, times: np.ndarray,
                  states: np.ndarray, errors: np.ndarray, n_engines: int, n_modes: int,
                  period_s: float = HISTORY_PERIOD_S) -> Path:
    """Write one run's history (atomically: a temporary file renamed).

    Parameters
    ----------
    folder : path
        Histories folder (created if missing).
    index : int
        Run index.
    times : ndarray (n,)
        Sample times [s].
    states : ndarray (n, n_x)
        Plant states (the engine's layout).
    errors : ndarray (n, 3)
        Measured attitude errors [rad].
    n_engines : int
        Gimballed engines.
    n_modes : int
        Bending modes.
    period_s : float
        Sample period kept [s].

    Returns
    -------
    pathlib.Path
        The file written.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    t, X = _history_matrix(np.asarray(times), np.asarray(states), np.asarray(errors),
                           int(n_engines), int(n_modes), float(period_s))
    names = history_channels(int(n_engines), int(n_modes))
    table = pa.table({"index": np.full(t.size, int(index), np.int64), "time_s": t,
                      **{n: X[:, j] for j, n in enumerate(names)}})
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    path = d / f"run-{int(index):06d}.parquet"
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    pq.write_table(table, tmp, compression="zstd")
    os.replace(tmp, path)
    return path


def read_histories(folder: str | os.PathLike, indices=None
                   ) -> tuple[np.ndarray, np.ndarray, tuple[str, ...], np.ndarray]:
    """All kept histories of a folder as one array.

    Parameters
    ----------
    folder : path
        Histories folder.
    indices : iterable of int, optional
        Runs read (default every run in the folder).

    Returns
    -------
    indices : ndarray (runs,)
        Run indices, increasing.
    times : ndarray (time,)
        Sample times [s] (of the longest run; shorter runs, ended early, are NaN after
        their end).
    channels : tuple of str
        Channel names (:func:`history_channels`).
    data : ndarray (runs, time, channel) float32
        The histories.
    """
    import pyarrow.parquet as pq

    d = Path(folder)
    files = sorted(d.glob("run-*.parquet"))
    if indices is not None:
        want = {int(i) for i in indices}
        files = [f for f in files if int(f.stem.split("-")[1]) in want]
    tables = [pq.read_table(f) for f in files]
    if not tables:
        return np.empty(0, int), np.empty(0), (), np.empty((0, 0, 0), np.float32)
    channels = tuple(c for c in tables[0].column_names if c not in ("index", "time_s"))
    longest = max(tables, key=lambda t: t.num_rows)
    times = longest.column("time_s").to_numpy()
    data = np.full((len(tables), times.size, len(channels)), np.nan, np.float32)
    idx = np.empty(len(tables), int)
    for r, t in enumerate(tables):
        idx[r] = int(t.column("index")[0].as_py())
        for j, c in enumerate(channels):
            data[r, :t.num_rows, j] = t.column(c).to_numpy()
    order = np.argsort(idx)
    return idx[order], times, channels, data[order]
