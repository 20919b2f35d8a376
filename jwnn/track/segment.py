"""The pixel-colour segmenter: the tracker's object mask on a fine grid over the box.

The retina has at most ``max_cells`` (16) cells a side, too coarse for a mask; this module makes the
mask on a grid of ``M x M`` cells over the box (``mask_cells``, 128 by default; ``SAMPLES`` reads per
cell side). Every cell's colour falls in one of ``BINS`` joint HSV bins (32 hues, 8 saturations, 8
values: finer than the retina's 16 x 4 x 4 likelihood code, which mixes a dancer's skin with the
wall behind her) and one of ``RGB_LEVELS**3`` joint RGB bins. The mask holds the cells whose
posterior, the two histograms read as independent (naive Bayes),

    p(object | colour) = d_obj(hsv) d_obj(rgb) / (d_obj(hsv) d_obj(rgb) + d_rest(hsv) d_rest(rgb))

is above ``threshold`` (``mask_posterior``, 0.8), with ``d_obj`` and ``d_rest`` the colour densities of
the object and the surroundings (:class:`SegModel`); a 3 x 3 opening then closing cleans it
(:func:`jwnn.track.mask.open_close`).

The model is made on the first frame from the box (object) against the ring around it (the box grown
``RING`` times, less the box: the surroundings, on a grid of at most ``RING_CELLS`` cells a side),
then learns from its own masks: after each frame that the tracker learned from, ``d_obj`` moves at
``RATE`` towards the colours of the mask's cells (every ``UPDATE_STRIDE``-th cell per axis; the box's
cells while the mask is nearly empty) and ``d_rest`` towards the ring's colours. Pure functions over
a small pytree, so the segmenter sits inside the compiled step and batches with vmap.

The settings were measured on the 13 DAVIS clips of ../shared/clips (experiments/segmentation.py,
results in experiments/results/segmentation.md): the finer hue bins and the finer grid are most of the
gain over the retina-cell mask, the RGB histogram and the threshold 0.8 a little more.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jwnn.encode.codes import quantize
from jwnn.encode.gregor import hsv_bins, rgb_to_hsv
from jwnn.interface import box_to_yx
from jwnn.track.mask import open_close_words, pack_bits, unpack_bits
from jwnn.track.sampling import sample_reads, sample_region

__all__ = ["BINS", "RGB_LEVELS", "LUT_BITS", "RING", "RATE", "MIN_SHARE", "SAMPLES", "RING_CELLS", "RING_SAMPLES",
           "UPDATE_STRIDE", "SegModel", "grid_of", "grid_sample", "n_bins", "colour_key", "bins_of_key", "colour_bins",
           "densities", "densities_of", "init", "posterior", "segment", "update", "step"]

BINS = (32, 8, 8)  # joint HSV bins (hue, saturation, value) of the segmenter's colour model
RGB_LEVELS = 16  # and joint RGB bins, this many levels a channel (0: the HSV histogram alone)
LUT_BITS = 6  # the HSV bin is looked up from the colour quantised to this many bits a channel
RING = 2.0  # the surroundings: the box grown this many times (about its centre), less the box
RATE = 0.1  # how far the model moves towards the current frame's colours after a learned frame
MIN_SHARE = 0.02  # below this share of the grid's cells the mask is too small to learn from (the box instead)
SAMPLES = 1  # reads per cell side on the mask's grid (a cell is the mean of SAMPLES x SAMPLES reads)
RING_CELLS = 48  # the ring's grid: at most this many cells a side (it only feeds the surroundings' histograms)
RING_SAMPLES = 2  # reads per cell side on the ring's grid
UPDATE_STRIDE = 2  # the object's histograms learn from every UPDATE_STRIDE-th cell of the mask's grid per axis


class SegModel(NamedTuple):
    obj: jax.Array  # [K] float32 colour density of the object (sums to 1)
    rest: jax.Array  # [K] float32 colour density of the surroundings (sums to 1)
    # (with the RGB histogram, K = the HSV bins + the RGB bins, each histogram summing to 1 / 2)


def grid_of(cells) -> tuple[int, int]:
    """A grid ``(rows, columns)`` from ``cells``: an int (a square grid) or a pair."""
    if isinstance(cells, (int, np.integer)):
        return int(cells), int(cells)
    gh, gw = cells
    return int(gh), int(gw)


def grid_sample(frame, pos, size, frame_hw, cells, samples: int = SAMPLES, rows=None, cols=None):
    """The frame over the box ``pos (y, x), size (h, w)`` on a grid of ``cells`` (rows and columns,
    :func:`grid_of`): ``([gh, gw, 3] float32 mean colour of each cell, [gh, gw] bool cell centre
    inside the frame)``; ``rows`` / ``cols`` (static cell indices, default all): only those cells.

    Cell ``(u, v)`` covers ``pos + (u, v) * size / (gh, gw)`` to one cell further; its colour is the
    mean of ``samples x samples`` nearest-pixel reads at the sub-cell centres (clamped to the frame):
    :func:`jwnn.track.sampling.sample_region` without a margin.
    """
    grid = grid_of(cells)
    return sample_region(frame, pos, size / jnp.asarray(grid, jnp.float32), frame_hw, grid, 0, samples, rows, cols)


def n_bins() -> int:
    """The length of the model's densities: the HSV bins, then the RGB bins."""
    return BINS[0] * BINS[1] * BINS[2] + (RGB_LEVELS**3 if RGB_LEVELS else 0)


