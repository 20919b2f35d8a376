"""Track a whole clip (or a batch of clips) with the DRASiW tracker: through the compiled rollout
(:mod:`jwnn.track.rollout`) for any clip, in memory or read from files, or a host loop over frames
(:mod:`jwnn.track.stepper`) for host filters; and score the track (:func:`summarize`)."""
from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np
from tqdm.auto import tqdm

from jwnn.clips.clip import Clip
from jwnn.timing import Timing, now
from jwnn.track.batch import rollout_batch
from jwnn.track.config import TrackerConfig
from jwnn.track.rollout import in_memory, rollout
from jwnn.track.stepper import Stepper, fetch, stack_outputs
from jwnn.track.tracker import ALL_OUTPUTS, StepOutput, as_outputs


class TrackResult(NamedTuple):
    """A tracked clip: per-frame outputs (numpy, frame axis first) and the run's timing totals."""

    outputs: StepOutput  # every computed field stacked over frames: box [T, 4], mental [T, h, w], ...;
    #                       None for a field the step did not compute
    timing: Timing  # frames, step / compile / decode seconds and the path, by the rule of jwnn.timing
    config: TrackerConfig
    retina: tuple
    failure: dict | None = None  # {"frame": i, "error": message} when frame i could not be read

    @property
    def frames(self) -> int:
        """Frames tracked: ``len(clip)``, or the index of the frame that failed."""
        return int(self.outputs.box.shape[0])

    @property
    def boxes(self) -> np.ndarray:
        return self.outputs.box

    @property
    def path(self) -> str:
        """``"rollout"`` (the compiled rollout) or ``"host"`` (a step call a frame)."""
        return self.timing.path

    @property
    def step_seconds(self) -> float:
        """Seconds stepping frames 1..T-1 (compile and decode apart)."""
        return self.timing.step_seconds

    @property
    def compile_seconds(self) -> float:
        return self.timing.compile_seconds

    @property
    def fps(self) -> float:
        """Frames stepped after the first / seconds stepping them (:func:`jwnn.timing.fps`)."""
        return self.timing.fps

    @property
    def end_to_end_fps(self) -> float:
        return self.timing.end_to_end_fps


IMAGE_FIELDS = ("mental", "retina", "response_map", "support")


def outputs_for(keep_images: bool = True, outputs=None) -> frozenset:
    """The step outputs :func:`track` asks for: ``outputs`` when given, else all of them, less the
    per-frame images (:data:`IMAGE_FIELDS`) with ``keep_images=False``."""
    if outputs is not None:
        return as_outputs(outputs)
    return ALL_OUTPUTS if keep_images else ALL_OUTPUTS - frozenset(IMAGE_FIELDS)


def track(clip: Clip, config: TrackerConfig | None = None, progress: bool = True, keep_images: bool = True,
          outputs=None, path: str = "auto") -> TrackResult:
    """Track ``clip`` from its first box. Frame 0's output is the given box and the first memory.

    ``path``: ``"rollout"`` runs frames 1..T-1 through the compiled rollout (:mod:`jwnn.track.rollout`:
    chunks of frames a compiled call, decoded a chunk ahead, from memory or lazily from files);
    ``"host"`` steps a frame at a time (:class:`~jwnn.track.stepper.Stepper`); ``"auto"`` (default)
    takes the rollout whenever the filter is jittable (GrabCut runs on the host). Both give the same
    outputs bit for bit. (``"scan"``, its old name, is taken as ``"rollout"``.)

    A frame after frame 0 that cannot be read (:class:`~jwnn.errors.FrameError`) ends the track
    there: the result holds the frames before it and ``failure = {"frame": i, "error": ...}``.
    ``keep_images=False`` leaves out the per-frame mental images, retinas, response maps and supports
    (not computed; those fields are None); ``outputs`` names the optional step outputs to compute
    instead (:data:`jwnn.track.tracker.OPTIONAL_OUTPUTS`).
    """
    config = config or TrackerConfig()
    want = outputs_for(keep_images, outputs)
    path = "rollout" if path == "scan" else path
    if path not in ("auto", "rollout", "host"):
        raise ValueError(f"path must be 'auto', 'rollout' or 'host'; got {path!r}")
    jittable = config.make_filter().jittable
    if path == "rollout" and not jittable:
        raise ValueError(f"clip {clip.name!r}: the compiled rollout needs a jittable filter (GrabCut runs on "
                         "the host); use path='host' or 'auto'")
    bar = tqdm(total=len(clip) - 1, desc=f"drasiw {clip.name}", unit="frame", disable=not progress, leave=False)
    try:
        if path == "host" or not jittable:
            return _track_host(clip, config, want, bar)
        source = clip.frames if in_memory(clip) else clip
        r = rollout(config, source, clip.first_box, want, progress=bar)
        return TrackResult(r.outputs, r.timing, config, r.retina, r.failure)
    finally:
        bar.close()


def _track_host(clip: Clip, config: TrackerConfig, want: frozenset, bar) -> TrackResult:
    t0 = now()
    frame = clip.frame(0)
    first_decode = now() - t0
    stepper = Stepper.start(config, frame, clip.first_box, want)
    run = stepper.run(len(clip), lambda i, last: clip.frame(i), bar)
    stacked = stack_outputs(fetch(run.outputs))  # fetched to the host once, at the end
    t = Timing(len(run.outputs), float(run.step_seconds[1:].sum()), stepper.compile_seconds + first_decode,
               float(run.decode_seconds[1:].sum()), "host")
    return TrackResult(stacked, t, config, stepper.trk.retina, run.failure)


def track_batch(clips, config: TrackerConfig | None = None, outputs=None, keep_images: bool = False,
                lanes: int | None = None, threads: int | None = None) -> list[TrackResult]:
    """Track clips of one frame size, length and retina grid through one compiled chunk
    (:func:`jwnn.track.batch.rollout_batch`: by default each clip its own rollout, ``threads`` at
    once, each result bit for bit the clip tracked alone; ``lanes=L``: the chunks vmapped over ``L``
    clips). Each result's timing is its share of the batch's (``clips = 1``)."""
    config = config or TrackerConfig()
    clips = list(clips)
    if not clips:
        return []
    frames = [c.frames if in_memory(c) else c.load_all() for c in clips]  # a lazy clip is read whole
    shapes = {f.shape for f in frames}
    if len(shapes) != 1:
        raise ValueError(f"track_batch takes clips of one frame size and length; got {sorted(shapes)}")
    want = outputs_for(keep_images, outputs)
    r = rollout_batch(config, np.stack(frames), np.stack([c.first_box for c in clips]), want,
                      lanes=lanes, threads=threads)
    B = len(clips)
    t = r.timing
    share = t._replace(step_seconds=t.step_seconds / B, decode_seconds=t.decode_seconds / B, clips=1)
    return [TrackResult(jax.tree.map(lambda a: a[k], r.outputs), share, config, r.retina, None) for k in range(B)]


def summarize(result: TrackResult, clip: Clip) -> dict:
    """The metrics of DESIGN.md for a tracked clip (TE from the MI centre), plus fps. A centre the
    track did not compute (``outputs`` without ``"mi_centre"`` / ``"mi_centre_robust"``: None) gives
    NaN for its TE (``te`` and ``te_until_failure`` / ``te_robust``)."""
    from jwnn import metrics

    if result.frames < len(clip):  # the track ended at a frame that could not be read
        clip = clip.subclip(0, result.frames)
    computed = lambda points: points is not None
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
