"""Timing helpers shared by the benchmark scripts (median latency of repeated, synchronised calls; the
clock is jwnn.timing's, fps of whole clips follow its rule)."""
from __future__ import annotations

import jax
import numpy as np

from jwnn.timing import now


def median_ms(fn, *args, reps: int = 200, warmup: int = 3) -> float:
    """Median wall time of ``fn(*args)`` in milliseconds, waiting for JAX results each call."""
    for _ in range(warmup):
        jax.block_until_ready(fn(*args))
    times = np.empty(reps)
    for i in range(reps):
        t0 = now()
        jax.block_until_ready(fn(*args))
        times[i] = now() - t0
    return float(np.median(times) * 1e3)
