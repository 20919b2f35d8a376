"""The pixel-colour segmenter: the tracker's object mask on a fine grid over the box.

The retina has at most ``max_cells`` (16) cells a side, too coarse for a mask; this module makes the
mask on a grid of ``M x M`` cells over the box (``mask_cells``, 64 by default), each cell the mean of
2 x 2 frame reads. Every cell's colour falls in one of ``BINS`` joint HSV bins (32 hues, 8
saturations, 8 values: finer than the retina's 16 x 4 x 4 likelihood code, which mixes a dancer's
skin with the wall behind her), and the mask holds the cells whose posterior

    p(object | bin) = d_obj(bin) / (d_obj(bin) + d_rest(bin))

is above ``threshold`` (0.6), with ``d_obj`` and ``d_rest`` two colour densities (:class:`SegModel`);
a 3 x 3 opening then closing cleans it (:func:`jwnn.track.mask.open_close`).

The model is made on the first frame from the box (object) against the ring around it (the box grown
``RING`` times, less the box: the surroundings), then learns from its own masks: after each frame
that the tracker learned from, ``d_obj`` moves at ``RATE`` towards the colours of the mask's cells
(of the box's cells while the mask is nearly empty) and ``d_rest`` towards the ring's colours. Pure
functions over a small pytree, so the segmenter sits inside the compiled step and batches with vmap.

The bins, the threshold, the ring and the rate were measured on the 13 DAVIS clips of ../shared/clips
(experiments/segmentation.py and its results file): the finer hue bins are most of the gain.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jwnn.encode.gregor import hsv_bins, rgb_to_hsv
from jwnn.track.mask import open_close

__all__ = ["BINS", "RING", "RATE", "MIN_SHARE", "SAMPLES", "SegModel", "grid_sample", "colour_bins",
           "densities", "init", "posterior", "segment", "update"]

BINS = (32, 8, 8)  # joint HSV bins (hue, saturation, value) of the segmenter's colour model
RING = 2.0  # the surroundings: the box grown this many times (about its centre), less the box
RATE = 0.1  # how far the model moves towards the current frame's colours after a learned frame
MIN_SHARE = 0.02  # below this share of the grid's cells the mask is too small to learn from (the box instead)
SAMPLES = 2  # reads per cell side on the grid (each cell is the mean of SAMPLES x SAMPLES reads)


class SegModel(NamedTuple):
    obj: jax.Array  # [K] float32 colour density of the object (sums to 1)
    rest: jax.Array  # [K] float32 colour density of the surroundings (sums to 1)


def grid_sample(frame, pos, size, frame_hw, cells: int, samples: int = SAMPLES):
    """The frame over the box ``pos (y, x), size (h, w)`` on a ``cells x cells`` grid:
    ``([cells, cells, 3] float32 mean colour of each cell, [cells, cells] bool cell centre inside the frame)``.

    Cell ``(u, v)`` covers ``pos + (u, v) * size / cells`` to one cell further; its colour is the
    mean of ``samples x samples`` nearest-pixel reads at the sub-cell centres (clamped to the frame).
    """
    s = samples
    sub = (jnp.arange(s, dtype=jnp.float32) + 0.5) / s
    u = jnp.arange(cells, dtype=jnp.float32)
    cell = size / cells

    def axis(k):
        coord = pos[k] + (u[:, None] + sub[None, :]) * cell[k]  # [cells, s]
        idx = jnp.clip(jnp.floor(coord), 0, frame.shape[k] - 1).astype(jnp.int32).reshape(-1)
        centre = pos[k] + (u + 0.5) * cell[k]
        return idx, (centre >= 0) & (centre < frame_hw[k])

    iy, in_y = axis(0)
    ix, in_x = axis(1)
    rows = jnp.take(frame, iy, axis=0, mode="clip")  # [cells*s, W, 3]
    pix = jnp.take(rows, ix, axis=1, mode="clip").astype(jnp.float32)  # [cells*s, cells*s, 3]
    return pix.reshape(cells, s, cells, s, 3).mean(axis=(1, 3)), in_y[:, None] & in_x[None, :]


def colour_bins(region, bins: tuple = BINS):
    """``[..., 3]`` RGB in 0..255 -> ``[...]`` int32 joint HSV bin (:func:`jwnn.encode.gregor.hsv_bins`)."""
    return hsv_bins(rgb_to_hsv(region), bins)


def densities(idx, weight, k: int):
    """``[K]`` float32 density of the bins ``idx`` counted with ``weight`` (0 / 1 per cell); all zero
    when no cell counts."""
    counts = jnp.zeros(k, jnp.float32).at[idx.reshape(-1)].add(weight.reshape(-1).astype(jnp.float32))
    return counts / jnp.maximum(counts.sum(), 1.0)


def _ring(frame, pos, size, frame_hw, cells: int):
    """The bins ``[cells, cells]`` of the box grown ``RING`` times and which of them are surroundings
    (inside the frame, outside the box)."""
    grown = size * RING
    region, inside = grid_sample(frame, pos - (grown - size) / 2, grown, frame_hw, cells)
    u = (jnp.arange(cells, dtype=jnp.float32) + 0.5) / cells * RING - (RING - 1) / 2  # box units
    out_y, out_x = (u < 0) | (u >= 1), (u < 0) | (u >= 1)
    return colour_bins(region), inside & (out_y[:, None] | out_x[None, :])


def init(frame, pos, size, frame_hw, cells: int) -> SegModel:
    """The model of the first frame: the box's colours (object) against its ring's (surroundings)."""
    k = BINS[0] * BINS[1] * BINS[2]
    region, inside = grid_sample(frame, pos, size, frame_hw, cells)
    ring_idx, ring_on = _ring(frame, pos, size, frame_hw, cells)
    return SegModel(densities(colour_bins(region), inside, k), densities(ring_idx, ring_on, k))


def posterior(model: SegModel, idx):
    """``p(object | bin)`` of the bins ``idx`` (0 for a bin neither density has seen)."""
    pf, pr = model
    total = pf + pr
    post = jnp.where(total > 0, pf / jnp.maximum(total, 1e-12), 0.0)
    return post[idx]


def segment(model: SegModel, frame, pos, size, frame_hw, cells: int, threshold: float):
    """``(mask [cells, cells] bool over the box, bins [cells, cells], inside [cells, cells])``: the
    cells whose posterior is above ``threshold``, opened then closed (3 x 3)."""
    region, inside = grid_sample(frame, pos, size, frame_hw, cells)
    idx = colour_bins(region)
    mask = open_close((posterior(model, idx) > threshold) & inside)
    return mask, idx, inside


def update(model: SegModel, frame, pos, size, frame_hw, cells: int, mask, idx, inside, learn) -> SegModel:
    """The model after a frame: when ``learn``, both densities move ``RATE`` of the way towards this
    frame's: the mask's cells (``idx`` their bins; the box's cells inside the frame when the mask
    holds under ``MIN_SHARE`` of the grid) and the ring's."""
    k = model.obj.shape[0]
    enough = mask.sum() >= MIN_SHARE * cells * cells
    obj = densities(idx, jnp.where(enough, mask, inside), k)
    ring_idx, ring_on = _ring(frame, pos, size, frame_hw, cells)
    rest = densities(ring_idx, ring_on, k)
    rate = jnp.where(learn, RATE, 0.0)
    has_obj, has_rest = obj.sum() > 0, rest.sum() > 0  # nothing seen (a box off the frame): keep the old
    return SegModel(jnp.where(has_obj, (1 - rate) * model.obj + rate * obj, model.obj),
                    jnp.where(has_rest, (1 - rate) * model.rest + rate * rest, model.rest))
