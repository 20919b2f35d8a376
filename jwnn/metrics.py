"""Tracking metrics, one definition everywhere (DESIGN.md, "Metrics"). Plain numpy, vectorised.

Boxes are ``(x, y, w, h)`` float arrays ``[T, 4]``; a frame's ground truth is valid when its four
values are finite and ``w > 0`` and ``h > 0`` (:func:`valid_boxes`). Every metric takes the per-frame
errors plus a validity mask ``[T]`` and skips invalid frames. A metric over zero valid frames is NaN.

- CE: Euclidean distance of the box centres (:func:`centre_error`).
- TE: distance of the mental-image centre of mass to the truth centre (the papers' tracking error).
- SR: valid frames before the first valid frame with error > k, over all valid frames, with
  ``k = (w0 + h0) / 4 + R`` (:func:`sr_threshold`). A NaN error (a lost track) counts as a failure.
- TE until first failure: mean error over the frames counted by SR.
- precision@20: share of valid frames with CE <= 20 px.
- AUC: mean over ``t in {0, 0.05, ..., 1}`` of the share of valid frames with IoU > t; IoU is clipped
  to [0, 1], so a perfect track scores 20/21.
- fps: frames / seconds spent inside the tracker.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

AUC_THRESHOLDS = np.linspace(0.0, 1.0, 21)  # [21] IoU thresholds {0, 0.05, ..., 1}
PRECISION_THRESHOLDS = np.arange(0.0, 51.0)  # [51] CE thresholds 0..50 px (OTB precision plot)

__all__ = [
    "AUC_THRESHOLDS",
    "PRECISION_THRESHOLDS",
    "valid_boxes",
    "centre",
    "centre_error",
    "iou",
    "sr_threshold",
    "success_rate",
    "te_until_failure",
    "precision_at",
    "auc",
    "precision_curve",
    "success_curve",
    "summarize",
    "summarize_phases",
]


# ----------------------------------------------------------------------------- input checks
def _boxes(boxes: Any, what: str) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64)
    if b.ndim == 1 and b.shape == (4,):
        b = b[None]
    if b.ndim != 2 or b.shape[1] != 4:
        raise ValueError(f"{what} must be boxes [T, 4] (x, y, w, h); got shape {np.shape(boxes)}")
    return b


SR_RADIUS = 10  # the papers' R in the SR threshold k = (w0 + h0) / 4 + R, for every tracker and setting

def _per_frame(values: Any, what: str, n: int | None = None) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 1:
        raise ValueError(f"{what} must be one value per frame [T]; got shape {np.shape(values)}")
    if n is not None and v.shape[0] != n:
        raise ValueError(f"{what} has {v.shape[0]} frames but {n} were expected")
    return v


def _valid(valid: Any, n: int) -> np.ndarray:
    v = np.asarray(valid)
    if v.ndim != 1 or v.shape[0] != n:
        raise ValueError(f"valid must be a mask [T] with T = {n}; got shape {np.shape(valid)}")
    if v.dtype != np.bool_:
        if not np.all((v == 0) | (v == 1)):
            raise ValueError(f"valid must be booleans (or 0/1); got dtype {v.dtype}")
        v = v.astype(bool)
    return v


def _same_length(a: np.ndarray, b: np.ndarray, what_a: str, what_b: str) -> None:
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"{what_a} has {a.shape[0]} frames but {what_b} has {b.shape[0]}")


# ----------------------------------------------------------------------------- per-frame errors
def valid_boxes(boxes: Any) -> np.ndarray:
    """DESIGN.md validity rule: ``[T]`` bool, True where all four values are finite and w, h > 0."""
    b = _boxes(boxes, "boxes")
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
    p, g = _boxes(pred, "pred"), _boxes(gt, "gt")
    _same_length(p, g, "pred", "gt")
    return np.linalg.norm(centre(p) - centre(g), axis=1)


def point_error(points: Any, gt: Any) -> np.ndarray:
    """``[T]`` distance from points ``[T, 2]`` (e.g. MI centres of mass) to the centres of ``gt``."""
    p = np.asarray(points, dtype=np.float64)
    g = _boxes(gt, "gt")
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"points must be [T, 2] (x, y); got shape {p.shape}")
    _same_length(p, g, "points", "gt")
    return np.linalg.norm(p - centre(g), axis=1)


def iou(pred: Any, gt: Any) -> np.ndarray:
    """``[T]`` intersection over union of ``pred`` and ``gt``, clipped to [0, 1].

    Non-finite boxes give NaN; a zero union gives 0.
    """
    p, g = _boxes(pred, "pred"), _boxes(gt, "gt")
    _same_length(p, g, "pred", "gt")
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
    e = _per_frame(err, "err")
    v = _valid(valid, e.shape[0])
    n = int(v.sum())
    if n == 0:
        return float("nan")
    return float(counted_by_sr(e, v, k).sum() / n)


def te_until_failure(err: Any, valid: Any, k: float) -> float:
    """Mean error over the frames counted by SR (NaN when the very first valid frame fails)."""
    e = _per_frame(err, "err")
    v = _valid(valid, e.shape[0])
    counted = counted_by_sr(e, v, k)
    if not counted.any():
        return float("nan")
    return float(e[counted].mean())


def precision_at(ce: Any, valid: Any, threshold: float = 20.0) -> float:
    """Share of valid frames with ``ce <= threshold`` (a NaN error counts as a miss)."""
    e = _per_frame(ce, "ce")
    v = _valid(valid, e.shape[0])
    n = int(v.sum())
    if n == 0:
        return float("nan")
    return float(np.sum(v & (e <= threshold)) / n)


def _share_curve(values: Any, valid: Any, thresholds: np.ndarray, what: str, above: bool):
    """``(thresholds [K], share [K])`` of valid frames whose value is above (or at most) each threshold."""
    x = _per_frame(values, what)
    v = _valid(valid, x.shape[0])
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


def _mean(values: np.ndarray, valid: np.ndarray) -> float:
    if not valid.any():
        return float("nan")
    return float(values[valid].mean())


# ----------------------------------------------------------------------------- summaries
def _inputs(pred_boxes, gt_boxes, valid, mi_centres):
    p, g = _boxes(pred_boxes, "pred_boxes"), _boxes(gt_boxes, "gt_boxes")
    _same_length(p, g, "pred_boxes", "gt_boxes")
    v = valid_boxes(g)
    if valid is not None:
        v = v & _valid(valid, g.shape[0])
    mi = None
    if mi_centres is not None:
        mi = np.asarray(mi_centres, dtype=np.float64)
        if mi.ndim != 2 or mi.shape[1] != 2 or mi.shape[0] != g.shape[0]:
            raise ValueError(
                f"mi_centres must be [T, 2] with T = {g.shape[0]}; got shape {np.shape(mi_centres)}"
            )
    return p, g, v, mi


def _first_valid_box(g: np.ndarray, v: np.ndarray) -> np.ndarray:
    if not v.any():
        raise ValueError("no frame has a valid ground-truth box; cannot set the SR threshold")
    return g[int(np.argmax(v))]


def _summary(ce, te, ov, v, k, n_frames, seconds) -> dict:
    out = {
        "frames": int(v.sum()),
        "ce": _mean(ce, v),
        "te": _mean(te, v),
        "te_until_failure": _mean(te, counted_by_sr(ce, v, k)),
        "sr": success_rate(ce, v, k),
        "precision20": precision_at(ce, v, 20.0),
        "auc": auc(ov, v),
    }
    if seconds is not None:
        out["fps"] = float(n_frames / seconds) if seconds > 0 else float("nan")
    return out


def _seconds(seconds, n: int):
    if seconds is None:
        return None
    s = np.asarray(seconds, dtype=np.float64)
    if s.ndim == 0:
        return s
    if s.shape != (n,):
        raise ValueError(f"seconds must be one total or one value per frame [{n}]; got {s.shape}")
    return s


def summarize(
    pred_boxes: Any,
    gt_boxes: Any,
    valid: Any = None,
    *,
    radius: float = 10,
    mi_centres: Any = None,
    seconds: Any = None,
    first_box: Any = None,
) -> dict:
    """All metrics of one track as a dict of floats.

    Args:
      pred_boxes: ``[T, 4]`` tracker boxes.
      gt_boxes: ``[T, 4]`` ground truth; frames failing the validity rule are skipped.
      valid: optional ``[T]`` mask, combined (and) with the validity rule of ``gt_boxes``.
      radius: window radius R of the SR threshold ``k = (w0 + h0) / 4 + R``.
      mi_centres: optional ``[T, 2]`` mental-image centres of mass; when given, ``te`` and
        ``te_until_failure`` measure them against the truth centre, else they use CE. The
        frames counted by SR (and so by ``te_until_failure``) are always decided with CE.
      seconds: time inside the tracker, a total or ``[T]`` per frame; gives ``fps = T / seconds``.
      first_box: the box the tracker started from (sets k); default the first valid truth box.

    Returns keys ``frames`` (valid frames), ``ce``, ``te``, ``te_until_failure``, ``sr`` (counted
    with CE), ``precision20``, ``auc`` and, when ``seconds`` is given, ``fps``.
    """
    p, g, v, mi = _inputs(pred_boxes, gt_boxes, valid, mi_centres)
    k = sr_threshold(_first_valid_box(g, v) if first_box is None else first_box, radius)
    ce = centre_error(p, g)
    te = ce if mi is None else point_error(mi, g)
    s = _seconds(seconds, g.shape[0])
    return _summary(ce, te, iou(p, g), v, k, g.shape[0], None if s is None else float(np.sum(s)))


def summarize_phases(
    pred_boxes: Any,
    gt_boxes: Any,
    valid: Any,
    phases: Sequence[tuple[str, int, int]],
    *,
    radius: float = 10,
    mi_centres: Any = None,
    seconds: Any = None,
    first_box: Any = None,
) -> dict[str, dict]:
    """:func:`summarize` per phase ``(name, start, stop)`` (half-open frame ranges).

    The SR threshold k comes from the box the whole track started from (the retina keeps its
    initial size), and SR restarts its "first failure" search at each phase start. ``seconds``
    as a total gives every phase the overall fps; given per frame ``[T]`` it is summed per phase.
    """
    p, g, v, mi = _inputs(pred_boxes, gt_boxes, valid, mi_centres)
    T = g.shape[0]
    k = sr_threshold(_first_valid_box(g, v) if first_box is None else first_box, radius)
    ce = centre_error(p, g)
    te = ce if mi is None else point_error(mi, g)
    ov = iou(p, g)
    s = _seconds(seconds, T)
    out: dict[str, dict] = {}
    for entry in phases:
        if len(entry) != 3:
            raise ValueError(f"a phase is (name, start, stop); got {entry!r}")
        name, a, b = entry
        a, b = int(a), int(b)
        if not 0 <= a < b <= T:
            raise ValueError(f"phase {name!r} frames [{a}, {b}) do not fit a track of {T} frames")
        if name in out:
            raise ValueError(f"phase name {name!r} appears twice")
        sl = slice(a, b)
        if s is None:
            secs = None
        elif s.ndim == 0:
            secs = float(s) * (b - a) / T  # same fps as overall
        else:
            secs = float(s[sl].sum())
        out[name] = _summary(ce[sl], te[sl], ov[sl], v[sl], k, b - a, secs)
    return out
