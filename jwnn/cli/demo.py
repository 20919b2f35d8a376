"""``jwnn demo``: track the built-in, generated dough clip and write what ``jwnn track`` writes."""
from __future__ import annotations

from pathlib import Path

from jwnn.cli.common import add_tracker_options, dough_clip, tracker_config
from jwnn.cli.track import add_output_options, track_and_write


def add_parser(subparsers):
    """Add ``demo`` to the ``jwnn`` command line; returns its parser."""
    p = subparsers.add_parser("demo", help="track the built-in dough clip and write a video, a TE plot and metrics")
    p.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    p.add_argument("--seed", type=int, default=0, help="seed of the generated clip")
    p.add_argument("--frames", type=int, default=300, help="frames of the generated clip")
    add_tracker_options(p)
    add_output_options(p)
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    clip = dough_clip(args)
    config = tracker_config(args)
    print(f"jwnn demo: built-in dough clip (seed {args.seed}, {len(clip)} frames, "
          f"{clip.frame_shape[1]}x{clip.frame_shape[0]}), filter {config.encoder.name}")
    return track_and_write(clip, config, args, Path(args.out))
