"""Timing helpers shared by the benchmark scripts (median of repeated, synchronised calls)."""
from __future__ import annotations

import time

import jax
import numpy as np


def median_ms(fn, *args, reps: int = 200, warmup: int = 3) -> float:
    """Median wall time of ``fn(*args)`` in milliseconds, waiting for JAX results each call."""
    for _ in range(warmup):
        jax.block_until_ready(fn(*args))
    times = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times[i] = time.perf_counter() - t0
    return float(np.median(times) * 1e3)
