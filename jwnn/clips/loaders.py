"""Loaders that build a :class:`~jwnn.clips.clip.Clip` from an OTB folder, a plain folder of frames
or a video file, plus :func:`load_clip` that picks one by looking at the path.

OTB layout: ``<clip>/img/*.jpg|png`` (sorted by name, numbers compared as numbers) and
``<clip>/groundtruth_rect.txt``, one ``x,y,w,h`` a line with comma, tab or whitespace delimiters
(:func:`read_boxes`: a row that does not parse is an error naming the file and line; NaN rows and
empty lines mean "no truth for this frame"; rows of 8 numbers, a VOT polygon, become its
axis-aligned hull). An optional ``masks/`` folder (e.g. DAVIS) is attached
as lazy masks matched to the frames by file stem. The frame rate is read from ``fps.txt`` (one
number) when present, else 30.
"""
from __future__ import annotations

import os
import re
import warnings
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from jwnn.clips.clip import Clip, ImageFiles, MaskFiles
from jwnn.errors import ClipError, JwnnWarning, NeedsBoxError
from jwnn.interface import as_box

__all__ = [
    "IMAGE_EXTENSIONS",
    "VIDEO_EXTENSIONS",
    "GT_NAMES",
    "DEFAULT_FPS",
    "read_boxes",
    "read_fps",
    "image_files",
    "VideoFrames",
    "load_otb",
    "save_clip",
    "load_frames",
    "load_video",
    "load_clip",
    "list_clips",
]

IMAGE_EXTENSIONS = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")
VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".mpg", ".mpeg", ".m4v", ".wmv")
GT_NAMES = ("groundtruth_rect.txt", "groundtruth.txt")
DEFAULT_FPS = 30.0
_SPLIT = re.compile(r"[,;\s]+")


def _natural_key(p: Path):
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


def image_files(folder: str | os.PathLike) -> list[Path]:
    """Image files directly in ``folder``, sorted by name with numbers compared as numbers."""
    folder = Path(folder)
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS]
    return sorted(files, key=_natural_key)


def _frames_folder(path: Path) -> Path:
    """``path/img`` when it exists (OTB layout), else ``path`` itself."""
    return path / "img" if (path / "img").is_dir() else path


def _find_gt(path: Path) -> Path | None:
    for name in GT_NAMES:
        if (path / name).is_file():
            return path / name
    return None


def read_boxes(path: str | os.PathLike) -> np.ndarray:
    """Ground-truth boxes ``[T, 4]`` float64 from a text file, one box a line (line i = frame i).

    Delimiters: comma, semicolon, tab or spaces. 4 numbers are ``x, y, w, h``; 8 numbers are a
    polygon (VOT) turned into its axis-aligned hull. Numbers are Python floats, so ``NaN``, ``inf``
    and values too large for a float (read as inf) are accepted; such a row, an empty line in the
    middle, or a box with ``w <= 0`` or ``h <= 0`` means "no truth for this frame" (the validity
    rule marks it invalid and every metric skips it). Trailing empty lines are dropped. Anything
    else (text, another count of numbers) raises ClipError naming the file and the line.
    """
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise ClipError(f"cannot read ground truth {path}: {e}") from e
    while lines and not lines[-1].strip():
        lines.pop()
    out = np.full((len(lines), 4), np.nan)
    for i, line in enumerate(lines):
        fields = [f for f in _SPLIT.split(line.strip()) if f]
        if not fields:
            continue
        try:
            vals = [float(f) for f in fields]
        except ValueError:
            bad = next(f for f in fields if not _is_float(f))
            raise ClipError(f"ground truth {path}, line {i + 1}: {bad[:40]!r} is not a number "
                            "(a row is x,y,w,h; NaN for a frame without truth)") from None
        if len(vals) == 4:
            out[i] = vals
        elif len(vals) == 8:
            xs, ys = np.array(vals[0::2]), np.array(vals[1::2])
            with np.errstate(invalid="ignore"):
                out[i] = [xs.min(), ys.min(), xs.max() - xs.min(), ys.max() - ys.min()]
        else:
            raise ClipError(f"ground truth {path}, line {i + 1}: {len(vals)} numbers; a row is 4 "
                            "(x,y,w,h) or 8 (a polygon)")
    return out


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_fps(folder: str | os.PathLike, default: float = DEFAULT_FPS) -> float:
    """The number in ``folder/fps.txt`` when present and positive, else ``default``."""
    f = Path(folder) / "fps.txt"
    if f.is_file():
        try:
            v = float(f.read_text().split()[0])
            if np.isfinite(v) and v > 0:
                return v
        except (ValueError, IndexError):
            pass
        warnings.warn(f"{f} holds no positive number; using {default} fps", JwnnWarning, stacklevel=3)
    return float(default)


def _warn_length(name: str, nf: int, nb: int) -> int:
    """Warn (one line) that ``nb`` truth rows do not match ``nf`` frames; returns the shorter."""
    n = min(nf, nb)
    more = "ground-truth rows" if nb > nf else "frames"
    warnings.warn(f"clip {name!r}: {nb} ground-truth rows for {nf} frames ({abs(nb - nf)} more {more}); "
                  f"using the first {n}", JwnnWarning, stacklevel=4)
    return n


