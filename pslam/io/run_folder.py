"""Output folders of a run: checked before the work, filled through a staging folder, marked
complete by a manifest written last.

Storage model. A finished run's folder holds its files and ``manifest.json``::

    {"complete": true, "command": "slam", "arguments": {...}, "created": "2025-...Z",
     "files": [{"path": "map.png", "bytes": 5123}, ...]}

``files`` lists every file of the run (paths relative to the folder, ``/``-separated, sorted),
never the manifest itself. Invariants:

* a folder without a manifest whose ``complete`` is true is not a finished run (it was
  interrupted, or it is being written);
* while a run works, its files go into a hidden staging folder inside the output folder
  (``.pslam-staging-<pid>-<hex>/``, the same file system, so moving a file in is a rename); only
  :meth:`RunFolder.commit` touches the previous content: it deletes the old manifest, then the
  files that manifest lists, renames the new files into place and writes the new manifest;
* an exception or ``KeyboardInterrupt`` before the commit (:meth:`RunFolder.abort`) removes the
  staging folder (and the output folder when this run created it and it is empty): the previous
  run, if any, is left as it was, and nothing half-written stays behind;
* files that no manifest lists are never deleted: :meth:`RunFolder.prepare` with ``overwrite``
  refuses, naming them.

The checks (:meth:`RunFolder.prepare`) are cheap and run before any work: the path is a file; the
folder cannot be created or written; it is not empty and ``overwrite`` is not given; or it holds
files no manifest lists. They raise :class:`OutputFolderError` (a ``ValueError``), whose message
starts with the folder's label (``--out DIR`` in the command line).

``in_place_marker`` serves runs that live in their folder and continue there (``pslam train``:
checkpoints, ``--resume``): no staging, an existing folder is accepted only when it holds the
marker file (the command checks the rest), the old manifest is removed at the start, and the new
one lists every file under the folder at the end.
"""
from __future__ import annotations

import json
import os
import secrets
import shutil
import time
from collections.abc import Callable
from pathlib import Path

from pslam.io.atomic import is_temporary, write_text_atomic
from pslam.io.json_out import to_json

MANIFEST = "manifest.json"
STAGING_PREFIX = ".pslam-staging-"
#: The option that allows replacing a previous run, named in the messages.
OVERWRITE_OPTION = "--overwrite"


class OutputFolderError(ValueError):
    """An output folder that cannot take a new run; the message names the folder and what to do."""


