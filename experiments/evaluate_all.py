"""Issue 4's closing table: DRASiW (default and best sweep setting), NanoTrack, MIL, KCF, CSRT on every clip.

    python experiments/evaluate_all.py [--clips ../shared/clips] [--out experiments/out/evaluate_all]

Phases (each resumable; the report is rewritten after each):

1. ``drasiw-batch-median``: the default TrackerConfig, all clips in one batched run on one common
   retina grid (the median of the clips' own grids, per-clip cell size).
2. the sweep (``SWEEP``) in one batched run on the same common grid; best setting by mean AUC.
3. ``drasiw``: the default config one clip at a time, each on its own grid (the reference).
5. ``drasiw-best``: the best sweep setting one clip at a time on its own grid.
6. nano (NanoTrack; needs its ONNX models), MIL, KCF, CSRT (KCF / CSRT need OpenCV's contrib build);
   each is skipped with the reason when it cannot run here (``jwnn eval --list``).
4. (last) ``drasiw-batch-exact``: the default config batched with clips grouped by their own grid.

Prints the markdown table (precision@20, AUC, SR, TE, fps; means over clips) and writes
report.{json,md}, plots/ and sweep.{json,md} into ``--out``. fps: this machine's CPU, shared with
other work, so indicative.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

SWEEP = ["n=6,8", "filter=gregor,graycolour,kirsch", "policy=forget,reset"]
PEERS = ("nano", "MIL", "KCF", "CSRT")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", default=str(REPO.parent / "shared" / "clips"))
    ap.add_argument("--out", default=str(REPO / "experiments" / "out" / "evaluate_all"))
    ap.add_argument("--sweep", nargs="+", default=SWEEP)
    ap.add_argument("--skip", default="", help="comma-separated phases to skip (1..6)")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()

    from jwnn import settings
    from jwnn.clips import list_clips
    from jwnn.evaluate import batch, registry, report, runner, sweep
    from jwnn.evaluate.adapters import DrasiwAdapter
    from jwnn.track import TrackerConfig

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    paths = list_clips(args.clips)
    failed: dict = {}
    clips = runner.load_clips(paths, lambda n, e: failed.__setitem__(n, str(e)))
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    progress = not args.quiet
    base = TrackerConfig()
    log = {"clips": [c.name for c in clips], "load_failures": failed, "phases": {}}
    names = []

    def phase(key, name, fn):
        if key in skip:
            return
        t0 = time.perf_counter()
        fn()
        log["phases"][name] = round(time.perf_counter() - t0, 1)
        names.append(name) if name not in names else None
        report.write_report(out, trackers=[n for n in names if not n.startswith("sweep")],
                            title="evaluate_all", per_clip_plots=False)
        print(f"[{time.strftime('%H:%M:%S')}] {name}: {log['phases'][name]} s", file=sys.stderr, flush=True)

    phase("1", "drasiw-batch-median", lambda: batch.evaluate_batch(
        out, clips, base, name="drasiw-batch-median", grid="median", progress=progress))
    grid = settings.parse_grid(args.sweep)
    res = {}

    def do_sweep():
        res.update(sweep.run_sweep(out, clips, base, grid, grid_mode="median", progress=progress,
                                   prefix="sweep-median"))

    phase("2", "sweep", do_sweep)
    phase("3", "drasiw", lambda: runner.run([("drasiw", lambda: DrasiwAdapter(base), base)], clips, out,
                                            progress=progress))
    if res.get("overall"):
        best_cfg = TrackerConfig.from_dict(res["settings"][res["overall"]])
        log["best_setting"] = {"name": res["overall"], "config": best_cfg.to_dict()}
        phase("5", "drasiw-best", lambda: runner.run([("drasiw-best", lambda: DrasiwAdapter(best_cfg), best_cfg)],
                                                     clips, out, progress=progress))
        if "2" not in skip:
            names.append(res["overall"])  # the best setting on the common grid, as swept
    for n in PEERS:
        why = registry.get(n).missing()
        if why:
            print(f"skipping {n}: {why}", file=sys.stderr)
            log.setdefault("skipped", {})[n] = why
            continue
        phase("6", n, lambda n=n: runner.run([n], clips, out, progress=progress))
    phase("4", "drasiw-batch-exact", lambda: batch.evaluate_batch(
        out, clips, base, name="drasiw-batch-exact", grid="exact", progress=progress))
    rep = report.write_report(out, trackers=[n for n in names if n in report.collect(out)], title="evaluate_all")
    (out / "evaluate_all.json").write_text(json.dumps(log, indent=1))
    keys = ("precision20", "auc", "sr", "te", "fps")
    print("| tracker | precision@20 | AUC | SR | TE (px) | fps | clips |")
    print("|---|---|---|---|---|---|---|")
    for t, rows in rep.items():
        o = rows["_overall"]
        cells = [report.format_metric(o[k], k) for k in keys]
        print(f"| {t} | " + " | ".join(cells) + f" | {o['clips']} |")
    if res.get("overall"):
        print(f"\nbest sweep setting (mean AUC on the common grid): {res['overall']}")
    print(json.dumps(log["phases"]))


if __name__ == "__main__":
    main()
