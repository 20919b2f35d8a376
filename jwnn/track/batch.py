"""Batches of in-memory clips of one frame size, length and retina grid through the compiled rollout
(:mod:`jwnn.track.rollout`): each clip its own rollout, several at once from threads, or the chunks
``vmap``-ed over lanes of clips. Each clip's outputs are those of the clip alone, bit for bit."""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import numpy as np

from jwnn import timing
from jwnn.track.rollout import (CHUNK, RolloutRun, batched_chunk, cached, check_frames, join_first, read_chunk, roll,
                                source_of, usable_cores)
from jwnn.track.stepper import fetch, stack_outputs
from jwnn.track.tracker import DRASiWTracker, StepOutput, build


def tracker_for(config, boxes, grid, outputs) -> DRASiWTracker:
    """The one built tracker of a batch: ``grid``, or the one retina grid every first box gives."""
    if grid is None:
        grids = {config.retina_for(b[2:]) for b in np.asarray(boxes, np.float64).reshape(-1, 4)}
        if len(grids) != 1:
            raise ValueError(f"a batch of clips takes one retina grid; these first boxes give {sorted(grids)} "
                             "(pass grid=(h, w), or group them by grid: jwnn.evaluate.batch.plan_groups)")
        grid = grids.pop()
    return build(config, tuple(grid), outputs)


def device_chunks(frames: np.ndarray, chunk: int) -> dict:
    """``{start: Chunk}`` of frames ``1 .. T-1`` of one clip ``[T, H, W, 3]``, on the device."""
    source = source_of(frames)
    return {a: read_chunk(source, a, chunk) for a in range(1, source.length, chunk)}


def rollout_batch(config, frames, boxes, outputs=None, grid=None, frame_hw=None, lanes: int | None = None,
                  threads: int | None = None, chunk: int = CHUNK) -> RolloutRun:
    """``B`` clips ``[B, T, H, W, 3]`` from ``boxes [B, 4]`` through one compiled chunk.

    ``grid``: the retina grid of every clip (default: the one their first boxes give);
    ``frame_hw [B, 2]``: each clip's real frame size when the frames are padded to one size.
    ``lanes=None``: each clip its own rollout, ``threads`` (default :func:`usable_cores`) at once
    (XLA releases the GIL while one runs); ``timing.step_seconds`` is the wall time of the
    concurrent rollouts, after every clip's frames went to the device (decode) and every clip was
    initialised (compile). ``lanes=W``: the chunks ``vmap``-ed over ``W`` clips at a time (the last
    group filled up with copies of its first clip, whose results are dropped). Returns outputs
    ``[B, T, ...]`` and the whole batch's timing (``clips = B``)."""
    frames = check_frames(frames, 5)
    B, T = frames.shape[:2]
    boxes = np.asarray(boxes, np.float32).reshape(B, 4)
    hw = np.tile(np.float32(frames.shape[2:4]), (B, 1)) if frame_hw is None else np.asarray(frame_hw, np.float32)
    t0 = timing.now()
    trk = tracker_for(config, boxes, grid, outputs)
    build_s = timing.now() - t0
    if lanes is None:
        run = _concurrent(trk, frames, boxes, hw, threads or usable_cores(), chunk)
    else:
        run = _in_lanes(trk, frames, boxes, hw, max(1, min(int(lanes), B)), chunk)
    return run._replace(timing=run.timing._replace(compile_seconds=run.timing.compile_seconds + build_s))


