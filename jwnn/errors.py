"""The user errors of jwnn: one base type, :class:`JwnnError`, for everything that is wrong with what
the user gave (a clip, a setting, an output folder) rather than with jwnn itself.

The command line prints a ``JwnnError`` as one line, ``jwnn <subcommand>: <message>``, and exits 2;
anything else is a bug and keeps its traceback (exit 1). The messages say what is wrong and, where
there is one, what to do. :class:`JwnnWarning` is the category of jwnn's own warnings (the command
line prints each as one line).
"""
from __future__ import annotations

__all__ = ["JwnnError", "ClipError", "FrameError", "NeedsBoxError", "SettingsError", "ResumeError",
           "JwnnWarning"]


class JwnnError(Exception):
    """Something the user gave cannot be used; the message names it and says what to do."""


class ClipError(JwnnError, ValueError):
    """A clip cannot be used as given; the message names the problem (and the file)."""


class FrameError(ClipError):
    """One frame of a clip cannot be read (missing, empty, truncated or corrupt).

    ``frame``: its index in the clip (None until the clip knows it); ``path``: its file, if any.
    """

    def __init__(self, message: str, frame: int | None = None, path=None):
        super().__init__(message)
        self.frame, self.path = frame, path


class NeedsBoxError(ClipError):
    """A clip has frames but no ground truth, so it needs a first box from the caller."""


class SettingsError(JwnnError, ValueError):
    """A tracker or command setting is unknown or out of range."""


class ResumeError(JwnnError):
    """An output folder holds results made with other settings than the ones asked for."""


class JwnnWarning(UserWarning):
    """A jwnn warning about the user's data (e.g. ground truth and frames of different lengths)."""
