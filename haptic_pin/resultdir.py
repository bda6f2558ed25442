"""Result folders written whole or not at all, holding one run each, never losing the user's files.

A :class:`ResultFolder` is opened *before* a run is computed: that checks the destination can be
written, refuses a non-empty one without ``force``, and takes the folder's lock, so that a run is
never computed for nothing and two runs into one folder cannot both succeed (the second is
refused at once, naming the first's process). The folder is created at once if it does not exist
(with the mode the umask gives, as any new folder), and the files are written into a hidden
staging folder inside it, then renamed into place at the end (a rename within one folder always
works, mount points and folders under read-only parents included).

What the toolkit wrote is known by the folder's manifest (``.haptic-manifest.json``): each file's
name, size and modification time as written. ``force`` removes files listed there whose size and
time still match, and nothing else, ever:

- no manifest, or one that cannot be read: ``force`` is refused (naming the folder) unless the
  folder holds nothing but the toolkit's own hidden bookkeeping;
- a listed file changed since it was written, or a file of the user's (unlisted) whose name the
  run writes (``patterns``): refused before computing, the file named;
- a file that appears during the run is kept (the run refuses to overwrite it, at the end).

A failure, Ctrl-C included, removes the staging folder and the folders the run created (only if
nothing else appeared in them), so nothing half-written is left. A staging folder left by a killed
process (SIGKILL) is removed by the next run into that folder, and a folder such a run had
created and left holding only its hidden bookkeeping by the next run beside it.

Live entries (:meth:`ResultFolder.claim_file`, :meth:`ResultFolder.claim_folder`) are written in
place while the run goes (a sweep's plan and its dataset of finished points, which must survive a
kill): they are listed in the manifest as soon as they are made, and a failed run removes them only
while they hold no results (a sweep's points done are kept, for ``--resume``).
"""

from __future__ import annotations

import datetime
import fnmatch
import json
import os
import shutil
import tempfile
import weakref
from contextlib import contextmanager
from pathlib import Path

from .exceptions import ConfigError, OutputError
from .folder_lock import LOCK, STAGE, FolderLock, os_reason, remove_abandoned, remove_stale_stages
from .manifest import MANIFEST, MANIFEST_FORMAT, bookkeeping, fingerprint, plain_name, read_manifest

__all__ = ["LOCK", "MANIFEST", "MANIFEST_FORMAT", "ResultFolder", "atomic_write", "discard_open_folders"]

_OPEN: weakref.WeakSet = weakref.WeakSet()


def discard_open_folders() -> None:
    """Discard every folder still open in this process (the command line's last resort when a
    command fails: whatever the error path, no staging folder or empty folder is left)."""
    for folder in list(_OPEN):
        folder.discard()


def atomic_write(target: Path, data: bytes) -> None:
    """Write ``data`` as ``target``: into a hidden temporary file beside it (``.<name>.tmp-*``),
    flushed to disk, given the umask's mode, renamed over ``target``; a failure leaves nothing."""
    target = Path(target)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name.lstrip('.')}.tmp-", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


