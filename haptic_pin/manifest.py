"""A result folder's manifest (``.haptic-manifest.json``): the files the toolkit wrote, each by
name, size and modification time as written (:func:`fingerprint`), and the folders it claimed
with their patterns; read back strictly (:func:`read_manifest`: anything it does not write is no
manifest), and the toolkit's own hidden bookkeeping told from the user's files. Used by
:class:`haptic_pin.resultdir.ResultFolder`.
"""

from __future__ import annotations

from pathlib import Path

from .exceptions import ConfigError, HapticError
from .folder_lock import LOCK, STAGE
from .reader import load_tree

__all__ = ["MANIFEST", "MANIFEST_FORMAT", "bookkeeping", "fingerprint", "plain_name", "read_manifest"]


MANIFEST = ".haptic-manifest.json"
"""File name of the list of files the toolkit wrote into a result folder."""


MANIFEST_FORMAT = "haptic-pin result folder 2"


def bookkeeping(name: str) -> bool:
    """The toolkit's hidden files in a result folder (never the user's)."""
    return name in (LOCK, MANIFEST) or name.startswith((STAGE, f".{MANIFEST.lstrip('.')}.tmp-"))


def fingerprint(path: Path) -> dict | None:
    """Size and modification time of a regular file as the manifest records them (None: not a
    regular file, or gone)."""
    try:
        info = path.lstat()
    except OSError:
        return None
    if not (info.st_mode & 0o170000 == 0o100000):
        return None
    return {"size": info.st_size, "mtime_ns": info.st_mtime_ns}


def plain_name(name) -> bool:
    return isinstance(name, str) and name not in ("", ".", "..") and "/" not in name and "\0" not in name


def read_manifest(folder: Path) -> dict | None:
    """The manifest's {"files": {name: fingerprint}, "folders": {name: [patterns]}}, or None when
    it is missing, unreadable or not one the toolkit writes."""
    try:
        data = load_tree(folder / MANIFEST, "manifest", fmt="json", error=ConfigError)
    except HapticError:
        return None
    if not isinstance(data, dict) or data.get("format") != MANIFEST_FORMAT:
        return None
    files, folders = data.get("files"), data.get("folders", {})
    if not isinstance(files, dict) or not isinstance(folders, dict):
        return None
    for name, fp in files.items():
        if not (plain_name(name) and not bookkeeping(name) and isinstance(fp, dict)):
            return None
        if not all(type(fp.get(k)) is int for k in ("size", "mtime_ns")) or set(fp) != {"size", "mtime_ns"}:
            return None
    for name, patterns in folders.items():
        if not (plain_name(name) and not bookkeeping(name) and name not in files and isinstance(patterns, list)):
            return None
        if not patterns or not all(isinstance(p, str) and plain_name(p) for p in patterns):
            return None
    return {"files": dict(files), "folders": {k: list(v) for k, v in folders.items()}}
