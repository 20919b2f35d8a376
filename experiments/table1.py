"""Table I and Fig. 8 of the pizza paper (Staffa et al.), measured: every binarisation filter on every
clip of ../shared/clips and on every phase of the built-in dough clip.

Columns as in Table I: ``# frames`` (valid frames), then per filter ``TE`` (mean +- std, px, MI centre
of mass vs truth centre), ``TE <= k`` (TE until the first failure, mean +- std) and ``SR`` (%), with
the library's definitions (:mod:`jwnn.metrics`: a failure is CE > k = (w0 + h0) / 4 + R). Each phase
of the dough clip is tracked as its own clip from its first true box, like the paper's five
sub-task videos. Every filter runs in the papers' tracker (``TrackerConfig.paper(filter=f)``).

Outputs under ``--out`` (default ``runs/table1``):

- ``results/<filter>/<clip>.txt`` and ``.json``: the evaluation harness's result store
  (:mod:`jwnn.evaluate.runner`): the boxes and one record per finished (clip, filter) run, written
  atomically as soon as it ends (metrics, per-frame TE and CE, the timing of :mod:`jwnn.timing`, the
  settings and their hash, the SR radius, the code version; or the error). A rerun resumes with the
  harness's rule: it skips the runs complete with the same settings (``--retry-failed`` reruns the
  failed ones), so a failure part-way keeps everything that finished.
- ``table1.md`` / ``table1.json``: the tables (dough phases, real clips), the means and the winner
  of each row (highest SR, then lowest TE until failure); on the clips with masks (DAVIS, the dough
  phases) also the DAVIS mask J mean (and F mean) per filter: the step's own object mask
  (``StepOutput.mask``, upsampled by :func:`jwnn.track.mask.result_masks`) against the clip's masks,
  frames 1..T-1 (:func:`jwnn.metrics.summarize_masks`). A result file of a clip with masks that has
  no J yet (written before the masks were scored) is rerun.
- ``fig8_<clip>.png``: TE over time, one line per filter (``jwnn.viz.plot_errors``), and
  ``fig8_dough_phases.png`` with the five phases one after the other, as the paper's Fig. 8.

Runs go to a pool of ``--workers`` processes (default 2, one per core), each with single-threaded
XLA, BLAS and OpenCV so that they do not fight over the cores. GrabCut runs on the host and is slow
(~30-50 ms per frame); ``--skip-grabcut`` leaves it out.

    python experiments/table1.py [--clips ../shared/clips] [--out runs/table1] [--workers 2]
                                 [--filters gregor,grabcut,otsu,kalman,kirsch,graycolour]
                                 [--only-clips a,b] (e.g. davis_blackswan,davis_car-shadow) [--no-real] [--no-dough] [--skip-grabcut]
                                 [--retry-failed] [--report-only]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CLIPS = ROOT.parent / "shared" / "clips"
# the paper's order first (Threshold = otsu), then the filters of the other papers
FILTERS = ("gregor", "grabcut", "otsu", "kalman", "kirsch", "graycolour")
LABELS = {"gregor": "Gregor", "grabcut": "Grabcut", "otsu": "Threshold", "kalman": "Kalman",
          "kirsch": "Kirsch", "graycolour": "Gray-code"}
DOUGH = "dough"  # task kind of the built-in clip's phases
SINGLE_THREAD_ENV = {
    "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1",
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "JAX_PLATFORMS": "cpu",
}


# ----------------------------------------------------------------------------------------- tasks
def safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


def dough_clip(seed: int, phase: str | None = None):
    from jwnn.clips import make_dough_clip

    clip = make_dough_clip(seed=seed)
    return clip if phase is None else clip.phase(phase)


def dough_tasks(seed: int) -> list[dict]:
    clip = dough_clip(seed)
    return [{"kind": DOUGH, "seed": seed, "phase": n, "name": f"{DOUGH}:{n}", "start": a, "stop": b}
            for n, a, b in clip.phases]


def real_tasks(clips_dir: Path, only: list[str] | None) -> list[dict]:
    from jwnn.clips import list_clips

    paths = list_clips(clips_dir)
    if only:
        paths = [p for p in paths if p.name in only]
    return [{"kind": "folder", "path": str(p), "name": p.name} for p in paths]


def load_task_clip(task: dict):
    from jwnn.clips import load_clip

    if task["kind"] == DOUGH:
        return dough_clip(task["seed"], task["phase"])
    return load_clip(task["path"])


def config_for(filt: str):
    from jwnn.track import TrackerConfig

    return TrackerConfig.paper(filter=filt)


def run_hash(filt: str) -> str:
    """The harness's settings hash of one filter's runs (:func:`jwnn.evaluate.runner.settings_hash`)."""
    from jwnn.evaluate.runner import settings_hash

    cfg = config_for(filt)
    return settings_hash(f"table1-{filt}", cfg, cfg.seed)


def read_result(out: Path, task: dict, filt: str) -> dict | None:
    """The harness record of (clip, filter): ``results/<filter>/<clip>.json`` (None when absent)."""
    from jwnn.evaluate.runner import read_record

    return read_record(out, filt, safe_name(task["name"]))


def _mean_std(x: np.ndarray) -> tuple[float, float]:
    x = np.asarray(x, np.float64)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return float("nan"), float("nan")
    return float(x.mean()), float(x.std())


def measure(result, clip) -> dict:
    """Table I's numbers for one track: valid frames, TE +- std, TE until failure +- std, SR, and more."""
    from jwnn import metrics
    from jwnn.track import summarize

    cfg = result.config
    valid = np.asarray(clip.valid, bool)
    m = summarize(result, clip)
    te = metrics.point_error(result.outputs.mi_centre, clip.boxes)  # [T]
    ce = metrics.centre_error(result.boxes, clip.boxes)  # [T]
    k = metrics.sr_threshold(clip.first_box, cfg.radius)
    counted = metrics.counted_by_sr(ce, valid, k)  # the frames SR counts (the library's one definition)
    te_mean, te_std = _mean_std(te[valid])
    uf_mean, uf_std = _mean_std(te[counted])
    out = {
        "frames": int(valid.sum()),
        "te": te_mean, "te_std": te_std,
        "te_until_failure": uf_mean, "te_until_failure_std": uf_std,
        "sr": m["sr"], "k": k,
        "ce": m["ce"], "te_robust": m["te_robust"], "precision20": m["precision20"], "auc": m["auc"],
        "fps": result.fps, "end_to_end_fps": result.end_to_end_fps, "compile_seconds": result.compile_seconds,
        "retina": list(result.retina),
    }
    assert np.isclose(uf_mean, m["te_until_failure"], equal_nan=True), (uf_mean, m["te_until_failure"])
    series = {"te": np.where(valid, te, np.nan).tolist(), "ce": np.where(valid, ce, np.nan).tolist()}
    if clip.masks is not None and len(clip) > 1:  # the step's mask is kept even with keep_images=False
        from jwnn.track.mask import result_masks

        seg = metrics.summarize_masks(result_masks(result, clip), clip.masks, per_frame=True)
        out.update({k: seg[k] for k in metrics.SEG_KEYS})
        series["j"] = seg["j"].tolist()
    return out, series


