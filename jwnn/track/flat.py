"""The flat names of the tracker's settings: the one table from each flat name (``n``, ``radius``,
``filter``, ``mask_cells``, ...; the fields of the flat config the parts replaced, then the module
constants that became fields) to its part and field in :class:`~jwnn.track.config.TrackerConfig`
(:mod:`jwnn.track.parts`). ``TrackerConfig(**flat)``, ``replace``, ``flat`` / ``to_dict``, reading
``config.<flat name>`` and the settings grammar (``--set n=6``) all go through it."""
from __future__ import annotations

__all__ = ["FLAT", "FLAT_NAME", "NEW"]

#: flat name -> (part, field); "memory" is the memory's kind (TwoClass or Single), "recover" whether the
#: recovery part is there. The order is the flat dict's (to_dict) and the settings grammar's.
FLAT: dict[str, tuple[str, str | None]] = {
    "n": ("retina", "n"), "radius": ("search", "radius"), "stride": ("search", "stride"),
    "max_cells": ("retina", "max_cells"), "cap": ("memory", "cap"), "init_repeats": ("memory", "init_repeats"),
    "threshold": ("memory", "threshold"), "filter": ("encoder", "name"), "filter_params": ("encoder", "params"),
    "policy": ("memory", "policy"), "centre": ("retina", "centre"), "ties": ("search", "ties"),
    "samples": ("retina", "samples"), "seed": ("retina", "seed"), "completion": ("retina", "completion"),
    "counter_dtype": ("memory", "counter_dtype"), "memory": ("memory", None), "rate": ("memory", "rate"),
    "surround_rate": ("memory", "surround_rate"), "surround": ("memory", "surround"),
    "distractors": ("memory", "distractors"), "vote": ("memory", "vote"), "eps": ("memory", "eps"),
    "score_clip": ("memory", "score_clip"), "scales": ("search", "scales"), "aspect": ("search", "aspect"),
    "scale_penalty": ("search", "scale_penalty"), "scale_rate": ("search", "scale_rate"),
    "velocity": ("search", "velocity"), "coarse": ("search", "coarse"), "coarse_margin": ("search", "coarse_margin"),
    "learn_threshold": ("memory", "learn_threshold"), "subcell": ("search", "subcell"),
    "mask_threshold": ("mask", "threshold"), "mask_source": ("mask", "source"), "mask_cells": ("mask", "cells"),
    "mask_posterior": ("mask", "posterior"), "box_refit": ("mask", "box_refit"), "box_fit": ("search", "box_fit"),
    "recover": ("recovery", None), "lost_threshold": ("recovery", "lost_threshold"),
    "reacquire": ("recovery", "reacquire"), "scan_tiles": ("recovery", "scan_tiles"),
    "scan_stride": ("recovery", "scan_stride"),
    # once module constants (of jwnn.track.boxfit and jwnn.track.segment): in the flat dict only when
    # they differ from their defaults, so the flat dicts (and settings hashes) from before them stay
    "fit_step": ("search", "fit_step"), "fit_floor": ("search", "fit_floor"), "fit_pad": ("search", "fit_pad"),
    "fit_contrast": ("search", "fit_contrast"), "mask_bins": ("mask", "bins"),
    "mask_rgb_levels": ("mask", "rgb_levels"), "mask_lut_bits": ("mask", "lut_bits"), "mask_ring": ("mask", "ring"),
    "mask_rate": ("mask", "rate"), "mask_min_share": ("mask", "min_share"), "mask_samples": ("mask", "samples"),
    "mask_ring_cells": ("mask", "ring_cells"), "mask_ring_samples": ("mask", "ring_samples"),
    "mask_update_stride": ("mask", "update_stride"),
    "confidence": ("memory", "confidence"),
}
#: The flat names added after the 44 first ones (to_dict writes them only where they differ from
#: their defaults).
NEW = tuple(list(FLAT)[list(FLAT).index("fit_step"):])
#: (part, field) -> flat name.
FLAT_NAME = {(part, fld): flat for flat, (part, fld) in FLAT.items()}
