"""A weightless head on CNN features: HIOB's online CNN replaced by a two-class DRASiW memory.

The selected feature channels ``[m, m, C]`` of a frame are binarised with per-channel thermometer
codes whose thresholds come from the first frame (:func:`thresholds`, :func:`thermometer`): bit
``(c, l)`` of a cell is ``f_c > q_c(l)`` with ``q_c(l)`` the ``(l + 1) / (L + 1)`` quantile of channel
``c`` over the first frame's grid. Each cell of the grid is then classified through a retina of
``p x p`` cells (the cell and its neighbours, zero bits beyond the grid) with one n-tuple mapping:
:func:`cell_addresses` gives the address of every RAM at every cell, ``[N, m, m]``.

The memory is :mod:`jwnn.track.memory`'s object / surroundings pair (real-valued frequencies with
exponential forgetting): the object memory learns the cells inside the box, the surroundings memory
the cells of the ROI outside the box grown by ``margin`` cells (:func:`learn`). The response of a
cell is the mean over RAMs of the naive-Bayes log ratio table (:func:`jwnn.track.memory.score_table`
read with :func:`jwnn.ram.table_map`), and the mask HIOB's candidates are scored on is
``clip(response / mask_scale, 0, 1)`` (:func:`response_mask`): what the online CNN's output was.
Learning is counting: no gradient step at run time.
"""
from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jwnn import ram
from jwnn.mapping import Window, make_mapping, make_window
from jwnn.track import memory


class Head(NamedTuple):
    """The static parts of a head (host-side, built once per grid size): the retina's mapping
    window over the padded grid and the place values."""

    window: Window
    weights: np.ndarray  # [n] place values
    m: int  # grid side
    patch: int  # retina side in cells (odd)
    bits: int  # bits per cell (channels x levels)


# ------------------------------------------------------------------------------- binarisation
def thresholds(feats, levels: int):
    """``[C, levels]`` per-channel thresholds: the ``(l + 1) / (levels + 1)`` quantiles of each channel
    of ``feats [..., C]`` over every other axis (linear interpolation, numpy's default)."""
    if levels < 1:
        raise ValueError(f"thermometer levels must be >= 1; got {levels}")
    x = jnp.asarray(feats, jnp.float32).reshape(-1, feats.shape[-1])
    q = jnp.arange(1, levels + 1, dtype=jnp.float32) / (levels + 1)
    return jnp.quantile(x, q, axis=0).T  # [C, L]


def thermometer(feats, thr):
    """Thermometer bits ``[..., C * L]`` (bool) of ``feats [..., C]``: bit ``c * L + l`` is
    ``feats[..., c] > thr[c, l]``."""
    bits = jnp.asarray(feats)[..., :, None] > thr  # [..., C, L]
    return bits.reshape(bits.shape[:-2] + (-1,))


# ------------------------------------------------------------------------------- addresses
def make_head(m: int, bits: int, *, patch: int = 1, n: int = 8, seed: int = 0) -> Head:
    """The mapping of a ``patch x patch x bits`` retina and its window over an ``m x m`` grid (every
    cell one position; the side ``2R + 1 >= m``, the map is cut to ``m x m``)."""
    if patch < 1 or patch % 2 == 0:
        raise ValueError(f"the retina patch must be an odd number of cells; got {patch}")
    if m < 1 or bits < 1:
        raise ValueError(f"grid side and bits per cell must be >= 1; got m={m}, bits={bits}")
    mapping = make_mapping((patch, patch, bits), n, seed)
    radius = m // 2  # 2R + 1 = m (odd m) or m + 1 (even m)
    return Head(make_window(mapping, radius, 1), np.asarray(mapping.weights), int(m), int(patch), int(bits))


def cell_addresses(head: Head, bits):
    """``[N, m, m]`` int32 address of every RAM with the retina centred on every cell of ``bits
    [m, m, B]`` (cells beyond the grid read 0). jit-compatible (``head`` is static)."""
    m, side = head.m, head.window.side
    pad_lo = head.patch // 2
    pad_hi = side + head.patch - 1 - m - pad_lo
    region = jnp.pad(jnp.asarray(bits, jnp.uint8), ((pad_lo, pad_hi), (pad_lo, pad_hi), (0, 0)))
    if head.window.words is not None:  # the packed kernel (R <= 15)
        addr = ram.address_map(region, head.window, head.weights)  # [N, side, side]
    else:  # the plain gather over the index tensor (same values)
        addr = ram.window_addresses(region, jnp.asarray(head.window.index), jnp.asarray(head.weights))
        addr = addr.T.reshape(-1, side, side)
    return addr[:, :m, :m]


# ------------------------------------------------------------------------------- memory
def box_cells(box_grid, m: int, margin: float = 0.0):
    """``[m, m]`` bool: the cells whose centre lies inside the grid box ``(x, y, w, h)`` grown by
    ``margin`` cells on every side."""
    c = jnp.arange(m, dtype=jnp.float32) + 0.5
    x, y, w, h = box_grid[0] - margin, box_grid[1] - margin, box_grid[2] + 2 * margin, box_grid[3] + 2 * margin
    inx = (c >= x) & (c < x + w)
    iny = (c >= y) & (c < y + h)
    return iny[:, None] & inx[None, :]


def masked_frequencies(addr, cells, locations: int):
    """``[N, locations]`` mean one-hot of the addresses ``addr [N, m, m]`` over the cells where
    ``cells [m, m]`` is True: :func:`jwnn.track.memory.frequencies` of just those cells (zeros when
    none). One scatter-add: with hundreds of cells a window, the one-hot compare of ``frequencies``
    (``[K, N, L]``) costs ~10x more here."""
    num = addr.shape[0]
    flat = addr.reshape(num, -1)  # [N, K]
    keep = cells.reshape(-1).astype(jnp.float32)  # [K]
    w = keep / jnp.maximum(keep.sum(), 1.0)
    rows = jnp.broadcast_to(jnp.arange(num, dtype=flat.dtype)[:, None], flat.shape)
    return jnp.zeros((num, locations), jnp.float32).at[rows, flat].add(jnp.broadcast_to(w, flat.shape))


def learn(mem, addr, box_grid, *, margin: float, rate, surround_rate, locations: int):
    """One training step: the object memory on the cells in the box, the surroundings on the cells
    outside the box grown by ``margin``; ``rate = 1`` replaces a memory (the first frame)."""
    m = addr.shape[-1]
    inside = box_cells(box_grid, m)
    outside = ~box_cells(box_grid, m, margin)
    f_obj = masked_frequencies(addr, inside, locations)
    f_sur = masked_frequencies(addr, outside, locations)
    return memory.Counters((1.0 - rate) * mem.obj + rate * f_obj,
                           (1.0 - surround_rate) * mem.sur + surround_rate * f_sur)


def response(mem, addr, *, eps: float = 0.01, clip: float = 4.0):
    """``[m, m]`` mean over RAMs of the log ratio object / surroundings at every cell."""
    table = memory.score_table(mem, "ratio", eps=eps, clip=clip)
    return ram.table_map(table, addr) / addr.shape[0]


def response_mask(resp, scale: float):
    """The mask HIOB's pursuer reads: ``clip(resp / scale, 0, 1)``."""
    return jnp.clip(resp / scale, 0.0, 1.0)


__all__ = ["Head", "thresholds", "thermometer", "make_head", "cell_addresses", "box_cells",
           "masked_frequencies", "learn", "response", "response_mask"]
