"""The binarisation-filter interface shared by every filter in :mod:`jwnn.encode`.

A filter turns the search region (the retina plus a margin of ``R * stride`` cells on every side,
already resampled to cells) into a bit retina of the same spatial size::

    region  float32 [Hr, Wr, 3], RGB values in 0..255      Hr = h + 2*margin, Wr = w + 2*margin
    bits    uint8   [Hr, Wr, B], values in {0, 1}           B = filter.bits_per_cell

A filter is an optax-style NamedTuple of pure functions::

    fstate        = filt.init(region, geom)             # on frame 0; () when stateless
    bits, fstate' = filt.apply(fstate, region, geom)    # every frame, frame 0 included

``geom`` is a :class:`Geometry`: static Python ints (hashable), so pass it by closure or as a
static argument of ``jax.jit``, never as a traced array. ``apply`` of every filter works under
``jax.jit`` and ``jax.vmap`` over a leading batch of regions and fstates (``in_axes=(0, 0, None)``);
host filters (``jittable=False``, GrabCut) do so through ``jax.pure_callback``.
"""
from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax.numpy as jnp
import numpy as np

from jwnn.fusion import rounded


class Geometry(NamedTuple):
    """Static (hashable) description of the search region.

    ``retina`` is the retina size ``(h, w)`` in cells; ``margin`` the cells of search margin on every
    side (``R * stride``). The region has shape ``(h + 2*margin, w + 2*margin)`` and the retina (the
    last box) sits in its centre, at rows ``margin .. margin+h`` and columns ``margin .. margin+w``.
    """

    retina: tuple[int, int]  # (h, w) retina size in cells
    margin: int  # cells of search margin on every side = R * stride

    @property
    def region_shape(self) -> tuple[int, int]:
        """``(Hr, Wr)`` of the search region."""
        h, w = self.retina
        return (h + 2 * self.margin, w + 2 * self.margin)


class Filter(NamedTuple):
    """A binarisation filter: ``init(region, geom) -> fstate``, ``apply(fstate, region, geom) -> (bits, fstate')``."""

    name: str
    init: Callable  # init(region, geom) -> fstate (a pytree; () when stateless)   [called on frame 0]
    apply: Callable  # apply(fstate, region, geom) -> (bits, fstate')
    bits_per_cell: int  # B: bits has shape [Hr, Wr, B] uint8 in {0,1}
    jittable: bool  # False for host filters (GrabCut), which run through jax.pure_callback
    planes: tuple = ()  # ((code, first plane, last plane + 1), ...) of a filter made of several codes


# ----------------------------------------------------------------------------------------------
# validation


def _is_static_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def check_geometry(geom) -> Geometry:
    """Validate a :class:`Geometry` (static positive ints) and return it as one."""
    if not isinstance(geom, tuple) or len(geom) != 2:
        raise TypeError(f"geom must be a Geometry(retina=(h, w), margin=m); got {geom!r}")
    retina, margin = geom
    if not isinstance(retina, (tuple, list)) or len(retina) != 2 or not all(_is_static_int(v) for v in retina):
        raise TypeError(
            f"geom.retina must be a tuple of two Python ints (h, w); got {retina!r}"
            " (pass geom by closure or as a static jit argument, not as an array)"
        )
    if not _is_static_int(margin):
        raise TypeError(
            f"geom.margin must be a Python int; got {margin!r}"
            " (pass geom by closure or as a static jit argument, not as an array)"
        )
    h, w = int(retina[0]), int(retina[1])
    if h < 1 or w < 1:
        raise ValueError(f"geom.retina must be at least 1 x 1 cells; got {retina}")
    if margin < 0:
        raise ValueError(f"geom.margin must be >= 0; got {margin}")
    return Geometry((h, w), int(margin))


