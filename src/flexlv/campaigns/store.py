"""Crash-safe on-disk store of a Monte-Carlo campaign: one SQLite row per finished run.

The store is an SQLite database in WAL mode with two tables:

``meta(key TEXT PRIMARY KEY, value TEXT)``
    ``spec`` holds the campaign specification as canonical JSON (``sort_keys``), so that a
    store can only be resumed with the campaign that created it.
    ``inputs`` records what the campaign was made from (:func:`input_record`): the flexlv
    version and the SHA-256 of every input file (vehicle, modes, campaign file), so that a
    resume after any of them changed is refused, naming the file.
``runs(idx INTEGER PRIMARY KEY, record TEXT NOT NULL)``
    One JSON record per finished run. Each :meth:`CampaignStore.add` is its own committed
    transaction (``synchronous=FULL``), so a run reported as stored survives Ctrl-C, a
    killed process and a power cut; a second record for the same index is ignored.

Exports (:meth:`CampaignStore.export_csv`, :meth:`CampaignStore.export_parquet`) hold one row
per run sorted by index, columns in a stable order. Floats are written with ``repr`` (the
shortest text that reads back to the same double), so identical results give byte-identical
CSV files whatever the worker count or order in which the runs finished.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import sqlite3
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from flexlv import __version__
from flexlv.errors import FlexlvInputError, JobStoppedError

__all__ = ["CampaignMismatchError", "CampaignStore", "DamagedStoreError", "StoreWriteError",
           "canonical_spec", "input_record", "record_columns", "verify_store",
           "write_runs_csv"]

_SCHEMA = (
    "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)",
    "CREATE TABLE IF NOT EXISTS runs (idx INTEGER PRIMARY KEY, record TEXT NOT NULL)",
)
_MISSING = object()


class DamagedStoreError(FlexlvInputError):
    """A file where a campaign store should be that is not a readable flexlv store (not
    SQLite, truncated, another schema, an unreadable record). The file is left as it is."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        super().__init__(f"{path}: not a readable flexlv campaign store ({reason}); it was "
                         "left untouched: move it away (its finished runs may still be "
                         "recoverable with sqlite3) and start the campaign again")


class StoreWriteError(JobStoppedError):
    """The store could not take a finished run: the disk is full, the file system became
    read-only, or an I/O error. The runs committed before are kept (each was its own
    transaction); the failed transaction left nothing behind.

    Attributes
    ----------
    path : str
        The store.
    committed : int or None
        Runs committed in the store (None if it could not be read either).
    """

    def __init__(self, path: str, reason: str, committed: int | None) -> None:
        self.path = path
        self.committed = committed
        kept = ("its committed runs are kept" if committed is None else
                f"the {committed} runs committed are kept")
        super().__init__(f"{path}: cannot write the campaign store ({reason}); {kept}: "
                         "free space or make the folder writable, then continue with "
                         "--resume")


#: SQLite's primary result codes of a write the file system refused (sqlite3.h): a full
#: disk, a read-only database or file system, an I/O error, a file that cannot be opened.
_WRITE_FAILURES = {13: "SQLITE_FULL", 8: "SQLITE_READONLY", 10: "SQLITE_IOERR",
                   14: "SQLITE_CANTOPEN"}


def _write_failure(exc: sqlite3.Error) -> bool:
    """Whether ``exc`` is the file system refusing a write (not a bug or a lock)."""
    code = getattr(exc, "sqlite_errorcode", None)
    return code is not None and (code & 0xFF) in _WRITE_FAILURES


