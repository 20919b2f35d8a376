"""Threshold filter: Otsu's threshold on the grey search region, with a polarity fixed on frame 0.

Every frame: grey = round(0.299 R + 0.587 G + 0.114 B) in 0..255 (as ``cv2.cvtColor`` to uint8),
a 256-bin histogram of the whole region, Otsu's threshold ``t`` (the level that maximises the
between-class variance; the first such level on ties), and ``bit = grey > t`` (OpenCV's
``THRESH_BINARY`` convention). The threshold is recomputed on every frame (the paper's "dynamic
threshold computed at runtime").

The polarity is chosen once, in ``init`` (frame 0): when fewer than half of the pixels of the
focus area (the box with the retina's centre and ``focus`` times its side) are above the
threshold, the object is darker than its surroundings and the bits are inverted for the whole
clip. ``fstate`` is an :class:`OtsuState` holding that choice.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jwnn.encode.base import Filter, check_fraction, focus_box, grey_uint8, prepare
from jwnn.fusion import materialize

LEVELS = 256


class OtsuState(NamedTuple):
    invert: jax.Array  # [] bool: True when the object is darker than the threshold (bits flipped)


def grey_histogram(g):
    """``[...]`` int grey levels 0..255 -> ``[256]`` int32 counts."""
    return jnp.bincount(jnp.ravel(g), length=LEVELS).astype(jnp.int32)


def between_class_variance(hist):
    """``[256]`` counts -> ``[256]`` float32 between-class variance of the split ``g <= t`` / ``g > t``.

    ``sigma_b(t) = (mu_T * omega(t) - mu(t))^2 / (omega(t) * (1 - omega(t)))``, 0 where a class is empty.
    """
    hist = jnp.asarray(hist, jnp.int32)
    total = jnp.maximum(jnp.sum(hist), 1).astype(jnp.float32)
    levels = jnp.arange(LEVELS, dtype=jnp.int32)
    n0 = jnp.cumsum(hist)  # [256] pixels with g <= t (exact ints)
    s0 = jnp.cumsum(hist * levels)  # [256] sum of their levels (exact ints)
    omega = n0.astype(jnp.float32) / total
    mu = s0.astype(jnp.float32) / total
    mu_t = mu[-1]
    den = omega * (1.0 - omega)
    num = (mu_t * omega - mu) ** 2
    return jnp.where(den > 0, num / jnp.where(den > 0, den, 1.0), 0.0)


def otsu_threshold(hist):
    """``[256]`` counts -> int32 Otsu threshold ``t`` (foreground is ``g > t``)."""
    return jnp.argmax(between_class_variance(hist)).astype(jnp.int32)


def otsu_raw_bits(region):
    """``[Hr, Wr, 3]`` region -> ``[Hr, Wr]`` uint8 ``grey > t`` with this region's Otsu ``t``."""
    g = materialize(grey_uint8(region))  # [Hr, Wr], once for the histogram and the compare
    t = otsu_threshold(grey_histogram(g))
    return (g > t).astype(jnp.uint8)


def otsu(focus: float = 0.5) -> Filter:
    """The Otsu threshold filter.

    focus: side of the box (a fraction (0, 1] of the retina side, centred on the retina) whose
           majority decides the polarity on frame 0.
    ``fstate`` is an :class:`OtsuState`; ``bits_per_cell == 1``.
    """
    focus = check_fraction("focus", focus, "otsu")

    def init(region, geom):
        region, geom = prepare(region, geom, "otsu")
        y0, y1, x0, x1 = focus_box(geom, focus)
        raw = otsu_raw_bits(region)
        share = jnp.mean(raw[y0:y1, x0:x1].astype(jnp.float32))
        return OtsuState(invert=share < 0.5)

    def apply(fstate, region, geom):
        region, geom = prepare(region, geom, "otsu")
        raw = otsu_raw_bits(region)
        bits = jnp.where(fstate.invert, 1 - raw, raw).astype(jnp.uint8)
        return bits[..., None], fstate

    return Filter(name="otsu", init=init, apply=apply, bits_per_cell=1, jittable=True)
