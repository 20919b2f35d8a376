"""The region of interest (ROI): a square around the last box, shifted into the frame, and its
scaled copy (SROI, ``s x s``) that the VGG16 sees.

Coordinates are continuous and edge-based (pixel ``i`` covers ``[i, i + 1)``), as boxes are; a point
``u`` of the frame is ``(u - x0) * m / side`` in a ``m x m`` grid laid over the ROI (the SROI with
``m = s``, the mask with ``m`` = conv4_3's side).
"""
from __future__ import annotations

import cv2
import numpy as np


def roi_square(box, frame_hw, scale: float = 2.0) -> np.ndarray:
    """Integer square ROI ``[x0, y0, side]``: side ``scale * sqrt(w^2 + h^2)`` around the box centre,
    at most the frame's shorter side, shifted so that it lies inside the frame."""
    if scale <= 0:
        raise ValueError(f"roi scale must be > 0; got {scale}")
    fh, fw = int(frame_hw[0]), int(frame_hw[1])
    x, y, w, h = (float(v) for v in box)
    side = int(round(scale * np.hypot(w, h)))
    side = max(1, min(side, fh, fw))
    cx, cy = x + w / 2.0, y + h / 2.0
    x0 = int(round(cx - side / 2.0))
    y0 = int(round(cy - side / 2.0))
    x0 = min(max(x0, 0), fw - side)
    y0 = min(max(y0, 0), fh - side)
    return np.array([x0, y0, side], dtype=np.int64)


def crop_resize(frame: np.ndarray, roi: np.ndarray, s: int) -> np.ndarray:
    """The SROI: ``frame[y0:y0+side, x0:x0+side]`` resized to ``[s, s, 3]`` (bilinear), same dtype."""
    x0, y0, side = (int(v) for v in roi)
    patch = frame[y0:y0 + side, x0:x0 + side]
    if patch.shape[:2] != (side, side):
        raise ValueError(f"roi {roi.tolist()} does not lie inside the frame {frame.shape[:2]}")
    if side == s:
        return np.ascontiguousarray(patch)
    interp = cv2.INTER_AREA if side > s else cv2.INTER_LINEAR
    return cv2.resize(patch, (s, s), interpolation=interp)


def frame_to_grid(box, roi, m: int, xp=np):
    """Frame boxes ``(x, y, w, h)`` ``[..., 4]`` in the coordinates of an ``m x m`` grid over the ROI.

    ``xp`` is the array module (numpy, or jax.numpy inside jit)."""
    b = xp.asarray(box)
    x0, y0, side = roi[0], roi[1], roi[2]
    k = m / side
    return xp.stack([(b[..., 0] - x0) * k, (b[..., 1] - y0) * k, b[..., 2] * k, b[..., 3] * k], -1)


def grid_to_frame(box, roi, m: int, xp=np):
    """Inverse of :func:`frame_to_grid`."""
    b = xp.asarray(box)
    x0, y0, side = roi[0], roi[1], roi[2]
    k = side / m
    return xp.stack([b[..., 0] * k + x0, b[..., 1] * k + y0, b[..., 2] * k, b[..., 3] * k], -1)
