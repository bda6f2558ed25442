"""Result folders: a new folder per run, never overwriting a non-empty one without --force."""

from __future__ import annotations

import datetime
from pathlib import Path

from haptic_pin import ConfigError


def result_folder(out: str | None, force: bool, prefix: str) -> Path:
    """The folder to write into: ``out``, or a new timestamped folder under ./haptic-results/.

    Raises:
        ConfigError: ``out`` exists, is not empty and ``force`` is not set.
    """
    if out is None:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        folder = Path("haptic-results") / f"{prefix}-{stamp}"
        n = 1
        while folder.exists():
            n += 1
            folder = Path("haptic-results") / f"{prefix}-{stamp}-{n}"
    else:
        folder = Path(out)
        if folder.exists() and not folder.is_dir():
            raise ConfigError(f"--out {folder} exists and is not a folder")
        if folder.is_dir() and any(folder.iterdir()) and not force:
            raise ConfigError(f"--out {folder} is not empty; use --force to write into it")
    return folder
