"""jwnn's trackers inside the GOT-10k toolkit (``got10k`` on PyPI; ``pip install -e ".[got10k]"``,
which adds ``six``: got10k imports it without declaring it).

- :class:`JwnnTracker`: a ``got10k.trackers.Tracker`` around any tracker name of jwnn's registry
  (``drasiw``, ``nano``, ``MIL``, ``CSRT``, ``hiob``, ...), so got10k's experiments
  (``ExperimentGOT10k``, ``ExperimentOTB``, ``ExperimentVOT``, ...) run it; ``track(img_files, box)``
  is got10k's own loop (PIL decoding; the same pixels as jwnn's ``cv2.imread`` on the clips' JPEGs).
- :class:`ClipsDataset`, :class:`ExperimentClips`: jwnn clips (e.g. ``../shared/clips``) as a got10k
  OTB-style experiment, without its download: ``run(tracker)`` writes got10k's result files, and
  ``report(names)`` computes got10k's own curves. Its ``result_dir`` can be a ``jwnn eval`` output's
  ``results/`` folder: both write ``<tracker>/<clip>.txt`` with one ``x,y,w,h`` line per frame.

Conventions, got10k's ``ExperimentOTB`` against jwnn's report (tests/test_got10k.py checks them):

- IoU (``rect_iou``: ``inter / (union + eps)``, clipped to [0, 1]) and centre error
  (``center_error``: centres ``x + (w - 1) / 2``, jwnn's ``x + w / 2``; the shift is the same for
  both boxes, so the distance is the same) agree with jwnn's to 1e-9; the 21-bin success curve
  (IoU > t, t = 0, 0.05, ..., 1) and 51-bin precision curve (CE <= t px, t = 0..50) are jwnn's;
  ``success_score`` = jwnn's AUC and ``precision_score`` = precision@20, per clip and as means over
  clips.
- got10k's ``success_rate`` is the share of frames with IoU > 0.5, not jwnn's SR (frames before
  the first failure).
- Frames without a valid truth (NaN, or w or h <= 0): ``ExperimentOTB`` keeps them (a NaN truth
  counts as a miss in both curves), jwnn skips them; :class:`ExperimentClips` skips them too
  (``skip_invalid=True``, as got10k's own ``ExperimentUAV123`` does for NaN rows), or keeps them
  like ``ExperimentOTB`` with ``skip_invalid=False``.
"""
from __future__ import annotations

import os
from typing import Any, Iterable

import numpy as np

try:
    from got10k.experiments import ExperimentOTB
    from got10k.trackers import Tracker
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError(
        'jwnn.integrations.got10k needs the GOT-10k toolkit: pip install -e ".[got10k]" '
        f"(got10k and six) ({type(e).__name__}: {e})"
    ) from e

from jwnn.clips import Clip, ImageFiles, load_clip
from jwnn.evaluate import registry
from jwnn.metrics import valid_boxes

__all__ = ["JwnnTracker", "ClipsDataset", "ExperimentClips", "as_frame", "image_files"]


def as_frame(image: Any) -> np.ndarray:
    """A got10k image (PIL, any mode) or an array as jwnn's frame ``[H, W, 3]`` RGB (trackers check
    that it is ``uint8``)."""
    if hasattr(image, "convert") and getattr(image, "mode", "RGB") != "RGB":
        image = image.convert("RGB")
    frame = np.asarray(image)
    if frame.ndim == 2:  # a grey array
        frame = np.stack([frame] * 3, axis=2)
    return np.ascontiguousarray(frame)


class JwnnTracker(Tracker):
    """Any jwnn tracker name as a ``got10k.trackers.Tracker``.

    A fresh jwnn tracker (``registry.make(tracker, config, seed)``) is made at every ``init``, so
    each sequence starts from the same state; ``name`` (default: the registry's spelling) names
    got10k's result folder. ``self.jwnn`` is the jwnn tracker of the current sequence.
    """

    def __init__(self, tracker: str = "drasiw", config=None, seed: int = 0, name: str | None = None):
        spec = registry.get(tracker)
        super().__init__(name=name or spec.name, is_deterministic=True)
        self.tracker, self.config, self.seed = spec.name, config, seed
        self.jwnn = None

    def init(self, image, box) -> None:
        self.jwnn = registry.make(self.tracker, config=self.config, seed=self.seed)
        self.jwnn.init(as_frame(image), np.asarray(box, dtype=np.float64))

    def update(self, image) -> np.ndarray:
        if self.jwnn is None:
            raise RuntimeError(f"{self.name}: update() before init()")
        return np.asarray(self.jwnn.update(as_frame(image)), dtype=np.float64).reshape(4)


def image_files(clip: Clip) -> list[str]:
    """The image file of every frame of a clip read from files (ValueError for other sources)."""
    src, start, stop = clip.frames, 0, len(clip)
    while hasattr(src, "source") and hasattr(src, "start"):  # a subclip's window, maybe nested
        start, stop = src.start + start, src.start + stop
        src = src.source
    if isinstance(src, ImageFiles):
        paths = src.paths
    elif isinstance(src, (list, tuple)) and all(isinstance(p, (str, os.PathLike)) for p in src):
        paths = list(src)
    else:
        raise ValueError(f"clip {clip.name!r} is not read from image files ({type(src).__name__}); "
                         "got10k needs a file per frame")
    return [os.fspath(p) for p in paths[start:stop]]


class ClipsDataset:
    """jwnn clips (Clip objects or clip paths) as a got10k dataset.

    ``dataset[i]`` or ``dataset[name]`` -> ``(img_files, anno [T, 4])``; ``seq_names``; ``len``.
    """

    def __init__(self, clips: Iterable):
        self.clips = [c if isinstance(c, Clip) else load_clip(c) for c in clips]
        self.seq_names = [c.name for c in self.clips]

    def __len__(self) -> int:
        return len(self.clips)

    def __getitem__(self, index):
        if isinstance(index, str):
            if index not in self.seq_names:
                raise KeyError(f"no clip {index!r}; have {self.seq_names}")
            index = self.seq_names.index(index)
        clip = self.clips[index]
        return image_files(clip), np.array(clip.boxes, dtype=np.float64)

    def __iter__(self):
        return (self[i] for i in range(len(self)))


class ExperimentClips(ExperimentOTB):
    """got10k's OTB experiment over jwnn clips (no download): ``run(tracker)``, ``report(names)``.

    Results go to ``result_dir/<tracker>/<clip>.txt`` (and ``times/``), reports to
    ``report_dir/<first tracker>/performance.json`` with got10k's plots. ``skip_invalid``: drop the
    frames without a valid truth before got10k's metrics (jwnn's convention; see the module doc).
    """

    def __init__(self, clips: Iterable, result_dir="results", report_dir="reports", skip_invalid: bool = True):
        # ExperimentOTB.__init__ would download OTB; set what it sets instead (as ExperimentUAV123 does)
        self.dataset = ClipsDataset(clips)
        self.result_dir = os.fspath(result_dir)
        self.report_dir = os.fspath(report_dir)
        self.nbins_iou = 21
        self.nbins_ce = 51
        self.skip_invalid = skip_invalid

    def _calc_metrics(self, boxes, anno):
        if self.skip_invalid:
            keep = valid_boxes(anno)
            boxes, anno = boxes[keep], anno[keep]
        return super()._calc_metrics(boxes, anno)
