"""The ``jwnn`` command line: ``demo``, ``track``, ``eval`` and ``follow``."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

METRIC_KEYS = ("frames", "sr", "precision20", "auc", "te", "te_until_failure", "ce")


def parse_box(text: str) -> tuple:
    try:
        vals = tuple(float(v) for v in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a box is x,y,w,h numbers; got {text!r}") from None
    if len(vals) != 4:
        raise argparse.ArgumentTypeError(f"a box is 4 numbers x,y,w,h; got {len(vals)}")
    return vals


def parse_settings(items) -> dict:
    """``key=value`` pairs (values parsed as JSON when they can be) -> dict."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise SystemExit(f"jwnn: a setting is key=value; got {item!r}")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def make_config(args, **extra):
    """The tracker config of ``--preset`` (default or paper) with ``--filter`` and ``--set`` applied.

    A new ``filter`` without ``filter_params`` starts from that filter's own defaults."""
    from jwnn.track import TrackerConfig

    settings = parse_settings(getattr(args, "set", None))
    settings.update({k: v for k, v in extra.items() if v is not None})
    if getattr(args, "filter", None):
        settings["filter"] = args.filter
    try:
        base = TrackerConfig.paper() if getattr(args, "preset", None) == "paper" else TrackerConfig()
        if "filter" in settings and "filter_params" not in settings and settings["filter"] != base.filter:
            settings["filter_params"] = {}
        return TrackerConfig.from_dict({**base.to_dict(), **settings})
    except (TypeError, ValueError) as e:
        raise SystemExit(f"jwnn: bad tracker setting: {e}") from None


def format_table(rows: dict, keys=METRIC_KEYS) -> str:
    """A plain-text table, one row per name."""
    head = ["", *keys]
    lines = [head] + [[name] + [_fmt(r.get(k)) for k in keys] for name, r in rows.items()]
    widths = [max(len(str(line[i])) for line in lines) for i in range(len(head))]
    return "\n".join("  ".join(str(c).rjust(w) for c, w in zip(line, widths)) for line in lines)


def _fmt(v):
    if v is None:
        return "-"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.3f}"


def frame_stems(clip) -> list[str]:
    """The file stem of every frame (``00000`` ... when the frames are not files): mask file names."""
    paths = getattr(clip.frames, "paths", None)
    if paths is None and isinstance(clip.frames, (list, tuple)):
        paths = clip.frames
    if paths is not None and len(paths) == len(clip):
        return [Path(p).stem for p in paths]
    return [f"{i:05d}" for i in range(len(clip))]


def write_masks(folder: Path, masks, stems) -> Path:
    """One PNG per frame, 0/255 (DAVIS layout: ``folder/<frame stem>.png``)."""
    import cv2

    folder.mkdir(parents=True, exist_ok=True)
    for i, stem in enumerate(stems):
        if not cv2.imwrite(str(folder / f"{stem}.png"), masks[i].astype(np.uint8) * 255):
            raise OSError(f"could not write {folder / f'{stem}.png'}")
    return folder


def write_outputs(clip, result, out: Path, video: bool = True, video_frames: int | None = None,
                  masks: bool = True) -> dict:
    """Metrics, per-frame boxes, object masks, TE plot and (optionally) the side-by-side video of a
    tracked clip. On a clip with masks metrics.json holds the DAVIS J and F of the tracker's masks."""
    from jwnn import metrics, viz
    from jwnn.track import summarize
    from jwnn.track.mask import result_masks, threshold_of

    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    boxes = result.boxes
    np.savetxt(out / "boxes.txt", boxes, fmt="%.2f", delimiter=",")
    paths["boxes"] = out / "boxes.txt"
    has_truth = bool(np.asarray(clip.valid)[1:].any()) if len(clip) > 1 else False
    report = {"clip": clip.name, "frames": len(clip), "retina": list(result.retina),
              "config": result.config.to_dict(), "compile_seconds": result.compile_seconds,
              "fps": result.fps, "end_to_end_fps": result.end_to_end_fps}
    if has_truth:
        report["overall"] = summarize(result, clip)
        if clip.phases:
            report["phases"] = metrics.summarize_phases(
                boxes, clip.boxes, clip.valid, clip.phases, radius=result.config.radius,
                mi_centres=result.outputs.mi_centre, seconds=result.step_seconds)
        te = metrics.point_error(result.outputs.mi_centre, clip.boxes)
        ce = metrics.centre_error(boxes, clip.boxes)
        k = metrics.sr_threshold(clip.first_box, result.config.radius)
        paths["te_plot"] = viz.plot_errors(out / "te.png", {"TE (MI centre)": te, "CE (box centre)": ce},
                                           clip.phases, title=f"DRASiW on {clip.name}", threshold=k)
    has_images = np.ndim(result.outputs.retina) == 3  # tracked with keep_images=True
    obj = result_masks(result, clip) if has_images else None
    if obj is not None and clip.masks is not None and len(clip) > 1:
        seg = metrics.summarize_masks(obj, clip.masks)
        report["segmentation"] = {**seg, "mask_source": "tracker", "mask_threshold": threshold_of(result.config)}
    (out / "metrics.json").write_text(json.dumps(report, indent=2, default=float))
    paths["metrics"] = out / "metrics.json"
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
    return {"report": report, "paths": paths}


