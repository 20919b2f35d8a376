"""HIOB-style CNN baseline: VGG16 features, feature selection, an online CNN trained with optax,
summed-area-table candidates and confidence-gated updates (Heinrich et al., HIOB; Wang et al., FCNT).

For the harness: ``PRESETS`` (name -> constructor keywords), ``make_hiob(name, seed=0, **overrides)``
and ``weights_available()``; the same pipeline with a weightless head instead of the online CNN
(:mod:`.wnn`, :mod:`.wnn_tracker`): ``WNN_PRESETS``, ``make_hiob_wnn`` and ``wnn_missing(name)``.
"""
from __future__ import annotations

from .strategies import PRESETS as UPDATE_PRESETS, UpdateRule
from .tracker import STAGES, TINY, HiobConfig, HiobTracker
from .weights import WeightsMissingError, weights_available
from .wnn_tracker import WNN_PRESETS, HiobWnnTracker, WnnConfig, make_hiob_wnn, wnn_missing

PRESETS: dict[str, dict] = {
    "hiob": dict(strategy="hgc", s=368),
    "hiob-none": dict(strategy="none", s=368),
    "hiob-full": dict(strategy="full", s=368),
    "hiob-static": dict(strategy="static", s=368),
    "hiob-dynamic": dict(strategy="dynamic", s=368),
    "hiob-lcc": dict(strategy="lcc", s=368),
    "hiob-hgc": dict(strategy="hgc", s=368),
    "hiob-fast": dict(strategy="hgc", s=200),
}


def make_hiob(name: str = "hiob", seed: int = 0, **overrides) -> HiobTracker:
    """A HiobTracker for a preset name of ``PRESETS``; ``overrides`` replace its keywords."""
    if name not in PRESETS:
        raise ValueError(f"unknown HIOB preset {name!r}; expected one of {sorted(PRESETS)}")
    kw = {**PRESETS[name], **overrides}
    return HiobTracker(name=name, seed=seed, **kw)


__all__ = ["PRESETS", "make_hiob", "weights_available", "HiobTracker", "HiobConfig", "UpdateRule",
           "UPDATE_PRESETS", "STAGES", "TINY", "WeightsMissingError", "WNN_PRESETS", "HiobWnnTracker",
           "WnnConfig", "make_hiob_wnn", "wnn_missing"]
