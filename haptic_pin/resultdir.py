"""Result folders written whole or not at all, holding one run each.

A :class:`ResultFolder` is opened *before* a run is computed: that checks the destination can be
written (and refuses a non-empty one without ``force``) so that a run is never computed for
nothing. The files are written into a hidden staging folder placed where a rename into the
destination always works, whatever the file system:

- destination exists (an empty folder, a mount point, a folder under a read-only parent):
  the staging folder is inside it; each file is renamed into place at the end;
- destination does not exist: the staging folder is beside it and is renamed to it at the end
  (one atomic rename).

A failure, Ctrl-C included, removes the staging folder (and any parent folder the toolkit
created), so nothing half-written is left. A staging folder left by a killed process (SIGKILL)
is removed by the next run that opens a folder there: its name holds the writer's process id.

Each run leaves a manifest (``.haptic-manifest.json``: the names of the files the toolkit
wrote). Writing again into the folder with ``force`` first removes those files, and only
those, so the folder holds one run and keeps the user's own files. A folder written before
manifests existed is cleaned by the toolkit's file-name patterns instead.
"""

from __future__ import annotations

import datetime
import fnmatch
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

from .exceptions import ConfigError, OutputError

__all__ = ["MANIFEST", "ResultFolder"]

MANIFEST = ".haptic-manifest.json"
"""File name of the list of files the toolkit wrote into a result folder."""
_STAGE = ".haptic-stage-"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    except OSError:
        return False
    return True


def _remove_stale_stages(where: Path) -> None:
    """Remove staging folders in ``where`` whose writing process no longer runs."""
    try:
        entries = list(where.iterdir())
    except OSError:
        return
    for entry in entries:
        if not entry.name.startswith(_STAGE):
            continue
        pid = entry.name[len(_STAGE) :].split("-", 1)[0]
        if pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid)):
            shutil.rmtree(entry, ignore_errors=True)


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


