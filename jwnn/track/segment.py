"""The pixel-colour segmenter: the tracker's object mask on a fine grid over the box.

The retina has at most ``max_cells`` (16) cells a side, too coarse for a mask; this module makes the
mask on a grid of ``M x M`` cells over the box (``mask_cells``, 128 by default; ``samples`` reads per
cell side). Its settings are the config's :class:`~jwnn.track.parts.Mask` (``settings`` below, the
default :data:`DEFAULT`; their flat names ``mask_<field>``). Every cell's colour falls in one of
``bins`` joint HSV bins (32 hues, 8 saturations, 8 values: finer than the retina's 16 x 4 x 4
likelihood code, which mixes a dancer's skin with the wall behind her) and one of ``rgb_levels**3``
joint RGB bins. The mask holds the cells whose
posterior, the two histograms read as independent (naive Bayes),

    p(object | colour) = d_obj(hsv) d_obj(rgb) / (d_obj(hsv) d_obj(rgb) + d_rest(hsv) d_rest(rgb))

is above ``threshold`` (``mask_posterior``, 0.8), with ``d_obj`` and ``d_rest`` the colour densities of
the object and the surroundings (:class:`SegModel`); a 3 x 3 opening then closing cleans it
(:func:`jwnn.track.mask.open_close`).

The model is made on the first frame from the box (object) against the ring around it (the box grown
``ring`` times, less the box: the surroundings, on a grid of at most ``ring_cells`` cells a side),
then learns from its own masks: after each frame that the tracker learned from, ``d_obj`` moves at
``rate`` towards the colours of the mask's cells (every ``update_stride``-th cell per axis; the box's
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
from jwnn.track.parts import Mask
from jwnn.track.sampling import sample_reads, sample_region

__all__ = ["DEFAULT", "SegModel", "grid_of", "grid_sample", "n_bins", "colour_key", "bins_of_key", "colour_bins",
           "densities", "densities_of", "init", "posterior", "segment", "update", "step"]

DEFAULT = Mask()  # the default settings (TrackerConfig().mask)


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


def grid_sample(frame, pos, size, frame_hw, cells, samples: int = DEFAULT.samples, rows=None, cols=None):
    """The frame over the box ``pos (y, x), size (h, w)`` on a grid of ``cells`` (rows and columns,
    :func:`grid_of`): ``([gh, gw, 3] float32 mean colour of each cell, [gh, gw] bool cell centre
    inside the frame)``; ``rows`` / ``cols`` (static cell indices, default all): only those cells.

    Cell ``(u, v)`` covers ``pos + (u, v) * size / (gh, gw)`` to one cell further; its colour is the
    mean of ``samples x samples`` nearest-pixel reads at the sub-cell centres (clamped to the frame):
    :func:`jwnn.track.sampling.sample_region` without a margin.
    """
    grid = grid_of(cells)
    return sample_region(frame, pos, size / jnp.asarray(grid, jnp.float32), frame_hw, grid, 0, samples, rows, cols)


def n_bins(settings: Mask = DEFAULT) -> int:
    """The length of the model's densities: the HSV bins, then the RGB bins."""
    return settings.n_bins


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


def colour_key(region, reads: int = 1, settings: Mask = DEFAULT):
    """``[..., 3]`` RGB in 0..255 (float, or integer: the sums of ``reads`` pixels) -> ``[...]`` int32:
    the colour quantised to ``lut_bits`` bits a channel, ``(r << 2 lut_bits) | (g << lut_bits) | b``
    (one number a cell: the bins of :func:`bins_of_key` follow from it)."""
    bits = settings.lut_bits
    q = _levels(region, 2**bits, reads)  # [..., 3]
    return (q[..., 0] << (2 * bits)) | (q[..., 1] << bits) | q[..., 2]


def bins_of_key(key, settings: Mask = DEFAULT):
    """``[...]`` colour keys (:func:`colour_key`) -> ``[..., C]`` int32: each cell's joint HSV bin and,
    after the HSV bins, its joint RGB bin (C = 2; C = 1 with ``rgb_levels = 0``): two histograms of
    one cell, read as independent (naive Bayes). The HSV bin is that of the key's colour (its cell
    centre, :func:`jwnn.encode.gregor.hsv_bins`), one table lookup; the RGB bin is the key's colour
    at ``rgb_levels`` levels a channel (its top bits: ``rgb_levels`` a power of two up to
    ``2**lut_bits``, so it is the colour itself quantised to that many levels)."""
    return jnp.stack(_codes(key, settings), -1)


