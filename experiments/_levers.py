"""Shared by ablation.py and crossval.py: run named DRASiW configs over the shared clips and the
built-in dough clip, each (config, clip) a record in the harness's result store
(:mod:`jwnn.evaluate.runner`: ``results/<tracker>/<clip>.json`` and the boxes beside it, the tracker
named ``levers-<config key>``), so every run resumes by the harness's rule and configs are shared.

Each record: the metrics of DESIGN.md from the tracker's boxes (SR with R = 10, whatever the
tracker's radius), fps inside the tracker (:mod:`jwnn.timing`'s rule, its timing record beside), the
config, its settings hash and the code version. Clips are decoded once and every config runs on them
in turn (frames are held for one clip at a time).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from jwnn import metrics
from jwnn.clips import list_clips, load_clip, make_dough_clip
from jwnn.evaluate import runner
from jwnn.timing import code_version
from jwnn.track import TrackerConfig, track

__all__ = ["DEFAULT_CLIPS", "DOUGH", "KEYS", "REPO", "code_version", "config_key", "means", "run_configs", "store_name"]

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIPS = REPO.parent / "shared" / "clips"
KEYS = ("precision20", "auc", "sr", "te", "fps")
DOUGH = "dough"


# settings added after results were cached, with their "off" value: a config that holds the off
# value keys as it did before the setting existed, so its cached results stay valid
LATER_SETTINGS = {"box_fit": 0.0}


def config_key(cfg: TrackerConfig) -> str:
    d = {k: v for k, v in cfg.to_dict().items() if not (k in LATER_SETTINGS and v == LATER_SETTINGS[k])}
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:12]


def store_name(cfg: TrackerConfig) -> str:
    """The tracker's name in the result store: one folder per config."""
    return f"levers-{config_key(cfg)}"


def summary(res, clip) -> dict:
    """A track's scores against its clip's truth: :data:`KEYS` (R = 10) and, on the dough clip, per phase."""
    m = metrics.summarize(res.boxes, clip.boxes, clip.valid, radius=metrics.SR_RADIUS,
                          mi_centres=res.outputs.mi_centre, seconds=res.step_seconds)
    out = {k: float(m[k]) for k in KEYS}
    if clip.phases:
        per = metrics.summarize_phases(res.boxes, clip.boxes, clip.valid, clip.phases, radius=metrics.SR_RADIUS,
                                       first_box=clip.first_box)
        out["phases"] = {name: {k: float(v[k]) for k in ("precision20", "auc", "sr", "te")} for name, v in per.items()}
    return out


def run_configs(configs: dict[str, TrackerConfig], clips_dir: Path = DEFAULT_CLIPS, cache: Path | None = None,
                dough: bool = True, progress: bool = True, outputs=None) -> dict[str, dict[str, dict]]:
    """``{name: {clip: record}}`` for every config on every clip; the records live in the result
    store under ``cache`` (default ``runs/levers``). A record complete
    there with the config's settings hash is read back; a failed one (``"error"``) is run again.
    ``outputs``: the step outputs to compute (default: all but the per-frame images; the boxes and
    the MI centres are all the scores need, and the same whatever else is computed)."""
    store = Path(cache or REPO / "runs" / "levers")
    paths = list_clips(clips_dir) if clips_dir and Path(clips_dir).is_dir() else []
    sources = [(p.name, lambda p=p: load_clip(p)) for p in paths]
    if dough:
        sources.append((DOUGH, lambda: make_dough_clip(seed=0)))
    named = {name: (cfg, store_name(cfg)) for name, cfg in configs.items()}
    hashes = {tracker: runner.settings_hash(tracker, cfg, cfg.seed) for cfg, tracker in named.values()}
    out: dict[str, dict[str, dict]] = {name: {} for name in configs}
    bar = tqdm(total=len(sources) * len(configs), desc="levers", unit="run", disable=not progress)
    for clip_name, load in sources:
        todo = []
        for name, (cfg, tracker) in named.items():
            if runner.is_complete(store, tracker, clip_name, None, hashes[tracker]):
                out[name][clip_name] = runner.read_record(store, tracker, clip_name)
                bar.update()
            else:
                todo.append((name, cfg, tracker))
        if not todo:
            continue
        try:
            clip = load()
            clip = dataclasses.replace(clip, name=clip_name, frames=clip.load_all())  # decoded once for every config
        except Exception as e:  # a clip that cannot be read fails every config, the rest go on
            for name, _, tracker in todo:
                out[name][clip_name] = runner.write_failure(store, tracker, clip_name, e, hashes[tracker])
                bar.update()
            continue
        for name, cfg, tracker in todo:
            try:
                res = track(clip, cfg, progress=False, keep_images=False, outputs=outputs)
                rec = summary(res, clip) | {"config": cfg.to_dict(), "settings_hash": hashes[tracker],
                                             "timing": res.timing.record()}
                out[name][clip_name] = runner.write_result(store, tracker, clip, res.boxes, rec)
            except Exception as e:  # noqa: BLE001 - recorded, the rest go on
                out[name][clip_name] = runner.write_failure(store, tracker, clip_name, e, hashes[tracker])
            bar.update()
    bar.close()
    return out


def means(rows: dict[str, dict], clips=None) -> dict:
    """Means of KEYS over the clips that worked (real clips only unless ``clips`` names others)."""
    ok = [r for c, r in rows.items() if "error" not in r and (c in clips if clips else c != DOUGH)]
    return {k: float(np.mean([r[k] for r in ok])) for k in KEYS} | {"clips": len(ok)} if ok else {"clips": 0}
