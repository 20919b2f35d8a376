"""Why does the default lose a clip? Track every shared clip, find the frame where the track is lost
for good, and name the cause from what the tracker saw there (issue 34: diagnose before tuning).

    python experiments/diagnose.py [--clips ../shared/clips] [--set name=value ...] [--out experiments/results]

Writes ``diagnosis.md`` / ``diagnosis.json``. The failure frame ``f`` is the first frame from which
the IoU with the truth stays below 0.1 on at least 3 of the next 5 frames. Its cause, by the first
rule that holds (every quantity is in the JSON):

- ``frozen``: the memory learned on fewer than a fifth of frames 1..f-1: the loss test (or the
  learning threshold) stopped it, so it never saw the target change.
- ``reach``: on one of frames f-2..f the true centre lies outside the search window centred on the
  previous box (radius x stride x cell size per axis) while that box was still on the target (IoU
  at least 0.3): the target moved farther than the search.
- ``scale``: at f the box still overlaps the target's centre (or the reverse) but its area is
  below 0.4x or above 2.5x the truth's: the size ran away.
- ``drift``: the IoU over frames f-10..f-1 averages below 0.35 and no frame there moved the box by
  more than half the target's long side: the box slid off over many frames (the memory drifts).
- ``distractor``: the window on the truth scores below 0.9 of the way from the map's lowest score to
  its best while the chosen one scores at least the loss threshold against the running reference:
  something else looks more like the memory than the target does.
- ``separation``: the rest (the window on the truth answers about as well as the chosen one, or
  everything answers weakly): the code does not tell the target from its surroundings.

Besides: how often the truth leaves the search area (from the tracker's previous box, frames
before the failure; and from the truth alone, the frame-to-frame motion against the radius at the
truth's own cell size), and the loss test (confidence below ``lost_threshold``) against the frames
whose IoU is below 0.1: precision and recall.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from tqdm.auto import tqdm

from folds import FOLDS, is_davis
from jwnn import metrics
from jwnn.clips import list_clips, load_clip
from jwnn import settings
from jwnn.errors import SettingsError
from jwnn.timing import code_version
from jwnn.track import TrackerConfig, track

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIPS = REPO.parent / "shared" / "clips"
CAUSES = ("frozen", "reach", "scale", "drift", "distractor", "separation")


def failure_frame(iou: np.ndarray, valid: np.ndarray, low: float = 0.1) -> int | None:
    """The first frame from which the IoU is below ``low`` on at least 3 of the next 5 (valid) frames."""
    bad = (iou < low) & valid
    for t in range(1, len(iou)):
        if bad[t] and bad[t:t + 5].sum() >= min(3, len(iou) - t):
            return t
    return None


def _window_index(gt_c, prev_c, cell, stride, radius):
    """The (row, column) of the response map whose window sits on the true centre, or None outside it."""
    d = (gt_c - prev_c) / (cell * stride)  # (x, y) in window steps
    ix, iy = np.rint(d).astype(int) + radius
    return (iy, ix) if 0 <= ix <= 2 * radius and 0 <= iy <= 2 * radius else None


def diagnose(res, clip, cfg: TrackerConfig) -> dict:
    """The failure frame, its cause and the figures behind it, for one tracked clip."""
    out = res.outputs
    boxes, gt, valid = np.asarray(out.box, float), np.asarray(clip.boxes, float), np.asarray(clip.valid, bool)
    iou = np.nan_to_num(metrics.iou(boxes, gt))
    T, (rh, rw) = len(boxes), res.retina
    radius, stride = cfg.search.radius, cfg.search.stride
    pc, gc = boxes[:, :2] + boxes[:, 2:] / 2, gt[:, :2] + gt[:, 2:] / 2
    cell = boxes[:, 2:] / np.array([rw, rh])  # (x, y) px a retina cell, from each frame's box
    reach = radius * stride * cell  # [T, 2] the search's half-width around each box
    outside = np.zeros(T, bool)
    outside[1:] = np.any(np.abs(gc[1:] - pc[:-1]) > reach[:-1], axis=1) & valid[1:] & valid[:-1]
    gt_reach = radius * stride * gt[:, 2:] / np.array([rw, rh])
    gt_outside = np.any(np.abs(gc[1:] - gc[:-1]) > gt_reach[:-1], axis=1) & valid[1:] & valid[:-1]
    conf = np.asarray(out.confidence, float)
    lost_at = cfg.recovery.lost_threshold if cfg.recovery is not None else 0.3
    lost, bad = (conf < lost_at) & valid, (iou < 0.1) & valid
    lost[0] = bad[0] = False
    learned = np.asarray(out.learned, bool)
    f = failure_frame(iou, valid)
    rec = {"frames": T, "auc": float(metrics.auc(iou, valid)), "failure": f, "cause": None,
           "outside_search": float(outside[1:(f or T)].mean()) if (f or T) > 1 else 0.0,
           "outside_search_truth": float(gt_outside.mean()) if T > 1 else 0.0,
           "lost_share": float(lost[1:].mean()), "bad_share": float(bad[1:].mean()),
           "learned_share": float(learned[1:].mean()) if T > 1 else 1.0,
           "loss_tp": int((lost & bad).sum()), "loss_fp": int((lost & ~bad).sum()), "loss_fn": int((~lost & bad).sum())}
    if f is None:
        return rec
    size_ratio = float(boxes[f, 2] * boxes[f, 3] / max(gt[f, 2] * gt[f, 3], 1e-9))
    overlaps = bool(np.all(np.abs(pc[f] - gc[f]) < gt[f, 2:] / 2) or np.all(np.abs(pc[f] - gc[f]) < boxes[f, 2:] / 2))
    before = slice(max(f - 10, 1), f)
    moves = np.linalg.norm(np.diff(pc[max(f - 11, 0):f], axis=0), axis=1) if f > 1 else np.zeros(0)
    jumped = bool(moves.size and moves.max() > 0.5 * gt[f, 2:].max())
    ratio = None
    if out.response_map is not None:
        rmap = np.asarray(out.response_map[f], float)
        at = _window_index(gc[f], pc[f - 1], cell[f - 1], stride, radius)
        lo, hi = float(rmap.min()), float(rmap.max())  # signed scores (two-class): the window's place between the map's extremes
        ratio = float((rmap[at] - lo) / (hi - lo)) if at is not None and hi > lo else (1.0 if at is not None else None)
    rec |= {"iou_before": float(iou[before].mean()) if f > 1 else 1.0, "size_ratio": size_ratio,
            "overlaps": overlaps, "jumped": jumped, "truth_window_ratio": ratio, "confidence": float(conf[f]),
            "outside_near": bool(np.any(outside[max(f - 2, 1):f + 1] & (iou[max(f - 3, 0):f] >= 0.3)))}
    if f > 1 and learned[1:f].mean() < 0.2:
        rec["cause"] = "frozen"
    elif rec["outside_near"]:
        rec["cause"] = "reach"
    elif overlaps and not (0.4 <= size_ratio <= 2.5):
        rec["cause"] = "scale"
    elif rec["iou_before"] < 0.35 and not jumped:
        rec["cause"] = "drift"
    elif ratio is not None and ratio < 0.9 and conf[f] >= lost_at:
        rec["cause"] = "distractor"
    else:
        rec["cause"] = "separation"
    return rec


def loss_test(rows: dict) -> dict:
    """Precision and recall of the loss test against IoU < 0.1, pooled over the clips."""
    tp, fp, fn = (sum(r[k] for r in rows.values()) for k in ("loss_tp", "loss_fp", "loss_fn"))
    share = lambda k: float(np.mean([r[k] for r in rows.values()]))
    return {"precision": tp / max(tp + fp, 1), "recall": tp / max(tp + fn, 1), "lost_share": share("lost_share"),
            "learned_share": share("learned_share")}


def fold_of(name: str) -> int | None:
    return next((k for k, f in enumerate(FOLDS) if name in f), None)


def write_report(rows: dict, cfg: TrackerConfig, out: Path, overrides) -> None:
    names = sorted(rows, key=lambda c: (is_davis(c), rows[c]["auc"]))
    counts = {c: sum(r["cause"] == c for r in rows.values()) for c in CAUSES}
    lt = loss_test(rows)
    lines = [
        "# Why the default loses a clip", "",
        f"code {code_version()}; `python experiments/diagnose.py{''.join(' --set ' + s for s in overrides)}`; "
        "the rules are in the script's docstring. Failure frame: the first from which IoU < 0.1 on 3 of the next 5.", "",
        "Causes over the clips that fail: " + ", ".join(f"{c} {n}" for c, n in counts.items() if n)
        + f"; {sum(r['failure'] is None for r in rows.values())} of {len(rows)} clips never fail.", "",
        f"Loss test (confidence < lost_threshold) against IoU < 0.1, pooled over the frames: precision "
        f"{lt['precision']:.2f}, recall {lt['recall']:.2f}; frames called lost {lt['lost_share']:.0%}, frames the memory "
        f"learned {lt['learned_share']:.0%} (means over clips).", "",
        "| clip | fold | frames | AUC | fails at | cause | IoU f-10..f-1 | size ratio | truth window / best | "
        "confidence | truth outside search (before f) | truth moves past radius | lost | learned | IoU < 0.1 |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    fmt = lambda v, p=2: "" if v is None else (f"{v:.{p}f}" if isinstance(v, float) else str(v))
    for c in names:
        r = rows[c]
        lines.append(f"| {c} | {fold_of(c)} | {r['frames']} | {r['auc']:.3f} | {fmt(r['failure'])} | {r['cause'] or 'holds'} | "
                     f"{fmt(r.get('iou_before'))} | {fmt(r.get('size_ratio'))} | {fmt(r.get('truth_window_ratio'))} | "
                     f"{fmt(r.get('confidence'))} | {r['outside_search']:.0%} | {r['outside_search_truth']:.0%} | "
                     f"{r['lost_share']:.0%} | {r['learned_share']:.0%} | {r['bad_share']:.0%} |")
    out.mkdir(parents=True, exist_ok=True)
    (out / "diagnosis.md").write_text("\n".join(lines) + "\n")
    (out / "diagnosis.json").write_text(json.dumps({"code": code_version(), "config": cfg.to_dict(), "overrides": list(overrides),
                                                   "loss_test": lt, "causes": counts, "clips": rows}, indent=1, default=str) + "\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    ap.add_argument("--only", nargs="*", help="clip names (default: all)")
    args = ap.parse_args(argv)
    try:  # a bad setting or clips folder: one line and exit status 2, not a traceback
        cfg = settings.config(args.overrides)
        paths = [p for p in list_clips(args.clips) if not args.only or p.name in args.only]
    except (SettingsError, OSError, ValueError) as e:
        print(f"diagnose: {e}", file=sys.stderr)
        return 2
    rows, failed = {}, {}
    for p in tqdm(paths, desc="diagnose", unit="clip"):
        try:
            clip = load_clip(p)
            res = track(clip, cfg, progress=False, keep_images=False, outputs={"response_map"})
            rows[p.name] = diagnose(res, clip, cfg)
        except Exception as e:  # noqa: BLE001 - the other clips go on; named at the end
            failed[p.name] = f"{type(e).__name__}: {e}"
    write_report(rows, cfg, args.out, args.overrides)
    for name, err in failed.items():
        print(f"failed: {name}: {err}", file=sys.stderr)
    print(json.dumps({"clips": len(rows), "failed": len(failed), "causes": {c: sum(r["cause"] == c for r in rows.values()) for c in CAUSES},
                      "loss_test": loss_test(rows), "auc": float(np.mean([r["auc"] for r in rows.values()]))}))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
