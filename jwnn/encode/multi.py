"""The ``multi`` filter: several binary codes per cell at once, composed from a list of codes.

Each code maps the search region ``[Hr, Wr, 3]`` (RGB 0..255, resampled to cells) to a few bit
planes; ``multi`` concatenates them along the bit axis in the order given, so
``bits_per_cell = sum of the codes' planes``. Codes:

- ``colour``: each RGB channel quantised to ``levels`` levels and Gray-coded (the follower paper's
  encoding; ``3 * ceil(log2 levels)`` planes).
- ``opponent``: the same Gray code on an opponent colour space (grey, (R - G) / 2, (B - (R + G) / 2) / 2,
  offset to 0..255): brightness apart from hue, so illumination changes move one channel only.
- ``census``: local binary comparisons (census / LBP bits): bit ``k`` is 1 where the cell's grey is
  brighter than its ``k``-th neighbour cell by more than ``census_threshold`` grey levels
  (neighbours in the order right, down, down-right, down-left, left, up, up-left, up-right; edges
  repeat the border cell). Texture that ignores the absolute illumination. ``census`` planes.
- ``gradient``: gradient orientation bins: one-hot of the grey gradient's orientation in
  ``orientations`` bins over [0, pi) (unsigned, central differences), all zero where the gradient
  magnitude is below ``gradient_threshold``. ``orientations`` planes.
- ``likelihood``: the Gregor colour likelihood as a thermometer code: for every cell the
  posterior of its HSV bin under a colour model of the object (the focus area, ``alpha`` of the
  retina, as in the Gregor filter) against the rest of the region, ``p = d_focus / (d_focus +
  d_rest)`` with both histograms as densities, thermometer-coded in ``likelihood_levels`` planes
  (bit t is ``p > (t + 1) / (levels + 1)``). The model is the filter's state: made on the first
  frame, then each frame's bits are read from it and it moves towards the current region's
  histograms at ``likelihood_rate`` (1: only the current frame, the Gregor filter's rule; small
  rates keep the colours of the target when the focus area slips onto background, and let a scan
  of the whole frame recognise the target's colours anywhere).

``fstate`` is ``()`` without the likelihood code, else :class:`ColourModel`; jit- and vmap-friendly.
"""
from __future__ import annotations

import jax.numpy as jnp

from typing import NamedTuple

import jax

from jwnn.encode.base import Filter, Geometry, check_fraction, check_positive, focus_box, grey, prepare
from jwnn.encode.codes import thermometer
from jwnn.encode.graycolour import gray_colour_bits, planes_for
from jwnn.encode.gregor import check_bins, hsv_bins, rgb_to_hsv
from jwnn.fusion import materialize

CODES = ("colour", "opponent", "census", "gradient", "likelihood")
NEIGHBOURS = ((0, 1), (1, 0), (1, 1), (1, -1), (0, -1), (-1, 0), (-1, -1), (-1, 1))  # (dy, dx)


def opponent(region):
    """``[..., 3]`` RGB -> ``[..., 3]`` (grey, (R-G)/2 + 127.5, (B-(R+G)/2)/2 + 127.5), all in 0..255."""
    r, g, b = region[..., 0], region[..., 1], region[..., 2]
    return jnp.stack([grey(region), 0.5 * (r - g) + 127.5, 0.5 * (b - 0.5 * (r + g)) + 127.5], -1)


def shifted(plane, dy: int, dx: int):
    """``plane`` read at ``(y + dy, x + dx)`` with the border cells repeated (edge padding)."""
    h, w = plane.shape
    p = jnp.pad(plane, 1, mode="edge")
    return p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w]


def census_bits(region, planes: int, threshold: float):
    """``[Hr, Wr, planes]`` uint8: 1 where the cell's grey exceeds neighbour k's by more than ``threshold``."""
    g = grey(region)
    return jnp.stack([g > shifted(g, dy, dx) + threshold for dy, dx in NEIGHBOURS[:planes]], -1).astype(jnp.uint8)


def gradient_bits(region, orientations: int, threshold: float):
    """``[Hr, Wr, orientations]`` uint8 one-hot unsigned gradient orientation (zero where weak)."""
    g = grey(region)
    gy = 0.5 * (shifted(g, 1, 0) - shifted(g, -1, 0))
    gx = 0.5 * (shifted(g, 0, 1) - shifted(g, 0, -1))
    theta = jnp.mod(jnp.arctan2(gy, gx), jnp.pi)  # [0, pi)
    k = jnp.clip(jnp.floor(theta / jnp.pi * orientations), 0, orientations - 1).astype(jnp.int32)
    strong = jnp.hypot(gx, gy) > threshold
    return ((k[..., None] == jnp.arange(orientations)) & strong[..., None]).astype(jnp.uint8)


class ColourModel(NamedTuple):
    focus: jax.Array  # [K] float32 density of the HSV bins in the focus area (sums to 1)
    rest: jax.Array  # [K] float32 density of the HSV bins in the rest of the region (sums to 1)


