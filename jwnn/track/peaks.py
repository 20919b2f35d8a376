"""Reading a score map ``[side, side]`` (``side = 2R + 1`` window positions a side): its confidence,
the ring of windows around its peak, the peak's sub-step offset, and a probe's weight on it."""
from __future__ import annotations

import jax.numpy as jnp
import numpy as np

__all__ = ["confidence_of", "ring", "subcell", "weighted"]


def confidence_of(counts):
    """``()`` float32: 1 - the second best of ``counts [side, side]`` (the best outside the best's 3x3)
    over the best (0 when the best is 0)."""
    side = counts.shape[0]
    flat = jnp.argmax(counts.reshape(-1))
    by, bx = flat // side, flat % side
    yy, xx = jnp.meshgrid(jnp.arange(side), jnp.arange(side), indexing="ij")
    near = (jnp.abs(yy - by) <= 1) & (jnp.abs(xx - bx) <= 1)
    best = counts.reshape(-1)[flat].astype(jnp.float32)
    second = jnp.max(jnp.where(near, -1, counts)).astype(jnp.float32)
    second = jnp.maximum(second, 0.0)
    return jnp.where(best > 0, 1.0 - second / jnp.maximum(best, 1.0), 0.0)


def ring(by, bx, d: int, side: int):
    """``[8]`` rows and columns of the ring of displacement ``d`` around ``(by, bx)``, clipped to the map."""
    offsets = np.array([(-d, 0), (d, 0), (0, -d), (0, d), (-d, -d), (-d, d), (d, -d), (d, d)], np.int32)
    return jnp.clip(by + offsets[:, 0], 0, side - 1), jnp.clip(bx + offsets[:, 1], 0, side - 1)


def subcell(score, by, bx):
    """``[2]`` sub-step offset of the peak ``(by, bx)`` of ``score``: the vertex of the parabola
    through the peak and its neighbours on each axis, in [-0.5, 0.5] (0 at the map's border)."""
    side = score.shape[0]
    f = score.astype(jnp.float32)

    def axis(prev, peak, nxt, inside):
        curv = prev - 2.0 * peak + nxt
        off = jnp.where(curv < 0, 0.5 * (prev - nxt) / jnp.where(curv < 0, curv, -1.0), 0.0)
        return jnp.where(inside, jnp.clip(off, -0.5, 0.5), 0.0)

    ym, yp = jnp.clip(by - 1, 0, side - 1), jnp.clip(by + 1, 0, side - 1)
    xm, xp = jnp.clip(bx - 1, 0, side - 1), jnp.clip(bx + 1, 0, side - 1)
    oy = axis(f[ym, bx], f[by, bx], f[yp, bx], (by > 0) & (by < side - 1))
    ox = axis(f[by, xm], f[by, bx], f[by, xp], (bx > 0) & (bx < side - 1))
    return jnp.stack([oy, ox])


def weighted(score, weight: float):
    """A probe's score map with its weight (a penalty < 1 makes it lose ties and near-ties): positive
    scores multiplied by it, negative ones divided; the map itself for weight 1."""
    if weight == 1.0:
        return score
    score = score.astype(jnp.float32)
    return jnp.where(score > 0, score * weight, score / weight)
