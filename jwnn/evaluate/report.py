"""Reports over a results folder: report.json, report.md, OTB-style plots, error-over-time plots.

``report.json``: ``{tracker: {clip: {sr, precision20, auc, te, fps, ce, frames}, ...,
"_overall": {the same keys: means over the tracker's completed clips, clips, failed}}}``; a failed
clip is ``{"error": "..."}``. NaN is written as null. On clips with masks the rows also hold the DAVIS
measures ``j_mean, j_recall, j_decay, f_mean, f_recall, f_decay`` and ``mask_source``: ``"tracker"``
(its own object mask) or ``"box"`` (a box-only tracker, scored with its box filled as the mask);
``_overall`` averages them over the clips with masks (``mask_clips``).

Plots (matplotlib, Agg): ``plots/precision.png`` (share of frames with CE <= threshold, 0..50 px,
mean over clips; precision@20 in the legend), ``plots/success.png`` (share of frames with IoU >
threshold, mean over clips; AUC in the legend) and ``plots/error_<clip>.png`` (CE per frame for every
tracker, the SR threshold as a dashed line). No plot is drawn without data (a curve plot needs one
completed clip, an error plot one tracker that completed that clip); plots of an earlier run that
this one does not draw are removed, and every file is written atomically.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from jwnn import metrics
from jwnn import atomic
from jwnn.evaluate.files import jsonable as _clean
from jwnn.evaluate.runner import RESULTS

KEYS = ("sr", "precision20", "auc", "te", "fps")
EXTRA = ("ce", "te_until_failure", "frames")
SEG = metrics.SEG_KEYS  # j_mean, j_recall, j_decay, f_mean, f_recall, f_decay
LABELS = {"sr": "SR", "precision20": "precision@20", "auc": "AUC", "te": "TE (px)", "fps": "fps",
          "ce": "CE (px)", **{k: f"{k[0].upper()} {k[2:]}" for k in SEG}}
SEG_NOTE = ("DAVIS region similarity J and contour accuracy F over frames 1..T-1 of the clips with "
            "masks; mask `box`: a box-only tracker, scored with its box filled as the mask.")


def collect(out) -> dict[str, dict[str, dict]]:
    """Every record under ``out/results``: ``{tracker: {clip: record}}`` (sorted)."""
    root = Path(out) / RESULTS
    table: dict[str, dict[str, dict]] = {}
    if not root.is_dir():
        return table
    for d in sorted(p for p in root.iterdir() if p.is_dir()):
        for js in sorted(d.glob("*.json")):
            try:
                rec = json.loads(js.read_text())
            except (OSError, json.JSONDecodeError):
                continue
            table.setdefault(d.name, {})[js.stem] = rec
    return table


def _nanmean(values):
    v = np.array([np.nan if x is None else x for x in values], dtype=np.float64)
    v = v[np.isfinite(v)]
    return float(v.mean()) if v.size else float("nan")


def summary(records: dict[str, dict[str, dict]]) -> dict:
    """The report.json structure from ``{tracker: {clip: record}}``."""
    out: dict[str, dict] = {}
    for trk, clips in records.items():
        rows: dict[str, dict] = {}
        ok = []
        for clip, rec in sorted(clips.items()):
            if rec is None or rec.get("status") != "ok":
                rows[clip] = {"error": (rec or {}).get("error", "no record")}
                continue
            m = rec["metrics"]
            rows[clip] = {k: m.get(k) for k in KEYS + EXTRA}
            if m.get("mask_source") is not None:
                rows[clip].update({k: m.get(k) for k in SEG}, mask_source=m["mask_source"])
            ok.append(rows[clip])
        overall = {k: _nanmean([r[k] for r in ok]) for k in KEYS + EXTRA if k != "frames"}
        overall.update(clips=len(ok), failed=len(rows) - len(ok), frames=int(sum(r["frames"] or 0 for r in ok)))
        seg = [r for r in ok if "mask_source" in r]
        if seg:
            sources = sorted({r["mask_source"] for r in seg})
            overall.update({k: _nanmean([r[k] for r in seg]) for k in SEG})
            overall.update(mask_clips=len(seg), mask_source=sources[0] if len(sources) == 1 else "+".join(sources))
        rows["_overall"] = overall
        out[trk] = rows
    return out


def format_metric(v, key: str) -> str:
    """A metric ``key``'s value as a report cell: ``-`` when missing or not finite, TE / CE (px) and
    fps with 1 decimal, the rest (SR, precision@20, AUC, J, F) with 3."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-"
    if key == "fps":
        return f"{v:.1f}"
    if key in ("te", "ce"):
        return f"{v:.1f}"
    return f"{v:.3f}"


