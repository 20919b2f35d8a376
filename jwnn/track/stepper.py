"""One clip's compiled step driven from the host, a frame at a time: streams (live video, cameras),
host filters (GrabCut), and the follower, whose next crop waits on the last output. Clips whose
frames can be read ahead go through the compiled rollout instead (:mod:`jwnn.track.rollout`)."""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import numpy as np

from jwnn import timing
from jwnn.errors import FrameError
from jwnn.track.tracker import DRASiWTracker, StepOutput, start


def fetch(out):
    """A device pytree (a StepOutput, stacked or not) as numpy arrays (None fields stay None)."""
    return jax.device_get(out)


def stack_outputs(outs: list) -> StepOutput:
    """Per-frame host StepOutputs as one StepOutput, frame axis first (a field not computed stays None)."""
    return StepOutput(*[None if f[0] is None else np.stack(f) for f in zip(*outs)])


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