@functools.lru_cache(maxsize=4)
def _hsv_table(bins: tuple, bits: int) -> np.ndarray:
    """``[2**(3 bits)]`` int16: the HSV bin (:func:`jwnn.encode.gregor.hsv_bins`) of the centre of
    every quantised RGB colour, indexed ``(r << 2 bits) | (g << bits) | b``."""
    q = 2**bits
    c = (np.arange(q, dtype=np.float32) + 0.5) * (256.0 / q)
    rgb = np.stack(np.meshgrid(c, c, c, indexing="ij"), -1).reshape(-1, 3)
    with jax.ensure_compile_time_eval():  # a constant, also when first asked for inside a trace
        # one compiled call (op by op, each of its ~30 ops compiled apart, took 1.8 s a process);
        # the same table bit for bit (tests/test_segment.py)
        return np.asarray(jax.jit(lambda x: hsv_bins(rgb_to_hsv(x), bins))(jnp.asarray(rgb)), np.int16)


def _levels(region, levels: int, reads: int = 1):
    """``region`` in 0..255 quantised to ``levels`` levels a channel (int32). Integer ``region`` holds
    the sums of ``reads`` pixels (a power of two, as ``levels``): then it is a shift, exactly
    :func:`jwnn.encode.codes.quantize` of the mean (the mean and the scaling are exact in float)."""
    if jnp.issubdtype(region.dtype, jnp.integer):
        if levels & (levels - 1) or reads & (reads - 1):
            raise ValueError(f"integer colours need power-of-two levels and reads; got {levels}, {reads}")
        return region.astype(jnp.int32) >> (8 - levels.bit_length() + reads.bit_length())
    return quantize(region, levels, 0.0, 256.0)


def colour_key(region, reads: int = 1):
    """``[..., 3]`` RGB in 0..255 (float, or integer: the sums of ``reads`` pixels) -> ``[...]`` int32:
    the colour quantised to ``LUT_BITS`` bits a channel, ``(r << 2 LUT_BITS) | (g << LUT_BITS) | b``
    (one number a cell: the bins of :func:`bins_of_key` follow from it)."""
    q = _levels(region, 2**LUT_BITS, reads)  # [..., 3]
    return (q[..., 0] << (2 * LUT_BITS)) | (q[..., 1] << LUT_BITS) | q[..., 2]


