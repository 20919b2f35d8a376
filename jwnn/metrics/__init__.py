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

from jwnn.metrics.boxes import (
    AUC_THRESHOLDS,
    PRECISION_THRESHOLDS,
    SR_RADIUS,
    auc,
    centre,
    centre_error,
    counted_by_sr,
    iou,
    point_error,
    precision_at,
    precision_curve,
    sr_threshold,
    success_curve,
    success_rate,
    te_until_failure,
    valid_boxes,
)
from jwnn.metrics.masks import (
    BOUND_TH,
    SEG_KEYS,
    SEG_STATS,
    BoxMasks,
    bound_pixels,
    boundary_map,
    boundary_prf,
    box_mask,
    box_pixel_range,
    decay_bins,
    disk,
    f_measure,
    jaccard,
    mask_box,
    mask_scores,
    seg_decay,
    seg_mean,
    seg_recall,
    seg_stats,
    summarize_masks,
)
from jwnn.metrics.summary import (
    summarize,
    summarize_phases,
)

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
    "SR_RADIUS",
    "point_error",
    "counted_by_sr",
    "SEG_STATS",
]
