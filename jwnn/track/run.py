"""Run the DRASiW tracker over a whole clip: one compiled ``lax.scan`` when its frames are in memory, a host
loop over frames otherwise (:mod:`jwnn.track.engine` drives both)."""
from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np
from tqdm.auto import tqdm

from jwnn.clips.clip import Clip
from jwnn.track.config import TrackerConfig
from jwnn.timing import Timing, now
from jwnn.track import engine
from jwnn.track.tracker import ALL_OUTPUTS, StepOutput, as_outputs


class TrackResult(NamedTuple):
    """Per-frame outputs of a tracked clip (numpy, frame axis first) plus timings (:mod:`jwnn.timing`)."""

    outputs: StepOutput  # every field stacked over frames: box [T, 4], mental [T, h, w], ... ([T, 0]: not computed)
    step_seconds: np.ndarray  # [T] time stepping each frame (frame 0: 0, it is not stepped; the scan
    #                            path: its time shared equally by frames 1..T-1), compile and decode excluded
    decode_seconds: np.ndarray  # [T] time to read/decode each frame
    compile_seconds: float  # building, initialising and compiling (not in step_seconds)
    config: TrackerConfig
    retina: tuple
    failure: dict | None = None  # {"frame": i, "error": message} when frame i could not be read
    path: str = "host"  # "host" (a step call a frame) or "scan" (the clip as one lax.scan)

    @property
    def frames(self) -> int:
        """Frames tracked: ``len(clip)``, or the index of the frame that failed."""
        return len(self.step_seconds)

    @property
    def boxes(self) -> np.ndarray:
        return self.outputs.box

    @property
    def timing(self) -> Timing:
        return Timing(self.frames, float(self.step_seconds[1:].sum()), self.compile_seconds,
                      float(self.decode_seconds[1:].sum()), self.path)

    @property
    def fps(self) -> float:
        """Frames stepped after the first / seconds stepping them (:func:`jwnn.timing.fps`)."""
        return self.timing.fps

    @property
    def end_to_end_fps(self) -> float:
        return self.timing.end_to_end_fps


IMAGE_FIELDS = ("mental", "retina", "response_map", "support")
SCAN_MAX_BYTES = 2**31  # path="auto" takes the scan for in-memory frames up to this size


def outputs_for(keep_images: bool = True, outputs=None) -> frozenset:
    """The step outputs :func:`track` asks for: ``outputs`` when given, else all of them, less the
    per-frame images (:data:`IMAGE_FIELDS`) with ``keep_images=False``."""
    if outputs is not None:
        return as_outputs(outputs)
    return ALL_OUTPUTS if keep_images else ALL_OUTPUTS - frozenset(IMAGE_FIELDS)


def track(clip: Clip, config: TrackerConfig | None = None, progress: bool = True, keep_images: bool = True,
          outputs=None, path: str = "auto") -> TrackResult:
    """Track ``clip`` from its first box. Frame 0's output is the given box and the first memory.

    ``path``: ``"scan"`` runs frames 1..T-1 as one compiled ``lax.scan`` (no host round trip a frame;
    the clip's frames must be one in-memory uint8 array ``[T, H, W, 3]`` and the filter jittable);
    ``"host"`` steps a frame at a time (streams, video files, host filters); ``"auto"`` (default)
    takes the scan when it can (frames up to :data:`SCAN_MAX_BYTES`). Both give the same boxes bit for
    bit (:mod:`jwnn.track.engine`).

    A frame after frame 0 that cannot be read (:class:`~jwnn.errors.FrameError`) ends the track
    there: the result holds the frames before it and ``failure = {"frame": i, "error": ...}``.
    ``keep_images=False`` drops the per-frame mental images, retinas, response maps and supports
    (they are not computed; those fields are then empty arrays ``[T, 0]``); ``outputs`` names the
    optional step outputs to compute instead (:data:`jwnn.track.tracker.OPTIONAL_OUTPUTS`).
    """
    config = config or TrackerConfig()
    want = outputs_for(keep_images, outputs)
    if path not in ("auto", "scan", "host"):
        raise ValueError(f"path must be 'auto', 'scan' or 'host'; got {path!r}")
    scannable = engine.in_memory(clip) and config.make_filter().jittable
    if path == "auto":  # a huge array is better streamed than copied whole to the device
        scannable = scannable and clip.frames.nbytes <= SCAN_MAX_BYTES
    if path == "scan" and not scannable:
        raise ValueError(f"clip {clip.name!r}: the scan path needs in-memory uint8 frames [T, H, W, 3] and a "
                         "jittable filter (GrabCut runs on the host); use path='host' or 'auto'")
    if path == "scan" or (path == "auto" and scannable):
        return _track_scan(clip, config, want)
    return _track_host(clip, config, want, progress)