def bins_of_key(key):
    """``[...]`` colour keys (:func:`colour_key`) -> ``[..., C]`` int32: each cell's joint HSV bin and,
    after the HSV bins, its joint RGB bin (C = 2; C = 1 with ``RGB_LEVELS = 0``): two histograms of
    one cell, read as independent (naive Bayes). The HSV bin is that of the key's colour (its cell
    centre, :func:`jwnn.encode.gregor.hsv_bins`), one table lookup; the RGB bin is the key's colour
    at ``RGB_LEVELS`` levels a channel (its top bits: ``RGB_LEVELS`` a power of two up to
    ``2**LUT_BITS``, so it is the colour itself quantised to that many levels)."""
    return jnp.stack(_codes(key), -1)


def _codes(key) -> list:
    """The C bins of :func:`bins_of_key`, one array each (so that a cell's key is computed once for
    all of them: stacked, XLA computes each element of the stack from the frame again)."""
    codes = [jnp.asarray(_hsv_table(tuple(BINS), LUT_BITS)).at[key].get(mode="promise_in_bounds").astype(jnp.int32)]
    if RGB_LEVELS:
        if RGB_LEVELS & (RGB_LEVELS - 1) or RGB_LEVELS > 2**LUT_BITS:
            raise ValueError(f"RGB_LEVELS must be a power of two up to 2**LUT_BITS; got {RGB_LEVELS}")
        drop, top = LUT_BITS - (RGB_LEVELS.bit_length() - 1), RGB_LEVELS - 1
        r, g, b = ((key >> (shift + drop)) & top for shift in (2 * LUT_BITS, LUT_BITS, 0))
        codes.append(BINS[0] * BINS[1] * BINS[2] + (r * RGB_LEVELS + g) * RGB_LEVELS + b)
    return codes


def colour_bins(region, reads: int = 1):
    """``[..., 3]`` RGB in 0..255 (float, or integer: the sums of ``reads`` pixels) -> ``[..., C]`` int32
    bins (:func:`bins_of_key` of :func:`colour_key`)."""
    return bins_of_key(colour_key(region, reads))


def densities(idx, weight, k: int):
    """``[K]`` float32 densities of the bins ``idx [..., C]`` counted with ``weight [...]`` (0 / 1 per
    cell): each of the C histograms sums to 1 / C (all zero when no cell counts)."""
    return densities_of([(idx, weight)], k)[0]


def densities_of(parts, k: int):
    """``[len(parts), K]``: :func:`densities` of each part of ``parts``, a row each. A part is one
    ``(idx, weight)`` or a list of them, all counted into its row (the blocks of a grid, unjoined).

    Each row is one scatter of ones: a cell whose weight is 0 adds its one to a spare bin past the
    K (dropped), so neither the cells' weights nor a join of the parts is built as an array
    (XLA's CPU element loops over those were as slow as the scatter itself). The counts are whole
    numbers, so the densities are the same bit for bit as from weighted adds in any order."""
    rows = []
    for part in parts:
        counts = jnp.zeros(k + 1, jnp.float32)
        for i, w in part if isinstance(part, list) else [part]:
            on = jnp.broadcast_to(jnp.asarray(w, bool)[..., None], i.shape)
            counts = counts.at[jnp.where(on, i, k).reshape(-1)].add(1.0, mode="promise_in_bounds")
        rows.append(counts[:k])
    counts = jnp.stack(rows)
    return counts / jnp.maximum(counts.sum(1, keepdims=True), 1.0)


def _grid_key(frame, pos, size, frame_hw, cells, samples: int, rows=None, cols=None):
    """The colour keys ``[gh, gw]`` (:func:`colour_key`) of :func:`grid_sample` and its inside-mask
    (``rows`` / ``cols``: only those cells, static indices; default all)."""
    colours, reads, inside = _grid_colours(frame, pos, size, frame_hw, cells, samples, rows, cols)
    return colour_key(colours, reads), inside