def _print_summary(done: dict) -> None:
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
        print("mask (DAVIS, frames 1..T-1): " + "  ".join(
            f"{k.replace('_', ' ')} {s[k]:.3f}" for k in ("j_mean", "j_recall", "j_decay", "f_mean", "f_recall", "f_decay")))
    for name, path in done["paths"].items():
        print(f"  {name:8s} {path}")


def cmd_demo(args) -> int:
    from jwnn.clips.synthetic import make_dough_clip
    from jwnn.track import track

    clip = make_dough_clip(seed=args.seed, n_frames=args.frames)
    config = make_config(args)
    print(f"jwnn demo: built-in dough clip (seed {args.seed}, {len(clip)} frames, "
          f"{clip.frame_shape[1]}x{clip.frame_shape[0]}), filter {config.filter}")
    result = track(clip, config, progress=not args.quiet)
    _print_summary(write_outputs(clip, result, Path(args.out), video=not args.no_video, masks=not args.no_masks))
    return 0


def cmd_track(args) -> int:
    from jwnn.clips import load_clip
    from jwnn.clips.clip import ClipError
    from jwnn.track import track

    try:
        clip = load_clip(args.clip, box=args.box)
    except (ClipError, FileNotFoundError) as e:
        raise SystemExit(f"jwnn track: {e}") from None
    config = make_config(args)
    out = Path(args.out) if args.out else Path("runs") / clip.name
    result = track(clip, config, progress=not args.quiet)
    _print_summary(write_outputs(clip, result, out, video=not args.no_video, masks=not args.no_masks))
    return 0


def _common(p, preset: str = "default"):
    p.add_argument("--preset", choices=("default", "paper"), default=preset,
                   help=f"tracker preset: default (two-class memory, several codes, scales) or paper "
                        f"(the pizza-making papers' tracker exactly); default {preset}")
    p.add_argument("--filter", help="binarisation filter (gregor, otsu, kalman, kirsch, graycolour, grabcut)")
    p.add_argument("--set", nargs="*", metavar="KEY=VALUE", help="tracker settings, e.g. n=8 radius=10 cap=8")
    p.add_argument("--no-video", action="store_true", help="skip the side-by-side video")
    p.add_argument("--no-masks", action="store_true", help="skip writing masks/<frame>.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jwnn", description="Tracking deformable objects with weightless neural networks.")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("demo", help="track the built-in dough clip and write a video, a TE plot and metrics")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--seed", type=int, default=0, help="seed of the generated clip")
    p.add_argument("--frames", type=int, default=300, help="frames of the generated clip")
    _common(p)
    p.set_defaults(func=cmd_demo)
    p = sub.add_parser("track", help="track a clip folder (OTB layout or frames) or a video file")
    p.add_argument("clip", help="clip folder or video file")
    p.add_argument("--box", type=parse_box, help="first box x,y,w,h (needed without ground truth)")
    p.add_argument("--out", help="output folder (default runs/<clip>)")
    _common(p)
    p.set_defaults(func=cmd_track)

    from jwnn.cli_eval import add_eval_parser
    from jwnn.follow_cli import add_parser as add_follow_parser

    add_eval_parser(sub)
    add_follow_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