def _match_length(name: str, frames: Any, boxes: np.ndarray):
    nf, nb = len(frames), len(boxes)
    if nf == nb:
        return frames, boxes
    n = _warn_length(name, nf, nb)
    if nf > n:
        frames = ImageFiles(frames.paths[:n]) if isinstance(frames, ImageFiles) else frames[:n]
    return frames, boxes[:n]


def _attach_masks(path: Path, files: list[Path]) -> MaskFiles | None:
    mdir = path / "masks"
    if not mdir.is_dir():
        return None
    by_stem = {p.stem: p for p in image_files(mdir)}
    paths = [by_stem.get(f.stem) for f in files]
    if any(p is None for p in paths):
        missing = sum(p is None for p in paths)
        warnings.warn(f"{mdir}: {missing} frames have no mask; masks not attached", JwnnWarning, stacklevel=3)
        return None
    return MaskFiles(paths)


def _need_dir(path: Path) -> None:
    if not path.exists():
        raise ClipError(f"clip path does not exist: {path}")
    if not path.is_dir():
        raise ClipError(f"expected a clip folder, got a file: {path}")


def _files_or_fail(path: Path) -> list[Path]:
    folder = _frames_folder(path)
    files = image_files(folder)
    if not files:
        raise ClipError(f"no frames: no {'/'.join(IMAGE_EXTENSIONS)} files in {folder}")
    return files


def load_otb(path: str | os.PathLike, gt: str | os.PathLike | None = None) -> Clip:
    """An OTB-layout folder: ``img/`` frames + ``groundtruth_rect.txt`` (or ``gt``, a file path).

    A ground-truth count that does not match the frames warns (saying by how many) and both are
    cut to the shorter. Masks in ``masks/`` are attached when every frame has one.
    """
    path = Path(path)
    _need_dir(path)
    files = _files_or_fail(path)
    gt_path = Path(gt) if gt is not None else _find_gt(path)
    if gt_path is None or not gt_path.is_file():
        raise ClipError(f"no ground truth in {path} (looked for {', '.join(GT_NAMES)})")
    boxes = read_boxes(gt_path)
    if len(boxes) == 0:
        raise ClipError(f"ground truth {gt_path} has no rows")
    frames, boxes = _match_length(path.name, ImageFiles(files), boxes)
    masks = _attach_masks(path, frames.paths)
    return Clip(name=path.name, frames=frames, boxes=boxes, fps=read_fps(path), masks=masks)


def save_clip(clip: Clip, path: str | os.PathLike, ext: str = ".png", overwrite: bool = False) -> Path:
    """Write ``clip`` as the OTB folder that :func:`load_otb` reads back: ``img/00000<ext>``...,
    ``groundtruth_rect.txt`` (to 4 decimals; frames without valid truth as ``nan`` rows), ``fps.txt`` and, when the
    clip has masks, ``masks/00000.png``... (0 / 255, the DAVIS layout). ``.png`` frames come back
    bit for bit; ``.jpg`` is smaller and lossy. An existing non-empty ``path`` is an error unless
    ``overwrite`` (then the images already in its ``img/`` and ``masks/`` are removed first, so that
    no frame of the old clip stays). Returns ``path``."""
    path = Path(path)
    ext = ext if ext.startswith(".") else "." + ext
    if ext.lower() not in IMAGE_EXTENSIONS:
        raise ValueError(f"frame extension must be one of {IMAGE_EXTENSIONS}; got {ext!r}")
    if path.exists() and (not path.is_dir() or any(path.iterdir())) and not overwrite:
        raise ClipError(f"{path} exists and is not an empty folder (pass overwrite=True to write into it)")
    for sub in ("img", "masks"):
        if (path / sub).is_dir():
            for f in image_files(path / sub):
                f.unlink()
    (path / "img").mkdir(parents=True, exist_ok=True)
    if clip.masks is not None:
        (path / "masks").mkdir(exist_ok=True)
    for i in range(len(clip)):
        if not cv2.imwrite(str(path / "img" / f"{i:05d}{ext}"), cv2.cvtColor(clip.frame(i), cv2.COLOR_RGB2BGR)):
            raise ClipError(f"could not write frame {i} to {path / 'img'}")
        if clip.masks is not None:
            cv2.imwrite(str(path / "masks" / f"{i:05d}.png"), clip.mask(i).astype(np.uint8) * 255)
    boxes = np.where(np.asarray(clip.valid)[:, None], np.asarray(clip.boxes, np.float64), np.nan)
    np.savetxt(path / GT_NAMES[0], boxes, delimiter=",", fmt="%.4f")
    (path / "fps.txt").write_text(f"{clip.fps:g}\n")
    return path


def _first_box_only(box: Any, n: int) -> np.ndarray:
    try:
        b = as_box(box)
    except ValueError as e:
        raise ClipError(f"first box: {e}") from e
    boxes = np.full((n, 4), np.nan)
    boxes[0] = b
    return boxes


