"""Input checks shared by the library's public functions."""

from __future__ import annotations

import numpy as np

from .exceptions import InputError


def as_vector(value, size: int, name: str) -> np.ndarray:
    """Return ``value`` as a new finite float64 vector of shape (size,).

    Raises:
        InputError: on a wrong shape or a NaN/Inf entry.
    """
    try:
        array = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} must be an array of numbers, shape ({size},)", name) from exc
    if array.shape != (size,):
        raise InputError(
            f"{name} must have shape ({size},), got {array.shape}",
            name,
            expected_shape=(size,),
            shape=array.shape,
        )
    if not np.all(np.isfinite(array)):
        raise InputError(f"{name} has NaN or infinite entries: {array}", name, shape=array.shape)
    return array
