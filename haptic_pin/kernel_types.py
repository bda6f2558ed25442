"""The compiled kernel's typed parameters and states (``haptic_pin._kernel``'s ``LoopParams``,
``LawParams``, ``DriveParams``, ``EncoderParams``, ``SensorParams``, ``HandParams``,
``EnvironmentParams``, ``PathParams``, ``PassivityParams``, ``ObserverParams``,
``CompensationParams``, and the states ``LoopState``, ``LawState``, ``ObserverState``; declared
in src/loop_params.hpp and src/law_elements.hpp with each field's unit): each element of the
loop builds its own with a ``kernel_params()`` method through :func:`kernel_struct`, so the
compiled loop (:mod:`haptic_pin.simulation.kernel_loop`) reads no element's private attributes.

The ground floor of the package (it imports nothing of the project): the elements import it.
"""

from __future__ import annotations

import numpy as np
import pinocchio  # noqa: F401  (loads the Pinocchio libraries the kernel links, when not beside it)

try:
    from . import _kernel as compiled
except ImportError as _exc:  # pragma: no cover - a build without the extension
    compiled = None
    IMPORT_ERROR = str(_exc)
else:
    IMPORT_ERROR = ""
"""The compiled extension ``haptic_pin._kernel`` (None in a build without it, IMPORT_ERROR why)."""

__all__ = ["IMPORT_ERROR", "available", "compiled", "kernel_struct"]


def available() -> bool:
    """True when the compiled kernel was built and imports."""
    return compiled is not None


def kernel_struct(name: str, **fields):
    """A new ``haptic_pin._kernel.<name>`` with ``fields`` set by name; NumPy arrays go in as
    C-contiguous float64 (the structs' Eigen fields), other values as they are.

    Raises:
        RuntimeError: the compiled kernel is not available.
        AttributeError: ``name`` has no such field (a typo cannot pass silently).
    """
    if compiled is None:
        raise RuntimeError("the compiled kernel haptic_pin._kernel is not available")
    struct = getattr(compiled, name)()
    for key, value in fields.items():
        if not hasattr(struct, key):
            raise AttributeError(f"{name} has no field {key!r}")
        if isinstance(value, np.ndarray):
            value = np.ascontiguousarray(value, dtype=np.float64)
        setattr(struct, key, value)
    return struct