def markdown(rep: dict, title: str = "Evaluation") -> str:
    """report.md: overall table, one table per metric (clips x trackers), failures."""
    trackers = list(rep)
    clips = sorted({c for t in rep.values() for c in t if c != "_overall"})
    seg = [t for t in trackers if rep[t]["_overall"].get("mask_clips")]
    both = ("j_mean", "f_mean") if seg else ()
    lines = [f"# {title}", "", "## Overall (mean over completed clips)", "",
             "| tracker | " + " | ".join(LABELS[k] for k in KEYS + both) + " | clips | failed |",
             "|---|" + "---|" * (len(KEYS) + len(both) + 2)]
    for t in trackers:
        o = rep[t]["_overall"]
        lines.append(f"| {t} | " + " | ".join(format_metric(o.get(k), k) for k in KEYS + both)
                     + f" | {o['clips']} | {o['failed']} |")
    if seg:
        lines += ["", "## Segmentation (mean over clips with masks)", "", SEG_NOTE, "",
                  "| tracker | mask | " + " | ".join(LABELS[k] for k in SEG) + " | clips |",
                  "|---|---|" + "---|" * (len(SEG) + 1)]
        for t in seg:
            o = rep[t]["_overall"]
            lines.append(f"| {t} | {o['mask_source']} | " + " | ".join(format_metric(o[k], k) for k in SEG)
                         + f" | {o['mask_clips']} |")
    for k in KEYS + both:
        lines += ["", f"## {LABELS[k]}", "", "| clip | " + " | ".join(trackers) + " |",
                  "|---|" + "---|" * len(trackers)]
        for c in clips:
            cells = []
            for t in trackers:
                r = rep[t].get(c)
                cells.append("n/a" if r is None else ("failed" if "error" in r else format_metric(r.get(k), k)))
            lines.append(f"| {c} | " + " | ".join(cells) + " |")
        lines.append("| **mean** | " + " | ".join(format_metric(rep[t]["_overall"].get(k), k) for t in trackers) + " |")
    fails = failures(rep)
    if fails:
        lines += ["", "## Failures", ""] + [f"- {t} / {c}: {e}" for t, c, e in fails]
    return "\n".join(lines) + "\n"


def failures(rep: dict) -> list[tuple[str, str, str]]:
    """``(tracker, clip, error)`` of every failed pair in a report.json structure."""
    return [(t, c, r["error"]) for t in rep for c, r in rep[t].items() if c != "_overall" and "error" in r]


def _per_frame(rec, key):
    v = rec.get("per_frame", {}).get(key)
    if v is None:
        return None
    return np.array([np.nan if x is None else x for x in v], dtype=np.float64)


def curves(records: dict[str, dict[str, dict]]) -> dict[str, dict]:
    """Per tracker: mean precision curve (CE 0..50 px) and success curve (IoU 0..1) over its clips."""
    out = {}
    for trk, clips in records.items():
        pcs, scs = [], []
        for rec in clips.values():
            if rec is None or rec.get("status") != "ok":
                continue
            ce, ov = _per_frame(rec, "ce"), _per_frame(rec, "iou")
            if ce is None or ov is None:
                continue
            valid = np.isfinite(ce) & np.isfinite(ov)
            if not valid.any():
                continue
            pcs.append(metrics.precision_curve(ce, valid)[1])
            scs.append(metrics.success_curve(ov, valid)[1])
        if pcs:
            out[trk] = {"precision": np.mean(pcs, axis=0), "success": np.mean(scs, axis=0), "clips": len(pcs)}
    return out