def _grid_colours(frame, pos, size, frame_hw, cells, samples: int, rows=None, cols=None):
    """``(colours [gh, gw, 3], reads, inside [gh, gw])``: what :func:`colour_key` makes the keys of
    :func:`_grid_key` from (``colour_key(colours, reads)``). On a uint8 frame with ``samples**2`` a
    power of two, the colours are the integer sums of each cell's ``reads`` reads (one read: the
    frame's pixels themselves), which give the same keys as the float means: XLA's CPU float
    conversions and reduces were a third of the mask's time. The sum adds one gather a read
    (:func:`jwnn.track.sampling.sample_reads`): one element loop over the cells, where a reduce over
    the reads of one region (or strided slices of it) was slower. A float frame: the float means."""
    if jnp.issubdtype(frame.dtype, jnp.integer) and samples & (samples - 1) == 0:
        grid = grid_of(cells)
        reads, inside = sample_reads(frame, pos, size / jnp.asarray(grid, jnp.float32), frame_hw, grid, 0, samples,
                                     rows, cols)
        if samples > 1:
            reads = [r.astype(jnp.int32) for r in reads]
        return functools.reduce(jnp.add, reads), samples * samples, inside
    region, inside = grid_sample(frame, pos, size, frame_hw, cells, samples, rows, cols)  # a float frame
    return region, 1, inside


@functools.lru_cache(maxsize=8)
def _ring_cells(cells: int, ring: float) -> tuple:
    """The cells of a ``cells x cells`` grid over the box grown ``ring`` times that lie outside the
    box, as two blocks of (rows, columns): the rows above and below the box (every column), and the
    box's rows (the columns left and right of it). Static indices."""
    u = (np.arange(cells, dtype=np.float32) + 0.5) / cells * ring - (ring - 1) / 2  # box units
    out = (u < 0) | (u >= 1)  # the same on both axes: the grid is square
    outer, inner = np.nonzero(out)[0], np.nonzero(~out)[0]
    return tuple((r, c) for r, c in ((outer, np.arange(cells)), (inner, outer)) if r.size and c.size)


def _ring(frame, pos, size, frame_hw, cells) -> list:
    """The surroundings of the box grown ``RING`` times, on a grid of ``c = min(the grid's long
    side, RING_CELLS)`` cells a side less the cells over the box: a list of blocks (rows above and
    below the box, then left and right of it), each ``(bins [r, c, C], inside the frame [r, c])``
    (a :func:`densities_of` part). Only those cells are read (a quarter of the grid is the box at
    ``RING = 2``); an empty list when ``RING <= 1``."""
    grown = size * RING
    cells = min(max(grid_of(cells)), RING_CELLS)
    start = pos - (grown - size) / 2
    parts = [_grid_key(frame, start, grown, frame_hw, cells, RING_SAMPLES, r, c) for r, c in _ring_cells(cells, RING)]
    return [(bins_of_key(key), inside) for key, inside in parts]


def init(frame, pos, size, frame_hw, cells) -> SegModel:
    """The model of the first frame: the box's colours (object) against its ring's (surroundings)."""
    k = n_bins()
    key, inside = _grid_key(frame, pos, size, frame_hw, cells, SAMPLES)
    dens = densities_of([(bins_of_key(key), inside), _ring(frame, pos, size, frame_hw, cells)], k)
    return SegModel(dens[0], dens[1])


def posterior(model: SegModel, idx):
    """``p(object | colour)`` of cells with bins ``idx [..., C]``: the product of the C object
    densities against the product of the surroundings' (0 where neither has seen the colour)."""
    take = lambda d: d.at[idx].get(mode="promise_in_bounds").prod(-1)
    po, pr = take(model.obj), take(model.rest)
    return po / jnp.maximum(po + pr, 1e-30)


def segment(model: SegModel, frame, pos, size, frame_hw, cells, threshold: float):
    """``(mask [gh, gw] bool over the box, bins [gh, gw, C], inside [gh, gw])`` on the grid ``cells``
    (:func:`grid_of`): the cells whose posterior is above ``threshold``, opened then closed (3 x 3)."""
    words, key_of, inside = _segment(model, frame, pos, size, frame_hw, cells, threshold)
    return unpack_bits(words, inside.shape[1]), bins_of_key(key_of(1)), inside


