"""Mental images (backward projection of the counters onto the retina) and their centres.

``MI[p] = sum over (j, k) with cells[j, k] = p of sum_a M[j, a] * bit_k(a)``: every counter votes
with its count for the retina cells whose bit is 1 in its address.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jwnn.mapping import Mapping


def address_bits(n: int, weights) -> np.ndarray:
    """``[2**n, n]`` table: bit ``k`` (place value ``weights[k]``) of every address."""
    a = np.arange(2**n)[:, None]
    return ((a // np.asarray(weights)[None, :]) % 2).astype(np.float32)


def inverse_cells(mapping: Mapping) -> np.ndarray:
    """``[S, D]`` for every retina cell the tuple slots (flat ``j * n + k``) that read it.

    ``D`` is the largest number of slots reading one cell (2 where ``wrap`` repeats cells); missing
    entries point one past the last slot (a zero vote). Lets the back-projection be a gather.
    """
    flat = mapping.cells.reshape(-1)
    slots = np.arange(flat.size)
    real = flat < mapping.size
    counts = np.bincount(flat[real], minlength=mapping.size)
    depth = max(1, int(counts.max()))
    inv = np.full((mapping.size, depth), flat.size, np.int32)
    order = np.argsort(flat[real], kind="stable")
    cells, sl = flat[real][order], slots[real][order]
    first = np.searchsorted(cells, np.arange(mapping.size))
    rank = np.arange(cells.size) - first[cells]
    inv[cells, rank] = sl
    return inv


def back_project(values, mapping: Mapping) -> jax.Array:
    """``[S]``: for every retina cell the sum of ``values [N * n]`` (one per tuple slot, flat
    ``j * n + k``) over the slots that read it (:func:`inverse_cells`; 0 where none does).

    One gather of a slot per cell, then the few cells read by more slots (where ``wrap`` repeats a
    cell: 4 of 4900 on a 70 x 70 retina at n = 8) add the others' values: the same sums as a gather
    of all ``[S, D]`` entries summed over ``D``, at half the reads."""
    inv = inverse_cells(mapping)
    flat = jnp.concatenate([values.reshape(-1), jnp.zeros((1,), values.dtype)])
    out = flat[jnp.asarray(inv[:, 0])]
    more = inv[:, 1:] < values.size  # [S, D - 1] the other slots of the cells read more than once
    if more.any():
        cells = np.nonzero(more)[0]
        out = out.at[jnp.asarray(cells.astype(np.int32))].add(flat[jnp.asarray(inv[:, 1:][more])])
    return out


def mental_image(counters, mapping: Mapping) -> jax.Array:
    """Raw mental image in the retina's shape (float32)."""
    table = jnp.asarray(address_bits(mapping.n, mapping.weights))  # [2**n, n]
    votes = counters.astype(jnp.float32) @ table  # [N, n] votes of every tuple slot
    return back_project(votes, mapping).reshape(mapping.shape)


def support_image(votes, mapping: Mapping) -> jax.Array:
    """``[h, w]`` mean vote of the tuple slots that read each retina cell (over all its bit planes).

    ``votes [N]`` is one value per RAM, e.g. the score each RAM gave the chosen window: the cells
    where RAMs vote for the object (> 0) are the target's support, the rest is background the box
    happens to hold. Cells no slot reads get 0.
    """
    n = mapping.n
    total = back_project(jnp.repeat(votes.astype(jnp.float32), n), mapping).reshape(mapping.shape)
    cells = mapping.cells.reshape(-1)  # the slots reading each cell: a constant of the mapping
    count = np.bincount(cells[cells < mapping.size], minlength=mapping.size).astype(np.float32).reshape(mapping.shape)
    if len(mapping.shape) == 3:  # bit planes of one cell together
        total, count = total.sum(-1), count.sum(-1)
    return jnp.where(count > 0, total / jnp.maximum(count, 1.0), 0.0)


def normalise(mi) -> jax.Array:
    """Scale by the maximum into [0, 1] for display (all zeros stays zeros)."""
    m = jnp.max(mi)
    return jnp.where(m > 0, mi / jnp.where(m > 0, m, 1.0), 0.0)