def _concurrent(trk, frames, boxes, hw, threads: int, chunk: int) -> RolloutRun:
    B, T = frames.shape[:2]
    t0 = timing.now()
    chunks = [device_chunks(frames[k], chunk) for k in range(B)]
    jax.block_until_ready([c.frames for cs in chunks for c in cs.values()])
    decode_s = timing.now() - t0
    t0 = timing.now()
    states = [trk.init(frames[k, 0], boxes[k], hw[k]) for k in range(B)]
    firsts = fetch([trk.output(s) for s in states])
    shape = frames.shape[2:]
    n = T - 1
    roll(trk, states[0], lambda a: chunks[0][a], 0, chunk, shape)  # compiles the chunk, steps nothing
    compile_s = timing.now() - t0
    one = lambda k: roll(trk, states[k], lambda a: chunks[k][a], n, chunk, shape)
    t0 = timing.now()
    with ThreadPoolExecutor(max_workers=max(1, min(int(threads), B))) as pool:
        runs = list(pool.map(one, range(B)))
    step_s = timing.now() - t0
    per_clip = [join_first(first, r.outputs) for first, r in zip(firsts, runs)]
    last = jax.tree.map(lambda *xs: jnp.stack(xs), *[r.state for r in runs])
    return RolloutRun(stack_outputs(per_clip), last, timing.Timing(T, step_s, compile_s, decode_s, "rollout", B),
                      trk.retina, None)


def _vinit(trk):
    """``vmap``-ed ``init`` plus frame 0's output of a built tracker (cached with the executables)."""
    return cached(("vinit", trk),
                  lambda: jax.jit(jax.vmap(lambda f, b, hw: (lambda s: (s, trk.output(s)))(trk.init(f, b, hw)))))[0]


def _in_lanes(trk, frames, boxes, hw, width: int, chunk: int) -> RolloutRun:
    """The clips ``width`` at a time through the vmapped chunk (the last group filled up with copies)."""
    B, T = frames.shape[:2]
    per_clip, total, states = [], timing.Timing(T, 0.0, 0.0, 0.0, "rollout", 0), None
    for a in range(0, B, width):
        idx = list(range(a, min(a + width, B)))
        real = len(idx)
        idx += [idx[0]] * (width - real)  # a full group: one compiled shape
        t0 = timing.now()
        states, first = _vinit(trk)(frames[idx, 0], boxes[idx], hw[idx])
        first = fetch(first)
        exe, _ = batched_chunk(trk, states, chunk, frames.shape[2:], width)
        compile_s = timing.now() - t0
        states, outs, step_s, decode_s = _lanes_chunks(exe, states, frames[idx], chunk)
        total = total._replace(step_seconds=total.step_seconds + step_s,  # fillers included: real time
                               compile_seconds=total.compile_seconds + compile_s,
                               decode_seconds=total.decode_seconds + decode_s, clips=total.clips + real)
        per_clip += [join_first(jax.tree.map(lambda x: x[k], first),
                                None if outs is None else jax.tree.map(lambda x: x[k], outs)) for k in range(real)]
    return RolloutRun(stack_outputs(per_clip), states, total, trk.retina, None)


def _lanes_chunks(exe, states, frames, chunk: int):
    """Frames ``1 .. T-1`` of ``width`` clips ``[width, T, H, W, 3]`` through the batched chunk; returns the
    states, outputs ``[width, T-1, ...]`` (None without frames after the first) and the step and decode
    seconds."""
    T = frames.shape[1]
    parts, counts, step_s, decode_s = [], [], 0.0, 0.0
    for a in range(1, T, chunk):
        t0 = timing.now()
        part = frames[:, a:a + chunk]
        count = part.shape[1]
        if count < chunk:
            pad = np.zeros((part.shape[0], chunk - count, *part.shape[2:]), np.uint8)
            part = np.concatenate([part, pad], 1)
        dev = jax.device_put(part)
        dev.block_until_ready()
        decode_s += timing.now() - t0
        t0 = timing.now()
        states, out = exe(states, dev, jnp.int32(count))
        parts.append(jax.block_until_ready(out))
        step_s += timing.now() - t0
        counts.append(count)
    if not parts:
        return states, None, step_s, decode_s
    host = fetch(parts)  # each [C, width, ...]
    join = lambda *xs: None if xs[0] is None else np.swapaxes(np.concatenate([x[:c] for x, c in zip(xs, counts)]), 0, 1)
    return states, StepOutput(*[join(*f) for f in zip(*host)]), step_s, decode_s
