"""The static plan of a tracker: what its config, retina grid and asked-for outputs fix before any frame.

:func:`make_plan` builds a :class:`Plan` once per (config, retina, outputs); the stages of
:mod:`jwnn.track.stages` are pure functions of it and of traced values (the state, the frame). The
plan is closed over when they are compiled, never traced. Also here: the probes of a config
(:func:`probes_for`), and what the plan does with a region of a frame: binarise it
(:func:`binarise`), score the windows over it (:func:`look`, with :func:`score_table`), slice a
window (:func:`centre_window`) and read the RAMs' votes for one (:func:`window_votes`).
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jwnn import ram
from jwnn.encode.base import Geometry
from jwnn.fusion import materialize
from jwnn.mapping import make_mapping, make_window
from jwnn.track import memory
from jwnn.track.config import TrackerConfig
from jwnn.track.parts import Mask, Recovery, Search, Single, TwoClass
from jwnn.track.policies import POLICIES
from jwnn.track.sampling import sample_region

__all__ = ["Probe", "probes_for", "Plan", "make_plan", "binarise", "centre_window", "score_table", "look",
           "window_votes"]


class Probe(NamedTuple):
    """One look at the search region: box size factor ``(sy, sx)``, window stride, score factor."""

    factor: tuple  # (sy, sx) box size factor
    stride: int  # window stride in retina cells
    weight: float  # positive scores are multiplied by it, negative ones divided (1 for the plain probe)


def probes_for(config: TrackerConfig) -> tuple:
    """The static list of probes of a config; probe 0 is always the plain one (factor 1, stride s)."""
    search = config.search
    s = search.stride
    out = [Probe((1.0, 1.0), s, 1.0)]
    sizes = [float(f) for f in search.scales if float(f) != 1.0]
    out += [Probe((f, f), s, search.scale_penalty) for f in sizes]
    if search.aspect > 0:
        q = 1.0 + search.aspect
        out += [Probe((q, 1.0 / q), s, search.scale_penalty), Probe((1.0 / q, q), s, search.scale_penalty)]
    if search.coarse:
        out.append(Probe((1.0, 1.0), search.coarse, 1.0 / search.coarse_margin))
    return tuple(out)


class Plan(NamedTuple):
    """What a config, a retina grid and the asked-for outputs fix (static: closed over, not traced)."""

    config: TrackerConfig
    search: Search  # the config's parts the stages read
    memory: TwoClass | Single
    recovery: Recovery | None  # None: no tile search for a lost target
    mask: Mask
    retina: tuple  # (h, w) cells
    outputs: frozenset  # the optional StepOutput fields the step computes
    filt: Any  # the binarisation filter (jwnn.encode)
    bits: int  # B, bits per cell of the filter
    shape: tuple  # a window's bits: (h, w), or (h, w, B) with B > 1
    mapping: Any  # the n-tuple mapping (jwnn.mapping.Mapping)
    probes: tuple  # the Probes (probes_for), probe 0 the plain one
    windows: dict  # window stride -> the windows' cell indices (jwnn.mapping.make_window)
    geoms: dict  # window stride -> the search region's Geometry
    two_class: bool  # the memory is a TwoClass
    colour_planes: Any  # (a, b): the filter's colour-likelihood planes, or None
    policy: Callable | None  # the single memory's training policy (jwnn.track.policies); None: two-class
    strength: int  # the single memory's first-frame imprint (init_repeats, capped); 0: two-class
    dtype: Any  # the single memory's counter dtype; None: two-class
    num: int  # N, RAMs of the mapping
    locs: int  # 2**n, addresses of a RAM
    score_scale: float  # the two-class scores' fixed-point scale (1 for the single memory)
    side: int  # 2R + 1 window positions a side
    factors: jax.Array  # [K, 2] float32 the probes' size factors
    strides: jax.Array  # [K] float32 the probes' window strides
    ring_d: int  # displacement of the surroundings' ring of windows (two-class; 0 for the single memory)
    box_fit: float  # share the size moves to the colour extent (0 without a colour-likelihood code)
    fit_margin: int  # cells of band around the window that box_fit counts
    grid: jax.Array  # [2] float32 (h, w)
    yy: np.ndarray  # [side, side] row of each map position
    xx: np.ndarray  # [side, side] column of each map position
    seg_cells: int  # the segmenter's grid when the step makes its mask (0: no segmenter)
    need_mask: bool  # the retina-cell mask is computed (asked for, or box_refit reads it)
    need_support: bool
    need_mi_norm: bool
    need_plain: bool
    need_robust: bool
    need_mi: bool
    need_retina: bool


def make_plan(config: TrackerConfig, retina: tuple, outputs: frozenset) -> Plan:
    """The :class:`Plan` of ``config`` on a retina of ``retina (h, w)`` cells computing ``outputs``."""
    h, w = retina
    search, mem, recovery, mask = config.search, config.memory, config.recovery, config.mask
    R, s = search.radius, search.stride
    filt = config.make_filter()
    B = filt.bits_per_cell
    shape = (h, w) if B == 1 else (h, w, B)
    mapping = make_mapping(shape, config.retina.n, config.retina.seed, config.retina.completion)
    probes = probes_for(config)
    strides_used = {p.stride for p in probes} | ({recovery.scan_stride} if recovery is not None else set())
    windows = {st: make_window(mapping, R, st) for st in sorted(strides_used)}
    two_class = isinstance(mem, TwoClass)
    colour_planes = next(((a, b) for c, a, b in filt.planes if c == "likelihood"), None)  # the colour likelihood
    num = mapping.num_rams
    side = 2 * R + 1
    yy, xx = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    want = outputs
    seg_cells = mask.cells if "mask" in want else 0  # the pixel-colour segmenter makes the mask
    need_mask = ("mask" in want and not seg_cells) or mask.box_refit > 0  # the refit: to the cell mask's extent
    centre = config.retina.centre
    need_plain = "mi_centre" in want and centre != "robust"
    need_robust = "mi_centre_robust" in want or ("mi_centre" in want and centre == "robust")
    need_mi_norm = "mental" in want or (not two_class and need_mask)
    return Plan(
        config, search, mem, recovery, mask, (h, w), outputs, filt, B, shape, mapping, probes, windows,
        geoms={st: Geometry((h, w), R * st) for st in windows},
        two_class=two_class, colour_planes=colour_planes, policy=None if two_class else POLICIES[mem.policy],
        strength=0 if two_class else min(mem.init_repeats, mem.cap),
        dtype=None if two_class else jnp.dtype(mem.counter_dtype), num=num, locs=2**config.retina.n,
        score_scale=memory.score_scale(num, memory.score_bound(mem.vote, mem.eps, mem.score_clip)) if two_class
        else 1.0,
        side=side,
        factors=jnp.asarray([p.factor for p in probes], jnp.float32),  # [K, 2]
        strides=jnp.asarray([p.stride for p in probes], jnp.float32),  # [K]
        ring_d=max(1, int(round(mem.surround * R))) if two_class else 0,
        box_fit=search.box_fit if colour_planes is not None else 0.0,  # it reads the colour likelihood code
        fit_margin=max(1, min(R * s, int(round(0.25 * min(h, w))))),
        grid=jnp.array([h, w], jnp.float32), yy=yy, xx=xx, seg_cells=seg_cells, need_mask=need_mask,
        need_support="support" in want or (two_class and need_mask), need_mi_norm=need_mi_norm,
        need_plain=need_plain, need_robust=need_robust, need_mi=need_mi_norm or need_plain or need_robust,
        need_retina="retina" in want or (not two_class and need_mask),
    )


def binarise(plan: Plan, fstate, frame, pos, size, frame_hw, stride: int | None = None, first: bool = False):
    """The search region of the box ``pos (y, x), size (h, w)`` at window ``stride`` (default the
    config's), resampled to cells and binarised: ``(bits [Hr, Wr(, B)] uint8, filter state, cell [2])``.
    ``first``: the filter's state is made from this region (the first frame; ``fstate`` unused)."""
    geom = plan.geoms[plan.search.stride if stride is None else stride]
    cell = size / plan.grid
    region, inside = sample_region(frame, pos, cell, frame_hw, geom.region_shape, geom.margin,
                                   plan.config.retina.samples)
    if first:
        fstate = plan.filt.init(region, geom)
    bits, fstate = plan.filt.apply(fstate, region, geom)  # [Hr, Wr, B]
    bits = bits.astype(jnp.uint8) * inside[..., None].astype(jnp.uint8)
    return (bits if plan.bits > 1 else bits[..., 0]), fstate, cell


def centre_window(plan: Plan, bits, dy, dx, stride: int):
    """The window ``[h, w(, B)]`` of ``bits`` at displacement ``(dy, dx)`` window steps of ``stride``."""
    R = plan.search.radius
    start = ((dy + R) * stride, (dx + R) * stride) + ((0,) if plan.bits > 1 else ())
    return jax.lax.dynamic_slice(bits, start, plan.shape)


def score_table(plan: Plan, counters):
    """The two-class scores in fixed point (int32; :func:`memory.fixed_scores`): the maps'
    sums over the RAMs are then exact, the same in every compilation. Computed into its own
    buffer: fused into the maps' gathers, the clip, scale and rounding ran for every read.
    None for the single memory."""
    if plan.two_class:
        mem = plan.memory
        return materialize(memory.fixed_scores(
            memory.score_table(counters, mem.vote, mem.eps, mem.score_clip), plan.score_scale))
    return None


def look(plan: Plan, counters, table, bits, stride: int):
    """One probe's score map ``[side, side]`` over ``bits`` and what training needs from it: the
    windows' addresses ``[N, side, side]`` (two-class) or None (single memory)."""
    if plan.two_class:
        addr = ram.address_map(bits, plan.windows[stride], plan.mapping.weights)  # [N, side, side]
        return memory.from_fixed(ram.table_map(table, addr), plan.score_scale), addr
    rm = ram.response_map(counters, bits, plan.windows[stride], plan.mapping.weights, plan.memory.threshold)
    return rm.counts, None


def window_votes(plan: Plan, counters, table, win):
    """``[N]`` each RAM's vote for a window: its score (two-class) or whether it answers (single)."""
    addr = ram.addresses(win, plan.mapping)
    if plan.two_class:
        return memory.from_fixed(ram.table_values(table, addr), plan.score_scale)
    return (ram.table_values(counters, addr) > plan.memory.threshold).astype(jnp.float32)
