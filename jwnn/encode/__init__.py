"""Binarisation filters (search region -> bit retina) and integer codes, one module each.

Every filter is built by a factory taking its parameters as keyword settings and returns a
:class:`~jwnn.encode.base.Filter` (``init(region, geom) -> fstate``,
``apply(fstate, region, geom) -> (bits, fstate')``); see :mod:`jwnn.encode.base`.

Filters (name: settings with defaults -> bits per cell B, fstate):

- ``gregor``: alpha=0.5, beta=0.8 (fractions in (0, 1]), bins=(16, 4, 4) -> B = 1, ``()``
- ``otsu``: focus=0.5 -> B = 1, :class:`~jwnn.encode.otsu.OtsuState`
- ``kalman``: tolerance=40, process_noise=4, measurement_noise=64, initial_variance=None,
  focus=0.5 -> B = 1, :class:`~jwnn.encode.kalman.KalmanState`
- ``kirsch``: threshold=24 (grey levels of step contrast) -> B = 1, ``()``
- ``graycolour`` (alias ``graycode``): levels=8 -> B = 3 * ceil(log2 levels), ``()``
- ``grabcut``: iterations=3, seed=0 -> B = 1, ``()``; runs on the host (``jittable=False``)
- ``multi``: codes=("colour", "census", "likelihood"), levels=4, census=4, census_threshold=4,
  orientations=4, gradient_threshold=8, likelihood_levels=3, likelihood_rate=0.1, alpha=0.5,
  bins=(16, 4, 4) -> B = the codes' planes, ``ColourModel`` with the likelihood code else ``()``
  (several codes per cell: colour, opponent, census, gradient, likelihood; see :mod:`jwnn.encode.multi`)
"""
from __future__ import annotations

from typing import Callable

from jwnn.encode.base import Filter, Geometry
from jwnn.encode.grabcut import grabcut
from jwnn.encode.graycolour import graycolour
from jwnn.encode.gregor import gregor
from jwnn.encode.kalman import kalman
from jwnn.encode.kirsch import kirsch
from jwnn.encode.multi import multi
from jwnn.encode.otsu import otsu

FILTERS: dict[str, Callable[..., Filter]] = {
    "gregor": gregor,
    "otsu": otsu,
    "kalman": kalman,
    "kirsch": kirsch,
    "graycolour": graycolour,
    "grabcut": grabcut,
    "multi": multi,
}
# DESIGN.md's data-flow diagram calls the Gray-code colour filter "graycode"
ALIASES: dict[str, str] = {"graycode": "graycolour"}


def make_filter(name: str, **params) -> Filter:
    """Build the filter called ``name`` with its settings, e.g. ``make_filter("gregor", alpha=0.4)``."""
    name = ALIASES.get(name, name)
    if name not in FILTERS:
        raise ValueError(f"unknown filter {name!r}; valid names are: {', '.join(FILTERS)}")
    try:
        return FILTERS[name](**params)
    except TypeError as e:
        if "unexpected keyword" in str(e):
            raise TypeError(f"filter {name!r}: {e}") from None
        raise


__all__ = [
    "Filter",
    "Geometry",
    "FILTERS",
    "ALIASES",
    "make_filter",
    "gregor",
    "otsu",
    "kalman",
    "kirsch",
    "graycolour",
    "grabcut",
    "multi",
]
