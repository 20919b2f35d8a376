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


def mask_cost(config, clip, reps: int = 100, rounds: int = 7) -> dict:
    """The object mask's cost, two ways, each with the mask (``outputs=("mi_centre", "mask")``, what
    the harness asks for) and without it (``("mi_centre",)``), interleaved rounds, medians:

    - ``step_*`` (ms): one compiled step called ``reps`` times on the same state and frame 1 (the state
      is not carried on: every call does frame 1's work);
    - ``scan_*`` (ms): time per frame of the whole in-memory ``clip`` through the scan path (the steps
      as the tracker runs them, learning and forgetting included).

    ``*_share`` is the mask's part of the time with it: ``1 - without / with`` (the fps it costs)."""
    import dataclasses

    from jwnn.track import engine, start, track  # the benchmarks import jwnn after setting up the path

    if not engine.in_memory(clip):  # the scan path takes in-memory frames
        clip = dataclasses.replace(clip, frames=clip.load_all())
    frame = jax.device_put(clip.frame(1))
    outs = {"with": ("mi_centre", "mask"), "without": ("mi_centre",)}
    calls = {}
    for name, outputs in outs.items():
        trk, state = start(config, clip.frame(0), clip.first_box, outputs=outputs)
        jax.block_until_ready(trk.step(state, frame))
        calls[name] = (trk.step, state)

    def step_s(name):
        fn, state = calls[name]
        t0 = now()
        for _ in range(reps):
            jax.block_until_ready(fn(state, frame))
        return (now() - t0) / reps

    def scan_s(name):
        return 1.0 / track(clip, config, progress=False, outputs=outs[name], path="scan").fps

    for name in outs:
        scan_s(name)  # compiled before the rounds
    t = {(k, n): [] for k in ("step", "scan") for n in outs}
    for _ in range(rounds):
        for n in outs:
            t["step", n].append(step_s(n))
            t["scan", n].append(scan_s(n))
    out = {"clip": clip.name}
    for k in ("step", "scan"):
        w, wo = float(np.median(t[k, "with"])), float(np.median(t[k, "without"]))
        out.update({f"{k}_ms": 1e3 * w, f"{k}_without_mask_ms": 1e3 * wo, f"{k}_mask_share": 1.0 - wo / w})
    return out
