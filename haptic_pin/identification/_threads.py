"""Re-export of :mod:`haptic_pin._threads` (its former home), for the modules that still import it
from here (haptic_pin.stability.buzz, haptic_pin.stability.linearisation)."""

from __future__ import annotations

from .._threads import single_blas_thread

__all__ = ["single_blas_thread"]
