"""Trackers behind the one ``init(frame, box)`` / ``update(frame) -> box`` interface (jwnn.interface).

- :class:`DrasiwAdapter`: the DRASiW tracker of :mod:`jwnn.track` (pure jit-compiled init/step) as an
  object; it keeps the last :class:`~jwnn.track.StepOutput` so the harness can measure TE from the
  mental-image centre and J / F from its object mask (``mask_cells``).
- :class:`OpenCVAdapter`: OpenCV's trackers. MIL ships with ``opencv-python-headless``; KCF, CSRT,
  MOSSE and MedianFlow need the contrib build (``opencv-contrib-python-headless``, which REPLACES the
  plain wheel: the ``peers`` extra), found in the main or the ``cv2.legacy`` namespace. Frames come
  in RGB and are handed to OpenCV in BGR.
- :class:`ReplayTracker`: plays back given boxes (tests, and re-scoring stored results).
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from jwnn.interface import as_box, check_box_in_frame, check_frame

# name -> factory paths inside cv2, tried in order ("legacy." = the cv2.legacy namespace)
OPENCV_TRACKERS: dict[str, tuple[str, ...]] = {
    "MIL": ("TrackerMIL_create", "TrackerMIL.create", "legacy.TrackerMIL_create"),
    "KCF": ("TrackerKCF_create", "TrackerKCF.create", "legacy.TrackerKCF_create"),
    "CSRT": ("TrackerCSRT_create", "TrackerCSRT.create", "legacy.TrackerCSRT_create"),
    "MOSSE": ("legacy.TrackerMOSSE_create", "TrackerMOSSE_create"),
    "MedianFlow": ("legacy.TrackerMedianFlow_create", "TrackerMedianFlow_create"),
}
CONTRIB_HINT = (
    "needs OpenCV's contrib build: pip uninstall -y opencv-python-headless && "
    "pip install opencv-contrib-python-headless  (the jwnn[peers] extra; it replaces the plain "
    "wheel and provides the same cv2 module)"
)


def opencv_factory(kind: str) -> Callable | None:
    """The ``cv2`` constructor of tracker ``kind`` (a key of OPENCV_TRACKERS), or None if absent."""
    if kind not in OPENCV_TRACKERS:
        raise ValueError(f"unknown OpenCV tracker {kind!r}; expected one of {sorted(OPENCV_TRACKERS)}")
    import cv2

    for path in OPENCV_TRACKERS[kind]:
        obj = cv2
        for part in path.split("."):
            obj = getattr(obj, part, None)
            if obj is None:
                break
        if obj is not None and callable(obj):
            return obj
    return None


def opencv_missing(kind: str) -> str | None:
    """None when OpenCV tracker ``kind`` can be built here, else why not (with the install hint)."""
    if opencv_factory(kind) is not None:
        return None
    if kind == "MIL":
        return "cv2 has no TrackerMIL (needs opencv-python-headless >= 4.5)"
    return f"OpenCV tracker {kind} is not in this cv2 build; {CONTRIB_HINT}"


class OpenCVAdapter:
    """An OpenCV tracker (``cv2.Tracker*``) behind ``init(frame, box)`` / ``update(frame) -> box``.

    When OpenCV reports a lost target the previous box is kept (and counted in ``lost``), so every
    frame has a box. ``factory`` replaces the cv2 constructor (tests).
    """

    def __init__(self, kind: str = "MIL", name: str | None = None, factory: Callable | None = None):
        self.kind = kind
        self.name = name or kind
        self._factory = factory or opencv_factory(kind)
        if self._factory is None:
            raise RuntimeError(f"{self.name}: {opencv_missing(kind)}")
        self._trk = None
        self._box = None
        self.lost = 0

    @staticmethod
    def _bgr(frame):
        import cv2

        return cv2.cvtColor(check_frame(frame), cv2.COLOR_RGB2BGR)

    def init(self, frame, box) -> None:
        frame = check_frame(frame)
        box = as_box(box)
        check_box_in_frame(box, frame.shape)
        self._trk = self._factory()
        # the new API takes an int rect, the legacy one floats; ints work for both
        rect = tuple(int(round(v)) for v in box)
        rect = rect[:2] + (max(1, rect[2]), max(1, rect[3]))
        ok = self._trk.init(self._bgr(frame), rect)
        if ok is False:  # legacy trackers return a bool
            raise RuntimeError(f"{self.name}: OpenCV could not initialise on box {box.tolist()}")
        self._box = box
        self.lost = 0

    def update(self, frame) -> np.ndarray:
        if self._trk is None:
            raise RuntimeError(f"{self.name}: update() before init()")
        ok, rect = self._trk.update(self._bgr(frame))
        rect = np.asarray(rect, dtype=np.float64).reshape(-1)
        if ok and rect.shape == (4,) and np.all(np.isfinite(rect)) and rect[2] > 0 and rect[3] > 0:
            self._box = rect
        else:
            self.lost += 1
        return self._box.copy()


class DrasiwAdapter:
    """The DRASiW tracker (:mod:`jwnn.track`) as an ``init`` / ``update`` object.

    ``init`` builds (cached per config and retina grid), initialises and compiles the step by
    calling it once on the first frame and discarding the result (the step is pure, so this
    changes nothing); ``update`` then never compiles. ``last`` holds the last StepOutput (numpy),
    ``mi_centre`` its mental-image centre (TE).
    """

    def __init__(self, config=None, name: str = "drasiw"):
        from jwnn.track import TrackerConfig

        self.config = config or TrackerConfig()
        self.name = name
        self._trk = self._state = None
        self.last = None

    def init(self, frame, box) -> None:
        import jax

        from jwnn.track import start

        self._trk, self._state = start(self.config, frame, box)
        self.last = jax.tree_util.tree_map(np.asarray, self._trk.output(self._state))
        jax.block_until_ready(self._trk.step(self._state, np.asarray(frame)))  # compile now

    @property
    def retina(self):
        return None if self._trk is None else self._trk.retina

    @property
    def mi_centre(self) -> np.ndarray:
        return np.asarray(self.last.mi_centre, dtype=np.float64)

    @property
    def mask_cells(self) -> np.ndarray:
        """The object mask ``bool [h, w]`` in retina cells over the last box (:mod:`jwnn.track.mask`)."""
        return np.asarray(self.last.mask, bool)

    def update(self, frame) -> np.ndarray:
        import jax

        if self._trk is None:
            raise RuntimeError(f"{self.name}: update() before init()")
        self._state, out = self._trk.step(self._state, check_frame(frame))
        self.last = jax.tree_util.tree_map(np.asarray, out)
        return np.asarray(self.last.box, dtype=np.float64)


class ReplayTracker:
    """Plays back ``boxes [T, 4]``: ``init`` returns nothing, the i-th ``update`` returns box i.

    ``mi_centres [T, 2]`` (optional) are exposed as ``mi_centre`` like the DRASiW adapter's.
    """

    def __init__(self, boxes: Sequence, name: str = "replay", mi_centres: Sequence | None = None):
        self.boxes = np.asarray(boxes, dtype=np.float64)
        if self.boxes.ndim != 2 or self.boxes.shape[1] != 4:
            raise ValueError(f"ReplayTracker needs boxes [T, 4]; got shape {self.boxes.shape}")
        self.mis = None if mi_centres is None else np.asarray(mi_centres, dtype=np.float64)
        self.name = name
        self._i = 0

    def init(self, frame, box) -> None:
        check_frame(frame)
        as_box(box)
        self._i = 0

    @property
    def mi_centre(self):
        if self.mis is None:
            raise AttributeError("mi_centre")
        return self.mis[self._i]

    def update(self, frame) -> np.ndarray:
        self._i += 1
        if self._i >= len(self.boxes):
            raise IndexError(f"{self.name}: no box for frame {self._i} (has {len(self.boxes)})")
        return self.boxes[self._i].copy()