def read_manifest(folder: str | Path) -> dict | None:
    """The complete manifest of ``folder``, or ``None`` (none, unreadable, or not ``complete``)."""
    try:
        m = json.loads((Path(folder) / MANIFEST).read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(m, dict) or m.get("complete") is not True or not isinstance(m.get("files"), list):
        return None
    return m


def _files_under(folder: Path) -> list[str]:
    """Relative ``/``-paths of every file under ``folder`` except the manifest, staging folders and
    :func:`~pslam.io.atomic.atomic_path`'s temporary files."""
    found = []
    for root, dirs, files in os.walk(folder):
        dirs[:] = sorted(d for d in dirs if not d.startswith(STAGING_PREFIX))
        rel = Path(root).relative_to(folder)
        found += [(rel / f).as_posix() for f in files if not is_temporary(f)]
    return sorted(f for f in found if f != MANIFEST)


def _remove_stale_staging(folder: Path) -> None:
    """Remove the staging folders of runs whose process is gone (killed without clean-up)."""
    for entry in folder.glob(f"{STAGING_PREFIX}*"):
        try:
            pid = int(entry.name[len(STAGING_PREFIX):].split("-")[0])
            os.kill(pid, 0)
        except ProcessLookupError:
            shutil.rmtree(entry, ignore_errors=True)
        except (ValueError, OSError):
            continue


def _names(items, limit: int = 6) -> str:
    items = list(items)
    more = f" and {len(items) - limit} more" if len(items) > limit else ""
    return ", ".join(items[:limit]) + more


class RunFolder:
    """One run's output folder (module docstring: the rule and its invariants).

    Use as a context manager: entering calls :meth:`prepare` (the checks; raises
    :class:`OutputFolderError`), the body writes its files into :attr:`staging`, a normal exit
    calls :meth:`commit`, an exception :meth:`abort`::

        with RunFolder("out/slam", "slam", vars(args), overwrite=args.overwrite) as run:
            result = work()                       # a bad folder has failed before this
            write_files(run.staging, result)
        print(run.files)                          # final paths, manifest last

    ``arguments``: JSON-able options recorded in the manifest (others are written as ``str``).
    ``check(path)``: the command's own checks of the folder, run after these and before anything
    is created or removed (its exceptions pass through).
    """

    def __init__(self, path: str | Path, command: str, arguments: dict | None = None, *,
                 overwrite: bool = False, in_place_marker: str | None = None, label: str | None = None,
                 check: Callable[[Path], None] | None = None):
        if overwrite and in_place_marker:
            raise ValueError("overwrite and in_place_marker exclude each other")
        self.path = Path(path)
        self.command = command
        self.arguments = {k: v if isinstance(v, (str, int, float, bool, list, type(None))) else str(v)
                          for k, v in (arguments or {}).items()}
        self.overwrite = overwrite
        self.in_place_marker = in_place_marker
        self.label = label or str(self.path)
        self.check = check
        self.staging: Path | None = None
        self.files: list[Path] = []             # after commit: the run's files, then the manifest
        self._previous: list[str] = []          # files of the run being replaced
        self._created: list[Path] = []          # folders this run created, deepest last

    # ------------------------------------------------------------------ the checks

    def prepare(self) -> Path:
        """Check the folder, create it and the staging folder; returns :attr:`staging`."""
        p = self.path
        if p.exists() and not p.is_dir():
            raise OutputFolderError(f"{self.label}: is a file, not a folder; choose a folder")
        if p.is_dir():
            self._check_existing()
        if self.check is not None:
            self.check(p)                               # the command's own checks, before any change
        if not p.is_dir():
            missing = [a for a in [p, *p.parents] if not a.exists()][::-1]
            try:
                p.mkdir(parents=True)
            except OSError as e:
                raise OutputFolderError(f"{self.label}: cannot create the folder: {e.strerror or e}") from None
            self._created = missing
        if self.in_place_marker:
            if not os.access(p, os.W_OK | os.X_OK):
                raise OutputFolderError(f"{self.label}: the folder is not writable")
            (p / MANIFEST).unlink(missing_ok=True)          # the run changes: no longer complete
            self.staging = p
            return p
        try:
            self.staging = Path(p / f"{STAGING_PREFIX}{os.getpid()}-{secrets.token_hex(4)}")
            self.staging.mkdir()
        except OSError as e:
            self.staging = None
            self._remove_created()
            raise OutputFolderError(f"{self.label}: cannot write into the folder: {e.strerror or e}") from None
        return self.staging

    def _check_existing(self) -> None:
        p = self.path
        _remove_stale_staging(p)
        try:
            entries = sorted(e.name for e in os.scandir(p))
        except OSError as e:
            raise OutputFolderError(f"{self.label}: cannot read the folder: {e.strerror or e}") from None
        if not entries:
            return
        if self.in_place_marker:
            if not (p / self.in_place_marker).is_file():
                raise OutputFolderError(f"{self.label}: is not empty and holds no {self.in_place_marker} of a "
                                        f"'pslam {self.command}' run ({_names(entries)}); choose a new or empty folder")
            return
        manifest = read_manifest(p)
        if manifest is None:
            raise OutputFolderError(
                f"{self.label}: is not empty ({_names(entries)}) and holds no complete {MANIFEST} of a pslam run; "
                f"choose a new or empty folder ({OVERWRITE_OPTION} replaces only the files a pslam run listed in "
                f"its {MANIFEST})")
        listed = [str(f.get("path")) for f in manifest["files"] if isinstance(f, dict)]
        if not self.overwrite:
            raise OutputFolderError(
                f"{self.label}: holds the files of a previous 'pslam {manifest.get('command', '?')}' run "
                f"({len(listed)} files, {MANIFEST}); give {OVERWRITE_OPTION} to replace them, or choose another folder")
        present = set(_files_under(p))
        unknown = sorted(present - set(listed))
        if unknown:
            raise OutputFolderError(
                f"{self.label}: holds files that its {MANIFEST} does not list: {_names(unknown)}; pslam deletes only "
                f"the files it wrote: move these away or choose another folder")
        # only listed files found inside the folder (no symlinked folders followed), never a
        # "../" or absolute path that an edited manifest might hold
        self._previous = sorted(present & set(listed))

    # ------------------------------------------------------------------ the end of the run

    def commit(self) -> list[Path]:
        """Replace the previous run's files with the staged ones and write the manifest last;
        returns :attr:`files` (final paths, the manifest last)."""
        if self.staging is None:
            raise RuntimeError("commit() before prepare()")
        p = self.path
        if self.in_place_marker:
            names = _files_under(p)
        else:
            names = _files_under(self.staging)
            (p / MANIFEST).unlink(missing_ok=True)          # from here on the folder is not complete
            for rel in self._previous:
                target = p / rel
                if target.is_file() or target.is_symlink():
                    target.unlink()
                self._prune(target.parent)
            for rel in names:
                target = p / rel
                target.parent.mkdir(parents=True, exist_ok=True)
                os.replace(self.staging / rel, target)
            shutil.rmtree(self.staging, ignore_errors=True)
        self.staging = p if self.in_place_marker else None
        manifest = {"complete": True, "command": self.command, "arguments": self.arguments,
                    "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                    "files": [{"path": rel, "bytes": (p / rel).stat().st_size} for rel in names]}
        write_text_atomic(p / MANIFEST, to_json(manifest, indent=1))
        self.files = [p / rel for rel in names] + [p / MANIFEST]
        return self.files

    def abort(self) -> None:
        """Remove the staging folder, and the output folder if this run created it and it is empty."""
        if self.staging is not None and not self.in_place_marker:
            shutil.rmtree(self.staging, ignore_errors=True)
        self.staging = None
        self._remove_created()

    def _prune(self, folder: Path) -> None:
        """Remove now-empty sub-folders of the output folder from ``folder`` upwards."""
        while folder != self.path and self.path in folder.parents:
            try:
                folder.rmdir()
            except OSError:
                return
            folder = folder.parent

    def _remove_created(self) -> None:
        for folder in reversed(self._created):
            try:
                folder.rmdir()
            except OSError:
                return
        self._created = []

    def __enter__(self) -> RunFolder:
        if self.staging is None:                    # not prepared yet
            self.prepare()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        if exc_type is None:
            try:
                self.commit()
            except BaseException:
                self.abort()
                raise
        else:
            self.abort()
        return False
