"""``jwnn follow CLIP``: the simulated follower (:func:`jwnn.track.follow.follow`) from the command line.

Writes ``metrics.json`` (the follower's and the tracker's metrics, the settings), ``camera.txt`` and
``boxes.txt`` (per-frame camera window and tracker box in frame pixels), ``pointing_error.png``
(pointing error and true target offset over time) and prints a short table. ``CLIP`` is a clip
folder or video (as ``jwnn track``) or ``default`` for the built-in dough clip. Errors and files
follow ``jwnn track`` (one-line user errors, atomic outputs, stale ones removed); a frame that
cannot be read stops the follower with its error (``--skip-bad-frames`` replaces it instead).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from jwnn import atomic
from jwnn.cli.common import (add_progress, add_skip_bad_frames, add_tracker_options, dough_clip, format_table,
                             frame_report, load_user_clip, parse_box, progress_wanted, remove_stale, stopped_at,
                             tracker_config, write_table)
from jwnn.errors import JwnnError, SettingsError

FOLLOW_OUTPUTS = ("metrics.json", "camera.txt", "boxes.txt", "pointing_error.png")

FOLLOW_KEYS = ("frames", "pointing_error", "pointing_error_max", "target_offset", "failures", "frames_out",
               "window_exits", "frames_at_border", "quality", "fps")
TRACK_KEYS = ("sr", "te", "te_until_failure", "ce", "precision20")


def _load(args):
    if args.clip == "default":
        if args.box is not None:
            raise SettingsError("--box is not used with the built-in clip (it has exact boxes)")
        return dough_clip(args)
    return load_user_clip(args)


def parse_camera(text):
    """``--camera``: a fraction of each frame side or ``W,H`` pixels (an argparse type)."""
    import argparse

    parts = [p for p in text.replace(" ", "").split(",") if p]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise argparse.ArgumentTypeError(f"--camera is a fraction (e.g. 0.6) or W,H pixels; got {text!r}") from None
    if len(vals) == 1:
        return vals[0]
    if len(vals) == 2:
        return tuple(vals)
    raise argparse.ArgumentTypeError(f"--camera is a fraction (e.g. 0.6) or W,H pixels; got {text!r}")


def write_follow_outputs(clip, result, out: Path) -> dict:
    """Metrics JSON, per-frame camera/boxes and the pointing-error plot of a follower run."""
    from jwnn import viz

    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "camera.txt", result.camera, "%.0f")
    write_table(out / "boxes.txt", result.boxes, "%.2f")
    report = {"clip": clip.name, "frames": len(result.boxes), "eps": result.eps, "camera": list(result.camera_size),
              "config": result.config.to_dict(), "metrics": result.metrics, **frame_report(clip, len(result.boxes))}
    if result.failure is not None:
        report["failure"] = dict(result.failure, clip_frames=len(clip))
    atomic.write_text(out / "metrics.json", json.dumps(report, indent=2, default=float))
    series = {"pointing error (prediction window)": result.pointing_error}
    if np.any(np.isfinite(result.target_offset)):
        series["target offset (truth)"] = result.target_offset
    plot = viz.plot_errors(out / "pointing_error.png", series, clip.phases,
                           title=f"follower on {clip.name} (eps {result.eps:g}, camera "
                                 f"{result.camera_size[0]}x{result.camera_size[1]})",
                           ylabel="distance from the camera centre (px)")
    remove_stale(out, FOLLOW_OUTPUTS, FOLLOW_OUTPUTS)
    return {"metrics": out / "metrics.json", "plot": plot, "camera": out / "camera.txt", "boxes": out / "boxes.txt"}


def format_follow(result) -> str:
    """The short stdout table: follower metrics, then the tracker's in frame coordinates."""
    m = result.metrics
    lines = [format_table({"follower": m}, FOLLOW_KEYS)]
    if "tracking" in m:
        lines.append(format_table({"tracker": m["tracking"]}, TRACK_KEYS))
    return "\n".join(lines)


def run(args) -> int:
    from jwnn.track.follow import follow

    clip = _load(args)
    config = tracker_config(args)
    try:
        result = follow(clip, config, camera=args.camera, eps=args.eps, progress=progress_wanted(args))
    except JwnnError:
        raise
    except (TypeError, ValueError) as e:
        raise SettingsError(str(e)) from None
    out = Path(args.out) if args.out else Path("runs") / f"follow_{clip.name}"
    paths = write_follow_outputs(clip, result, out)
    print(f"followed {clip.name}: {len(result.boxes)} frames, "
          f"camera {result.camera_size[0]}x{result.camera_size[1]} px, "
          f"eps {result.eps:g}, filter {config.encoder.name}, "
          f"{'policy ' + config.memory.policy if config.memory.KIND == 'single' else 'two-class memory'}")
    print(format_follow(result))
    for name, path in paths.items():
        print(f"  {name:8s} {path}")
    if result.failure is not None:
        raise stopped_at(result.failure, len(result.boxes), out)
    return 0


def add_parser(subparsers):
    """Add ``follow`` to the ``jwnn`` command line; returns its parser."""
    from jwnn.track.follow import DEFAULT_CAMERA, DEFAULT_EPS

    p = subparsers.add_parser("follow", help="simulate the WiSARD follower: a camera window moved by the servo law")
    p.add_argument("clip", help="clip folder or video file, or 'default' for the built-in dough clip")
    p.add_argument("--box", type=parse_box, help="first box x,y,w,h (needed without ground truth)")
    p.add_argument("--out", help="output folder (default runs/follow_<clip>)")
    p.add_argument("--eps", type=float, default=DEFAULT_EPS, help=f"servo gain (default {DEFAULT_EPS}; 0 = fixed camera)")
    p.add_argument("--camera", type=parse_camera, default=DEFAULT_CAMERA,
                   help=f"camera window: fraction of each frame side (default {DEFAULT_CAMERA}) or W,H pixels")
    p.add_argument("--seed", type=int, default=0, help="seed of the built-in clip (CLIP = default)")
    p.add_argument("--frames", type=int, default=300, help="frames of the built-in clip (CLIP = default)")
    add_tracker_options(p, preset="paper")  # the follower paper's tracker
    add_skip_bad_frames(p)
    add_progress(p)
    p.set_defaults(func=run)
    return p


__all__ = ["add_parser", "run", "write_follow_outputs", "format_follow", "parse_camera"]