def _codes(key, settings: Mask) -> list:
    """The C bins of :func:`bins_of_key`, one array each (so that a cell's key is computed once for
    all of them: stacked, XLA computes each element of the stack from the frame again)."""
    bits, levels, bins = settings.lut_bits, settings.rgb_levels, settings.bins
    codes = [jnp.asarray(_hsv_table(tuple(bins), bits)).at[key].get(mode="promise_in_bounds").astype(jnp.int32)]
    if levels:  # a power of two up to 2**lut_bits (Mask checks it)
        drop, top = bits - (levels.bit_length() - 1), levels - 1
        r, g, b = ((key >> (shift + drop)) & top for shift in (2 * bits, bits, 0))
        codes.append(bins[0] * bins[1] * bins[2] + (r * levels + g) * levels + b)
    return codes


def colour_bins(region, reads: int = 1, settings: Mask = DEFAULT):
    """``[..., 3]`` RGB in 0..255 (float, or integer: the sums of ``reads`` pixels) -> ``[..., C]`` int32
    bins (:func:`bins_of_key` of :func:`colour_key`)."""
    return bins_of_key(colour_key(region, reads, settings), settings)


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


def _grid_key(frame, pos, size, frame_hw, cells, samples: int, settings: Mask, rows=None, cols=None):
    """The colour keys ``[gh, gw]`` (:func:`colour_key`) of :func:`grid_sample` and its inside-mask
    (``rows`` / ``cols``: only those cells, static indices; default all)."""
    colours, reads, inside = _grid_colours(frame, pos, size, frame_hw, cells, samples, rows, cols)
    return colour_key(colours, reads, settings), inside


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


def _ring(frame, pos, size, frame_hw, cells, settings: Mask) -> list:
    """The surroundings of the box grown ``ring`` times, on a grid of ``c = min(the grid's long
    side, ring_cells)`` cells a side less the cells over the box: a list of blocks (rows above and
    below the box, then left and right of it), each ``(bins [r, c, C], inside the frame [r, c])``
    (a :func:`densities_of` part). Only those cells are read (a quarter of the grid is the box at
    ``ring = 2``); an empty list when ``ring <= 1``."""
    grown = size * settings.ring
    cells = min(max(grid_of(cells)), settings.ring_cells)
    start = pos - (grown - size) / 2
    parts = [_grid_key(frame, start, grown, frame_hw, cells, settings.ring_samples, settings, r, c)
             for r, c in _ring_cells(cells, settings.ring)]
    return [(bins_of_key(key, settings), inside) for key, inside in parts]


def init(frame, pos, size, frame_hw, cells, settings: Mask = DEFAULT) -> SegModel:
    """The model of the first frame: the box's colours (object) against its ring's (surroundings)."""
    key, inside = _grid_key(frame, pos, size, frame_hw, cells, settings.samples, settings)
    dens = densities_of([(bins_of_key(key, settings), inside), _ring(frame, pos, size, frame_hw, cells, settings)],
                        settings.n_bins)
    return SegModel(dens[0], dens[1])


def posterior(model: SegModel, idx):
    """``p(object | colour)`` of cells with bins ``idx [..., C]``: the product of the C object
    densities against the product of the surroundings' (0 where neither has seen the colour)."""
    take = lambda d: d.at[idx].get(mode="promise_in_bounds").prod(-1)
    po, pr = take(model.obj), take(model.rest)
    return po / jnp.maximum(po + pr, 1e-30)


def segment(model: SegModel, frame, pos, size, frame_hw, cells, threshold: float, settings: Mask = DEFAULT):
    """``(mask [gh, gw] bool over the box, bins [gh, gw, C], inside [gh, gw])`` on the grid ``cells``
    (:func:`grid_of`): the cells whose posterior is above ``threshold``, opened then closed (3 x 3)."""
    words, key_of, inside = _segment(model, frame, pos, size, frame_hw, cells, threshold, settings)
    return unpack_bits(words, inside.shape[1]), bins_of_key(key_of(1), settings), inside


