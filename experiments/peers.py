"""Issue 14's measurements: the peers on every clip through the harness, NanoTrack's means against
the figures the issue gives, and whether a clip's boxes depend on what ran before it.

    python experiments/peers.py [--clips ../shared/clips] [--out experiments/out/peers]
                                [--trackers nano,MIL,KCF,CSRT] [--order-check MIL,KCF,CSRT]

1. ``runner.run`` of each tracker over all clips in one process (as ``jwnn eval`` does; resumable),
   then report.{json,md} and the table of precision@20, AUC, SR, fps (means over clips).
2. ``--order-check``: each of these trackers on each clip ALONE, in a fresh spawned process per
   clip, against its boxes from phase 1 (where it ran after the other clips): the largest box
   difference and the clips that differ. Empty to skip.

Trackers that cannot run here are skipped with the reason (``jwnn eval --list``). fps: this
machine's CPU, shared with other work, so indicative.
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

#: NanoTrack's means on ../shared/clips as issue 14 gives them (precision@20, AUC, SR); tolerance.
NANO_EXPECTED = {"precision20": 0.623, "auc": 0.679, "sr": 0.896}
NANO_TOL = 0.01


def track_alone(name: str, clip_path: str) -> list:
    """Boxes of tracker ``name`` on one clip, in this (fresh) process."""
    from jwnn.clips import load_clip
    from jwnn.evaluate import registry, runner

    return runner.track_clip(registry.make(name), load_clip(clip_path)).boxes.tolist()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", default=str(REPO.parent / "shared" / "clips"))
    ap.add_argument("--out", default=str(REPO / "experiments" / "out" / "peers"))
    ap.add_argument("--trackers", default="nano,MIL,KCF,CSRT")
    ap.add_argument("--order-check", default="MIL,KCF,CSRT", help="comma-separated trackers ('' to skip)")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()

    from jwnn.clips import list_clips
    from jwnn.evaluate import registry, report, runner

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = list_clips(args.clips)
    log: dict = {"clips": [p.name for p in paths], "skipped": {}, "seconds": {}}
    ran = []
    for name in [n for n in args.trackers.split(",") if n]:
        why = registry.get(name).missing()
        if why:
            print(f"skipping {name}: {why}", file=sys.stderr)
            log["skipped"][name] = why
            continue
        t0 = time.perf_counter()
        runner.run([name], paths, out, progress=not args.quiet)
        log["seconds"][name] = round(time.perf_counter() - t0, 1)
        ran.append(registry.get(name).name)
    rep = report.write_report(out, trackers=ran, title="peers", per_clip_plots=False)
    keys = ("precision20", "auc", "sr", "fps")
    print("| tracker | precision@20 | AUC | SR | fps | clips | frames |")
    print("|---|---|---|---|---|---|---|")
    for t, rows in rep.items():
        o = rows["_overall"]
        print(f"| {t} | " + " | ".join(report.format_metric(o[k], k) for k in keys) + f" | {o['clips']} | {o['frames']} |")
    if "nano" in rep:
        o = rep["nano"]["_overall"]
        log["nano_vs_expected"] = {k: {"measured": o[k], "expected": v, "ok": abs(o[k] - v) <= NANO_TOL}
                                   for k, v in NANO_EXPECTED.items()}
        print("\nNanoTrack vs issue 14: " + ", ".join(
            f"{k} {o[k]:.3f} (expected {v:.3f})" for k, v in NANO_EXPECTED.items()))

    check = [registry.get(n).name for n in args.order_check.split(",") if n and registry.get(n).name in ran]
    if check:
        ctx = mp.get_context("spawn")
        log["order_check"] = {}
        for name in check:
            with ProcessPoolExecutor(max_workers=1, mp_context=ctx, max_tasks_per_child=1) as pool:
                alone = {p.name: pool.submit(track_alone, name, str(p)) for p in paths}
                diffs = {}
                for clip, fut in alone.items():
                    seq = runner.read_boxes_file(runner.result_paths(out, name, clip)[0])
                    diffs[clip] = float(np.max(np.abs(np.asarray(fut.result()) - seq)))
            differ = [c for c, d in diffs.items() if d > 0]
            log["order_check"][name] = {"max_box_difference": max(diffs.values()), "clips_that_differ": differ}
            print(f"{name}: each clip alone in a fresh process vs after the others: largest box difference "
                  f"{max(diffs.values()):g} px; clips that differ: {differ or 'none'}")
    (out / "peers.json").write_text(json.dumps(log, indent=1, default=float))


if __name__ == "__main__":
    main()
