"""A step's report: the :class:`~jwnn.track.records.StepOutput` of the state after a frame and of what
the frame's search saw (:class:`~jwnn.track.records.Seen`). What the plan's outputs do not ask for is
None and not computed."""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jwnn import mental
from jwnn.interface import yx_to_box
from jwnn.track.boxfit import refit
from jwnn.track.mask import cell_mask_of
from jwnn.track.plan import Plan
from jwnn.track.records import Seen, StepOutput, TrackerState

__all__ = ["Images", "images", "cell_mask", "report"]


class Images(NamedTuple):
    """The images and centres a report may hold (None where not needed)."""

    mi_norm: jax.Array | None  # [h, w] max-normalised mental image
    plain_xy: jax.Array | None  # [2] (x, y) centre of mass of the mental image, frame pixels
    robust_xy: jax.Array | None  # [2] (x, y) its Tukey biweight centre
    retina: jax.Array | None  # [h, w] the chosen window's bits summed over planes
    support: jax.Array | None  # [h, w] the RAMs' mean vote per cell


def images(plan: Plan, state: TrackerState, seen: Seen, cell) -> Images:
    """The mental image of ``state``'s (object) memory, its centres in frame pixels, the retina plane
    of the chosen window and the support image of the votes, as far as the plan needs them;
    ``cell`` is (h, w) pixels per cell."""
    to_xy = lambda c: jnp.stack([state.pos[1] + c[1] * cell[1], state.pos[0] + c[0] * cell[0]])
    mi = mi_norm = plain_xy = robust_xy = retina_plane = support = None
    if plan.need_mi:
        mem = state.counters.obj if plan.two_class else state.counters
        mi = mental.as_plane(mental.mental_image(mem, plan.mapping))  # [h, w]
    if plan.need_plain:
        plain_xy = to_xy(mental.centre_of_mass(mi))
    if plan.need_robust:
        robust_xy = to_xy(mental.robust_centre(mi))
    if plan.need_retina:
        retina_plane = mental.as_plane(seen.window.astype(jnp.float32))
    if plan.need_mi_norm:
        mi_norm = mental.normalise(mi)
    if plan.need_support:
        support = mental.support_image(seen.votes, plan.mapping)  # [h, w]
    return Images(mi_norm, plain_xy, robust_xy, retina_plane, support)


def cell_mask(plan: Plan, window, img: Images):
    """``[h, w]`` bool object mask on the retina cells: with the two-class memory the cells whose RAMs
    vote for the object (``support``) and / or whose colour is the target's (``mask_source``); with
    the single one the retina bits on where the learned shape is (the papers' filters are foreground
    masks); cleaned by :func:`jwnn.track.mask.cell_mask_of`."""
    mask = plan.mask
    if plan.two_class:
        on = img.support > mask.threshold
        if plan.colour_planes is not None and mask.source != "support":
            a, b = plan.colour_planes
            colour = 2 * window[..., a:b].astype(jnp.int32).sum(-1) > (b - a)  # posterior > 0.5
            on = colour if mask.source == "colour" else on & colour
    else:
        on = (img.retina > 0) & (img.mi_norm > mask.threshold)
    return cell_mask_of(on)


def report(plan: Plan, state: TrackerState, seen: Seen) -> StepOutput:
    """The StepOutput of ``state`` (the state after the frame) and ``seen``; what was not asked for
    (the plan's outputs) is None and not computed. With ``box_refit`` the box moves towards the
    extent of the cell mask."""
    want = plan.outputs
    cell = state.size / plan.grid
    box = yx_to_box(state.pos, state.size)
    best = seen.score.max().astype(jnp.float32) / plan.num
    img = images(plan, state, seen, cell)
    mask = cell_mask(plan, seen.window, img) if plan.need_mask else None
    if plan.mask.box_refit > 0:  # the reported box moves towards the extent of the object mask
        box = refit(box, mask, cell, plan.mask.box_refit)
    keep = lambda name, value: value if name in want else None
    return StepOutput(
        box=box,
        centre=box[:2] + box[2:] / 2,
        mi_centre=keep("mi_centre", img.robust_xy if plan.config.retina.centre == "robust" else img.plain_xy),
        mi_centre_robust=keep("mi_centre_robust", img.robust_xy),
        response=best,
        confidence=seen.confidence,
        response_map=keep("response_map", seen.score.astype(jnp.float32) / plan.num),
        mental=keep("mental", img.mi_norm),
        retina=keep("retina", img.retina),
        shift=seen.shift,
        scale=seen.factor,
        learned=seen.learned,
        support=keep("support", img.support),
        mask=None if plan.seg_cells else keep("mask", mask),  # the segmenter's comes in stages.segmented
    )
