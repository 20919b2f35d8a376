"""A lost target (``recover``): the frames after it was lost also search tiles of the frame, and a tile
window that scores well enough re-acquires the target there.

:func:`recover` is one ``lax.cond`` on the lost flag, between :func:`tile_search` (``scan_tiles``
search regions of the frame a frame at window stride ``scan_stride``, over a lattice of tiles in
turn, with the same memory) and :func:`nothing_found`: a frame pays for the branch it takes, and the
branches exchange small arrays only (a cond over the whole state and output cost a millisecond a
frame). :func:`reacquire` moves the state and the report to what was found.
"""
from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from jwnn.track.plan import Plan, binarise, centre_window, look, window_votes
from jwnn.track.records import Found, Seen, StepOutput, TrackerState
from jwnn.track.report import report

__all__ = ["tile_search", "nothing_found", "recover", "reacquire"]


def tile_search(plan: Plan, state: TrackerState, frame, usual_best, table) -> Found:
    """``scan_tiles`` more regions of the frame, besides the usual search (whose best score is
    ``usual_best``): ``found`` when a tile window scores ``reacquire`` times the reference and beats
    the usual search, with what re-acquiring there needs."""
    rec, R, side = plan.recovery, plan.search.radius, plan.side
    c = rec.scan_stride
    cell = state.size / plan.grid
    spacing = (2 * R * c + 1) * cell  # [2] px covered by one tile's window positions
    tiles_yx = jnp.maximum(jnp.ceil(state.frame_hw / spacing), 1.0).astype(jnp.int32)  # [2]
    total = tiles_yx[0] * tiles_yx[1]

    def tile(i):  # the i-th tile of the lattice: its box, its region's bits, its score map
        centre = (jnp.stack([i // tiles_yx[1], i % tiles_yx[1]]).astype(jnp.float32) + 0.5) \
            * state.frame_hw / tiles_yx.astype(jnp.float32)
        pos_k = centre - state.size / 2
        bits, _, _ = binarise(plan, state.fstate, frame, pos_k, state.size, state.frame_hw, c)
        score, _ = look(plan, state.counters, table, bits, c)
        return pos_k, bits, score.astype(jnp.float32)

    # this frame's tiles, one look vmapped over them: [tiles, 2], [tiles, Hr, Wr(, B)], [tiles, side, side]
    poses, tile_bits, maps = jax.vmap(tile)((state.lost_frames * rec.scan_tiles
                                             + jnp.arange(rec.scan_tiles, dtype=jnp.int32)) % total)
    flat = jnp.argmax(maps.reshape(-1))
    k, rest = flat // (side * side), flat % (side * side)
    by, bx = rest // side, rest % side
    dy, dx = by - R, bx - R
    best = maps.reshape(-1)[flat]
    found = (best >= rec.reacquire * state.reference) & (best > usual_best)
    pos_k = poses[k]
    limit = jnp.maximum(state.frame_hw - state.size, 0.0)
    jump = jnp.clip(pos_k + jnp.stack([dy, dx]).astype(jnp.float32) * c * cell, 0.0, limit)
    win = centre_window(plan, tile_bits[k], dy, dx, c)
    return Found(found, jump, maps[k], jnp.stack([dy, dx]).astype(jnp.int32), win, best)


def nothing_found(plan: Plan, state: TrackerState, frame, usual_best, table) -> Found:
    """What :func:`tile_search` returns, for a frame that does not search the tiles (nothing found)."""
    score = jnp.zeros((plan.side, plan.side), jnp.float32)
    return Found(jnp.zeros((), bool), state.pos, score, jnp.zeros(2, jnp.int32), jnp.zeros(plan.shape, jnp.uint8),
                 jnp.zeros((), jnp.float32))


def recover(plan: Plan, state: TrackerState, frame, usual_best, table, scanning: bool = True) -> Found:
    """The tile search while ``state`` is lost (one ``lax.cond``; under ``vmap`` both branches run,
    see :func:`jwnn.track.stages.batch_step`); ``scanning=False`` (static): never."""
    if scanning:
        return jax.lax.cond(state.lost, partial(tile_search, plan), partial(nothing_found, plan), state, frame,
                            usual_best, table)
    return nothing_found(plan, state, frame, usual_best, table)


def reacquire(plan: Plan, state: TrackerState, tracked: TrackerState, out: StepOutput, found: Found, table):
    """``(state, StepOutput)`` after the frame: the usual search's ``tracked`` and ``out``, or where
    ``found`` re-acquires the target, the box jumped there (its size kept, the velocity reset, no
    longer lost) and the report of that tile window."""
    jumped = tracked._replace(pos=found.pos, velocity=jnp.zeros(2, jnp.float32), lost=jnp.zeros((), bool),
                              lost_frames=jnp.zeros((), jnp.int32), size=state.size)
    new = jax.tree.map(lambda x, y: jnp.where(found.found, x, y), jumped, tracked)
    at_jump = lambda: report(plan, jumped, Seen(found.score, found.shift, found.window, jnp.ones(2, jnp.float32),
                                                jnp.zeros((), bool), found.best / jnp.maximum(state.reference, 1e-6),
                                                window_votes(plan, state.counters, table, found.window)))
    return new, jax.lax.cond(found.found, at_jump, lambda: out)
