"""Batch throughput of the DRASiW tracker: 16 clips at once vs one clip alone (the rollout path and the lane
scheduler); 4 fake devices vs 1.

    python experiments/bench_batch.py [--clips ../shared/clips] [--n-clips 16] [--frames 40]

The clips (the first ``--frames`` frames of ``--n-clips`` clips of ``--clips``, cycled when there are
fewer; the generated dough clip when the folder is absent) are decoded into memory first, so only
tracking is timed. All runs use the default TrackerConfig and one common retina grid (the median of
the clips' own grids), so they share one compiled step:

- rollout: the clips' frames edge-padded to one size (``jwnn.evaluate.batch.pad_into``); one clip alone
  through the compiled rollout (``jwnn.track.rollout.rollout``; ``one_clip``: clip 0, ``alone_in_turn``: every
  clip alone, one after the other) vs all of them through ``jwnn.track.batch.rollout_batch``: as concurrent rollouts
  (``concurrent``, its default: ``--threads`` at a time) and as the rollout's chunks vmapped over
  ``--lanes`` clips and all at once (``vmapL``); total frames/s, the ratios to one clip alone, and
  whether the batched boxes equal the clip's boxes alone (every clip; ``rollout_batch_parts_from_alone``
  names those that do not);
- alone: each clip with the plain per-clip step (``jwnn.track.build`` + ``step``), frames/s;
- batch: all clips in one vmapped, sharded step (``jwnn.evaluate.batch``), total frames/s;
  (all ``--repeats`` times, interleaved, the best of each reported; fps by :mod:`jwnn.timing`);
- devices: a subprocess with ``XLA_FLAGS=--xla_force_host_platform_device_count=4`` runs the batch
  on 4 devices and on 1 and compares every box and MI centre.

``--preset paper`` runs the papers' tracker instead of the default; ``--no-lanes`` only the rollout path.
Prints one JSON line. The CPU may be shared with other work: the figures are indicative.

Measured (2 cores, 16 clips x 40 frames padded to 854 x 640): one clip's rollout keeps one core busy
(CPU time / wall time 0.99), so the concurrent rollouts run at up to ~1.8x the clips alone in turn
when the second core is free, and at ~1.05x when other work holds it (at 1407974, an idle VM,
``--no-lanes --repeats 7``: 1.52x median repeat by repeat, 1.33x-1.92x; clip 0 alone is about 1.6x
cheaper a frame than the average clip, so against it alone the batch is 1.07x). The vmapped rollouts: the paper preset's
integer counts batch exactly (boxes equal alone) but slower than one clip's rollout (0.17x all at once,
0.46x in chunks of 2 or 4; a likely cause, not profiled: the lanes' memories leave the caches); the default's
``recover`` branch is a ``lax.cond``, which ``vmap`` turns into a select that runs the frame scan every
frame (the batched step is several times slower than one clip's). Its boxes are the clips' alone
too, every clip with ``--lanes 2, 4`` and all at once, since grey's products are rounded apart and the
score maps are summed in fixed point (before, 10 of the 16 parted with ``--lanes 2`` and 15 all at
once: ``jwnn.track.batch.rollout_batch``' docstring, then ``rollout_clips``'). The lane scheduler's batch on 4 devices equals
the batch on 1 and each clip alone since the scale probes' sizes are rounded apart (1407974; before,
the 16-wide step parted from the clip alone by an ulp, 3e-5 px).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "experiments"))

from _timing import load_state  # noqa: E402


def load(clips_dir: Path, n_clips: int, frames: int):
    from jwnn.clips import Clip, list_clips, load_clip, make_dough_clip

    if clips_dir.is_dir():
        paths = list_clips(clips_dir)
        base = [load_clip(p) for p in paths]
    else:
        base = [make_dough_clip(seed=s, n_frames=max(frames, 40), size=(320, 240), dough_size=50) for s in range(4)]
    out = []
    for k in range(n_clips):
        c = base[k % len(base)]
        T = min(frames, len(c))
        arr = np.stack([c.frame(i) for i in range(T)])
        out.append(Clip(f"{c.name}#{k}", arr, c.boxes[:T], c.valid[:T]))
    return out


def alone_fps(clips, config, grid, repeats=1):
    import jax

    from jwnn.track import build

    trk = build(config, grid)
    frames = seconds = 0
    for c in clips:
        s = trk.init(c.frame(0), c.first_box)
        jax.block_until_ready(trk.step(s, c.frame(1)))  # compiled once
        t0 = time.perf_counter()
        for i in range(1, len(c)):
            s, o = trk.step(s, c.frame(i))
            np.asarray(o.box)  # the host needs each box, as in the harness
        seconds += time.perf_counter() - t0
        frames += len(c) - 1
    from jwnn import timing

    return timing.fps(frames, seconds)


def padded(clips):
    """``[B, T, H, W, 3]`` frames edge-padded to the largest size, ``[B, 4]`` first boxes, ``[B, 2]`` real sizes."""
    from jwnn.evaluate.batch import pad_into

    H = max(c.frame_shape[0] for c in clips)
    W = max(c.frame_shape[1] for c in clips)
    T = min(len(c) for c in clips)
    out = np.zeros((len(clips), T, H, W, 3), np.uint8)
    for k, c in enumerate(clips):
        for t in range(T):
            pad_into(out[k, t], c.frames[t])
    return out, np.stack([c.first_box for c in clips]), np.array([c.frame_shape for c in clips], np.float32)


def rollout_runs(clips, config, grid, repeats, lanes, threads=None):
    """Total frames/s through the rollout path, ``repeats`` times interleaved: one clip alone (clip 0),
    every clip alone one after the other, all of them as concurrent rollouts (``rollout_batch``' default,
    ``threads`` at a time) and as vmapped chunks of each of ``lanes`` clips; and whether the batched
    boxes equal each clip's alone, and the clips whose boxes do not (every clip, every way)."""
    from jwnn.track.batch import rollout_batch
    from jwnn.track.rollout import rollout
    from jwnn.track.tracker import BOX_ONLY

    frames, boxes, hw = padded(clips)
    alone = lambda k: rollout(config, frames[k], boxes[k], BOX_ONLY, grid=grid, frame_hw=hw[k])
    ref = [alone(k) for k in range(len(clips))]  # compiles; the reference boxes
    runs = {"one_clip": [], "alone_in_turn": [], "concurrent": [], **{f"vmap{L}": [] for L in lanes}}
    parted = {"concurrent": set(), **{f"vmap{L}": set() for L in lanes}}  # clips whose boxes differ from alone
    differ = lambda b: {clips[k].name for k, r in enumerate(ref) if not np.array_equal(r.outputs.box, b.outputs.box[k])}
    for _ in range(repeats):
        runs["one_clip"].append(alone(0).timing.fps)
        seq = [alone(k).timing for k in range(len(clips))]
        runs["alone_in_turn"].append(sum(t.stepped for t in seq) / sum(t.step_seconds for t in seq))
        b = rollout_batch(config, frames, boxes, BOX_ONLY, grid, hw, threads=threads)
        runs["concurrent"].append(b.timing.fps)
        parted["concurrent"] |= differ(b)
        for L in lanes:
            b = rollout_batch(config, frames, boxes, BOX_ONLY, grid, hw, lanes=L)
            runs[f"vmap{L}"].append(b.timing.fps)
            parted[f"vmap{L}"] |= differ(b)
    return runs, parted


