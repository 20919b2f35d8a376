"""``jwnn track CLIP``: track a clip folder (OTB layout or frames) or a video file and write its
boxes, metrics, masks, TE plot and video (:func:`write_outputs`; ``jwnn demo`` writes the same).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jwnn import atomic
from jwnn.cli.common import (add_progress, add_skip_bad_frames, add_tracker_options, format_table, frame_report,
                             load_user_clip, parse_box, progress_wanted, remove_stale, stopped_at,
                             tracker_config, write_table)

TRACK_OUTPUTS = ("boxes.txt", "metrics.json", "te.png", "track.mp4")  # what a rerun may leave stale


def frame_stems(clip) -> list[str]:
    """The file stem of every frame (``00000`` ... when the frames are not files): mask file names."""
    paths = getattr(clip.frames, "paths", None)
    if paths is None and isinstance(clip.frames, (list, tuple)):
        paths = clip.frames
    if paths is not None and len(paths) == len(clip):
        return [Path(p).stem for p in paths]
    return [f"{i:05d}" for i in range(len(clip))]


def write_masks(folder: Path, masks, stems) -> Path:
    """One PNG per frame, 0/255 (DAVIS layout: ``folder/<frame stem>.png``), each written atomically."""
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    for i, stem in enumerate(stems):
        ok, png = cv2.imencode(".png", masks[i].astype(np.uint8) * 255)
        if not ok:
            raise OSError(f"could not encode the mask of frame {i} for {folder / f'{stem}.png'}")
        with atomic.replacing(folder / f"{stem}.png") as tmp:
            tmp.write_bytes(png.tobytes())
    return folder


def write_outputs(clip, result, out: Path, video: bool = True, video_frames: int | None = None,
                  masks: bool = True, mask_refine: str = "none") -> dict:
    """Metrics, per-frame boxes, object masks, TE plot and (optionally) the side-by-side video of a
    tracked clip. On a clip with masks metrics.json holds the DAVIS J and F of the tracker's masks.
    ``mask_refine="grabcut"`` refines every mask on the host (:func:`jwnn.track.mask.grabcut_refine`)
    before it is scored, written and drawn; metrics.json then also holds the J and F without it.

    Every file is written atomically; outputs of an earlier run into ``out`` that this one does not
    write (``track.mp4`` with ``video=False``, ``te.png`` without truth) are removed. A track that
    ended at a bad frame (``result.failure``) writes the frames before it and records the failure.
    """
    from jwnn import metrics, viz
    from jwnn.track import summarize
    from jwnn.track.mask import refine_masks, result_masks, threshold_of

    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    boxes = result.boxes
    full = clip
    if result.frames < len(clip):
        clip = clip.subclip(0, result.frames, name=clip.name)
    paths["boxes"] = write_table(out / "boxes.txt", boxes, "%.2f")
    has_truth = bool(np.asarray(clip.valid)[1:].any()) if len(clip) > 1 else False
    report = {"clip": clip.name, "frames": len(clip), "retina": list(result.retina),
              "config": result.config.to_dict(), "compile_seconds": result.compile_seconds,
              "fps": result.fps, "end_to_end_fps": result.end_to_end_fps, **frame_report(full, len(clip))}
    if result.failure is not None:
        report["failure"] = dict(result.failure, clip_frames=len(full))
    if has_truth:
        report["overall"] = summarize(result, clip)
        if clip.phases:
            report["phases"] = metrics.summarize_phases(
                boxes, clip.boxes, clip.valid, clip.phases, radius=metrics.SR_RADIUS,
                mi_centres=result.outputs.mi_centre, seconds=result.step_seconds)
        te = metrics.point_error(result.outputs.mi_centre, clip.boxes)
        ce = metrics.centre_error(boxes, clip.boxes)
        k = metrics.sr_threshold(clip.first_box, metrics.SR_RADIUS)
        paths["te_plot"] = viz.plot_errors(out / "te.png", {"TE (MI centre)": te, "CE (box centre)": ce},
                                           clip.phases, title=f"DRASiW on {clip.name}", threshold=k)
    has_images = np.ndim(result.outputs.retina) == 3  # tracked with keep_images=True
    obj = result_masks(result, clip) if has_images else None
    step_obj = obj
    if obj is not None and mask_refine != "none":  # refined once, then scored, written and drawn
        refined = refine_masks(obj, clip, result.outputs.box[: len(clip)], mask_refine)
        obj = [refined[i] for i in range(len(clip))]
    if obj is not None and clip.masks is not None and len(clip) > 1:
        seg = metrics.summarize_masks(obj, clip.masks)
        report["segmentation"] = {**seg, "mask_source": "tracker", "mask_threshold": threshold_of(result.config),
                                  "mask_refine": mask_refine}
        if mask_refine != "none":
            report["segmentation"]["unrefined"] = metrics.summarize_masks(step_obj, clip.masks)
    paths["metrics"] = atomic.write_text(out / "metrics.json", json.dumps(report, indent=2, default=float))
    if masks and obj is not None:
        paths["masks"] = write_masks(out / "masks", obj, frame_stems(clip))
    if video:
        o = result.outputs
        n = len(clip) if video_frames is None else min(video_frames, len(clip))

        def frames():
            for i in range(n):
                truth = clip.boxes[i] if clip.valid[i] else None
                yield viz.panel(clip.frame(i), o.box[i], truth, o.mi_centre[i], o.retina[i], o.mental[i],
                                o.response_map[i], caption=f"{clip.name} #{i}  r={o.response[i]:.2f}",
                                mask=None if obj is None else obj[i])

        paths["video"] = viz.write_video(out / "track.mp4", frames(), fps=min(clip.fps, 30.0))
    remove_stale(out, TRACK_OUTPUTS, paths.values())
    return {"report": report, "paths": paths}


def print_summary(done: dict) -> None:
    rep = done["report"]
    print(f"tracked {rep['clip']}: {rep['frames']} frames, retina {rep['retina'][0]}x{rep['retina'][1]} cells, "
          f"{rep['fps']:.0f} fps in the tracker ({rep['end_to_end_fps']:.0f} fps end to end)")
    rows = {}
    if "phases" in rep:
        rows.update(rep["phases"])
    if "overall" in rep:
        rows["overall"] = rep["overall"]
    if rows:
        print(format_table(rows))
    if "segmentation" in rep:
        s = rep["segmentation"]
        refined = f", refined by {s['mask_refine']}" if s.get("mask_refine", "none") != "none" else ""
        print(f"mask (DAVIS, frames 1..T-1{refined}): " + "  ".join(
            f"{k.replace('_', ' ')} {s[k]:.3f}" for k in ("j_mean", "j_recall", "j_decay", "f_mean", "f_recall", "f_decay")))
    for name, path in done["paths"].items():
        print(f"  {name:8s} {path}")
    skipped = rep["skipped_frames"]
    if skipped:
        print(f"  skipped {len(skipped)} bad frames: {', '.join(str(s['frame']) for s in skipped[:10])}"
              f"{' ...' if len(skipped) > 10 else ''} (replaced by the frame before; see metrics.json)")


def track_and_write(clip, config, args, out: Path) -> int:
    from jwnn.track import track

    out.mkdir(parents=True, exist_ok=True)  # a folder that cannot be made fails before the tracking
    result = track(clip, config, progress=progress_wanted(args))
    print_summary(write_outputs(clip, result, out, video=not args.no_video, masks=not args.no_masks,
                                mask_refine=args.mask_refine))
    if result.failure is not None:
        raise stopped_at(result.failure, result.frames, out)
    return 0


def add_output_options(p) -> None:
    """The output flags of demo and track (video, masks, mask refinement) and progress."""
    p.add_argument("--no-video", action="store_true", help="skip the side-by-side video (removes an old one)")
    p.add_argument("--no-masks", action="store_true", help="skip writing masks/<frame>.png")
    p.add_argument("--mask-refine", choices=("none", "grabcut"), default="none",
                   help="refine each mask on the host with GrabCut seeded by it (~30-120 ms per frame) "
                        "before it is written and scored; default none")
    add_progress(p)


def add_parser(subparsers):
    """Add ``track`` to the ``jwnn`` command line; returns its parser."""
    p = subparsers.add_parser("track", help="track a clip folder (OTB layout or frames) or a video file")
    p.add_argument("clip", help="clip folder or video file")
    p.add_argument("--box", type=parse_box, help="first box x,y,w,h (needed without ground truth)")
    p.add_argument("--out", help="output folder (default runs/<clip>)")
    add_skip_bad_frames(p)
    add_tracker_options(p)
    add_output_options(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    clip = load_user_clip(args)
    config = tracker_config(args)
    return track_and_write(clip, config, args, Path(args.out) if args.out else Path("runs") / clip.name)
