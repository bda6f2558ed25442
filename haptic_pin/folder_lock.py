"""A result folder's lock and the leftovers of killed runs: the exclusive ``flock`` a run holds on
``.haptic-lock`` while it writes (released by the kernel when the process dies, even by SIGKILL),
who holds it, and the staging folders and abandoned folders a killed run left, recognised by
their writer's process id no longer running. Used by :class:`haptic_pin.resultdir.ResultFolder`.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import socket
from pathlib import Path

from .exceptions import ConfigError, OutputError

__all__ = ["HOST", "LOCK", "STAGE", "FolderLock", "lock_holder", "os_reason", "remove_abandoned",
           "remove_stale_stages", "stale_stage"]


LOCK = ".haptic-lock"
"""File name of a result folder's lock (held by the run writing into it, removed at its end)."""


STAGE = ".haptic-stage-"


HOST = socket.gethostname()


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


def stale_stage(entry: Path) -> bool:
    pid = entry.name[len(STAGE) :].split("-", 1)[0]
    return entry.name.startswith(STAGE) and pid.isdigit() and int(pid) != os.getpid() and not _alive(int(pid))


def remove_stale_stages(where: Path) -> None:
    """Remove staging folders in ``where`` whose writing process no longer runs."""
    try:
        entries = list(where.iterdir())
    except OSError:
        return
    for entry in entries:
        if stale_stage(entry):
            shutil.rmtree(entry, ignore_errors=True)


def os_reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


class FolderLock:
    """An exclusive lock on a result folder: ``flock`` on its lock file (released by the kernel
    when the process dies, even by SIGKILL), the file removed when the run ends."""

    def __init__(self, folder: Path, created: bool):
        import fcntl

        path = folder / LOCK
        for _ in range(20):
            try:
                fd = os.open(path, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666)
            except OSError as exc:
                raise OutputError(f"cannot write into {folder}: {os_reason(exc)}", str(folder)) from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                    raise OutputError(f"cannot lock {folder}: {os_reason(exc)}", str(folder)) from None
                holder = lock_holder(path)
                raise ConfigError(
                    f"{folder} is being written by another haptic run{holder}: wait for it to end, or choose "
                    "another --out",
                    "out",
                ) from None
            try:
                same = os.fstat(fd).st_ino == os.stat(path).st_ino  # (not a lock file its owner just removed)
            except OSError:
                same = False
            if same:
                break
            os.close(fd)
        else:  # pragma: no cover - another process removing the lock file 20 times in a row
            raise ConfigError(f"{folder} is being written by another haptic run", "out")
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps({"pid": os.getpid(), "host": HOST, "created": created}).encode())
        self.fd, self.path = fd, path

    def release(self) -> None:
        if self.fd is None:
            return
        try:
            self.path.unlink()
        except OSError:
            pass
        os.close(self.fd)
        self.fd = None


def lock_holder(path: Path) -> str:
    try:
        data = json.loads(path.read_text()[:200])
        return f" (process {int(data['pid'])} on {str(data['host'])[:64]})"
    except (OSError, ValueError, KeyError, TypeError):
        return ""


def remove_abandoned(parent: Path) -> None:
    """Remove folders of ``parent`` that a killed run created and left holding only its hidden
    bookkeeping (its lock, not held, and staging folders of dead processes)."""
    import fcntl

    try:
        children = [c for c in parent.iterdir() if c.is_dir() and not c.is_symlink()]
    except OSError:
        return
    for child in children:
        try:
            names = [e.name for e in child.iterdir()]
        except OSError:
            continue
        if LOCK not in names or not all(n == LOCK or stale_stage(child / n) for n in names):
            continue
        try:
            info = json.loads((child / LOCK).read_text()[:200])
            if not (info.get("created") is True and info.get("host") == HOST and not _alive(int(info["pid"]))):
                continue
            fd = os.open(child / LOCK, os.O_RDWR)
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            for name in names:
                if name != LOCK:
                    shutil.rmtree(child / name, ignore_errors=True)
            (child / LOCK).unlink()
            child.rmdir()
        except OSError:
            pass
        finally:
            os.close(fd)
