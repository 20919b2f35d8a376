"""The DRASiW tracker as pure functions: ``init(frame, box) -> state``, ``step(state, frame) -> (state, output)``.

Per frame (DESIGN.md, data flow): resample the search region around the last box to retina cells,
binarise it, evaluate the whole (2R+1)^2 response map in one gather/sum, move the box to the best
window, train/forget the memory on that window, and project the memory back into a mental image
whose centre of mass is the tracked point.

Beyond the papers (each a :class:`TrackerConfig` setting, off in the ``paper`` preset):

- ``memory="two_class"``: an object and a surroundings memory on the same mapping
  (:mod:`jwnn.track.memory`); a window scores the sum of the per-RAM log ratios, read with one
  table lookup from the address map of the search region (:func:`jwnn.ram.address_map`);
- ``scales`` / ``aspect``: *probes* of the search region at several box sizes (the retina grid and
  the memory stay fixed, the cell size changes); the best probe wins with ``scale_penalty`` on any
  change, and the box size follows it at ``scale_rate``;
- ``velocity``: a constant-velocity prior that centres the search where the target is going;
- ``coarse``: one more probe at window stride ``coarse`` (a search ``coarse`` times wider), taken
  only when it beats the fine probes by ``coarse_margin``;
- ``learn_threshold``: the memory learns only while the best score is at least this share of its
  running reference (a lost or occluded target is not learned);
- ``recover``: below ``lost_threshold`` the target is lost (nothing is learned below
  ``learn_threshold``, and the box keeps its size); the following frames search as usual and also
  scan the frame, ``scan_tiles`` search regions a frame at window stride ``scan_stride`` over a
  lattice of tiles in turn, with the same memory; a tile window that scores ``reacquire`` times the
  reference and beats the usual search re-acquires the target there. One ``lax.cond``: a frame
  pays for the branch it takes.

Geometry: the retina is the initial box cut into ``h x w`` cells (``TrackerConfig.retina_for``);
cell size (pixels per cell, per axis), box position and frame size are traced values in the state,
so one compiled step serves every clip with the same retina grid and (padded) frame shape, and
``jax.vmap`` batches clips.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jwnn import mental, ram
from jwnn.fusion import materialize, rounded
from jwnn.track import memory
from jwnn.track import segment
from jwnn.track.mask import cell_mask_of
from jwnn.track.sampling import sample_region
from jwnn.encode.base import Geometry
from jwnn.interface import as_box, check_box_in_frame, check_frame
from jwnn.mapping import make_mapping, make_window
from jwnn.track.config import TrackerConfig
from jwnn.track.policies import POLICIES, imprint


FIT_STEP = 1.1  # box_fit: the most the size follows the colour extent in one frame (a factor per axis)
FIT_FLOOR = 0.35  # box_fit: rows / columns with at least this share of the fullest one's object cells count
FIT_PAD = 0.5  # box_fit: cells added to the spanned rows / columns (the kept edge rows are partly object)
FIT_CONTRAST = 0.5  # box_fit: the size follows the colour only while the window is this much more
# object-coloured than the band around it (on the real clips it rarely is; on the dough clip it is)

class TrackerState(NamedTuple):
    counters: Any  # [N, 2**n] the shared memory of the 441 discriminators (memory="single"), or a
    #                jwnn.track.memory.TwoClass of two float32 [N, 2**n] memories (memory="two_class")
    pos: jax.Array  # [2] float32 (y, x) top-left of the box in frame pixels
    size: jax.Array  # [2] float32 (h, w) box size in pixels (fixed unless scales / aspect probe it)
    frame_hw: jax.Array  # [2] float32 (H, W) of the real frame (frames may be zero-padded in batches)
    fstate: Any  # the binarisation filter's state
    t: jax.Array  # () int32 frame index
    velocity: jax.Array  # [2] float32 (dy, dx) smoothed motion per frame in pixels (0 without the prior)
    reference: jax.Array  # () float32 running mean of the best score on learned frames (two-class:
    #                         0 until the first step, whose best score starts it)
    lost: jax.Array  # () bool: the last frame's confidence fell below lost_threshold (recover scans)
    lost_frames: jax.Array  # () int32 frames spent scanning since the target was lost
    seg: Any = ()  # jwnn.track.segment.SegModel of the pixel-colour segmenter (() when the step has
    #                no segmenter: mask_cells = 0 or no mask asked for)


class StepOutput(NamedTuple):
    """What a step reports. The fields of :data:`OPTIONAL_OUTPUTS` are computed only when the tracker
    was built asking for them (``build(..., outputs=...)``); the others are None (an empty pytree,
    so ``vmap`` / ``lax.scan`` carry them for free)."""

    box: jax.Array  # [4] (x, y, w, h)
    centre: jax.Array  # [2] (x, y) box centre
    mi_centre: jax.Array  # [2] (x, y) centre of mass of the mental image, frame pixels
    mi_centre_robust: jax.Array  # [2] (x, y) Tukey biweight centre of the mental image
    response: jax.Array  # () best response, fraction of RAMs
    confidence: jax.Array  # () 1 - second best / best (second best outside the best's 3x3)
    response_map: jax.Array  # [2R+1, 2R+1] fraction of RAMs answering at each window position
    mental: jax.Array  # [h, w] mental image, max-normalised
    retina: jax.Array  # [h, w] binarised retina at the chosen window (bits summed over planes)
    shift: jax.Array  # [2] int32 (dy, dx) best displacement in window steps
    scale: jax.Array  # [2] float32 (sy, sx) size factor of the chosen probe (1, 1 without scales)
    learned: jax.Array  # () bool whether the memory learned on this frame
    support: jax.Array  # [h, w] float32 mean vote of the RAMs reading each cell at the chosen window
    #                     (two-class memory; the single memory: share of them that answer)
    mask: jax.Array  # bool object mask over the box: [mask_cells, mask_cells] from the segmenter
    #                  (jwnn.track.segment), or [h, w] retina cells with mask_cells = 0 (jwnn.track.mask)


#: The StepOutput fields a step computes only on request; the rest (box, centre, response,
#: confidence, shift, scale, learned) are always there. Evaluation asks for what it scores
#: (:data:`EVAL_OUTPUTS`); the host tools (demo, notebooks) for all of them (the default).
OPTIONAL_OUTPUTS = ("mi_centre", "mi_centre_robust", "response_map", "mental", "retina", "support", "mask")
ALL_OUTPUTS = frozenset(OPTIONAL_OUTPUTS)
BOX_ONLY = frozenset()
EVAL_OUTPUTS = frozenset({"mi_centre", "mask"})  # TE from the MI centre, J / F from the object mask


def mask_shape(config: TrackerConfig, retina: tuple) -> tuple:
    """The shape of ``StepOutput.mask``: the segmenter's grid, or the retina's cells (``mask_cells = 0``)."""
    return (config.mask_cells, config.mask_cells) if config.mask_cells else tuple(retina)


def as_outputs(outputs) -> frozenset:
    """``outputs`` (None: all, or an iterable of :data:`OPTIONAL_OUTPUTS` names) as a frozenset."""
    if outputs is None:
        return ALL_OUTPUTS
    if isinstance(outputs, str):
        outputs = (outputs,)
    got = frozenset(outputs)
    unknown = sorted(got - ALL_OUTPUTS)
    if unknown:
        raise ValueError(f"unknown step outputs {unknown}; the optional outputs are {list(OPTIONAL_OUTPUTS)}")
    return got


class DRASiWTracker(NamedTuple):
    """A built tracker: pure ``init`` / ``step`` (jit-compiled) plus its static pieces."""

    config: TrackerConfig
    retina: tuple  # (h, w) cells
    init: Callable  # init(frame, box) -> TrackerState
    step: Callable  # step(state, frame) -> (TrackerState, StepOutput)
    output: Callable  # output(state) -> StepOutput of the current memory (frame 0)
    jittable: bool  # False when the filter runs on the host (GrabCut, via pure_callback)
    outputs: frozenset = ALL_OUTPUTS  # the optional StepOutput fields its step computes
    batch_step: Callable | None = None  # batch_step(states, frames): ``step`` over a leading clip axis
    seg_cells: int = 0  # the pixel-colour segmenter's grid when its step makes the mask (0: no segmenter)


def _confidence(counts):
    side = counts.shape[0]
    flat = jnp.argmax(counts.reshape(-1))
    by, bx = flat // side, flat % side
    yy, xx = jnp.meshgrid(jnp.arange(side), jnp.arange(side), indexing="ij")
    near = (jnp.abs(yy - by) <= 1) & (jnp.abs(xx - bx) <= 1)
    best = counts.reshape(-1)[flat].astype(jnp.float32)
    second = jnp.max(jnp.where(near, -1, counts)).astype(jnp.float32)
    second = jnp.maximum(second, 0.0)
    return jnp.where(best > 0, 1.0 - second / jnp.maximum(best, 1.0), 0.0)


class Probe(NamedTuple):
    """One look at the search region: box size factor ``(sy, sx)``, window stride, score factor."""

    factor: tuple  # (sy, sx) box size factor
    stride: int  # window stride in retina cells
    weight: float  # positive scores are multiplied by it, negative ones divided (1 for the plain probe)


def probes_for(config: TrackerConfig) -> tuple:
    """The static list of probes of a config; probe 0 is always the plain one (factor 1, stride s)."""
    s = config.stride
    out = [Probe((1.0, 1.0), s, 1.0)]
    sizes = [float(f) for f in config.scales if float(f) != 1.0]
    out += [Probe((f, f), s, config.scale_penalty) for f in sizes]
    if config.aspect > 0:
        q = 1.0 + config.aspect
        out += [Probe((q, 1.0 / q), s, config.scale_penalty), Probe((1.0 / q, q), s, config.scale_penalty)]
    if config.coarse:
        out.append(Probe((1.0, 1.0), config.coarse, 1.0 / config.coarse_margin))
    return tuple(out)


def _ring(by, bx, d: int, side: int):
    """``[8]`` rows and columns of the ring of displacement ``d`` around ``(by, bx)``, clipped to the map."""
    ring = np.array([(-d, 0), (d, 0), (0, -d), (0, d), (-d, -d), (-d, d), (d, -d), (d, d)], np.int32)
    return jnp.clip(by + ring[:, 0], 0, side - 1), jnp.clip(bx + ring[:, 1], 0, side - 1)


def _subcell(score, by, bx):
    """``[2]`` sub-step offset of the peak ``(by, bx)`` of ``score``: the vertex of the parabola
    through the peak and its neighbours on each axis, in [-0.5, 0.5] (0 at the map's border)."""
    side = score.shape[0]
    f = score.astype(jnp.float32)
    def axis(prev, peak, nxt, inside):
        curv = prev - 2.0 * peak + nxt
        off = jnp.where(curv < 0, 0.5 * (prev - nxt) / jnp.where(curv < 0, curv, -1.0), 0.0)
        return jnp.where(inside, jnp.clip(off, -0.5, 0.5), 0.0)
    ym, yp = jnp.clip(by - 1, 0, side - 1), jnp.clip(by + 1, 0, side - 1)
    xm, xp = jnp.clip(bx - 1, 0, side - 1), jnp.clip(bx + 1, 0, side - 1)
    oy = axis(f[ym, bx], f[by, bx], f[yp, bx], (by > 0) & (by < side - 1))
    ox = axis(f[by, xm], f[by, bx], f[by, xp], (bx > 0) & (bx < side - 1))
    return jnp.stack([oy, ox])


def _refit(box, mask, cell, weight: float):
    """``box`` moved ``weight`` of the way to the bounding box of the ``mask`` cells (unchanged when
    fewer than 4 cells are on); ``cell`` is (h, w) pixels per cell."""
    rows, cols = mask.any(1), mask.any(0)
    h, w = mask.shape
    first = lambda a: jnp.argmax(a)
    last = lambda a: a.shape[0] - 1 - jnp.argmax(a[::-1])
    y0, y1, x0, x1 = first(rows), last(rows) + 1, first(cols), last(cols) + 1
    fit = jnp.stack([box[0] + x0 * cell[1], box[1] + y0 * cell[0], (x1 - x0) * cell[1], (y1 - y0) * cell[0]])
    ok = mask.sum() >= 4
    return jnp.where(ok, (1.0 - weight) * box + weight * fit.astype(jnp.float32), box)


def colour_extent(on, start, shape, margin: int, floor: float = FIT_FLOOR):
    """Extent of the object-coloured cells around a window, from their row and column profiles.

    ``on [Hr, Wr]`` marks the cells of the search region whose colour posterior is above 0.5; the
    window's top-left cell is ``start (y, x)`` and its size ``shape (h, w)`` cells. The cells of the
    window and of a band of ``margin`` cells around it (clamped to the region) are counted per row
    and per column; the object spans the rows (columns) whose count is at least ``floor`` of the
    largest one, so a few stray cells do not stretch it. Returns ``(extent [2], share)``: the
    (rows, columns) spanned, and the contrast: the share of on cells inside the window minus
    the share in the band around it.
    """
    h, w = shape
    hr, wr = on.shape
    ph, pw = min(h + 2 * margin, hr), min(w + 2 * margin, wr)
    y0 = jnp.clip(start[0] - margin, 0, hr - ph)
    x0 = jnp.clip(start[1] - margin, 0, wr - pw)
    patch = jax.lax.dynamic_slice(on, (y0, x0), (ph, pw)).astype(jnp.float32)

    def span(profile):
        keep = profile >= floor * jnp.maximum(profile.max(), 1.0)
        first = jnp.argmax(keep)
        last = keep.shape[0] - 1 - jnp.argmax(keep[::-1])
        return jnp.where(keep.any(), last - first + 1 + FIT_PAD, 0).astype(jnp.float32)

    iy = jnp.arange(ph) - (start[0] - y0)
    ix = jnp.arange(pw) - (start[1] - x0)
    inside = ((iy >= 0) & (iy < h))[:, None] & ((ix >= 0) & (ix < w))[None, :]
    n_in = inside.sum().astype(jnp.float32)
    on_in = (patch * inside).sum()
    share_in = on_in / jnp.maximum(n_in, 1.0)
    share_out = (patch.sum() - on_in) / jnp.maximum(float(ph * pw) - n_in, 1.0)
    return jnp.stack([span(patch.sum(1)), span(patch.sum(0))]), share_in - share_out


def _weighted(score, weight: float):
    """A probe's score map with its weight (a penalty < 1 makes it lose ties and near-ties)."""
    if weight == 1.0:
        return score
    score = score.astype(jnp.float32)
    return jnp.where(score > 0, score * weight, score / weight)


def build(config: TrackerConfig, retina: tuple, outputs=None) -> DRASiWTracker:
    """Build (once per config, retina grid and ``outputs``) the tracker's pure, jit-compiled functions.

    ``outputs``: which of :data:`OPTIONAL_OUTPUTS` the step computes (None: all of them); the
    others are None in its StepOutput. The box, the state and every always-present field are the
    same whatever is asked (tests/test_outputs.py).
    """
    return _build(config, tuple(int(v) for v in retina), as_outputs(outputs))


def clear_built() -> None:
    """Forget the trackers :func:`build` made, so the next build traces again (after changing a
    module-level setting read when a step is traced, e.g. ``jwnn.fusion.ENABLED``)."""
    _build.cache_clear()


@lru_cache(maxsize=32)
def _build(config: TrackerConfig, retina: tuple, outputs: frozenset) -> DRASiWTracker:
    h, w = retina
    R, s = config.radius, config.stride
    filt = config.make_filter()
    B = filt.bits_per_cell
    shape = (h, w) if B == 1 else (h, w, B)
    mapping = make_mapping(shape, config.n, config.seed, config.completion)
    weights = mapping.weights
    probes = probes_for(config)
    strides_used = {p.stride for p in probes} | ({config.scan_stride} if config.recover else set())
    windows = {st: make_window(mapping, R, st) for st in sorted(strides_used)}
    geoms = {st: Geometry((h, w), R * st) for st in windows}
    two_class = config.memory == "two_class"
    colour_planes = next(((a, b) for c, a, b in filt.planes if c == "likelihood"), None)  # the colour likelihood
    policy = POLICIES[config.policy]
    strength = min(config.init_repeats, config.cap)
    dtype = jnp.dtype(config.counter_dtype)
    num, locs = mapping.num_rams, 2**config.n
    score_scale = memory.score_scale(num, memory.score_bound(config.vote, config.eps, config.score_clip))
    side = 2 * R + 1
    factors = jnp.asarray([p.factor for p in probes], jnp.float32)  # [K, 2]
    strides = jnp.asarray([p.stride for p in probes], jnp.float32)  # [K]
    ring_d = max(1, int(round(config.surround * R)))
    box_fit = config.box_fit if colour_planes is not None else 0.0  # it reads the colour likelihood code
    fit_margin = max(1, min(R * s, int(round(0.25 * min(h, w)))))
    grid = jnp.array([h, w], jnp.float32)
    yy, xx = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")

    def binarise(fstate, frame, pos, size, frame_hw, stride=s, first=False):
        geom = geoms[stride]
        cell = size / grid
        region, inside = sample_region(frame, pos, cell, frame_hw, geom.region_shape, geom.margin, config.samples)
        if first:
            fstate = filt.init(region, geom)
        bits, fstate = filt.apply(fstate, region, geom)  # [Hr, Wr, B]
        bits = bits.astype(jnp.uint8) * inside[..., None].astype(jnp.uint8)
        return (bits if B > 1 else bits[..., 0]), fstate, cell

    def centre_window(bits, dy, dx, stride):
        start = ((dy + R) * stride, (dx + R) * stride) + ((0,) if B > 1 else ())
        return jax.lax.dynamic_slice(bits, start, shape)

    def score_table(counters):
        """The two-class scores in fixed point (int32; :func:`memory.fixed_scores`): the maps'
        sums over the RAMs are then exact, the same in every compilation. Computed into its own
        buffer: fused into the maps' gathers, the clip, scale and rounding ran for every read."""
        if two_class:
            return materialize(memory.fixed_scores(
                memory.score_table(counters, config.vote, config.eps, config.score_clip), score_scale))
        return None

    def look(counters, table, bits, stride):
        """One probe's score map ``[side, side]`` and what training needs from it."""
        if two_class:
            addr = ram.address_map(bits, windows[stride], weights)  # [N, side, side]
            return memory.from_fixed(ram.table_map(table, addr), score_scale), addr
        rm = ram.response_map(counters, bits, windows[stride], weights, config.threshold)
        return rm.counts, None

    want = outputs
    seg_cells = config.mask_cells if "mask" in want else 0  # the pixel-colour segmenter makes the mask
    need_mask = ("mask" in want and not seg_cells) or config.box_refit > 0  # the refit: to the cell mask's extent
    need_support = "support" in want or (two_class and need_mask)
    need_mi_norm = "mental" in want or (not two_class and need_mask)
    need_plain = "mi_centre" in want and config.centre != "robust"
    need_robust = "mi_centre_robust" in want or ("mi_centre" in want and config.centre == "robust")
    need_mi = need_mi_norm or need_plain or need_robust
    need_retina = "retina" in want or (not two_class and need_mask)

    def describe(state, score, shift, retina_bits, factor, learned, confidence, votes):
        """The StepOutput of a step; what was not asked for (``outputs``) is None and not computed."""
        cell = state.size / grid
        to_xy = lambda c: jnp.stack([state.pos[1] + c[1] * cell[1], state.pos[0] + c[0] * cell[0]])
        box = jnp.stack([state.pos[1], state.pos[0], state.size[1], state.size[0]])
        best = score.max().astype(jnp.float32) / num
        mi = mi_norm = plain_xy = robust_xy = retina_plane = support = mask = None
        if need_mi:
            mem = state.counters.obj if two_class else state.counters
            mi = mental.as_plane(mental.mental_image(mem, mapping))  # [h, w]
        if need_plain:
            plain_xy = to_xy(mental.centre_of_mass(mi))
        if need_robust:
            robust_xy = to_xy(mental.robust_centre(mi))
        if need_retina:
            retina_plane = mental.as_plane(retina_bits.astype(jnp.float32))
        if need_mi_norm:
            mi_norm = mental.normalise(mi)
        if need_support:
            support = mental.support_image(votes, mapping)  # [h, w]
        if need_mask:
            if two_class:  # the cells whose RAMs vote for the object, and / or whose colour is the target's
                on = support > config.mask_threshold
                if colour_planes is not None and config.mask_source != "support":
                    a, b = colour_planes
                    colour = 2 * retina_bits[..., a:b].astype(jnp.int32).sum(-1) > (b - a)  # posterior > 0.5
                    on = colour if config.mask_source == "colour" else on & colour
            else:  # the retina bits on where the learned shape is (the papers' filters are foreground masks)
                on = (retina_plane > 0) & (mi_norm > config.mask_threshold)
            mask = cell_mask_of(on)
        if config.box_refit > 0:  # the reported box moves towards the extent of the object mask
            box = _refit(box, mask, cell, config.box_refit)
        keep = lambda name, value: value if name in want else None
        return StepOutput(
            box=box,
            centre=box[:2] + box[2:] / 2,
            mi_centre=keep("mi_centre", robust_xy if config.centre == "robust" else plain_xy),
            mi_centre_robust=keep("mi_centre_robust", robust_xy),
            response=best,
            confidence=confidence,
            response_map=keep("response_map", score.astype(jnp.float32) / num),
            mental=keep("mental", mi_norm),
            retina=keep("retina", retina_plane),
            shift=shift,
            scale=factor,
            learned=learned,
            support=keep("support", support),
            mask=None if seg_cells else keep("mask", mask),  # the segmenter's comes in ``masked``
        )

    def window_votes(counters, table, win):
        """``[N]`` each RAM's vote for a window: its score (two-class) or whether it answers (single)."""
        addr = ram.addresses(win, mapping)
        if two_class:
            return memory.from_fixed(ram.table_values(table, addr), score_scale)
        return (ram.table_values(counters, addr) > config.threshold).astype(jnp.float32)

    def trained_windows(by, bx, score):
        """``[1 + K]`` flat map positions of the windows a learned frame trains on: the chosen one
        (the object), then the surroundings: the ring and the distractor peaks."""
        ys, xs = _ring(by, bx, ring_d, side)
        picks = [jnp.stack([by * side + bx]), ys * side + xs]
        if config.distractors:
            far = (jnp.abs(yy - by) > 2) | (jnp.abs(xx - bx) > 2)
            _, idx = jax.lax.top_k(jnp.where(far, score, -jnp.inf).reshape(-1), config.distractors)
            picks.append(idx)
        return jnp.concatenate(picks).astype(jnp.int32)

    def init(frame, box, frame_hw=None):
        frame = jnp.asarray(frame)
        box = jnp.asarray(box, jnp.float32)
        hw = jnp.array(frame.shape[:2], jnp.float32) if frame_hw is None else jnp.asarray(frame_hw, jnp.float32)
        pos, size = jnp.stack([box[1], box[0]]), jnp.stack([box[3], box[2]])
        bits, fstate, _ = binarise(None, frame, pos, size, hw, first=True)
        win = centre_window(bits, 0, 0, s)
        obj = ram.addresses(win, mapping)  # [N]
        if two_class:
            addr = ram.address_map(bits, windows[s], weights)  # [N, side, side]
            rings = [addr[:, ys, xs].T for ys, xs in (_ring(R, R, d, side) for d in sorted({max(1, ring_d // 2), ring_d}))]
            counters = memory.init(obj[None], jnp.concatenate(rings, 0), locs)
            reference = jnp.zeros((), jnp.float32)  # set by the first step (a self-match would be too high)
        else:
            counters = imprint(jnp.zeros((num, locs), dtype), obj, strength)
            reference = jnp.asarray(num, jnp.float32)
        zero2 = jnp.zeros(2, jnp.float32)
        seg = segment.init(frame, pos, size, hw, seg_cells) if seg_cells else ()
        return TrackerState(counters, pos, size, hw, fstate, jnp.zeros((), jnp.int32), zero2, reference.astype(jnp.float32),
                            jnp.zeros((), bool), jnp.zeros((), jnp.int32), seg)

    def output(state):
        counts = jnp.zeros((side, side), jnp.float32 if two_class else jnp.int32)
        out = describe(state, counts, jnp.zeros(2, jnp.int32), jnp.zeros(shape, jnp.uint8),
                       jnp.ones(2, jnp.float32), jnp.ones((), bool), jnp.zeros((), jnp.float32),
                       jnp.zeros((num,), jnp.float32))
        return out._replace(mask=jnp.ones(mask_shape(config, retina), bool)) if seg_cells else out  # the given box

    def masked(new, out, frame):
        """The segmenter's mask over the output box, and its model after this frame."""
        mask, seg = segment.follow(new.seg, frame, out.box, new.frame_hw, seg_cells, config.mask_posterior, out.learned)
        return new._replace(seg=seg), out._replace(mask=mask)

    def follow(state, frame, table):
        start = state.pos + state.velocity
        looks = []
        for p in probes:  # static: one score map per probe, every one a compiled gather
            if p.factor != (1.0, 1.0):
                # the product rounded apart: otherwise XLA contracts it and ``state.size - size_p``
                # into one fused multiply-add in some compilations (the single clip's step) and not
                # in others (16 lanes under vmap), and their positions part by an ulp
                size_p = rounded(state.size * jnp.asarray(p.factor, jnp.float32))
                pos_p = start + (state.size - size_p) / 2
            else:
                size_p, pos_p = state.size, start
            bits, fstate_p, cell = binarise(state.fstate, frame, pos_p, size_p, state.frame_hw, p.stride)
            score, addr = look(state.counters, table, bits, p.stride)
            looks.append((pos_p, size_p, cell, bits, fstate_p, score, addr))
        fstate = looks[0][4]
        if len(probes) == 1:  # the papers' tracker: the first maximum (or the centre-most), exactly as ram
            k = jnp.zeros((), jnp.int32)
            score = looks[0][5]
            dy, dx = ram.best_position(score, config.ties)
            by, bx = dy + R, dx + R
        else:
            maps = jnp.stack([_weighted(lk[5], p.weight) for lk, p in zip(looks, probes)])  # [K, side, side]
            flat = jnp.argmax(maps.reshape(-1))  # ties: the first probe (the plain one), then row-major
            k, rest = flat // (side * side), flat % (side * side)
            by, bx = rest // side, rest % side
            dy, dx = by - R, bx - R
            score = jnp.stack([lk[5] for lk in looks])[k]
        pick = lambda i: looks[0][i] if len(probes) == 1 else jnp.stack([lk[i] for lk in looks])[k]
        pos_k, size_k, cell_k = pick(0), pick(1), pick(2)
        stride_k = strides[k] if len(probes) > 1 else float(s)
        steps = jnp.stack([dy, dx]).astype(jnp.float32)
        if config.subcell:  # a parabola through the peak and its two neighbours, per axis
            steps = steps + _subcell(score, by, bx)
        move = steps * stride_k * cell_k
        factor = factors[k]
        size = state.size
        if len(probes) > 1:
            size = state.size * (1.0 + config.scale_rate * (factor - 1.0))
            size = jnp.clip(size, 4.0, state.frame_hw)
        if box_fit > 0:  # the size moves towards the extent of the object-coloured cells
            a, b = colour_planes
            bits_k = pick(3)
            on = 2 * bits_k[..., a:b].astype(jnp.int32).sum(-1) > (b - a)  # [Hr, Wr] posterior > 0.5
            at = jnp.stack([(dy + R) * s, (dx + R) * s])
            extent, contrast = colour_extent(on, at, (h, w), fit_margin)
            fit = extent * cell_k * size / size_k  # the extent in the new size's units
            fit = jnp.clip(fit, size / FIT_STEP, size * FIT_STEP)
            size = jnp.where(contrast >= FIT_CONTRAST, size + box_fit * (fit - size), size)
            size = jnp.clip(size, 4.0, state.frame_hw)
        new_pos = pos_k + move + (size_k - size) / 2 if len(probes) > 1 or box_fit > 0 else pos_k + move
        limit = jnp.maximum(state.frame_hw - size, 0.0)
        pos = jnp.clip(new_pos, 0.0, limit)
        best = score.reshape(-1)[by * side + bx].astype(jnp.float32)
        ref = jnp.where(state.reference > 0, state.reference, jnp.maximum(best, 1e-6)) if two_class else state.reference
        confidence = best / jnp.maximum(ref, 1e-6)
        learned = confidence >= config.learn_threshold
        if config.recover:  # a lost target is not learned
            learned = learned & (confidence >= config.lost_threshold)
        if len(set(p.stride for p in probes)) == 1:  # the chosen window's bits [h, w(, B)]
            win = centre_window(pick(3), dy, dx, s)
        else:  # probes of several strides: slice each probe's own window, keep the chosen one
            win = jnp.stack([centre_window(lk[3], dy, dx, p.stride) for lk, p in zip(looks, probes)])[k]
        if two_class:  # the trained windows' addresses, read from the chosen probe's address map
            at = trained_windows(by, bx, score)
            picked = [lk[6].reshape(num, -1)[:, at].T for lk in looks]  # [1 + K, N] of each probe
            picked = picked[0] if len(probes) == 1 else jnp.stack(picked)[k]  # not the stacked maps (MBs)
            trained = memory.update(state.counters, picked[:1], picked[1:], config.rate, config.surround_rate)
            counters = jax.tree.map(lambda a, b: jnp.where(learned, a, b), trained, state.counters)
        else:
            trained = policy(state.counters, ram.addresses(win, mapping), config.cap, strength)
            gated = config.learn_threshold > 0 or config.recover  # otherwise every frame learns (the papers')
            counters = jnp.where(learned, trained, state.counters) if gated else trained
        velocity = state.velocity
        if config.velocity > 0:
            velocity = config.velocity * (pos - state.pos) + (1.0 - config.velocity) * state.velocity
        reference = jnp.where(learned, 0.9 * ref + 0.1 * best, ref) if two_class else state.reference
        lost = state.lost
        if config.recover:  # below lost_threshold: the box keeps its size, the next frames also scan
            lost = confidence < config.lost_threshold
            size = jnp.where(lost, state.size, size)
            pos = jnp.clip(jnp.where(lost, pos_k + move + (size_k - size) / 2, pos), 0.0,
                           jnp.maximum(state.frame_hw - size, 0.0)) if len(probes) > 1 else pos
        new = TrackerState(counters, pos, size, state.frame_hw, fstate, state.t + 1, velocity, reference,
                           lost, jnp.zeros((), jnp.int32), state.seg)
        conf_out = confidence if two_class else _confidence(score)
        votes = window_votes(state.counters, table, win)
        return new, describe(new, score, jnp.stack([dy, dx]).astype(jnp.int32), win, factor, learned, conf_out, votes)

    def scan(state, frame, usual_best, table):
        """A lost target: ``scan_tiles`` more regions of the frame in turn, besides the usual search
        (whose best score is ``usual_best``). Returns ``found`` (a tile window scores ``reacquire``
        times the reference and beats the usual search) and what re-acquiring there needs."""
        c = config.scan_stride
        cell = state.size / grid
        spacing = (2 * R * c + 1) * cell  # [2] px covered by one tile's window positions
        tiles_yx = jnp.maximum(jnp.ceil(state.frame_hw / spacing), 1.0).astype(jnp.int32)  # [2]
        total = tiles_yx[0] * tiles_yx[1]

        def tile(i):  # the i-th tile of the lattice: its box, its region's bits, its score map
            centre = (jnp.stack([i // tiles_yx[1], i % tiles_yx[1]]).astype(jnp.float32) + 0.5) \
                * state.frame_hw / tiles_yx.astype(jnp.float32)
            pos_k = centre - state.size / 2
            bits, _, _ = binarise(state.fstate, frame, pos_k, state.size, state.frame_hw, c)
            score, _ = look(state.counters, table, bits, c)
            return pos_k, bits, score.astype(jnp.float32)

        # this frame's tiles, one look vmapped over them: [tiles, 2], [tiles, Hr, Wr(, B)], [tiles, side, side]
        poses, tile_bits, maps = jax.vmap(tile)((state.lost_frames * config.scan_tiles
                                                 + jnp.arange(config.scan_tiles, dtype=jnp.int32)) % total)
        flat = jnp.argmax(maps.reshape(-1))
        k, rest = flat // (side * side), flat % (side * side)
        by, bx = rest // side, rest % side
        dy, dx = by - R, bx - R
        best = maps.reshape(-1)[flat]
        found = (best >= config.reacquire * state.reference) & (best > usual_best)
        pos_k = poses[k]
        limit = jnp.maximum(state.frame_hw - state.size, 0.0)
        jump = jnp.clip(pos_k + jnp.stack([dy, dx]).astype(jnp.float32) * c * cell, 0.0, limit)
        win = centre_window(tile_bits[k], dy, dx, c)
        return found, jump, maps[k], jnp.stack([dy, dx]).astype(jnp.int32), win, best

    def not_lost(state, frame, usual_best, table):
        """What :func:`scan` returns, for a frame that does not scan (nothing found)."""
        score = jnp.zeros((side, side), jnp.float32)
        return (jnp.zeros((), bool), state.pos, score, jnp.zeros(2, jnp.int32), jnp.zeros(shape, jnp.uint8),
                jnp.zeros((), jnp.float32))

    def step(state, frame, scanning=True):
        """One frame; ``scanning=False`` (static) leaves the lost-target scan out, which is what
        :func:`step` does anyway for a state that is not lost."""
        table = score_table(state.counters)  # [N, 2**n] (two-class; None for the single memory), once a step
        tracked, out = follow(state, frame, table)
        if not config.recover:
            return masked(tracked, out, frame) if seg_cells else (tracked, out)
        tracked = tracked._replace(lost_frames=jnp.where(state.lost & tracked.lost, state.lost_frames + 1, 0))
        # the tiles only while lost; the branches exchange small arrays only (a cond over the whole
        # state and output cost a millisecond a frame); under vmap both would run (batch_step)
        if scanning:
            found, jump, score, shift, win, best = jax.lax.cond(state.lost, scan, not_lost, state, frame,
                                                                out.response * num, table)
        else:
            found, jump, score, shift, win, best = not_lost(state, frame, out.response * num, table)
        jumped = tracked._replace(pos=jump, velocity=jnp.zeros(2, jnp.float32), lost=jnp.zeros((), bool),
                                  lost_frames=jnp.zeros((), jnp.int32), size=state.size)
        new = jax.tree.map(lambda x, y: jnp.where(found, x, y), jumped, tracked)
        at_jump = lambda: describe(jumped, score, shift, win, jnp.ones(2, jnp.float32), jnp.zeros((), bool),
                                   best / jnp.maximum(state.reference, 1e-6),
                                   window_votes(state.counters, table, win))
        out = jax.lax.cond(found, at_jump, lambda: out)
        return masked(new, out, frame) if seg_cells else (new, out)

    def batch_step(states, frames):
        """``step`` over a leading clip axis. Under ``vmap`` a ``cond`` on each clip's lost flag
        becomes a select that scans the frame for every clip every frame; here the scan runs (for
        every clip) only on frames where some clip is lost, and a clip that is not lost takes the
        not-lost branch either way, so the result is ``vmap(step)``'s."""
        if not config.recover:
            return jax.vmap(step)(states, frames)
        return jax.lax.cond(jnp.any(states.lost), jax.vmap(step), jax.vmap(lambda a, b: step(a, b, False)),
                            states, frames)

    return DRASiWTracker(config, (h, w), jax.jit(init), jax.jit(step), jax.jit(output), filt.jittable, outputs,
                         batch_step, seg_cells)


def make_tracker(config: TrackerConfig, box, outputs=None) -> DRASiWTracker:
    """The built tracker for a first box (its retina grid follows from ``config.max_cells``);
    ``outputs`` as in :func:`build`."""
    box = as_box(box)
    return build(config, config.retina_for(box[2:]), outputs)


def start(config: TrackerConfig, frame, box, outputs=None):
    """Validate the first frame and box, build the tracker and return ``(tracker, state)``."""
    frame = check_frame(frame)
    box = as_box(box)
    check_box_in_frame(box, frame.shape)
    trk = make_tracker(config, box, outputs)
    return trk, trk.init(frame, box)
