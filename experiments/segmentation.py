"""Segmentation on the DAVIS clips: DAVIS J and F of the ground-truth box filled as a mask, of the
default DRASiW tracker's object mask (jwnn.track.mask, a few thresholds / cleanings / upsamplings)
and of the tracker's own boxes filled.

Every clip with masks in ``--clips`` (default ../shared/clips) is tracked once with the default
TrackerConfig (keep_images=True); the mask variants are computed from that one track's retina and
mental images. J and F are scored over frames 1..T-1 (frame 0 is given). ``j_mean`` is the mean over
clips of the per-clip mean (DAVIS's way), ``j_frames`` the mean over all scored frames and
``j_on_target`` the mean over the frames where the tracker's box overlaps the truth box (IoU > 0.5),
which tells the mask's quality apart from the tracking's. The generated dough clip (where the tracker
stays on target) is scored apart.
Also times the mask against the step: the compiled step with and without the cell mask fused in,
and the host upsampling to pixels.

    python experiments/segmentation.py [--clips DIR] [--thresholds 0,0.1,0.25,0.5,0.75] [--json out.json]

Prints a markdown table and one JSON line.
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import numpy as np

from jwnn import metrics
from jwnn.clips import list_clips, load_clip, make_dough_clip
from jwnn.track import TrackerConfig, start, track
from jwnn.track import mask as track_mask

DEFAULT_CLIPS = Path(__file__).resolve().parents[1].parent / "shared" / "clips"


def variants(thresholds):
    """``(name, threshold, clean, mode)`` of the DRASiW mask variants scored."""
    out = [(f"drasiw mask t={t:g}", t, "majority", "nearest") for t in thresholds]
    out += [("drasiw mask t=-1 (retina only)", -1.0, "majority", "nearest")]
    t = track_mask.DEFAULT_THRESHOLD
    out += [(f"drasiw mask t={t:g} {c}", t, c, "nearest") for c in ("none", "open_close")]
    out += [(f"drasiw mask t={t:g} bilinear", t, "majority", "bilinear")]
    return out


def time_mask(res, clip, config: TrackerConfig, reps: int = 100, rounds: int = 5) -> dict:
    """Seconds per frame of the compiled step alone and of the step with the cell mask fused in (the
    way the mask rides in the batched step), median over interleaved rounds; plus the host upsampling
    to frame pixels (needed only to write or score pixel masks)."""
    trk, state = start(config, clip.frame(0), clip.first_box)
    frame = jax.device_put(clip.frame(1))
    thr = track_mask.threshold_of(config)

    def with_mask(s, f):
        new, o = trk.step(s, f)
        return new, o, track_mask.cell_mask(o.retina, o.mental, thr)

    fused = jax.jit(with_mask)
    jax.block_until_ready(trk.step(state, frame))
    jax.block_until_ready(fused(state, frame))

    def per_call(fn):
        t0 = time.perf_counter()
        for _ in range(reps):
            jax.block_until_ready(fn(state, frame))
        return (time.perf_counter() - t0) / reps

    plain, masked = [], []
    for _ in range(rounds):
        plain.append(per_call(trk.step))
        masked.append(per_call(fused))
    step_s, fused_s = float(np.median(plain)), float(np.median(masked))
    o = res.outputs
    c = track_mask.cell_mask_np(o.retina[1], o.mental[1], thr)
    t0 = time.perf_counter()
    for _ in range(reps):
        track_mask.upsample(c, o.box[1], clip.frame_shape)
    up_s = (time.perf_counter() - t0) / reps
    return {"clip": clip.name, "step_s": step_s, "step_with_mask_s": fused_s,
            "mask_share": (fused_s - step_s) / step_s, "upsample_s": up_s}


def run(clips, thresholds, config: TrackerConfig, timed: bool = True) -> dict:
    """Track every clip once and score the mask variants; ``clips``: Clip objects or paths."""
    names = ["gt box filled", "drasiw boxes filled"] + [v[0] for v in variants(thresholds)]
    per_clip: dict[str, dict] = {n: {} for n in names}
    frames: dict[str, list] = {n: [] for n in names}
    tracked: dict[str, list] = {n: [] for n in names}
    timing = {}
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
            sources[name] = track_mask.result_masks(res, clip, thr, clean, mode)
        for name, src in sources.items():
            s = metrics.summarize_masks(src, clip.masks, per_frame=True)
            per_clip[name][clip.name] = {k: s[k] for k in metrics.SEG_KEYS}
            frames[name].append(s["j"][1:])
            tracked[name].append(s["j"][1:][on_target])
        if timed and not timing:
            timing = time_mask(res, clip, config)
    table = {}
    for name in names:
        rows = per_clip[name].values()
        table[name] = {k: float(np.mean([r[k] for r in rows])) for k in metrics.SEG_KEYS}
        table[name]["j_frames"] = float(np.mean(np.concatenate(frames[name])))
        on = np.concatenate(tracked[name])
        table[name]["j_on_target"] = float(np.mean(on)) if on.size else float("nan")
    return {"clips": len(per_clip[names[0]]), "frames": int(sum(len(f) for f in frames[names[0]])),
            "on_target_frames": int(sum(len(f) for f in tracked[names[0]])), "summary": table,
            "per_clip": per_clip, "timing": timing, "config": config.to_dict()}


def markdown(out: dict, title: str) -> str:
    keys = ("j_mean", "j_frames", "j_on_target", "j_recall", "j_decay", "f_mean", "f_recall", "f_decay")
    lines = [f"### {title}: {out['clips']} clips, {out['frames']} scored frames (1..T-1), "
             f"{out['on_target_frames']} with the tracker on target (box IoU > 0.5: j_on_target)", "",
             "| masks | " + " | ".join(keys) + " |", "|---" * (len(keys) + 1) + "|"]
    for name, row in out["summary"].items():
        lines.append(f"| {name} | " + " | ".join(f"{row[k]:.3f}" for k in keys) + " |")
    t = out["timing"]
    if t:
        lines += ["", f"mask cost ({t['clip']}): step {t['step_s'] * 1e3:.3f} ms, step with the cell mask "
                  f"fused {t['step_with_mask_s'] * 1e3:.3f} ms ({100 * t['mask_share']:+.1f} %); host "
                  f"upsampling to frame pixels {t['upsample_s'] * 1e6:.0f} us per frame"]
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--thresholds", default="0,0.1,0.25,0.5,0.75")
    ap.add_argument("--dough", action=argparse.BooleanOptionalAction, default=True,
                    help="also the generated dough clip (300 frames, exact masks), scored apart")
    ap.add_argument("--json", type=Path, help="also write the full result (per clip) here")
    args = ap.parse_args(argv)
    thresholds = [float(v) for v in args.thresholds.split(",") if v.strip()]
    paths = [p for p in list_clips(args.clips) if (p / "masks").is_dir()] if args.clips.is_dir() else []
    if not paths:
        raise SystemExit(f"no clips with masks/ in {args.clips}")
    config = TrackerConfig()
    out = {"davis": run(paths, thresholds, config)}
    if args.dough:
        out["dough"] = run([make_dough_clip(seed=0)], thresholds, config, timed=False)
    print(markdown(out["davis"], "DAVIS clips in " + str(args.clips)))
    if "dough" in out:
        print(markdown(out["dough"], "generated dough clip (seed 0)"))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    print(json.dumps({k: {f: v[f] for f in ("clips", "frames", "on_target_frames", "timing", "summary")}
                      for k, v in out.items()}))


if __name__ == "__main__":
    main()
