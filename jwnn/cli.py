"""The ``jwnn`` command line: ``demo``, ``track``, ``eval`` and ``follow``.

Every sub-command runs under one handler (:func:`run`): a user error (:class:`jwnn.errors.JwnnError`,
a bad argument, or an OSError about a path, e.g. an output folder that cannot be written) prints
one line ``jwnn <subcommand>: <what is wrong and what to do>`` on stderr and exits 2; jwnn's
warnings print as one line each; anything else is a bug and keeps its traceback (exit 1).
"""
from __future__ import annotations

import argparse
import io
import json
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from jwnn import atomic
from jwnn.errors import ClipError, FrameError, JwnnError, JwnnWarning, NeedsBoxError, SettingsError

METRIC_KEYS = ("frames", "sr", "precision20", "auc", "te", "te_until_failure", "ce")
TRACK_OUTPUTS = ("boxes.txt", "metrics.json", "te.png", "track.mp4")  # what a rerun may leave stale


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``jwnn <subcommand>: <message> (see --help)``, exit 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def progress_wanted(args) -> bool:
    """Progress bars: ``--progress`` forces them, ``--quiet`` drops them, else only on a terminal."""
    if getattr(args, "progress", False):
        return True
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


def remove_stale(out: Path, names, written) -> None:
    """Remove the outputs ``names`` in ``out`` that this run did not write (and killed runs' temp files)."""
    keep = {Path(p).name for p in written}
    for n in names:
        if n not in keep and (out / n).is_file():
            (out / n).unlink()
    for p in out.glob(".*"):
        if p.is_file() and atomic.is_temporary(p):
            p.unlink(missing_ok=True)


def dough_clip(args):
    """The built-in clip for ``--seed`` / ``--frames`` (a bad ``--frames`` is a user error)."""
    from jwnn.clips.synthetic import make_dough_clip

    if args.seed < 0:
        raise SettingsError(f"--seed must be >= 0; got {args.seed}")
    try:
        return make_dough_clip(seed=args.seed, n_frames=args.frames)
    except ClipError as e:
        raise SettingsError(f"--frames {args.frames}: {e}") from None


def load_user_clip(args):
    """``args.clip`` (folder or video) with ``args.box``; the hint names ``--box`` when one is needed."""
    from jwnn.clips import load_clip

    try:
        clip = load_clip(args.clip, box=args.box)
    except NeedsBoxError as e:
        raise NeedsBoxError(f"{e}; give the first box with --box x,y,w,h") from None
    except OSError as e:
        raise ClipError(f"cannot read {args.clip}: {e}") from None
    clip.skip_bad_frames = bool(getattr(args, "skip_bad_frames", False))
    return clip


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
            raise SettingsError(f"--set: a setting is key=value; got {item!r}")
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
        raise SettingsError(f"bad tracker setting: {e}") from None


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


def write_table(path: Path, rows, fmt: str) -> Path:
    """``np.savetxt`` (comma-separated) written atomically."""
    buf = io.StringIO()
    np.savetxt(buf, rows, fmt=fmt, delimiter=",")
    return atomic.write_text(path, buf.getvalue())


def frame_report(clip, frames: int | None = None) -> dict:
    """What the outputs say about the clip's first ``frames`` frames (default all): those without
    truth, those skipped as bad."""
    return {"frames_without_truth": int((~np.asarray(clip.valid)[:frames]).sum()),
            "skipped_frames": [{"frame": i, "error": why} for i, why in clip.skipped_frames.items()]}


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
        refined = f", refined by {s['mask_refine']}" if s.get("mask_refine", "none") != "none" else ""
        print(f"mask (DAVIS, frames 1..T-1{refined}): " + "  ".join(
            f"{k.replace('_', ' ')} {s[k]:.3f}" for k in ("j_mean", "j_recall", "j_decay", "f_mean", "f_recall", "f_decay")))
    for name, path in done["paths"].items():
        print(f"  {name:8s} {path}")
    skipped = rep["skipped_frames"]
    if skipped:
        print(f"  skipped {len(skipped)} bad frames: {', '.join(str(s['frame']) for s in skipped[:10])}"
              f"{' ...' if len(skipped) > 10 else ''} (replaced by the frame before; see metrics.json)")


