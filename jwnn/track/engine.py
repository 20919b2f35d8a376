"""The one way from frames to the compiled DRASiW step: on the host a frame at a time, or a whole clip
(or a batch of clips) as one compiled ``lax.scan``.

- :class:`Stepper`: one clip driven from the host, one step call a frame (streams, video files,
  cameras, host filters such as GrabCut, the follower that crops each frame from the last output).
  It compiles the step before the first frame, so every :meth:`Stepper.step` is timed without
  compilation, and keeps the :class:`~jwnn.timing.Timing` of the clip.
- :func:`scan_clip`: frames already in memory ``[T, H, W, 3]``, the whole clip as one ``lax.scan``
  over the step: no host round trip a frame, and each frame read in place from the clip
  (:class:`~jwnn.track.sampling.FrameOf`, never sliced out and copied); the same boxes bit for bit
  as the host loop (tests/test_engine.py). With the object mask asked for and a second core free,
  the segmenter runs as a stream of its own a chunk behind the tracker (:func:`_scan_streams`).
- :func:`scan_clips`: ``B`` clips of one frame size, length and retina grid: each clip its own scan,
  several at once from threads (bit for bit each clip alone), or the scan ``vmap``-ed over chunks
  of clips (``lanes=``).
- :func:`run_lanes`: many clips of any length, streamed from the host in lockstep lanes (a
  :class:`Group` is one config and retina grid; a lane tracks its clips one after the other, frames
  decoded in threads one step ahead, the lane axis sharded over the local devices); the engine of
  :mod:`jwnn.evaluate.batch`, its state in small typed records (:class:`Group`,
  :class:`GroupRun`, :class:`LaneSchedule`).

Compiled scans are cached per built tracker and frame shape; compile time is measured apart (AOT
``lower().compile()``), decode time (the copy of the frames to the device) apart, and fps follows
the one rule of :mod:`jwnn.timing`.
"""
from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm.auto import tqdm

from jwnn import timing
from jwnn.clips.clip import Clip
from jwnn.errors import FrameError
from jwnn.timing import now
from jwnn.track import segment
from jwnn.track.config import TrackerConfig
from jwnn.track.sampling import FrameOf
from jwnn.track.tracker import DRASiWTracker, StepOutput, build, mask_shape, start

AXIS = "clips"  # the mesh axis the lanes are sharded over


def fetch(out):
    """A device pytree (a StepOutput, stacked or not) as numpy arrays (None fields stay None)."""
    return jax.device_get(out)


def stack_outputs(outs: list) -> StepOutput:
    """Per-frame host StepOutputs as one StepOutput, frame axis first; a field that was not computed
    (None) becomes an empty ``[T, 0]`` array, so every field has T rows."""
    n = len(outs)
    return StepOutput(*[np.zeros((n, 0), np.float32) if f[0] is None else np.stack(f) for f in zip(*outs)])


def join_first(first: StepOutput, rest: StepOutput, n: int) -> StepOutput:
    """Frame 0's host output ``first`` and the stacked outputs ``rest`` of frames 1..n-1, as one
    StepOutput of ``n`` rows (empty ``[n, 0]`` for fields not computed)."""
    def cat(a, b):
        if a is None:
            return np.zeros((n, 0), np.float32)
        return np.concatenate([np.asarray(a)[None], np.asarray(b)], 0)
    return StepOutput(*[cat(a, b) for a, b in zip(first, rest)])


