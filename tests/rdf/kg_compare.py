"""Exact, field-by-field comparison of KG objects (dataclasses, tuples, numpy arrays, floats)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np


def differences(a: Any, b: Any, path: str = "kg") -> list[str]:
    """Where ``a`` and ``b`` differ: arrays by dtype, shape and value (NaN equal to NaN),
    dataclasses field by field, sequences item by item, floats exactly (NaN equal to NaN)."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        if not (isinstance(a, np.ndarray) and isinstance(b, np.ndarray)):
            return [f"{path}: {type(a).__name__} vs {type(b).__name__}"]
        if a.dtype != b.dtype or a.shape != b.shape:
            return [f"{path}: {a.dtype}{a.shape} vs {b.dtype}{b.shape}"]
        nan_ok = a.dtype.kind in "fc"
        return [] if np.array_equal(a, b, equal_nan=nan_ok) else [f"{path}: values differ"]
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        if type(a) is not type(b):
            return [f"{path}: {type(a).__name__} vs {type(b).__name__}"]
        out: list[str] = []
        for f in dataclasses.fields(a):
            out += differences(getattr(a, f.name), getattr(b, f.name), f"{path}.{f.name}")
        return out
    if isinstance(a, tuple | list):
        if type(a) is not type(b) or len(a) != len(b):
            return [f"{path}: {type(a).__name__}[{len(a)}] vs {type(b).__name__}"
                    f"[{len(b) if isinstance(b, tuple | list) else '?'}]"]
        return [d for k, (x, y) in enumerate(zip(a, b, strict=True))
                for d in differences(x, y, f"{path}[{k}]")]
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    if type(a) is not type(b) or a != b:
        return [f"{path}: {a!r} vs {b!r}"]
    return []