def colour_model(region, geom: Geometry, alpha: float, bins) -> tuple:
    """``(ColourModel of this region, [Hr, Wr] HSV bin of every cell)``."""
    y0, y1, x0, x1 = focus_box(geom, alpha)
    idx = materialize(hsv_bins(rgb_to_hsv(region), bins))  # [Hr, Wr], computed once for its three readers
    k = bins[0] * bins[1] * bins[2]
    every = jnp.bincount(idx.reshape(-1), length=k).astype(jnp.float32)  # [K]
    focus = jnp.bincount(idx[y0:y1, x0:x1].reshape(-1), length=k).astype(jnp.float32)  # [K]
    n_focus = float((y1 - y0) * (x1 - x0))
    n_rest = max(float(idx.size) - n_focus, 1.0)
    return ColourModel(focus / n_focus, (every - focus) / n_rest), idx


def likelihood_bits(model: ColourModel, idx, levels: int):
    """``[Hr, Wr, levels]`` uint8 thermometer code of the posterior ``d_focus / (d_focus + d_rest)`` of each bin."""
    pf, pr = model
    post = jnp.where(pf + pr > 0, pf / jnp.maximum(pf + pr, 1e-12), 0.0)  # [K]
    return thermometer(post[idx], levels, 0.0, 1.0)


def _check_codes(codes) -> tuple:
    if isinstance(codes, str):
        codes = tuple(c for c in codes.replace("+", ",").split(",") if c)
    try:
        codes = tuple(str(c) for c in codes)
    except TypeError:
        raise TypeError(f"multi: codes must be a list of code names from {CODES}; got {codes!r}") from None
    if not codes:
        raise ValueError(f"multi: give at least one code from {CODES}")
    bad = [c for c in codes if c not in CODES]
    if bad:
        raise ValueError(f"multi: unknown code(s) {bad}; valid codes are {', '.join(CODES)}")
    if len(set(codes)) != len(codes):
        raise ValueError(f"multi: a code is listed twice in {codes}")
    return codes


def _check_int(name: str, value, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not float(value).is_integer():
        raise TypeError(f"multi: {name} must be an int in {lo}..{hi}; got {value!r}")
    v = int(value)
    if not lo <= v <= hi:
        raise ValueError(f"multi: {name} must be in {lo}..{hi}; got {v}")
    return v


def multi(
    codes=("colour", "census", "likelihood"),
    levels: int = 4,
    census: int = 4,
    census_threshold: float = 4.0,
    orientations: int = 4,
    gradient_threshold: float = 8.0,
    likelihood_levels: int = 3,
    likelihood_rate: float = 0.1,
    alpha: float = 0.5,
    bins=(16, 4, 4),
) -> Filter:
    """Several binary codes per cell (see the module docstring); ``codes`` is a list or a
    ``"a+b"`` string of names from :data:`CODES`."""
    codes = _check_codes(codes)
    levels = _check_int("levels", levels, 2, 256)
    census = _check_int("census", census, 1, len(NEIGHBOURS))
    orientations = _check_int("orientations", orientations, 2, 16)
    likelihood_levels = _check_int("likelihood_levels", likelihood_levels, 1, 16)
    census_threshold = check_positive("census_threshold", census_threshold, "multi", allow_zero=True)
    gradient_threshold = check_positive("gradient_threshold", gradient_threshold, "multi", allow_zero=True)
    alpha = check_fraction("alpha", alpha, "multi")
    rate = check_fraction("likelihood_rate", likelihood_rate, "multi")
    bins = check_bins(bins)
    stateful = "likelihood" in codes
    planes = {
        "colour": 3 * planes_for(levels),
        "opponent": 3 * planes_for(levels),
        "census": census,
        "gradient": orientations,
        "likelihood": likelihood_levels,
    }

    def code(name, region, geom, model, idx):
        if name == "colour":
            return gray_colour_bits(region, levels)
        if name == "opponent":
            return gray_colour_bits(jnp.clip(opponent(region), 0.0, 255.0), levels)
        if name == "census":
            return census_bits(region, census, census_threshold)
        if name == "gradient":
            return gradient_bits(region, orientations, gradient_threshold)
        return likelihood_bits(model, idx, likelihood_levels)

    def init(region, geom):
        region, geom = prepare(region, geom, "multi")
        return colour_model(region, geom, alpha, bins)[0] if stateful else ()

    def apply(fstate, region, geom):
        region, geom = prepare(region, geom, "multi")
        model, idx = fstate, None
        if stateful:
            now, idx = colour_model(region, geom, alpha, bins)
            if rate == 1.0:
                model = fstate = now
            else:  # bits from the model so far, then the model moves towards this frame
                fstate = ColourModel(*[(1.0 - rate) * a + rate * b for a, b in zip(fstate, now)])
        bits = jnp.concatenate([code(c, region, geom, model, idx) for c in codes], axis=-1)
        return bits.astype(jnp.uint8), fstate

    starts = [sum(planes[c] for c in codes[:i]) for i in range(len(codes))]
    layout = tuple((c, a, a + planes[c]) for c, a in zip(codes, starts))
    return Filter(name="multi", init=init, apply=apply, bits_per_cell=sum(planes[c] for c in codes), jittable=True,
                  planes=layout)
