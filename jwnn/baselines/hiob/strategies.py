"""When the online CNN is updated: one rule (lower bound, upper bound, forced interval) and the six
presets of the HIOB paper.

A frame ``t >= 1`` triggers an update when its confidence lies in the band
``lower <= conf <= upper`` (each bound inclusive or strict, either may be absent) or when
``t - t_last >= interval`` frames have passed since the last update (the initial training at
frame 0 counts as one). A rule with no band and no interval never fires.

======== ============================== =====================================
preset    band                           forced interval
======== ============================== =====================================
none      -                              -
full      every frame                    -
static    -                              20
dynamic   conf < 0.4                     -
lcc       conf <= 0.4                    20
hgc       0.2 <= conf <= 0.4             20
======== ============================== =====================================
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Optional


@dataclass(frozen=True)
class UpdateRule:
    """``band = (lower, upper)``; ``None`` for no band. ``interval``: forced update every so many
    frames without an update (``None`` = never forced)."""

    band: Optional[tuple[float, float]] = None
    lower_strict: bool = False
    upper_strict: bool = False
    interval: Optional[int] = None

    def __post_init__(self):
        if self.band is not None:
            lo, hi = self.band
            if not lo <= hi:
                raise ValueError(f"update band needs lower <= upper; got {self.band}")
        if self.interval is not None and (int(self.interval) != self.interval or self.interval < 1):
            raise ValueError(f"update interval must be a positive integer or None; got {self.interval!r}")

    def in_band(self, conf: float) -> bool:
        if self.band is None:
            return False
        lo, hi = self.band
        ok_lo = conf > lo if self.lower_strict else conf >= lo
        ok_hi = conf < hi if self.upper_strict else conf <= hi
        return bool(ok_lo and ok_hi)

    def fires(self, conf: float, frames_since_update: int) -> bool:
        """Update on this frame? ``frames_since_update`` = t - t_last (>= 1)."""
        if self.interval is not None and frames_since_update >= self.interval:
            return True
        return self.in_band(float(conf))


INF = float("inf")

PRESETS: dict[str, UpdateRule] = {
    "none": UpdateRule(),
    "full": UpdateRule(band=(-INF, INF)),
    "static": UpdateRule(interval=20),
    "dynamic": UpdateRule(band=(-INF, 0.4), upper_strict=True),
    "lcc": UpdateRule(band=(-INF, 0.4), interval=20),
    "hgc": UpdateRule(band=(0.2, 0.4), interval=20),
}


def get_rule(rule) -> UpdateRule:
    """An UpdateRule from itself or a preset name (case-insensitive)."""
    if isinstance(rule, UpdateRule):
        return rule
    if isinstance(rule, str) and rule.lower() in PRESETS:
        return PRESETS[rule.lower()]
    raise ValueError(f"unknown update strategy {rule!r}; expected one of {sorted(PRESETS)} or an UpdateRule")


def update_frames(rule, confs: Iterable[float]) -> list[int]:
    """Frames ``t`` (1-based: ``confs[0]`` is frame 1) on which ``rule`` updates, frame 0 being the
    initial training."""
    r = get_rule(rule)
    last = 0
    out = []
    for t, c in enumerate(confs, start=1):
        if r.fires(c, t - last):
            out.append(t)
            last = t
    return out