def check_region(region, geom: Geometry, who: str = "filter"):
    """Validate a search region against ``geom`` and return it as float32 ``[Hr, Wr, 3]``.

    Works on traced arrays (the checks use static shapes and dtypes only).
    """
    geom = check_geometry(geom)
    region = jnp.asarray(region)
    if region.ndim != 3 or region.shape[-1] != 3:
        raise ValueError(
            f"{who}: region must be an RGB array [Hr, Wr, 3]; got shape {tuple(region.shape)}"
            " (for a batch of regions use jax.vmap)"
        )
    if tuple(region.shape[:2]) != geom.region_shape:
        raise ValueError(
            f"{who}: region shape {tuple(region.shape[:2])} does not match the geometry "
            f"(retina {geom.retina} + 2 * margin {geom.margin} = {geom.region_shape})"
        )
    if not (jnp.issubdtype(region.dtype, jnp.floating) or jnp.issubdtype(region.dtype, jnp.integer)):
        raise TypeError(f"{who}: region must hold real numbers 0..255; got dtype {region.dtype}")
    return region.astype(jnp.float32)


def prepare(region, geom, who: str = "filter"):
    """``(check_region(region, geom), check_geometry(geom))``: what every ``apply`` starts with."""
    geom = check_geometry(geom)
    return check_region(region, geom, who), geom


def check_fraction(name: str, value, who: str) -> float:
    """A setting that must be a fraction in (0, 1]."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{who}: {name} must be a number in (0, 1]; got {value!r}") from None
    if not (0.0 < v <= 1.0):
        raise ValueError(f"{who}: {name} must be a fraction in (0, 1] (not a percentage); got {value!r}")
    return v


def check_positive(name: str, value, who: str, allow_zero: bool = False) -> float:
    """A setting that must be a finite number > 0 (or >= 0)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{who}: {name} must be a number; got {value!r}") from None
    ok = math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        raise ValueError(f"{who}: {name} must be a finite number {'>=' if allow_zero else '>'} 0; got {value!r}")
    return v


# ----------------------------------------------------------------------------------------------
# geometry helpers (static slices)


def retina_box(geom: Geometry) -> tuple[int, int, int, int]:
    """``(y0, y1, x0, x1)`` of the retina inside the region (static ints)."""
    h, w = geom.retina
    m = geom.margin
    return (m, m + h, m, m + w)


def focus_box(geom: Geometry, alpha: float) -> tuple[int, int, int, int]:
    """``(y0, y1, x0, x1)`` of the focus area: the box with the retina's centre whose height and width
    are ``alpha`` (a fraction in (0, 1]) of the retina's, rounded, at least one cell."""
    h, w = geom.retina
    m = geom.margin
    fh = min(h, max(1, int(round(alpha * h))))
    fw = min(w, max(1, int(round(alpha * w))))
    y0 = m + (h - fh) // 2
    x0 = m + (w - fw) // 2
    return (y0, y0 + fh, x0, x0 + fw)


# ----------------------------------------------------------------------------------------------
# colour helpers shared by several filters


GREY_WEIGHTS = (0.299, 0.587, 0.114)


def grey(region):
    """``[..., 3]`` RGB -> ``[...]`` grey, ITU-R BT.601 weights as OpenCV (0.299 R + 0.587 G + 0.114 B).

    In float32 exactly as numpy computes it: each product rounded, then ``(R w0 + G w1) + B w2``.
    Without the :func:`jwnn.fusion.rounded` barrier, XLA's CPU backend contracts the sum into fused
    multiply-adds in some compilations and not in others (the single clip's step did, its ``vmap``
    did not): a grey then differs by an ulp, a census comparison at a tie flips, and the vmapped
    lanes of :func:`jwnn.track.batch.rollout_batch` parted from the clip alone."""
    region = jnp.asarray(region, jnp.float32)
    r, g, b = (rounded(region[..., i] * jnp.float32(w)) for i, w in enumerate(GREY_WEIGHTS))
    return (r + g) + b


def grey_uint8(region):
    """Grey as integer levels 0..255 (int32), rounded and clipped like ``cv2.cvtColor`` to uint8."""
    return jnp.clip(jnp.round(grey(region)), 0, 255).astype(jnp.int32)


__all__ = [
    "Geometry",
    "Filter",
    "check_geometry",
    "check_region",
    "prepare",
    "check_fraction",
    "check_positive",
    "retina_box",
    "focus_box",
    "grey",
    "grey_uint8",
]
