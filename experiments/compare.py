"""The comparison of issues 6 and 15: DRASiW (the default and the papers' tracker) vs the HIOB-style
CNN tracker vs HIOB with a weightless head (``hiob-wnn*``) vs NanoTrack (a small Siamese CNN) vs
OpenCV's MIL / KCF / CSRT, through the harness, on the same frames.

    python experiments/compare.py [--clips ../shared/clips] [--frames 0] [--only clipA,clipB]
                                  [--out experiments/out/compare] [--threads 1] [--results DIR] [--keep]
                                  [--trackers drasiw,drasiw-paper,KCF,MIL,CSRT,nano,hiob-hgc@s=200,
                                              hiob-wnn,hiob-wnn@s=104,hiob-wnn-conv3,hiob-wnn-nano]

A tracker is a registry name (``jwnn eval --list``), ``drasiw-best`` (the best sweep setting of
experiments/evaluate_all.py, read from ``--best-from``), or ``name@key=value[,key=value]``: the
registry tracker with those settings (numbers are parsed), reported as ``name-keyvalue``
(``hiob-hgc@s=200`` -> ``hiob-hgc-s200``). Trackers run one after the other, fast ones first by
the default order, so a partial run has every cheap tracker complete.

``--frames N`` cuts every clip to its first N frames for EVERY tracker; 0 = whole clips. Writes
report.{json,md} and compare.json (the table, the code version, the machine, what was skipped) into
``--out`` (and compare.{json,md} into ``--results``: experiments/results/compare.md); resumable
(finished clips are skipped, settings are checked), so the same command continues an interrupted run.
``--threads N`` (default 1) caps XLA's and OpenCV's threads so a background run leaves the other cores
alone; fps are measured under that cap. ``--keep`` (with ``--results``) keeps the trackers of the
compare.json already in ``--results`` that this run's ``--out`` does not hold, with the code version
each ran: rerun a few trackers into a fresh ``--out`` and the table keeps the others' rows (``runs``
in compare.json says which code gave each; the clips and frames must be the same).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DEFAULT_TRACKERS = ("drasiw,drasiw-paper,KCF,MIL,CSRT,nano,hiob-hgc@s=200,"
                    "hiob-wnn,hiob-wnn@s=104,hiob-wnn-conv3,hiob-wnn-nano")
KEYS = ("precision20", "auc", "sr", "te", "fps")


def single_thread_env(threads: int) -> None:
    """Cap XLA's, BLAS's and OpenMP's threads at ``threads`` (before jax is imported)."""
    if threads == 1:
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "")
                                   + " --xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1").strip()
    for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[k] = str(threads)


def code_version() -> str:
    """:func:`jwnn.timing.code_version` (imported when called: jwnn imports jax, which must come after
    :func:`single_thread_env`)."""
    from jwnn.timing import code_version as version

    return version()


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()}"


def parse_tracker(spec: str) -> tuple[str, str, dict]:
    """``"name@k=v,k2=v2"`` -> (registry name, report name, settings); numbers are parsed."""
    if "@" not in spec:
        return spec, spec, {}
    base, _, rest = spec.partition("@")
    settings = {}
    for kv in rest.split(","):
        k, eq, v = kv.partition("=")
        if not eq or not k:
            raise SystemExit(f"tracker {spec!r}: expected name@key=value[,key=value]; got {kv!r}")
        try:
            settings[k] = json.loads(v)
        except json.JSONDecodeError:
            settings[k] = v
    return base, base + "".join(f"-{k}{v}" for k, v in settings.items()), settings


def best_setting(path: Path):
    """The best sweep TrackerConfig recorded by evaluate_all.py, or None."""
    from jwnn.track import TrackerConfig

    log = path / "evaluate_all.json"
    if not log.is_file():
        return None
    best = json.loads(log.read_text()).get("best_setting")
    return TrackerConfig.from_dict(best["config"]) if best else None


def table(rep: dict) -> list[str]:
    lines = ["| tracker | precision@20 | AUC | SR | TE (px) | fps | clips |", "|---|---|---|---|---|---|---|"]
    from jwnn.evaluate import report

    for t, rows in rep.items():
        o = rows["_overall"]
        lines.append(f"| {t} | " + " | ".join(report.format_metric(o[k], k) for k in KEYS) + f" | {o['clips']} |")
    return lines


def same_frames(rep: dict, a: str, b: str) -> dict | None:
    """``a`` against ``b`` on the clips both completed: the mean AUC / precision@20 / SR / fps of each
    over those clips, ``auc_difference`` (a - b) and ``speedup`` (a's fps / b's); None when they
    share no clip."""
    import numpy as np

    ok = lambda t: {c for c, r in rep[t].items() if not c.startswith("_") and "error" not in r}
    common = sorted(ok(a) & ok(b))
    if not common:
        return None
    mean = lambda t, k: float(np.nanmean([np.nan if rep[t][c][k] is None else rep[t][c][k] for c in common]))
    out = {"clips": common, "frames": int(sum(rep[a][c]["frames"] for c in common))}
    for k in ("auc", "precision20", "sr", "fps"):
        out[k] = {a: mean(a, k), b: mean(b, k)}
    out["auc_difference"] = out["auc"][a] - out["auc"][b]
    out["speedup"] = out["fps"][a] / out["fps"][b] if out["fps"][b] else float("nan")
    return out


