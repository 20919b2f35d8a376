"""Run trackers over clips, one clip at a time, writing each result as it finishes.

Layout under ``out``:

- ``results/<tracker>/<clip>.txt``: one ``x,y,w,h`` line per frame (the frames' own convention: OTB
  clips stay 1-based, as their truth is).
- ``results/<tracker>/<clip>.json``: status, metrics (:func:`clip_metrics`), timing, per-frame CE /
  IoU / TE, the tracker's settings; a failed clip has ``status: "failed"`` and its error.

Both files are written atomically (temporary file + rename, :mod:`jwnn.atomic`), the JSON last, so
a run that is interrupted leaves every clip either complete or absent. Each record carries
``settings_hash`` (:func:`settings_hash`: tracker name, settings, seed, retina grid);
``resume=True`` skips clips complete with the same hash (:func:`is_complete`), retries failed ones,
and refuses (:class:`~jwnn.errors.ResumeError`) when a complete result was made with other settings,
unless ``force=True``, which redoes those. A clip that fails (unreadable, tracker error) is recorded
and the run goes on.

Metrics (DESIGN.md): one definition for every tracker, with the SR threshold ``k = (w0 + h0) / 4 +
SR_RADIUS`` using the paper's R = 10 for all trackers and all settings, so SR is comparable across
trackers and sweep settings. Timing follows the one rule of :mod:`jwnn.timing`: fps = frames updated
after the first / seconds inside ``update`` (decode, ``init`` and compilation apart: ``init`` is the
``compile_seconds``); ``end_to_end_fps`` adds decoding. Every record stores ``sr_radius`` and
``code_version`` (:func:`jwnn.timing.code_version`).
"""
from __future__ import annotations

import hashlib
import json
import traceback
from pathlib import Path
from typing import Any, Callable, Iterable, NamedTuple, Sequence

import numpy as np
from tqdm.auto import tqdm

from jwnn import atomic, metrics
from jwnn.clips import Clip, load_clip
from jwnn.errors import FrameError, ResumeError
from jwnn.evaluate.files import finite as _finite, jsonable as _clean
from jwnn.interface import as_box
from jwnn.timing import Timing, code_version, now

from jwnn.metrics import SR_RADIUS  # R of the SR threshold for every tracker (the paper's 35 + 10 = 45 px)
RESULTS = "results"


class ClipRun(NamedTuple):
    """What one tracker produced on one clip."""

    boxes: np.ndarray  # [T, 4] (x, y, w, h), frame 0 = the given box
    mi_centres: np.ndarray | None  # [T, 2] mental-image centres (DRASiW) or None
    update_seconds: np.ndarray  # [T] seconds inside update (frame 0: 0, it is the init)
    decode_seconds: np.ndarray  # [T] seconds decoding each frame
    init_seconds: float  # seconds inside init (includes any compilation)
    masks: Any = None  # per-frame object masks (len T, [i] -> bool [H, W]) or None: box-only tracker


# ----------------------------------------------------------------------------- metrics and files
def clip_metrics(boxes, clip: Clip, mi_centres=None, masks=None) -> dict:
    """The harness metrics of ``boxes [T, 4]`` on ``clip``: sr, precision20, auc, te (MI centre when
    given, else CE), te_until_failure, ce, frames (valid), sr_threshold (k), and per-frame ``ce`` / ``iou`` / ``te``.

    On a clip with masks also DAVIS J and F (``j_mean`` ... ``f_decay``, per-frame ``j`` / ``f``) of
    ``masks`` (a per-frame mask source) or, when None, of the boxes filled as masks;
    ``mask_source`` says which (``"tracker"`` or ``"box"``)."""
    boxes = np.asarray(boxes, dtype=np.float64)
    if boxes.shape != (len(clip), 4):
        raise ValueError(f"{clip.name}: {boxes.shape} boxes for {len(clip)} frames (expected [T, 4])")
    m = metrics.summarize(boxes, clip.boxes, clip.valid, radius=SR_RADIUS, mi_centres=mi_centres,
                          first_box=clip.first_box)
    m["sr_threshold"] = metrics.sr_threshold(clip.first_box, SR_RADIUS)
    ce = metrics.centre_error(boxes, clip.boxes)
    te = ce if mi_centres is None else metrics.point_error(mi_centres, clip.boxes)
    per_frame = {"ce": ce, "iou": metrics.iou(boxes, clip.boxes), "te": te}
    m["per_frame"] = {k: [_finite(v) if ok else None for v, ok in zip(a, clip.valid)]
                      for k, a in per_frame.items()}
    if clip.masks is not None and len(clip) > 1:
        source = metrics.BoxMasks(boxes, clip.frame_shape) if masks is None else masks
        seg = metrics.summarize_masks(source, clip.masks, per_frame=True)
        m["per_frame"].update(j=[_finite(v) for v in seg.pop("j")], f=[_finite(v) for v in seg.pop("f")])
        m.update(seg, mask_source="box" if masks is None else "tracker")
    return m