def _curve_plot(plt, path: Path, x, lines: dict, xlabel: str, ylabel: str, title: str, loc: str) -> Path:
    """One OTB-style curve plot: ``lines = {tracker: (curve, score shown in the legend)}``."""
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    for t, (curve, score) in lines.items():
        ax.plot(x, curve, label=f"{t} [{score:.3f}]")
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title, ylim=(0, 1))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc=loc, framealpha=0.8)
    fig.tight_layout()
    atomic.savefig(fig, path, dpi=110)
    plt.close(fig)
    return path


def plot(records: dict[str, dict[str, dict]], folder, per_clip: bool = True) -> list[Path]:
    """Write the precision, success and per-clip error plots into ``folder``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    cv = curves(records)
    if cv:
        order = sorted(cv, key=lambda t: -float(np.mean(cv[t]["success"])))
        by_p20 = sorted(cv, key=lambda t: -float(cv[t]["precision"][20]))
        written.append(_curve_plot(plt, folder / "precision.png", metrics.PRECISION_THRESHOLDS,
                                   {t: (cv[t]["precision"], cv[t]["precision"][20]) for t in by_p20},
                                   "location error threshold (px)", "precision", "Precision plot", "upper left"))
        written.append(_curve_plot(plt, folder / "success.png", metrics.AUC_THRESHOLDS,
                                   {t: (cv[t]["success"], float(np.mean(cv[t]["success"]))) for t in order},
                                   "overlap threshold (IoU)", "success rate", "Success plot (AUC)", "lower left"))
    if per_clip:
        clips = sorted({c for t in records.values() for c in t})
        for c in clips:
            lines, k = {}, None
            for t, recs in records.items():
                rec = recs.get(c)
                if rec is None or rec.get("status") != "ok":
                    continue
                ce = _per_frame(rec, "ce")
                if ce is not None and np.isfinite(ce).any():
                    lines[t] = ce
                k = rec.get("metrics", {}).get("sr_threshold", k)
            if not lines:
                continue
            fig, ax = plt.subplots(figsize=(6.5, 3.2))
            for t, ce in lines.items():
                ax.plot(np.arange(len(ce)), ce, label=t, lw=1)
            if k is not None:
                ax.axhline(k, ls="--", c="grey", lw=0.8, label="SR threshold")
            ax.set(xlabel="frame", ylabel="centre error (px)", title=c)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7)
            fig.tight_layout()
            written.append(atomic.savefig(fig, folder / f"error_{c}.png", dpi=90))
            plt.close(fig)
    keep = {p.name for p in written}
    for p in folder.glob("*.png"):
        if p.name not in keep and (p.name in ("precision.png", "success.png") or p.name.startswith("error_")):
            p.unlink()
    return written


def write_report(out, *, plots: bool = True, per_clip_plots: bool = True, title: str = "Evaluation",
                 trackers=None, clips=None) -> dict:
    """Gather ``out/results`` into ``out/report.json``, ``out/report.md`` and ``out/plots/``.

    ``trackers`` / ``clips``: only these result folders / clip names (default all: an earlier run
    into ``out`` with other clips would otherwise show in the report). Returns the report.json dict.
    """
    records = collect(out)
    if trackers is not None:
        records = {t: records[t] for t in trackers if t in records}
    if clips is not None:
        names = set(clips)
        records = {t: {c: r for c, r in recs.items() if c in names} for t, recs in records.items()}
    rep = summary(records)
    atomic.write_text(Path(out) / "report.json", json.dumps(_clean(rep), indent=1))
    atomic.write_text(Path(out) / "report.md", markdown(rep, title))
    if plots:
        plot(records, Path(out) / "plots", per_clip=per_clip_plots)
    return rep