# ----------------------------------------------------------------------------- host, a frame at a time
class Stepper:
    """One clip's compiled step driven from the host, frame by frame.

    ``Stepper.start(config, frame, box)`` builds the tracker, initialises it on frame 0 and compiles
    the step (one pure call on frame 0, discarded), all counted as ``compile_seconds``; then each
    :meth:`step` is one compiled call, timed, waiting for its box. ``first`` is frame 0's output,
    ``last`` the latest one (device arrays).
    """

    def __init__(self, trk: DRASiWTracker, state, compile_seconds: float):
        self.trk, self.state = trk, state
        self.first = self.last = trk.output(state)
        self.compile_seconds = compile_seconds
        self.step_seconds = 0.0
        self.decode_seconds = 0.0
        self.frames = 1

    @classmethod
    def start(cls, config, frame, box, outputs=None) -> "Stepper":
        t0 = timing.now()
        trk, state = start(config, frame, box, outputs)
        jax.block_until_ready(trk.output(state))
        jax.block_until_ready(trk.step(state, np.asarray(frame)))  # compile now (pure: nothing changes)
        return cls(trk, state, timing.now() - t0)

    def step(self, frame) -> StepOutput:
        """Step on ``frame``; returns the (device) StepOutput, its box ready."""
        t0 = timing.now()
        self.state, out = self.trk.step(self.state, frame)
        out.box.block_until_ready()  # one executable: every output is ready with the box
        self.step_seconds += timing.now() - t0
        self.frames += 1
        self.last = out
        return out

    def add_decode(self, seconds: float) -> None:
        self.decode_seconds += float(seconds)

    def run(self, n: int, frame_for: Callable, progress=None) -> "HostRun":
        """Step frames 1..n-1 of a clip: ``frame_for(i, last)`` gives frame ``i`` (``last``: the
        previous step's device StepOutput, so a hook can crop from it, as the follower does), timed
        as decoding; a :class:`~jwnn.errors.FrameError` there ends the run (``failure``).
        ``progress``: an optional tqdm-like bar over the frames. Returns the per-frame record."""
        outs, steps, decode = [self.first], [0.0], [0.0]
        failure = None
        for i in range(1, n):
            t0 = timing.now()
            try:
                frame = frame_for(i, self.last)
            except FrameError as e:
                failure = {"frame": i, "error": str(e)}
                break
            decode.append(timing.now() - t0)
            self.add_decode(decode[-1])
            before = self.step_seconds
            outs.append(self.step(frame))
            steps.append(self.step_seconds - before)
            if progress is not None:
                progress.update(1)
        return HostRun(outs, np.array(steps), np.array(decode), failure)


class HostRun(NamedTuple):
    """What :meth:`Stepper.run` stepped: per-frame device outputs and times (frame 0: the initial output, 0 s)."""

    outputs: list  # [T] StepOutput (device arrays); :func:`fetch` + :func:`stack_outputs` for numpy
    step_seconds: np.ndarray  # [T]
    decode_seconds: np.ndarray  # [T] (frame 0: 0, it is decoded before the Stepper starts)
    failure: dict | None  # {"frame": i, "error": ...} when frame i could not be read

    @property
    def timing(self) -> timing.Timing:
        return timing.Timing(self.frames, self.step_seconds, self.compile_seconds, self.decode_seconds, "host")


# ----------------------------------------------------------------------------- a whole clip as one scan
_SCANS: dict = {}


def _cached(key, make):
    """``(make(), compile seconds)``, kept in :data:`_SCANS` under ``key`` (the 16 latest; 0 s when cached)."""
    if key in _SCANS:
        return _SCANS[key], 0.0
    t0 = timing.now()
    made = make()
    if len(_SCANS) >= 16:
        _SCANS.pop(next(iter(_SCANS)))
    _SCANS[key] = made
    return made, timing.now() - t0


def _compiled_scan(trk: DRASiWTracker, state, frames, batched: bool):
    """``(executable, compile seconds)`` of the scan over ``frames`` (cached per tracker, shapes)."""

    # the step reads frame t in place (FrameOf): a scan over frames[t] copied each frame whole
    def run(s, fs):
        return jax.lax.scan(lambda st, t: trk.step(st, FrameOf(fs, t)), s, jnp.arange(fs.shape[0]))

    def run_batched(s, fs):  # [B, T, ...] frames: a scan over time of the batched step, clip axis first again
        b = fs.shape[0]
        s, outs = jax.lax.scan(lambda st, t: trk.batch_step(st, FrameOf(fs, jnp.full(b, t))), s,
                               jnp.arange(fs.shape[1]))
        return s, jax.tree.map(lambda a: jnp.swapaxes(a, 0, 1), outs)

    fn = run_batched if batched and trk.batch_step is not None else jax.vmap(run) if batched else run
    return _cached((trk, frames.shape, frames.dtype.str, batched), lambda: jax.jit(fn).lower(state, frames).compile())


def _check_frames(frames, ndim: int) -> np.ndarray:
    f = np.asarray(frames)
    if f.ndim != ndim or f.shape[-1] != 3 or f.dtype != np.uint8:
        what = "[T, H, W, 3]" if ndim == 4 else "[B, T, H, W, 3]"
        raise ValueError(f"the scan path takes uint8 RGB frames {what}; got {f.dtype} {f.shape}")
    if f.shape[ndim - 4] < 1:
        raise ValueError("the scan path needs at least one frame")
    return f


class ScanRun(NamedTuple):
    """What :func:`scan_clip` / :func:`scan_clips` return (numpy)."""

    outputs: StepOutput  # every field [T, ...] ([B, T, ...] batched); frame 0 is the initial output
    state: object  # the last TrackerState (device)
    timing: timing.Timing  # batched: the whole batch (clips = B)
    retina: tuple