def load_frames(path: str | os.PathLike, box: Any) -> Clip:
    """A folder of frames (``path/img/`` or ``path`` itself) plus one box for frame 0.

    The other frames have no truth (NaN rows, invalid).
    """
    path = Path(path)
    _need_dir(path)
    files = _files_or_fail(path)
    return Clip(
        name=path.name,
        frames=ImageFiles(files),
        boxes=_first_box_only(box, len(files)),
        fps=read_fps(path),
    )


class VideoFrames:
    """Frame source over a video file read with ``cv2.VideoCapture`` (RGB on access).

    The frame count is found by grabbing through the file once at construction (container counts
    are not reliable). Reading forward is sequential; going back reopens the file and skips ahead.
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)
        cap = self._open()
        fps = cap.get(cv2.CAP_PROP_FPS)
        self.fps = float(fps) if np.isfinite(fps) and fps > 0 else DEFAULT_FPS
        n = 0
        while cap.grab():
            n += 1
        cap.release()
        self._n = n
        self._cap = None
        self._next = 0

    def _open(self):
        cap = cv2.VideoCapture(os.fspath(self.path))
        if not cap.isOpened():
            raise ClipError(f"cannot open video {self.path}")
        return cap

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int) -> np.ndarray:
        if not -self._n <= i < self._n:
            raise IndexError(f"video {self.path} has {self._n} frames; asked for frame {i}")
        i %= self._n
        if self._cap is None or i < self._next:
            if self._cap is not None:
                self._cap.release()
            self._cap, self._next = self._open(), 0
        while self._next < i:
            if not self._cap.grab():
                raise ClipError(f"unreadable frame {self._next} of video {self.path}")
            self._next += 1
        ok, img = self._cap.read()
        if not ok or img is None:
            raise ClipError(f"unreadable frame {i} of video {self.path}")
        self._next = i + 1
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)

    def __del__(self):
        cap = getattr(self, "_cap", None)
        if cap is not None:
            cap.release()

    def __repr__(self) -> str:
        return f"VideoFrames({self.path}, {self._n} frames, {self.fps:g} fps)"


def load_video(path: str | os.PathLike, box: Any = None, gt: Any = None) -> Clip:
    """A video file; truth from ``gt`` (a file path or an array ``[T, 4]``) and/or a first ``box``.

    fps comes from the container. With both, ``box`` replaces the first truth row.
    """
    path = Path(path)
    if not path.exists():
        raise ClipError(f"video does not exist: {path}")
    if box is None and gt is None:
        raise NeedsBoxError(f"video {path} has no ground truth ({path.stem}.txt beside it) and no first box")
    frames = VideoFrames(path)
    if len(frames) == 0:
        raise ClipError(f"no frames: video {path} decodes to 0 frames")
    if gt is not None:
        boxes = read_boxes(gt) if isinstance(gt, (str, os.PathLike)) else np.asarray(gt, float)
        if boxes.ndim != 2 or boxes.shape[1] != 4:
            raise ClipError(f"video {path}: ground truth must be [T, 4]; got shape {boxes.shape}")
        if len(boxes) != len(frames):
            n = _warn_length(path.stem, len(frames), len(boxes))
            boxes = boxes[:n]
            frames._n = n
        if box is not None:
            boxes = boxes.copy()
            boxes[0] = _first_box_only(box, 1)[0]
    else:
        boxes = _first_box_only(box, len(frames))
    return Clip(name=path.stem, frames=frames, boxes=boxes, fps=frames.fps)


def load_clip(path: str | os.PathLike, box: Any = None) -> Clip:
    """Load whatever ``path`` is: an OTB folder (has a ground-truth file), a plain folder of frames
    (needs ``box``) or a video file (needs ``box`` unless a ``<stem>.txt`` truth sits beside it).

    With an OTB folder a given ``box`` replaces the first truth row (the start box).
    """
    path = Path(path)
    if not path.exists():
        raise ClipError(f"clip path does not exist: {path}")
    if path.is_dir():
        if _find_gt(path) is not None:
            clip = load_otb(path)
            if box is not None:
                boxes = clip.boxes.copy()
                boxes[0] = _first_box_only(box, 1)[0]
                clip = Clip(clip.name, clip.frames, boxes, None, clip.fps, clip.masks, clip.phases)
            return clip
        files = _files_or_fail(path)
        if box is None:
            raise NeedsBoxError(f"{path} has {len(files)} frames but no ground truth "
                                f"({' or '.join(GT_NAMES)}) and no first box")
        return load_frames(path, box)
    if path.suffix.lower() in IMAGE_EXTENSIONS:
        raise ClipError(f"{path} is a single image; give the folder of frames")
    side = path.with_suffix(".txt")
    return load_video(path, box=box, gt=side if side.is_file() else None)


def list_clips(root: str | os.PathLike) -> list[Path]:
    """Clip folders directly under ``root`` (frames and a ground-truth file), sorted by name."""
    root = Path(root)
    _need_dir(root)
    out = []
    for p in sorted(root.iterdir(), key=_natural_key):
        if p.is_dir() and _find_gt(p) is not None and _frames_folder(p).is_dir():
            if image_files(_frames_folder(p)):
                out.append(p)
    return out
