"""The tracker's step as named stages: pure functions of the static :class:`~jwnn.track.plan.Plan` and
of traced values, each returning a named record (:mod:`jwnn.track.records`).

One frame (:func:`step`)::

    table  = score_table(plan, state.counters)          the two-class scores, once a step
    looks  = search(plan, state, frame, table)          a Look per probe: region, bits, score map
    choice = choose(plan, looks)                        the best probe and window
    moved  = move(plan, state, looks, choice)           sub-cell peak, scale, box fit, clamp
    learnt = learn(plan, state, looks, choice)          confidence, the memory trained (or kept)
    state' = advance(plan, state, ..., moved, learnt)   velocity, reference, lost
    out    = report(plan, state', Seen(...))            the StepOutput
    found  = recover(plan, state, frame, ...)           a lost target: the tile search (recover on)
    state', out = reacquire(...)                        ... and the jump to what it found
    state', out = segmented(plan, state', out, frame)   the segmenter's mask (mask_cells > 0)

:func:`init` makes the first state, :func:`output` the report of a state's memory (frame 0) and
:func:`batch_step` runs :func:`step` over a leading clip axis. The report is :mod:`jwnn.track.report`'s,
the tile search and the jump :mod:`jwnn.track.recover`'s.
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from jwnn import ram
from jwnn.fusion import rounded
from jwnn.interface import box_to_yx
from jwnn.track import memory, segment
from jwnn.track.boxfit import colour_extent
from jwnn.track.peaks import confidence_of, ring, subcell, weighted
from jwnn.track.plan import Plan, binarise, centre_window, look, score_table, window_votes
from jwnn.track.policies import imprint
from jwnn.track.records import Choice, Learned, Look, Moved, Seen, TrackerState, mask_shape
from jwnn.track.recover import reacquire, recover
from jwnn.track.report import report

__all__ = ["search", "choose", "move", "learn", "advance", "usual_step", "segmented", "step", "batch_step", "init",
           "output"]


def search(plan: Plan, state: TrackerState, frame, table) -> tuple:
    """One :class:`Look` per probe of the plan, around the box moved by the velocity prior: the
    probe's box, its binarised search region and its score map (``table``: :func:`score_table`)."""
    start = state.pos + state.velocity
    looks = []
    for p in plan.probes:  # static: one score map per probe, every one a compiled gather
        if p.factor != (1.0, 1.0):
            # the product rounded apart: otherwise XLA contracts it and ``state.size - size_p``
            # into one fused multiply-add in some compilations (the single clip's step) and not
            # in others (16 lanes under vmap), and their positions part by an ulp
            size_p = rounded(state.size * jnp.asarray(p.factor, jnp.float32))
            pos_p = start + (state.size - size_p) / 2
        else:
            size_p, pos_p = state.size, start
        bits, fstate_p, cell = binarise(plan, state.fstate, frame, pos_p, size_p, state.frame_hw, p.stride)
        score, addr = look(plan, state.counters, table, bits, p.stride)
        looks.append(Look(pos_p, size_p, cell, bits, fstate_p, score, addr))
    return tuple(looks)


def _pick(looks: tuple, k, field: str):
    """The ``field`` of the chosen look ``k`` (the only look's, with one probe)."""
    if len(looks) == 1:
        return getattr(looks[0], field)
    return jnp.stack([getattr(lk, field) for lk in looks])[k]


def choose(plan: Plan, looks: tuple) -> Choice:
    """The best window of the looks' score maps, each weighted by its probe (:func:`weighted`): with
    one probe (the papers' tracker) the first maximum or the centre-most (``ties``), exactly as
    :func:`jwnn.ram.best_position`; with several, the first in probe then row-major order."""
    R, side = plan.search.radius, plan.side
    if len(looks) == 1:
        k = jnp.zeros((), jnp.int32)
        score = looks[0].score
        dy, dx = ram.best_position(score, plan.search.ties)
        by, bx = dy + R, dx + R
    else:
        maps = jnp.stack([weighted(lk.score, p.weight) for lk, p in zip(looks, plan.probes)])  # [K, side, side]
        flat = jnp.argmax(maps.reshape(-1))  # ties: the first probe (the plain one), then row-major
        k, rest = flat // (side * side), flat % (side * side)
        by, bx = rest // side, rest % side
        dy, dx = by - R, bx - R
        score = jnp.stack([lk.score for lk in looks])[k]
    pos, size, cell = _pick(looks, k, "pos"), _pick(looks, k, "size"), _pick(looks, k, "cell")
    stride = plan.strides[k] if len(looks) > 1 else float(plan.search.stride)
    return Choice(k, by, bx, dy, dx, score, pos, size, cell, stride)


