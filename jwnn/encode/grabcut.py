"""GrabCut filter: ``cv2.grabCut`` initialised with the retina rectangle. RUNS ON THE HOST.

The region is rounded to uint8, converted to BGR and segmented by ``cv2.grabCut`` with
``GC_INIT_WITH_RECT`` and the retina rectangle (the search region's centre box) for ``iterations``
iterations; cells labelled foreground or probable foreground are 1. Outside the retina rectangle
GrabCut's labels are definite background, so the bits there are 0.

``jittable`` is False: the work is NumPy/OpenCV on the CPU host. ``apply`` can still be called
inside ``jax.jit`` and ``jax.vmap``: it goes through ``jax.pure_callback`` (``vmap_method=
"sequential"``, one OpenCV call per batch element), so a compiled tracker step stops at it to run
the host code on every frame (slow, no accelerator, no parallelism inside one call).

OpenCV's GMM initialisation uses its global RNG: the host function seeds it with ``seed`` before
every call, so results are reproducible. When GrabCut fails or finds no foreground at all (e.g. a
flat region) the bits fall back to its prior, the retina rectangle itself (all 1 inside), so the
tracker never sees an empty retina.
The search margin must be at least one cell (GrabCut needs background pixels outside the rectangle).
"""
from __future__ import annotations

import cv2
import jax
import jax.numpy as jnp
import numpy as np

from jwnn.encode.base import Filter, Geometry, check_geometry, prepare, retina_box


def grabcut_host(region: np.ndarray, geom: Geometry, iterations: int, seed: int) -> np.ndarray:
    """NumPy ``[Hr, Wr, 3]`` float RGB region -> ``[Hr, Wr, 1]`` uint8 GrabCut bits (host code)."""
    geom = check_geometry(geom)
    region = np.asarray(region)
    if region.ndim != 3 or region.shape[2] != 3 or region.shape[:2] != geom.region_shape:
        raise ValueError(f"grabcut: region must be [{geom.region_shape[0]}, {geom.region_shape[1]}, 3]; got {region.shape}")
    y0, y1, x0, x1 = retina_box(geom)
    img = cv2.cvtColor(np.clip(np.rint(region), 0, 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
    mask = np.zeros(img.shape[:2], np.uint8)
    bgd = np.zeros((1, 65), np.float64)
    fgd = np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(int(seed))
    try:
        cv2.grabCut(img, mask, (x0, y0, x1 - x0, y1 - y0), bgd, fgd, int(iterations), cv2.GC_INIT_WITH_RECT)
        bits = (mask == cv2.GC_FGD) | (mask == cv2.GC_PR_FGD)
    except cv2.error:
        bits = np.zeros(img.shape[:2], bool)
    if not bits.any():
        bits[y0:y1, x0:x1] = True
    return bits.astype(np.uint8)[..., None]


def grabcut(iterations: int = 3, seed: int = 0) -> Filter:
    """The GrabCut filter (host; see the module docstring).

    iterations: GrabCut iterations (>= 1).
    seed:       seed of OpenCV's RNG before every call.
    Stateless; ``bits_per_cell == 1``; ``jittable == False``.
    """
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)):
        raise TypeError(f"grabcut: iterations must be an int >= 1; got {iterations!r}")
    if iterations < 1:
        raise ValueError(f"grabcut: iterations must be >= 1; got {iterations}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"grabcut: seed must be an int; got {seed!r}")
    iterations, seed = int(iterations), int(seed)

    def init(region, geom):
        _, geom = prepare(region, geom, "grabcut")
        if geom.margin < 1:
            raise ValueError("grabcut: the search margin must be >= 1 cell (GrabCut needs background around the retina)")
        return ()

    def apply(fstate, region, geom):
        region, geom = prepare(region, geom, "grabcut")
        if geom.margin < 1:
            raise ValueError("grabcut: the search margin must be >= 1 cell (GrabCut needs background around the retina)")
        out = jax.ShapeDtypeStruct(geom.region_shape + (1,), jnp.uint8)
        bits = jax.pure_callback(
            lambda r: grabcut_host(r, geom, iterations, seed), out, region, vmap_method="sequential"
        )
        return bits, fstate

    return Filter(name="grabcut", init=init, apply=apply, bits_per_cell=1, jittable=False)