def batch_run(clips, config, grid, devices=None):
    from jwnn.evaluate import batch

    groups = batch.plan_groups(clips, config, grid=grid)
    res = batch.run_groups(clips, groups, devices=devices, progress=False)
    g = groups[0]
    from jwnn import timing

    return res, timing.fps(g.frames, g.step_seconds), g


def devices_check(args) -> dict:
    """Run in a subprocess with 4 fake CPU devices: 4 devices vs 1, identical?"""
    import jax

    config, clips, grid = setup(args)
    four, fps4, g4 = batch_run(clips, config, grid)
    one, fps1, _ = batch_run(clips, config, grid, devices=jax.devices()[:1])
    diff = max(float(np.nanmax(np.abs(four[k].boxes - one[k].boxes))) for k in four)
    diff_mi = max(float(np.nanmax(np.abs(four[k].mi_centres - one[k].mi_centres))) for k in four)
    return {"devices": jax.device_count(), "identical": diff == 0.0 and diff_mi == 0.0,
            "max_box_diff": diff, "max_mi_diff": diff_mi, "fps_4dev": fps4, "fps_1dev_in_4dev_process": fps1}


def setup(args):
    from jwnn.evaluate import batch
    from jwnn.track import TrackerConfig

    config = TrackerConfig.paper() if args.preset == "paper" else TrackerConfig()
    clips = load(Path(args.clips), args.n_clips, args.frames)
    grid = batch.common_retina(config, clips, "median")
    return config, clips, grid


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", default=str(REPO.parent / "shared" / "clips"))
    ap.add_argument("--n-clips", type=int, default=16)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--alone-clips", type=int, default=4, help="how many clips to time alone")
    ap.add_argument("--repeats", type=int, default=3, help="interleaved repeats; the best of each counts")
    ap.add_argument("--preset", choices=("default", "paper"), default="default")
    ap.add_argument("--lanes", default="2,4", help="clips per vmapped rollout to try besides all of them")
    ap.add_argument("--threads", type=int, default=None, help="concurrent rollouts (default: the usable cores)")
    ap.add_argument("--no-lanes", action="store_true", help="only the rollout path (skip the lane scheduler and the devices check)")
    ap.add_argument("--devices-check", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.devices_check:
        print("RESULT" + json.dumps(devices_check(args)))
        return
    import jax

    from jwnn.track.rollout import usable_cores

    config, clips, grid = setup(args)
    before = load_state()
    lanes = sorted({len(clips), *[int(v) for v in args.lanes.split(",") if v]})
    runs, parted = rollout_runs(clips, config, grid, args.repeats, lanes, args.threads)
    best = {k: max(v) for k, v in runs.items()}
    rollout = {"preset": args.preset, "clips": len(clips), "frames_per_clip": args.frames, "grid": list(grid),
            **before, "usable_cores": usable_cores(),
            "rollout_fps": {k: round(v, 1) for k, v in best.items()},
            # the batch against one clip alone: clip 0, and the same clips alone one after the other
            "rollout_ratio": {k: round(v / best["one_clip"], 3) for k, v in best.items() if k != "one_clip"},
            "rollout_ratio_to_alone_in_turn": {k: round(v / best["alone_in_turn"], 3) for k, v in best.items()
                                            if k not in ("one_clip", "alone_in_turn")},
            # repeat by repeat (the pairs ran next to each other): concurrent / alone in turn
            "concurrent_over_alone_per_repeat": [round(a / b, 3) for a, b in zip(runs["concurrent"], runs["alone_in_turn"])],
            "load_after": load_state()["load"],
            "rollout_batch_equals_alone": {k: not v for k, v in parted.items()},
            "rollout_batch_parts_from_alone": {k: sorted(v) for k, v in parted.items() if v},
            "rollout_runs": {k: [round(v, 1) for v in vs] for k, vs in runs.items()}}
    if args.no_lanes:
        print(json.dumps(rollout))
        return
    alone, batched = [], []
    for _ in range(args.repeats):  # interleaved; the best of each (the CPU is shared)
        alone.append(alone_fps(clips[: args.alone_clips], config, grid))
        _, f, g = batch_run(clips, config, grid)
        batched.append(f)
    fps_alone, fps_batch = max(alone), max(batched)
    env = {k: v for k, v in os.environ.items()}
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4").strip()
    env.setdefault("JAX_PLATFORMS", "cpu")
    p = subprocess.run([sys.executable, __file__, "--devices-check", "--clips", args.clips, "--n-clips",
                        str(args.n_clips), "--frames", str(args.frames), "--preset", args.preset], env=env, capture_output=True, text=True)
    dev = json.loads(p.stdout.split("RESULT", 1)[1]) if "RESULT" in p.stdout else {"error": p.stderr[-2000:]}
    print(json.dumps({
        **rollout,
        "frame_shape": [max(c.frame_shape[0] for c in clips), max(c.frame_shape[1] for c in clips)],
        "devices": jax.device_count(),
        "fps_one_clip_alone": round(fps_alone, 1),
        "fps_batch_total": round(fps_batch, 1), "ratio": round(fps_batch / fps_alone, 3),
        "fps_alone_runs": [round(v, 1) for v in alone], "fps_batch_runs": [round(v, 1) for v in batched],
        "four_devices": dev,
        "cpu_count": os.cpu_count(),
    }))


if __name__ == "__main__":
    main()
