"""Speed of the whole DRASiW tracker, the ``paper`` preset and the default: one compiled step, and
``track`` on the built-in clip decoded into memory (and the step with only the outputs the harness
scores, ``eval_step_ms``: box, MI centre, mask; and the object mask's share of the default's time,
``default_mask``, :func:`_timing.mask_cost`), through the host loop (a step call a frame) and
through the compiled rollout (``jwnn.track.rollout``: chunks of 32 frames a compiled call), ``--repeats`` times interleaved, the best of each
(fps by the one rule of :mod:`jwnn.timing`: frames stepped after the first / seconds stepping them,
compile and decode apart; both paths give the same boxes, checked here). Prints one JSON line. The
CPU may be shared: the figures are lower bounds, the ratios are measured in the same process.

The paper preset runs on the papers' 70 x 70 retina (Gregor, n = 8, R = 10); the default on its own
retina for the clip's first box (16 cells on the long side, several probes a frame).

    python experiments/bench_speed.py [--reps 200] [--real ../shared/clips/davis_blackswan]

``default_real``: the default's figures on a real clip too (480 x 854 frames, beside the small
built-in clip). ``rollout_over_host`` is the best rollout run over the best host run;
``rollout_over_host_paired`` the median over the rounds of each round's rollout / host (its two runs back to
back, so a change of the shared machine's speed between rounds cancels out). ``fusion``: the step
with and without :func:`jwnn.fusion.materialize` (its ``ENABLED`` switch), interleaved in this
process, and the share of the time it saves (:func:`_timing.fusion_gain`).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, os.path.dirname(__file__))

import jax
import jax.numpy as jnp
import numpy as np

from _timing import fusion_gain, in_memory, load_state, mask_cost, median_ms
from jwnn.clips import load_clip
from jwnn.clips.clip import Clip
from jwnn.clips.synthetic import make_dough_clip
from jwnn.track import TrackerConfig, build, track
from jwnn.track.tracker import EVAL_OUTPUTS


REAL_CLIP = Path(__file__).resolve().parents[1].parent / "shared" / "clips" / "davis_blackswan"


def bench(cfg: TrackerConfig, clip, box, retina, reps: int, repeats: int) -> dict:
    trk = build(cfg, retina)
    f0, f1 = clip.frame(0), jnp.asarray(clip.frame(1))
    t0 = time.perf_counter()
    state = trk.init(f0, box)
    jax.block_until_ready(trk.step(state, f1))
    compile_s = time.perf_counter() - t0
    state, _ = trk.step(state, f1)
    step_ms = median_ms(trk.step, state, f1, reps=reps)
    lean = build(cfg, retina, outputs=EVAL_OUTPUTS)  # what the harness asks for (box, MI centre, mask)
    lean_state = lean.init(f0, box)
    lean_state, _ = lean.step(lean_state, f1)
    eval_ms = median_ms(lean.step, lean_state, f1, reps=reps)
    fps = {"host": [], "rollout": []}
    boxes = {}
    for _ in range(repeats):  # interleaved: the shared CPU's load hits both alike
        for path in ("host", "rollout"):
            res = track(clip, cfg, progress=False, keep_images=False, path=path)
            fps[path].append(res.fps)
            boxes[path] = res.boxes
    host, rollout = max(fps["host"]), max(fps["rollout"])
    paired = [s / h for h, s in zip(fps["host"], fps["rollout"])]  # each round's two runs back to back
    return {
        "retina": list(retina), "step_ms": step_ms, "step_fps": 1e3 / step_ms, "step_compile_s": compile_s,
        "eval_step_ms": eval_ms, "eval_step_fps": 1e3 / eval_ms,
        "track_host_fps": host, "track_rollout_fps": rollout, "rollout_over_host": rollout / host,
        "rollout_over_host_paired": float(np.median(paired)),
        "same_boxes": bool(np.array_equal(boxes["host"], boxes["rollout"])),
        "track_host_runs": [round(v, 1) for v in fps["host"]], "track_rollout_runs": [round(v, 1) for v in fps["rollout"]],
        "track_frames": len(clip), "track_retina": list(res.retina),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=7, help="interleaved host / rollout runs; the best of each")
    ap.add_argument("--real", type=Path, default=REAL_CLIP,
                    help="a real clip also timed with the default (skipped when it is not there)")
    args = ap.parse_args()
    clip = in_memory(make_dough_clip(seed=0))  # decoded once, out of the timed runs
    paper = TrackerConfig.paper()
    box70 = np.array([clip.first_box[0], clip.first_box[1], 70.0, 70.0])  # the paper's 70 x 70 retina
    default = TrackerConfig()
    clip70 = Clip(clip.name, clip.frames, np.r_[box70[None], clip.boxes[1:]], clip.valid)
    before = load_state()
    out = {"paper": bench(paper, clip70, box70, (70, 70), args.reps, args.repeats),
           "default": bench(default, clip, clip.first_box, default.retina_for(clip.first_box[2:]), args.reps,
                            args.repeats)}
    out["default_over_paper_step"] = out["default"]["step_ms"] / out["paper"]["step_ms"]
    out["default_mask"] = mask_cost(default, clip)  # the object mask's share of the default's time
    out["fusion"] = {"paper": fusion_gain(paper, clip70, box70, (70, 70)),  # what jwnn.fusion saves
                     "default": fusion_gain(default, clip, clip.first_box, default.retina_for(clip.first_box[2:]))}
    if args.real.exists():  # a real clip beside the built-in one: bigger frames
        real = in_memory(load_clip(args.real))
        out["default_real"] = {"clip": real.name, **bench(default, real, real.first_box,
                                                          default.retina_for(real.first_box[2:]), args.reps,
                                                          args.repeats)}
    out.update(before, load_after=load_state()["load"])
    rnd = lambda d: {k: (rnd(v) if isinstance(v, dict) else round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}
    print(json.dumps(rnd(out)))


if __name__ == "__main__":
    main()
