"""The compiled rollout: a clip's frames 1..T-1 through the step, a chunk of ``C`` frames a call.

One executable per built tracker, chunk length and frame size, never per clip length: a chunk is a
loop of the step over the first ``count`` frames of a ``[C, H, W, 3]`` buffer (``count`` traced;
each frame read in place, :class:`~jwnn.track.sampling.FrameOf`), its outputs written into
``[C, ...]`` buffers. A reader thread decodes chunk ``k + 1`` and copies it to the device while
chunk ``k`` runs, so a clip read lazily from files (or generated) takes the same compiled path as
one already in memory. With the object mask asked for and a second core free, the segmenter runs
as a stream of its own, one chunk behind the tracker (nothing the tracker does reads it): the same
masks and boxes bit for bit as the segmenter inside the step.

Timing (:mod:`jwnn.timing`): ``compile_seconds`` is building, initialising and compiling;
``decode_seconds`` the time the loop waited for a chunk to be read (decoding hidden behind the
steps is not counted); ``step_seconds`` the loop's wall time less those waits. Their sum is the wall
time of frames 1..T-1 (``Timing.end_to_end_fps``).
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jwnn import fusion, programs, timing
from jwnn.errors import FrameError
from jwnn.track import segment
from jwnn.track.sampling import FrameOf
from jwnn.track.stepper import fetch
from jwnn.track.tracker import DRASiWTracker, StepOutput, build, check_start, make_tracker

CHUNK = 32  # frames a compiled call steps (the last chunk of a clip stops early)

_EXECUTABLES: dict = {}
_SETUPS: dict = {}  # the first frame's programs (init, output), apart: a batch of clips must not evict the chunks


def cached(key, make, kept: dict = _EXECUTABLES):
    """``(make(), compile seconds)``, kept in ``kept`` under ``key`` and :data:`jwnn.fusion.ENABLED`
    (read when the executable is traced; the 16 latest; 0 s when cached)."""
    key = (*key, fusion.ENABLED)
    if key in kept:
        return kept[key], 0.0
    t0 = timing.now()
    made = make()
    if len(kept) >= 16:
        kept.pop(next(iter(kept)))
    kept[key] = made
    return made, timing.now() - t0


def setup(name: str, trk: DRASiWTracker, *args):
    """``trk.<name>(*args)`` (``init`` or ``output``) through a stored program (:mod:`jwnn.programs`)."""
    exe, _ = cached((name, trk, programs.signature(args)),
                    lambda: programs.compile(getattr(trk, name), args, (name, trk.key())), _SETUPS)
    return exe(*args)


def compiled() -> tuple:
    """What the cache holds: ``(kind, chunk length, frame buffer shape)`` of each kept executable
    (``kind``: "track", "batch", "segment" or "vinit"; the last two entries None where they do not apply)."""
    out = []
    for key in _EXECUTABLES:
        out.append((key[0], key[2], key[3]) if key[0] in ("track", "batch") else
                   (key[0], key[4], key[5]) if key[0] == "segment" else (key[0], None, None))
    return tuple(out)


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask; ``os.cpu_count()`` where there is none)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def in_memory(clip) -> bool:
    """True when ``clip``'s frames are one uint8 array ``[T, H, W, 3]``."""
    f = clip.frames
    return isinstance(f, np.ndarray) and f.ndim == 4 and f.shape[-1] == 3 and f.dtype == np.uint8


def check_frames(frames, ndim: int) -> np.ndarray:
    """``frames`` as a uint8 RGB array of ``ndim`` axes (``[T, H, W, 3]`` or ``[B, T, H, W, 3]``)
    with at least one frame; a ValueError naming what is wrong otherwise."""
    f = np.asarray(frames)
    if f.ndim != ndim or f.shape[-1] != 3 or f.dtype != np.uint8:
        what = "[T, H, W, 3]" if ndim == 4 else "[B, T, H, W, 3]"
        raise ValueError(f"the compiled rollout takes uint8 RGB frames {what}; got {f.dtype} {f.shape}")
    if f.shape[ndim - 4] < 1:
        raise ValueError("the compiled rollout needs at least one frame")
    return f


# ----------------------------------------------------------------------------- compiled chunks
def ranged(body, n, t0, length: int, carry, out_shape):
    """``body(carry, t) -> (carry, out)`` for ``t = t0 .. min(t0 + length, n) - 1`` (a loop of a
    traced length), the outs stacked in ``[length, ...]`` buffers of ``out_shape`` (rows past ``n``
    stay zero), so every chunk is one compiled shape. Returns ``(carry, outs)``.

    The loop index is a strong int32, the type the callers' ``jax.eval_shape`` of the body saw, so a
    jitted step inside ``body`` is traced once (a weak-typed index would trace it a second time)."""
    t0 = jnp.asarray(t0, jnp.int32)
    bufs = jax.tree.map(lambda a: jnp.zeros((length, *a.shape), a.dtype), out_shape)

    def one(t, cb):
        c, o = body(cb[0], t)
        return c, jax.tree.map(lambda b, x: jax.lax.dynamic_update_index_in_dim(b, x, t - t0, 0), cb[1], o)

    return jax.lax.fori_loop(t0, jnp.minimum(t0 + length, n), one, (carry, bufs))