def _fitted(plan: Plan, state: TrackerState, looks: tuple, choice: Choice, size):
    """``size`` moved ``box_fit`` of the way towards the extent of the object-coloured cells around
    the chosen window (at most ``fit_step`` a frame, only while their contrast is ``fit_contrast``)."""
    search = plan.search
    R, (a, b) = search.radius, plan.colour_planes

    def extent_of(bits, s):  # in one probe's region: the chosen window sits (dy + R) * s cells in
        on = 2 * bits[..., a:b].astype(jnp.int32).sum(-1) > (b - a)  # [Hr, Wr] posterior > 0.5
        at = jnp.stack([(choice.dy + R) * s, (choice.dx + R) * s])
        return colour_extent(on, at, plan.retina, plan.fit_margin, search.fit_floor, search.fit_pad)

    if len(set(p.stride for p in plan.probes)) == 1:
        extent, contrast = extent_of(_pick(looks, choice.k, "bits"), search.stride)
    else:  # probes of several strides (the coarse one): each in its own region, the chosen one kept
        both = [extent_of(lk.bits, p.stride) for lk, p in zip(looks, plan.probes)]
        extent, contrast = (jnp.stack(v)[choice.k] for v in zip(*both))
    fit = extent * choice.cell * size / choice.size  # the extent in the new size's units
    fit = jnp.clip(fit, size / search.fit_step, size * search.fit_step)
    size = jnp.where(contrast >= search.fit_contrast, size + plan.box_fit * (fit - size), size)
    return jnp.clip(size, 4.0, state.frame_hw)


def move(plan: Plan, state: TrackerState, looks: tuple, choice: Choice) -> Moved:
    """Where the box goes: the chosen window's displacement (refined to a fraction of a step with
    ``subcell``), the size after the chosen probe's factor (``scale_rate``) and the colour extent
    (``box_fit``), the box kept centred on its window and clamped to the frame."""
    search = plan.search
    steps = jnp.stack([choice.dy, choice.dx]).astype(jnp.float32)
    if search.subcell:  # a parabola through the peak and its two neighbours, per axis
        steps = steps + subcell(choice.score, choice.by, choice.bx)
    offset = steps * choice.stride * choice.cell
    factor = plan.factors[choice.k]
    size = state.size
    if len(plan.probes) > 1:
        size = state.size * (1.0 + search.scale_rate * (factor - 1.0))
        size = jnp.clip(size, 4.0, state.frame_hw)
    if plan.box_fit > 0:  # the size moves towards the extent of the object-coloured cells
        size = _fitted(plan, state, looks, choice, size)
    resized = len(plan.probes) > 1 or plan.box_fit > 0
    new_pos = choice.pos + offset + (choice.size - size) / 2 if resized else choice.pos + offset
    limit = jnp.maximum(state.frame_hw - size, 0.0)
    return Moved(jnp.clip(new_pos, 0.0, limit), size, offset, factor)


def _trained_windows(plan: Plan, by, bx, score):
    """``[1 + K]`` flat map positions of the windows a learned frame trains on: the chosen one
    (the object), then the surroundings: the ring and the distractor peaks."""
    side = plan.side
    ys, xs = ring(by, bx, plan.ring_d, side)
    picks = [jnp.stack([by * side + bx]), ys * side + xs]
    if plan.memory.distractors:
        far = (jnp.abs(plan.yy - by) > 2) | (jnp.abs(plan.xx - bx) > 2)
        _, idx = jax.lax.top_k(jnp.where(far, score, -jnp.inf).reshape(-1), plan.memory.distractors)
        picks.append(idx)
    return jnp.concatenate(picks).astype(jnp.int32)


def _chosen_window(plan: Plan, looks: tuple, choice: Choice):
    """The chosen window's bits ``[h, w(, B)]``."""
    if len(set(p.stride for p in plan.probes)) == 1:
        return centre_window(plan, _pick(looks, choice.k, "bits"), choice.dy, choice.dx, plan.search.stride)
    # probes of several strides: slice each probe's own window, keep the chosen one
    return jnp.stack([centre_window(plan, lk.bits, choice.dy, choice.dx, p.stride)
                      for lk, p in zip(looks, plan.probes)])[choice.k]


