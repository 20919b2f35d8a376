"""The one way from frames to the compiled DRASiW step: on the host a frame at a time, or a whole clip
(or a batch of clips) as one compiled ``lax.scan``.

- :class:`Stepper`: one clip driven from the host, one step call a frame (streams, video files,
  cameras, host filters such as GrabCut, the follower that crops each frame from the last output).
  It compiles the step before the first frame, so every :meth:`Stepper.step` is timed without
  compilation, and keeps the :class:`~jwnn.timing.Timing` of the clip.
- :func:`scan_clip`: frames already in memory ``[T, H, W, 3]``, the whole clip as one ``lax.scan``
  over the step: no host round trip a frame; the same boxes bit for bit as the host loop
  (tests/test_engine.py).
- :func:`scan_clips`: ``B`` clips of one frame size, length and retina grid, the scan ``vmap``-ed over
  the clip axis: the same boxes as each clip alone.

Compiled scans are cached per built tracker and frame shape; compile time is measured apart (AOT
``lower().compile()``), decode time (the copy of the frames to the device) apart, and fps follows
the one rule of :mod:`jwnn.timing`.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import numpy as np

from jwnn import timing
from jwnn.errors import FrameError
from jwnn.track.tracker import DRASiWTracker, StepOutput, build, start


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


def _compiled_scan(trk: DRASiWTracker, state, frames, batched: bool):
    """``(executable, compile seconds)`` of the scan over ``frames`` (cached per tracker, shapes)."""
    key = (trk, frames.shape, frames.dtype.str, batched)
    if key in _SCANS:
        return _SCANS[key], 0.0
    t0 = timing.now()

    def run(s, fs):
        return jax.lax.scan(trk.step, s, fs)

    fn = jax.vmap(run) if batched else run
    exe = jax.jit(fn).lower(state, frames).compile()
    if len(_SCANS) >= 16:
        _SCANS.pop(next(iter(_SCANS)))
    _SCANS[key] = exe
    return exe, timing.now() - t0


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


def _scan(trk, state, first, rest_frames, T, clips, compile_s) -> tuple:
    t0 = timing.now()
    rest = jax.device_put(rest_frames)
    rest.block_until_ready()
    decode_s = timing.now() - t0
    exe, c = _compiled_scan(trk, state, rest, rest.ndim == 5)
    t0 = timing.now()
    state, outs = exe(state, rest)
    outs = jax.block_until_ready(outs)
    step_s = timing.now() - t0
    return state, fetch(first), fetch(outs), timing.Timing(T, step_s, compile_s + c, decode_s, "scan", clips)


def scan_clip(config, frames, box, outputs=None, grid=None, frame_hw=None) -> ScanRun:
    """Track frames ``[T, H, W, 3]`` from ``box`` on frame 0, frames 1..T-1 as one ``lax.scan``.

    ``grid``: the retina grid (default ``config.retina_for(box)``); ``frame_hw``: the real frame
    size when the frames are padded (:func:`jwnn.evaluate.batch.pad_into`)."""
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
    state, first, outs, t = _scan(trk, state, first, frames[1:], T, 1, timing.now() - t0)
    return ScanRun(join_first(first, outs, T), state, t, trk.retina)


def scan_clips(config, frames, boxes, outputs=None, grid=None, frame_hw=None, lanes: int | None = None) -> ScanRun:
    """``B`` clips ``[B, T, H, W, 3]`` from ``boxes [B, 4]``: the scan ``vmap``-ed over clips.

    The clips share one compiled step: their first boxes must give the same retina grid
    (``config.retina_for``) unless ``grid`` is given (each clip's cells are then its box / grid, as in
    :mod:`jwnn.evaluate.batch`); ``frame_hw [B, 2]``: each clip's real frame size when the frames
    are padded to one size. ``lanes``: clips per vmapped scan (default all ``B``); the clips run in
    chunks of ``lanes`` one after the other through one compiled scan (the last chunk is filled up
    with copies of its first clip, whose results are dropped), which keeps the memories of a chunk
    in the CPU's caches. Each clip is tracked as alone on the same grid (bit for bit with integer
    counts, the paper preset; the default's float scores may be summed in another order under vmap).
    """
    frames = _check_frames(frames, 5)
    B, T = frames.shape[:2]
    boxes = np.asarray(boxes, np.float32).reshape(B, 4)
    hw = np.tile(np.float32(frames.shape[2:4]), (B, 1)) if frame_hw is None else np.asarray(frame_hw, np.float32)
    L = B if lanes is None else max(1, min(int(lanes), B))
    t0 = timing.now()
    trk = _tracker_for(config, boxes, grid, outputs)
    compile_s = timing.now() - t0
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