def _chunk_spec(chunk: int, frame_shape: tuple, batch: int = 0):
    lead = (batch, chunk) if batch else (chunk,)
    return jax.ShapeDtypeStruct((*lead, *frame_shape), jnp.uint8)


def tracker_chunk(trk: DRASiWTracker, state, chunk: int, frame_shape: tuple):
    """``(executable, compile seconds)``: ``exe(state, frames [C, H, W, 3], count) -> (state,
    StepOutput [C, ...])``, the step over the chunk's first ``count`` frames (cached per tracker,
    chunk length and frame shape)."""

    def program(s, fs, count):
        out_shape = jax.eval_shape(lambda st: trk.step(st, FrameOf(fs, jnp.int32(0)))[1], s)
        return ranged(lambda st, t: trk.step(st, FrameOf(fs, t)), count, 0, chunk, s, out_shape)

    spec = _chunk_spec(chunk, tuple(frame_shape))
    return cached(("track", trk, chunk, spec.shape),
                  lambda: programs.compile(program, (state, spec, jnp.int32(0)), ("track", trk.key(), chunk)))


def batched_chunk(trk: DRASiWTracker, states, chunk: int, frame_shape: tuple, batch: int):
    """:func:`tracker_chunk` over ``batch`` clips at once: ``exe(states, frames [B, C, H, W, 3],
    count) -> (states, StepOutput [C, B, ...])`` through the tracker's ``batch_step`` (the lost
    target's tile search runs only on frames where some clip is lost)."""

    def program(s, fs, count):
        at = lambda t: FrameOf(fs, jnp.full(batch, t, jnp.int32))
        out_shape = jax.eval_shape(lambda st: trk.batch_step(st, at(0))[1], s)
        return ranged(lambda st, t: trk.batch_step(st, at(t)), count, 0, chunk, s, out_shape)

    spec = _chunk_spec(chunk, tuple(frame_shape), batch)
    return cached(("batch", trk, chunk, spec.shape),
                  lambda: programs.compile(program, (states, spec, jnp.int32(0)), ("batch", trk.key(), chunk, batch)))


def segmenter_chunk(cells: int, threshold: float, settings, model, frame_hw, chunk: int, frame_shape: tuple):
    """``(executable, compile seconds)``: ``exe(model, frames [C, H, W, 3], frame_hw, boxes [C, 4],
    learned [C], count) -> (model, masks [C, cells, cells])``, the segmenter's frames of a chunk
    over the tracker's boxes (:func:`jwnn.track.segment.step`; ``settings``: the config's
    :class:`~jwnn.track.parts.Mask`)."""

    def program(m, fs, hw, boxes, learned, count):
        def body(mm, t):
            mask, mm = segment.step(mm, FrameOf(fs, t), boxes[t], hw, cells, threshold, learned[t], settings)
            return mm, mask
        return ranged(body, count, 0, chunk, m, jax.ShapeDtypeStruct((cells, cells), jnp.bool_))

    spec = _chunk_spec(chunk, tuple(frame_shape))
    boxes = jax.ShapeDtypeStruct((chunk, 4), jnp.float32)
    learned = jax.ShapeDtypeStruct((chunk,), jnp.bool_)
    return cached(("segment", cells, float(threshold), settings, chunk, spec.shape, jax.tree.structure(model)),
                  lambda: programs.compile(program, (model, spec, frame_hw, boxes, learned, jnp.int32(0)),
                                           ("segment", cells, float(threshold), repr(settings), chunk)))


# ----------------------------------------------------------------------------- the host side
class Chunk(NamedTuple):
    """Frames ``start .. start + count - 1`` of a clip, on the device in a ``[C, H, W, 3]`` buffer."""

    frames: jax.Array  # [C, H, W, 3] uint8 (rows past count are zero)
    start: int
    count: int
    seconds: float  # reading, decoding and copying it
    failure: dict | None  # {"frame": i, "error": ...}: frame i could not be read (count stops before it)


class FrameSource(NamedTuple):
    """Where a rollout reads frames: ``block(a, b) -> [b - a, H, W, 3]`` (may raise FrameError)."""

    length: int  # T
    shape: tuple  # (H, W, 3)
    block: Callable[[int, int], np.ndarray]


