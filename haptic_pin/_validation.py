"""Input checks shared by the library's public functions."""

from __future__ import annotations

import math

import numpy as np

from .exceptions import InputError

_FLOAT64 = np.dtype(np.float64)


def as_vector(value, size: int, name: str) -> np.ndarray:
    """Return ``value`` as a finite float64 vector of shape (size,).

    A float64 array of the right shape is returned as it is (no copy: this is the fast path of
    every call inside a simulation loop, and no caller modifies its inputs); anything else is
    converted into a new array.

    Raises:
        InputError: on a wrong shape or a NaN/Inf entry.
    """
    if (
        type(value) is np.ndarray
        and value.dtype is _FLOAT64
        and value.shape == (size,)
        and math.isfinite(np.add.reduce(value))  # (an overflow to inf falls through to the full check)
    ):
        return value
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