def timing_of(run: ClipRun) -> Timing:
    """The :class:`~jwnn.timing.Timing` of a clip run: ``update`` of frames 1..T-1 is the stepping,
    ``init`` (which compiles) the set-up, decoding of frames 1..T-1 apart."""
    return Timing(len(run.boxes), float(np.sum(run.update_seconds[1:])), float(run.init_seconds),
                  float(np.sum(run.decode_seconds[1:])), "host")


def result_paths(out, tracker: str, clip: str) -> tuple[Path, Path]:
    """``(boxes .txt, record .json)`` of one tracker on one clip."""
    d = Path(out) / RESULTS / tracker
    return d / f"{clip}.txt", d / f"{clip}.json"


def write_boxes(path: Path, boxes) -> None:
    b = np.asarray(boxes, dtype=np.float64)
    atomic.write_text(path, "".join(f"{x:.4f},{y:.4f},{w:.4f},{h:.4f}\n" for x, y, w, h in b))


def read_boxes_file(path) -> np.ndarray:
    """The ``[T, 4]`` boxes of a result ``.txt``."""
    rows = [l for l in Path(path).read_text().splitlines() if l.strip()]
    return np.array([[float(v) for v in l.split(",")] for l in rows], dtype=np.float64).reshape(-1, 4)


def _canonical(config):
    if config is None:
        return None
    if hasattr(config, "to_dict"):
        return config.to_dict()
    if isinstance(config, dict):
        return config
    return repr(config)


