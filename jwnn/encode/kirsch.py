"""Kirsch edge filter (the robust-statistics paper's edge operator) as an edge retina.

The eight 3 x 3 Kirsch compass kernels weight three consecutive pixels of the 8-neighbour ring by
5 and the other five by -3 (the centre by 0); the first (north) kernel is::

     5  5  5
    -3  0 -3
    -3 -3 -3

and the others are its rotations by 45 degrees. With ``S_k`` the sum of the k-th run of three ring
pixels and ``T`` the sum of the whole ring, the k-th response is ``5 S_k - 3 (T - S_k) = 8 S_k - 3 T``
(shifted sums, no convolution). The filter works on the grey region (BT.601 weights, unrounded),
replicates the border pixels, takes the maximum of the eight responses and divides it by 15, so a
straight step edge of contrast ``c`` grey levels gives ``c`` on its darker side (``9c/15`` on its
brighter side) and a flat area 0. Cells whose normalised response is ``>= threshold`` are edges (1).
"""
from __future__ import annotations

import jax.numpy as jnp

from jwnn.encode.base import Filter, check_positive, grey, prepare

# the 8-neighbour ring, clockwise from the top-left corner, as (dy, dx)
RING = ((-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1))
NORM = 15.0  # response of a unit step edge


def kirsch_kernels():
    """``[8, 3, 3]`` float32 Kirsch compass kernels (north first, then clockwise by 45 degrees)."""
    ks = []
    for k in range(8):
        w = -3.0 * jnp.ones((3, 3), jnp.float32)
        w = w.at[1, 1].set(0.0)
        for j in range(3):
            dy, dx = RING[(k + j) % 8]
            w = w.at[1 + dy, 1 + dx].set(5.0)
        ks.append(w)
    return jnp.stack(ks)


def kirsch_response(g):
    """``[H, W]`` grey -> ``[H, W]`` float32 max Kirsch response / 15 (replicated border).

    ``max_k (8 S_k - 3 T) = 8 max_k S_k - 3 T``, so only the largest run of three is needed.
    """
    g = jnp.asarray(g, jnp.float32)
    h, w = g.shape
    p = jnp.pad(g, 1, mode="edge")  # [H+2, W+2]
    ring = [p[1 + dy : 1 + dy + h, 1 + dx : 1 + dx + w] for dy, dx in RING]  # 8 x [H, W]
    total = sum(ring[1:], ring[0])  # [H, W] T
    best = ring[0] + ring[1] + ring[2]  # [H, W] max_k S_k
    for k in range(1, 8):
        best = jnp.maximum(best, ring[k] + ring[(k + 1) % 8] + ring[(k + 2) % 8])
    return (8.0 * best - 3.0 * total) / NORM


def kirsch(threshold: float = 24.0) -> Filter:
    """The Kirsch edge filter.

    threshold: minimum normalised response (grey levels of step contrast, see the module docstring)
               for a cell to be an edge; absolute, so flat or low-contrast areas stay 0.
    Stateless; ``bits_per_cell == 1``.
    """
    threshold = check_positive("threshold", threshold, "kirsch")

    def init(region, geom):
        prepare(region, geom, "kirsch")
        return ()

    def apply(fstate, region, geom):
        region, geom = prepare(region, geom, "kirsch")
        resp = kirsch_response(grey(region))
        return (resp >= threshold).astype(jnp.uint8)[..., None], fstate

    return Filter(name="kirsch", init=init, apply=apply, bits_per_cell=1, jittable=True)
