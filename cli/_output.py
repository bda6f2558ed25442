"""Result folders: one run per folder, checked before the run, written whole or not at all."""

from __future__ import annotations

from haptic_pin.resultdir import ResultFolder


def result_folder(out: str | None, force: bool, prefix: str, patterns: tuple[str, ...] = ()) -> ResultFolder:
    """The opened folder to write into: ``out``, or a new timestamped folder under
    ./haptic-results/ (see :class:`haptic_pin.resultdir.ResultFolder`).

    Raises:
        ConfigError: ``out`` is a file, or is not empty and ``force`` is not set.
        OutputError: ``out`` (or its parent) cannot be written.
    """
    if out is None:
        return ResultFolder.timestamped(prefix, patterns=patterns).open()
    return ResultFolder(out, force, patterns).open()