def _segment(model: SegModel, frame, pos, size, frame_hw, cells, threshold: float):
    """:func:`segment` as ``(the mask packed by pack_bits, key_of, inside)``, ``key_of(st)`` the colour
    keys of every ``st``-th cell per axis: what :func:`step` hands the model's update, which reads
    every ``UPDATE_STRIDE``-th cell of the mask and of the bins (the whole grid's bins and unpacked
    mask, kept for it, were copies of every cell each frame)."""
    colours, reads, inside = _grid_colours(frame, pos, size, frame_hw, cells, SAMPLES)
    codes = _codes(colour_key(colours, reads))
    take = lambda d: functools.reduce(jnp.multiply, [d.at[c].get(mode="promise_in_bounds") for c in codes])
    po, pr = take(model.obj), take(model.rest)
    on = po * (1 - threshold) > pr * threshold  # posterior(model, idx) > threshold, without the division
    key_of = lambda st: colour_key(colours[::st, ::st], reads)  # the keys of every st-th cell per axis
    return open_close_words(pack_bits(on & inside), inside.shape[1]), key_of, inside


def update(model: SegModel, frame, pos, size, frame_hw, cells, mask, idx, inside, learn) -> SegModel:
    """The model after a frame: when ``learn``, both densities move ``RATE`` of the way towards this
    frame's: the mask's cells (``idx`` their bins; the box's cells inside the frame when the mask
    holds under ``MIN_SHARE`` of the grid) and the ring's. Otherwise the model is kept, and a single
    clip's step (a scalar ``learn``: ``lax.cond``) skips the ring's read and the counting; under
    ``vmap`` both branches run and the lanes pick theirs."""
    st = UPDATE_STRIDE
    return _update(model, frame, pos, size, frame_hw, cells, mask.sum(), lambda: (idx[::st, ::st], mask[::st, ::st]),
                   inside, learn)


def _update(model: SegModel, frame, pos, size, frame_hw, cells, count, strided, inside, learn) -> SegModel:
    """:func:`update` from the mask's cell ``count`` and ``strided()``: the bins and the mask of every
    ``UPDATE_STRIDE``-th cell per axis (called only when the model learns)."""
    def learned():
        k = model.obj.shape[0]
        enough = count >= MIN_SHARE * inside.size
        st = UPDATE_STRIDE
        obj_idx, obj_mask = strided()
        obj_on = jnp.where(enough, obj_mask, inside[::st, ::st])
        dens = densities_of([(obj_idx, obj_on), _ring(frame, pos, size, frame_hw, cells)], k)  # object, surroundings
        old = jnp.stack([model.obj, model.rest])
        seen = dens.sum(1, keepdims=True) > 0  # nothing seen (a box off the frame): the old densities
        new = jnp.where(seen, (1 - RATE) * old + RATE * dens, old)
        return SegModel(new[0], new[1])

    return jax.lax.cond(jnp.asarray(learn, bool), learned, lambda: model)


def step(model: SegModel, frame, box, frame_hw, cells, threshold: float, learn):
    """One frame of the segmenter over the tracker's output box ``(x, y, w, h)``: ``(mask, the model
    after this frame)``, :func:`segment` then :func:`update`. The tracker's step runs it on its own
    box; the compiled rollout can also run it as a stream of its own behind the tracker, since
    nothing the tracker does reads the segmenter."""
    pos, size = box_to_yx(box)
    words, key_of, inside = _segment(model, frame, pos, size, frame_hw, cells, threshold)
    w, st = inside.shape[1], UPDATE_STRIDE
    key = key_of(st)  # outside the cond: the whole grid's colours as its operand were a transpose each frame
    strided = lambda: (bins_of_key(key), unpack_bits(words[::st], w)[:, ::st])
    count = jax.lax.population_count(words).sum()  # the mask's cells (the bits past w are 0)
    return unpack_bits(words, w), _update(model, frame, pos, size, frame_hw, cells, count, strided, inside, learn)