def _segment(model: SegModel, frame, pos, size, frame_hw, cells, threshold: float, settings: Mask):
    """:func:`segment` as ``(the mask packed by pack_bits, key_of, inside)``, ``key_of(st)`` the colour
    keys of every ``st``-th cell per axis: what :func:`step` hands the model's update, which reads
    every ``update_stride``-th cell of the mask and of the bins (the whole grid's bins and unpacked
    mask, kept for it, were copies of every cell each frame)."""
    colours, reads, inside = _grid_colours(frame, pos, size, frame_hw, cells, settings.samples)
    codes = _codes(colour_key(colours, reads, settings), settings)
    take = lambda d: functools.reduce(jnp.multiply, [d.at[c].get(mode="promise_in_bounds") for c in codes])
    po, pr = take(model.obj), take(model.rest)
    on = po * (1 - threshold) > pr * threshold  # posterior(model, idx) > threshold, without the division
    key_of = lambda st: colour_key(colours[::st, ::st], reads, settings)  # the keys of every st-th cell per axis
    return open_close_words(pack_bits(on & inside), inside.shape[1]), key_of, inside


def update(model: SegModel, frame, pos, size, frame_hw, cells, mask, idx, inside, learn,
           settings: Mask = DEFAULT) -> SegModel:
    """The model after a frame: when ``learn``, both densities move ``rate`` of the way towards this
    frame's: the mask's cells (``idx`` their bins; the box's cells inside the frame when the mask
    holds under ``min_share`` of the grid) and the ring's. Otherwise the model is kept, and a single
    clip's step (a scalar ``learn``: ``lax.cond``) skips the ring's read and the counting; under
    ``vmap`` both branches run and the lanes pick theirs."""
    st = settings.update_stride
    return _update(model, frame, pos, size, frame_hw, cells, mask.sum(), lambda: (idx[::st, ::st], mask[::st, ::st]),
                   inside, learn, settings)


def _update(model: SegModel, frame, pos, size, frame_hw, cells, count, strided, inside, learn,
            settings: Mask) -> SegModel:
    """:func:`update` from the mask's cell ``count`` and ``strided()``: the bins and the mask of every
    ``update_stride``-th cell per axis (called only when the model learns)."""
    def learned():
        k = model.obj.shape[0]
        enough = count >= settings.min_share * inside.size
        st, rate = settings.update_stride, settings.rate
        obj_idx, obj_mask = strided()
        obj_on = jnp.where(enough, obj_mask, inside[::st, ::st])
        dens = densities_of([(obj_idx, obj_on), _ring(frame, pos, size, frame_hw, cells, settings)],
                            k)  # object, surroundings
        old = jnp.stack([model.obj, model.rest])
        seen = dens.sum(1, keepdims=True) > 0  # nothing seen (a box off the frame): the old densities
        new = jnp.where(seen, (1 - rate) * old + rate * dens, old)
        return SegModel(new[0], new[1])

    return jax.lax.cond(jnp.asarray(learn, bool), learned, lambda: model)


def step(model: SegModel, frame, box, frame_hw, cells, threshold: float, learn, settings: Mask = DEFAULT):
    """One frame of the segmenter over the tracker's output box ``(x, y, w, h)``: ``(mask, the model
    after this frame)``, :func:`segment` then :func:`update`. The tracker's step runs it on its own
    box; the compiled rollout can also run it as a stream of its own behind the tracker, since
    nothing the tracker does reads the segmenter."""
    pos, size = box_to_yx(box)
    words, key_of, inside = _segment(model, frame, pos, size, frame_hw, cells, threshold, settings)
    w, st = inside.shape[1], settings.update_stride
    key = key_of(st)  # outside the cond: the whole grid's colours as its operand were a transpose each frame
    strided = lambda: (bins_of_key(key, settings), unpack_bits(words[::st], w)[:, ::st])
    count = jax.lax.population_count(words).sum()  # the mask's cells (the bits past w are 0)
    return unpack_bits(words, w), _update(model, frame, pos, size, frame_hw, cells, count, strided, inside, learn,
                                          settings)