def _tracker_for(config, boxes, grid, outputs) -> DRASiWTracker:
    if grid is None:
        grids = {config.retina_for(b[2:]) for b in np.asarray(boxes, np.float64).reshape(-1, 4)}
        if len(grids) != 1:
            raise ValueError(f"scan_clips batches clips of one retina grid; these first boxes give {sorted(grids)} "
                             "(pass grid=(h, w), or group them by grid: jwnn.evaluate.batch.plan_groups)")
        grid = grids.pop()
    return build(config, tuple(grid), outputs)


def _to_device(frames) -> tuple:
    """``(frames on the device, the seconds that took)``: the scan path's decode time."""
    t0 = timing.now()
    on = jax.device_put(frames)
    on.block_until_ready()
    return on, timing.now() - t0


def _scan(trk, state, first, rest_frames, T, clips, compile_s) -> tuple:
    rest, decode_s = _to_device(rest_frames)
    exe, c = _compiled_scan(trk, state, rest, rest.ndim == 5)
    t0 = timing.now()
    state, outs = exe(state, rest)
    outs = jax.block_until_ready(outs)
    step_s = timing.now() - t0
    return state, fetch(first), fetch(outs), timing.Timing(T, step_s, compile_s + c, decode_s, "scan", clips)


# ----------------------------------------------------------------------------- the segmenter as a stream of its own
SEG_CHUNKS = 4  # the two-stream scan cuts a clip into this many chunks: the segmenter masks chunk k
# while the tracker steps chunk k + 1


def _ranged(body, n: int, t0, length: int, carry, out_shape):
    """``body(carry, t) -> (carry, out)`` for ``t = t0 .. min(t0 + length, n) - 1`` (a loop of a traced
    length), the outs stacked in ``[length, ...]`` buffers of ``out_shape`` (rows past the clip's last
    frame stay zero), so every chunk is one compiled shape. (A scan over ``length`` steps, each gated
    by a ``cond`` on ``t < n``, passed the whole state through the cond: the box tracker's chunks
    were 1.12x one whole-clip scan on otb_Crossing, 1.03-1.05x on bmx-trees and blackswan; this
    way 1.04x and 1.01-1.06x, paired medians.)"""
    bufs = jax.tree.map(lambda a: jnp.zeros((length, *a.shape), a.dtype), out_shape)

    def one(t, cb):
        c, o = body(cb[0], t)
        return c, jax.tree.map(lambda b, x: jax.lax.dynamic_update_index_in_dim(b, x, t - t0, 0), cb[1], o)

    return jax.lax.fori_loop(t0, jnp.minimum(t0 + length, n), one, (carry, bufs))


def _compiled_streams(box_trk: DRASiWTracker, cells: int, threshold: float, state, model, frames, chunk: int):
    """``((tracker chunk, segmenter chunk) executables, compile seconds)`` of the two-stream scan
    (cached per tracker, segmenter, shapes): the box tracker's steps of frames ``t0 .. t0 + chunk - 1``
    from a state, and the segmenter's (:func:`jwnn.track.segment.follow`) on those frames and their
    boxes from a model."""
    n = frames.shape[0]

    def track_chunk(s, fs, start):  # traced only when compiled (not on a cached call)
        out_shape = jax.eval_shape(lambda st: box_trk.step(st, FrameOf(fs, start))[1], s)
        return _ranged(lambda st, t: box_trk.step(st, FrameOf(fs, t)), n, start, chunk, s, out_shape)

    def segment_chunk(m, fs, hw, boxes, learned, start):
        def body(mm, t):
            mask, mm = segment.follow(mm, FrameOf(fs, t), boxes[t - start], hw, cells, threshold, learned[t - start])
            return mm, mask
        return _ranged(body, n, start, chunk, m, jax.ShapeDtypeStruct((cells, cells), jnp.bool_))

    def make():
        start = jnp.int32(0)
        boxes = jax.ShapeDtypeStruct((chunk, 4), jnp.float32)
        learned = jax.ShapeDtypeStruct((chunk,), jnp.bool_)
        return (jax.jit(track_chunk).lower(state, frames, start).compile(),
                jax.jit(segment_chunk).lower(model, frames, state.frame_hw, boxes, learned, start).compile())

    return _cached((box_trk, cells, threshold, frames.shape, frames.dtype.str, chunk), make)