def run_task(task: dict, filt: str, out: str) -> dict:
    """Track one clip with one filter and write its result into the harness's store (in a worker
    process): ``results/<filter>/<clip>.txt`` and ``.json`` (:func:`jwnn.evaluate.runner.write_result`,
    with the settings hash, the timing of :mod:`jwnn.timing`, the SR radius and the code version)."""
    from jwnn.evaluate import runner
    from jwnn.track import track

    name = safe_name(task["name"])
    h = run_hash(filt)
    t0 = time.time()
    try:
        clip = load_task_clip(task)
        clip.name = name
        cfg = config_for(filt)
        res = track(clip, cfg, progress=False, keep_images=False)
        metrics_, series = measure(res, clip)
        rec = {"mode": "table1", "filter": filt, "task": task, "metrics": metrics_, "series": series,
               "timing": res.timing.record(), "settings": cfg.to_dict(), "settings_hash": h,
               "wall_seconds": time.time() - t0}
        runner.write_result(Path(out), filt, clip, res.boxes, rec)
        error = None
    except Exception as e:  # record the failure, keep going
        runner.write_failure(Path(out), filt, name, e, h)
        error = f"{type(e).__name__}: {e}"
    return {"clip": task["name"], "filter": filt, "error": error, "seconds": time.time() - t0}


def _worker_init():
    import cv2

    cv2.setNumThreads(1)


def has_masks(task: dict) -> bool:
    """Whether the task's clip has object masks (the dough phases always; a folder with masks/)."""
    return task["kind"] == DOUGH or (Path(task["path"]) / "masks").is_dir()


