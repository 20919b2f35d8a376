"""Shared by ablation.py and crossval.py: run named DRASiW configs over the shared clips and the
built-in dough clip, one result file per (config, clip) so every run resumes and configs are shared.

Each record: the metrics of DESIGN.md from the tracker's boxes (SR with R = 10, whatever the
tracker's radius), fps inside the tracker, the config and the code version. Clips are decoded once
and every config runs on them in turn (frames are held for one clip at a time).
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import traceback
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from jwnn import metrics
from jwnn.clips import list_clips, load_clip, make_dough_clip
from jwnn.track import TrackerConfig, track

REPO = Path(__file__).resolve().parents[1]
DEFAULT_CLIPS = REPO.parent / "shared" / "clips"
KEYS = ("precision20", "auc", "sr", "te", "fps")
DOUGH = "dough"


def code_version() -> str:
    try:
        return subprocess.run(["git", "describe", "--always", "--dirty"], cwd=REPO, capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


# settings added after results were cached, with their "off" value: a config that holds the off
# value keys as it did before the setting existed, so its cached results stay valid
LATER_SETTINGS = {"box_fit": 0.0}


def config_key(cfg: TrackerConfig) -> str:
    d = {k: v for k, v in cfg.to_dict().items() if not (k in LATER_SETTINGS and v == LATER_SETTINGS[k])}
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:12]


def _summary(res, clip) -> dict:
    m = metrics.summarize(res.boxes, clip.boxes, clip.valid, radius=metrics.SR_RADIUS,
                          mi_centres=res.outputs.mi_centre, seconds=res.step_seconds)
    out = {k: float(m[k]) for k in KEYS}
    if clip.phases:
        per = metrics.summarize_phases(res.boxes, clip.boxes, clip.valid, clip.phases, radius=metrics.SR_RADIUS,
                                       first_box=clip.first_box)
        out["phases"] = {name: {k: float(v[k]) for k in ("precision20", "auc", "sr", "te")} for name, v in per.items()}
    return out


def _atomic_json(path: Path, obj) -> None:
    tmp = path.with_suffix(path.suffix + f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(obj, indent=1, default=float))
    os.replace(tmp, path)


def run_configs(configs: dict[str, TrackerConfig], clips_dir: Path = DEFAULT_CLIPS, cache: Path | None = None,
                dough: bool = True, progress: bool = True) -> dict[str, dict[str, dict]]:
    """``{name: {clip: record}}`` for every config on every clip (records cached under ``cache``)."""
    cache = Path(cache or REPO / "runs" / "levers")
    cache.mkdir(parents=True, exist_ok=True)
    version = code_version()
    paths = list_clips(clips_dir) if clips_dir and Path(clips_dir).is_dir() else []
    sources = [(p.name, lambda p=p: load_clip(p)) for p in paths]
    if dough:
        sources.append((DOUGH, lambda: make_dough_clip(seed=0)))
    out: dict[str, dict[str, dict]] = {name: {} for name in configs}
    bar = tqdm(total=len(sources) * len(configs), desc="levers", unit="run", disable=not progress)
    for clip_name, load in sources:
        todo = []
        for name, cfg in configs.items():
            f = cache / f"{config_key(cfg)}_{clip_name}.json"
            if f.exists():
                out[name][clip_name] = json.loads(f.read_text())
                bar.update()
            else:
                todo.append((name, cfg, f))
        if not todo:
            continue
        try:
            clip = load()
            frames = clip.load_all() if hasattr(clip, "load_all") else None
            if frames is not None:
                clip = type(clip)(clip.name, frames, clip.boxes, clip.valid, clip.fps, clip.masks, clip.phases)
        except Exception as e:  # a clip that cannot be read fails every config, the rest go on
            for name, _, _ in todo:
                out[name][clip_name] = {"error": f"{type(e).__name__}: {e}"}
                bar.update()
            continue
        for name, cfg, f in todo:
            try:
                res = track(clip, cfg, progress=False, keep_images=False)
                rec = _summary(res, clip) | {"config": cfg.to_dict(), "code": version, "sr_radius": metrics.SR_RADIUS}
                _atomic_json(f, rec)
            except Exception as e:
                rec = {"error": f"{type(e).__name__}: {e}", "trace": traceback.format_exc(limit=3)}
            out[name][clip_name] = rec
            bar.update()
    bar.close()
    return out


def means(rows: dict[str, dict], clips=None) -> dict:
    """Means of KEYS over the clips that worked (real clips only unless ``clips`` names others)."""
    ok = [r for c, r in rows.items() if "error" not in r and (c in clips if clips else c != DOUGH)]
    return {k: float(np.mean([r[k] for r in ok])) for k in KEYS} | {"clips": len(ok)} if ok else {"clips": 0}
