"""Speed of the whole DRASiW tracker, the ``paper`` preset and the default: one compiled step and
``track`` end to end on the built-in clip (frame generation included). Prints one JSON line.

The paper preset runs on the papers' 70 x 70 retina (Gregor, n = 8, R = 10); the default on its own
retina for the clip's first box (16 cells on the long side, several probes a frame).

    python experiments/bench_speed.py [--reps 200]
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


def bench(cfg: TrackerConfig, clip, box, retina, reps: int) -> dict:
    trk = build(cfg, retina)
    f0, f1 = clip.frame(0), jnp.asarray(clip.frame(1))
    t0 = time.perf_counter()
    state = trk.init(f0, box)
    jax.block_until_ready(trk.step(state, f1))
    compile_s = time.perf_counter() - t0
    state, _ = trk.step(state, f1)
    step_ms = median_ms(trk.step, state, f1, reps=reps)
    res = track(clip, cfg, progress=False)
    return {
        "retina": list(retina), "step_ms": step_ms, "step_fps": 1e3 / step_ms, "step_compile_s": compile_s,
        "track_fps": res.end_to_end_fps,  # decoding (frame generation) + step, per frame
        "track_tracker_fps": res.fps,  # inside the tracker only
        "track_frames": len(clip), "track_retina": list(res.retina),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=200)
    args = ap.parse_args()
    clip = make_dough_clip(seed=0)
    paper = TrackerConfig.paper()
    box70 = np.array([clip.first_box[0], clip.first_box[1], 70.0, 70.0])  # the paper's 70 x 70 retina
    default = TrackerConfig()
    out = {"paper": bench(paper, clip, box70, (70, 70), args.reps),
           "default": bench(default, clip, clip.first_box, default.retina_for(clip.first_box[2:]), args.reps)}
    out["default_over_paper_step"] = out["default"]["step_ms"] / out["paper"]["step_ms"]
    rnd = lambda d: {k: (rnd(v) if isinstance(v, dict) else round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}
    print(json.dumps(rnd(out)))


if __name__ == "__main__":
    main()