def _done(out: Path, task: dict, filt: str, retry_failed: bool) -> bool:
    """Resume: a run is done when its record is complete with this filter's settings (the harness's
    rule, :func:`jwnn.evaluate.runner.is_complete`), or failed and not ``retry_failed``; a record of
    a clip with masks that has no J yet is rerun."""
    from jwnn.evaluate.runner import is_complete

    rec = read_result(out, task, filt)
    if rec is None:
        return False
    if rec.get("status") == "failed":
        return not retry_failed and rec.get("settings_hash") == run_hash(filt)
    if "j_mean" not in rec.get("metrics", {}) and has_masks(task):
        return False  # written before the masks were scored: rerun for its J
    return is_complete(out, filt, safe_name(task["name"]), None, run_hash(filt))


def _cost(task: dict, filt: str) -> float:
    """A rough running-time guess so the longest runs start first (better use of the pool)."""
    n = task["stop"] - task["start"] if task["kind"] == DOUGH else len(os.listdir(Path(task["path"]) / "img"))
    per_frame = {"grabcut": 40.0, "graycolour": 12.0}.get(filt, 6.0)
    return n * per_frame


def run_all(tasks: list[dict], filters: list[str], out: Path, workers: int, retry_failed: bool) -> list[dict]:
    from tqdm.auto import tqdm

    todo = [(t, f) for t in tasks for f in filters if not _done(out, t, f, retry_failed)]
    todo.sort(key=lambda tf: -_cost(*tf))
    skipped = len(tasks) * len(filters) - len(todo)
    if skipped:
        print(f"resuming: {skipped} runs already have results in {out / 'results'}")
    log = []
    if not todo:
        return log
    for k, v in SINGLE_THREAD_ENV.items():  # inherited by the spawned workers
        os.environ[k] = v
    import multiprocessing as mp

    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"), initializer=_worker_init) as pool:
        futs = {pool.submit(run_task, t, f, str(out)): (t["name"], f) for t, f in todo}
        bar = tqdm(total=len(futs), desc="table1", unit="run")
        for fut in as_completed(futs):
            name, f = futs[fut]
            try:
                r = fut.result()
            except Exception as e:  # the worker died: note it, the file is missing so a rerun retries
                r = {"clip": name, "filter": f, "error": f"worker: {type(e).__name__}: {e}"}
            log.append(r)
            bar.set_postfix_str(f"{name} {f}" + (" FAILED" if r.get("error") else ""))
            bar.update(1)
        bar.close()
    return log


# ----------------------------------------------------------------------------------------- report
def load_results(out: Path, tasks: list[dict], filters: list[str]) -> dict:
    res = {}
    for t in tasks:
        for f in filters:
            rec = read_result(out, t, f)
            if rec is not None:
                res[(t["name"], f)] = rec
    return res


def _pm(mean, std) -> str:
    if mean is None or not np.isfinite(mean):
        return "-"
    return f"{mean:.0f} ± {std:.0f}"


def winner(row: dict, filters: list[str]) -> str | None:
    """Highest SR, then lowest TE until failure, then lowest TE."""
    ok = [(f, row[f]) for f in filters if f in row and "error" not in row[f]]
    if not ok:
        return None
    key = lambda fm: (-fm[1]["sr"], np.nan_to_num(fm[1]["te_until_failure"], nan=1e9), np.nan_to_num(fm[1]["te"], nan=1e9))
    return min(ok, key=key)[0]


def build_rows(tasks: list[dict], filters: list[str], results: dict) -> dict:
    rows = {}
    for t in tasks:
        row = {"frames": None}
        for f in filters:
            rec = results.get((t["name"], f))
            if rec is None:
                continue
            if "error" in rec:
                row[f] = {"error": rec["error"]}
            else:
                row[f] = {k: rec["metrics"][k] for k in ("te", "te_std", "te_until_failure", "te_until_failure_std",
                                                          "sr", "ce", "te_robust", "fps", "frames")}
                row["frames"] = rec["metrics"]["frames"]
                for k in ("j_mean", "f_mean"):
                    if k in rec["metrics"]:
                        row[f][k] = rec["metrics"][k]
        row["winner"] = winner(row, filters)
        rows[t["name"]] = row
    return rows


