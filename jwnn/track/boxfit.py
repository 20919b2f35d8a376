"""The box's size and extent from the cells inside it: the colour extent that ``box_fit`` moves the
size towards (its settings ``fit_*`` are :class:`~jwnn.track.parts.Search`'s), and the mask extent
that ``box_refit`` moves the reported box towards."""
from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["colour_extent", "refit"]


def refit(box, mask, cell, weight: float):
    """``box (x, y, w, h)`` moved ``weight`` of the way to the bounding box of the ``mask [h, w]`` cells
    (unchanged when fewer than 4 cells are on); ``cell`` is (h, w) pixels per cell. Returns ``[4]``."""
    rows, cols = mask.any(1), mask.any(0)
    first = lambda a: jnp.argmax(a)
    last = lambda a: a.shape[0] - 1 - jnp.argmax(a[::-1])
    y0, y1, x0, x1 = first(rows), last(rows) + 1, first(cols), last(cols) + 1
    fit = jnp.stack([box[0] + x0 * cell[1], box[1] + y0 * cell[0], (x1 - x0) * cell[1], (y1 - y0) * cell[0]])
    ok = mask.sum() >= 4
    return jnp.where(ok, (1.0 - weight) * box + weight * fit.astype(jnp.float32), box)


def colour_extent(on, start, shape, margin: int, floor: float, pad: float):
    """Extent of the object-coloured cells around a window, from their row and column profiles.

    ``on [Hr, Wr]`` marks the cells of the search region whose colour posterior is above 0.5; the
    window's top-left cell is ``start (y, x)`` and its size ``shape (h, w)`` cells. The cells of the
    window and of a band of ``margin`` cells around it (clamped to the region) are counted per row
    and per column; the object spans the rows (columns) whose count is at least ``floor`` of the
    largest one, so a few stray cells do not stretch it (``fit_floor``), and ``pad`` cells are added
    to each span (``fit_pad``: the kept edge rows are partly object). Returns ``(extent [2], share)``:
    the (rows, columns) spanned, and the contrast: the share of on cells inside the window minus
    the share in the band around it.
    """
    h, w = shape
    hr, wr = on.shape
    ph, pw = min(h + 2 * margin, hr), min(w + 2 * margin, wr)
    y0 = jnp.clip(start[0] - margin, 0, hr - ph)
    x0 = jnp.clip(start[1] - margin, 0, wr - pw)
    patch = jax.lax.dynamic_slice(on, (y0, x0), (ph, pw)).astype(jnp.float32)

    def span(profile):
        keep = profile >= floor * jnp.maximum(profile.max(), 1.0)
        first = jnp.argmax(keep)
        last = keep.shape[0] - 1 - jnp.argmax(keep[::-1])
        return jnp.where(keep.any(), last - first + 1 + pad, 0).astype(jnp.float32)

    iy = jnp.arange(ph) - (start[0] - y0)
    ix = jnp.arange(pw) - (start[1] - x0)
    inside = ((iy >= 0) & (iy < h))[:, None] & ((ix >= 0) & (ix < w))[None, :]
    n_in = inside.sum().astype(jnp.float32)
    on_in = (patch * inside).sum()
    share_in = on_in / jnp.maximum(n_in, 1.0)
    share_out = (patch.sum() - on_in) / jnp.maximum(float(ph * pw) - n_in, 1.0)
    return jnp.stack([span(patch.sum(1)), span(patch.sum(0))]), share_in - share_out
