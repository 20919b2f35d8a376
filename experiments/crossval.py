"""Is the default's choice fragile? Pick the best setting on the 13 DAVIS clips and score it on the
7 others (OTB, VOT, UAV), and the reverse, over a grid of one-at-a-time variations of the default.

    python experiments/crossval.py [--clips ../shared/clips] [--out experiments/results]

Writes ``crossval.md`` / ``crossval.json``: every candidate's mean AUC on each half, the pick of each
half and what it scores on the other half, against the default. Runs resume from ``runs/levers``.
"""
from __future__ import annotations

import argparse
import inspect
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from _levers import DEFAULT_CLIPS, DOUGH, REPO, code_version, run_configs
from jwnn.encode.multi import multi
from jwnn.track import TrackerConfig


def candidates(d: TrackerConfig) -> dict[str, TrackerConfig]:
    codes = dict(d.filter_params).get("codes") or "+".join(inspect.signature(multi).parameters["codes"].default)
    codes = codes if isinstance(codes, str) else "+".join(codes)
    fp = lambda **kw: tuple(sorted((dict(d.filter_params) | kw).items()))
    out = {"default": d}
    for n in (4, 8):
        out[f"n={n}"] = d.replace(n=n)
    for m in (12, 24):
        out[f"max_cells={m}"] = d.replace(max_cells=m)
    for r in (0.02, 0.1):
        out[f"rate={r}"] = d.replace(rate=r)
    out["radius=12"] = d.replace(radius=12)
    if "gradient" not in codes:
        out["codes+gradient"] = d.replace(filter_params=fp(codes=codes + "+gradient"))
    return out


def mean_auc(rows: dict, names) -> float:
    vals = [rows[c]["auc"] for c in names if c in rows and "auc" in rows[c]]
    return float(np.mean(vals)) if vals else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args()
    cands = candidates(TrackerConfig())
    results = run_configs(cands, args.clips, dough=False, progress=not args.quiet)
    clips = sorted(c for c in results["default"] if c != DOUGH)
    halves = {"DAVIS": [c for c in clips if c.startswith("davis_")], "others": [c for c in clips if not c.startswith("davis_")]}
    table = {n: {h: mean_auc(results[n], cl) for h, cl in halves.items()} | {"all": mean_auc(results[n], clips)}
             for n in cands}
    picks = {}
    for tune, test in (("DAVIS", "others"), ("others", "DAVIS")):
        best = max(cands, key=lambda n: table[n][tune])
        picks[f"tuned on {tune}"] = {"pick": best, "tuned": table[best][tune], "held out": table[best][test],
                                     "default held out": table["default"][test], "held-out half": test}
    lines = ["| setting | AUC DAVIS (13) | AUC others (7) | AUC all |", "|---|---|---|---|"]
    lines += [f"| {n} | {t['DAVIS']:.3f} | {t['others']:.3f} | {t['all']:.3f} |" for n, t in table.items()]
    lines += ["", "| tuned on | pick | AUC where tuned | AUC held out | default's AUC held out |", "|---|---|---|---|---|"]
    lines += [f"| {k[9:]} | {p['pick']} | {p['tuned']:.3f} | {p['held out']:.3f} ({p['held-out half']}) | "
              f"{p['default held out']:.3f} |" for k, p in picks.items()]
    md = "\n".join(lines)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "crossval.md").write_text(f"# Cross-validation of the default's settings\n\ncode {code_version()}\n\n{md}\n")
    (args.out / "crossval.json").write_text(json.dumps({"code": code_version(), "table": table, "picks": picks,
                                                        "configs": {n: c.to_dict() for n, c in cands.items()}},
                                                       indent=1, default=float))
    print(md)


if __name__ == "__main__":
    main()