def source_of(frames) -> FrameSource:
    """A :class:`FrameSource` over a uint8 array ``[T, H, W, 3]`` or a :class:`~jwnn.clips.Clip`
    (decoded a frame at a time through ``clip.frame(i)``, which raises FrameError on a bad frame)."""
    if isinstance(frames, np.ndarray):
        f = check_frames(frames, 4)
        return FrameSource(f.shape[0], f.shape[1:], lambda a, b: f[a:b])
    clip = frames
    H, W = clip.frame_shape

    def block(a, b):
        out = np.empty((b - a, H, W, 3), np.uint8)
        for i in range(a, b):
            out[i - a] = clip.frame(i)
        return out
    return FrameSource(len(clip), (H, W, 3), block)


def read_chunk(source: FrameSource, start: int, chunk: int) -> Chunk:
    """Frames ``start .. start + chunk - 1`` of ``source`` (fewer at its end, or before a frame that
    cannot be read) as a :class:`Chunk` on the device."""
    t0 = timing.now()
    stop = min(start + chunk, source.length)
    failure = None
    try:
        got = source.block(start, stop)
    except FrameError:  # read up to the bad frame, one at a time
        got, failure = _read_until_bad(source, start, stop)
    buf = got if got.shape[0] == chunk else np.concatenate(
        [got, np.zeros((chunk - got.shape[0], *source.shape), np.uint8)])
    frames = jax.device_put(buf)
    frames.block_until_ready()
    return Chunk(frames, start, int(got.shape[0]), timing.now() - t0, failure)


def _read_until_bad(source: FrameSource, start: int, stop: int):
    good = []
    for i in range(start, stop):
        try:
            good.append(source.block(i, i + 1))
        except FrameError as e:
            return (np.concatenate(good) if good else np.zeros((0, *source.shape), np.uint8)), \
                {"frame": i, "error": str(e)}
    return np.concatenate(good), None


# ----------------------------------------------------------------------------- the loop over chunks
class Rolled(NamedTuple):
    """What :func:`roll` stepped (numpy outputs of frames ``1 .. 1 + frames - 1``)."""

    outputs: StepOutput  # every computed field [n, ...]; None where the step does not compute it
    state: object  # the last TrackerState (device)
    compile_seconds: float
    step_seconds: float  # the loop's wall time less its waits for frames
    decode_seconds: float  # the loop's waits for frames (reading hidden behind the steps is not counted)
    failure: dict | None  # {"frame": i, "error": ...} when frame i could not be read

    @property
    def frames(self) -> int:
        """Frames stepped."""
        return int(self.outputs.box.shape[0])


def _concat(parts, counts) -> StepOutput:
    """Chunks' host outputs ``[C, ...]`` cut to their counts and joined along the frame axis."""
    if not parts:
        return None
    join = lambda *xs: None if xs[0] is None else np.concatenate([x[:c] for x, c in zip(xs, counts)])
    return StepOutput(*[join(*f) for f in zip(*parts)])


class _Segmenter:
    """The segmenter as a stream behind the tracker: :meth:`submit` masks a chunk on a thread of
    its own, the chunks one after the other, each from the model the last one left."""

    def __init__(self, exe, model, frame_hw):
        self.exe, self.model, self.hw = exe, model, frame_hw
        self.pool = ThreadPoolExecutor(max_workers=1)
        self.pending = []

    def _run(self, frames, out, count):
        self.model, masks = self.exe(self.model, frames, self.hw, out.box, out.learned, count)
        return jax.block_until_ready(masks)

    def submit(self, chunk: Chunk, out) -> None:
        self.pending.append(self.pool.submit(self._run, chunk.frames, out, jnp.int32(chunk.count)))

    def finish(self) -> list:
        masks = [p.result() for p in self.pending]
        self.pool.shutdown()
        jax.block_until_ready(self.model)
        return masks


