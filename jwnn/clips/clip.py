"""A tracking clip: lazily decoded RGB frames, ground-truth boxes with a validity mask, frame rate.

Frames are RGB ``uint8 [H, W, 3]`` (DESIGN.md, Conventions); boxes are ``(x, y, w, h)`` float64
``[T, 4]``; a frame's truth is valid when its four values are finite and ``w > 0`` and ``h > 0``.

A frame source is anything with ``__len__`` and ``__getitem__(i) -> RGB uint8 [H, W, 3]``: an
in-memory array ``[T, H, W, 3]``, :class:`ImageFiles` or a plain list of paths (decoded on access), or
:class:`~jwnn.clips.loaders.VideoFrames`. Masks, when present, are a source of ``bool [H, W]``
(an array ``[T, H, W]`` or :class:`MaskFiles`).
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

import cv2
import numpy as np

from jwnn.errors import ClipError, FrameError
from jwnn.interface import check_box_in_frame, check_frame
from jwnn.metrics import valid_boxes

__all__ = ["ClipError", "FrameError", "Clip", "ImageFiles", "MaskFiles", "read_image", "image_damage"]

_JPEG_START, _JPEG_END = b"\xff\xd8", b"\xff\xd9"
_PNG_START, _PNG_END = b"\x89PNG\r\n\x1a\n", b"IEND\xaeB`\x82"


def image_damage(data: np.ndarray | bytes) -> str | None:
    """Why the bytes of a JPEG or PNG file are cut short (None when they look whole, or for other
    formats). A JPEG must end with its end-of-image marker (trailing zero padding allowed), a PNG
    with its IEND chunk: a file cut anywhere fails this check, whereas the decoder would return the
    half-decoded picture with only a console warning."""
    b = bytes(data[:8]) if not isinstance(data, bytes) else data[:8]
    tail = bytes(data[-64:]) if len(data) >= 64 else bytes(data)
    if b[:2] == _JPEG_START and not tail.rstrip(b"\x00").endswith(_JPEG_END):
        return f"truncated JPEG: {len(data)} bytes, no end-of-image marker"
    if b[:8] == _PNG_START and not tail.rstrip(b"\x00").endswith(_PNG_END):
        return f"truncated PNG: {len(data)} bytes, no IEND chunk"
    return None


def read_image(path: str | os.PathLike) -> np.ndarray:
    """Decode one image file to RGB ``uint8 [H, W, 3]``.

    FrameError naming the file when it is missing, empty, cut short (:func:`image_damage`) or not
    an image the decoder reads.
    """
    try:
        data = np.fromfile(os.fspath(path), np.uint8)
    except OSError as e:
        raise FrameError(f"unreadable frame: {path} ({e.strerror or e})", path=path) from None
    if data.size == 0:
        raise FrameError(f"unreadable frame: {path} (empty file, 0 bytes)", path=path)
    damage = image_damage(data)
    if damage is not None:
        raise FrameError(f"unreadable frame: {path} ({damage})", path=path)
    img = cv2.imdecode(data, cv2.IMREAD_COLOR)
    if img is None:
        raise FrameError(f"unreadable frame: {path} (not an image the decoder reads)", path=path)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


class ImageFiles:
    """Frame source over image files, decoded on access with ``cv2.imread`` + ``cvtColor``."""

    def __init__(self, paths: Sequence[str | os.PathLike]):
        self.paths = [Path(p) for p in paths]

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> np.ndarray:
        return read_image(self.paths[i])

    def __repr__(self) -> str:
        first = self.paths[0].parent if self.paths else "-"
        return f"ImageFiles({len(self)} files in {first})"


class MaskFiles:
    """Mask source over image files (e.g. DAVIS 0/255 PNGs): ``bool [H, W]`` = pixel > 127."""

    def __init__(self, paths: Sequence[str | os.PathLike]):
        self.paths = [Path(p) for p in paths]

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> np.ndarray:
        m = cv2.imread(os.fspath(self.paths[i]), cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise ClipError(f"unreadable mask: {self.paths[i]}")
        return m > 127


class _Slice:
    """A lazy window ``[start, stop)`` of a frame or mask source."""

    def __init__(self, source: Any, start: int, stop: int):
        self.source, self.start, self.stop = source, start, stop

    def __len__(self) -> int:
        return self.stop - self.start

    def __getitem__(self, i: int):
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame {i} out of range for {len(self)} frames")
        return self.source[self.start + (i % len(self))]


def _describe(source: Any, i: int) -> str:
    paths = getattr(source, "paths", None)
    if paths is None and isinstance(source, (list, tuple)) and isinstance(source[i], (str, os.PathLike)):
        paths = source
    return f"frame {i} ({paths[i]})" if paths is not None else f"frame {i}"


@dataclass(eq=False)
class Clip:
    """Frames, ground truth and metadata of one sequence.

    Attributes:
      name: clip name (folder or file stem).
      frames: lazy frame source, ``len`` = T, ``frames[i] -> uint8 [H, W, 3]`` RGB.
      boxes: ``[T, 4]`` float64 truth boxes ``(x, y, w, h)``; NaN rows where there is none.
      valid: ``[T]`` bool; always and-ed with the validity rule of ``boxes``.
      fps: frame rate of the recording (30 when unknown).
      masks: optional lazy source or array ``[T, H, W]`` of bool object masks.
      phases: optional ``[(name, start, stop)]`` half-open frame ranges.
      skip_bad_frames: a frame after frame 0 that cannot be read (:class:`FrameError`: missing,
        empty, truncated, corrupt or of another size) is replaced by the last good frame before it
        (the tracker sees no motion there) and recorded in :attr:`skipped_frames`; False (default):
        :meth:`frame` raises the FrameError.

    Construction checks that there are frames, that boxes / valid / masks have one row per frame,
    that the phases fit, and decodes frame 0 to check that the first box is valid and overlaps the
    frame. Every access through :meth:`frame` checks the frame against frame 0's size;
    :meth:`check` does so for every frame at once.
    """

    name: str
    frames: Any
    boxes: np.ndarray
    valid: np.ndarray | None = None
    fps: float = 30.0
    masks: Any = None
    phases: list[tuple[str, int, int]] | None = None
    skip_bad_frames: bool = False
    _shape: tuple[int, int] | None = field(default=None, repr=False, compare=False)
    _skipped: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        T = len(self.frames)
        if T == 0:
            raise ClipError(f"clip {self.name!r} has no frames")
        b = np.asarray(self.boxes, dtype=np.float64)
        if b.ndim != 2 or b.shape[1] != 4:
            raise ClipError(f"clip {self.name!r}: boxes must be [T, 4]; got shape {b.shape}")
        if b.shape[0] != T:
            raise ClipError(f"clip {self.name!r}: {b.shape[0]} boxes for {T} frames")
        self.boxes = b
        v = valid_boxes(b)
        if self.valid is not None:
            given = np.asarray(self.valid)
            if given.shape != (T,):
                raise ClipError(f"clip {self.name!r}: valid must be [{T}]; got shape {given.shape}")
            v = v & given.astype(bool)
        self.valid = v
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise ClipError(f"clip {self.name!r}: fps must be > 0; got {self.fps}")
        self.fps = float(self.fps)
        if self.masks is not None and len(self.masks) != T:
            raise ClipError(f"clip {self.name!r}: {len(self.masks)} masks for {T} frames")
        if self.phases is not None:
            phases = []
            for entry in self.phases:
                name, a, c = entry
                if not 0 <= int(a) < int(c) <= T:
                    raise ClipError(
                        f"clip {self.name!r}: phase {name!r} [{a}, {c}) does not fit {T} frames"
                    )
                phases.append((str(name), int(a), int(c)))
            self.phases = phases
        self._check_first_box()

    # ------------------------------------------------------------------ access
    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self) -> Iterator[np.ndarray]:
        for i in range(len(self)):
            yield self.frame(i)

    @property
    def frame_shape(self) -> tuple[int, int]:
        """``(H, W)`` of frame 0 (decoded once)."""
        if self._shape is None:
            f = self._decode(0)
            self._shape = (int(f.shape[0]), int(f.shape[1]))
        return self._shape

    def _decode(self, i: int) -> np.ndarray:
        try:
            f = self.frames[i]
            if isinstance(f, (str, os.PathLike)):  # a plain list of file paths
                f = read_image(f)
        except FrameError as e:
            raise FrameError(f"clip {self.name!r}, frame {i}: {e}", frame=i, path=e.path) from None
        except ClipError:
            raise
        except (OSError, cv2.error) as e:
            raise FrameError(f"clip {self.name!r}: unreadable {_describe(self.frames, i)}: {e}", frame=i) from e
        try:
            return check_frame(f)
        except ValueError as e:
            raise FrameError(f"clip {self.name!r}: {_describe(self.frames, i)}: {e}", frame=i) from e

    def _checked(self, i: int) -> np.ndarray:
        f = self._decode(i)
        if i == 0 and self._shape is None:
            self._shape = (int(f.shape[0]), int(f.shape[1]))
        elif f.shape[:2] != self.frame_shape:
            H, W = self.frame_shape
            raise FrameError(
                f"clip {self.name!r}: frames of changing size: {_describe(self.frames, i)} is "
                f"{f.shape[1]}x{f.shape[0]} but frame 0 is {W}x{H}", frame=i
            )
        return f

    def frame(self, i: int) -> np.ndarray:
        """Frame ``i`` as RGB ``uint8 [H, W, 3]``; FrameError if it cannot be read or differs in
        size from frame 0 (with ``skip_bad_frames``: the last good frame before it, see the class)."""
        T = len(self)
        if not -T <= i < T:
            raise IndexError(f"clip {self.name!r} has {T} frames; asked for frame {i}")
        i = int(i) % T
        for j in range(i, -1, -1):
            try:
                return self._checked(j)
            except FrameError as e:
                if not self.skip_bad_frames or j == 0:
                    raise
                self._skipped.setdefault(j, str(e))
        raise AssertionError("unreachable: frame 0 either decodes or raises")

    @property
    def skipped_frames(self) -> dict[int, str]:
        """``{frame index: why}`` of the frames replaced so far (``skip_bad_frames``), in order."""
        return dict(sorted(self._skipped.items()))

    def mask(self, i: int) -> np.ndarray:
        """Object mask of frame ``i`` as ``bool [H, W]`` (ClipError when the clip has none)."""
        if self.masks is None:
            raise ClipError(f"clip {self.name!r} has no masks")
        return np.asarray(self.masks[i], dtype=bool)

    def load_all(self) -> np.ndarray:
        """All frames decoded into one array ``[T, H, W, 3]`` uint8."""
        H, W = self.frame_shape
        out = np.empty((len(self), H, W, 3), np.uint8)
        for i in range(len(self)):
            out[i] = self.frame(i)
        return out

    @property
    def first_box(self) -> np.ndarray:
        """``[4]`` the box of frame 0 (checked valid and inside the frame at construction)."""
        return self.boxes[0].copy()

    def subclip(self, start: int, stop: int, name: str | None = None) -> "Clip":
        """Frames ``[start, stop)`` as a new lazy clip (phases cut to the window)."""
        T = len(self)
        if not 0 <= start < stop <= T:
            raise ClipError(f"clip {self.name!r}: subclip [{start}, {stop}) does not fit {T} frames")
        phases = None
        if self.phases is not None:
            phases = [
                (n, max(a, start) - start, min(c, stop) - start)
                for n, a, c in self.phases
                if min(c, stop) > max(a, start)
            ]
        return Clip(
            name=name or f"{self.name}[{start}:{stop}]",
            frames=_Slice(self.frames, start, stop),
            boxes=self.boxes[start:stop],
            valid=self.valid[start:stop],
            fps=self.fps,
            masks=None if self.masks is None else _Slice(self.masks, start, stop),
            phases=phases,
            skip_bad_frames=self.skip_bad_frames,
        )

    def phase(self, name: str) -> "Clip":
        """The frames of one named phase as a subclip."""
        for n, a, c in self.phases or []:
            if n == name:
                return self.subclip(a, c, name=f"{self.name}:{n}")
        known = [n for n, _, _ in self.phases or []]
        raise KeyError(f"clip {self.name!r} has no phase {name!r}; phases: {known}")

    # ------------------------------------------------------------------ validation
    def _check_first_box(self) -> None:
        b = self.boxes[0]
        if not self.valid[0]:
            raise ClipError(
                f"clip {self.name!r}: the first box {b.tolist()} is invalid or empty "
                "(needs four finite numbers with w > 0 and h > 0)"
            )
        shape = self.frame_shape  # decodes frame 0: its FrameError goes up as it is
        try:
            check_box_in_frame(b, shape)
        except ValueError as e:
            raise ClipError(f"clip {self.name!r}: first box: {e}") from e

    def check(self, full: bool = True) -> "Clip":
        """Decode frames and raise ClipError on the first unreadable or differently sized one.

        ``full=True`` decodes every frame (and mask); ``full=False`` only the first and last.
        Returns the clip, so ``load_clip(p).check()`` chains.
        """
        T = len(self)
        idx = range(T) if full else sorted({0, T - 1})
        H, W = self.frame_shape
        for i in idx:
            self.frame(i)
            if self.masks is not None:
                m = self.mask(i)
                if m.shape != (H, W):
                    raise ClipError(
                        f"clip {self.name!r}: mask {i} is {m.shape[1]}x{m.shape[0]} but frames "
                        f"are {W}x{H}"
                    )
        return self

    def __repr__(self) -> str:
        shape = f"{self._shape[1]}x{self._shape[0]}" if self._shape else "?"
        return (
            f"Clip({self.name!r}, {len(self)} frames {shape}, {int(self.valid.sum())} valid boxes, "
            f"fps={self.fps:g}{', masks' if self.masks is not None else ''}"
            f"{', skip_bad_frames' if self.skip_bad_frames else ''}"
            f"{', phases=' + str([p[0] for p in self.phases]) if self.phases else ''})"
        )