def mean_row(rows: dict, filters: list[str]) -> dict:
    """Per filter: frame-weighted TE, unweighted mean SR over the rows where that filter finished."""
    out = {"frames": int(sum(r["frames"] or 0 for r in rows.values()))}
    for f in filters:
        ok = [r[f] for r in rows.values() if f in r and "error" not in r[f]]
        if not ok:
            continue
        w = np.array([m["frames"] for m in ok], np.float64)
        te = np.array([m["te"] for m in ok])
        uf = np.array([m["te_until_failure"] for m in ok])
        good = np.isfinite(uf)
        out[f] = {"te": float(np.average(te, weights=w)), "te_std": float(np.std(te)),
                  "te_until_failure": float(np.average(uf[good], weights=w[good])) if good.any() else float("nan"),
                  "te_until_failure_std": float(np.std(uf[good])) if good.any() else float("nan"),
                  "sr": float(np.mean([m["sr"] for m in ok])), "rows": len(ok)}
        js = [m["j_mean"] for m in ok if "j_mean" in m]
        if js:  # plain mean over the rows with masks (DAVIS's way: mean of the per-clip means)
            out[f]["j_mean"] = float(np.mean(js))
            out[f]["f_mean"] = float(np.mean([m["f_mean"] for m in ok if "f_mean" in m]))
            out[f]["j_rows"] = len(js)
    out["winner"] = winner(out, filters)
    out["wins"] = {f: sum(1 for r in rows.values() if r.get("winner") == f) for f in filters}
    return out


