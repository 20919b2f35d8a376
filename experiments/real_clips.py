"""The DRASiW tracker with default settings on every clip in ../shared/clips, once per filter.

Writes a markdown table and a JSON of SR, precision@20, AUC, TE and fps per clip and their means;
a clip that fails is recorded with its error and the others go on.

    python experiments/real_clips.py [--clips ../shared/clips] [--filters default,gregor,otsu]
                                     [--json real_clips.json] [--md real_clips.md]
"""
from __future__ import annotations

import argparse
import json
import traceback
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from jwnn.clips import list_clips, load_clip
from jwnn.track import TrackerConfig, summarize, track

KEYS = ("sr", "precision20", "auc", "te", "fps")
DEFAULT_CLIPS = Path(__file__).resolve().parents[1].parent / "shared" / "clips"


def run(clips_dir: Path, filters: list[str]) -> dict:
    results: dict = {}
    paths = list_clips(clips_dir)
    for filt in filters:
        cfg = TrackerConfig() if filt == "default" else TrackerConfig(filter=filt)
        name = f"drasiw-{filt}" if filt != "default" else "drasiw"
        table = results.setdefault(name, {})
        for path in tqdm(paths, desc=name, unit="clip"):
            try:
                clip = load_clip(path)
                res = track(clip, cfg, progress=False, keep_images=False)
                m = summarize(res, clip)
                table[clip.name] = {k: m[k] for k in KEYS} | {"frames": m["frames"], "ce": m["ce"]}
            except Exception as e:  # keep going: record the failure
                table[path.name] = {"error": f"{type(e).__name__}: {e}", "trace": traceback.format_exc(limit=3)}
        ok = [v for v in table.values() if "error" not in v]
        table["mean"] = {k: float(np.mean([v[k] for v in ok])) for k in KEYS} if ok else {}
    return results


def markdown(results: dict) -> str:
    lines = []
    for name, table in results.items():
        lines += [f"### {name}", "", "| clip | " + " | ".join(KEYS) + " |", "|---" * (len(KEYS) + 1) + "|"]
        for clip, row in table.items():
            if "error" in row:
                lines.append(f"| {clip} | failed: {row['error']} |")
            else:
                lines.append(f"| {clip} | " + " | ".join(f"{row.get(k, float('nan')):.3f}" for k in KEYS) + " |")
        lines.append("")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--filters", default="default,gregor,otsu")
    ap.add_argument("--json", type=Path, default=Path("real_clips.json"))
    ap.add_argument("--md", type=Path, default=Path("real_clips.md"))
    args = ap.parse_args()
    results = run(args.clips, args.filters.split(","))
    flat = {clip: {k: row.get(k) for k in KEYS} for clip, row in results.get("drasiw", {}).items()}
    args.json.write_text(json.dumps({"per_filter": results, **flat}, indent=2, default=float))
    args.md.write_text(markdown(results))
    print(markdown(results))
    print(f"wrote {args.json} and {args.md}")


if __name__ == "__main__":
    main()