class ResultFolder:
    """The folder a run writes into (see the module docstring).

    Args:
        path: the destination folder, as the user gave it.
        force: allow a non-empty destination (the toolkit's earlier files there are replaced).
        patterns: glob patterns of the file names the toolkit writes (used to clean a folder
            that has no manifest).

    Use::

        folder = ResultFolder("out", force=False, patterns=("*.png",)).open()  # before computing
        with folder.writing() as staging:  # write files into ``staging``
            ...
        folder.written  # the paths, now in place

    or as a context manager (``with ResultFolder(...).open() as folder:``) that discards the
    staging folder when the block raises or ends without writing.
    """

    def __init__(self, path: str | os.PathLike, force: bool = False, patterns: tuple[str, ...] = ()):
        self.path = Path(path)
        self.force = force
        self.patterns = tuple(patterns)
        self.written: list[Path] = []
        self._stage: Path | None = None
        self._created: list[Path] = []

    @classmethod
    def timestamped(cls, prefix: str, root: str | os.PathLike = "haptic-results", patterns=()) -> ResultFolder:
        """A new folder ``root/<prefix>-<YYYYmmdd-HHMMSS>[-n]`` that does not exist yet."""
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        folder = Path(root) / f"{prefix}-{stamp}"
        n = 1
        while folder.exists():
            n += 1
            folder = Path(root) / f"{prefix}-{stamp}-{n}"
        return cls(folder, False, patterns)

    def __repr__(self) -> str:
        state = "written" if self.written else "open" if self._stage else "not opened"
        return f"ResultFolder({str(self.path)!r}, force={self.force}, {state})"

    @property
    def staging(self) -> Path:
        """The hidden folder the files are written into until :meth:`commit`."""
        if self._stage is None:
            raise OutputError(f"the result folder {self.path} is not open", str(self.path))
        return self._stage

    def open(self) -> ResultFolder:
        """Check the destination and create the staging folder (call it before computing).

        Raises:
            ConfigError: the destination is a file, or a non-empty folder without ``force``.
            OutputError: the destination (or its parent) cannot be written.
        """
        if self._stage is not None:
            return self
        path = self.path
        if path.exists() and not path.is_dir():
            raise ConfigError(f"{path} exists and is not a folder", "out")
        if path.is_dir():
            _remove_stale_stages(path)
            try:
                entries = [e for e in path.iterdir() if not e.name.startswith(_STAGE)]
            except OSError as exc:
                raise OutputError(f"cannot read the result folder {path}: {_reason(exc)}", str(path)) from None
            if entries and not self.force:
                raise ConfigError(f"{path} is not empty; use --force to write into it", "out")
            where = path
        else:
            missing = []
            parent = path.parent
            while not parent.exists():
                missing.append(parent)
                parent = parent.parent
            if not parent.is_dir():
                raise OutputError(f"cannot create {path}: {parent} is not a folder", str(path))
            try:
                for folder in reversed(missing):
                    folder.mkdir()
                    self._created.append(folder)
            except OSError as exc:
                self._remove_created()
                raise OutputError(f"cannot create {path}: {_reason(exc)}", str(path)) from None
            where = path.parent
            _remove_stale_stages(where)
        try:
            self._stage = Path(tempfile.mkdtemp(prefix=f"{_STAGE}{os.getpid()}-", dir=where))
        except OSError as exc:
            self._remove_created()
            what = f"cannot write into {path}" if path.is_dir() else f"cannot create {path}"
            raise OutputError(f"{what}: {_reason(exc)}", str(path)) from None
        return self

    @contextmanager
    def writing(self):
        """Yield the staging folder to write into; commit at the end, discard on any error.

        Raises:
            OutputError: a file could not be written (names the destination, not the staging
                folder; e.g. "No space left on device").
        """
        stage = self.open().staging
        try:
            yield stage
            self.commit()
        except OSError as exc:
            self.discard()
            raise OutputError(f"cannot write the results into {self.path}: {_reason(exc)}", str(self.path)) from None
        except BaseException:
            self.discard()
            raise

    def _previous(self) -> list[Path]:
        """Files of an earlier run in the destination (from its manifest, else by pattern)."""
        manifest = self.path / MANIFEST
        try:
            names = json.loads(manifest.read_text(encoding="utf-8"))["files"]
            names = [n for n in names if isinstance(n, str) and "/" not in n and n not in ("", ".", "..")]
        except (OSError, ValueError, KeyError, TypeError):
            names = [e.name for e in self.path.iterdir() if any(fnmatch.fnmatch(e.name, p) for p in self.patterns)]
        return [self.path / n for n in names]

    def commit(self) -> list[Path]:
        """Move the staged files into the destination (replacing the toolkit's earlier files
        there, keeping the user's); returns the paths written."""
        stage = self.staging
        names = sorted(p.name for p in stage.iterdir())
        (stage / MANIFEST).write_text(json.dumps({"files": names}, indent=1) + "\n", encoding="utf-8")
        if self.path.is_dir():
            for old in self._previous():
                if old.is_file() or old.is_symlink():
                    old.unlink()
            for name in [*names, MANIFEST]:
                os.replace(stage / name, self.path / name)
            stage.rmdir()
        else:
            os.rename(stage, self.path)
        self._stage = None
        self._created = []
        self.written = [self.path / n for n in names]
        return self.written

    def discard(self) -> None:
        """Remove the staging folder and the parent folders :meth:`open` created."""
        if self._stage is not None:
            shutil.rmtree(self._stage, ignore_errors=True)
            self._stage = None
        self._remove_created()

    def _remove_created(self) -> None:
        for folder in reversed(self._created):
            try:
                folder.rmdir()
            except OSError:
                break
        self._created = []

    def __enter__(self) -> ResultFolder:
        return self.open()

    def __exit__(self, *exc_info) -> None:
        if self._stage is not None:
            self.discard()
