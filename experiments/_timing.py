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


def round_medians_ms(fn, *args, rounds: int = 10, reps: int = 50) -> list[float]:
    """:func:`median_ms` of ``rounds`` rounds of ``reps`` calls each: on a CPU whose speed moves
    (a shared machine: this one ran the same code 1.0-2x slower from one minute to the next), the
    spread of the rounds shows how much of a median is the machine's state; the fastest round is the
    code's speed on the machine at its best (noise only ever adds time)."""
    return [median_ms(fn, *args, reps=reps, warmup=1 if i else 3) for i in range(rounds)]


def load_state() -> dict:
    """What the figures of a run on a shared CPU depend on: the 1-minute load average and the XLA CPU
    client's thread count (``PJRT_NPROC``; unset: one thread per core, with intra-op partitions)."""
    return {"load": round(os.getloadavg()[0], 2), "pjrt_nproc": os.environ.get("PJRT_NPROC")}


MASK_OUTPUTS = {"with": ("mi_centre", "mask"), "without": ("mi_centre",)}  # what the harness asks for, less the mask


def in_memory(clip):
    """``clip`` with its frames decoded into one array (so that decoding is out of the timed rollout),
    or itself when they are."""
    import dataclasses

    from jwnn.track.rollout import in_memory as decoded  # the benchmarks import jwnn after setting up the path

    return clip if decoded(clip) else dataclasses.replace(clip, frames=clip.load_all())


def _rollout_ms(config, clip, name: str) -> float:
    """ms a frame of the whole in-memory ``clip`` through the compiled rollout, with or without the mask."""
    from jwnn.track import track

    return 1e3 / track(clip, config, progress=False, outputs=MASK_OUTPUTS[name], path="rollout").fps


def _medians(t: dict, kinds) -> dict:
    out = {}
    for k in kinds:
        w, wo = float(np.median(t[k, "with"])), float(np.median(t[k, "without"]))
        out.update({f"{k}_ms": w, f"{k}_without_mask_ms": wo, f"{k}_mask_share": 1.0 - wo / w})
    return out


def rollout_mask_cost(config, clip, rounds: int = 3) -> dict:
    """The mask's cost through the compiled rollout alone (``rollout_*`` of :func:`mask_cost`), with the frames
    stepped (``frames``: T - 1), so that clips sum by their frames (:func:`mask_share_of`)."""
    clip = in_memory(clip)
    for name in MASK_OUTPUTS:
        _rollout_ms(config, clip, name)  # compiled before the rounds
    t = {("rollout", n): [] for n in MASK_OUTPUTS}
    for _ in range(rounds):
        for n in MASK_OUTPUTS:
            t["rollout", n].append(_rollout_ms(config, clip, n))
    return {"clip": clip.name, "frames": len(clip) - 1, **_medians(t, ("rollout",))}


def mask_share_of(costs) -> dict:
    """The mask's share of the time over several clips' :func:`rollout_mask_cost`: the frames' total time
    with the mask against without it (``1 - without / with``), and the per-clip range."""
    w = sum(c["rollout_ms"] * c["frames"] for c in costs)
    wo = sum(c["rollout_without_mask_ms"] * c["frames"] for c in costs)
    shares = [c["rollout_mask_share"] for c in costs]
    return {"clips": len(costs), "frames": sum(c["frames"] for c in costs), "rollout_s": w / 1e3,
            "rollout_without_mask_s": wo / 1e3, "rollout_mask_share": 1.0 - wo / w,
            "clip_share_min": min(shares), "clip_share_max": max(shares)}


def _repeat_ms(step, state, frame, reps: int) -> float:
    """Mean ms of ``reps`` synchronised calls ``step(state, frame)`` on the same state (no carry)."""
    t0 = now()
    for _ in range(reps):
        jax.block_until_ready(step(state, frame))
    return (now() - t0) / reps * 1e3


def mask_cost(config, clip, reps: int = 100, rounds: int = 7) -> dict:
    """The object mask's cost, two ways, each with the mask (``outputs=("mi_centre", "mask")``, what
    the harness asks for) and without it (``("mi_centre",)``), interleaved rounds, medians:

    - ``step_*`` (ms): one compiled step called ``reps`` times on the same state and frame 1 (the state
      is not carried on: every call does frame 1's work);
    - ``rollout_*`` (ms): time per frame of the whole in-memory ``clip`` through the compiled rollout (the steps
      as the tracker runs them, learning and forgetting included).

    ``*_share`` is the mask's part of the time with it: ``1 - without / with`` (the fps it costs)."""
    from jwnn.track import start

    clip = in_memory(clip)
    frame = jax.device_put(clip.frame(1))
    calls = {}
    for name, outputs in MASK_OUTPUTS.items():
        trk, state = start(config, clip.frame(0), clip.first_box, outputs=outputs)
        jax.block_until_ready(trk.step(state, frame))
        calls[name] = (trk.step, state)

    step_ms = lambda name: _repeat_ms(*calls[name], frame, reps)
    for name in MASK_OUTPUTS:
        _rollout_ms(config, clip, name)  # compiled before the rounds
    t = {(k, n): [] for k in ("step", "rollout") for n in MASK_OUTPUTS}
    for _ in range(rounds):
        for n in MASK_OUTPUTS:
            t["step", n].append(step_ms(n))
            t["rollout", n].append(_rollout_ms(config, clip, n))
    return {"clip": clip.name, **_medians(t, ("step", "rollout"))}


def fusion_gain(config, clip, box, retina, reps: int = 60, rounds: int = 15) -> dict:
    """What :func:`jwnn.fusion.materialize` saves: the step (every output, and the harness's) built with
    it and without it (``jwnn.fusion.ENABLED``, part of the build's key: each setting builds its own),
    interleaved rounds in this process, on frame 1 of ``clip``. ``*_saved`` is the median over rounds
    of each round's ``1 - with / without``."""
    from jwnn import fusion
    from jwnn.track import build
    from jwnn.track.tracker import EVAL_OUTPUTS

    frame = jax.device_put(clip.frame(1))
    calls = {}
    try:
        for on in (False, True):
            fusion.ENABLED = on
            for tag, outputs in (("all", None), ("eval", EVAL_OUTPUTS)):
                trk = build(config, retina, outputs=outputs)
                state, _ = trk.step(trk.init(clip.frame(0), box), frame)
                jax.block_until_ready(trk.step(state, frame))
                calls[tag, on] = (trk.step, state)
    finally:
        fusion.ENABLED = True

    t = {k: [] for k in calls}
    for _ in range(rounds):
        for k in calls:
            t[k].append(_repeat_ms(*calls[k], frame, reps))
    out = {}
    for tag in ("all", "eval"):
        off, on = np.array(t[tag, False]), np.array(t[tag, True])
        out.update({f"{tag}_ms": float(np.median(on)), f"{tag}_without_ms": float(np.median(off)),
                    f"{tag}_saved": float(np.median(1.0 - on / off))})
    return out