def kept(rep: dict, runs: dict, earlier: dict) -> tuple[dict, dict]:
    """``(rep, runs)`` with the trackers of an ``earlier`` compare.json that ``rep`` lacks: their
    per-clip rows and overall means, and the code version and machine each ran on (``runs``; the
    earlier table's machine where its run does not say). What ``rep`` holds wins."""
    rep, runs = dict(rep), dict(runs)
    for t, overall in earlier.get("overall", {}).items():
        if t not in rep:
            rep[t] = {**earlier["per_clip"][t], "_overall": overall}
            runs[t] = {"machine": earlier.get("machine"), **earlier.get("runs", {}).get(t, {})}
    return rep, runs


def markdown(summary: dict, rep: dict) -> str:
    """compare.md: the overall table, the weightless head against HIOB on the same frames, AUC per
    clip, what is missing and how to resume."""
    from jwnn.evaluate import report

    state = ("complete: every tracker on every clip" if summary["complete"] else
             "**PARTIAL**: " + "; ".join(
                 f"{t} lacks " + ("every clip" if len(m) == len(summary["clips"]) else
                                  f"{len(m)} of {len(summary['clips'])} clips ({', '.join(m)})")
                 for t, m in summary["missing_clips"].items()))
    runs = ", ".join(f"{t} {r.get('code_version', '?')}" for t, r in sorted(summary.get("runs", {}).items()))
    machines: dict = {}  # machine -> the trackers that ran on it (kept rows can come from another one)
    for t, r in sorted(summary.get("runs", {}).items()):
        machines.setdefault(r.get("machine") or summary["machine"], []).append(t)
    where = (summary["machine"] if len(machines) <= 1 else
             "; ".join(f"{m} ({', '.join(ts)})" for m, ts in machines.items()))
    lines = [f"# {summary['title']}", "",
             f"Code {summary['code_version']} (the report; the code each tracker ran: {runs or 'not recorded'}), "
             f"{where}, "
             f"{summary['threads']} thread(s) a tracker (XLA, OpenCV, BLAS). {len(summary['clips'])} clips of "
             f"../shared/clips, {summary['frames_per_clip'] or 'every'} frame(s) each. fps = frames / seconds "
             "inside `update` (decoding and `init` excluded; runs of code before 55fb124 also counted the first "
             "updates' compilation, later ones follow jwnn.timing's rule, compilation apart), "
             "measured on a shared 2-core machine, each tracker when it ran (the full run under heavy load, "
             "several processes a core at nice 15; trackers rerun with --keep at their own time): lower "
             "bounds, and noisy between trackers run at different times.", "", state, "",
             "## Overall (means over each tracker's completed clips)", ""]
    order = sorted(rep, key=lambda t: -(rep[t]["_overall"].get("auc") or 0))
    lines += table({t: rep[t] for t in order})
    if summary["same_frames"]:
        lines += ["", "## The weightless head against HIOB's online CNN, on the same frames", "",
                  "| head | against | clips | frames | AUC head | AUC HIOB | difference | fps head | fps HIOB | speed-up |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for key, r in summary["same_frames"].items():
            a, b = key.split(" vs ")
            lines.append(f"| {a} | {b} | {len(r['clips'])} | {r['frames']} | {r['auc'][a]:.3f} | {r['auc'][b]:.3f} | "
                         f"{r['auc_difference']:+.3f} | {r['fps'][a]:.1f} | {r['fps'][b]:.2f} | {r['speedup']:.1f}x |")
    lines += ["", "## AUC per clip", "", "| clip | " + " | ".join(order) + " |", "|---" * (len(order) + 1) + "|"]
    for c in summary["clips"]:
        row = [report.format_metric(rep[t][c].get("auc"), "auc") if c in rep[t] and "error" not in rep[t][c] else "-"
               for t in order]
        lines.append(f"| {c} | " + " | ".join(row) + " |")
    if summary["skipped"]:
        lines += ["", "Not run here: " + "; ".join(f"{t}: {why}" for t, why in summary["skipped"].items())]
    return "\n".join(lines) + "\n"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", default=str(REPO.parent / "shared" / "clips"))
    ap.add_argument("--out", default=str(REPO / "experiments" / "out" / "compare"))
    ap.add_argument("--frames", type=int, default=0, help="first N frames of every clip (0: all)")
    ap.add_argument("--trackers", default=DEFAULT_TRACKERS)
    ap.add_argument("--only", default="", help="comma-separated clip names (default: every clip)")
    ap.add_argument("--best-from", default=str(REPO / "experiments" / "out" / "evaluate_all"))
    ap.add_argument("--threads", type=int, default=1, help="XLA / OpenCV / BLAS threads (0: leave as is)")
    ap.add_argument("--report-only", action="store_true", help="rewrite the reports from the results so far")
    ap.add_argument("--results", default="", help="also write compare.{json,md} here (e.g. experiments/results)")
    ap.add_argument("--keep", action="store_true",
                    help="keep the trackers of --results/compare.json that --out lacks (rerun a few, keep the rest)")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    if args.keep and not args.results:
        raise SystemExit("--keep merges into the compare.json of --results: give --results DIR")
    version = code_version()  # of the code this process imports (before any later edit of the checkout)
    if args.threads:
        single_thread_env(args.threads)

    import cv2

    if args.threads:
        cv2.setNumThreads(args.threads)
    from jwnn.clips import list_clips
    from jwnn.evaluate import registry, report, runner
    from jwnn.evaluate.adapters import DrasiwAdapter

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
    names = [c.name for c in clips]
    earlier = Path(args.results) / "compare.json" if args.results else None
    before = json.loads(earlier.read_text()) if args.keep and earlier.is_file() else None
    if before is not None and (before.get("frames_per_clip") != args.frames
                               or sorted(before.get("clips", [])) != sorted(names)):
        raise SystemExit(f"--keep: {earlier} holds other clips or frames ({len(before.get('clips', []))} clips, "
                         f"frames {before.get('frames_per_clip')}) than this run ({len(names)} clips, frames "
                         f"{args.frames}): its rows would not be comparable")
    best = best_setting(Path(args.best_from))
    entries, skipped = [], {}
    for spec in args.trackers.split(","):
        base, name, settings = parse_tracker(spec)
        if base == "drasiw-best":
            if best is None:
                skipped[name] = f"no sweep result under {args.best_from} (run experiments/evaluate_all.py)"
            else:
                entries.append((name, lambda: DrasiwAdapter(best, name="drasiw-best"), best))
            continue
        why = registry.get(base).missing(settings or None)
        if why:
            skipped[name] = why
            continue
        entries.append((name, lambda b=base, c=settings, n=name: _named(registry.make(b, config=c or None), n),
                        settings or None))
    for name, why in skipped.items():
        print(f"skipping {name}: {why}", file=sys.stderr)
    title = f"compare ({'first ' + str(args.frames) if args.frames else 'all'} frames)"
    runs_file = out / "runs.json"  # the code version each tracker last ran with
    if not args.report_only:
        for entry in entries:  # one tracker at a time so the report can be rewritten as each finishes
            runs = json.loads(runs_file.read_text()) if runs_file.is_file() else {}
            runs[entry[0]] = {"code_version": version, "threads": args.threads, "machine": machine()}
            runs_file.write_text(json.dumps(runs, indent=1))
            runner.run([entry], clips, out, progress=not args.quiet)
            report.write_report(out, title=title, per_clip_plots=False)
    rep = report.write_report(out, title=title, per_clip_plots=False)
    runs = json.loads(runs_file.read_text()) if runs_file.is_file() else {}
    if before is not None:
        rep, runs = kept(rep, runs, before)
    missing = {t: sorted(set(names) - {c for c, r in rows.items() if not c.startswith("_") and "error" not in r})
               for t, rows in rep.items()}
    missing.update({n: names for n, _, _ in entries if n not in rep})
    fps = {t: rows["_overall"]["fps"] for t, rows in rep.items()}
    ratios = {f"{d}/{h}": fps[d] / fps[h] for d in fps if not d.startswith("hiob") for h in fps
              if h.startswith("hiob") and fps[h]}
    wnn = [t for t in rep if t.startswith("hiob-wnn")]
    cnn = [t for t in rep if t.startswith("hiob") and not t.startswith("hiob-wnn")]
    pairs = {f"{a} vs {b}": same_frames(rep, a, b) for a in wnn for b in cnn}
    summary = {"title": title, "code_version": version, "machine": machine(), "threads": args.threads,
               "frames_per_clip": args.frames, "clips": names, "trackers": list(rep),
               "skipped": skipped, "load_failures": failed, "missing_clips": {t: m for t, m in missing.items() if m},
               "complete": not any(missing.values()) and not skipped,
               "overall": {t: rows["_overall"] for t, rows in rep.items()},
               "best_setting": best.to_dict() if best else None, "fps_ratio_over_hiob": ratios,
               "same_frames": {k: v for k, v in pairs.items() if v is not None},
               "runs": runs,
               "per_clip": {t: {c: r for c, r in rows.items() if not c.startswith("_")} for t, rows in rep.items()}}
    from jwnn.evaluate.files import jsonable

    summary = jsonable(summary)  # NaN -> null
    (out / "compare.json").write_text(json.dumps(summary, indent=1, default=float))
    if args.results:
        res = Path(args.results)
        res.mkdir(parents=True, exist_ok=True)
        (res / "compare.json").write_text(json.dumps(summary, indent=1, default=float) + "\n")
        (res / "compare.md").write_text(markdown(summary, rep))
    print("\n".join(table(rep)))
    print(json.dumps({"complete": summary["complete"], "missing_clips": summary["missing_clips"]}))


def _named(tracker, name: str):
    """Report ``tracker`` under ``name`` (a tracker with settings given on the command line)."""
    try:
        tracker.name = name
    except AttributeError:
        pass
    return tracker


if __name__ == "__main__":
    main()
