"""Run the DRASiW tracker over a whole clip (host loop over frames, compiled step)."""
from __future__ import annotations

import time
from typing import NamedTuple

import jax
import numpy as np
from tqdm.auto import tqdm

from jwnn.clips.clip import Clip
from jwnn.errors import FrameError
from jwnn.track.config import TrackerConfig
from jwnn.track.tracker import StepOutput, start


class TrackResult(NamedTuple):
    """Per-frame outputs of a tracked clip (numpy, frame axis first) plus timings."""

    outputs: StepOutput  # every field stacked over frames: box [T, 4], mental [T, h, w], ...
    step_seconds: np.ndarray  # [T] time inside the tracker per frame (frame 0: init), decode excluded
    decode_seconds: np.ndarray  # [T] time to read/decode each frame
    compile_seconds: float  # first-call compilation of init + step (not in step_seconds)
    config: TrackerConfig
    retina: tuple
    failure: dict | None = None  # {"frame": i, "error": message} when frame i could not be read

    @property
    def frames(self) -> int:
        """Frames tracked: ``len(clip)``, or the index of the frame that failed."""
        return len(self.step_seconds)

    @property
    def boxes(self) -> np.ndarray:
        return self.outputs.box

    @property
    def fps(self) -> float:
        """Frames per second inside the tracker (decode and compilation excluded)."""
        return float(len(self.step_seconds) / max(self.step_seconds.sum(), 1e-12))

    @property
    def end_to_end_fps(self) -> float:
        total = self.step_seconds.sum() + self.decode_seconds.sum()
        return float(len(self.step_seconds) / max(total, 1e-12))


IMAGE_FIELDS = ("mental", "retina", "response_map", "support")


def track(clip: Clip, config: TrackerConfig | None = None, progress: bool = True, keep_images: bool = True) -> TrackResult:
    """Track ``clip`` from its first box. Frame 0's output is the given box and the first memory.

    A frame after frame 0 that cannot be read (:class:`~jwnn.errors.FrameError`) ends the track
    there: the result holds the frames before it and ``failure = {"frame": i, "error": ...}``.
    ``keep_images=False`` drops the per-frame mental images, retinas and response maps (memory);
    those fields are then empty arrays ``[T, 0]``.
    """
    config = config or TrackerConfig()
    n = len(clip)
    t0 = time.perf_counter()
    frame = clip.frame(0)
    decode = [time.perf_counter() - t0]
    tc = time.perf_counter()
    trk, state = start(config, frame, clip.first_box)
    first = trk.output(state)
    jax.block_until_ready(first)
    compile_s = time.perf_counter() - tc
    keep = (lambda o: o) if keep_images else (lambda o: o._replace(**{f: None for f in IMAGE_FIELDS}))
    outs = [keep(first)]  # device arrays; fetched to the host once, at the end
    steps = [0.0]
    bar = tqdm(range(1, n), desc=f"drasiw {clip.name}", unit="frame", disable=not progress, leave=False)
    failure = None
    for i in bar:
        t0 = time.perf_counter()
        try:
            frame = clip.frame(i)
        except FrameError as e:
            failure = {"frame": i, "error": str(e)}
            break
        decode.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        state, out = trk.step(state, frame)
        out.box.block_until_ready()  # one executable: every output is ready with the box
        dt = time.perf_counter() - t0
        if i == 1:  # the first step compiles: count it as compilation, time a second call instead
            compile_s += dt
            t0 = time.perf_counter()
            trk.step(state, frame)[1].box.block_until_ready()
            dt = time.perf_counter() - t0
        steps.append(dt)
        outs.append(keep(out))
    bar.close()
    n = len(steps)
    steps[0] = steps[1] if n > 1 else 0.0  # init costs about one step
    host = jax.device_get(outs)
    stacked = StepOutput(*[np.zeros((n, 0), np.float32) if f[0] is None else np.stack(f) for f in zip(*host)])
    return TrackResult(stacked, np.array(steps), np.array(decode), compile_s, config, trk.retina, failure)


def summarize(result: TrackResult, clip: Clip) -> dict:
    """The metrics of DESIGN.md for a tracked clip (TE from the MI centre), plus fps."""
    from jwnn import metrics

    if result.frames < len(clip):  # the track ended at a frame that could not be read
        clip = clip.subclip(0, result.frames)
    out = metrics.summarize(result.boxes, clip.boxes, clip.valid, radius=metrics.SR_RADIUS,
                            mi_centres=result.outputs.mi_centre, seconds=result.step_seconds)
    out["te_robust"] = float(np.nanmean(np.where(
        clip.valid, metrics.point_error(result.outputs.mi_centre_robust, clip.boxes), np.nan)))
    out["end_to_end_fps"] = result.end_to_end_fps
    return out
