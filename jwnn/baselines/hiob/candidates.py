"""Candidate boxes around the last box, scored in one vectorised pass with a summed-area table.

Score of a candidate (HIOB's pursuer): with the prediction mask clipped to [0, 1] and values below
``lower`` (0.2) zeroed, ``mean(mask inside the candidate) - mean(mask in the rest of the ROI)``,
clipped to [0, 1]; that is the confidence. Candidates are continuous boxes in mask coordinates;
the mask is piecewise constant over its cells, so the integral over a box with fractional edges is
the bilinear interpolation of the summed-area table at its corners (exact). A candidate is cut to
the ROI; one with no area inside it scores -1.

Lost rule: when the best score is <= 0, ``2c`` candidates are drawn with ``lost_spread`` (5x) the
spread. Then (after the first draw or the second) a best score <= ``min_conf`` (0.1, the paper's
min_conf) keeps the previous box with confidence 0.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .roi import frame_to_grid


def summed_area_table(mask):
    """``[M, N]`` -> ``[M + 1, N + 1]``: ``S[i, j] = sum(mask[:i, :j])`` (zero first row and column)."""
    s = jnp.cumsum(jnp.cumsum(mask, axis=0), axis=1)
    return jnp.pad(s, ((1, 0), (1, 0)))


def _sat_at(sat, y, x):
    """Bilinear interpolation of a SAT ``[M + 1, N + 1]`` at continuous points ``y, x`` (``[K]``)."""
    m, n = sat.shape[0] - 1, sat.shape[1] - 1
    y = jnp.clip(y, 0.0, m)
    x = jnp.clip(x, 0.0, n)
    i = jnp.clip(jnp.floor(y).astype(jnp.int32), 0, max(m - 1, 0))
    j = jnp.clip(jnp.floor(x).astype(jnp.int32), 0, max(n - 1, 0))
    fy, fx = y - i, x - j
    s00, s01 = sat[i, j], sat[i, j + 1]
    s10, s11 = sat[i + 1, j], sat[i + 1, j + 1]
    return (s00 * (1 - fy) * (1 - fx) + s01 * (1 - fy) * fx
            + s10 * fy * (1 - fx) + s11 * fy * fx)


def box_integrals(sat, boxes):
    """Integral of the mask over continuous boxes ``[K, 4]`` (x, y, w, h in cell units) -> ``[K]``."""
    x0, y0 = boxes[:, 0], boxes[:, 1]
    x1, y1 = x0 + boxes[:, 2], y0 + boxes[:, 3]
    return (_sat_at(sat, y1, x1) - _sat_at(sat, y0, x1)
            - _sat_at(sat, y1, x0) + _sat_at(sat, y0, x0))


def clean_mask(mask, lower: float = 0.2):
    """The mask as the pursuer sees it: clipped to [0, 1], values below ``lower`` set to 0."""
    m = jnp.clip(mask, 0.0, 1.0)
    return jnp.where(m < lower, 0.0, m)


def score_boxes(mask, boxes, lower: float = 0.2):
    """Confidence of each candidate box ``[K, 4]`` (mask coordinates) on a mask ``[M, N]`` -> ``[K]``.

    ``clip(mean inside - mean in the rest of the grid, 0, 1)``; -1 for a box with no area inside.
    """
    m = clean_mask(mask, lower)
    rows, cols = m.shape
    sat = summed_area_table(m)
    total = sat[-1, -1]
    x0 = jnp.clip(boxes[:, 0], 0.0, cols)
    y0 = jnp.clip(boxes[:, 1], 0.0, rows)
    x1 = jnp.clip(boxes[:, 0] + boxes[:, 2], 0.0, cols)
    y1 = jnp.clip(boxes[:, 1] + boxes[:, 3], 0.0, rows)
    area = (x1 - x0) * (y1 - y0)
    inner = box_integrals(sat, jnp.stack([x0, y0, x1 - x0, y1 - y0], -1))
    rest = jnp.maximum(rows * cols - area, 1e-6)
    conf = jnp.clip(inner / jnp.maximum(area, 1e-6) - (total - inner) / rest, 0.0, 1.0)
    return jnp.where(area > 1e-6, conf, -1.0)


def jitter_boxes(key, box, n: int, sigma):
    """``n`` copies of ``box`` (x, y, w, h) with Gaussian centre jitter of std ``sigma`` px, plus the
    box itself as the last row -> ``[n + 1, 4]``."""
    d = jax.random.normal(key, (n, 2), box.dtype) * sigma
    moved = jnp.concatenate([box[None, :2] + d, jnp.broadcast_to(box[2:], (n, 2))], -1)
    return jnp.concatenate([moved, box[None]], 0)


class PursuitResult(NamedTuple):
    box: jnp.ndarray  # [4] new box, frame coordinates
    conf: jnp.ndarray  # [] confidence in [0, 1] (0 when lost)
    lost: jnp.ndarray  # [] bool: the wide second draw was needed
    kept: jnp.ndarray  # [] bool: no candidate above min_conf, previous box kept


def pursue(key, mask, prev_box, roi, *, n: int = 1000, sigma: float = 10.0, lower: float = 0.2,
           min_conf: float = 0.1, lost_factor: int = 2, lost_spread: float = 5.0) -> PursuitResult:
    """Draw, score and pick the best candidate box, with the lost rule (module docstring).

    ``mask`` ``[M, M]`` covers the ROI ``[x0, y0, side]``; ``prev_box`` ``[4]`` in frame pixels;
    ``sigma`` is the centre jitter in frame pixels. jit with the keywords static.
    """
    m = mask.shape[0]
    prev_box = prev_box.astype(jnp.float32)
    roi = roi.astype(jnp.float32)
    k1, k2 = jax.random.split(key)

    def best_of(k, count, spread):
        cands = jitter_boxes(k, prev_box, count, spread)  # [count + 1, 4] frame px
        conf = score_boxes(mask, frame_to_grid(cands, roi, m, xp=jnp), lower)
        i = jnp.argmax(conf)
        return cands[i], conf[i]

    box1, conf1 = best_of(k1, n, sigma)
    lost = conf1 <= 0.0
    box2, conf2 = jax.lax.cond(
        lost, lambda: best_of(k2, lost_factor * n, sigma * lost_spread), lambda: (box1, conf1))
    kept = conf2 <= min_conf
    box = jnp.where(kept, prev_box, box2)
    conf = jnp.where(kept, 0.0, conf2)
    return PursuitResult(box, conf, lost, kept)
