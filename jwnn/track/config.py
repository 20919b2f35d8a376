"""The frozen configuration of the DRASiW tracker (hashable: one compiled step per config)."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from jwnn.encode import make_filter
from jwnn.mapping import COMPLETIONS, check_tuple_size

POLICIES = ("forget", "reset", "accumulate", "frozen")
CENTRES = ("plain", "robust")
MEMORIES = ("single", "two_class")
VOTES = ("ratio", "hit")


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of the DRASiW tracker.

    ``TrackerConfig()`` is the default tracker, chosen by measurement on real clips (README,
    experiments/ablation.py); ``TrackerConfig.paper()`` is the pizza-making papers' tracker exactly
    (one DRASiW memory, Gregor filter, n = 8, R = 10, a fixed box). Every setting below the
    papers' ones is a lever of the default that can be switched off (its "off" value in brackets).

    n: tuple size (address bits per RAM).
    radius: window radius R; the prediction window has (2R+1)^2 = 441 positions at R = 10.
    stride: window step in retina cells.
    max_cells: the retina is the initial box, downsampled so that its longer side has at most this
        many cells (70 keeps the paper's 70 x 70 retina for boxes up to 70 px).
    cap: counter saturation; with the ``forget`` policy it is also how many frames a pattern
        survives once it stops being seen.
    init_repeats: training passes on the first frame (memory of the initial shape), capped at cap.
    threshold: response threshold b (a RAM answers when its addressed counter is > b).
    filter: binarisation filter name (see ``jwnn.encode.FILTERS``); ``filter_params`` its settings
        as a tuple of (name, value) pairs (hashable), e.g. ``(("alpha", 0.5),)``.
    policy: ``forget`` (DRASiW +1 / -1), ``reset`` (clear and retrain on the best window),
        ``accumulate`` (+1 only, capped), ``frozen`` (train on the first frame only).
    centre: ``plain`` centre of mass of the MI or ``robust`` (Tukey biweight) for the MI centre.
    ties: how equal best responses are resolved: ``first`` in row-major order (DESIGN.md) or the
        ``centre``-most (a flat response map then does not move the box).
    samples: sub-samples per cell side when resampling the frame to cells: each cell is the mean
        of ``samples x samples`` pixel reads (1: the pixel at the cell centre). The default 2
        also smooths sub-pixel box positions; on the dough clip it halves TE against 1.
    counter_dtype: ``uint8`` (default; the cap must be <= 255), ``uint16`` or ``int32``.
    seed: seed of the n-tuple mapping.

    Levers beyond the papers:

    memory: ``two_class`` (an object and a surroundings memory, :mod:`jwnn.track.memory`) or
        [``single``] (the papers' one DRASiW memory, trained by ``policy``).
    rate, surround_rate: learning (and forgetting) rates of the object and surroundings memories.
    surround: distance of the ring of surroundings windows, as a fraction of R; distractors: how
        many of the strongest peaks away from the best window also train the surroundings [0].
    vote: ``ratio`` (per-RAM log ratio of the two memories: only what belongs to the target
        votes, counted by value) or [``hit``] (seen / not seen in each memory).
    eps, score_clip: the log ratio's prior count and bound.
    scales: box size factors probed every frame [``(1.0,)``]; aspect: also probe the aspect
        ratio changes ``(1 + a, 1 / (1 + a))`` [0]; scale_penalty: score factor of any probe other
        than the plain one; scale_rate: how far the box size follows the chosen probe per frame.
    velocity: weight of the last displacement in the constant-velocity prior that centres the
        search [0: no prior]; coarse: stride of one more, wider probe [0: none], taken when it
        beats the fine search by ``coarse_margin``.
    recover: scan the frame for a lost target [False]: lost when the best score falls below
        ``lost_threshold`` of the reference, re-acquired when a window of the scan reaches
        ``reacquire`` of it; ``scan_tiles`` search regions a frame at window stride ``scan_stride``.
    mask_threshold: the object mask (``StepOutput.mask``, :mod:`jwnn.track.mask`) holds the cells
        whose RAMs' mean vote is above it (two-class memory), or, for the single memory, where
        the retina is on and the normalised mental image is above it; then a 3x3 majority.
    mask_source: two-class memory with the colour-likelihood code: the mask is the ``support``
        above ``mask_threshold``, the cells whose ``colour`` posterior is above 0.5 (the default: J 0.403
        against 0.366 for the support on four DAVIS clips, experiments/segmentation.py), or ``both``.
    mask_cells: the object mask is made by the pixel-colour segmenter (:mod:`jwnn.track.segment`) on
        a grid of this many cells a side over the box, from a fine HSV colour model of the object
        against its surroundings that learns from its own masks [0: the mask is in retina cells, by
        ``mask_source`` / ``mask_threshold`` above]. mask_posterior: the segmenter's mask holds the
        cells whose colour posterior is above it.
    box_refit: the reported box moves this share of the way from the tracking window to the
        bounding box of the object mask [0: the window itself]; the tracking window is not changed.
    box_fit: the box size (per axis, so the aspect can change) moves this share of the way to the
        extent of the object-coloured cells (colour posterior > 0.5) around the chosen window, from
        their moments (:func:`jwnn.track.tracker.colour_extent`), at most a factor 1.1 a frame
        [0: the size follows the scale probes alone]. Off for a filter without the ``likelihood`` code.
    subcell: refine the best window to a fraction of a step (a parabola through the peak) [False].
    learn_threshold: the memory learns only while the best score is at least this share of its
        running reference [0: always].
    """

    n: int = 6
    radius: int = 8
    stride: int = 1
    max_cells: int = 16
    cap: int = 8
    init_repeats: int = 8
    threshold: int = 0
    filter: str = "multi"
    filter_params: tuple = ()
    policy: str = "forget"
    centre: str = "plain"
    ties: str = "first"
    samples: int = 2
    seed: int = 0
    completion: str = "wrap"
    counter_dtype: str = "uint8"
    memory: str = "two_class"
    rate: float = 0.05
    surround_rate: float = 0.1
    surround: float = 1.0
    distractors: int = 4
    vote: str = "ratio"
    eps: float = 0.01
    score_clip: float = 4.0
    scales: tuple = (0.95, 1.0, 1.05)
    aspect: float = 0.0
    scale_penalty: float = 0.97
    scale_rate: float = 1.0
    velocity: float = 0.0
    coarse: int = 0
    coarse_margin: float = 1.1
    learn_threshold: float = 0.0
    subcell: bool = True
    mask_threshold: float = 0.0
    mask_source: str = "colour"
    mask_cells: int = 128
    mask_posterior: float = 0.8
    box_refit: float = 0.0
    box_fit: float = 0.3
    recover: bool = True
    lost_threshold: float = 0.3
    reacquire: float = 0.6
    scan_tiles: int = 4
    scan_stride: int = 2

    def __post_init__(self):
        check_tuple_size(self.n)
        for name in ("radius", "stride", "max_cells", "cap", "init_repeats", "samples"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool):
                raise TypeError(f"TrackerConfig.{name} must be an int; got {v!r}")
        if self.radius < 0:
            raise ValueError(f"TrackerConfig.radius must be >= 0; got {self.radius}")
        for name in ("stride", "max_cells", "cap", "init_repeats", "samples"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrackerConfig.{name} must be >= 1; got {getattr(self, name)}")
        if self.policy not in POLICIES:
            raise ValueError(f"policy must be one of {POLICIES}; got {self.policy!r}")
        if self.centre not in CENTRES:
            raise ValueError(f"centre must be one of {CENTRES}; got {self.centre!r}")
        if self.ties not in ("first", "centre"):
            raise ValueError(f"ties must be 'first' or 'centre'; got {self.ties!r}")
        if self.completion not in COMPLETIONS:
            raise ValueError(f"completion must be one of {COMPLETIONS}; got {self.completion!r}")
        if self.counter_dtype not in ("uint8", "uint16", "int32"):
            raise ValueError(f"counter_dtype must be uint8, uint16 or int32; got {self.counter_dtype!r}")
        limit = {"uint8": 255, "uint16": 65535, "int32": 2**31 - 1}[self.counter_dtype]
        if self.cap > limit:
            raise ValueError(f"cap {self.cap} does not fit counter_dtype {self.counter_dtype} (max {limit})")
        if self.memory not in MEMORIES:
            raise ValueError(f"memory must be one of {MEMORIES}; got {self.memory!r}")
        if self.mask_source not in ("support", "colour", "both"):
            raise ValueError(f"mask_source must be support, colour or both; got {self.mask_source!r}")
        if self.vote not in VOTES:
            raise ValueError(f"vote must be one of {VOTES}; got {self.vote!r}")
        for name in ("subcell", "recover"):
            if not isinstance(getattr(self, name), bool):
                raise TypeError(f"TrackerConfig.{name} must be True or False; got {getattr(self, name)!r}")
        if not isinstance(self.mask_cells, int) or isinstance(self.mask_cells, bool) or not 0 <= self.mask_cells <= 512:
            raise ValueError(f"TrackerConfig.mask_cells must be an int in 0..512 (0: the retina cells); got {self.mask_cells!r}")
        for name in ("scan_tiles", "scan_stride"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"TrackerConfig.{name} must be an int >= 1; got {v!r}")
        for name in ("distractors", "coarse"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 0:
                raise ValueError(f"TrackerConfig.{name} must be an int >= 0; got {v!r}")
        if self.coarse == 1:
            raise ValueError("TrackerConfig.coarse is a window stride >= 2 (0 turns the coarse probe off)")
        for name, lo, hi in (("rate", 0.0, 1.0), ("surround_rate", 0.0, 1.0), ("scale_rate", 0.0, 1.0),
                             ("velocity", 0.0, 1.0), ("scale_penalty", 0.0, 1.0), ("learn_threshold", 0.0, 1.0),
                             ("lost_threshold", 0.0, 1.0), ("reacquire", 0.0, 2.0),
                             ("box_refit", 0.0, 1.0), ("box_fit", 0.0, 1.0), ("mask_posterior", 0.0, 1.0), ("mask_threshold", -10.0, 10.0)):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not (lo <= v <= hi):
                raise ValueError(f"TrackerConfig.{name} must be a number in [{lo}, {hi}]; got {v!r}")
        for name in ("surround", "eps", "score_clip", "coarse_margin"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not (math.isfinite(v) and v > 0):
                raise ValueError(f"TrackerConfig.{name} must be a number > 0; got {v!r}")
        if not isinstance(self.aspect, (int, float)) or not (0.0 <= self.aspect < 1.0):
            raise ValueError(f"TrackerConfig.aspect must be in [0, 1); got {self.aspect!r}")
        scales = (self.scales,) if isinstance(self.scales, (int, float)) else tuple(self.scales)
        if not scales or any(not isinstance(f, (int, float)) or isinstance(f, bool) or not (0.5 <= f <= 2.0) for f in scales):
            raise ValueError(f"TrackerConfig.scales must be size factors in [0.5, 2]; got {self.scales!r}")
        if len(set(float(f) for f in scales)) != len(scales):
            raise ValueError(f"TrackerConfig.scales lists a factor twice: {self.scales!r}")
        object.__setattr__(self, "scales", tuple(float(f) for f in scales))
        if isinstance(self.filter_params, dict):
            object.__setattr__(self, "filter_params", tuple(sorted(self.filter_params.items())))
        make_filter(self.filter, **dict(self.filter_params))  # validates name and parameters

    @classmethod
    def paper(cls, **changes) -> "TrackerConfig":
        """The pizza-making papers' tracker, exactly: one DRASiW memory, Gregor filter, n = 8,
        R = 10, a 70-cell retina, forgetting with cap 8, a fixed box (``changes`` override)."""
        return cls(**{**PAPER, **changes})

    @property
    def preset(self) -> str | None:
        """``"paper"`` or ``"default"`` when this config is one of the presets, else None."""
        if self == TrackerConfig.paper():
            return "paper"
        return "default" if self == TrackerConfig() else None

    def replace(self, **changes) -> "TrackerConfig":
        return dataclasses.replace(self, **changes)

    def make_filter(self):
        return make_filter(self.filter, **dict(self.filter_params))

    def retina_for(self, box_wh) -> tuple[int, int]:
        """Retina ``(h, w)`` in cells for a box of ``(w, h)`` pixels."""
        bw, bh = float(box_wh[0]), float(box_wh[1])
        cell = max(1.0, max(bw, bh) / self.max_cells)
        return (max(1, int(round(bh / cell))), max(1, int(round(bw / cell))))

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["filter_params"] = dict(self.filter_params)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "TrackerConfig":
        d = dict(d)
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown tracker settings {sorted(unknown)}; known: {sorted(known)}")
        if "filter_params" in d and isinstance(d["filter_params"], dict):
            d["filter_params"] = tuple(sorted(d["filter_params"].items()))
        if isinstance(d.get("scales"), list):
            d["scales"] = tuple(d["scales"])
        return cls(**d)


# The papers' tracker: every lever off (the values TrackerConfig had before the levers existed).
PAPER = dict(n=8, radius=10, stride=1, max_cells=70, cap=8, init_repeats=8, threshold=0, filter="gregor",
             filter_params=(), policy="forget", centre="plain", ties="first", samples=2, seed=0,
             completion="wrap", counter_dtype="uint8", memory="single", distractors=0, vote="hit",
             scales=(1.0,), aspect=0.0, velocity=0.0, coarse=0, learn_threshold=0.0, subcell=False, recover=False, box_refit=0.0, box_fit=0.0,
             mask_threshold=0.0, mask_cells=0)
PRESETS = ("default", "paper")
