"""The frozen configuration of the DRASiW tracker (hashable: one compiled step per config)."""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from jwnn.encode import make_filter
from jwnn.mapping import COMPLETIONS, check_tuple_size

POLICIES = ("forget", "reset", "accumulate", "frozen")
CENTRES = ("plain", "robust")


@dataclass(frozen=True)
class TrackerConfig:
    """Settings of the DRASiW tracker (defaults from the pizza-making papers where they say).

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
    """

    n: int = 8
    radius: int = 10
    stride: int = 1
    max_cells: int = 70
    cap: int = 8
    init_repeats: int = 8
    threshold: int = 0
    filter: str = "gregor"
    filter_params: tuple = ()
    policy: str = "forget"
    centre: str = "plain"
    ties: str = "first"
    samples: int = 2
    seed: int = 0
    completion: str = "wrap"
    counter_dtype: str = "uint8"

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
        if isinstance(self.filter_params, dict):
            object.__setattr__(self, "filter_params", tuple(sorted(self.filter_params.items())))
        make_filter(self.filter, **dict(self.filter_params))  # validates name and parameters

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
        return cls(**d)
