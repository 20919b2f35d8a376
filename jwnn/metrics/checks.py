"""Input checks shared by the metrics: boxes ``[T, 4]``, one value per frame ``[T]``, validity
masks ``[T]``. Each returns the checked array or raises ValueError naming the input."""
from __future__ import annotations

from typing import Any

import numpy as np


def as_boxes(boxes: Any, what: str) -> np.ndarray:
    """``boxes`` as float64 ``[T, 4]`` (one box ``[4]`` becomes ``[1, 4]``)."""
    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim == 1 and b.shape == (4,):
        b = b[None]
    if b.ndim != 2 or b.shape[1] != 4:
        raise ValueError(f"{what} must be boxes [T, 4] (x, y, w, h); got shape {np.shape(boxes)}")
    return b


def frame_values(values: Any, what: str, n: int | None = None) -> np.ndarray:
    """``values`` as float64 ``[T]`` (``T = n`` when given)."""
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"{what} must be one value per frame [T]; got shape {np.shape(values)}")
    if n is not None and v.shape[0] != n:
        raise ValueError(f"{what} has {v.shape[0]} frames but {n} were expected")
    return v


def as_valid(valid: Any, n: int) -> np.ndarray:
    """``valid`` as bool ``[n]`` (booleans or 0/1)."""
    v = np.asarray(valid)
    if v.ndim != 1 or v.shape[0] != n:
        raise ValueError(f"valid must be a mask [T] with T = {n}; got shape {np.shape(valid)}")
    if v.dtype != np.bool_:
        if not np.all((v == 0) | (v == 1)):
            raise ValueError(f"valid must be booleans (or 0/1); got dtype {v.dtype}")
        v = v.astype(bool)
    return v


def same_length(a: np.ndarray, b: np.ndarray, what_a: str, what_b: str) -> None:
    """Raise unless ``a`` and ``b`` have as many frames."""
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"{what_a} has {a.shape[0]} frames but {what_b} has {b.shape[0]}")
