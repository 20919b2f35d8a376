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
- fps: frames stepped after the first / seconds spent stepping them (:func:`jwnn.timing.fps`, the one rule).

Masks (DAVIS, :func:`summarize_masks`): region similarity J (:func:`jaccard`, 1 when both masks are
empty) and contour accuracy F (:func:`f_measure`: boundaries of :func:`boundary_map` matched within
``ceil(0.008 x diagonal)`` px with a disk), each as mean, recall (share of frames > 0.5) and decay
(first quarter minus last, :func:`decay_bins`) over frames 1..T-1. A box is a mask through
:func:`box_mask` (pixel centres inside the box).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from jwnn import timing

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
    "BOUND_TH",
    "SEG_KEYS",
    "jaccard",
    "boundary_map",
    "disk",
    "bound_pixels",
    "boundary_prf",
    "f_measure",
    "seg_mean",
    "seg_recall",
    "seg_decay",
    "decay_bins",
    "seg_stats",
    "box_mask",
    "box_pixel_range",
    "mask_box",
    "BoxMasks",
    "mask_scores",
    "summarize_masks",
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


def _summary(ce, te, ov, v, k, stepped, seconds) -> dict:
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
        out["fps"] = timing.fps(stepped, seconds)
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
      seconds: time spent stepping frames 1..T-1, a total or ``[T]`` per frame (entry 0, frame 0,
        is not stepped and is ignored); gives ``fps`` by :func:`jwnn.timing.fps`.
      first_box: the box the tracker started from (sets k); default the first valid truth box.

    Returns keys ``frames`` (valid frames), ``ce``, ``te``, ``te_until_failure``, ``sr`` (counted
    with CE), ``precision20``, ``auc`` and, when ``seconds`` is given, ``fps``.
    """
    p, g, v, mi = _inputs(pred_boxes, gt_boxes, valid, mi_centres)
    k = sr_threshold(_first_valid_box(g, v) if first_box is None else first_box, radius)
    ce = centre_error(p, g)
    te = ce if mi is None else point_error(mi, g)
    s = _seconds(seconds, g.shape[0])
    secs = None if s is None else float(s) if s.ndim == 0 else float(np.sum(s[1:]))
    return _summary(ce, te, iou(p, g), v, k, g.shape[0] - 1, secs)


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
    as a total gives every phase the overall fps; given per frame ``[T]`` it is summed over the
    phase's stepped frames (frame 0 is not stepped).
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
        stepped = b - max(a, 1)
        if s is None:
            secs = None
        elif s.ndim == 0:
            secs = float(s) * stepped / max(T - 1, 1)  # same fps as overall
        else:
            secs = float(s[max(a, 1):b].sum())
        out[name] = _summary(ce[sl], te[sl], ov[sl], v[sl], k, stepped, secs)
    return out


# ----------------------------------------------------------------------------- masks (DAVIS J and F)
BOUND_TH = 0.008  # DAVIS boundary tolerance: a fraction of the image diagonal (>= 1: pixels)
SEG_STATS = ("mean", "recall", "decay")
SEG_KEYS = tuple(f"{m}_{s}" for m in ("j", "f") for s in SEG_STATS)  # j_mean, ..., f_decay


def _mask(mask: Any, what: str) -> np.ndarray:
    m = np.asarray(mask)
    if m.ndim != 2:
        raise ValueError(f"{what} must be one mask [H, W]; got shape {m.shape}")
    return m.astype(bool, copy=False)


def _mask_pair(pred: Any, gt: Any) -> tuple[np.ndarray, np.ndarray]:
    p, g = _mask(pred, "pred mask"), _mask(gt, "gt mask")
    if p.shape != g.shape:
        raise ValueError(f"pred mask is {p.shape[1]}x{p.shape[0]} but gt mask is {g.shape[1]}x{g.shape[0]} (W x H)")
    return p, g


def jaccard(pred: Any, gt: Any) -> float:
    """Region similarity J of two masks ``[H, W]``: ``|pred & gt| / |pred | gt|``; 1 when both are empty."""
    p, g = _mask_pair(pred, gt)
    union = np.count_nonzero(p | g)
    return 1.0 if union == 0 else float(np.count_nonzero(p & g) / union)


def boundary_map(mask: Any) -> np.ndarray:
    """The 1-pixel boundary of a mask ``[H, W]`` as DAVIS's ``seg2bmap`` draws it (bool ``[H, W]``).

    A pixel is on the boundary when it differs from its east, south or south-east neighbour; in the
    last row only the east neighbour counts, in the last column only the south one, and the
    bottom-right pixel never is (so the boundary sits half a pixel towards the origin).
    """
    m = _mask(mask, "mask")
    e = np.zeros_like(m)
    s = np.zeros_like(m)
    se = np.zeros_like(m)
    e[:, :-1] = m[:, 1:]
    s[:-1, :] = m[1:, :]
    se[:-1, :-1] = m[1:, 1:]
    b = (m ^ e) | (m ^ s) | (m ^ se)
    b[-1, :] = m[-1, :] ^ e[-1, :]
    b[:, -1] = m[:, -1] ^ s[:, -1]
    b[-1, -1] = False
    return b


def disk(radius: int) -> np.ndarray:
    """``uint8 [2r+1, 2r+1]`` disk: 1 where ``x^2 + y^2 <= r^2`` (skimage.morphology.disk's set)."""
    r = int(radius)
    if r < 0:
        raise ValueError(f"disk radius must be >= 0; got {radius}")
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return (xx * xx + yy * yy <= r * r).astype(np.uint8)


def bound_pixels(shape: Sequence[int], bound_th: float = BOUND_TH) -> int:
    """Boundary tolerance in pixels: ``bound_th`` itself when >= 1, else ``ceil(bound_th * diagonal)``
    (8 px for 854 x 480)."""
    if not bound_th > 0:
        raise ValueError(f"bound_th must be > 0; got {bound_th}")
    if bound_th >= 1:
        return int(bound_th)
    return int(np.ceil(bound_th * np.hypot(float(shape[0]), float(shape[1]))))


def _dilate(b: np.ndarray, radius: int) -> np.ndarray:
    import cv2

    if radius == 0:
        return b
    return cv2.dilate(b.astype(np.uint8), disk(radius)).astype(bool)  # outside the image adds nothing


def boundary_prf(pred: Any, gt: Any, bound_th: float = BOUND_TH) -> tuple[float, float, float]:
    """Contour accuracy of ``pred`` against ``gt`` (masks ``[H, W]``): ``(F, precision, recall)``.

    Boundary pixels (:func:`boundary_map`) of one mask count as matched when a boundary pixel of the
    other lies within the disk of radius :func:`bound_pixels`. Precision = matched pred boundary /
    pred boundary, recall = matched gt boundary / gt boundary; with no pred boundary P = 1, R = 0,
    with no gt boundary P = 0, R = 1, with neither both are 1 (DAVIS); F = 2PR / (P + R), 0 when
    P + R = 0.
    """
    p, g = _mask_pair(pred, gt)
    r = bound_pixels(p.shape, bound_th)
    bp, bg = boundary_map(p), boundary_map(g)
    n_p, n_g = int(np.count_nonzero(bp)), int(np.count_nonzero(bg))
    if n_p == 0 or n_g == 0:
        precision, recall = float(n_p == 0), float(n_g == 0)  # (1, 0), (0, 1) or (1, 1)
    else:
        precision = np.count_nonzero(bp & _dilate(bg, r)) / n_p
        recall = np.count_nonzero(bg & _dilate(bp, r)) / n_g
    f = 0.0 if precision + recall == 0 else 2 * precision * recall / (precision + recall)
    return float(f), float(precision), float(recall)


def f_measure(pred: Any, gt: Any, bound_th: float = BOUND_TH) -> float:
    """Contour accuracy F of two masks (see :func:`boundary_prf`)."""
    return boundary_prf(pred, gt, bound_th)[0]


def seg_mean(values: Any) -> float:
    """DAVIS mean: the mean of the finite values (NaN when there are none)."""
    v = _per_frame(values, "values")
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def seg_recall(values: Any, threshold: float = 0.5) -> float:
    """DAVIS recall: share of frames scoring above ``threshold`` (a NaN frame counts as below)."""
    v = _per_frame(values, "values")
    if v.size == 0:
        return float("nan")
    with np.errstate(invalid="ignore"):
        return float(np.mean(v > threshold))


def decay_bins(n: int, n_bins: int = 4) -> list[tuple[int, int]]:
    """DAVIS's ``n_bins`` frame bins of a sequence of ``n`` values as half-open ``(start, stop)``.

    Edges are ``round(linspace(1, n, n_bins + 1)) - 1`` (halves rounded up) and bin i is
    ``[edge_i, edge_{i+1}]`` inclusive, so neighbouring bins share their edge frame (as DAVIS does;
    without its uint8 overflow past 255 frames).
    """
    if n < 1:
        raise ValueError(f"decay needs at least one value; got {n}")
    edges = (np.round(np.linspace(1, n, n_bins + 1) + 1e-10) - 1).astype(np.int64)
    return [(int(edges[i]), int(edges[i + 1]) + 1) for i in range(n_bins)]


def seg_decay(values: Any, n_bins: int = 4) -> float:
    """DAVIS decay: mean of the first bin minus mean of the last (:func:`decay_bins`); NaN when empty."""
    v = _per_frame(values, "values")
    if v.size == 0:
        return float("nan")
    bins = decay_bins(v.size, n_bins)
    first, last = v[slice(*bins[0])], v[slice(*bins[-1])]
    first = first[np.isfinite(first)]
    last = last[np.isfinite(last)]
    if not (first.size and last.size):
        return float("nan")
    return float(first.mean() - last.mean())


def seg_stats(values: Any) -> dict:
    """``{"mean", "recall", "decay"}`` of per-frame J or F values (DAVIS definitions)."""
    return {"mean": seg_mean(values), "recall": seg_recall(values), "decay": seg_decay(values)}


def box_mask(box: Any, shape: Sequence[int]) -> np.ndarray:
    """A box ``(x, y, w, h)`` filled as a mask ``bool [H, W]`` (``shape = (H, W, ...)``).

    Pixel ``(i, j)`` covers ``[j, j + 1) x [i, i + 1)`` and is inside when its centre
    ``(j + 0.5, i + 0.5)`` lies in ``[x, x + w) x [y, y + h)``. An integer box (the DAVIS clips'
    tight box of mask > 127, 0-based, ``w = xmax - xmin + 1``) is then exactly its pixels
    ``x .. x + w - 1``, so :func:`mask_box` of it gives the box back. A non-finite or empty box
    gives an empty mask; the parts outside the frame are cut.
    """
    H, W = int(shape[0]), int(shape[1])
    out = np.zeros((H, W), bool)
    b = np.asarray(box, dtype=np.float64).reshape(-1)
    if b.shape != (4,):
        raise ValueError(f"box is 4 numbers (x, y, w, h); got shape {np.shape(box)}")
    if not (np.all(np.isfinite(b)) and b[2] > 0 and b[3] > 0):
        return out
    (i0, i1), (j0, j1) = box_pixel_range(b, (H, W))
    out[i0:i1, j0:j1] = True
    return out


def box_pixel_range(box: Any, shape: Sequence[int]) -> tuple[tuple[int, int], tuple[int, int]]:
    """``((i0, i1), (j0, j1))``: the half-open rows and columns of the pixels whose centres are in
    the box (the :func:`box_mask` convention), cut to the frame ``shape = (H, W)``."""
    x, y, w, h = (float(v) for v in np.asarray(box, dtype=np.float64).reshape(4))
    H, W = int(shape[0]), int(shape[1])

    def rng(a, length, n):
        lo, hi = int(np.ceil(a - 0.5)), int(np.ceil(a + length - 0.5))
        lo, hi = min(max(lo, 0), n), min(max(hi, 0), n)
        return lo, max(lo, hi)

    return rng(y, h, H), rng(x, w, W)


def mask_box(mask: Any) -> np.ndarray:
    """Tight box ``[4]`` ``(x, y, w, h)`` of a mask (0-based, ``w = xmax - xmin + 1``); NaN when empty."""
    m = _mask(mask, "mask")
    rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
    if rows.size == 0:
        return np.full(4, np.nan)
    return np.array([cols[0], rows[0], cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1], dtype=np.float64)


class BoxMasks:
    """Lazy mask source of boxes ``[T, 4]`` filled as masks (:func:`box_mask`) in frames ``(H, W)``."""

    def __init__(self, boxes: Any, shape: Sequence[int]):
        self.boxes = _boxes(boxes, "boxes")
        self.shape = (int(shape[0]), int(shape[1]))

    def __len__(self) -> int:
        return len(self.boxes)

    def __getitem__(self, i: int) -> np.ndarray:
        return box_mask(self.boxes[i], self.shape)


def mask_scores(pred_masks: Any, gt_masks: Any, frames: Sequence[int] | None = None,
                bound_th: float = BOUND_TH) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame ``(J [T], F [T])`` of two mask sources (``len`` and ``[i] -> [H, W]``).

    ``frames``: the frames to score (default all); the others are NaN.
    """
    n = len(gt_masks)
    if len(pred_masks) != n:
        raise ValueError(f"{len(pred_masks)} predicted masks for {n} ground-truth masks")
    j, f = np.full(n, np.nan), np.full(n, np.nan)
    for i in range(n) if frames is None else frames:
        p, g = pred_masks[i], gt_masks[i]
        try:
            j[i] = jaccard(p, g)
            f[i] = f_measure(p, g, bound_th)
        except ValueError as e:
            raise ValueError(f"frame {i}: {e}") from None
    return j, f


def summarize_masks(pred_masks: Any, gt_masks: Any, first: int = 1, bound_th: float = BOUND_TH,
                    per_frame: bool = False) -> dict:
    """DAVIS J and F of a track: ``j_mean, j_recall, j_decay, f_mean, f_recall, f_decay`` over the
    frames ``first .. T-1`` (frame 0 is given; DAVIS's own code also drops the last frame).

    ``per_frame=True`` adds ``j`` and ``f`` ``[T]`` (NaN before ``first``).
    """
    n = len(gt_masks)
    if not 0 <= first < n:
        raise ValueError(f"first frame {first} leaves no frame of {n} to score")
    j, f = mask_scores(pred_masks, gt_masks, range(first, n), bound_th)
    out = {"mask_frames": n - first}
    for name, v in (("j", j[first:]), ("f", f[first:])):
        out.update({f"{name}_{k}": s for k, s in seg_stats(v).items()})
    if per_frame:
        out["j"], out["f"] = j, f
    return out
