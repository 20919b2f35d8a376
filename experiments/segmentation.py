"""Segmentation on the DAVIS clips: DAVIS J and F of the ground-truth box filled as a mask, of the
default DRASiW tracker's object mask (jwnn.track.mask, a few thresholds / cleanings / upsamplings)
and of the tracker's own boxes filled.

Every clip with masks in ``--clips`` (default ../shared/clips) is tracked with the default
TrackerConfig (keep_images=True); its step mask is the pixel-colour segmenter's
(:mod:`jwnn.track.segment`), and the retina-cell variants are computed from that one track's retina,
mental and support images. The segmenter's own settings (the grid, the posterior threshold, and
``mask_cells=0``: the retina-cell colour mask) are each one more track (:data:`SEGMENTER_ROWS`). J and F are scored over frames 1..T-1 (frame 0 is given). ``j_mean`` is the mean over
clips of the per-clip mean (DAVIS's way), ``j_frames`` the mean over all scored frames and
``j_on_target`` the mean over the frames where the tracker's box overlaps the truth box (IoU > 0.5),
which tells the mask's quality apart from the tracking's. The generated dough clip (where the tracker
stays on target) is scored apart.
Also times the mask against the step: the compiled step with the mask and without it (the
difference is the mask's cost) on the first clip, the whole clip through the rollout path with and
without it on every clip (``--cost-rounds`` interleaved rounds a clip; the share is of all the clips'
frames together), and the host upsampling to pixels. ``--refine grabcut`` adds the row "step mask + grabcut":
the step's mask refined on the host by GrabCut seeded with it (:func:`jwnn.track.mask.grabcut_refine`),
beside the step mask without it, and the host seconds per frame of the refinement.

    python experiments/segmentation.py [--clips DIR] [--only a,b] [--thresholds 0,0.1,0.25,0.5,0.75]
                                       [--refine grabcut] [--cost-rounds 3] [--json out.json]

Prints a markdown table and one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import jax
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

from _timing import mask_cost, mask_share_of, rollout_mask_cost  # noqa: E402
from jwnn import metrics  # noqa: E402
from jwnn.clips import list_clips, load_clip, make_dough_clip
from jwnn.track import TrackerConfig, track
from jwnn.track import mask as track_mask

DEFAULT_CLIPS = Path(__file__).resolve().parents[1].parent / "shared" / "clips"


#: The segmenter's settings scored besides the default (each a track of its own): the mask in retina
#: cells (the default before the segmenter), other grids and posterior thresholds.
SEGMENTER_ROWS = (("retina-cell colour mask (mask_cells=0)", {"mask_cells": 0}),
                  ("segmenter 32x32 cells", {"mask_cells": 32}),
                  ("segmenter 64x64 cells", {"mask_cells": 64}),
                  ("segmenter 96x96 cells", {"mask_cells": 96}),
                  ("segmenter posterior > 0.6", {"mask_posterior": 0.6}),
                  ("segmenter posterior > 0.9", {"mask_posterior": 0.9}))


def variants(thresholds):
    """``(name, threshold, clean, mode)`` of the DRASiW mask variants scored: the step's own mask
    (threshold None: ``StepOutput.mask``; the default two-class tracker's cells whose RAMs vote for the
    object), the support above other thresholds, and the retina-and-mental-image rule."""
    out = [("drasiw step mask (StepOutput.mask)", None, "majority", "nearest")]
    out += [(f"drasiw support > {t:g}", ("support", t), "majority", "nearest") for t in (0.25, 0.5, 1.0)]
    out += [(f"drasiw retina & MI > {t:g}", t, "majority", "nearest") for t in thresholds]
    out += [("drasiw mask t=-1 (retina only)", -1.0, "majority", "nearest")]
    out += [(f"drasiw support > 0 {c}", ("support", 0.0), c, "nearest") for c in ("none", "open_close")]
    out += [("drasiw support > 0 bilinear", ("support", 0.0), "majority", "bilinear")]
    return out


def time_mask(res, clip, config: TrackerConfig, reps: int = 100) -> dict:
    """The mask's cost against the step (:func:`_timing.mask_cost`: one compiled step repeated, and
    the whole clip through the rollout path), plus the host upsampling to frame pixels (needed only to
    write or score pixel masks)."""
    out = mask_cost(config, clip, reps)
    o = res.outputs
    t0 = time.perf_counter()
    for _ in range(reps):
        track_mask.upsample(o.mask[1], o.box[1], clip.frame_shape)
    return {**out, "upsample_s": (time.perf_counter() - t0) / reps}


STEP_MASK = "drasiw step mask (StepOutput.mask)"
REFINED = "step mask + grabcut"


def run(clips, thresholds, config: TrackerConfig, timed: bool = True, refine: str = "none",
        cost_rounds: int = 3) -> dict:
    """Track every clip once and score the mask variants; ``clips``: Clip objects or paths;
    ``refine="grabcut"`` adds the step mask refined by GrabCut (row :data:`REFINED`). ``timed``: the
    mask's cost on the first clip (:func:`time_mask`) and, with ``cost_rounds`` > 0, through the rollout
    path on every clip (:func:`_timing.rollout_mask_cost`, that many interleaved rounds a clip), summed
    over the clips' frames (:func:`_timing.mask_share_of`)."""
    rows = SEGMENTER_ROWS if config.mask_cells else ()
    names = ["gt box filled", "drasiw boxes filled"] + [v[0] for v in variants(thresholds)] + [r[0] for r in rows]
    names += [REFINED] if refine != "none" else []
    refine_s: list[float] = []
    per_clip: dict[str, dict] = {n: {} for n in names}
    frames: dict[str, list] = {n: [] for n in names}
    tracked: dict[str, list] = {n: [] for n in names}
    timing, costs = {}, []
    for c in clips:
        clip = c if not isinstance(c, (str, Path)) else load_clip(c)
        t0 = time.perf_counter()
        res = track(clip, config, progress=False, keep_images=True)
        print(f"{clip.name}: {len(clip)} frames, retina {res.retina}, {res.fps:.0f} fps "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)
        on_target = (metrics.iou(res.boxes, clip.boxes) > 0.5)[1:]
        sources = {"gt box filled": metrics.BoxMasks(clip.boxes, clip.frame_shape),
                   "drasiw boxes filled": metrics.BoxMasks(res.boxes, clip.frame_shape)}
        for name, thr, clean, mode in variants(thresholds):
            if isinstance(thr, tuple):  # the support map above another threshold
                cells = np.asarray(jax.vmap(lambda s: track_mask.cell_mask_of(s > thr[1], clean))(res.outputs.support))
                sources[name] = track_mask.for_clip(cells, res.outputs.box, clip, mode)
            else:
                sources[name] = track_mask.result_masks(res, clip, thr, clean, mode)
        for name, changes in rows:
            other = track(clip, config.replace(**changes), progress=False, outputs=("mask",))
            sources[name] = track_mask.for_clip(other.outputs.mask, other.outputs.box, clip)
        if refine != "none":
            t1 = time.perf_counter()
            refined = track_mask.refine_masks(sources[STEP_MASK], clip, res.outputs.box, refine)
            sources[REFINED] = [refined[i] for i in range(len(clip))]  # computed once, timed
            refine_s.append((time.perf_counter() - t1) / max(len(clip) - 1, 1))
        for name, src in sources.items():
            s = metrics.summarize_masks(src, clip.masks, per_frame=True)
            per_clip[name][clip.name] = {k: s[k] for k in metrics.SEG_KEYS}
            frames[name].append(s["j"][1:])
            tracked[name].append(s["j"][1:][on_target])
        if timed and not timing:
            timing = time_mask(res, clip, config)
        if timed and cost_rounds > 0:
            costs.append(rollout_mask_cost(config, clip, cost_rounds))
    if costs:
        timing["over_clips"] = mask_share_of(costs)
        timing["per_clip"] = costs
    table = {}
    for name in names:
        rows = per_clip[name].values()
        table[name] = {k: float(np.mean([r[k] for r in rows])) for k in metrics.SEG_KEYS}
        table[name]["j_frames"] = float(np.mean(np.concatenate(frames[name])))
        on = np.concatenate(tracked[name])
        table[name]["j_on_target"] = float(np.mean(on)) if on.size else float("nan")
    return {"clips": len(per_clip[names[0]]), "frames": int(sum(len(f) for f in frames[names[0]])),
            "on_target_frames": int(sum(len(f) for f in tracked[names[0]])), "summary": table,
            "per_clip": per_clip, "timing": timing, "config": config.to_dict(), "refine": refine,
            "refine_s_per_frame": float(np.mean(refine_s)) if refine_s else None}