def _scan_streams(box_trk, cells: int, threshold: float, state, first, rest_frames, T, compile_s) -> tuple:
    """:func:`_scan` with the segmenter as a stream of its own: the box tracker's scan in
    :data:`SEG_CHUNKS` chunks, each chunk's masks made from its boxes on a second thread while the
    tracker steps the next chunk. One clip's scan keeps about one core busy, so the segmenter's
    work runs beside it on another; the masks and the model are those of the segmenter inside the
    step, bit for bit (nothing the tracker does reads the segmenter). ``state.seg``: the
    segmenter's first model (the state is the full tracker's; the box tracker's has ``seg=()``)."""
    rest, decode_s = _to_device(rest_frames)
    n = T - 1
    chunk = -(-n // SEG_CHUNKS)
    model, state = state.seg, state._replace(seg=())
    (tex, sex), c = _compiled_streams(box_trk, cells, threshold, state, model, rest, chunk)
    held, hw = {"model": model}, state.frame_hw  # (not the later chunks' state: it would wait for them)

    def masks_of(out, start):  # the segmenter's chunks run one after the other on one thread
        held["model"], masks = sex(held["model"], rest, hw, out.box, out.learned, start)
        return jax.block_until_ready(masks)

    t0 = timing.now()
    outs, pending = [], []
    with ThreadPoolExecutor(max_workers=1) as pool:
        for k in range(-(-n // chunk)):  # SEG_CHUNKS chunks, or fewer when the last would be empty
            start = jnp.int32(k * chunk)
            state, out = tex(state, rest, start)
            outs.append(out)
            pending.append(pool.submit(masks_of, out, start))
        masks = [p.result() for p in pending]
    outs = jax.block_until_ready(outs)
    model = jax.block_until_ready(held["model"])
    step_s = timing.now() - t0
    cat = lambda *xs: None if xs[0] is None else np.concatenate([np.asarray(x) for x in xs])[:n]
    outs = StepOutput(*[cat(*f) for f in zip(*outs)])._replace(mask=cat(*masks))
    return (state._replace(seg=model), fetch(first), outs,
            timing.Timing(T, step_s, compile_s + c, decode_s, "scan"))


def usable_cores() -> int:
    """CPU cores this process may run on (its affinity mask; ``os.cpu_count()`` where there is none)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def scan_clip(config, frames, box, outputs=None, grid=None, frame_hw=None, streams: bool | None = None) -> ScanRun:
    """Track frames ``[T, H, W, 3]`` from ``box`` on frame 0, frames 1..T-1 as one ``lax.scan``.

    ``grid``: the retina grid (default ``config.retina_for(box)``); ``frame_hw``: the real frame
    size when the frames are padded (:func:`jwnn.evaluate.batch.pad_into`). ``streams``: run the
    pixel-colour segmenter (the mask) as a stream of its own on a second core, behind the tracker
    (:func:`_scan_streams`; the same outputs bit for bit); default: when the mask is asked for and
    a second core is free."""
    frames = _check_frames(frames, 4)
    T = frames.shape[0]
    t0 = timing.now()
    if grid is None:
        trk, state = start(config, frames[0], box, outputs)
    else:
        trk = build(config, tuple(grid), outputs)
        state = trk.init(frames[0], np.asarray(box, np.float32), frame_hw)
    first = trk.output(state)
    jax.block_until_ready(first)
    if streams is None:  # a second core is free (see scan_clips: one clip's scan keeps about one busy)
        streams = usable_cores() >= 2
    if streams and trk.seg_cells and T > SEG_CHUNKS:  # the step's mask is the segmenter's
        box_trk = build(config, trk.retina, trk.outputs - {"mask"})
        state, first, outs, t = _scan_streams(box_trk, trk.seg_cells, config.mask_posterior, state, first,
                                              frames[1:], T, timing.now() - t0)
    else:
        state, first, outs, t = _scan(trk, state, first, frames[1:], T, 1, timing.now() - t0)
    return ScanRun(join_first(first, outs, T), state, t, trk.retina)


def scan_clips(config, frames, boxes, outputs=None, grid=None, frame_hw=None, lanes: int | None = None,
               threads: int | None = None) -> ScanRun:
    """``B`` clips ``[B, T, H, W, 3]`` from ``boxes [B, 4]``, through one compiled scan.

    The clips share one compiled step: their first boxes must give the same retina grid
    (``config.retina_for``) unless ``grid`` is given (each clip's cells are then its box / grid, as in
    :mod:`jwnn.evaluate.batch`); ``frame_hw [B, 2]``: each clip's real frame size when the frames
    are padded to one size.

    Scheduling. By default (``lanes=None``) each clip is its own scan, the one :func:`scan_clip`
    runs, and ``threads`` of them (default :func:`usable_cores`) run at once: one clip's scan keeps
    about one core busy (CPU time / wall time 0.99), and XLA runs executions from several threads
    concurrently (the GIL is released while one runs), so a free second core tracks a second clip.
    Each clip's outputs are those of the clip alone, bit for bit; ``timing.step_seconds`` is the wall
    time of the concurrent scans (the frames go to the device and the clips are initialised
    before). ``lanes=L`` instead ``vmap``-s the scan over chunks of ``L`` clips, run one after the
    other (the last chunk is filled up with copies of its first clip, whose results are dropped);
    each clip is tracked as alone on the same grid, bit for bit, with the paper preset and the default
    (all 16 of bench_batch.py's shared clips with ``lanes=2, 4, 16``). That holds because no float
    in the step is rounded in a way that depends on the compilation: grey's weighted sum has its
    products rounded apart (:func:`jwnn.encode.base.grey`; it was contracted into fused multiply-adds
    in the single clip's step and not under ``vmap``, and a census bit at a tie flipped), and the
    default's score maps sum the RAMs' scores in fixed point (:func:`jwnn.track.memory.fixed_scores`;
    a float sum was reduced in another order under a wider ``vmap``), and the scale probes' sizes
    are rounded apart before the offset of their box is taken (the single clip's step had contracted
    ``size - size * factor`` into a fused multiply-add, a 16-wide ``vmap`` with every output had not:
    the lane scheduler of :mod:`jwnn.evaluate.batch`, whose batch on 4 devices was 3e-5 px from the
    batch on 1). On 2 cores the
    vmapped chunks are slower than the clips one after the other (bench_batch.py).
    """
    frames = _check_frames(frames, 5)
    B, T = frames.shape[:2]
    boxes = np.asarray(boxes, np.float32).reshape(B, 4)
    hw = np.tile(np.float32(frames.shape[2:4]), (B, 1)) if frame_hw is None else np.asarray(frame_hw, np.float32)
    t0 = timing.now()
    trk = _tracker_for(config, boxes, grid, outputs)
    compile_s = timing.now() - t0
    if lanes is None:
        return _concurrent_scans(trk, frames, boxes, hw, threads or usable_cores(), compile_s)
    L = max(1, min(int(lanes), B))
    per_clip, total, state = [], timing.Timing(T, 0.0, 0.0, 0.0, "scan", 0), None
    for a in range(0, B, L):
        idx = list(range(a, min(a + L, B)))
        idx += [idx[0]] * (L - len(idx))  # a full chunk: one compiled shape
        t0 = timing.now()
        state, first = _vinit(trk)(frames[idx, 0], boxes[idx], hw[idx])
        jax.block_until_ready(first)
        state, first, outs, t = _scan(trk, state, first, frames[idx, 1:], T, min(L, B - a), timing.now() - t0)
        total = total._replace(step_seconds=total.step_seconds + t.step_seconds,  # fillers included: real time
                               compile_seconds=total.compile_seconds + t.compile_seconds,
                               decode_seconds=total.decode_seconds + t.decode_seconds, clips=total.clips + t.clips)
        per_clip += [join_first(jax.tree.map(lambda x: x[k], first), jax.tree.map(lambda x: x[k], outs), T)
                     for k in range(t.clips)]
    stacked = StepOutput(*[np.stack(f) for f in zip(*per_clip)])
    return ScanRun(stacked, state, total._replace(compile_seconds=total.compile_seconds + compile_s), trk.retina)


def _concurrent_scans(trk, frames, boxes, hw, threads: int, compile_s: float) -> ScanRun:
    """Each clip as its own scan (:func:`scan_clip`'s executable), ``threads`` clips at a time.

    In three phases, so that the step time holds stepping alone: every clip's frames to the device
    (decode), every clip's init and the compilation (compile), then the scans, concurrently (step:
    the wall time of that phase)."""
    B, T = frames.shape[:2]
    t0 = timing.now()
    rest = jax.block_until_ready([jax.device_put(frames[k, 1:]) for k in range(B)])
    decode_s = timing.now() - t0
    t0 = timing.now()
    states = [trk.init(frames[k, 0], boxes[k], hw[k]) for k in range(B)]
    firsts = fetch([trk.output(s) for s in states])
    exe, _ = _compiled_scan(trk, states[0], rest[0], False)
    compile_s += timing.now() - t0
    run = lambda k: jax.block_until_ready(exe(states[k], rest[k]))
    t0 = timing.now()
    with ThreadPoolExecutor(max_workers=max(1, min(int(threads), B))) as pool:
        runs = list(pool.map(run, range(B)))
    step_s = timing.now() - t0
    per_clip = [join_first(first, fetch(outs), T) for first, (_, outs) in zip(firsts, runs)]
    states = jax.tree.map(lambda *xs: jnp.stack(xs), *[r[0] for r in runs])
    total = timing.Timing(T, step_s, compile_s, decode_s, "scan", B)
    return ScanRun(StepOutput(*[np.stack(f) for f in zip(*per_clip)]), states, total, trk.retina)


_VINITS: dict = {}


def _vinit(trk):
    """``vmap``-ed ``init`` + frame 0's output of a built tracker (cached)."""
    if trk not in _VINITS:
        _VINITS[trk] = jax.jit(jax.vmap(lambda f, b, hw: (lambda s: (s, trk.output(s)))(trk.init(f, b, hw))))
    return _VINITS[trk]


def in_memory(clip) -> bool:
    """True when ``clip``'s frames are one uint8 array ``[T, H, W, 3]`` (the scan path can take them)."""
    f = clip.frames
    return isinstance(f, np.ndarray) and f.ndim == 4 and f.shape[-1] == 3 and f.dtype == np.uint8


# ----------------------------------------------------------------------------- many clips in lanes
@dataclass
class Group:
    """One compiled batch: a tracker name (results folder), a config, a retina grid and its clips."""

    name: str
    config: TrackerConfig
    retina: tuple  # (h, w) cells
    clips: list  # indices into the clip list
    grid: str = "exact"
    lanes: int = 0  # parallel lanes (a multiple of the device count); each tracks clips in turn
    compile_seconds: float = 0.0
    init_seconds: float = 0.0
    step_seconds: float = 0.0
    frames: int = 0
    error: str | None = None


class BatchClipResult(NamedTuple):
    """One clip's track from a batched run."""

    boxes: np.ndarray  # [T, 4]
    mi_centres: np.ndarray  # [T, 2]
    seconds: float  # this clip's share of the group's step time (compilation excluded)
    group: Group
    cells: np.ndarray | None = None  # [T, h, w] bool object masks over the box (tracker.mask_shape)



# ----------------------------------------------------------------------------- compiled group functions
def _mesh(devices) -> Mesh:
    return Mesh(np.array(list(devices)), (AXIS,))


_COMPILED: dict = {}


def _compiled(group: Group, mesh: Mesh):
    """``(tracker, vinit, vstep, sharding)`` for a group's config and grid on ``mesh`` (cached, so a
    second run with the same settings reuses the compilation)."""
    key = (group.config, tuple(group.retina), tuple(mesh.devices.flat))
    if key not in _COMPILED:
        if len(_COMPILED) >= 32:
            _COMPILED.pop(next(iter(_COMPILED)))
        _COMPILED[key] = _make_compiled(group, mesh)
    return _COMPILED[key]


def _make_compiled(group: Group, mesh: Mesh):
    trk = build(group.config, group.retina)
    sh = NamedSharding(mesh, PartitionSpec(AXIS))
    cells = lambda o: o.mask  # [h, w] the step's object mask in retina cells

    def init1(frame, box, hw):
        state = trk.init(frame, box, hw)
        o = trk.output(state)
        return state, o.box, o.mi_centre, cells(o)

    def step1(state, frame, m):
        new, o = trk.step(state, frame)
        kept = jax.tree_util.tree_map(lambda a, b: jnp.where(m, a, b), new, state)
        return kept, o.box, o.mi_centre, cells(o)

    def select1(m, a, b):
        return jax.tree_util.tree_map(lambda x, y: jnp.where(m, x, y), a, b)

    vinit = jax.jit(jax.vmap(init1), in_shardings=(sh, sh, sh), out_shardings=sh)
    vstep = jax.jit(jax.vmap(step1), in_shardings=(sh, sh, sh), out_shardings=sh)
    vselect = jax.jit(jax.vmap(select1), in_shardings=(sh, sh, sh), out_shardings=sh)
    return trk, vinit, vstep, vselect, sh


# ----------------------------------------------------------------------------- the lockstep run
def pad_into(dst: np.ndarray, frame: np.ndarray) -> None:
    """Copy ``frame [h, w, 3]`` into ``dst [H, W, 3]``, repeating its last row and column (edge
    padding): the tracker clamps reads to the array, so a padded frame reads exactly what the real
    one reads alone, and a clip batched with larger frames is tracked as it is alone."""
    h, w = frame.shape[:2]
    dst[:h, :w] = frame
    if w < dst.shape[1]:
        dst[:h, w:] = frame[:, w - 1 : w]
    if h < dst.shape[0]:
        dst[h:] = dst[h - 1 : h]


def lane_count(lengths: Sequence[int], devices: int, lanes: int | None = None) -> int:
    """Lanes of a group: ``lanes`` if given, else enough that the longest clip bounds the run time
    (``ceil(sum / max)``, at most one per clip); rounded up to a multiple of the device count."""
    n = len(lengths)
    if lanes is None:
        lanes = min(n, max(1, math.ceil(sum(lengths) / max(lengths))))
    lanes = max(1, min(int(lanes), n))
    return -(-lanes // devices) * devices


@dataclass
class GroupRun:
    """A group while it runs: its compiled functions, lane schedule, padded frame size, per-clip
    outputs ``{clip: (boxes [T, 4], MI centres [T, 2], cells [T, h, w])}`` and step-time shares."""

    g: Group
    comp: tuple  # (tracker, vinit, vstep, vselect, sharding) of :func:`_compiled`
    lanes: "LaneSchedule"
    H: int
    W: int
    out: dict
    share: dict  # {clip: seconds of the group's step time}
    state: object = None  # the lanes' TrackerState (device, sharded)
    stepped: bool = False  # the step has compiled (its first call was timed as compilation)
    reported: set = field(default_factory=set)  # clips whose failure was reported
    frames: np.ndarray | None = None  # [lanes, H, W, 3] host buffer, refilled every step


class LaneSchedule:
    """Which clip and frame each lane of a group works on; a lane takes the next clip of the queue
    (longest first) when its clip ends or fails."""

    def __init__(self, order, n_lanes, lengths):
        self.queue = list(order)
        self.lengths = lengths
        self.clip = [-1] * n_lanes
        self.t = [0] * n_lanes
        for k in range(n_lanes):
            self.refill(k)

    def refill(self, k):
        self.clip[k] = self.queue.pop(0) if self.queue else -1
        self.t[k] = 0

    def current(self):
        return list(zip(self.clip, self.t))

    def advance(self, failed):
        for k, ci in enumerate(self.clip):
            if ci < 0:
                continue
            self.t[k] += 1
            if self.t[k] >= self.lengths[ci] or ci in failed:
                self.refill(k)

    def drop_failed(self, failed):
        for k, ci in enumerate(self.clip):
            while self.clip[k] >= 0 and self.clip[k] in failed:
                self.refill(k)

    @property
    def busy(self):
        return any(ci >= 0 for ci in self.clip)


def run_lanes(
    clips: Sequence[Clip],
    groups: Sequence[Group],
    *,
    devices=None,
    lanes: int | None = None,
    progress: bool = True,
    on_done: Callable[[Group, int, BatchClipResult], None] | None = None,
    on_fail: Callable[[Group, int, BaseException | str], None] | None = None,
    threads: int | None = None,
) -> dict[tuple[str, str], BatchClipResult]:
    """Run every group in lockstep; returns ``{(group.name, clip.name): result}``.

    Each group has :func:`lane_count` lanes (``lanes`` overrides); a lane tracks its clips one after
    the other, so clips of different lengths keep the lanes busy (a new clip is initialised in its
    lane while the others step). ``on_done(group, clip_index, result)`` is called as soon as a clip's
    last frame is tracked; ``on_fail(group, clip_index, error)`` when a clip fails (a frame does not
    decode, or its group does not compile or run); the other clips go on.
    """
    devices = list(jax.local_devices() if devices is None else devices)
    mesh = _mesh(devices)
    nd = len(devices)
    lengths = [len(c) for c in clips]
    failed: dict[int, BaseException] = {}
    results: dict[tuple[str, str], BatchClipResult] = {}
    live = []
    for g in groups:
        if not g.clips:
            continue
        order = sorted(g.clips, key=lambda ci: -lengths[ci])
        L = lane_count([lengths[ci] for ci in g.clips], nd, lanes)
        g.lanes = L
        try:
            comp = _compiled(g, mesh)
        except Exception as e:  # noqa: BLE001
            g.error = f"{type(e).__name__}: {e}"
            for ci in g.clips:
                on_fail and on_fail(g, ci, e)
            continue
        H = max(clips[ci].frame_shape[0] for ci in g.clips)
        W = max(clips[ci].frame_shape[1] for ci in g.clips)
        out = {ci: (np.full((lengths[ci], 4), np.nan), np.full((lengths[ci], 2), np.nan),
                    np.zeros((lengths[ci], *mask_shape(g.config, g.retina)), bool)) for ci in g.clips}
        live.append(GroupRun(g, comp, LaneSchedule(order, L, lengths), H, W, out, {ci: 0.0 for ci in g.clips}))
    if not live:
        return results

    def decode(ci, t):
        if ci in failed:
            return None
        try:
            return clips[ci].frame(t)
        except Exception as e:  # noqa: BLE001
            return e

    def requests():
        return sorted({(ci, t) for L in live if L.g.error is None for ci, t in L.lanes.current() if ci >= 0})

    def report_fail(ci, e):
        for L in live:
            g = L.g
            if ci in L.out and g.error is None and ci not in L.reported:
                L.reported.add(ci)
                on_fail and on_fail(g, ci, e)

    pool = ThreadPoolExecutor(max_workers=threads or min(4, os.cpu_count() or 1))
    pending = {r: pool.submit(decode, *r) for r in requests()}
    bar = tqdm(total=sum(lengths[ci] for L in live for ci in L.g.clips), desc="batch", unit="frame",
               disable=not progress)
    dummy_box = np.array([0, 0, 8, 8], np.float32)
    try:
        while any(L.lanes.busy and L.g.error is None for L in live):
            frames = {}
            for r, f in pending.items():
                fr = f.result()
                if isinstance(fr, BaseException):
                    failed[r[0]] = fr
                    report_fail(r[0], fr)
                elif fr is not None:
                    frames[r] = fr
            for L in live:
                L.lanes.drop_failed(failed)
            missing = [r for r in requests() if r not in frames]  # lanes that moved to a new clip
            for r in missing:
                fr = decode(*r)
                if isinstance(fr, BaseException):
                    failed[r[0]] = fr
                    report_fail(r[0], fr)
                elif fr is not None:
                    frames[r] = fr
            cur = {id(L): L.lanes.current() for L in live}
            for L in live:  # advance now, so the next frames decode while this step runs
                L.lanes.advance(failed)
            pending = {r: pool.submit(decode, *r) for r in requests()}
            for L in live:
                g = L.g
                if g.error is not None:
                    continue
                trk, vinit, vstep, vselect, sh = L.comp
                lane = cur[id(L)]
                n = len(lane)
                if L.frames is None:  # one host buffer per group, refilled every step
                    L.frames = np.zeros((n, L.H, L.W, 3), np.uint8)
                batch = L.frames  # idle lanes keep stale pixels: they are masked
                new = np.zeros(n, bool)
                run = np.zeros(n, bool)
                for k, (ci, t) in enumerate(lane):
                    fr = frames.get((ci, t)) if ci >= 0 else None
                    if fr is None or ci in failed:
                        continue
                    pad_into(batch[k], fr)
                    (new if t == 0 else run)[k] = True
                if not (new.any() or run.any()):
                    continue
                try:
                    box = np.zeros((n, 4))
                    mi = np.zeros((n, 2))
                    cm = np.zeros((n, *mask_shape(g.config, g.retina)), bool)
                    if run.any():
                        t0 = now()
                        state, b, m, c = vstep(L.state, batch, run)
                        b, m, c = np.asarray(b), np.asarray(m), np.asarray(c)
                        dt = now() - t0
                        if not L.stepped:  # compiled on this call: time a second (pure) call
                            L.stepped = True
                            g.compile_seconds += dt
                            t0 = now()
                            jax.block_until_ready(vstep(L.state, batch, run))
                            dt = now() - t0
                        g.step_seconds += dt
                        g.frames += int(run.sum())
                        for k in np.flatnonzero(run):
                            L.share[lane[k][0]] += dt / run.sum()
                        box[run], mi[run], cm[run] = b[run], m[run], c[run]
                        L.state = state
                    if new.any():
                        t0 = now()
                        b0 = np.stack([clips[ci].first_box if ok else dummy_box
                                       for (ci, _), ok in zip(lane, new)]).astype(np.float32)
                        hw = np.array([clips[ci].frame_shape if ok else (L.H, L.W)
                                       for (ci, _), ok in zip(lane, new)], np.float32)
                        s0, b, m, c = vinit(batch, b0, hw)
                        L.state = s0 if L.state is None else vselect(new, s0, L.state)
                        b, m, c = np.asarray(b), np.asarray(m), np.asarray(c)
                        box[new], mi[new], cm[new] = b[new], m[new], c[new]
                        g.init_seconds += now() - t0
                except Exception as e:  # noqa: BLE001 - the group fails, the others go on
                    g.error = f"{type(e).__name__}: {e}"
                    for ci in g.clips:
                        if ci not in failed and (g.name, clips[ci].name) not in results:
                            on_fail and on_fail(g, ci, e)
                    continue
                active = new | run
                bar.update(int(active.sum()))
                for k in np.flatnonzero(active):
                    ci, t = lane[k]
                    L.out[ci][0][t] = box[k]
                    L.out[ci][1][t] = mi[k]
                    L.out[ci][2][t] = cm[k]
                    if t == lengths[ci] - 1:
                        r = BatchClipResult(L.out[ci][0], L.out[ci][1], float(L.share[ci]), g,
                                            L.out[ci][2])
                        results[(g.name, clips[ci].name)] = r
                        on_done and on_done(g, ci, r)
    finally:
        for f in pending.values():
            f.cancel()
        pool.shutdown(wait=True)
        bar.close()
    return results

