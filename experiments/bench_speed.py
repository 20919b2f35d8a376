"""Speed of the whole DRASiW tracker: one step (Gregor, 70 x 70 retina, n = 8, R = 10) and
``track`` end to end on the built-in clip, decoding included. Prints one JSON line.

    python experiments/bench_speed.py [--reps 200] [--filter gregor]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))

import jax
import jax.numpy as jnp
import numpy as np

from _timing import median_ms
from jwnn.clips.synthetic import make_dough_clip
from jwnn.track import TrackerConfig, build, track


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--filter", default="gregor")
    args = ap.parse_args()
    clip = make_dough_clip(seed=0)
    cfg = TrackerConfig(filter=args.filter, n=8, radius=10, max_cells=70)
    trk = build(cfg, (70, 70))  # the paper's 70 x 70 retina
    f0, f1 = clip.frame(0), jnp.asarray(clip.frame(1))
    box = np.array([clip.first_box[0], clip.first_box[1], 70.0, 70.0])
    t0 = time.perf_counter()
    state = trk.init(f0, box)
    jax.block_until_ready(trk.step(state, f1))
    compile_s = time.perf_counter() - t0
    state, _ = trk.step(state, f1)
    step_ms = median_ms(trk.step, state, f1, reps=args.reps)
    res = track(clip, cfg, progress=False)
    out = {
        "filter": args.filter, "retina": [70, 70], "n": 8, "radius": 10,
        "step_ms": step_ms, "step_fps": 1e3 / step_ms,
        "step_compile_s": compile_s,
        "track_fps": res.end_to_end_fps,  # decoding (frame generation) + step, per frame
        "track_tracker_fps": res.fps,  # inside the tracker only
        "track_frames": len(clip), "track_retina": list(res.retina),
    }
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}))


if __name__ == "__main__":
    main()
