"""Clips: frames + ground truth (:class:`Clip`), loaders for OTB folders, frame folders and videos,
and the built-in generated "dough" clip (:func:`make_dough_clip`)."""
from jwnn.clips.clip import Clip, ClipError, FrameError, ImageFiles, MaskFiles, read_image
from jwnn.clips.loaders import (
    VideoFrames,
    list_clips,
    load_clip,
    load_frames,
    load_otb,
    load_video,
    read_boxes,
    read_fps,
    save_clip,
)
from jwnn.clips.synthetic import DEFAULT_PHASES, PHASE_NAMES, make_dough_clip

__all__ = [
    "Clip",
    "ClipError",
    "FrameError",
    "ImageFiles",
    "MaskFiles",
    "VideoFrames",
    "read_image",
    "read_boxes",
    "read_fps",
    "load_otb",
    "save_clip",
    "load_frames",
    "load_video",
    "load_clip",
    "list_clips",
    "make_dough_clip",
    "DEFAULT_PHASES",
    "PHASE_NAMES",
]
