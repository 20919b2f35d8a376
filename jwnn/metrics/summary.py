"""Summaries of one track: :func:`summarize` (every box metric as a dict of floats) and
:func:`summarize_phases` (the same per phase)."""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from jwnn import timing
from jwnn.metrics.boxes import (
    auc,
    centre_error,
    counted_by_sr,
    iou,
    point_error,
    precision_at,
    sr_threshold,
    success_rate,
    valid_boxes,
)
from jwnn.metrics.checks import as_boxes, as_valid, same_length


def _mean(values: np.ndarray, valid: np.ndarray) -> float:
    if not valid.any():
        return float("nan")
    return float(values[valid].mean())


def _inputs(pred_boxes, gt_boxes, valid, mi_centres):
    p, g = as_boxes(pred_boxes, "pred_boxes"), as_boxes(gt_boxes, "gt_boxes")
    same_length(p, g, "pred_boxes", "gt_boxes")
    v = valid_boxes(g)
    if valid is not None:
        v = v & as_valid(valid, g.shape[0])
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