def _track_and_write(clip, config, args, out: Path) -> int:
    from jwnn.track import track

    out.mkdir(parents=True, exist_ok=True)  # a folder that cannot be made fails before the tracking
    result = track(clip, config, progress=progress_wanted(args))
    _print_summary(write_outputs(clip, result, out, video=not args.no_video, masks=not args.no_masks,
                                 mask_refine=args.mask_refine))
    if result.failure is not None:
        raise stopped_at(result.failure, result.frames, out)
    return 0


def stopped_at(failure: dict, frames: int, out: Path) -> FrameError:
    """The user error of a run that stopped at a bad frame after writing the ``frames`` before it."""
    return FrameError(f"{failure['error']}; wrote the {frames} frames before it to {out} "
                      "(--skip-bad-frames skips bad frames)", frame=failure["frame"])


def cmd_demo(args) -> int:
    clip = dough_clip(args)
    config = make_config(args)
    print(f"jwnn demo: built-in dough clip (seed {args.seed}, {len(clip)} frames, "
          f"{clip.frame_shape[1]}x{clip.frame_shape[0]}), filter {config.filter}")
    return _track_and_write(clip, config, args, Path(args.out))


def cmd_track(args) -> int:
    clip = load_user_clip(args)
    config = make_config(args)
    return _track_and_write(clip, config, args, Path(args.out) if args.out else Path("runs") / clip.name)


def add_progress(p) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--progress", action="store_true",
                   help="progress bars even when stderr is not a terminal (default: only on a terminal)")


def add_skip_bad_frames(p) -> None:
    p.add_argument("--skip-bad-frames", action="store_true",
                   help="replace a frame that cannot be read (empty, truncated, corrupt) by the one before "
                        "and count it, instead of stopping there")


def _common(p, preset: str = "default"):
    p.add_argument("--preset", choices=("default", "paper"), default=preset,
                   help=f"tracker preset: default (two-class memory, several codes, scales) or paper "
                        f"(the pizza-making papers' tracker exactly); default {preset}")
    p.add_argument("--filter", help="binarisation filter (gregor, otsu, kalman, kirsch, graycolour, grabcut, multi)")
    p.add_argument("--set", nargs="*", metavar="KEY=VALUE", help="tracker settings, e.g. n=8 radius=10 cap=8")
    p.add_argument("--no-video", action="store_true", help="skip the side-by-side video (removes an old one)")
    p.add_argument("--no-masks", action="store_true", help="skip writing masks/<frame>.png")
    p.add_argument("--mask-refine", choices=("none", "grabcut"), default="none",
                   help="refine each mask on the host with GrabCut seeded by it (~30-120 ms per frame) "
                        "before it is written and scored; default none")
    add_progress(p)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="jwnn", description="Tracking deformable objects with weightless neural networks.")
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
    add_skip_bad_frames(p)
    _common(p)
    p.set_defaults(func=cmd_track)

    from jwnn.cli_eval import add_eval_parser
    from jwnn.follow_cli import add_parser as add_follow_parser

    add_eval_parser(sub)
    add_follow_parser(sub)
    return parser


def _one_line_warnings(prog: str):
    default = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, JwnnWarning):
            print(f"{prog}: warning: {message}", file=sys.stderr if file is None else file)
        else:
            default(message, category, filename, lineno, file, line)

    return show


def _user_error(prog: str, message: str) -> int:
    sys.stdout.flush()
    print(f"{prog}: {' '.join(message.split())}", file=sys.stderr)
    return 2


def run(parser: argparse.ArgumentParser, argv=None) -> int:
    """Parse ``argv`` and run the chosen sub-command under the one error handler (module doc)."""
    args = parser.parse_args(argv)
    prog = f"{parser.prog} {args.command}"
    # ffmpeg's own console messages inside OpenCV ("moov atom not found", ...): our errors name the file
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    with warnings.catch_warnings():
        warnings.showwarning = _one_line_warnings(prog)
        try:
            return args.func(args)
        except JwnnError as e:
            return _user_error(prog, str(e))
        except OSError as e:
            if e.filename is None:  # not about a path the user gave: a bug, keep the traceback
                raise
            return _user_error(prog, f"cannot use {e.filename}: {e.strerror or e}")
        except KeyboardInterrupt:
            sys.stdout.flush()
            print(f"{prog}: interrupted", file=sys.stderr)
            return 130


def main(argv=None) -> int:
    return run(build_parser(), argv)


if __name__ == "__main__":
    sys.exit(main())
