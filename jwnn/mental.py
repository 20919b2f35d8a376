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


def mental_image(counters, mapping: Mapping) -> jax.Array:
    """Raw mental image in the retina's shape (float32)."""
    table = jnp.asarray(address_bits(mapping.n, mapping.weights))  # [2**n, n]
    votes = counters.astype(jnp.float32) @ table  # [N, n]
    mi = jnp.zeros(mapping.size + 1, jnp.float32).at[jnp.asarray(mapping.cells).reshape(-1)].add(
        votes.reshape(-1)
    )
    return mi[:-1].reshape(mapping.shape)  # drop the pad0 cell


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


def robust_centre(mi, c: float = 3.0, iterations: int = 10) -> jax.Array:
    """Tukey biweight M-estimate of the MI centre ``(cy, cx)``, by iteratively reweighted means.

    Starts at the coordinate-wise weighted median (robust to half the mass being elsewhere); at each
    step the distance ``d`` of every cell from the current centre is scaled by a robust spread (the
    weighted median of ``d``, at least one cell) and cells get ``MI * tukey(d / (c * spread))``.
    Far-away mass (an occluder learnt into the memory, stray foreground) stops pulling the centre.
    """
    h, w = mi.shape
    wts = jnp.maximum(mi.astype(jnp.float32), 0.0)
    yy, xx = jnp.meshgrid(jnp.arange(h, dtype=jnp.float32) + 0.5, jnp.arange(w, dtype=jnp.float32) + 0.5, indexing="ij")
    flat_w = wts.reshape(-1)

    def weighted_median(values, weights):
        order = jnp.argsort(values)
        v, wv = values[order], weights[order]
        cum = jnp.cumsum(wv)
        idx = jnp.argmax(cum >= 0.5 * cum[-1])
        return v[idx]

    def body(_, centre):
        d = jnp.sqrt((yy - centre[0]) ** 2 + (xx - centre[1]) ** 2).reshape(-1)
        spread = weighted_median(d, flat_w)
        spread = jnp.maximum(spread, 1.0)
        rw = flat_w * tukey_weights(d, c * spread)
        tot = rw.sum()
        new = jnp.stack([(rw * yy.reshape(-1)).sum(), (rw * xx.reshape(-1)).sum()]) / jnp.where(tot > 0, tot, 1.0)
        return jnp.where(tot > 0, new, centre)

    start = jnp.stack([weighted_median(yy.reshape(-1), flat_w), weighted_median(xx.reshape(-1), flat_w)])
    start = jnp.where(flat_w.sum() > 0, start, jnp.array([h / 2, w / 2], jnp.float32))
    return jax.lax.fori_loop(0, iterations, body, start)
