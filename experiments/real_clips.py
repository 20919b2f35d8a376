"""The DRASiW tracker with default settings on every clip in ../shared/clips, once per filter.

Writes a markdown table and a JSON of SR, precision@20, AUC, TE and fps per clip and their means.
The runs are :func:`_levers.run_configs`'s: each (filter, clip) a record in the harness's result store
(``--cache``, default ``runs/levers``), so a second run resumes, and a clip that fails is recorded with
its error while the others go on.

    python experiments/real_clips.py [--clips ../shared/clips] [--filters default,gregor,otsu]
                                     [--json real_clips.json] [--md real_clips.md] [--cache DIR]
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from _levers import DEFAULT_CLIPS, KEYS, means, run_configs
from jwnn.track import TrackerConfig


def configs_for(filters: list[str]) -> dict[str, TrackerConfig]:
    """``drasiw`` (the default filter) and ``drasiw-<filter>`` for the others."""
    return {("drasiw" if f == "default" else f"drasiw-{f}"): (TrackerConfig() if f == "default" else TrackerConfig(filter=f))
            for f in filters}


def run(clips_dir: Path, filters: list[str], cache: Path | None = None) -> dict:
    results = run_configs(configs_for(filters), clips_dir, cache=cache, dough=False)
    for table in results.values():
        table["mean"] = means(table)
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
    ap.add_argument("--cache", type=Path, default=None, help="the result store (default runs/levers)")
    args = ap.parse_args()
    results = run(args.clips, args.filters.split(","), args.cache)
    flat = {clip: {k: row.get(k) for k in KEYS} for clip, row in results.get("drasiw", {}).items()}
    args.json.write_text(json.dumps({"per_filter": results, **flat}, indent=2, default=float))
    args.md.write_text(markdown(results))
    print(markdown(results))
    print(f"wrote {args.json} and {args.md}")


if __name__ == "__main__":
    main()
