"""Box metrics per frame and over a track: validity, centres, CE, IoU, SR and its threshold,
precision and success curves, AUC (the definitions in :mod:`jwnn.metrics`)."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from jwnn.metrics.checks import as_boxes, as_valid, frame_values, same_length

AUC_THRESHOLDS = np.linspace(0.0, 1.0, 21)  # [21] IoU thresholds {0, 0.05, ..., 1}
PRECISION_THRESHOLDS = np.arange(0.0, 51.0)  # [51] CE thresholds 0..50 px (OTB precision plot)
SR_RADIUS = 10  # the papers' R in the SR threshold k = (w0 + h0) / 4 + R, for every tracker and setting


# ----------------------------------------------------------------------------- per-frame errors
def valid_boxes(boxes: Any) -> np.ndarray:
    """DESIGN.md validity rule: ``[T]`` bool, True where all four values are finite and w, h > 0."""
    b = as_boxes(boxes, "boxes")
    finite = np.all(np.isfinite(b), axis=1)
    with np.errstate(invalid="ignore"):
        return finite & (b[:, 2] > 0) & (b[:, 3] > 0)


def centre(boxes: Any) -> np.ndarray:
    """Box centres ``(x + w/2, y + h/2)``: ``[..., 4] -> [..., 2]``."""
    b = np.asarray(boxes, dtype=np.float64)
    if b.shape[-1:] != (4,):
        raise ValueError(f"boxes must end in an axis of 4 (x, y, w, h); got shape {b.shape}")
    return b[..., :2] + 0.5 * b[..., 2:]


def centre_error(pred: Any, gt: Any) -> np.ndarray:
    """CE: ``[T]`` Euclidean distance between the centres of ``pred [T, 4]`` and ``gt [T, 4]``."""
    p, g = as_boxes(pred, "pred"), as_boxes(gt, "gt")
    same_length(p, g, "pred", "gt")
    return np.linalg.norm(centre(p) - centre(g), axis=1)


def point_error(points: Any, gt: Any) -> np.ndarray:
    """``[T]`` distance from points ``[T, 2]`` (e.g. MI centres of mass) to the centres of ``gt``."""
    p = np.asarray(points, dtype=np.float64)
    g = as_boxes(gt, "gt")
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must be [T, 2] (x, y); got shape {p.shape}")
    same_length(p, g, "points", "gt")
    return np.linalg.norm(p - centre(g), axis=1)


def iou(pred: Any, gt: Any) -> np.ndarray:
    """``[T]`` intersection over union of ``pred`` and ``gt``, clipped to [0, 1].

    Non-finite boxes give NaN; a zero union gives 0.
    """
    p, g = as_boxes(pred, "pred"), as_boxes(gt, "gt")
    same_length(p, g, "pred", "gt")
    with np.errstate(invalid="ignore", divide="ignore"):
        pw, ph = np.maximum(p[:, 2], 0.0), np.maximum(p[:, 3], 0.0)
        gw, gh = np.maximum(g[:, 2], 0.0), np.maximum(g[:, 3], 0.0)
        ix = np.minimum(p[:, 0] + pw, g[:, 0] + gw) - np.maximum(p[:, 0], g[:, 0])
        iy = np.minimum(p[:, 1] + ph, g[:, 1] + gh) - np.maximum(p[:, 1], g[:, 1])
        inter = np.maximum(ix, 0.0) * np.maximum(iy, 0.0)
        union = pw * ph + gw * gh - inter
        out = np.where(union > 0, inter / np.where(union > 0, union, 1.0), 0.0)
        out = np.clip(out, 0.0, 1.0)
    finite = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(g), axis=1)
    return np.where(finite, out, np.nan)


# ----------------------------------------------------------------------------- scalar metrics
def sr_threshold(first_box: Any, R: float = 10) -> float:
    """SR failure threshold ``k = (w0 + h0) / 4 + R`` (35 + 10 = 45 px for a 70 x 70 box, R = 10)."""
    b = np.asarray(first_box, dtype=np.float64).reshape(-1)
    if b.shape != (4,):
        raise ValueError(f"first_box is 4 numbers (x, y, w, h); got shape {np.shape(first_box)}")
    if not (np.isfinite(b[2]) and np.isfinite(b[3]) and b[2] > 0 and b[3] > 0):
        raise ValueError(f"first_box must have finite w > 0 and h > 0; got {b.tolist()}")
    return float((b[2] + b[3]) / 4.0 + R)


def counted_by_sr(err: np.ndarray, valid: np.ndarray, k: float) -> np.ndarray:
    """``[T]`` bool: valid frames before the first valid frame whose error exceeds k (or is NaN)."""
    fail = valid & ~(err <= k)  # NaN error is a failure
    before_first_fail = np.cumsum(fail) == 0
    return valid & before_first_fail


def success_rate(err: Any, valid: Any, k: float) -> float:
    """SR: valid frames before the first valid frame with ``err > k``, over all valid frames."""
    e = frame_values(err, "err")
    v = as_valid(valid, e.shape[0])
    n = int(v.sum())
    if n == 0:
        return float("nan")
    return float(counted_by_sr(e, v, k).sum() / n)


def te_until_failure(err: Any, valid: Any, k: float) -> float:
    """Mean error over the frames counted by SR (NaN when the very first valid frame fails)."""
    e = frame_values(err, "err")
    v = as_valid(valid, e.shape[0])
    counted = counted_by_sr(e, v, k)
    if not counted.any():
        return float("nan")
    return float(e[counted].mean())


def precision_at(ce: Any, valid: Any, threshold: float = 20.0) -> float:
    """Share of valid frames with ``ce <= threshold`` (a NaN error counts as a miss)."""
    e = frame_values(ce, "ce")
    v = as_valid(valid, e.shape[0])
    n = int(v.sum())
    if n == 0:
        return float("nan")
    return float(np.sum(v & (e <= threshold)) / n)


def _share_curve(values: Any, valid: Any, thresholds: np.ndarray, what: str, above: bool):
    """``(thresholds [K], share [K])`` of valid frames whose value is above (or at most) each threshold."""
    x = frame_values(values, what)
    v = as_valid(valid, x.shape[0])
    n = int(v.sum())
    if n == 0:
        return thresholds, np.full(thresholds.shape, np.nan)
    hit = v[None, :] & ((x[None, :] > thresholds[:, None]) if above else (x[None, :] <= thresholds[:, None]))  # [K, T]
    return thresholds, hit.sum(axis=1) / n


def precision_curve(ce: Any, valid: Any, thresholds: Sequence[float] | None = None):
    """``(thresholds [K], precision [K])``: share of valid frames with CE <= each threshold."""
    t = PRECISION_THRESHOLDS if thresholds is None else np.asarray(thresholds, dtype=np.float64)
    return _share_curve(ce, valid, t, "ce", above=False)


def success_curve(iou_values: Any, valid: Any, thresholds: Sequence[float] | None = None):
    """``(thresholds [K], success [K])``: share of valid frames with IoU > each threshold."""
    t = AUC_THRESHOLDS if thresholds is None else np.asarray(thresholds, dtype=np.float64)
    return _share_curve(iou_values, valid, t, "iou", above=True)


def auc(iou_values: Any, valid: Any) -> float:
    """Mean of the success curve over the 21 thresholds {0, 0.05, ..., 1} (perfect = 20/21)."""
    _, s = success_curve(iou_values, valid)
    return float(s.mean())
