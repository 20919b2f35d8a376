"""What the ``jwnn`` subcommands share: the parser class, the shared flags (``--preset`` /
``--filter`` / ``--set``, progress, bad frames), the tracker config they give, clip loading, and
plain-text tables and files.

Tracker settings are read by :mod:`jwnn.settings` (the one grammar of ``--set`` and ``--sweep``).
"""
from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

from jwnn import atomic
from jwnn.errors import ClipError, FrameError, NeedsBoxError, SettingsError

METRIC_KEYS = ("frames", "sr", "precision20", "auc", "te", "te_until_failure", "ce")
FILTER_HELP = "binarisation filter (gregor, otsu, kalman, kirsch, graycolour, grabcut, multi)"
SET_HELP = ("tracker settings key=value, e.g. n=8 radius=10 scales=[0.95,1,1.05] filter_params.alpha=0.4 "
            "(or a JSON object / .json file); one value each, tuples in brackets (jwnn.settings)")


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``jwnn <subcommand>: <message> (see --help)``, exit 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


# ----------------------------------------------------------------------------- shared flags
def add_progress(p) -> None:
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--progress", action="store_true",
                   help="progress bars even when stderr is not a terminal (default: only on a terminal)")


def progress_wanted(args) -> bool:
    """Progress bars: ``--progress`` forces them, ``--quiet`` drops them, else only on a terminal."""
    if getattr(args, "progress", False):
        return True
    return not getattr(args, "quiet", False) and sys.stderr.isatty()


def add_skip_bad_frames(p) -> None:
    p.add_argument("--skip-bad-frames", action="store_true",
                   help="replace a frame that cannot be read (empty, truncated, corrupt) by the one before "
                        "and count it, instead of stopping there")


def add_set(p) -> None:
    """``--set KEY=VALUE ...`` (repeatable; the items add up)."""
    p.add_argument("--set", nargs="*", action="extend", metavar="KEY=VALUE", help=SET_HELP)


def add_tracker_options(p, preset: str = "default") -> None:
    """``--preset``, ``--filter`` and ``--set``: the tracker of demo, track and follow."""
    p.add_argument("--preset", choices=("default", "paper"), default=preset,
                   help=f"tracker preset: default (two-class memory, several codes, scales) or paper "
                        f"(the pizza-making papers' tracker exactly); default {preset}")
    p.add_argument("--filter", help=FILTER_HELP)
    add_set(p)


def tracker_config(args):
    """The TrackerConfig of ``--preset`` (default or paper) with ``--set`` and then ``--filter``
    applied (:func:`jwnn.settings.apply`: another filter starts from its own defaults)."""
    from jwnn import settings
    from jwnn.track import TrackerConfig

    changes = settings.parse(getattr(args, "set", None))
    if getattr(args, "filter", None):
        changes["filter"] = args.filter
    base = TrackerConfig.paper() if getattr(args, "preset", None) == "paper" else TrackerConfig()
    return settings.apply(base, changes)


def parse_box(text: str) -> tuple:
    """``--box x,y,w,h`` (an argparse type)."""
    try:
        vals = tuple(float(v) for v in text.replace(" ", "").split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"a box is x,y,w,h numbers; got {text!r}") from None
    if len(vals) != 4:
        raise argparse.ArgumentTypeError(f"a box is 4 numbers x,y,w,h; got {len(vals)}")
    return vals


# ----------------------------------------------------------------------------- clips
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


def frame_report(clip, frames: int | None = None) -> dict:
    """What the outputs say about the clip's first ``frames`` frames (default all): those without
    truth, those skipped as bad."""
    return {"frames_without_truth": int((~np.asarray(clip.valid)[:frames]).sum()),
            "skipped_frames": [{"frame": i, "error": why} for i, why in clip.skipped_frames.items()]}


def stopped_at(failure: dict, frames: int, out: Path) -> FrameError:
    """The user error of a run that stopped at a bad frame after writing the ``frames`` before it."""
    return FrameError(f"{failure['error']}; wrote the {frames} frames before it to {out} "
                      "(--skip-bad-frames skips bad frames)", frame=failure["frame"])


# ----------------------------------------------------------------------------- tables and files
def format_number(v) -> str:
    """A table cell: ``-`` for None, integers as they are, other numbers with 3 decimals."""
    if v is None:
        return "-"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.3f}"


def format_table(rows: dict, keys=METRIC_KEYS) -> str:
    """A plain-text table, one row per name."""
    head = ["", *keys]
    lines = [head] + [[name] + [format_number(r.get(k)) for k in keys] for name, r in rows.items()]
    widths = [max(len(str(line[i])) for line in lines) for i in range(len(head))]
    return "\n".join("  ".join(str(c).rjust(w) for c, w in zip(line, widths)) for line in lines)


def write_table(path: Path, rows, fmt: str) -> Path:
    """``np.savetxt`` (comma-separated) written atomically."""
    buf = io.StringIO()
    np.savetxt(buf, rows, fmt=fmt, delimiter=",")
    return atomic.write_text(path, buf.getvalue())


def remove_stale(out: Path, names, written) -> None:
    """Remove the outputs ``names`` in ``out`` that this run did not write (and killed runs' temp files)."""
    keep = {Path(p).name for p in written}
    for n in names:
        if n not in keep and (out / n).is_file():
            (out / n).unlink()
    for p in out.glob(".*"):
        if p.is_file() and atomic.is_temporary(p):
            p.unlink(missing_ok=True)
