"""One timing rule for every driver, benchmark and result record.

- Compilation apart: building, initialising and compiling the step are ``compile_seconds``.
- Decoding apart: reading / decoding frames (and copying them to the device) is ``decode_seconds``.
- ``fps = frames stepped after the first / time spent stepping them`` (:func:`fps`): frame 0 is the
  initial box, it is not stepped and not counted.

A :class:`Timing` is what a driver measured on one clip; :meth:`Timing.record` is the ``timing``
entry of every result record (:func:`jwnn.evaluate.runner.write_result` stores it beside the SR
radius and the code version, :func:`code_version`, that made it). Drivers read the clock through
:func:`now` (tests replace it with a fake timer). Plain Python: :mod:`jwnn.metrics` uses it.
"""
from __future__ import annotations

import subprocess
import time
from functools import lru_cache
from pathlib import Path
from typing import NamedTuple

import numpy as np

_clock = time.perf_counter
RULE = "fps = frames stepped after the first / seconds stepping them; compile and decode apart"


def now() -> float:
    """The drivers' clock in seconds (``time.perf_counter``; replaceable in tests through ``_clock``)."""
    return _clock()


def fps(stepped: int, seconds: float) -> float:
    """The rule: ``stepped`` frames (after the first) over the ``seconds`` spent stepping them;
    NaN when nothing was stepped or no time was measured."""
    stepped, seconds = int(stepped), float(seconds)
    return stepped / seconds if stepped > 0 and seconds > 0 else float("nan")


def per_frame_fps(step_seconds, start: int = 0, stop: int | None = None) -> float:
    """:func:`fps` of per-frame step times ``[T]`` over frames ``[start, stop)``; entry 0 is frame 0
    (initialised, not stepped) and is ignored."""
    s = np.asarray(step_seconds, np.float64).reshape(-1)
    stop = len(s) if stop is None else stop
    a = max(int(start), 1)
    return fps(max(stop - a, 0), float(s[a:stop].sum()) if stop > a else 0.0)


class Timing(NamedTuple):
    """What a driver measured on one clip of ``frames`` frames."""

    frames: int  # T: frames of the clip (frame 0 is initialised, frames 1..T-1 are stepped)
    step_seconds: float  # time spent stepping frames 1..T-1 (compile and decode excluded)
    compile_seconds: float = 0.0  # building, initialising and compiling (before the first step)
    decode_seconds: float = 0.0  # reading / decoding frames 1..T-1 (frame 0 is part of the set-up)
    path: str = "host"  # "host": one step call a frame; "rollout": the compiled rollout (chunks of frames); "batch": lanes
    clips: int = 1  # clips of ``frames`` frames each stepped together (a batch)

    @property
    def stepped(self) -> int:
        return int(self.clips) * max(int(self.frames) - 1, 0)

    @property
    def fps(self) -> float:
        return fps(self.stepped, self.step_seconds)

    @property
    def end_to_end_fps(self) -> float:
        """Frames stepped over stepping plus decoding time (compilation still apart). Where frames
        are decoded while the step runs (the rollout's reader), ``decode_seconds`` is only the time
        the step waited for them, so this is the wall time of frames 1..T-1."""
        return fps(self.stepped, self.step_seconds + self.decode_seconds)

    def record(self) -> dict:
        """The ``timing`` entry of a result record."""
        return {"fps": self.fps, "end_to_end_fps": self.end_to_end_fps, "frames_stepped": self.stepped, "clips": self.clips,
                "step_seconds": float(self.step_seconds), "compile_seconds": float(self.compile_seconds),
                "decode_seconds": float(self.decode_seconds), "path": self.path,
                "rule": RULE}


@lru_cache(maxsize=1)
def code_version() -> str:
    """``jwnn <version>`` plus ``git describe --always --dirty`` of the checkout it runs from, when
    it is one."""
    from jwnn import __version__

    root = Path(__file__).resolve().parents[1]
    try:
        git = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=root, capture_output=True, text=True,
                             timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        git = ""
    return f"jwnn {__version__}" + (f" ({git})" if git else "")
