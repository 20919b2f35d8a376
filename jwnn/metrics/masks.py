"""Mask metrics (DAVIS): region similarity J, contour accuracy F, their mean, recall and decay,
boxes as masks and masks as boxes, and :func:`summarize_masks` of a track."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from jwnn.metrics.checks import as_boxes, frame_values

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
    v = frame_values(values, "values")
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def seg_recall(values: Any, threshold: float = 0.5) -> float:
    """DAVIS recall: share of frames scoring above ``threshold`` (a NaN frame counts as below)."""
    v = frame_values(values, "values")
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
    v = frame_values(values, "values")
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
        self.boxes = as_boxes(boxes, "boxes")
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
