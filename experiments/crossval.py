"""Settings chosen by folds and judged where they were not chosen (issue 34's protocol).

    python experiments/crossval.py [--clips ../shared/clips] [--only NAME ...] [--out experiments/results]

Every candidate (the default and one-at-a-time variations of it: the ``candidates`` below) runs on
the 31 shared clips with ``jwnn track``'s settings. For each of the four fixed folds of
``experiments/folds.py`` the candidate with the best mean AUC on the other three folds is picked,
and scored on the held-out fold; the headline is the mean AUC over the 31 clips, each clip scored
by the pick made without it. A lever becomes the default only when it raises that held-out mean by
more than the noise band (noise.md: about 0.02). Writes ``crossval.md`` / ``crossval.json``; runs
resume from ``runs/crossval`` (the harness's store).
"""
from __future__ import annotations

import argparse
import inspect
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np

from _levers import DEFAULT_CLIPS, REPO, code_version, run_configs
from folds import FOLDS, held_out, is_davis
from jwnn.encode.multi import multi
from jwnn.track import TrackerConfig

NOISE = 0.02  # noise.md: the spread of the mean AUC over shifted starts


def candidates(d: TrackerConfig) -> dict[str, TrackerConfig]:
    """The default and one-at-a-time variations of it, by name."""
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
    # issue 34's reach levers: a constant-velocity prior, one coarse probe over a wider area
    out["velocity=0.5"] = d.replace(velocity=0.5)
    out["coarse=3"] = d.replace(coarse=3)
    # the loss test (diagnosis.md: the memory of 7 of the 13 failing clips froze: best / reference < lost_threshold)
    out["confidence=prominence"] = d.replace(confidence="prominence")
    return out


def mean_auc(rows: dict, names) -> float:
    vals = [rows[c]["auc"] for c in names if c in rows and "auc" in rows[c]]
    return float(np.mean(vals)) if vals else float("nan")


def fold_picks(results: dict[str, dict[str, dict]], folds=FOLDS) -> dict:
    """For each fold: the candidate with the best mean AUC on the other folds, its AUC there and on the
    fold; and the headline, the mean AUC over every clip of the folds scored by its fold's pick."""
    picks, scored = [], {}
    for k in range(len(folds)):
        train, test = tuple(c for j, f in enumerate(folds) if j != k for c in f), folds[k]
        tuned = {n: mean_auc(rows, train) for n, rows in results.items()}
        best = max(tuned, key=lambda n: (tuned[n], n == "default"))  # a tie keeps the default
        picks.append({"fold": k, "pick": best, "tuned": tuned[best], "held_out": mean_auc(results[best], test),
                      "default_held_out": mean_auc(results["default"], test)})
        scored |= {c: results[best][c]["auc"] for c in test if c in results[best] and "auc" in results[best][c]}
    clips = list(scored)
    split = lambda pick: {"all": float(np.mean([pick(c) for c in clips])),
                          "davis": float(np.mean([pick(c) for c in clips if is_davis(c)])),
                          "others": float(np.mean([pick(c) for c in clips if not is_davis(c)]))}
    return {"folds": picks, "held_out": split(lambda c: scored[c]),
            "default": split(lambda c: results["default"][c]["auc"]), "clips": len(clips)}


def markdown(results: dict, picked: dict) -> str:
    clips = sorted({c for rows in results.values() for c in rows})
    dav = [c for c in clips if is_davis(c)]
    oth = [c for c in clips if not is_davis(c)]
    lines = [f"| setting | AUC DAVIS ({len(dav)}) | AUC others ({len(oth)}) | AUC all ({len(clips)}) |"
             + "".join(f" fold {k} |" for k in range(len(FOLDS))), "|---|---|---|---|" + "---|" * len(FOLDS)]
    for n, rows in results.items():
        lines.append(f"| {n} | {mean_auc(rows, dav):.3f} | {mean_auc(rows, oth):.3f} | {mean_auc(rows, clips):.3f} |"
                     + "".join(f" {mean_auc(rows, held_out(k)):.3f} |" for k in range(len(FOLDS))))
    lines += ["", "| held-out fold | pick (best on the other three) | AUC there | AUC on the fold | default on the fold |",
              "|---|---|---|---|---|"]
    lines += [f"| {p['fold']} | {p['pick']} | {p['tuned']:.3f} | {p['held_out']:.3f} | {p['default_held_out']:.3f} |"
              for p in picked["folds"]]
    h, d = picked["held_out"], picked["default"]
    lines += ["", f"Headline, each clip scored by the pick made without its fold: mean AUC {h['all']:.3f} over "
              f"{picked['clips']} clips (DAVIS {h['davis']:.3f}, others {h['others']:.3f}); the default "
              f"{d['all']:.3f} (DAVIS {d['davis']:.3f}, others {d['others']:.3f}). A lever becomes the default only "
              f"when the held-out mean beats the default's by more than {NOISE} (noise.md)."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--only", nargs="*", help="candidate names to run (the default always runs)")
    ap.add_argument("--out", type=Path, default=REPO / "experiments" / "results")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    cands = candidates(TrackerConfig())
    if args.only:
        unknown = sorted(set(args.only) - set(cands))
        if unknown:
            raise SystemExit(f"--only: no candidate {unknown}; known: {sorted(cands)}")
        cands = {n: c for n, c in cands.items() if n == "default" or n in args.only}
    # the boxes and MI centres only (the masks change neither); a store of its own, so the ablation's
    # records (fps with every output) are not these
    results = run_configs(cands, args.clips, cache=REPO / "runs" / "crossval", dough=False,
                          progress=not args.quiet, outputs=("mi_centre",))
    picked = fold_picks(results)
    md = markdown(results, picked)
    args.out.mkdir(parents=True, exist_ok=True)
    command = " ".join(["python experiments/crossval.py", *(argv if argv is not None else sys.argv[1:])])
    (args.out / "crossval.md").write_text(f"# Cross-validation of the default's settings over four folds\n\n"
                                          f"code {code_version()}; `{command}`\n\n{md}\n")
    (args.out / "crossval.json").write_text(json.dumps({"code": code_version(), "picks": picked, "results": {
        n: {c: {k: r.get(k) for k in ("auc", "sr", "precision20", "fps", "error")} for c, r in rows.items()}
        for n, rows in results.items()}, "configs": {n: c.to_dict() for n, c in cands.items()}}, indent=1, default=float))
    print(md)


if __name__ == "__main__":
    main()
