"""The DRASiW tracker as pure functions: ``init(frame, box) -> state``, ``step(state, frame) -> (state, output)``.

Per frame (DESIGN.md, data flow): resample the search region around the last box to retina cells,
binarise it, evaluate the whole (2R+1)^2 response map in one gather/sum, move the box to the best
window, train/forget the memory on that window, and project the memory back into a mental image
whose centre of mass is the tracked point.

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
from jwnn.encode.base import Geometry
from jwnn.interface import as_box, check_box_in_frame, check_frame
from jwnn.mapping import make_mapping, make_window
from jwnn.track.config import TrackerConfig
from jwnn.track.policies import POLICIES, imprint


class TrackerState(NamedTuple):
    counters: jax.Array  # [N, 2**n] the shared memory of the 441 discriminators
    pos: jax.Array  # [2] float32 (y, x) top-left of the box in frame pixels
    size: jax.Array  # [2] float32 (h, w) box size in pixels (fixed: the retina is the first box)
    frame_hw: jax.Array  # [2] float32 (H, W) of the real frame (frames may be zero-padded in batches)
    fstate: Any  # the binarisation filter's state
    t: jax.Array  # () int32 frame index


class StepOutput(NamedTuple):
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


class DRASiWTracker(NamedTuple):
    """A built tracker: pure ``init`` / ``step`` (jit-compiled) plus its static pieces."""

    config: TrackerConfig
    retina: tuple  # (h, w) cells
    init: Callable  # init(frame, box) -> TrackerState
    step: Callable  # step(state, frame) -> (TrackerState, StepOutput)
    output: Callable  # output(state) -> StepOutput of the current memory (frame 0)
    jittable: bool  # False when the filter runs on the host (GrabCut, via pure_callback)


def sample_region(frame, pos, cell, frame_hw, region_cells, margin, samples):
    """Resample the search region around ``pos`` to cells: ``[Hr, Wr, 3]`` float32 and ``[Hr, Wr]`` inside-mask.

    Cell ``(u, v)`` covers frame pixels ``pos + ((u, v) - margin) * cell`` to one cell further; its
    value is the mean of ``samples x samples`` nearest-pixel reads. Cells whose centre is outside
    the real frame are marked outside (their bits are forced to 0: padding).
    """
    hr, wr = region_cells
    s = samples
    sub = (jnp.arange(s, dtype=jnp.float32) + 0.5) / s  # [s]

    def axis(n, start, c, limit, size):
        u = jnp.arange(n, dtype=jnp.float32)
        coord = start + ((u[:, None] - margin) + sub[None, :]) * c  # [n, s]
        idx = jnp.clip(jnp.floor(coord), 0, size - 1).astype(jnp.int32).reshape(-1)
        centre = start + (u - margin + 0.5) * c  # [n]
        return idx, (centre >= 0) & (centre < limit)

    iy, in_y = axis(hr, pos[0], cell[0], frame_hw[0], frame.shape[0])
    ix, in_x = axis(wr, pos[1], cell[1], frame_hw[1], frame.shape[1])
    rows = jnp.take(frame, iy, axis=0, mode="clip")  # [hr*s, W, 3] whole rows: memcpy-like
    pix = jnp.take(rows, ix, axis=1, mode="clip").astype(jnp.float32)  # [hr*s, wr*s, 3]
    region = pix.reshape(hr, s, wr, s, 3).mean(axis=(1, 3))
    return region, in_y[:, None] & in_x[None, :]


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


@lru_cache(maxsize=32)
def build(config: TrackerConfig, retina: tuple) -> DRASiWTracker:
    """Build (once per config and retina grid) the tracker's pure, jit-compiled functions."""
    h, w = retina
    R, s = config.radius, config.stride
    margin = R * s
    geom = Geometry((h, w), margin)
    filt = config.make_filter()
    B = filt.bits_per_cell
    shape = (h, w) if B == 1 else (h, w, B)
    mapping = make_mapping(shape, config.n, config.seed, config.completion)
    window = make_window(mapping, R, s)
    weights = mapping.weights
    policy = POLICIES[config.policy]
    strength = min(config.init_repeats, config.cap)
    dtype = jnp.dtype(config.counter_dtype)
    region_cells = geom.region_shape

    def binarise(fstate, frame, pos, size, frame_hw, first=False):
        cell = size / jnp.array([h, w], jnp.float32)
        region, inside = sample_region(frame, pos, cell, frame_hw, region_cells, margin, config.samples)
        if first:
            fstate = filt.init(region, geom)
        bits, fstate = filt.apply(fstate, region, geom)  # [Hr, Wr, B]
        bits = bits.astype(jnp.uint8) * inside[..., None].astype(jnp.uint8)
        return (bits if B > 1 else bits[..., 0]), fstate, cell

    def describe(state, counts, shift, retina_bits):
        cell = state.size / jnp.array([h, w], jnp.float32)
        mi = mental.as_plane(mental.mental_image(state.counters, mapping))  # [h, w]
        c_plain = mental.centre_of_mass(mi)
        c_rob = mental.robust_centre(mi)
        to_xy = lambda c: jnp.stack([state.pos[1] + c[1] * cell[1], state.pos[0] + c[0] * cell[0]])
        box = jnp.stack([state.pos[1], state.pos[0], state.size[1], state.size[0]])
        num = mapping.num_rams
        best = counts.max().astype(jnp.float32) / num
        plain_xy, robust_xy = to_xy(c_plain), to_xy(c_rob)
        return StepOutput(
            box=box,
            centre=box[:2] + box[2:] / 2,
            mi_centre=robust_xy if config.centre == "robust" else plain_xy,
            mi_centre_robust=robust_xy,
            response=best,
            confidence=_confidence(counts),
            response_map=counts.astype(jnp.float32) / num,
            mental=mental.normalise(mi),
            retina=mental.as_plane(retina_bits.astype(jnp.float32)),
            shift=shift,
        )

    def centre_window(bits, dy, dx):
        start = ((dy + R) * s, (dx + R) * s) + ((0,) if B > 1 else ())
        return jax.lax.dynamic_slice(bits, start, shape)

    def init(frame, box, frame_hw=None):
        frame = jnp.asarray(frame)
        box = jnp.asarray(box, jnp.float32)
        hw = jnp.array(frame.shape[:2], jnp.float32) if frame_hw is None else jnp.asarray(frame_hw, jnp.float32)
        pos, size = jnp.stack([box[1], box[0]]), jnp.stack([box[3], box[2]])
        bits, fstate, _ = binarise(None, frame, pos, size, hw, first=True)
        win = centre_window(bits, 0, 0)
        counters = imprint(jnp.zeros((mapping.num_rams, 2**config.n), dtype), ram.addresses(win, mapping), strength)
        return TrackerState(counters, pos, size, hw, fstate, jnp.zeros((), jnp.int32))

    def output(state):
        side = 2 * R + 1
        counts = jnp.zeros((side, side), jnp.int32)
        return describe(state, counts, jnp.zeros(2, jnp.int32), jnp.zeros(shape, jnp.uint8))

    def step(state, frame):
        bits, fstate, cell = binarise(state.fstate, frame, state.pos, state.size, state.frame_hw)
        rm = ram.response_map(state.counters, bits, window, weights, config.threshold)
        dy, dx = ram.best_position(rm.counts, config.ties)
        move = jnp.stack([dy, dx]).astype(jnp.float32) * s * cell
        limit = jnp.maximum(state.frame_hw - state.size, 0.0)
        pos = jnp.clip(state.pos + move, 0.0, limit)
        win = centre_window(bits, dy, dx)
        counters = policy(state.counters, ram.addresses(win, mapping), config.cap, strength)
        new = TrackerState(counters, pos, state.size, state.frame_hw, fstate, state.t + 1)
        return new, describe(new, rm.counts, jnp.stack([dy, dx]).astype(jnp.int32), win)

    return DRASiWTracker(config, (h, w), jax.jit(init), jax.jit(step), jax.jit(output), filt.jittable)


def make_tracker(config: TrackerConfig, box) -> DRASiWTracker:
    """The built tracker for a first box (its retina grid follows from ``config.max_cells``)."""
    box = as_box(box)
    return build(config, config.retina_for(box[2:]))


def start(config: TrackerConfig, frame, box):
    """Validate the first frame and box, build the tracker and return ``(tracker, state)``."""
    frame = check_frame(frame)
    box = as_box(box)
    check_box_in_frame(box, frame.shape)
    trk = make_tracker(config, box)
    return trk, trk.init(frame, box)
