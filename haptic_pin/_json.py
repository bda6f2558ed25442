"""The one JSON form of haptic-pin's results: numpy to Python, NaN and inf to null."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np

__all__ = ["clean", "to_json"]


def clean(obj):
    """JSON-ready copy of nested dicts, lists, tuples, dataclasses, numpy arrays and scalars
    (NaN and +-inf become None, dict keys strings)."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return clean(obj.tolist())
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return clean(dataclasses.asdict(obj))
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json(obj) -> str:
    """:func:`clean`'s result as indented JSON text (strict JSON: no NaN or Infinity)."""
    return json.dumps(clean(obj), indent=2, allow_nan=False)