def verify_store(path: Path) -> tuple[str, dict | None] | None:
    """Check, read-only, that an existing file is a flexlv campaign store: SQLite, the
    ``meta`` and ``runs`` tables, a JSON spec and JSON records.

    Parameters
    ----------
    path : pathlib.Path
        Path of the existing file.

    Returns
    -------
    tuple or None
        The stored spec text and input record (None if it has none); None for an empty
        database (a new store).

    Raises
    ------
    DamagedStoreError
        Naming the file and what is wrong; nothing is written to it.
    """
    if not path.is_file():
        raise DamagedStoreError(str(path), "not a regular file")
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=60.0)
    except sqlite3.Error as exc:
        raise DamagedStoreError(str(path), str(exc)) from None
    try:
        tables = {r[0] for r in conn.execute(
            "SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not tables:
            return None  # an empty database (e.g. a 0-byte file): nothing to lose
        if not {"meta", "runs"} <= tables:
            raise DamagedStoreError(str(path), "no meta and runs tables")
        for table, columns in (("meta", {"key", "value"}), ("runs", {"idx", "record"})):
            have = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
            if not columns <= have:
                raise DamagedStoreError(str(path), f"table {table} lacks columns "
                                        f"{', '.join(sorted(columns - have))}")
        # the b-trees and pages themselves (a torn page a plain read may miss)
        problems = [r[0] for r in conn.execute("PRAGMA integrity_check(5)")]
        if problems != ["ok"]:
            lines = [ln.strip() for r in problems for ln in str(r).splitlines()
                     if ln.strip() and "***" not in ln]
            detail = "; ".join(lines[:3])
            raise DamagedStoreError(str(path), f"damaged database: {detail}")
        row = conn.execute("SELECT value FROM meta WHERE key = 'spec'").fetchone()
        if row is None:
            raise DamagedStoreError(str(path), "no campaign specification")
        json.loads(row[0])
        inputs = conn.execute("SELECT value FROM meta WHERE key = 'inputs'").fetchone()
        if inputs is not None and not _well_formed_inputs(json.loads(inputs[0])):
            raise DamagedStoreError(str(path), "unreadable record of the input files")
        for (rec,) in conn.execute("SELECT record FROM runs"):
            if not isinstance(json.loads(rec), dict):
                raise DamagedStoreError(str(path), "a run record is not an object")
        return row[0], (json.loads(inputs[0]) if inputs is not None else None)
    except sqlite3.Error as exc:
        raise DamagedStoreError(str(path), str(exc)) from None
    except (ValueError, TypeError) as exc:
        raise DamagedStoreError(str(path), f"unreadable content: {exc}") from None
    finally:
        conn.close()


class CampaignMismatchError(FlexlvInputError):
    """A campaign store that was created for another campaign specification.

    Attributes
    ----------
    path : str
        The store.
    differences : list of str
        One line per differing key (dotted path for nested keys).
    """

    def __init__(self, path: str, differences: list[str]) -> None:
        self.path = path
        self.differences = differences
        keys = ", ".join(d.split(":", 1)[0] for d in differences)
        super().__init__(
            f"{path}: the store was made for another campaign or from other input files "
            f"(differing: {keys}); "
            + "; ".join(differences)
            + ". Resume with the original settings or use another output path."
        )


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def input_record(files: dict[str, str | os.PathLike]) -> dict:
    """What a campaign is made from: the flexlv version and each input file's absolute path
    and SHA-256 (the content, so an edit that keeps the size and time is still seen).

    Parameters
    ----------
    files : dict
        Role (``"vehicle"``, ``"modes"``, ``"campaign"``) -> file path.

    Returns
    -------
    dict
        ``{"flexlv_version": str, "files": {role: {"path": str, "sha256": str}}}``.
    """
    return {"flexlv_version": __version__,
            "files": {role: {"path": str(Path(p).resolve()), "sha256": _sha256(Path(p))}
                      for role, p in sorted(files.items())}}


def _refuse_mismatch(path: Path, stored_text: str, stored_inputs: dict | None, text: str,
                     inputs: dict | None) -> None:
    """Raise :class:`CampaignMismatchError` if a store's spec or inputs differ from these
    (inputs None: not compared)."""
    diffs = []
    if stored_text != text:
        diffs = (_spec_differences(json.loads(stored_text), json.loads(text))
                 or ["<spec>: canonical text differs"])
    if inputs is not None:
        diffs += _input_differences(stored_inputs, inputs)
    if diffs:
        raise CampaignMismatchError(str(path), diffs)


def _well_formed_inputs(record: Any) -> bool:
    """True for an :func:`input_record` as written (a damaged store may hold anything)."""
    if not isinstance(record, dict) or not isinstance(record.get("files"), dict):
        return False
    return isinstance(record.get("flexlv_version"), str) and all(
        isinstance(f, dict) and isinstance(f.get("path"), str)
        and isinstance(f.get("sha256"), str) for f in record["files"].values())


def _input_differences(stored: dict | None, given: dict) -> list[str]:
    """What changed between the inputs a store was made from and the given ones."""
    if stored is None:
        return ["inputs: the store records no input files (made by an older flexlv); "
                "start the campaign again in another folder"]
    out = []
    if stored.get("flexlv_version") != given["flexlv_version"]:
        out.append(f"flexlv_version: store made by flexlv {stored.get('flexlv_version')}, "
                   f"this is {given['flexlv_version']}")
    old, new = stored.get("files", {}), given["files"]
    for role in sorted(set(old) | set(new)):
        a, b = old.get(role), new.get(role)
        if a is None:
            out.append(f"{role} file: {b['path']} is an input the store was not made with")
        elif b is None:
            out.append(f"{role} file: the store was made with {a['path']}, not given now")
        elif a["sha256"] != b["sha256"]:
            moved = "" if a["path"] == b["path"] else f" (was {a['path']})"
            out.append(f"{role} file: {b['path']}{moved} changed since the store was made "
                       f"(sha256 {a['sha256'][:12]}... now {b['sha256'][:12]}...)")
    return out


def _json_default(obj: Any) -> Any:
    """Numpy scalars and arrays as plain Python values for :func:`json.dumps`."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def _dumps(obj: Any, **kwargs: Any) -> str:
    return json.dumps(obj, allow_nan=True, default=_json_default, **kwargs)


def canonical_spec(spec: dict) -> str:
    """The campaign specification as canonical JSON text.

    Parameters
    ----------
    spec : dict
        JSON-able campaign specification.

    Returns
    -------
    str
        ``json.dumps`` with sorted keys and compact separators (tuples become lists).
    """
    return _dumps(spec, sort_keys=True, separators=(",", ":"))


def _short(value: Any) -> str:
    text = _dumps(value, sort_keys=True)
    return text if len(text) <= 60 else text[:57] + "..."


def _spec_differences(stored: Any, given: Any, prefix: str = "") -> list[str]:
    """Dotted keys whose values differ between two parsed specifications."""
    if isinstance(stored, dict) and isinstance(given, dict):
        out: list[str] = []
        for key in sorted(set(stored) | set(given), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            a, b = stored.get(key, _MISSING), given.get(key, _MISSING)
            if a is _MISSING:
                out.append(f"{name}: not in the stored spec (given {_short(b)})")
            elif b is _MISSING:
                out.append(f"{name}: missing from the given spec (stored {_short(a)})")
            else:
                out.extend(_spec_differences(a, b, name))
        return out
    if _dumps(stored, sort_keys=True) != _dumps(given, sort_keys=True):
        return [f"{prefix or '<spec>'}: stored {_short(stored)}, given {_short(given)}"]
    return []


def record_columns(records: Iterable[dict]) -> list[str]:
    """Stable column order of a list of run records.

    Parameters
    ----------
    records : iterable of dict
        Run records, normally sorted by index.

    Returns
    -------
    list of str
        ``"index"`` first, then the keys of the first record in their order, then any key
        that only later records have (e.g. ``"cause"`` of an error record), in order of
        first appearance.
    """
    cols: dict[str, None] = {"index": None}
    for rec in records:
        for key in rec:
            cols.setdefault(key, None)
    return list(cols)


def _rollback(conn: sqlite3.Connection) -> None:
    """Roll back if a transaction is open; never let a failed rollback (SQLite has already
    rolled back after, e.g., a full disk) hide the error that caused it."""
    try:
        if conn.in_transaction:
            conn.execute("ROLLBACK")
    except sqlite3.Error:
        pass


def write_runs_csv(records: Sequence[dict], path: str | os.PathLike) -> Path:
    """The one ``runs.csv`` writer (``montecarlo`` and ``reproduce``): a header line, then
    one line per record in the given order, floats by ``repr`` (``-0.34``, not
    ``-0.34000000000000002``; ``nan``, ``inf`` for non-finite values), a missing value empty;
    the file is replaced atomically. Returns its path.

    Parameters
    ----------
    records : sequence of dict
        Run records, in the order written.
    path : str or os.PathLike
        Path of the CSV file written.
    """
    cols = record_columns(records)

    def write(fh: Any) -> None:
        writer = csv.writer(fh, lineterminator="\n")
        writer.writerow(cols)
        for rec in records:
            writer.writerow([_csv_text(rec.get(c)) for c in cols])

    out = Path(path)
    _atomic_write(out, write)
    return out


def write_runs_parquet(records: Sequence[dict], path: str | os.PathLike) -> Path:
    """The ``runs.parquet`` writer (pyarrow): one row per record in the given order, the
    columns of :func:`record_columns`, a value a record lacks missing; the file is
    replaced atomically. Returns its path.

    Parameters
    ----------
    records : sequence of dict
        Run records, in the order written.
    path : str or os.PathLike
        Path of the Parquet file written.
    """
    import pandas as pd

    df = pd.DataFrame.from_records(list(records), columns=record_columns(records))
    out = Path(path)
    _atomic_write(out, lambda tmp: df.to_parquet(tmp, index=False, engine="pyarrow"), "wb")
    return out


def _csv_text(value: Any) -> str:
    """One CSV cell: floats by ``repr`` (round trip exact; nan, inf, -inf), missing empty."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "True" if value else "False"
    if isinstance(value, float):
        return repr(float(value))
    if isinstance(value, int):
        return str(int(value))
    if isinstance(value, str):
        return value
    return _dumps(value)


def _atomic_write(path: Path, write: Any, mode: str = "w") -> None:
    """Write through a temporary file in the same folder and rename it over ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        if "b" in mode:
            os.close(fd)
            write(tmp)
        else:
            with os.fdopen(fd, mode, newline="", encoding="utf-8") as fh:
                write(fh)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


class CampaignStore:
    """Crash-safe SQLite store of the finished runs of one campaign.

    Open with :meth:`CampaignStore.open`; usable as a context manager (closes on exit).

    Parameters
    ----------
    conn : sqlite3.Connection
        Open connection (autocommit) to the store.
    path : pathlib.Path
        The database file.
    spec : dict
        The campaign specification (as parsed back from its canonical JSON).
    """

    def __init__(self, conn: sqlite3.Connection, path: Path, spec: dict) -> None:
        self._conn: sqlite3.Connection | None = conn
        self.path = path
        self.spec = spec

    # -- opening -----------------------------------------------------------------------
    @classmethod
    def open(cls, path: str | os.PathLike, spec: dict,
             inputs: dict | None = None) -> CampaignStore:
        """Open the store at ``path``, creating it for ``spec`` if it does not exist.

        Parameters
        ----------
        path : str or path-like
            Database file (its folder is created if needed).
        spec : dict
            JSON-able campaign specification.
        inputs : dict, optional
            :func:`input_record` of the campaign's files: recorded in a new store, compared
            with an existing one's (None: not checked, e.g. to read a store's runs).

        Returns
        -------
        CampaignStore

        Raises
        ------
        CampaignMismatchError
            The store exists and was created for another specification.
        DamagedStoreError
            The file exists but is not a readable flexlv store (left untouched).
        """
        path = Path(path)
        text = canonical_spec(spec)
        existed = path.exists()
        if existed:
            # a damaged file, or another campaign's store, is refused before anything is
            # written to it (even the journal mode)
            stored = verify_store(path)
            if stored is not None:
                _refuse_mismatch(path, stored[0], stored[1], text, inputs)
        path.parent.mkdir(parents=True, exist_ok=True)
        conn = sqlite3.connect(str(path), timeout=60.0, isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute("PRAGMA synchronous=FULL")
            conn.execute("PRAGMA busy_timeout=60000")
            conn.execute("BEGIN IMMEDIATE")
            try:
                for stmt in _SCHEMA:
                    conn.execute(stmt)
                row = conn.execute("SELECT value FROM meta WHERE key = 'spec'").fetchone()
                stored_inputs = conn.execute(
                    "SELECT value FROM meta WHERE key = 'inputs'").fetchone()
                if row is None:
                    conn.execute("INSERT INTO meta (key, value) VALUES ('spec', ?)", (text,))
                    if inputs is not None:
                        conn.execute("INSERT INTO meta (key, value) VALUES ('inputs', ?)",
                                     (_dumps(inputs, sort_keys=True),))
                conn.execute("COMMIT")
            except BaseException:
                _rollback(conn)
                raise
            if row is not None:  # made between the check above and this transaction
                recorded = json.loads(stored_inputs[0]) if stored_inputs else None
                _refuse_mismatch(path, row[0], recorded, text, inputs)
        except sqlite3.DatabaseError as exc:
            conn.close()
            if _write_failure(exc):
                raise StoreWriteError(str(path), str(exc), None) from None
            if not existed or "locked" in str(exc) or "busy" in str(exc):
                raise
            # damage the read-only check could not see (e.g. a header that makes the file
            # read-only to SQLite): nothing was written
            raise DamagedStoreError(str(path), str(exc)) from None
        except BaseException:
            conn.close()
            raise
        return cls(conn, path, json.loads(text))

    def __enter__(self) -> CampaignStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the database connection (idempotent)."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    @property
    def conn(self) -> sqlite3.Connection:
        """The open connection; raises ``ValueError`` once the store is closed."""
        if self._conn is None:
            raise ValueError(f"campaign store {self.path} is closed")
        return self._conn

    # -- writing -----------------------------------------------------------------------
    def add(self, record: dict) -> bool:
        """Store one finished run and commit it.

        Parameters
        ----------
        record : dict
            Flat run record with an integer ``"index"``; serialised as JSON (NaN and
            infinities allowed, numpy scalars converted).

        Returns
        -------
        bool
            True if stored, False if a record for this index was already there (the stored
            one is kept).
        """
        return self.add_many([record]) == 1

    def replace_error(self, record: dict) -> bool:
        """Store a re-flown run in place of its stored ``error`` record (committed); a
        stored record that is not an error is kept. Returns True if replaced.

        Parameters
        ----------
        record : dict
            The re-flown run record (its ``index`` names the stored run).
        """
        idx = int(record["index"])
        with self._write() as conn:
            row = conn.execute("SELECT record FROM runs WHERE idx = ?", (idx,)).fetchone()
            replace = row is None or json.loads(row[0]).get("status") == "error"
            if replace:
                conn.execute("INSERT OR REPLACE INTO runs (idx, record) VALUES (?, ?)",
                             (idx, _dumps(record)))
        return replace

    def add_many(self, records: Iterable[dict]) -> int:
        """Store several finished runs in one committed transaction.

        Parameters
        ----------
        records : iterable of dict
            Run records (see :meth:`add`).

        Returns
        -------
        int
            Number of records stored (duplicates of stored indices are ignored).
        """
        rows = [(int(rec["index"]), _dumps(rec)) for rec in records]
        if not rows:
            return 0
        before = self.conn.total_changes
        with self._write() as conn:
            conn.executemany("INSERT OR IGNORE INTO runs (idx, record) VALUES (?, ?)", rows)
        return self.conn.total_changes - before

    @contextlib.contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One committed write transaction (rolled back on any error); a write the file
        system refuses is raised as :class:`StoreWriteError`."""
        conn = self.conn
        try:
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
                conn.execute("COMMIT")
            except BaseException:
                _rollback(conn)
                raise
        except sqlite3.OperationalError as exc:
            if not _write_failure(exc):
                raise
            try:
                committed: int | None = self.count()
            except sqlite3.Error:
                committed = None
            raise StoreWriteError(str(self.path), str(exc), committed) from None

    # -- reading -----------------------------------------------------------------------
    def finished(self) -> set[int]:
        """Indices of the stored runs.

        Returns
        -------
        set of int
        """
        return {row[0] for row in self.conn.execute("SELECT idx FROM runs")}

    def count(self) -> int:
        """Number of stored runs.

        Returns
        -------
        int
        """
        return int(self.conn.execute("SELECT COUNT(*) FROM runs").fetchone()[0])

    def __len__(self) -> int:
        return self.count()

    def records(self) -> list[dict]:
        """All stored run records, sorted by index.

        Returns
        -------
        list of dict
            Records as parsed from their JSON (key order preserved).
        """
        rows = self.conn.execute("SELECT record FROM runs ORDER BY idx")
        return [json.loads(row[0]) for row in rows]

    def columns(self) -> list[str]:
        """Column order of the exports (see :func:`record_columns`).

        Returns
        -------
        list of str
        """
        return record_columns(self.records())

    def to_pandas(self):
        """The stored runs as a data frame, one row per run sorted by index.

        Returns
        -------
        pandas.DataFrame
            Columns in the order of :meth:`columns`; a value a record lacks is missing
            (NaN / None).
        """
        import pandas as pd

        recs = self.records()
        return pd.DataFrame.from_records(recs, columns=record_columns(recs))

    # -- exports -----------------------------------------------------------------------
    def export_csv(self, path: str | os.PathLike) -> Path:
        """Write ``runs.csv``-style export of the stored runs.

        One header line, then one line per run sorted by index (``\\n`` line ends). Floats
        are written with ``repr`` (``nan``, ``inf``, ``-inf`` for non-finite values), which
        :func:`pandas.read_csv` reads back exactly; a value a record lacks is empty.

        Parameters
        ----------
        path : str or path-like
            Output file (replaced atomically).

        Returns
        -------
        pathlib.Path
            The file written.
        """
        return write_runs_csv(self.records(), path)

    def export_parquet(self, path: str | os.PathLike) -> Path:
        """Write a Parquet export of the stored runs (pyarrow), sorted by index.

        Parameters
        ----------
        path : str or path-like
            Output file (replaced atomically).

        Returns
        -------
        pathlib.Path
            The file written.
        """
        return write_runs_parquet(self.records(), path)