def learn(plan: Plan, state: TrackerState, looks: tuple, choice: Choice) -> Learned:
    """The best score against the running reference (``confidence``), whether the memory learns
    (``learn_threshold``; never a lost target), and the memory after this frame: the two-class
    memory trained on the chosen window against the surroundings' windows, or the single one by its
    policy on the chosen window."""
    mem, recovery = plan.memory, plan.recovery
    best = choice.score.reshape(-1)[choice.by * plan.side + choice.bx].astype(jnp.float32)
    if plan.two_class and mem.confidence == "prominence":  # the peak's height over the map's mean, against the reference's
        floor = jnp.mean(choice.score.astype(jnp.float32))
        ref = jnp.where(state.reference != 0, state.reference, best)  # the first step: this frame's best
        span = ref - floor
        confidence = jnp.where(span > 1e-6, (best - floor) / jnp.maximum(span, 1e-6), 1.0)
    else:
        ref = jnp.where(state.reference > 0, state.reference, jnp.maximum(best, 1e-6)) if plan.two_class \
            else state.reference
        confidence = best / jnp.maximum(ref, 1e-6)
    learned = confidence >= mem.learn_threshold
    if recovery is not None:  # a lost target is not learned
        learned = learned & (confidence >= recovery.lost_threshold)
    win = _chosen_window(plan, looks, choice)
    if plan.two_class:  # the trained windows' addresses, read from the chosen probe's address map
        at = _trained_windows(plan, choice.by, choice.bx, choice.score)
        picked = [lk.addr.reshape(plan.num, -1)[:, at].T for lk in looks]  # [1 + K, N] of each probe
        picked = picked[0] if len(looks) == 1 else jnp.stack(picked)[choice.k]  # not the stacked maps (MBs)
        trained = memory.update(state.counters, picked[:1], picked[1:], mem.rate, mem.surround_rate)
        counters = jax.tree.map(lambda a, b: jnp.where(learned, a, b), trained, state.counters)
    else:
        trained = plan.policy(state.counters, ram.addresses(win, plan.mapping), mem.cap, plan.strength)
        gated = mem.learn_threshold > 0 or recovery is not None  # otherwise every frame learns (the papers')
        counters = jnp.where(learned, trained, state.counters) if gated else trained
    return Learned(counters, ref, best, confidence, learned, win)


def advance(plan: Plan, state: TrackerState, fstate, choice: Choice, moved: Moved, learnt: Learned) -> TrackerState:
    """The state after a frame: the moved box, the learned memory, the filter's state ``fstate``, the
    velocity prior and the reference updated; with ``recover``, whether the target is lost (then
    the box keeps its size)."""
    v, recovery = plan.search.velocity, plan.recovery
    pos, size = moved.pos, moved.size
    velocity = state.velocity
    if v > 0:
        velocity = v * (pos - state.pos) + (1.0 - v) * state.velocity
    reference = jnp.where(learnt.learned, 0.9 * learnt.ref + 0.1 * learnt.best, learnt.ref) if plan.two_class \
        else state.reference
    lost = state.lost
    if recovery is not None:  # below lost_threshold: the box keeps its size, the next frames also search tiles
        lost = learnt.confidence < recovery.lost_threshold
        size = jnp.where(lost, state.size, size)
        pos = jnp.clip(jnp.where(lost, choice.pos + moved.offset + (choice.size - size) / 2, pos), 0.0,
                       jnp.maximum(state.frame_hw - size, 0.0)) if len(plan.probes) > 1 else pos
    return TrackerState(learnt.counters, pos, size, state.frame_hw, fstate, state.t + 1, velocity, reference,
                        lost, jnp.zeros((), jnp.int32), state.seg)


def usual_step(plan: Plan, state: TrackerState, frame, table):
    """A frame's usual search (no tile search, no segmenter): ``(state after it, StepOutput)``."""
    looks = search(plan, state, frame, table)
    choice = choose(plan, looks)
    moved = move(plan, state, looks, choice)
    learnt = learn(plan, state, looks, choice)
    new = advance(plan, state, looks[0].fstate, choice, moved, learnt)
    confidence = learnt.confidence if plan.two_class else confidence_of(choice.score)
    votes = window_votes(plan, state.counters, table, learnt.window)
    shift = jnp.stack([choice.dy, choice.dx]).astype(jnp.int32)
    return new, report(plan, new, Seen(choice.score, shift, learnt.window, moved.factor, learnt.learned,
                                       confidence, votes))


