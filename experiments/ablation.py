"""Ablation of the default DRASiW tracker: the default, then the default with each lever switched
off, and the papers' tracker, on every clip in ../shared/clips and on the dough clip per phase.

    python experiments/ablation.py [--clips ../shared/clips] [--out experiments/results]

Writes ``ablation.md`` (means over the real clips, the dough clip's phases, per-clip AUC of the
default) and ``ablation.json`` into ``--out``; runs resume from ``runs/levers`` (one file per config
and clip). precision@20, AUC, SR (R = 10 for every row), TE (mental-image centre) and fps inside the
tracker (this CPU, shared with other work: indicative).
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


from _levers import DEFAULT_CLIPS, DOUGH, KEYS, REPO, code_version, means, run_configs
from jwnn.track import TrackerConfig


def levers(default: TrackerConfig) -> dict[str, tuple[str, TrackerConfig]]:
    """``{row name: (what is switched off, config)}``: the default, each lever off, the paper."""
    d = default
    rows = {
        "default": ("nothing", d),
        "- two-class memory": ("memory=single (one DRASiW memory, forgetting policy)", d.replace(memory="single")),
        "- votes by value": ("vote=hit (seen / not seen in each memory)", d.replace(vote="hit")),
        "- several codes": ("filter=graycolour levels=4 (colour alone; no box fit, which needs the likelihood code)",
                            d.replace(filter="graycolour", filter_params=(("levels", 4),), box_fit=0.0)),
        "- scales": ("scales=(1.0,) (a fixed box)", d.replace(scales=(1.0,), aspect=0.0)),
        "- sub-cell peak": ("subcell=False", d.replace(subcell=False)),
        "- recovery": ("recover=False", d.replace(recover=False)),
    }
    if d.filter == "multi" and "likelihood" in str(dict(d.filter_params).get("codes", "likelihood")):
        fp = dict(d.filter_params) | {"likelihood_rate": 1.0}
        rows["- colour model memory"] = ("likelihood_rate=1 (colours of this frame's focus area only)",
                                         d.replace(filter_params=tuple(sorted(fp.items()))))
    if d.velocity > 0:
        rows["- motion prior"] = ("velocity=0", d.replace(velocity=0.0))
    if d.coarse:
        rows["- coarse probe"] = ("coarse=0", d.replace(coarse=0))
    if d.box_fit > 0:
        rows["- box fit"] = ("box_fit=0 (the size follows the scale probes alone)", d.replace(box_fit=0.0))
    if d.box_refit > 0:
        rows["- box refit"] = ("box_refit=0", d.replace(box_refit=0.0))
    rows["paper"] = ("every lever (TrackerConfig.paper())", TrackerConfig.paper())
    return rows


def markdown(rows, results) -> str:
    lines = ["| tracker | switched off | precision@20 | AUC | SR | TE (px) | fps |", "|---|---|---|---|---|---|---|"]
    for name, (what, _) in rows.items():
        m = means(results[name])
        lines.append(f"| {name} | {what} | " + " | ".join(f"{m.get(k, float('nan')):.3f}" if k != "te" and k != "fps"
                                                       else f"{m.get(k, float('nan')):.0f}" for k in KEYS) + " |")
    phases = [p for p in results["default"].get(DOUGH, {}).get("phases", {})]
    if phases:
        lines += ["", "Dough clip, per phase (AUC / SR):", "",
                  "| tracker | " + " | ".join(phases) + " |", "|---" * (len(phases) + 1) + "|"]
        for name in rows:
            ph = results[name].get(DOUGH, {}).get("phases", {})
            lines.append(f"| {name} | " + " | ".join(
                f"{ph[p]['auc']:.2f} / {ph[p]['sr']:.2f}" if p in ph else "-" for p in phases) + " |")
    clips = sorted(c for c in results["default"] if c != DOUGH)
    lines += ["", "Per-clip AUC:", "", "| clip | " + " | ".join(rows) + " |", "|---" * (len(rows) + 1) + "|"]
    for c in clips:
        cells = [results[n].get(c, {}) for n in rows]
        lines.append(f"| {c} | " + " | ".join(f"{r['auc']:.3f}" if "auc" in r else "failed" for r in cells) + " |")
    return "\n".join(lines)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    rows = levers(TrackerConfig())
    results = run_configs({n: cfg for n, (_, cfg) in rows.items()}, args.clips, progress=not args.quiet)
    failed = {n: {c: r["error"] for c, r in res.items() if "error" in r} for n, res in results.items()}
    args.out.mkdir(parents=True, exist_ok=True)
    md = markdown(rows, results)
    header = (f"# Ablation of the default tracker\n\ncode {code_version()}, {platform.processor() or platform.machine()}, "
              f"{len([c for c in results['default'] if c != DOUGH])} clips from {args.clips.name}/ plus the dough clip; "
              "SR with R = 10 for every row; fps inside the tracker on a shared 2-core CPU.\n\n")
    (args.out / "ablation.md").write_text(header + md + "\n")
    (args.out / "ablation.json").write_text(json.dumps(
        {"code": code_version(), "rows": {n: {"off": w, "config": c.to_dict(), "means": means(results[n]),
                                             "clips": results[n]} for n, (w, c) in rows.items()},
         "failed": {n: f for n, f in failed.items() if f}}, indent=1, default=float))
    print(md)
    if any(failed.values()):
        print("failed:", json.dumps({n: f for n, f in failed.items() if f}, indent=1))
    print(json.dumps({n: {k: round(v, 4) for k, v in means(results[n]).items()} for n in rows}))


if __name__ == "__main__":
    main()
