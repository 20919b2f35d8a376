"""Trackers behind the one ``init(frame, box)`` / ``update(frame) -> box`` interface (jwnn.interface).

- :class:`DrasiwAdapter`: the DRASiW tracker of :mod:`jwnn.track` (pure jit-compiled init/step) as an
  object; it keeps the last :class:`~jwnn.track.StepOutput` so the harness can measure TE from the
  mental-image centre and J / F from its object mask (``mask_cells``).
- :class:`OpenCVAdapter`: OpenCV's trackers. MIL and NanoTrack (``nano``, :mod:`jwnn.baselines.nanotrack`)
  ship with ``opencv-python-headless``; KCF, CSRT, MOSSE and MedianFlow need the contrib build
  (``CONTRIB_INSTALL`` says how), found in the main or the ``cv2.legacy`` namespace. Frames come in
  RGB and are handed to OpenCV in BGR. Every ``init`` first reseeds the random state OpenCV's
  trackers draw from (:func:`seed_opencv`), so a clip's boxes do not depend on what ran before it.
- :class:`ReplayTracker`: plays back given boxes (tests, and re-scoring stored results).
"""
from __future__ import annotations

from functools import lru_cache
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
#: How the contrib trackers are installed: said the same way in README.md, pyproject.toml and
#: ``jwnn eval --list`` (tests/test_peers.py checks it).
CONTRIB_INSTALL = (
    'from the jwnn checkout: pip install -e ".[peers]" (adds opencv-contrib-python-headless, the same '
    "version as opencv-python-headless, on top of it); never uninstall either wheel afterwards: both "
    "write the same cv2 files, so removing one breaks cv2; if cv2 still lacks the contrib trackers: "
    "pip install --force-reinstall --no-deps opencv-contrib-python-headless==VERSION, VERSION being the "
    "installed opencv-python-headless version"
)
PLAIN_WHEEL, CONTRIB_WHEEL = "opencv-python-headless", "opencv-contrib-python-headless"


def _wheel_version(dist: str) -> str | None:
    from importlib import metadata

    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def contrib_hint() -> str:
    """What this environment has (the two cv2 wheels' versions) and ``CONTRIB_INSTALL``."""
    plain, contrib = _wheel_version(PLAIN_WHEEL), _wheel_version(CONTRIB_WHEEL)
    here = f"{PLAIN_WHEEL} {plain or 'not installed'}, {CONTRIB_WHEEL} {contrib or 'not installed'}"
    if contrib and plain:
        here += (f" (the contrib wheel's cv2 files were overwritten by the plain wheel's; restore them: "
                 f"pip install --force-reinstall --no-deps {CONTRIB_WHEEL}=={plain})")
    return f"here: {here}. Install OpenCV's contrib build {CONTRIB_INSTALL}"


def seed_opencv(seed: int = 0) -> None:
    """Reset the random state OpenCV's trackers draw from, in this thread.

    MIL draws its Haar features with the C library's ``rand()`` (OpenCV's
    ``CvHaarEvaluator::FeatureHaar::generateRandomFeature``), which ``cv2.setRNGSeed`` does not
    touch: so ``srand(seed)`` here (glibc treats 0 as 1, the state of a fresh process), and
    ``cv2.setRNGSeed(seed)`` for the trackers that use ``cv::theRNG()``.
    """
    import cv2

    cv2.setRNGSeed(int(seed))
    srand = _libc_srand()
    if srand is not None:
        srand(int(seed) & 0xFFFFFFFF)


@lru_cache(maxsize=1)
def _libc_srand():
    """The C library's ``srand`` that OpenCV's ``rand()`` uses, or None where it cannot be found."""
    import ctypes
    import sys

    names = ["ucrtbase", "msvcrt"] if sys.platform == "win32" else [None]  # None: the process's own symbols
    for name in names:
        try:
            lib = ctypes.CDLL(name)
            fn = lib.srand
        except (OSError, AttributeError):
            continue
        fn.argtypes, fn.restype = [ctypes.c_uint], None
        return fn
    return None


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
    return f"OpenCV tracker {kind} is not in this cv2 build; {contrib_hint()}"


class OpenCVAdapter:
    """An OpenCV tracker (``cv2.Tracker*``) behind ``init(frame, box)`` / ``update(frame) -> box``.

    When OpenCV reports a lost target the previous box is kept (and counted in ``lost``), so every
    frame has a box. ``factory`` replaces the cv2 constructor (NanoTrack, tests); ``seed`` is what
    :func:`seed_opencv` gets before each ``init``; ``settings`` are recorded as ``config``.
    """

    def __init__(self, kind: str = "MIL", name: str | None = None, factory: Callable | None = None,
                 seed: int = 0, settings: dict | None = None):
        self.kind = kind
        self.name = name or kind
        self.seed = int(seed)
        self._factory = factory or opencv_factory(kind)
        if self._factory is None:
            raise RuntimeError(f"{self.name}: {opencv_missing(kind)}")
        self.config = {"opencv": kind, "seed": self.seed, **(settings or {})}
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
        seed_opencv(self.seed)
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
    """The DRASiW tracker (:mod:`jwnn.track`) as an ``init`` / ``update`` object, a client of the
    driver's :class:`~jwnn.track.stepper.Stepper`.

    ``init`` builds (cached per config and retina grid), initialises and compiles the step
    (:meth:`Stepper.start`); ``update`` then never compiles. The step computes what the harness
    scores (``outputs``, default :data:`~jwnn.track.tracker.EVAL_OUTPUTS`: the box, the MI centre
    and the object mask; the harness leaves the mask out on a clip without masks, :meth:`want_masks`).
    ``last`` holds the last StepOutput (numpy), ``mi_centre`` its mental-image centre (TE).
    """

    def __init__(self, config=None, name: str = "drasiw", outputs=None):
        from jwnn.track import TrackerConfig
        from jwnn.track.tracker import EVAL_OUTPUTS

        self.config = config or TrackerConfig()
        self.name = name
        self.outputs = EVAL_OUTPUTS if outputs is None else outputs
        self._default_outputs = outputs is None
        self._run = None
        self.last = None

    def want_masks(self, on: bool) -> None:
        """Whether the next clip's steps compute the object mask (the harness: only on clips with
        masks, so a box-only clip does not pay for it); ``outputs`` given by hand are kept."""
        from jwnn.track.tracker import EVAL_OUTPUTS

        if self._default_outputs:
            self.outputs = EVAL_OUTPUTS if on else EVAL_OUTPUTS - {"mask"}

    def init(self, frame, box) -> None:
        import jax

        from jwnn.track.stepper import Stepper

        self._run = Stepper.start(self.config, frame, box, self.outputs)
        self.last = jax.device_get(self._run.first)

    @property
    def retina(self):
        return None if self._run is None else self._run.trk.retina

    @property
    def mi_centre(self) -> np.ndarray:
        return np.asarray(self.last.mi_centre, dtype=np.float64)

    @property
    def mask_cells(self) -> np.ndarray | None:
        """The object mask ``bool [h, w]`` over the last box (:func:`jwnn.track.tracker.mask_shape`
        cells; :mod:`jwnn.track.mask`), None when the steps do not compute it."""
        return None if self.last is None or self.last.mask is None else np.asarray(self.last.mask, bool)

    def update(self, frame) -> np.ndarray:
        import jax

        if self._run is None:
            raise RuntimeError(f"{self.name}: update() before init()")
        self.last = jax.device_get(self._run.step(check_frame(frame)))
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
