"""The named records a tracker step passes: its state, its output, and what each stage hands the next.

:class:`TrackerState` and :class:`StepOutput` are the step's carry and report
(:mod:`jwnn.track.tracker`); :class:`Look`, :class:`Choice`, :class:`Moved`, :class:`Learned`,
:class:`Seen` and :class:`Found` are what the stages of :mod:`jwnn.track.stages` return (search,
choose, move, learn, report, recover), fields by name instead of positions in a tuple.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax

from jwnn.track.config import TrackerConfig

__all__ = ["TrackerState", "StepOutput", "OPTIONAL_OUTPUTS", "ALL_OUTPUTS", "BOX_ONLY", "EVAL_OUTPUTS", "as_outputs",
           "mask_shape", "Look", "Choice", "Moved", "Learned", "Seen", "Found"]


class TrackerState(NamedTuple):
    counters: Any  # [N, 2**n] the shared memory of the 441 discriminators (memory="single"), or a
    #                jwnn.track.memory.Counters of two float32 [N, 2**n] memories (memory="two_class")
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
    cells = config.mask.cells
    return (cells, cells) if cells else tuple(retina)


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


class Look(NamedTuple):
    """One probe's look at the search region (:func:`jwnn.track.stages.search`)."""

    pos: jax.Array  # [2] float32 (y, x) top-left of the probe's box before the move
    size: jax.Array  # [2] float32 (h, w) the probe's box size
    cell: jax.Array  # [2] float32 (h, w) pixels per retina cell of the probe
    bits: jax.Array  # [Hr, Wr(, B)] uint8 binarised search region
    fstate: Any  # the filter's state after binarising it
    score: jax.Array  # [side, side] score map (int32 RAM counts, or float32 two-class scores)
    addr: Any  # [N, side, side] the windows' RAM addresses (two-class memory; None for the single one)


class Choice(NamedTuple):
    """The chosen probe and window (:func:`jwnn.track.stages.choose`)."""

    k: jax.Array  # () int32 index of the chosen probe
    by: jax.Array  # () row of the peak in the score map
    bx: jax.Array  # () column of the peak
    dy: jax.Array  # () displacement in window steps (by - R)
    dx: jax.Array  # () (bx - R)
    score: jax.Array  # [side, side] the chosen probe's score map (unweighted)
    pos: jax.Array  # [2] the chosen probe's Look.pos
    size: jax.Array  # [2] its Look.size
    cell: jax.Array  # [2] its Look.cell
    stride: Any  # () float32 its window stride in cells (a Python float with one probe)


class Moved(NamedTuple):
    """Where the box goes (:func:`jwnn.track.stages.move`)."""

    pos: jax.Array  # [2] float32 (y, x) new top-left, clamped to the frame
    size: jax.Array  # [2] float32 (h, w) new size
    offset: jax.Array  # [2] float32 (dy, dx) the move of the window in pixels (sub-cell peak included)
    factor: jax.Array  # [2] float32 (sy, sx) size factor of the chosen probe


class Learned(NamedTuple):
    """The memory after a frame and how sure the step was (:func:`jwnn.track.stages.learn`)."""

    counters: Any  # the memory after this frame (trained, or kept when not learned)
    ref: jax.Array  # () float32 the reference this frame was judged against
    best: jax.Array  # () float32 the best score
    confidence: jax.Array  # () float32 best / ref
    learned: jax.Array  # () bool whether the memory learned
    window: jax.Array  # [h, w(, B)] uint8 the chosen window's bits


class Seen(NamedTuple):
    """What a frame's report is made of (:func:`jwnn.track.stages.report`)."""

    score: jax.Array  # [side, side] the chosen score map
    shift: jax.Array  # [2] int32 (dy, dx) in window steps
    window: jax.Array  # [h, w(, B)] uint8 the chosen window's bits
    factor: jax.Array  # [2] float32 the chosen probe's size factor
    learned: jax.Array  # () bool
    confidence: jax.Array  # () float32 the reported confidence
    votes: jax.Array  # [N] float32 each RAM's vote for the chosen window


class Found(NamedTuple):
    """What the lost-target tile scan found (:func:`jwnn.track.stages.recover`)."""

    found: jax.Array  # () bool a tile window re-acquires the target
    pos: jax.Array  # [2] float32 (y, x) top-left of the box at that window, clamped to the frame
    score: jax.Array  # [side, side] float32 the score map of the best tile
    shift: jax.Array  # [2] int32 (dy, dx) of the best window in that tile, in window steps
    window: jax.Array  # [h, w(, B)] uint8 its bits
    best: jax.Array  # () float32 its score