def markdown_table(title: str, rows: dict, filters: list[str]) -> str:
    head = "| sub-task / clip | # frames | " + " | ".join(
        f"{LABELS.get(f, f)} TE (px) | {LABELS.get(f, f)} TE ≤ k (px) | {LABELS.get(f, f)} SR (%)" for f in filters
    ) + " | best |"
    sep = "|---|---:|" + "---:|---:|---:|" * len(filters) + "---|"
    lines = [f"### {title}", "", head, sep]
    for name, row in rows.items():
        cells = [name.replace(f"{DOUGH}:", ""), str(row.get("frames") or "-")]
        for f in filters:
            m = row.get(f)
            if m is None:
                cells += ["", "", ""]
            elif "error" in m:
                cells += ["failed", "", ""]
            else:
                cells += [_pm(m["te"], m["te_std"]), _pm(m["te_until_failure"], m["te_until_failure_std"]),
                          f"{100 * m['sr']:.0f}"]
        cells.append(LABELS.get(row.get("winner"), "-") if row.get("winner") else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def j_table(title: str, rows: dict, filters: list[str]) -> str | None:
    """Mask J mean (F mean) per filter, one row per clip with masks (None when no row has J)."""
    have = {n: r for n, r in rows.items() if any("j_mean" in (r.get(f) or {}) for f in filters)}
    if not have:
        return None
    lines = [f"### {title}", "", "| clip | " + " | ".join(f"{LABELS.get(f, f)} J (F)" for f in filters) + " | best J |",
             "|---|" + "---:|" * len(filters) + "---|"]
    for name, row in have.items():
        cells = [name.replace(f"{DOUGH}:", "")]
        js = {}
        for f in filters:
            m = row.get(f) or {}
            if "j_mean" in m:
                js[f] = m["j_mean"]
                cells.append(f"{m['j_mean']:.3f} ({m['f_mean']:.3f})")
            else:
                cells.append("failed" if "error" in m else "-")
        cells.append(LABELS.get(max(js, key=js.get), "-") if js else "-")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def report(out: Path, tasks: list[dict], filters: list[str], log: list[dict]) -> str:
    from jwnn import timing

    results = load_results(out, tasks, filters)
    groups = {"dough": [t for t in tasks if t["kind"] == DOUGH], "real": [t for t in tasks if t["kind"] != DOUGH]}
    titles = {"dough": "Built-in dough clip, one row per phase (the paper's sub-tasks)",
              "real": "Real clips (../shared/clips)"}
    doc = {"filters": list(filters), "labels": {f: LABELS.get(f, f) for f in filters}, "code": timing.code_version(),
           "tables": {}}
    md = ["# Table I, measured", "",
          "TE: mean ± std of the distance (px) between the mental image's centre of mass and the true centre over the "
          "valid frames; TE ≤ k: the same until the first failure (CE > k = (w0 + h0)/4 + R); SR: share of the valid "
          "frames before the first failure. Default tracker settings per filter. best: highest SR, then lowest TE ≤ k. "
          "mean row: frame-weighted TE (± the std of the rows' means), plain mean of SR over the rows.", ""]
    for g, ts in groups.items():
        if not ts:
            continue
        rows = build_rows(ts, filters, results)
        mean = mean_row(rows, filters)
        doc["tables"][g] = {"rows": rows, "mean": mean}
        md.append(markdown_table(titles[g], {**rows, "mean": mean}, filters))
        md.append("")
        md.append("wins: " + ", ".join(f"{LABELS.get(f, f)} {n}" for f, n in mean["wins"].items()))
        md.append("")
        jt = j_table(f"{titles[g]}: mask J mean (F mean), DAVIS measures over frames 1..T-1 of the step's mask",
                     {**rows, "mean": mean}, filters)
        if jt:
            md += [jt, ""]
    failed = [(k, v["error"]) for k, v in results.items() if "error" in v]
    if failed:
        md += ["## Failed runs", ""] + [f"- {c} / {f}: {e}" for (c, f), e in failed] + [""]
    missing = [(t["name"], f) for t in tasks for f in filters if (t["name"], f) not in results]
    if missing:
        md += [f"{len(missing)} runs have no result yet (rerun to resume)", ""]
    doc["failed"] = [{"clip": c, "filter": f, "error": e} for (c, f), e in failed]
    doc["missing"] = [{"clip": c, "filter": f} for c, f in missing]
    text = "\n".join(md)
    (out / "table1.md").write_text(text)
    (out / "table1.json").write_text(json.dumps(doc, indent=1, default=float))
    plots(out, tasks, filters, results)
    return text


def plots(out: Path, tasks: list[dict], filters: list[str], results: dict) -> list[Path]:
    """Fig. 8: TE over time, one line per filter, per clip; and the dough phases one after the other."""
    from jwnn import viz

    paths = []
    for t in tasks:
        series = {LABELS.get(f, f): np.array(results[(t["name"], f)]["series"]["te"])
                  for f in filters if (t["name"], f) in results and "error" not in results[(t["name"], f)]}
        if not series:
            continue
        k = next(results[(t["name"], f)]["metrics"]["k"] for f in filters
                 if (t["name"], f) in results and "error" not in results[(t["name"], f)])
        paths.append(viz.plot_errors(out / f"fig8_{safe_name(t['name'])}.png", series, title=f"TE on {t['name']}",
                                     threshold=k, ylabel="TE (px)"))
    dough = [t for t in tasks if t["kind"] == DOUGH]
    if dough:
        T = max(t["stop"] for t in dough)
        series = {}
        for f in filters:
            te = np.full(T, np.nan)
            have = False
            for t in dough:
                rec = results.get((t["name"], f))
                if rec is not None and "error" not in rec:
                    te[t["start"]:t["stop"]] = rec["series"]["te"]
                    have = True
            if have:
                series[LABELS.get(f, f)] = te
        if series:
            phases = [(t["phase"], t["start"], t["stop"]) for t in dough]
            paths.append(viz.plot_errors(out / "fig8_dough_phases.png", series, phases,
                                         title="TE per phase of the dough clip (each phase tracked on its own; "
                                               "k differs per phase)", ylabel="TE (px)"))
    return paths


# ----------------------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS, help="folder of real clips")
    ap.add_argument("--out", type=Path, default=Path("runs/table1"))
    ap.add_argument("--workers", type=int, default=2, help="worker processes (default 2, one per core)")
    ap.add_argument("--filters", default=",".join(FILTERS))
    ap.add_argument("--skip-grabcut", action="store_true", help="leave out GrabCut (host-side, ~30-50 ms/frame)")
    ap.add_argument("--only-clips", default="", help="comma-separated real clip names (default: all)")
    ap.add_argument("--no-real", action="store_true", help="only the dough clip's phases")
    ap.add_argument("--no-dough", action="store_true", help="only the real clips")
    ap.add_argument("--seed", type=int, default=0, help="seed of the dough clip")
    ap.add_argument("--retry-failed", action="store_true", help="rerun the runs whose result file holds an error")
    ap.add_argument("--report-only", action="store_true", help="write the tables and plots from the result files")
    args = ap.parse_args(argv)
    filters = [f for f in args.filters.split(",") if f]
    from jwnn.encode import ALIASES, FILTERS as KNOWN

    bad = [f for f in filters if ALIASES.get(f, f) not in KNOWN]
    if bad:
        ap.error(f"unknown filters {bad}; known: {', '.join(KNOWN)}")
    if args.skip_grabcut:
        filters = [f for f in filters if f != "grabcut"]
    if args.workers < 1:
        ap.error("--workers must be >= 1")
    tasks = [] if args.no_dough else dough_tasks(args.seed)
    if not args.no_real:
        if args.clips.is_dir():
            tasks += real_tasks(args.clips, [c for c in args.only_clips.split(",") if c] or None)
        else:
            print(f"no real clips at {args.clips}; only the dough clip", file=sys.stderr)
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    log = [] if args.report_only else run_all(tasks, filters, args.out, args.workers, args.retry_failed)
    text = report(args.out, tasks, filters, log)
    print(text)
    bad_runs = [r for r in log if r.get("error")]
    print(f"\n{len(log)} runs in {time.time() - t0:.0f} s ({len(bad_runs)} failed); "
          f"wrote {args.out / 'table1.md'}, {args.out / 'table1.json'} and fig8_*.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
