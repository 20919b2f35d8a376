"""The parts of a :class:`~jwnn.track.config.TrackerConfig`: frozen, hashable sub-configs, each checking
its own fields when made.

- :class:`Retina`: the grid over the box, the n-tuple mapping, the resampling, the mental image's centre;
- :class:`Encoder`: the binarisation filter (name and settings);
- :class:`TwoClass` or :class:`Single`: the memory (both have :class:`Memory`'s ``learn_threshold``);
- :class:`Search`: the probes of a frame and how the box moves (sub-cell peak, scale, box fit);
- :class:`Recovery`: the lost target and its tile search (``None`` in a config: recovery off);
- :class:`Mask`: the object mask, the pixel-colour segmenter's settings, the box refit.

A part's error names the field by its flat name (:data:`jwnn.track.flat.FLAT`), as
``TrackerConfig.<flat name>``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from jwnn.encode import make_filter
from jwnn.mapping import COMPLETIONS, check_tuple_size
from jwnn.track.flat import FLAT_NAME

__all__ = ["Retina", "Encoder", "Memory", "TwoClass", "Single", "Search", "Recovery", "Mask", "MEMORIES", "POLICIES",
           "CENTRES", "VOTES", "COUNTER_DTYPES"]

POLICIES = ("forget", "reset", "accumulate", "frozen")
CENTRES = ("plain", "robust")
VOTES = ("ratio", "hit")
CONFIDENCES = ("ratio", "prominence")
COUNTER_DTYPES = {"uint8": 255, "uint16": 65535, "int32": 2**31 - 1}  # each counter dtype's largest count

# ----------------------------------------------------------------------------- checks
def _name(obj, fld: str) -> str:
    return "TrackerConfig." + FLAT_NAME[obj.PART, fld]


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _whole(obj, fld: str, lo: int, error=TypeError):
    """An int (not a bool) >= ``lo``; a value of another type raises ``error``."""
    v = getattr(obj, fld)
    if not isinstance(v, int) or isinstance(v, bool):
        raise error(f"{_name(obj, fld)} must be an int; got {v!r}")
    if v < lo:
        raise ValueError(f"{_name(obj, fld)} must be >= {lo}; got {v}")


def _within(obj, fld: str, lo: float, hi: float):
    v = getattr(obj, fld)
    if not _number(v) or not (lo <= v <= hi):
        raise ValueError(f"{_name(obj, fld)} must be a number in [{lo}, {hi}]; got {v!r}")


def _positive(obj, fld: str):
    v = getattr(obj, fld)
    if not _number(v) or not (math.isfinite(v) and v > 0):
        raise ValueError(f"{_name(obj, fld)} must be a number > 0; got {v!r}")


def _at_least(obj, fld: str, lo: float):
    v = getattr(obj, fld)
    if not _number(v) or not (math.isfinite(v) and v >= lo):
        raise ValueError(f"{_name(obj, fld)} must be a finite number >= {lo}; got {v!r}")


def _one_of(obj, fld: str, options):
    v = getattr(obj, fld)
    if v not in options:
        raise ValueError(f"{FLAT_NAME[obj.PART, fld]} must be one of {tuple(options)}; got {v!r}")


def _flag(obj, fld: str):
    if not isinstance(getattr(obj, fld), bool):
        raise TypeError(f"{_name(obj, fld)} must be True or False; got {getattr(obj, fld)!r}")


def _floats(obj, fld: str):
    """A number field kept as a float (a field that was a module constant)."""
    object.__setattr__(obj, fld, float(getattr(obj, fld)))


# ----------------------------------------------------------------------------- the parts
@dataclass(frozen=True)
class Retina:
    """The retina and what is read from it.

    max_cells: the retina is the initial box, downsampled so that its longer side has at most this
        many cells (70 keeps the paper's 70 x 70 retina for boxes up to 70 px).
    samples: sub-samples per cell side when resampling the frame to cells: each cell is the mean
        of ``samples x samples`` pixel reads (1: the pixel at the cell centre).
    n: tuple size (address bits per RAM); seed: seed of the n-tuple mapping; completion: how the
        last RAM is filled when the bits do not divide by n (:data:`jwnn.mapping.COMPLETIONS`).
    centre: ``plain`` centre of mass of the mental image or ``robust`` (Tukey biweight), the MI centre.
    """

    PART: ClassVar[str] = "retina"
    max_cells: int = 16
    samples: int = 2
    n: int = 6
    seed: int = 0
    completion: str = "wrap"
    centre: str = "plain"

    def __post_init__(self):
        check_tuple_size(self.n)
        for fld in ("max_cells", "samples"):
            _whole(self, fld, 1)
        _one_of(self, "centre", CENTRES)
        _one_of(self, "completion", COMPLETIONS)


@dataclass(frozen=True)
class Encoder:
    """The binarisation filter: ``name`` (see ``jwnn.encode.FILTERS``; the flat ``filter``) and its
    settings ``params`` (the flat ``filter_params``) as a sorted tuple of (name, value) pairs
    (hashable; a dict is sorted into one), e.g. ``(("alpha", 0.5),)``."""

    PART: ClassVar[str] = "encoder"
    name: str = "multi"
    params: tuple = ()

    def __post_init__(self):
        if isinstance(self.params, dict):
            object.__setattr__(self, "params", tuple(sorted(self.params.items())))
        self.make()  # checks the name and the settings

    def make(self):
        """The filter (:func:`jwnn.encode.make_filter`)."""
        return make_filter(self.name, **dict(self.params))


@dataclass(frozen=True)
class Memory:
    """What both memories have. learn_threshold: the memory learns only while the best score is at
    least this share of its running reference [0: always]."""

    PART: ClassVar[str] = "memory"
    learn_threshold: float = 0.0

    def __post_init__(self):
        _within(self, "learn_threshold", 0.0, 1.0)


@dataclass(frozen=True)
class TwoClass(Memory):
    """The two-class memory (:mod:`jwnn.track.memory`): an object and a surroundings memory on the
    same mapping (the flat ``memory="two_class"``).

    rate, surround_rate: learning (and forgetting) rates of the object and surroundings memories.
    surround: distance of the ring of surroundings windows, as a fraction of R; distractors: how
        many of the strongest peaks away from the best window also train the surroundings [0].
    vote: ``ratio`` (per-RAM log ratio of the two memories: only what belongs to the target
        votes, counted by value) or [``hit``] (seen / not seen in each memory).
    eps, score_clip: the log ratio's prior count and bound.
    confidence: what the loss test and the learning gate read: [``ratio``] the best score over its
        running reference; ``prominence`` the best score's height over the map's mean against the
        reference's height over it (the signed scores of a new view can all be negative while the
        target's window still stands out: the ratio then calls it lost and the memory stops learning).
    """

    KIND: ClassVar[str] = "two_class"
    rate: float = 0.05
    surround_rate: float = 0.1
    surround: float = 1.0
    distractors: int = 4
    vote: str = "ratio"
    eps: float = 0.01
    score_clip: float = 4.0
    confidence: str = "ratio"

    def __post_init__(self):
        super().__post_init__()
        _one_of(self, "confidence", CONFIDENCES)
        for fld in ("rate", "surround_rate"):
            _within(self, fld, 0.0, 1.0)
        for fld in ("surround", "eps", "score_clip"):
            _positive(self, fld)
        _whole(self, "distractors", 0, ValueError)
        _one_of(self, "vote", VOTES)


@dataclass(frozen=True)
class Single(Memory):
    """The papers' one DRASiW memory of counters (the flat ``memory="single"``), trained by ``policy``.

    policy: ``forget`` (DRASiW +1 / -1), ``reset`` (clear and retrain on the best window),
        ``accumulate`` (+1 only, capped), ``frozen`` (train on the first frame only).
    cap: counter saturation; with the ``forget`` policy it is also how many frames a pattern
        survives once it stops being seen.
    init_repeats: training passes on the first frame (memory of the initial shape), capped at cap.
    threshold: response threshold b (a RAM answers when its addressed counter is > b).
    counter_dtype: ``uint8`` (the cap must be <= 255), ``uint16`` or ``int32``.
    """

    KIND: ClassVar[str] = "single"
    policy: str = "forget"
    cap: int = 8
    init_repeats: int = 8
    threshold: int = 0
    counter_dtype: str = "uint8"

    def __post_init__(self):
        super().__post_init__()
        for fld in ("cap", "init_repeats"):
            _whole(self, fld, 1)
        _one_of(self, "policy", POLICIES)
        if self.counter_dtype not in COUNTER_DTYPES:
            raise ValueError(f"counter_dtype must be uint8, uint16 or int32; got {self.counter_dtype!r}")
        limit = COUNTER_DTYPES[self.counter_dtype]
        if self.cap > limit:
            raise ValueError(f"cap {self.cap} does not fit counter_dtype {self.counter_dtype} (max {limit})")


MEMORIES = {TwoClass.KIND: TwoClass, Single.KIND: Single}


@dataclass(frozen=True)
class Search:
    """The probes of a frame and how the box moves to the best one.

    radius: window radius R, (2R+1)^2 window positions; stride: window step in retina cells.
    ties: how equal best responses are resolved: ``first`` in row-major order (DESIGN.md) or the
        ``centre``-most (a flat response map then does not move the box).
    scales: box size factors probed every frame [``(1.0,)``]; aspect: also probe the aspect
        ratio changes ``(1 + a, 1 / (1 + a))`` [0]; scale_penalty: score factor of any probe other
        than the plain one; scale_rate: how far the box size follows the chosen probe per frame.
    velocity: weight of the last displacement in the constant-velocity prior that centres the
        search [0: no prior]; coarse: stride of one more, wider probe [0: none], taken when it
        beats the fine search by ``coarse_margin``.
    subcell: refine the best window to a fraction of a step (a parabola through the peak) [False].
    box_fit: the box size (per axis) moves this share of the way to the extent of the
        object-coloured cells (colour posterior > 0.5) around the chosen window
        (:func:`jwnn.track.boxfit.colour_extent`) [0: the size follows the scale probes alone]; it
        needs a filter with the ``likelihood`` code. fit_step: the most the size follows that
        extent in one frame (a factor per axis); fit_floor: rows / columns with at least this share
        of the fullest one's object cells count; fit_pad: cells added to the spanned rows / columns;
        fit_contrast: the size follows the colour only while the window is this much more
        object-coloured (a share of its cells) than the band around it.
    """

    PART: ClassVar[str] = "search"
    radius: int = 8
    stride: int = 1
    ties: str = "first"
    scales: tuple = (0.95, 1.0, 1.05)
    aspect: float = 0.0
    scale_penalty: float = 0.97
    scale_rate: float = 1.0
    velocity: float = 0.0
    coarse: int = 0
    coarse_margin: float = 1.1
    subcell: bool = True
    box_fit: float = 0.3
    fit_step: float = 1.1
    fit_floor: float = 0.35
    fit_pad: float = 0.5
    fit_contrast: float = 0.5

    def __post_init__(self):
        _whole(self, "radius", 0)
        _whole(self, "stride", 1)
        if self.ties not in ("first", "centre"):
            raise ValueError(f"ties must be 'first' or 'centre'; got {self.ties!r}")
        _flag(self, "subcell")
        _whole(self, "coarse", 0, ValueError)
        if self.coarse == 1:
            raise ValueError("TrackerConfig.coarse is a window stride >= 2 (0 turns the coarse probe off)")
        for fld in ("scale_rate", "velocity", "scale_penalty", "box_fit", "fit_floor"):
            _within(self, fld, 0.0, 1.0)
        _within(self, "fit_contrast", -1.0, 1.0)
        _positive(self, "coarse_margin")
        _at_least(self, "fit_step", 1.0)
        _at_least(self, "fit_pad", 0.0)
        for fld in ("fit_step", "fit_floor", "fit_pad", "fit_contrast"):
            _floats(self, fld)
        if not _number(self.aspect) or not (0.0 <= self.aspect < 1.0):
            raise ValueError(f"TrackerConfig.aspect must be in [0, 1); got {self.aspect!r}")
        scales = (self.scales,) if _number(self.scales) else tuple(self.scales)
        if not scales or any(not _number(f) or not (0.5 <= f <= 2.0) for f in scales):
            raise ValueError(f"TrackerConfig.scales must be size factors in [0.5, 2]; got {self.scales!r}")
        if len(set(float(f) for f in scales)) != len(scales):
            raise ValueError(f"TrackerConfig.scales lists a factor twice: {self.scales!r}")
        object.__setattr__(self, "scales", tuple(float(f) for f in scales))


@dataclass(frozen=True)
class Recovery:
    """A lost target and its recovery (a config's ``recovery=None``, the flat ``recover=False``: off).

    lost_threshold: the target is lost when the best score falls below this share of the
        reference (then nothing is learned and the box keeps its size); reacquire: re-acquired when
        a window of the tile search reaches this share of it and beats the usual search;
        scan_tiles: search regions of the frame a frame, at window stride ``scan_stride``.
    """

    PART: ClassVar[str] = "recovery"
    lost_threshold: float = 0.3
    reacquire: float = 0.6
    scan_tiles: int = 4
    scan_stride: int = 2

    def __post_init__(self):
        _within(self, "lost_threshold", 0.0, 1.0)
        _within(self, "reacquire", 0.0, 2.0)
        for fld in ("scan_tiles", "scan_stride"):
            v = getattr(self, fld)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{_name(self, fld)} must be an int >= 1; got {v!r}")


@dataclass(frozen=True)
class Mask:
    """The object mask (``StepOutput.mask``) and the reported box's refit to it.

    threshold (flat ``mask_threshold``): with ``cells = 0`` the mask is in retina cells: the cells
        whose RAMs' mean vote is above it (two-class memory), or, for the single memory, where the
        retina is on and the normalised mental image is above it; then a 3x3 majority.
    source (``mask_source``): two-class memory with the colour-likelihood code: the retina-cell mask
        is the ``support`` above ``threshold``, the cells whose ``colour`` posterior is above 0.5, or
        ``both``.
    cells (``mask_cells``): the mask is made by the pixel-colour segmenter (:mod:`jwnn.track.segment`)
        on a grid of this many cells a side over the box, from a fine colour model of the object
        against its surroundings that learns from its own masks [0: the retina-cell mask above].
    posterior (``mask_posterior``): the segmenter's mask holds the cells whose colour posterior is
        above it (then a 3 x 3 opening and closing).
    box_refit: the reported box moves this share of the way from the tracking window to the
        bounding box of the retina-cell mask [0: the window itself]; the tracking window is not changed.

    The segmenter's colour model (flat names ``mask_<field>``): ``bins`` joint HSV bins (hue,
    saturation, value) and ``rgb_levels**3`` joint RGB bins (0: the HSV histogram alone; a power of
    two up to ``2**lut_bits``), the HSV bin looked up from the colour quantised to ``lut_bits`` bits
    a channel; ``samples`` reads per cell side on the mask's grid. The surroundings are the box
    grown ``ring`` times less the box, on a grid of at most ``ring_cells`` cells a side read
    ``ring_samples`` times per cell side. After a frame the tracker learned from, the densities move
    ``rate`` of the way towards that frame's, the object's from every ``update_stride``-th cell of
    the mask per axis (the box's cells while the mask holds under ``min_share`` of the grid).
    """

    PART: ClassVar[str] = "mask"
    threshold: float = 0.0
    source: str = "colour"
    cells: int = 128
    posterior: float = 0.8
    box_refit: float = 0.0
    bins: tuple = (32, 8, 8)
    rgb_levels: int = 16
    lut_bits: int = 6
    ring: float = 2.0
    rate: float = 0.1
    min_share: float = 0.02
    samples: int = 1
    ring_cells: int = 48
    ring_samples: int = 2
    update_stride: int = 2

    def __post_init__(self):
        _one_of(self, "source", ("support", "colour", "both"))
        if not isinstance(self.cells, int) or isinstance(self.cells, bool) or not 0 <= self.cells <= 512:
            raise ValueError(f"TrackerConfig.mask_cells must be an int in 0..512 (0: the retina cells); got "
                             f"{self.cells!r}")
        _within(self, "threshold", -10.0, 10.0)
        for fld in ("posterior", "box_refit", "rate", "min_share"):
            _within(self, fld, 0.0, 1.0)
        _at_least(self, "ring", 1.0)
        for fld in ("samples", "ring_cells", "ring_samples", "update_stride"):
            _whole(self, fld, 1, ValueError)
        _whole(self, "lut_bits", 1, ValueError)
        if self.lut_bits > 8:
            raise ValueError(f"TrackerConfig.mask_lut_bits must be <= 8; got {self.lut_bits}")
        _whole(self, "rgb_levels", 0, ValueError)
        if self.rgb_levels & (self.rgb_levels - 1) or self.rgb_levels > 2**self.lut_bits:
            raise ValueError(f"TrackerConfig.mask_rgb_levels must be 0 or a power of two up to 2**mask_lut_bits; "
                             f"got {self.rgb_levels}")
        bins = tuple(self.bins) if isinstance(self.bins, (list, tuple)) else ()
        if len(bins) != 3 or any(not isinstance(b, int) or isinstance(b, bool) or b < 1 for b in bins):
            raise ValueError(f"TrackerConfig.mask_bins must be three ints >= 1 (hue, saturation, value); got "
                             f"{self.bins!r}")
        object.__setattr__(self, "bins", bins)
        for fld in ("ring", "rate", "min_share"):
            _floats(self, fld)

    @property
    def n_bins(self) -> int:
        """The length of the segmenter's densities: the HSV bins, then the RGB bins."""
        h, s, v = self.bins
        return h * s * v + (self.rgb_levels**3 if self.rgb_levels else 0)