def roll(trk: DRASiWTracker, state, read: Callable[[int], Chunk], n: int, chunk: int = CHUNK,
         frame_shape: tuple | None = None, segmenter: tuple | None = None, progress=None) -> Rolled:
    """Step frames ``1 .. n`` from ``state`` through compiled chunks; ``read(start)`` gives the
    :class:`Chunk` of frames ``start ..`` (called on a reader thread, one chunk ahead).

    ``segmenter=(cells, threshold, the config's Mask)``: ``trk`` is the box tracker (its step makes no mask) and
    ``state.seg`` the segmenter's first model; the masks come from the segmenter's own chunks,
    one chunk behind, and the returned state carries its last model. ``progress``: a tqdm-like bar.
    """
    shape = tuple(frame_shape)
    model = None
    if segmenter is not None:
        model, state = state.seg, state._replace(seg=())
    parts, counts, waited, failure = [], [], 0.0, None
    with ThreadPoolExecutor(max_workers=1) as reader:
        ahead = reader.submit(read, 1) if n > 0 else None  # the first chunk is read while the chunks compile
        t0 = timing.now()
        tex, _ = tracker_chunk(trk, state, chunk, shape)
        seg = None
        if segmenter is not None:
            sex, _ = segmenter_chunk(*segmenter, model, state.frame_hw, chunk, shape)
            seg = _Segmenter(sex, model, state.frame_hw)
        compile_s = timing.now() - t0
        loop0 = timing.now()
        while ahead is not None:
            w0 = timing.now()
            ch = ahead.result()
            waited += timing.now() - w0
            nxt = ch.start + chunk
            ahead = reader.submit(read, nxt) if ch.failure is None and nxt <= n else None
            if ch.count:
                state, out = tex(state, ch.frames, jnp.int32(ch.count))
                if seg is not None:
                    seg.submit(ch, out)
                parts.append(jax.block_until_ready(out))  # the next chunk is read meanwhile
                counts.append(ch.count)
                if progress is not None:
                    progress.update(ch.count)
            failure = ch.failure
    masks = seg.finish() if seg is not None else None
    step_s = timing.now() - loop0 - waited
    outs = _concat(fetch(parts), counts)
    if seg is not None:
        state = state._replace(seg=seg.model)
        if outs is not None:
            outs = outs._replace(mask=np.concatenate([np.asarray(m)[:c] for m, c in zip(masks, counts)]))
    return Rolled(outs, state, compile_s, step_s, waited, failure)


# ----------------------------------------------------------------------------- one clip
class RolloutRun(NamedTuple):
    """What :func:`rollout` returns: frame 0's output and the stepped frames' as one record."""

    outputs: StepOutput  # every computed field [T, ...] (numpy; frame 0 is the initial output), None if not computed
    state: object  # the last TrackerState (device)
    timing: timing.Timing
    retina: tuple  # (h, w) cells
    failure: dict | None  # {"frame": i, "error": ...}: the track ended before frame i


def join_first(first: StepOutput, rest: StepOutput | None) -> StepOutput:
    """Frame 0's host output and the stacked outputs of the frames after it, as one record."""
    if rest is None:
        return StepOutput(*[None if a is None else np.asarray(a)[None] for a in first])
    return StepOutput(*[None if a is None else np.concatenate([np.asarray(a)[None], np.asarray(b)])
                        for a, b in zip(first, rest)])


def rollout(config, frames, box, outputs=None, *, grid=None, frame_hw=None, chunk: int = CHUNK,
            streams: bool | None = None, progress=None) -> RolloutRun:
    """Track ``frames`` (a uint8 array ``[T, H, W, 3]`` or a :class:`~jwnn.clips.Clip`, decoded
    a chunk ahead on a reader thread) from ``box`` on frame 0, frames 1..T-1 through the compiled
    chunks of :func:`roll`.

    ``grid``: the retina grid (default ``config.retina_for(box)``); ``frame_hw``: the real frame
    size when the frames are padded. ``streams``: the segmenter as a stream of its own behind the
    tracker (the same outputs bit for bit); default: when the step makes the mask, a second core is
    free and the clip is longer than one chunk. A frame that cannot be read ends the track before
    it (``failure``)."""
    source = source_of(frames)
    t0 = timing.now()  # the set-up: frame 0 read, the tracker built, initialised and compiled
    first_frame = source.block(0, 1)[0]
    if grid is None:
        first_frame, box = check_start(first_frame, box)
        trk = make_tracker(config, box, outputs)
    else:
        trk = build(config, tuple(grid), outputs)
    box = np.asarray(box, np.float32)
    state = setup("init", trk, first_frame, box, frame_hw)  # None: an empty subtree, the frame's own size
    first = fetch(setup("output", trk, state))
    n = source.length - 1
    if streams is None:
        streams = usable_cores() >= 2 and n > chunk
    segmenter = None
    if streams and trk.seg_cells:  # the step's mask is the segmenter's: the box tracker steps alone
        segmenter = (trk.seg_cells, config.mask.posterior, config.mask)
        trk_run = build(config, trk.retina, trk.outputs - {"mask"})
    else:
        trk_run = trk
    setup_s = timing.now() - t0
    read = lambda start: read_chunk(source, start, chunk)
    r = roll(trk_run, state, read, n, chunk, source.shape, segmenter, progress)
    outs = join_first(first, r.outputs)
    t = timing.Timing(1 + r.frames, r.step_seconds, setup_s + r.compile_seconds, r.decode_seconds, "rollout")
    return RolloutRun(outs, r.state, t, trk.retina, r.failure)
