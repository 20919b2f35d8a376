"""How much of a difference between two configs' means is noise? The default (and any variants) run
on every clip with the first box as given and shifted by ``--shift`` px each way (left, right, up,
down): an annotation one pixel off is as good a start, so the spread of the 20-clip means over
those starts is the resolution at which the ablation's and the cross-validation's rows can be
told apart.

    python experiments/noise.py [--clips ../shared/clips] [--shift 1] [--variant subcell=False ...]
                                [--out experiments/results]

Each ``--variant`` is one config (``key=value`` settings of ``jwnn.settings``, comma-separated, as
``--set`` takes them) beside the default. The boxes are scored against the real ground truth
(precision@20, AUC, SR with R = 10). Writes ``noise.md`` (per config: the mean over clips at each
start, the spread of those means, each clip's range) and ``noise.json``; the json is rewritten after
every run, so an interrupted run keeps what it did. A clip that fails is recorded with its error.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _levers import DEFAULT_CLIPS, REPO, code_version, summary
from jwnn import atomic, settings
from jwnn.errors import JwnnError
from jwnn.clips import list_clips, load_clip
from jwnn.track import TrackerConfig, track

KEYS = ("precision20", "auc", "sr")


def starts(shift: float) -> list[tuple[float, float]]:
    """The first-box offsets ``(dx, dy)``: as given, then ``shift`` px left, right, up and down."""
    return [(0.0, 0.0), (-shift, 0.0), (shift, 0.0), (0.0, -shift), (0.0, shift)]


def shifted(clip, dx: float, dy: float):
    """``clip`` with its first box moved by ``(dx, dy)``, kept inside the frame (the truth as it was)."""
    boxes = np.array(clip.boxes, np.float64)
    h, w = clip.frame_shape
    x, y, bw, bh = boxes[0]
    boxes[0, 0] = min(max(x + dx, 0.0), max(w - bw, 0.0))
    boxes[0, 1] = min(max(y + dy, 0.0), max(h - bh, 0.0))
    return dataclasses.replace(clip, boxes=boxes)


def score(res, clip) -> dict:
    """The scores of one start: :data:`KEYS` of the ablation's :func:`_levers.summary`."""
    s = summary(res, clip)
    return {k: s[k] for k in KEYS}


def spread(runs: dict[str, dict[str, dict]]) -> dict:
    """Per config: the mean over clips at each start, their mean / std / range, and per clip the
    range of AUC over the starts (clips that failed at any start are left out of every mean)."""
    starts_ = list(runs)
    clips = sorted(set.intersection(*[{c for c, r in runs[s].items() if "error" not in r} for s in starts_]))
    per_start = {s: {k: float(np.mean([runs[s][c][k] for c in clips])) for k in KEYS} for s in starts_}
    out = {"clips": clips, "per_start": per_start}
    for k in KEYS:
        v = np.array([per_start[s][k] for s in starts_])
        out[k] = {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if len(v) > 1 else 0.0,
                  "min": float(v.min()), "max": float(v.max())}
    out["clip_auc_range"] = {c: float(np.ptp([runs[s][c]["auc"] for s in starts_])) for c in clips}
    return out


def markdown(results: dict, shift: float) -> str:
    lines = ["| config | start (dx, dy) | precision@20 | AUC | SR |", "|---|---|---|---|---|"]
    for name, res in results.items():
        for s, m in res["spread"]["per_start"].items():
            lines.append(f"| {name} | {s} | " + " | ".join(f"{m[k]:.3f}" for k in KEYS) + " |")
    lines += ["", f"Over the {len(starts(shift))} starts (mean ± std [min, max] of the means over the clips):", "",
              "| config | precision@20 | AUC | SR | largest single-clip AUC range |", "|---|---|---|---|---|"]
    for name, res in results.items():
        sp = res["spread"]
        worst = max(sp["clip_auc_range"].items(), key=lambda kv: kv[1])
        lines.append(f"| {name} | " + " | ".join(
            f"{sp[k]['mean']:.3f} ± {sp[k]['std']:.3f} [{sp[k]['min']:.3f}, {sp[k]['max']:.3f}]" for k in KEYS)
            + f" | {worst[1]:.3f} ({worst[0]}) |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--shift", type=float, default=1.0, help="px the first box moves each way")
    ap.add_argument("--variant", action="append", default=[],
                    help="a config beside the default: key=value[,key=value] (repeatable)")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    try:  # a bad setting or clip folder: one line, before any run
        configs = {"default": TrackerConfig()} | {v: settings.config(v.split(","), TrackerConfig())
                                                  for v in args.variant}
        paths = list_clips(args.clips)
    except JwnnError as e:
        raise SystemExit(f"noise.py: {e}") from None
    if not paths:
        raise SystemExit(f"noise.py: no clips in {args.clips}")
    clips = []
    for p in paths:
        c = load_clip(p)
        clips.append(dataclasses.replace(c, name=p.name, frames=c.load_all()))
    offsets = starts(args.shift)
    runs: dict = {n: {f"{dx:+g},{dy:+g}": {} for dx, dy in offsets} for n in configs}
    args.out.mkdir(parents=True, exist_ok=True)
    record = lambda: {"code": code_version(), "shift": args.shift,
                      "configs": {n: c.to_dict() for n, c in configs.items()}, "runs": runs}
    bar = tqdm(total=len(configs) * len(offsets) * len(clips), desc="noise", unit="run", disable=args.quiet)
    for name, cfg in configs.items():
        for dx, dy in offsets:
            key = f"{dx:+g},{dy:+g}"
            for clip in clips:
                try:
                    runs[name][key][clip.name] = score(track(shifted(clip, dx, dy), cfg, progress=False,
                                                             keep_images=False), clip)
                except Exception as e:  # noqa: BLE001 - recorded, the rest go on
                    runs[name][key][clip.name] = {"error": f"{type(e).__name__}: {e}"}
                bar.update()
            atomic.write_text(args.out / "noise.json", json.dumps(record(), indent=1))
    bar.close()
    results = {n: {"spread": spread(runs[n])} for n in configs}
    md = (f"# Noise of the 20-clip means: the first box {args.shift:g} px off\n\ncode {code_version()}, "
          f"{len(clips)} clips from {args.clips.name}/; SR with R = 10; the truth unchanged.\n\n"
          + markdown(results, args.shift) + "\n")
    atomic.write_text(args.out / "noise.md", md)
    spreads = {n: r["spread"] for n, r in results.items()}
    atomic.write_text(args.out / "noise.json", json.dumps(record() | {"spread": spreads}, indent=1))
    failed = {n: {s: {c: r["error"] for c, r in rs.items() if "error" in r} for s, rs in runs[n].items()}
              for n in configs}
    print(md)
    if any(any(v.values()) for v in failed.values()):
        print("failed:", json.dumps(failed, indent=1))


if __name__ == "__main__":
    main()
