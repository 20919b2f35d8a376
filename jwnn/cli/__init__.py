"""The ``jwnn`` command line: ``demo``, ``track``, ``eval`` and ``follow``, one module each.

- :mod:`jwnn.cli.common`: the parser class, the shared flags (``--preset`` / ``--filter`` /
  ``--set``, progress, bad frames), the tracker config they give, clip loading, tables and files;
- :mod:`jwnn.cli.demo`, :mod:`jwnn.cli.track`, :mod:`jwnn.cli.evaluate` (``eval``),
  :mod:`jwnn.cli.follow`: each has ``add_parser(subparsers)`` and ``run(args) -> int``;
- this module: :func:`build_parser` (the subcommands' wiring), :func:`dispatch` (the one error
  handler) and :func:`main`, the ``jwnn`` script (``python -m jwnn`` and ``python -m jwnn.cli`` too).

Tracker settings (``--set``, ``--sweep``) are read by :mod:`jwnn.settings`.

Every subcommand runs under one handler (:func:`dispatch`): a user error
(:class:`jwnn.errors.JwnnError`, a bad argument, or an OSError about a path, e.g. an output folder
that cannot be written) prints one line ``jwnn <subcommand>: <what is wrong and what to do>`` on
stderr and exits 2; jwnn's warnings print as one line each; anything else is a bug and keeps its
traceback (exit 1).
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings

from jwnn import cache
from jwnn.cli import demo, evaluate, follow, track
from jwnn.cli.common import Parser
from jwnn.errors import JwnnError, JwnnWarning

#: The subcommand modules, in ``jwnn --help`` order.
COMMANDS = (demo, track, evaluate, follow)

__all__ = ["COMMANDS", "build_parser", "dispatch", "main"]


def build_parser() -> argparse.ArgumentParser:
    """The ``jwnn`` parser with every subcommand of :data:`COMMANDS`."""
    parser = Parser(prog="jwnn", description="Tracking deformable objects with weightless neural networks.")
    sub = parser.add_subparsers(dest="command", required=True)
    for command in COMMANDS:
        command.add_parser(sub)
    for p in sub.choices.values():
        p.add_argument("--no-compile-cache", action="store_true",
                       help="do not read or write JAX's persistent compilation cache (default: on, in "
                            "$JWNN_CACHE_DIR or ~/.cache/jwnn/xla; jwnn.cache)")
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


def dispatch(parser: argparse.ArgumentParser, argv=None) -> int:
    """Parse ``argv`` and run the chosen subcommand under the one error handler (module doc)."""
    args = parser.parse_args(argv)
    prog = f"{parser.prog} {args.command}"
    # ffmpeg's own console messages inside OpenCV ("moov atom not found", ...): our errors name the file
    os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")
    if not getattr(args, "no_compile_cache", False) and cache.wanted():
        cache.enable()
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
    """The ``jwnn`` script."""
    return dispatch(build_parser(), argv)