def markdown(out: dict, title: str) -> str:
    keys = ("j_mean", "j_frames", "j_on_target", "j_recall", "j_decay", "f_mean", "f_recall", "f_decay")
    lines = [f"### {title}: {out['clips']} clips, {out['frames']} scored frames (1..T-1), "
             f"{out['on_target_frames']} with the tracker on target (box IoU > 0.5: j_on_target)", "",
             "| masks | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for name, row in out["summary"].items():
        lines.append(f"| {name} | " + " | ".join(f"{row[k]:.3f}" for k in keys) + " |")
    t = out["timing"]
    if t:
        ms = lambda k: f"{t[k + '_ms']:.3f} ms with the mask, {t[k + '_without_mask_ms']:.3f} ms without"
        lines += ["", f"mask cost ({t['clip']}, medians of interleaved rounds): the whole clip through the rollout path "
                  f"{ms('rollout')} a frame: the mask costs {100 * t['rollout_mask_share']:.1f} % of the fps; one step "
                  f"repeated on frame 1 {ms('step')}: {100 * t['step_mask_share']:.1f} %; host upsampling to frame "
                  f"pixels {t['upsample_s'] * 1e6:.0f} us per frame"]
        if "over_clips" in t:
            o = t["over_clips"]
            lines += ["", f"mask cost over the {o['clips']} clips through the rollout path ({o['frames']} frames, "
                      f"medians of interleaved rounds a clip, summed over the frames): {o['rollout_s']:.2f} s with "
                      f"the mask, {o['rollout_without_mask_s']:.2f} s without: the mask costs "
                      f"{100 * o['rollout_mask_share']:.1f} % of the fps (per clip {100 * o['clip_share_min']:.0f} % "
                      f"to {100 * o['clip_share_max']:.0f} %, mostly noise on short clips)"]
    if out.get("refine_s_per_frame"):
        lines += ["", f"{out['refine']} refinement on the host: {out['refine_s_per_frame'] * 1e3:.1f} ms per frame "
                  "(mean over clips)"]
    return "\n".join(lines) + "\n"


def mask_clips(clips: Path, only: str = "") -> list[Path]:
    """The clips in ``clips`` that have ``masks/`` (``only``: comma-separated names, the rest dropped);
    exits with a one-line message when there are none."""
    paths = [p for p in list_clips(clips) if (p / "masks").is_dir()] if clips.is_dir() else []
    names = [c for c in only.split(",") if c]
    if names:
        paths = [p for p in paths if p.name in names]
    if not paths:
        raise SystemExit(f"no clips with masks/ in {clips}")
    return paths


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--thresholds", default="0,0.1,0.25,0.5,0.75")
    ap.add_argument("--mask-source", default=TrackerConfig().mask_source, choices=("support", "colour", "both"),
                    help="the default tracker's mask rule (TrackerConfig.mask_source)")
    ap.add_argument("--dough", action=argparse.BooleanOptionalAction, default=True,
                    help="also the generated dough clip (300 frames, exact masks), scored apart")
    ap.add_argument("--only", default="", help="comma-separated clip names (default: every clip with masks)")
    ap.add_argument("--refine", choices=track_mask.REFINES, default="none",
                    help="also score the step mask refined on the host (row 'step mask + grabcut')")
    ap.add_argument("--cost-rounds", type=int, default=3,
                    help="interleaved rounds a clip of the mask's cost through the rollout path (0: the first clip only)")
    ap.add_argument("--json", type=Path, help="also write the full result (per clip) here")
    args = ap.parse_args(argv)
    thresholds = [float(v) for v in args.thresholds.split(",") if v.strip()]
    paths = mask_clips(args.clips, args.only)
    config = TrackerConfig(mask_source=args.mask_source)
    out = {"davis": run(paths, thresholds, config, refine=args.refine, cost_rounds=args.cost_rounds)}
    if args.dough:
        out["dough"] = run([make_dough_clip(seed=0)], thresholds, config, timed=False, refine=args.refine)
    print(markdown(out["davis"], "DAVIS clips in " + str(args.clips)))
    if "dough" in out:
        print(markdown(out["dough"], "generated dough clip (seed 0)"))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    print(json.dumps({k: {f: v[f] for f in ("clips", "frames", "on_target_frames", "timing", "refine_s_per_frame", "summary")}
                      for k, v in out.items()}))


if __name__ == "__main__":
    main()
