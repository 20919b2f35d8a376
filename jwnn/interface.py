"""The one tracker interface shared by every tracker in jwnn (DRASiW, HIOB-style, OpenCV peers).

Frames are RGB ``uint8`` arrays ``[H, W, 3]``; boxes are ``(x, y, w, h)`` floats, top-left corner,
in the frame's pixel coordinates (DESIGN.md, Conventions).
"""
from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Tracker(Protocol):
    """``init(frame, box)`` once, then ``update(frame) -> box`` for every following frame."""

    name: str

    def init(self, frame: np.ndarray, box: Any) -> None: ...

    def update(self, frame: np.ndarray) -> np.ndarray: ...


def as_box(box: Any) -> np.ndarray:
    """Validate and convert a box to a float64 array ``[4]`` (x, y, w, h)."""
    b = np.asarray(box, dtype=np.float64).reshape(-1)
    if b.shape != (4,):
        raise ValueError(f"a box is 4 numbers (x, y, w, h); got shape {np.shape(box)}")
    if not np.all(np.isfinite(b)):
        raise ValueError(f"box has non-finite values: {b.tolist()}")
    if b[2] <= 0 or b[3] <= 0:
        raise ValueError(f"box must have w > 0 and h > 0; got w={b[2]}, h={b[3]}")
    return b


def _array_module(*arrays):
    """numpy when every one of ``arrays`` is a numpy array, else jax.numpy (imported only then)."""
    if all(isinstance(a, np.ndarray) for a in arrays):
        return np
    import jax.numpy as jnp

    return jnp


def box_to_yx(box: Any):
    """A box ``(x, y, w, h)`` as ``(pos, size)``: its top-left ``(y, x)`` and its size ``(h, w)``, the
    row-first order the tracker's state keeps. Index and stack only (every value as it was); a numpy
    box gives numpy arrays, anything else (a jax array, a traced value) jax arrays."""
    xp = _array_module(box)
    return xp.stack([box[1], box[0]]), xp.stack([box[3], box[2]])


def yx_to_box(pos: Any, size: Any):
    """The box ``(x, y, w, h)`` of a top-left ``pos (y, x)`` and a ``size (h, w)``: the inverse of
    :func:`box_to_yx` (index and stack only; numpy in, numpy out, else jax)."""
    xp = _array_module(pos, size)
    return xp.stack([pos[1], pos[0], size[1], size[0]])


def check_frame(frame: Any) -> np.ndarray:
    """Validate an RGB frame: uint8 ``[H, W, 3]``."""
    f = np.asarray(frame)
    if f.ndim != 3 or f.shape[2] != 3:
        raise ValueError(f"a frame is an RGB array [H, W, 3]; got shape {f.shape}")
    if f.dtype != np.uint8:
        raise ValueError(f"a frame must be uint8; got dtype {f.dtype}")
    return f


def check_box_in_frame(box: np.ndarray, frame_shape) -> None:
    """Raise when a box does not overlap the frame (an empty or outside first box)."""
    h, w = frame_shape[:2]
    x, y, bw, bh = box
    if x >= w or y >= h or x + bw <= 0 or y + bh <= 0:
        raise ValueError(
            f"box (x={x:g}, y={y:g}, w={bw:g}, h={bh:g}) lies outside the {w}x{h} frame"
        )
