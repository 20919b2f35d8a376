"""Timing helpers shared by the benchmark scripts (median latency of repeated, synchronised calls; the
clock is jwnn.timing's, fps of whole clips follow its rule)."""
from __future__ import annotations

import os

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


def load_state() -> dict:
    """What the figures of a run on a shared CPU depend on: the 1-minute load average and the XLA CPU
    client's thread count (``PJRT_NPROC``; unset: one thread per core, with intra-op partitions)."""
    return {"load": round(os.getloadavg()[0], 2), "pjrt_nproc": os.environ.get("PJRT_NPROC")}
