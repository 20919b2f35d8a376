"""Gray-code colour encoding ("Can you follow that guy?"): several bits per cell, colour kept.

Each RGB channel is quantised uniformly to ``levels`` levels over 0..255
(:func:`jwnn.encode.codes.quantize`) and Gray-coded into ``nb = ceil(log2(levels))`` bit planes,
MSB first (:func:`jwnn.encode.codes.gray_bits`). The bit axis is channel-major::

    bits[..., c * nb + k] = bit k (MSB first) of gray_code(quantize(region[..., c]))

so ``bits_per_cell = 3 * nb``. Neighbouring levels differ in exactly one bit, so a small colour
change flips few RAM address bits. Stateless.
"""
from __future__ import annotations

import math


from jwnn.encode.base import Filter, prepare
from jwnn.encode.codes import gray_bits, quantize


def planes_for(levels: int) -> int:
    """Bit planes per channel, ``ceil(log2(levels))``."""
    return max(1, math.ceil(math.log2(levels)))


def gray_colour_bits(region, levels: int):
    """``[..., 3]`` RGB in 0..255 -> ``[..., 3 * nb]`` uint8 Gray-code planes (channel-major, MSB first)."""
    nb = planes_for(levels)
    q = quantize(region, levels, 0.0, 255.0)  # [..., 3] levels 0..L-1
    b = gray_bits(q, nb)  # [..., 3, nb]
    return b.reshape(b.shape[:-2] + (3 * nb,))


def graycolour(levels: int = 8) -> Filter:
    """The Gray-code colour filter: ``levels`` (>= 2, an int) per channel, ``B = 3 * ceil(log2(levels))``."""
    if isinstance(levels, bool) or not isinstance(levels, int):
        try:
            ok = float(levels).is_integer()
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise TypeError(f"graycolour: levels must be an int >= 2; got {levels!r}")
        levels = int(levels)
    if levels < 2:
        raise ValueError(f"graycolour: levels must be >= 2; got {levels}")
    if levels > 256:
        raise ValueError(f"graycolour: levels must be <= 256 (8-bit channels); got {levels}")

    def init(region, geom):
        prepare(region, geom, "graycolour")
        return ()

    def apply(fstate, region, geom):
        region, geom = prepare(region, geom, "graycolour")
        return gray_colour_bits(region, levels), fstate

    return Filter(name="graycolour", init=init, apply=apply, bits_per_cell=3 * planes_for(levels), jittable=True)
