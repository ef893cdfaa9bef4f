"""The output folder of a command (``--out``): one job's results, never two jobs mixed.

A command claims its folder before it computes anything (:func:`claim_output_folder`) and
marks it finished when its results are written (:func:`finish_output_folder`). The claim is
a small manifest, ``flexlv-job.json``, beside the results::

    {"command": "montecarlo", "flexlv_version": "0.1.0", "started_utc": "...",
     "status": "running" | "complete", "preexisting": [...], "files": [...]}

Rules (docs/decisions.md, "One job per output folder"):

* an empty or new folder is claimed;
* a folder that holds anything else is refused, naming the job (or the files) it holds,
  unless ``--overwrite``: then the previous job's files (those its manifest lists, or for a
  job that stopped before finishing, everything it found absent when it started) are removed
  first, so old and new results never mix; files no flexlv job made are left alone;
* ``--resume`` (campaigns) continues the job of the same command in place;
* a folder whose campaign is running (its store lock held) is never overwritten;
* the folder must not be, or hold, a symbolic link (flexlv never writes through a link
  planted in ``--out`` onto a file outside it).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import shutil
from datetime import UTC, datetime
from pathlib import Path

from flexlv import __version__
from flexlv.errors import FlexlvInputError

__all__ = ["MANIFEST", "OutputFolderError", "claim_output_folder", "finish_output_folder"]

#: Name of the job manifest in an output folder.
MANIFEST = "flexlv-job.json"


class OutputFolderError(FlexlvInputError):
    """An output folder that cannot take this job's results (the message says why)."""


def _entries(path: Path) -> set[str]:
    return {p.name for p in path.iterdir() if p.name != MANIFEST}


def _read_manifest(path: Path) -> dict | None:
    """The folder's manifest, or None if there is none or it is not one of ours."""
    try:
        data = json.loads((path / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or not isinstance(data.get("command"), str):
        return None
    return data


def _job_files(manifest: dict, present: set[str]) -> set[str]:
    """The entries of ``present`` that the manifest's job made."""
    if manifest.get("status") == "complete" and isinstance(manifest.get("files"), list):
        return present & {str(f) for f in manifest["files"]}
    before = manifest.get("preexisting")
    before = {str(f) for f in before} if isinstance(before, list) else present
    return present - before


def _refuse_if_running(path: Path) -> None:
    """Refuse a folder whose campaign store is held by a running campaign."""
    for lock in path.glob("*.lock"):
        try:
            fh = open(lock, "a+")  # noqa: SIM115 - closed below
        except OSError:
            continue
        with contextlib.closing(fh):
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise OutputFolderError(
                    f"--out {path}: a campaign is running in this folder "
                    f"({lock.name} is held); wait for it or choose another folder") from None
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def _remove(path: Path, names: set[str]) -> None:
    for name in sorted(names):
        target = path / name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        else:
            target.unlink(missing_ok=True)


def _write_manifest(path: Path, data: dict) -> None:
    tmp = path / f".{MANIFEST}.tmp"
    tmp.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    tmp.replace(path / MANIFEST)


def claim_output_folder(path: Path, command: str, *, overwrite: bool = False,
                        resume: bool = False) -> Path:
    """Claim ``path`` for one job of ``command`` (see the module's rules).

    Parameters
    ----------
    path : Path
        The ``--out`` folder (created if missing).
    command : str
        The command that will write its results there (``"simulate"``, ``"montecarlo"``...).
    overwrite : bool
        Replace a previous job's results (``--overwrite``).
    resume : bool
        Continue the previous job of the same command (``--resume``).

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    OutputFolderError
        The folder is a link or holds one, cannot be created, holds another job's results
        (without ``overwrite``), holds a running campaign, or ``resume`` names a folder of
        another command.
    """
    if path.is_symlink():
        raise OutputFolderError(f"--out {path}: is a symbolic link; give the real folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        links = sorted(p.name for p in path.iterdir() if p.is_symlink())
    except OSError as exc:
        raise OutputFolderError(f"--out {path}: cannot create or read the folder "
                                f"({exc.strerror})") from None
    if links:
        raise OutputFolderError(
            f"--out {path}: holds symbolic links ({', '.join(links[:5])}); flexlv does not "
            "write through links: remove them or choose another folder")
    _refuse_if_running(path)
    present = _entries(path)
    manifest = _read_manifest(path)
    if resume:
        if manifest is not None and manifest["command"] != command:
            raise OutputFolderError(
                f"--out {path}: holds the results of `flexlv {manifest['command']}`, not a "
                f"{command} job to resume")
        preexisting = (manifest.get("preexisting", []) if manifest is not None else [])
        _claim(path, _new_manifest(command, preexisting))
        return path
    job = _job_files(manifest, present) if manifest is not None else set()
    if present and not overwrite:
        what = (f"the results of `flexlv {manifest['command']}` (started "
                f"{manifest.get('started_utc', '?')}, {manifest.get('status', '?')})"
                if manifest is not None and job else
                f"{len(present)} other entries ({', '.join(sorted(present)[:5])})")
        raise OutputFolderError(
            f"--out {path}: already holds {what}; add --overwrite to replace them, or choose "
            "another folder")
    if overwrite:
        try:
            _remove(path, job)
        except OSError as exc:
            raise OutputFolderError(f"--out {path}: cannot remove the earlier job's files "
                                    f"({exc.strerror or exc})") from None
    _claim(path, _new_manifest(command, sorted(_entries(path))))
    return path


def _claim(path: Path, manifest: dict) -> None:
    """Write the job's manifest: the first write of the job, so an unwritable folder (a
    read-only file system, a full disk) is refused here, before any work."""
    try:
        _write_manifest(path, manifest)
    except OSError as exc:
        with contextlib.suppress(OSError):
            (path / f".{MANIFEST}.tmp").unlink(missing_ok=True)
        raise OutputFolderError(f"--out {path}: cannot write in the folder "
                                f"({exc.strerror or exc})") from None


def _new_manifest(command: str, preexisting: list[str]) -> dict:
    return {"command": command, "flexlv_version": __version__,
            "started_utc": datetime.now(UTC).isoformat(timespec="seconds"),
            "status": "running", "preexisting": list(preexisting), "files": None}


def finish_output_folder(path: Path) -> None:
    """Mark the job in ``path`` complete, listing the files it made."""
    manifest = _read_manifest(path)
    if manifest is None:
        return
    before = set(manifest.get("preexisting") or [])
    made = sorted(n for n in _entries(path) if n not in before and not n.startswith("."))
    _write_manifest(path, manifest | {"status": "complete", "files": made})