def settings_hash(tracker: str, config=None, seed: int = 0, grid: str = "exact") -> str:
    """What made a result, as 16 hex digits: the tracker name, its settings (a TrackerConfig, a dict
    or None), the seed and the retina grid (``"exact"``: each clip on its own grid, as alone)."""
    key = {"tracker": tracker, "settings": _canonical(config), "seed": int(seed), "grid": str(grid)}
    text = json.dumps(_clean(key), sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def write_result(out, tracker: str, clip: Clip, boxes, record: dict) -> dict:
    """Write the boxes and the JSON record (status ok) of one finished clip; returns the record."""
    txt, js = result_paths(out, tracker, clip.name)
    write_boxes(txt, boxes)
    rec = {"tracker": tracker, "clip": clip.name, "status": "ok", "frames": len(clip),
           "sr_radius": SR_RADIUS, "code_version": code_version(),
           "frames_without_truth": int((~np.asarray(clip.valid)).sum()),
           "skipped_frames": [{"frame": i, "error": why} for i, why in clip.skipped_frames.items()], **record}
    atomic.write_text(js, json.dumps(_clean(rec), indent=1))
    return rec


def write_failure(out, tracker: str, clip_name: str, error: BaseException | str,
                  settings_hash: str | None = None) -> dict:
    """Record a failed clip (the error, the frame when one failed, the traceback) and remove any
    stale boxes file."""
    txt, js = result_paths(out, tracker, clip_name)
    if isinstance(error, BaseException):
        msg = f"{type(error).__name__}: {error}"
        tb = "".join(traceback.format_exception(type(error), error, error.__traceback__))
    else:
        msg, tb = str(error), ""
    rec = {"tracker": tracker, "clip": clip_name, "status": "failed", "error": msg, "traceback": tb,
           "settings_hash": settings_hash, "code_version": code_version()}
    if isinstance(error, FrameError) and error.frame is not None:
        rec["frame"] = error.frame
    if txt.exists():
        txt.unlink()
    atomic.write_text(js, json.dumps(rec, indent=1))
    return rec


def read_record(out, tracker: str, clip: str) -> dict | None:
    _, js = result_paths(out, tracker, clip)
    if not js.is_file():
        return None
    try:
        return json.loads(js.read_text())
    except (OSError, json.JSONDecodeError):
        return None


def is_complete(out, tracker: str, clip: str, n_frames: int | None = None,
                settings_hash: str | None = None) -> bool:
    """True when the clip's record says ok (made with ``settings_hash``, when given) and its boxes
    file has every frame."""
    rec = read_record(out, tracker, clip)
    if rec is None or rec.get("status") != "ok":
        return False
    if settings_hash is not None and rec.get("settings_hash") != settings_hash:
        return False
    txt, _ = result_paths(out, tracker, clip)
    if not txt.is_file():
        return False
    n = rec.get("frames") if n_frames is None else n_frames
    try:
        return len(read_boxes_file(txt)) == n
    except (OSError, ValueError):
        return False


def check_resume(out, tracker: str, clips: Sequence[Clip], settings_hash: str, force: bool = False) -> list[str]:
    """Clips of ``tracker`` complete in ``out`` but made with other settings than ``settings_hash``.

    Raises :func:`resume_error` naming them unless ``force`` (then the caller redoes them); returns them.
    """
    other = [c.name for c in clips if is_complete(out, tracker, c.name, len(c))
             and not is_complete(out, tracker, c.name, len(c), settings_hash)]
    if other and not force:
        raise resume_error(out, [(tracker, c) for c in other])
    return other


def resume_error(out, pairs: Sequence[tuple[str, str]]) -> ResumeError:
    """The refusal to resume over ``(tracker, clip)`` results made with other settings."""
    shown = ", ".join(f"{t}/{c}" for t, c in pairs[:4]) + (f" and {len(pairs) - 4} more" if len(pairs) > 4 else "")
    return ResumeError(f"{Path(out) / RESULTS} holds results made with other settings ({shown}); resuming would "
                       "mix two configurations: use --force to redo them, --no-resume to redo every clip, or "
                       "another --out")


# ----------------------------------------------------------------------------- one tracker, one clip
def track_clip(tracker, clip: Clip, progress: bool = False) -> ClipRun:
    """Run an ``init`` / ``update`` tracker over ``clip`` from its first box, timing each call."""
    T = len(clip)
    boxes = np.empty((T, 4), np.float64)
    upd, dec = np.zeros(T), np.zeros(T)
    t0 = now()
    frame = clip.frame(0)
    dec[0] = now() - t0
    box = as_box(clip.first_box)
    if callable(getattr(tracker, "want_masks", None)):  # a tracker that can skip its masks on a box-only clip
        tracker.want_masks(clip.masks is not None)
    t0 = now()
    tracker.init(frame, box)
    init_s = now() - t0
    boxes[0] = box
    has_mi = hasattr(tracker, "mi_centre")
    mis = np.empty((T, 2), np.float64) if has_mi else None
    if has_mi:
        mis[0] = tracker.mi_centre
    has_mask = getattr(tracker, "mask_cells", None) is not None  # cells over the box just returned
    cells = [np.asarray(tracker.mask_cells, bool)] if has_mask else None  # frame 0: for_clip replaces it
    name = getattr(tracker, "name", type(tracker).__name__)
    for i in tqdm(range(1, T), desc=f"{name} {clip.name}", unit="frame", disable=not progress, leave=False):
        t0 = now()
        frame = clip.frame(i)
        dec[i] = now() - t0
        t0 = now()
        b = tracker.update(frame)
        upd[i] = now() - t0
        boxes[i] = np.asarray(b, dtype=np.float64).reshape(4)
        if has_mi:
            mis[i] = tracker.mi_centre
        if has_mask:
            cells.append(np.asarray(tracker.mask_cells, bool))
    masks = None
    if has_mask:
        from jwnn.track.mask import for_clip

        masks = for_clip(np.stack(cells), boxes, clip)
    return ClipRun(boxes, mis, upd, dec, init_s, masks)


def settings_of(tracker) -> dict | None:
    cfg = getattr(tracker, "config", None)
    if cfg is None:
        return None
    if hasattr(cfg, "to_dict"):
        return cfg.to_dict()
    try:
        return dict(cfg)
    except (TypeError, ValueError):
        return {"repr": repr(cfg)}


def evaluate_clip(out, name: str, tracker, clip: Clip, progress: bool = False,
                  settings_hash: str | None = None) -> dict:
    """Track, score and write one clip; returns its record."""
    run = track_clip(tracker, clip, progress=progress)
    m = clip_metrics(run.boxes, clip, run.mi_centres, run.masks)
    per_frame = m.pop("per_frame")
    t = timing_of(run).record()
    m["fps"] = t["fps"]
    rec = {"mode": "single", "sr_radius": SR_RADIUS, "metrics": m, "timing": t,
           "per_frame": per_frame, "settings": settings_of(tracker), "settings_hash": settings_hash}
    return write_result(out, name, clip, run.boxes, rec)


# ----------------------------------------------------------------------------- many trackers, many clips
def load_clips(clips: Iterable, on_error: Callable[[str, BaseException], None]) -> list[Clip]:
    """Load each entry (a Clip, or a path for :func:`jwnn.clips.load_clip`); failures go to on_error."""
    out = []
    for c in clips:
        if isinstance(c, Clip):
            out.append(c)
            continue
        try:
            out.append(load_clip(c))
        except Exception as e:  # noqa: BLE001 - recorded, the rest go on
            on_error(Path(c).name, e)
    return out


def run(
    trackers: Sequence,
    clips: Sequence,
    out,
    *,
    config=None,
    seed: int = 0,
    resume: bool = True,
    force: bool = False,
    progress: bool = True,
    on_record: Callable[[dict], None] | None = None,
) -> dict[str, dict[str, dict]]:
    """Run every tracker on every clip (one at a time), writing results as each clip finishes.

    Args:
      trackers: names of :mod:`jwnn.evaluate.registry`, or ``(name, factory)`` pairs where
        ``factory()`` returns a fresh tracker (one per clip), or ``(name, factory, settings)``
        triples (``settings`` goes into the :func:`settings_hash`).
      clips: Clip objects or paths (``load_clip``).
      out: output folder (``results/`` is created under it).
      config: settings for the registry's factories (the DRASiW TrackerConfig or dict).
      resume: skip clips already complete in ``out`` with the same settings (:func:`check_resume`
        refuses, before anything runs, when some were made with other settings).
      force: redo the clips made with other settings instead of refusing.
      on_record: called with each record this run writes (ok or failed), e.g. to print a line.

    Returns ``{tracker: {clip: record}}`` (records of skipped clips are read back from disk).
    """
    from jwnn.evaluate import registry

    entries = []
    for t in trackers:
        if isinstance(t, str):
            name = registry.get(t).name
            entries.append((name, lambda t=t: registry.make(t, config=config, seed=seed),
                            settings_hash(name, config, seed)))
        else:
            name, factory, *settings = t
            entries.append((name, factory, settings_hash(name, settings[0] if settings else None, seed)))
    results: dict[str, dict[str, dict]] = {n: {} for n, _, _ in entries}
    note = on_record or (lambda rec: None)

    def load_failed(clip_name, e):
        for n, _, h in entries:
            results[n][clip_name] = write_failure(out, n, clip_name, e, h)
            note(results[n][clip_name])

    loaded = load_clips(clips, load_failed)
    if resume:
        for n, _, h in entries:
            check_resume(out, n, loaded, h, force)
    jobs = [(n, f, h, c) for n, f, h in entries for c in loaded]
    bar = tqdm(jobs, desc="eval", unit="clip", disable=not progress)
    for name, factory, h, clip in bar:
        bar.set_postfix_str(f"{name} {clip.name}")
        if resume and is_complete(out, name, clip.name, len(clip), h):
            results[name][clip.name] = read_record(out, name, clip.name)
            continue
        try:
            results[name][clip.name] = evaluate_clip(out, name, factory(), clip, progress=progress,
                                                     settings_hash=h)
        except KeyboardInterrupt:
            raise
        except Exception as e:  # noqa: BLE001 - recorded, the rest go on
            results[name][clip.name] = write_failure(out, name, clip.name, e, h)
        note(results[name][clip.name])
    return results