def _track_scan(clip: Clip, config: TrackerConfig, want: frozenset) -> TrackResult:
    r = engine.scan_clip(config, clip.frames, clip.first_box, want)
    T = r.timing.frames
    steps = np.r_[0.0, np.full(T - 1, r.timing.step_seconds / max(T - 1, 1))]
    decode = np.r_[0.0, np.full(T - 1, r.timing.decode_seconds / max(T - 1, 1))]
    return TrackResult(r.outputs, steps, decode, r.timing.compile_seconds, config, r.retina, None, "scan")


def _track_host(clip: Clip, config: TrackerConfig, want: frozenset, progress: bool) -> TrackResult:
    t0 = now()
    frame = clip.frame(0)
    first_decode = now() - t0
    stepper = engine.Stepper.start(config, frame, clip.first_box, want)
    bar = tqdm(total=len(clip) - 1, desc=f"drasiw {clip.name}", unit="frame", disable=not progress, leave=False)
    run = stepper.run(len(clip), lambda i, last: clip.frame(i), bar)
    bar.close()
    stacked = engine.stack_outputs(engine.fetch(run.outputs))  # fetched to the host once, at the end
    decode = run.decode_seconds.copy()
    decode[0] = first_decode
    return TrackResult(stacked, run.step_seconds, decode, stepper.compile_seconds, config, stepper.trk.retina,
                       run.failure, "host")


def track_batch(clips, config: TrackerConfig | None = None, outputs=None, keep_images: bool = False,
                lanes: int | None = None, threads: int | None = None) -> list[TrackResult]:
    """Track in-memory clips of one frame size, length and retina grid through one compiled scan
    (:func:`jwnn.track.engine.scan_clips`: by default each clip its own scan, ``threads`` at once, each
    result bit for bit the clip tracked alone; ``lanes=L``: the scan vmapped over chunks of ``L``
    clips). The batch's stepping time is shared equally by its clips (``step_seconds``)."""
    config = config or TrackerConfig()
    clips = list(clips)
    if not clips:
        return []
    bad = [c.name for c in clips if not engine.in_memory(c)]
    if bad:
        raise ValueError(f"track_batch takes clips with in-memory uint8 frames [T, H, W, 3]; not: {bad}")
    shapes = {c.frames.shape for c in clips}
    if len(shapes) != 1:
        raise ValueError(f"track_batch takes clips of one frame size and length; got {sorted(shapes)}")
    want = outputs_for(keep_images, outputs)
    r = engine.scan_clips(config, np.stack([c.frames for c in clips]), np.stack([c.first_box for c in clips]), want,
                          lanes=lanes, threads=threads)
    B, T = len(clips), r.timing.frames
    share = r.timing.step_seconds / max(B * (T - 1), 1)
    dec = r.timing.decode_seconds / max(B * (T - 1), 1)
    out = []
    for k in range(B):
        o = jax.tree.map(lambda a: a[k], r.outputs)
        out.append(TrackResult(o, np.r_[0.0, np.full(T - 1, share)], np.r_[0.0, np.full(T - 1, dec)],
                               r.timing.compile_seconds, config, r.retina, None, "scan"))
    return out


def summarize(result: TrackResult, clip: Clip) -> dict:
    """The metrics of DESIGN.md for a tracked clip (TE from the MI centre), plus fps. A centre the
    track did not compute (``outputs`` without ``"mi_centre"`` / ``"mi_centre_robust"``: an empty
    ``[T, 0]`` field) gives NaN for its TE (``te`` and ``te_until_failure`` / ``te_robust``)."""
    from jwnn import metrics

    if result.frames < len(clip):  # the track ended at a frame that could not be read
        clip = clip.subclip(0, result.frames)
    computed = lambda points: np.shape(points)[1:] == (2,)
    mi = result.outputs.mi_centre
    out = metrics.summarize(result.boxes, clip.boxes, clip.valid, radius=metrics.SR_RADIUS,
                            mi_centres=mi if computed(mi) else None, seconds=result.step_seconds)
    if not computed(mi):  # metrics.summarize would measure TE from the box centre: not the MI's
        out["te"] = out["te_until_failure"] = float("nan")
    robust = result.outputs.mi_centre_robust
    out["te_robust"] = float(np.nanmean(np.where(clip.valid, metrics.point_error(robust, clip.boxes), np.nan))
                             ) if computed(robust) else float("nan")
    out["end_to_end_fps"] = result.end_to_end_fps
    return out
