"""The pixel-colour segmenter's own settings against what they cost: J and F of the default tracker's
mask on the DAVIS clips (and the dough clip, scored apart) with some of the segmenter's settings
changed, beside the segmenter's time a frame.

The settings that set the segmenter's work (``mask_ring_samples``: reads per ring cell side,
``mask_ring_cells``: the ring's grid, ``mask_update_stride``: which of the mask's cells the object's
histograms learn from, ...) are fields of the config's :class:`~jwnn.track.parts.Mask` (their flat
names here): each variant is the config with them changed, so its tracker is built and compiled
apart. The boxes do not change with them (nothing the tracker does reads the segmenter), so a
variant moves only the masks.

The time is the segmenter alone: :func:`jwnn.track.segment.step` over the dough clip's frames in
one ``lax.scan`` (its boxes the truth), learning every frame and learning none, the median of
``--rounds`` interleaved rounds (the variants' runs alternate, so the shared CPU's load hits all
alike); ``*_ratio`` is against the first variant's (the defaults) in each round.

    python experiments/segmenter_settings.py [--clips DIR] [--only a,b] [--rounds 7]
        [--variants "mask_ring_samples=1;mask_update_stride=4;mask_ring_samples=1,mask_ring_cells=32"]
        [--json out.json]

Prints a markdown table and one JSON line.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jwnn import metrics
from jwnn import settings as grammar
from jwnn.errors import SettingsError
from jwnn.clips import load_clip, make_dough_clip
from jwnn.track import TrackerConfig, track
from jwnn.track import mask as track_mask
from jwnn.track import segment
from jwnn.track.sampling import FrameOf

sys.path.insert(0, os.path.dirname(__file__))
from segmentation import DEFAULT_CLIPS, mask_clips  # noqa: E402

SETTINGS = ("mask_samples", "mask_ring", "mask_ring_cells", "mask_ring_samples", "mask_update_stride", "mask_rate",
            "mask_min_share")
DEFAULT_VARIANTS = ("mask_ring_samples=1", "mask_ring_cells=32", "mask_ring_samples=1,mask_ring_cells=32",
                    "mask_update_stride=3", "mask_update_stride=4", "mask_ring_samples=1,mask_update_stride=4")
TIMED_FRAMES = 40  # the dough clip's first frames timed through the segmenter alone


def parse_variant(text: str) -> dict:
    """``"mask_ring_samples=1,mask_update_stride=4"`` -> ``{"mask_ring_samples": 1, "mask_update_stride": 4}``
    (each value read as its setting's type by :mod:`jwnn.settings`); ``""``: the defaults."""
    items = [s.strip() for s in text.split(",") if s.strip()]
    for item in items:
        name, _, value = item.partition("=")
        if name.strip() not in SETTINGS or not value.strip():
            raise ValueError(f"a variant sets NAME=VALUE with NAME one of {', '.join(SETTINGS)}; got {item!r}")
    try:
        return grammar.parse(items, "variant")
    except SettingsError as e:
        raise ValueError(str(e)) from None


def variant(config: TrackerConfig, changes: dict) -> TrackerConfig:
    """``config`` with a variant's segmenter settings."""
    return config.replace(**changes)


def masks_j_f(clips, config: TrackerConfig) -> list[dict]:
    """Each clip's DAVIS J and F means (frames 1..T-1) of the tracker's step masks."""
    out = []
    for clip in clips:
        res = track(clip, config, progress=False, outputs=("mask",))
        s = metrics.summarize_masks(track_mask.for_clip(res.outputs.mask, res.outputs.box, clip), clip.masks)
        out.append({"clip": clip.name, "j_mean": float(s["j_mean"]), "f_mean": float(s["f_mean"])})
    return out


def segmenter_scan(clip, config: TrackerConfig):
    """A compiled ``learn -> masks`` of :func:`jwnn.track.segment.step` (with ``config``'s mask
    settings) over the first :data:`TIMED_FRAMES` frames of ``clip`` from its first box (the model of
    frame 0)."""
    cells, threshold, mask = config.mask.cells, config.mask.posterior, config.mask
    n = min(TIMED_FRAMES, len(clip))
    frames = jax.device_put(np.stack([np.asarray(clip.frame(i)) for i in range(n)]))
    boxes = jnp.asarray(np.asarray(clip.boxes[:n], np.float32))
    hw = jnp.asarray(frames.shape[1:3], jnp.float32)
    x, y, w, h = (float(v) for v in clip.boxes[0])
    model = segment.init(frames[0], jnp.array([y, x]), jnp.array([h, w]), hw, cells, mask)

    def run(learn):
        def body(m, t):
            out, m = segment.step(m, FrameOf(frames, t), boxes[t], hw, cells, threshold, learn, mask)
            return m, out
        return jax.lax.scan(body, model, jnp.arange(1, n))[1]

    f = jax.jit(run)
    for learn in (True, False):
        jax.block_until_ready(f(learn))  # compiled now
    return f, n - 1


def time_segmenter(variants: list[dict], clip, config: TrackerConfig, rounds: int) -> list[dict]:
    """The segmenter's us a frame, learning and not, of each variant: interleaved rounds, medians,
    and each round's ratio to the first variant's."""
    runs = [segmenter_scan(clip, variant(config, changes)) for changes in variants]
    t = np.zeros((len(variants), 2, rounds))
    for r in range(rounds):
        for i, (f, frames) in enumerate(runs):
            for j, learn in enumerate((True, False)):
                t0 = time.perf_counter()
                jax.block_until_ready(f(learn))
                t[i, j, r] = (time.perf_counter() - t0) / frames * 1e6
    out = []
    for i in range(len(variants)):
        row = {}
        for j, tag in enumerate(("learning", "not_learning")):
            row[f"{tag}_us"] = float(np.median(t[i, j]))
            row[f"{tag}_ratio"] = float(np.median(t[i, j] / t[0, j]))
        out.append(row)
    return out


def run(clips, variants: list[str], dough, rounds: int, config: TrackerConfig | None = None) -> dict:
    """Score and time each variant (the first is timed as the reference: pass ``""``, the defaults)."""
    config = config or TrackerConfig()
    parsed = [parse_variant(v) for v in variants]
    times = time_segmenter(parsed, dough, config, rounds)
    rows = []
    for text, changes, timed in zip(variants, parsed, times):
        davis = masks_j_f(clips, variant(config, changes))
        own = masks_j_f([dough], variant(config, changes))[0]
        rows.append({"variant": text or "defaults", "changes": changes,
                     "j_mean": float(np.mean([c["j_mean"] for c in davis])) if davis else float("nan"),
                     "f_mean": float(np.mean([c["f_mean"] for c in davis])) if davis else float("nan"),
                     "dough_j": own["j_mean"], "dough_f": own["f_mean"], **timed, "per_clip": davis})
        print(f"{rows[-1]['variant']}: J {rows[-1]['j_mean']:.3f} F {rows[-1]['f_mean']:.3f}, "
              f"{timed['learning_us']:.0f} us a learning frame", flush=True)
    return {"clips": len(clips), "timed_on": dough.name, "rounds": rounds,
            "defaults": {k: config.flat()[k] for k in SETTINGS}, "rows": rows}


def markdown(out: dict) -> str:
    d = out["defaults"]
    lines = [f"### The segmenter's settings: {out['clips']} DAVIS clips (J, F means over clips) and the dough "
             f"clip; the segmenter alone on {out['timed_on']} ({TIMED_FRAMES - 1} frames, medians of "
             f"{out['rounds']} interleaved rounds, ratio to the defaults)", "",
             "defaults: " + ", ".join(f"{k} = {v}" for k, v in d.items()), "",
             "| variant | J mean | F mean | dough J | dough F | us a learning frame | ratio | us a frame not learning "
             "| ratio |", "|---|---|---|---|---|---|---|---|---|"]
    for r in out["rows"]:
        lines.append(f"| {r['variant']} | {r['j_mean']:.3f} | {r['f_mean']:.3f} | {r['dough_j']:.3f} | "
                     f"{r['dough_f']:.3f} | {r['learning_us']:.0f} | {r['learning_ratio']:.2f} | "
                     f"{r['not_learning_us']:.0f} | {r['not_learning_ratio']:.2f} |")
    return "\n".join(lines) + "\n"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=Path, default=DEFAULT_CLIPS)
    ap.add_argument("--only", default="", help="comma-separated clip names (default: every clip with masks)")
    ap.add_argument("--variants", default=";".join(DEFAULT_VARIANTS),
                    help="';'-separated variants, each NAME=VALUE[,NAME=VALUE] of the segmenter's settings")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved timing rounds")
    ap.add_argument("--dough-frames", type=int, default=300, help="frames of the generated dough clip")
    ap.add_argument("--json", type=Path, help="also write the full result (per clip) here")
    args = ap.parse_args(argv)
    variants = [""] + [v for v in args.variants.split(";") if v.strip()]
    for v in variants:
        try:
            parse_variant(v)
        except ValueError as e:  # a bad --variants: one line, before any clip is tracked
            raise SystemExit(f"--variants: {e}") from None
    paths = mask_clips(args.clips, args.only)
    out = run([load_clip(p) for p in paths], variants, make_dough_clip(seed=0, n_frames=args.dough_frames),
              args.rounds)
    print(markdown(out))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    print(json.dumps({k: v for k, v in out.items() if k != "rows"} | {
        "rows": [{k: v for k, v in r.items() if k != "per_clip"} for r in out["rows"]]}))


if __name__ == "__main__":
    main()
