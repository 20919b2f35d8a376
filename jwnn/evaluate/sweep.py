"""Parameter sweeps: a grid over TrackerConfig fields, every setting evaluated in one batched run.

A grid is ``{key: [values]}``, read by :func:`jwnn.settings.parse_grid` from the settings grammar
(``["n=6,8", "radius=8,10", "filter=gregor,otsu", "scales=[1],[0.95,1,1.05]"]`` on the command
line; ``filter_params.<name>=v1,v2`` sweeps a filter setting). Every setting is a group of
:mod:`jwnn.evaluate.batch` named ``drasiw@<key>=<value>,...`` (:func:`jwnn.settings.tag`, the
setting in the same grammar); all groups run in lockstep over time,
so each frame of each clip is decoded once for the whole sweep. The best setting per clip and
overall (highest mean over clips) is chosen by one criterion (default AUC) and written to
``sweep.json`` / ``sweep.md``.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from jwnn import atomic, settings
from jwnn.evaluate import batch, runner
from jwnn.evaluate.files import jsonable
from jwnn.track import TrackerConfig

CRITERIA = ("auc", "precision20", "sr")


def best(records: dict[str, dict[str, dict]], criterion: str = "auc") -> dict:
    """Best setting per clip and overall (highest mean ``criterion`` over the clips every setting
    completed). ``records``: ``{name: {clip: record}}``."""
    if criterion not in CRITERIA:
        raise ValueError(f"criterion must be one of {CRITERIA}; got {criterion!r}")
    val = {n: {c: r["metrics"][criterion] for c, r in recs.items()
               if r and r.get("status") == "ok" and r["metrics"].get(criterion) is not None}
           for n, recs in records.items()}
    clips = sorted({c for v in val.values() for c in v})
    per_clip = {}
    for c in clips:
        cand = [(v[c], n) for n, v in val.items() if c in v]
        score, name = max(cand, key=lambda x: x[0])
        per_clip[c] = {"setting": name, criterion: score}
    common = [c for c in clips if all(c in v for v in val.values())]
    means = {n: float(np.mean([v[c] for c in common])) if common else float("nan") for n, v in val.items()}
    overall = max(means, key=lambda n: (np.nan_to_num(means[n], nan=-1.0))) if means else None
    return {"criterion": criterion, "per_clip": per_clip, "means": means, "overall": overall,
            "clips_compared": common}


def run_sweep(out, clips: Sequence, base: TrackerConfig | None, grid, *,
              grid_mode="exact", criterion: str = "auc", resume: bool = True, force: bool = False,
              devices=None, lanes: int | None = None, progress: bool = True, distributed: bool = False,
              prefix: str = "drasiw", on_record=None) -> dict:
    """Evaluate every setting of ``grid`` (``{key: [values]}`` or its items, e.g. ``["n=6,8"]``:
    :func:`jwnn.settings.parse_grid`) over ``clips`` in one lockstep batched run; write
    ``sweep.json`` / ``sweep.md`` into ``out`` and return the :func:`best` summary (plus settings)."""
    base = base or TrackerConfig()
    grid = settings.parse_grid(grid)
    named = settings.expand(base, grid, prefix)
    if distributed:
        clips = batch.process_share(clips)
    failures: dict[str, dict] = {}
    loaded = runner.load_clips(clips, lambda cn, e: failures.__setitem__(cn, e))
    for cn, e in failures.items():
        for n, _ in named:
            runner.write_failure(out, n, cn, e)
    groups = [g for n, cfg in named for g in batch.plan_groups(loaded, cfg, name=n, grid=grid_mode)]
    records = batch.evaluate_groups(out, loaded, groups, resume=resume, force=force, devices=devices,
                                    lanes=lanes, progress=progress, on_record=on_record)
    res = best(records, criterion)
    res["settings"] = {n: cfg.to_dict() for n, cfg in named}
    res["grid"] = grid
    atomic.write_text(Path(out) / "sweep.json", json.dumps(jsonable(res), indent=1))
    atomic.write_text(Path(out) / "sweep.md", sweep_markdown(res))
    return res


def sweep_markdown(res: dict) -> str:
    c = res["criterion"]
    lines = [f"# Sweep ({c})", "", f"Best overall: **{res['overall']}** (mean {c} over "
             f"{len(res['clips_compared'])} clips)", "", f"| setting | mean {c} |", "|---|---|"]
    for n, m in sorted(res["means"].items(), key=lambda x: -np.nan_to_num(x[1], nan=-1)):
        lines.append(f"| {n} | {m:.3f} |")
    lines += ["", "| clip | best setting | " + c + " |", "|---|---|---|"]
    for clip, b in res["per_clip"].items():
        lines.append(f"| {clip} | {b['setting']} | {b[c]:.3f} |")
    return "\n".join(lines) + "\n"