def segmented(plan: Plan, new: TrackerState, out, frame):
    """The segmenter's mask over the output box, and its model after this frame (:func:`segment.step`):
    ``(state, StepOutput)`` with them."""
    mask, seg = segment.step(new.seg, frame, out.box, new.frame_hw, plan.seg_cells, plan.mask.posterior,
                             out.learned, plan.mask)
    return new._replace(seg=seg), out._replace(mask=mask)


def step(plan: Plan, state: TrackerState, frame, scanning: bool = True):
    """One frame: ``(state, frame) -> (state, StepOutput)``. ``scanning=False`` (static) leaves the
    lost-target tile search out, which is what the step does anyway for a state that is not lost."""
    table = score_table(plan, state.counters)  # [N, 2**n] (two-class; None for the single memory), once a step
    tracked, out = usual_step(plan, state, frame, table)
    if plan.recovery is not None:
        tracked = tracked._replace(lost_frames=jnp.where(state.lost & tracked.lost, state.lost_frames + 1, 0))
        found = recover(plan, state, frame, out.response * plan.num, table, scanning)
        tracked, out = reacquire(plan, state, tracked, out, found, table)
    return segmented(plan, tracked, out, frame) if plan.seg_cells else (tracked, out)


def batch_step(plan: Plan, states: TrackerState, frames):
    """:func:`step` over a leading clip axis. Under ``vmap`` a ``cond`` on each clip's lost flag
    becomes a select that searches the tiles for every clip every frame; here the tiles are searched
    (for every clip) only on frames where some clip is lost, and a clip that is not lost takes the
    not-lost branch either way, so the result is ``vmap(step)``'s."""
    if plan.recovery is None:
        return jax.vmap(partial(step, plan))(states, frames)
    return jax.lax.cond(jnp.any(states.lost), jax.vmap(partial(step, plan)),
                        jax.vmap(lambda a, b: step(plan, a, b, False)), states, frames)


def init(plan: Plan, frame, box, frame_hw=None) -> TrackerState:
    """The first state from ``frame`` and the box ``(x, y, w, h)`` on it (``frame_hw``: the real
    frame's (H, W) when the frame is padded; default its shape): the memory trained on the box."""
    R, s = plan.search.radius, plan.search.stride
    frame = jnp.asarray(frame)
    box = jnp.asarray(box, jnp.float32)
    hw = jnp.array(frame.shape[:2], jnp.float32) if frame_hw is None else jnp.asarray(frame_hw, jnp.float32)
    pos, size = box_to_yx(box)
    bits, fstate, _ = binarise(plan, None, frame, pos, size, hw, first=True)
    win = centre_window(plan, bits, 0, 0, s)
    obj = ram.addresses(win, plan.mapping)  # [N]
    if plan.two_class:
        addr = ram.address_map(bits, plan.windows[s], plan.mapping.weights)  # [N, side, side]
        rings = [addr[:, ys, xs].T
                 for ys, xs in (ring(R, R, d, plan.side) for d in sorted({max(1, plan.ring_d // 2), plan.ring_d}))]
        counters = memory.init(obj[None], jnp.concatenate(rings, 0), plan.locs)
        reference = jnp.zeros((), jnp.float32)  # set by the first step (a self-match would be too high)
    else:
        counters = imprint(jnp.zeros((plan.num, plan.locs), plan.dtype), obj, plan.strength)
        reference = jnp.asarray(plan.num, jnp.float32)
    zero2 = jnp.zeros(2, jnp.float32)
    seg = segment.init(frame, pos, size, hw, plan.seg_cells, plan.mask) if plan.seg_cells else ()
    return TrackerState(counters, pos, size, hw, fstate, jnp.zeros((), jnp.int32), zero2,
                        reference.astype(jnp.float32), jnp.zeros((), bool), jnp.zeros((), jnp.int32), seg)


def output(plan: Plan, state: TrackerState):
    """The StepOutput of ``state``'s memory with no frame searched (frame 0): no shift, scale 1,
    learned; the segmenter's mask is the whole box."""
    counts = jnp.zeros((plan.side, plan.side), jnp.float32 if plan.two_class else jnp.int32)
    out = report(plan, state, Seen(counts, jnp.zeros(2, jnp.int32), jnp.zeros(plan.shape, jnp.uint8),
                                   jnp.ones(2, jnp.float32), jnp.ones((), bool), jnp.zeros((), jnp.float32),
                                   jnp.zeros((plan.num,), jnp.float32)))
    if plan.seg_cells:  # the given box
        return out._replace(mask=jnp.ones(mask_shape(plan.config, plan.retina), bool))
    return out