class ResultFolder:
    """The folder a run writes into (see the module docstring).

    Args:
        path: the destination folder, as the user gave it.
        force: allow a non-empty destination (the toolkit's earlier files there, by its manifest,
            are replaced; the user's files are kept).
        patterns: glob patterns of the file names the run may write: a file of the user's by such
            a name is refused before computing (it would have to be overwritten).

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
        self._lock: FolderLock | None = None
        self._previous: dict = {"files": {}, "folders": {}}
        self._live_files: dict[str, dict] = {}
        self._live_folders: dict[str, list[str]] = {}
        self._made_live: list[str] = []
        self._manifest_before: bytes | None = None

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

    # ------------------------------------------------------------------ opening
    def open(self) -> ResultFolder:
        """Check the destination, take its lock and create the staging folder (call it before
        computing).

        Raises:
            ConfigError: the destination is a file; a non-empty folder without ``force``; with
                ``force``, a folder whose manifest is missing or unreadable, a listed file changed
                since written, a file of the user's by a name the run writes; another run holds
                the folder.
            OutputError: the destination (or its parent) cannot be created or written.
        """
        if self._stage is not None:
            return self
        path = self.path
        if path.is_symlink() and not path.exists():
            raise ConfigError(f"{path} is a broken symbolic link", "out")
        if path.exists() and not path.is_dir():
            raise ConfigError(f"{path} exists and is not a folder", "out")
        created = False
        if not path.exists():
            created = self._create()
        try:
            self._lock = FolderLock(path, created)
            remove_stale_stages(path)
            self._check_contents()
            self._stage = Path(tempfile.mkdtemp(prefix=f"{STAGE}{os.getpid()}-", dir=path))
        except OSError as exc:
            self._close()
            raise OutputError(f"cannot write into {path}: {os_reason(exc)}", str(path)) from None
        except BaseException:
            self._close()
            raise
        _OPEN.add(self)
        return self

    def _create(self) -> bool:
        """Create the destination and its missing parents; True if this run made the folder."""
        path = self.path
        missing = []
        parent = path.parent
        while not parent.exists():
            missing.append(parent)
            parent = parent.parent
        if not parent.is_dir():
            raise OutputError(f"cannot create {path}: {parent} is not a folder", str(path))
        remove_abandoned(path.parent if path.parent.exists() else parent)
        try:
            for folder in reversed(missing):
                folder.mkdir()
                self._created.append(folder)
            path.mkdir()
        except FileExistsError:  # (another run, or the user, made it meanwhile: checked as any folder)
            return False
        except OSError as exc:
            self._remove_created()
            raise OutputError(f"cannot create {path}: {os_reason(exc)}", str(path)) from None
        self._created.append(path)
        return True

    def _check_contents(self) -> None:
        path = self.path
        try:
            names = sorted(e.name for e in path.iterdir() if not bookkeeping(e.name))
        except OSError as exc:
            raise OutputError(f"cannot read the result folder {path}: {os_reason(exc)}", str(path)) from None
        has_manifest = (path / MANIFEST).exists()
        if not names and not has_manifest:
            return
        if not self.force:
            if names:
                raise ConfigError(f"{path} is not empty; use --force to write into it", "out")
        manifest = read_manifest(path) if has_manifest else None
        if manifest is None:
            if not names:  # (an unreadable manifest alone: the toolkit's own, replaced)
                return
            why = "its manifest cannot be read" if has_manifest else f"it has no manifest ({MANIFEST})"
            raise ConfigError(
                f"{path} holds files the toolkit cannot tell from yours ({why}): nothing there is removed or "
                "replaced; write into an empty or new folder",
                "out",
            )
        self._manifest_before = (path / MANIFEST).read_bytes()
        for name, fp in manifest["files"].items():
            now = fingerprint(path / name)
            if now is not None and now != fp:
                raise ConfigError(
                    f"{path / name} was changed since the toolkit wrote it: it is kept, so --force cannot replace "
                    "it; move it away or write into another folder",
                    "out",
                )
        for name, patterns in manifest["folders"].items():
            self._check_toolkit_folder(path / name, patterns)
        toolkit = set(manifest["files"]) | set(manifest["folders"])
        for name in names:
            if name not in toolkit and any(fnmatch.fnmatch(name, p) for p in self.patterns):
                raise ConfigError(
                    f"{path / name} is not the toolkit's (not in the folder's manifest) but this run writes a file "
                    "of that name: move it away or write into another folder",
                    "out",
                )
        self._previous = manifest

    def _check_toolkit_folder(self, folder: Path, patterns) -> None:
        """A folder of the toolkit's (a live folder of an earlier run) may hold only its files."""
        if not folder.exists():
            return
        if folder.is_symlink() or not folder.is_dir():
            raise ConfigError(f"{folder} is not the folder the toolkit wrote there: it is kept; move it away", "out")
        for entry in folder.iterdir():
            ours = entry.is_file() and not entry.is_symlink() and any(fnmatch.fnmatch(entry.name, p) for p in patterns)
            if not ours:
                raise ConfigError(
                    f"{entry} is not the toolkit's ({folder.name}/ holds only {', '.join(patterns)}): it is kept; move "
                    "it away or write into another folder",
                    "out",
                )

    # ------------------------------------------------------------------ live entries
    def claim_file(self, name: str, data: bytes) -> Path:
        """Write ``data`` as ``name`` in the destination now (atomically) and list it in the
        manifest at once: a file the run needs in place while it goes (a sweep's plan).

        Raises:
            ConfigError: ``name`` is a file of the user's.
        """
        self._claimable(name)
        target = self.path / name
        atomic_write(target, data)
        self._live_files[name] = fingerprint(target)
        self._made_live.append(name)
        self._write_manifest(self._covering())
        return target

    def adopt_file(self, name: str) -> Path:
        """Keep ``name``, a live file of the earlier run listed in the manifest, as this run's
        (``--resume``: the sweep's plan).

        Raises:
            ConfigError: it is not listed, or was changed since it was written.
        """
        target = self.path / name
        fp = self._previous["files"].get(name)
        if fp is None:
            raise ConfigError(f"{target} is not in the folder's manifest: not written by this toolkit", "out")
        if fingerprint(target) != fp:
            raise ConfigError(f"{target} was changed since the toolkit wrote it: refused", "out")
        self._live_files[name] = fp
        return target

    def claim_folder(self, name: str, patterns: tuple[str, ...], keep: bool = False) -> Path:
        """A sub-folder the run fills in place while it goes (a sweep's dataset), listed in the
        manifest at once with the patterns of its files. An earlier run's (by the manifest) is
        emptied of its files, or with ``keep`` kept as it is (``--resume``).

        Raises:
            ConfigError: ``name`` is the user's, or holds a file that is not the toolkit's.
        """
        target = self.path / name
        earlier = self._previous["folders"].get(name)
        if earlier is not None:
            self._check_toolkit_folder(target, earlier)
            if not keep:
                for entry in target.iterdir() if target.exists() else ():
                    entry.unlink()
        elif keep:
            raise ConfigError(f"{target} is not in the folder's manifest: not written by this toolkit", "out")
        else:
            self._claimable(name)
        if not target.exists():
            target.mkdir()
            self._made_live.append(name)
        self._live_folders[name] = list(patterns)
        self._write_manifest(self._covering())
        return target

    def _claimable(self, name: str) -> None:
        if not plain_name(name) or bookkeeping(name):
            raise ValueError(f"not a file name of a result folder: {name!r}")
        if self._stage is None:
            raise OutputError(f"the result folder {self.path} is not open", str(self.path))
        target = self.path / name
        if os.path.lexists(target) and name not in self._previous["files"] and name not in self._previous["folders"]:
            raise ConfigError(f"{target} is not the toolkit's (not in the folder's manifest): it is kept", "out")

    def _covering(self, staged: dict | None = None) -> dict:
        """A manifest that lists every file of the toolkit's now in the folder (the earlier run's
        not yet removed, this run's live entries, and ``staged``)."""
        files = {**self._previous["files"], **self._live_files, **(staged or {})}
        folders = {**self._previous["folders"], **self._live_folders}
        for name in folders:
            files.pop(name, None)
        return {"files": files, "folders": folders}

    def _write_manifest(self, manifest: dict) -> None:
        body = {"format": MANIFEST_FORMAT, "files": manifest["files"], "folders": manifest["folders"]}
        atomic_write(self.path / MANIFEST, (json.dumps(body, indent=1, sort_keys=True) + "\n").encode())

    # ------------------------------------------------------------------ writing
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
        except OutputError:
            self.discard()
            raise
        except OSError as exc:
            self.discard()
            raise OutputError(f"cannot write the results into {self.path}: {os_reason(exc)}", str(self.path)) from None
        except BaseException:
            self.discard()
            raise

    def commit(self) -> list[Path]:
        """Move the staged files into the destination, replacing the earlier run's files there
        (by its manifest; the user's are kept); returns the paths written.

        Raises:
            OutputError: a file by a name this run writes appeared (or changed) during the run: it
                is kept and nothing is written.
        """
        stage, path = self.staging, self.path
        names = sorted(p.name for p in stage.iterdir())
        for name in names:
            live = name in self._live_files or name in self._live_folders
            if not (stage / name).is_file() or bookkeeping(name) or live:
                raise OutputError(f"cannot write {name!r} into {path}: not a file the toolkit may write", str(path))
            target = path / name
            listed = self._previous["files"].get(name)
            if os.path.lexists(target) and (listed is None or fingerprint(target) != listed):
                raise OutputError(
                    f"cannot write the results into {path}: {target} appeared or changed during the run; it is kept "
                    "and nothing was written",
                    str(path),
                )
        staged = {name: fingerprint(stage / name) for name in names}
        self._write_manifest(self._covering(staged))  # (a kill from here on leaves every file listed)
        for name, fp in self._previous["files"].items():
            if name in self._live_files or name in staged:
                continue
            if fingerprint(path / name) == fp:
                (path / name).unlink()
        for name, patterns in self._previous["folders"].items():
            if name in self._live_folders or not (path / name).is_dir():
                continue
            for entry in (path / name).iterdir():
                if entry.is_file() and any(fnmatch.fnmatch(entry.name, p) for p in patterns):
                    entry.unlink()
            try:
                (path / name).rmdir()
            except OSError:
                pass
        for name in names:
            os.replace(stage / name, path / name)
        final = {name: fingerprint(path / name) for name in names}
        self._previous = {"files": {}, "folders": {}}
        self._write_manifest(self._covering(final))
        stage.rmdir()
        self._stage = None
        self._created = []
        self._made_live = []
        self._close()
        self.written = [path / n for n in names]
        return self.written

    def discard(self) -> None:
        """Remove the staging folder, this run's live entries while they hold no results (a
        live folder with files in it is kept, and the manifest listing it), and the folders
        :meth:`open` created (if nothing else appeared in them); release the lock."""
        if self._stage is not None:
            shutil.rmtree(self._stage, ignore_errors=True)
            self._stage = None
        if self._lock is not None:
            results = any(
                (self.path / name).is_dir() and any((self.path / name).iterdir()) for name in self._live_folders
            )
            if not results:
                self._remove_live()
        self._close()

    def _remove_live(self) -> None:
        for name in self._made_live:
            target = self.path / name
            try:
                if target.is_dir() and not target.is_symlink():
                    target.rmdir()
                elif fingerprint(target) == self._live_files.get(name):
                    target.unlink()
            except OSError:
                pass
        self._made_live = []
        if self._live_files or self._live_folders:
            try:
                if self._manifest_before is None:
                    (self.path / MANIFEST).unlink(missing_ok=True)
                else:
                    atomic_write(self.path / MANIFEST, self._manifest_before)
            except OSError:
                pass

    def _close(self) -> None:
        if self._lock is not None:
            self._lock.release()
            self._lock = None
        self._remove_created()
        _OPEN.discard(self)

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
