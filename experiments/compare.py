"""Issue 6's comparison: DRASiW (default and the best sweep setting) vs the HIOB-style CNN tracker
(HGC and LCC) vs NanoTrack (a small Siamese CNN) vs OpenCV's MIL / KCF / CSRT, through the harness, on
the same frames.

    python experiments/compare.py [--clips ../shared/clips] [--frames 30] [--only clipA,clipB]
                                  [--out experiments/out/compare]
                                  [--trackers drasiw,drasiw-best,hiob-hgc,hiob-lcc,nano,MIL,KCF,CSRT]

``--frames N`` cuts every clip to its first N frames for EVERY tracker (the HIOB-style tracker runs
at about 1 frame/s at s = 368 on a 2-core CPU, so all 2056 frames would take hours); 0 = whole clips.
The best DRASiW setting is read from experiments/evaluate_all.py's sweep (``--best-from``) when it
exists. Writes report.{json,md} and plots into ``--out`` (resumable: finished clips are skipped),
prints the table of precision@20, AUC, SR, TE, fps and the DRASiW / HIOB frames-per-second ratio.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DEFAULT_TRACKERS = "drasiw,drasiw-best,hiob-hgc,hiob-lcc,nano,MIL,KCF,CSRT"


def best_setting(path: Path):
    """The best sweep TrackerConfig recorded by evaluate_all.py, or None."""
    from jwnn.track import TrackerConfig

    log = path / "evaluate_all.json"
    if not log.is_file():
        return None
    best = json.loads(log.read_text()).get("best_setting")
    return TrackerConfig.from_dict(best["config"]) if best else None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", default=str(REPO.parent / "shared" / "clips"))
    ap.add_argument("--out", default=str(REPO / "experiments" / "out" / "compare"))
    ap.add_argument("--frames", type=int, default=30, help="first N frames of every clip (0: all)")
    ap.add_argument("--trackers", default=DEFAULT_TRACKERS)
    ap.add_argument("--only", default="", help="comma-separated clip names (default: every clip)")
    ap.add_argument("--best-from", default=str(REPO / "experiments" / "out" / "evaluate_all"))
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()

    from jwnn.clips import list_clips
    from jwnn.evaluate import registry, report, runner
    from jwnn.evaluate.adapters import DrasiwAdapter
    from jwnn.track import TrackerConfig

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    failed: dict = {}
    paths = list_clips(args.clips)
    if args.only:
        wanted = set(args.only.split(","))
        paths = [p for p in paths if p.name in wanted]
    clips = runner.load_clips(paths, lambda n, e: failed.__setitem__(n, str(e)))
    if args.frames:
        clips = [c.subclip(0, min(args.frames, len(c)), name=c.name) for c in clips]
    best = best_setting(Path(args.best_from))
    entries, skipped = [], {}
    for name in args.trackers.split(","):
        if name == "drasiw-best":
            if best is None:
                skipped[name] = f"no sweep result under {args.best_from} (run experiments/evaluate_all.py)"
            else:
                entries.append((name, lambda: DrasiwAdapter(best, name="drasiw-best")))
            continue
        if name == "drasiw":
            entries.append((name, lambda: DrasiwAdapter(TrackerConfig(), name="drasiw")))
            continue
        why = registry.get(name).missing()
        if why:
            skipped[name] = why
            continue
        entries.append((registry.get(name).name, lambda n=name: registry.make(n)))
    for name, why in skipped.items():
        print(f"skipping {name}: {why}", file=sys.stderr)
    for entry in entries:  # one tracker at a time so the report can be rewritten as each finishes
        runner.run([entry], clips, out, progress=not args.quiet)
        report.write_report(out, title=f"compare (first {args.frames or 'all'} frames)", per_clip_plots=False)
    rep = report.write_report(out, title=f"compare (first {args.frames or 'all'} frames)")
    keys = ("precision20", "auc", "sr", "te", "fps")
    lines = ["| tracker | precision@20 | AUC | SR | TE (px) | fps | clips |", "|---|---|---|---|---|---|---|"]
    for t, rows in rep.items():
        o = rows["_overall"]
        lines.append(f"| {t} | " + " | ".join(report.format_metric(o[k], k) for k in keys) + f" | {o['clips']} |")
    fps = {t: rows["_overall"]["fps"] for t, rows in rep.items()}
    ratios = {f"{d}/{h}": fps[d] / fps[h] for d in fps if d.startswith("drasiw") for h in fps
              if h.startswith("hiob") and fps[h]}
    summary = {"frames_per_clip": args.frames, "skipped": skipped, "load_failures": failed,
               "best_setting": best.to_dict() if best else None, "fps_ratio_drasiw_over_hiob": ratios}
    (out / "compare.json").write_text(json.dumps(summary, indent=1, default=float))
    print("\n".join(lines))
    print(json.dumps(summary["fps_ratio_drasiw_over_hiob"]))


if __name__ == "__main__":
    main()
