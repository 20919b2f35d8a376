"""Gregor filter: the colour-histogram filter of the pizza-making papers (De Gregorio et al.).

1. The *focus area* is the box with the retina's centre whose height and width are ``alpha`` times
   the retina's (``alpha`` is a FRACTION in (0, 1]; the papers write "alpha %").
2. The focus pixels are converted to HSV (OpenCV's 8-bit ranges: H in [0, 180), S and V in
   [0, 255]) and counted in a joint histogram of ``bins = (bins_h, bins_s, bins_v)`` uniform bins.
3. Bins are sorted by count (descending; ties keep the lower bin index first) and the most frequent
   are kept until they cover ``beta`` (a fraction in (0, 1]) of the focus pixels: a bin is kept when
   the pixels in the more frequent bins before it are fewer than ``beta * focus_pixels``.
4. Every pixel of the search region whose bin is kept is foreground (1), the rest background (0).

The histogram is recomputed on every frame (the filter is stateless, ``fstate == ()``): the paper's
failure analysis of the manipulation phase (occluders entering the focus area "changed the priority
colours") only makes sense when the colours are re-selected frame by frame.
"""
from __future__ import annotations

import jax.numpy as jnp

from jwnn.encode.base import Filter, Geometry, check_fraction, focus_box, prepare
from jwnn.encode.codes import quantize
from jwnn.fusion import materialize

H_RANGE = 180.0  # OpenCV 8-bit hue range: degrees / 2
SV_RANGE = 256.0  # bins of S and V split [0, 256) evenly


def rgb_to_hsv(rgb):
    """``[..., 3]`` RGB in 0..255 -> ``[..., 3]`` float32 HSV in OpenCV's 8-bit ranges, unrounded.

    V = max(R, G, B); S = 255 * (V - min) / V (0 where V = 0); H = hue in degrees / 2 in [0, 180)
    (0 where the pixel is grey), with OpenCV's branch order (R is max first, then G, then B).
    ``cv2.cvtColor(uint8 RGB, COLOR_RGB2HSV)`` is this rounded to integers (hue 180 wraps to 0).
    """
    rgb = jnp.asarray(rgb, jnp.float32)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    v = jnp.maximum(jnp.maximum(r, g), b)
    mn = jnp.minimum(jnp.minimum(r, g), b)
    diff = v - mn
    s = jnp.where(v > 0, diff * 255.0 / jnp.where(v > 0, v, 1.0), 0.0)
    safe = jnp.where(diff > 0, diff, 1.0)
    vr = v == r
    vg = (v == g) & ~vr
    h = jnp.where(vr, 60.0 * (g - b) / safe, jnp.where(vg, 120.0 + 60.0 * (b - r) / safe, 240.0 + 60.0 * (r - g) / safe))
    h = jnp.where(diff > 0, h, 0.0)
    h = jnp.where(h < 0, h + 360.0, h)
    h = jnp.minimum(h * 0.5, jnp.float32(H_RANGE - 1e-3))  # [0, 180)
    return jnp.stack([h, s, v], axis=-1)


def hsv_bins(hsv, bins: tuple[int, int, int]):
    """``[..., 3]`` HSV (OpenCV ranges) -> ``[...]`` int32 joint bin index ``(ih * bs + is) * bv + iv``."""
    bh, bs, bv = bins
    ih = quantize(hsv[..., 0], bh, 0.0, H_RANGE)
    i_s = quantize(hsv[..., 1], bs, 0.0, SV_RANGE)
    iv = quantize(hsv[..., 2], bv, 0.0, SV_RANGE)
    return (ih * bs + i_s) * bv + iv


def histogram(idx, n_bins: int):
    """``[...]`` int bin indices -> ``[n_bins]`` int32 counts (vectorised, jit-friendly)."""
    return jnp.bincount(jnp.ravel(idx), length=n_bins).astype(jnp.int32)


def kept_bins(counts, beta: float):
    """``[K]`` counts -> ``[K]`` bool: the most frequent bins until ``beta`` of the pixels are covered.

    A bin is kept when the pixels in the more frequent bins sorted before it (stable descending sort)
    are fewer than ``beta * sum(counts)``; so the kept set is the shortest prefix that reaches beta.
    """
    counts = jnp.asarray(counts, jnp.int32)
    order = jnp.argsort(-counts, stable=True)  # [K] most frequent first
    sorted_counts = counts[order]
    before = jnp.cumsum(sorted_counts) - sorted_counts  # [K] pixels in the bins before
    total = jnp.sum(counts).astype(jnp.float32)
    keep_sorted = before.astype(jnp.float32) < jnp.float32(beta) * total
    return jnp.zeros(counts.shape, bool).at[order].set(keep_sorted)


def gregor_bits(region, geom: Geometry, alpha: float, beta: float, bins: tuple[int, int, int]):
    """``[Hr, Wr, 3]`` region -> ``[Hr, Wr, 1]`` uint8 Gregor bits (see the module docstring)."""
    y0, y1, x0, x1 = focus_box(geom, alpha)
    idx = materialize(hsv_bins(rgb_to_hsv(region), bins))  # [Hr, Wr] joint bin of every region pixel, once
    counts = histogram(idx[y0:y1, x0:x1], bins[0] * bins[1] * bins[2])  # [K] focus histogram
    keep = kept_bins(counts, beta)  # [K]
    return keep[idx].astype(jnp.uint8)[..., None]


def check_bins(bins) -> tuple[int, int, int]:
    try:
        b = tuple(int(v) for v in bins)
        ok = len(b) == 3 and all(int(v) == v for v in bins)
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise TypeError(f"gregor: bins must be three ints (h, s, v); got {bins!r}")
    if not (1 <= b[0] <= 180 and 1 <= b[1] <= 256 and 1 <= b[2] <= 256):
        raise ValueError(f"gregor: bins must be 1..180 hue bins and 1..256 S and V bins; got {b}")
    return b


def gregor(alpha: float = 0.5, beta: float = 0.8, bins=(16, 4, 4)) -> Filter:
    """The Gregor colour-histogram filter.

    alpha: focus-area side as a fraction (0, 1] of the retina side (the paper's "alpha %" / 100).
    beta:  fraction (0, 1] of the focus pixels the kept colour bins must cover.
    bins:  HSV histogram bins (hue, saturation, value).
    Stateless; ``bits_per_cell == 1``.
    """
    alpha = check_fraction("alpha", alpha, "gregor")
    beta = check_fraction("beta", beta, "gregor")
    bins = check_bins(bins)

    def init(region, geom):
        prepare(region, geom, "gregor")
        return ()

    def apply(fstate, region, geom):
        region, geom = prepare(region, geom, "gregor")
        return gregor_bits(region, geom, alpha, beta, bins), fstate

    return Filter(name="gregor", init=init, apply=apply, bits_per_cell=1, jittable=True)