def as_plane(mi) -> jax.Array:
    """Sum a multi-bit mental image ``[h, w, B]`` over its bit planes to ``[h, w]``."""
    return mi if mi.ndim == 2 else mi.sum(axis=tuple(range(2, mi.ndim)))


def centre_of_mass(mi) -> jax.Array:
    """``(cy, cx)`` weighted centre of a ``[h, w]`` image, in cells, cell ``i`` spanning [i, i+1).

    An all-zero image has its geometric centre ``(h/2, w/2)``.
    """
    h, w = mi.shape
    wts = jnp.maximum(mi.astype(jnp.float32), 0.0)
    total = wts.sum()
    ys = jnp.arange(h, dtype=jnp.float32) + 0.5
    xs = jnp.arange(w, dtype=jnp.float32) + 0.5
    cy = jnp.where(total > 0, (wts.sum(1) * ys).sum() / jnp.where(total > 0, total, 1.0), h / 2)
    cx = jnp.where(total > 0, (wts.sum(0) * xs).sum() / jnp.where(total > 0, total, 1.0), w / 2)
    return jnp.stack([cy, cx])


def tukey_weights(r, c):
    """Tukey biweight ``(1 - (r/c)^2)^2`` for ``|r| < c``, else 0."""
    u = r / c
    return jnp.where(jnp.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)


def weighted_median(values, weights, bins: int = 512):
    """Weighted median of non-negative ``values`` by a ``bins``-bin histogram (loop- and sort-free).

    Exact up to the bin width ``max(values) / bins``; returns the centre of the median bin.
    """
    values = values.reshape(-1)
    weights = weights.reshape(-1)
    top = jnp.maximum(values.max(), 1e-6)
    idx = jnp.clip((values / top * bins).astype(jnp.int32), 0, bins - 1)
    hist = jnp.zeros(bins, jnp.float32).at[idx].add(weights)
    cum = jnp.cumsum(hist)
    k = jnp.argmax(cum >= 0.5 * cum[-1])
    return (k.astype(jnp.float32) + 0.5) * top / bins


def robust_centre(mi, c: float = 3.0, iterations: int = 4) -> jax.Array:
    """Tukey biweight M-estimate of the MI centre ``(cy, cx)``, by iteratively reweighted means.

    Starts at the coordinate-wise weighted median (robust to half the mass being elsewhere); at each
    step the distance ``d`` of every cell from the current centre is scaled by a robust spread (the
    weighted median of ``d``, at least one cell) and cells get ``MI * tukey(d / (c * spread))``.
    Far-away mass (an occluder learnt into the memory, stray foreground) stops pulling the centre.
    """
    h, w = mi.shape
    wts = jnp.maximum(mi.astype(jnp.float32), 0.0)
    ys = jnp.arange(h, dtype=jnp.float32) + 0.5
    xs = jnp.arange(w, dtype=jnp.float32) + 0.5

    def median_1d(coords, mass):  # weighted median of a 1-D marginal
        cum = jnp.cumsum(mass)
        return coords[jnp.argmax(cum >= 0.5 * cum[-1])]

    def body(_, centre):
        d = jnp.sqrt((ys[:, None] - centre[0]) ** 2 + (xs[None, :] - centre[1]) ** 2)  # [h, w]
        spread = jnp.maximum(weighted_median(d, wts), 1.0)
        rw = wts * tukey_weights(d, c * spread)
        tot = rw.sum()
        new = jnp.stack([(rw.sum(1) * ys).sum(), (rw.sum(0) * xs).sum()]) / jnp.where(tot > 0, tot, 1.0)
        return jnp.where(tot > 0, new, centre)

    start = jnp.stack([median_1d(ys, wts.sum(1)), median_1d(xs, wts.sum(0))])
    start = jnp.where(wts.sum() > 0, start, jnp.array([h / 2, w / 2], jnp.float32))
    return jax.lax.fori_loop(0, iterations, body, start)
