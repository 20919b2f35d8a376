"""Pictures of a tracked clip: side-by-side video panels and error-over-time plots."""
from __future__ import annotations

import warnings
from pathlib import Path

import cv2
import numpy as np

from jwnn import atomic
from jwnn.errors import JwnnWarning

GREEN, RED, BLUE, YELLOW = (0, 200, 0), (230, 40, 40), (40, 120, 255), (255, 220, 0)


def heat(img: np.ndarray, size: tuple[int, int], cmap=cv2.COLORMAP_INFERNO) -> np.ndarray:
    """A [h, w] array in [0, 1] as an RGB heat map resized (nearest) to ``size = (H, W)``."""
    a = np.nan_to_num(np.asarray(img, np.float32))
    u8 = np.clip(a * 255.0, 0, 255).astype(np.uint8)
    bgr = cv2.applyColorMap(cv2.resize(u8, (size[1], size[0]), interpolation=cv2.INTER_NEAREST), cmap)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def _rect(img, box, colour, thick=2):
    if box is None or not np.all(np.isfinite(box)):
        return
    x, y, w, h = (int(round(v)) for v in box)
    cv2.rectangle(img, (x, y), (x + w, y + h), colour, thick)


def _cross(img, pt, colour, size=6):
    if pt is None or not np.all(np.isfinite(pt)):
        return
    x, y = int(round(pt[0])), int(round(pt[1]))
    cv2.line(img, (x - size, y), (x + size, y), colour, 2)
    cv2.line(img, (x, y - size), (x, y + size), colour, 2)


def _label(img, text):
    cv2.putText(img, text, (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)


def overlay(img: np.ndarray, mask, colour=BLUE, alpha: float = 0.45) -> np.ndarray:
    """``img`` with the pixels of ``mask [H, W]`` blended towards ``colour`` (translucent)."""
    out = img.copy()
    if mask is None:
        return out
    m = np.asarray(mask, bool)
    if m.shape != img.shape[:2]:
        raise ValueError(f"mask {m.shape} does not match the frame {img.shape[:2]}")
    out[m] = ((1 - alpha) * out[m] + alpha * np.asarray(colour, np.float32)).astype(np.uint8)
    return out


def panel(frame, box, truth, mi_centre, retina, mental, response_map, caption: str = "",
          mask=None) -> np.ndarray:
    """One video frame: the frame (object mask translucent blue, box red, truth green, MI centre
    yellow) | retina | MI | response."""
    view = overlay(frame, mask)
    _rect(view, truth, GREEN)
    _rect(view, box, RED)
    _cross(view, mi_centre, YELLOW)
    if caption:
        _label(view, caption)
    H = view.shape[0]
    side = H // 3
    tiles = []
    for name, img in (("retina", retina), ("mental image", mental), ("response map", response_map)):
        tile = heat(img if img.max() <= 1 else img / max(img.max(), 1), (side, side))
        _label(tile, name)
        tiles.append(tile)
    col = np.concatenate(tiles, axis=0)
    col = np.pad(col, ((0, H - col.shape[0]), (0, 0), (0, 0)))
    return np.concatenate([view, col], axis=1)


def _even(frame: np.ndarray) -> np.ndarray:
    """Pad an odd height or width by one edge row / column (H.264 in yuv420p needs even sides)."""
    h, w = frame.shape[:2]
    if h % 2 or w % 2:
        frame = np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge")
    return np.ascontiguousarray(frame)


def write_video(path: Path, frames, fps: float = 20.0) -> Path:
    """Write RGB frames to ``path`` (an .mp4) atomically; returns the path.

    H.264 (yuv420p, ``+faststart``) through ``imageio-ffmpeg``'s own ffmpeg, which browsers and
    notebooks play. Without ``imageio-ffmpeg`` it falls back to OpenCV's MPEG-4 Part 2 (``mp4v``,
    the only MP4 encoder in the opencv-python wheels, which browsers do not play) with a
    :class:`~jwnn.errors.JwnnWarning` saying so.
    """
    path = Path(path)
    frames = iter(frames)
    first = _even(next(frames))
    h, w = first.shape[:2]
    try:
        import imageio_ffmpeg
    except ImportError:
        imageio_ffmpeg = None
    with atomic.replacing(path) as tmp:
        if imageio_ffmpeg is not None:
            out = imageio_ffmpeg.write_frames(
                str(tmp), (w, h), fps=float(fps), codec="libx264", pix_fmt_out="yuv420p", quality=None,
                macro_block_size=1, ffmpeg_log_level="error",
                output_params=["-crf", "23", "-preset", "fast", "-movflags", "+faststart"])
            with warnings.catch_warnings():  # ffmpeg is a child process that runs no Python: no fork hazard
                warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
                out.send(None)  # starts ffmpeg
            try:
                out.send(first)
                for f in frames:
                    out.send(_even(f))
            finally:
                out.close()
        else:
            warnings.warn(f"{path.name} is MPEG-4 Part 2 (OpenCV's mp4v), which browsers and notebooks do not "
                          "play; pip install imageio-ffmpeg for H.264", JwnnWarning, stacklevel=2)
            writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
            if not writer.isOpened():
                raise RuntimeError(f"OpenCV could not open an mp4v video writer for {path}")
            try:
                writer.write(cv2.cvtColor(first, cv2.COLOR_RGB2BGR))
                for f in frames:
                    writer.write(cv2.cvtColor(_even(f), cv2.COLOR_RGB2BGR))
            finally:
                writer.release()
    return path


def plot_errors(path: Path, series: dict, phases=None, title: str = "", threshold: float | None = None,
                ylabel: str = "error (px)") -> Path:
    """Error over time, one line per series (e.g. TE and CE, or one per filter), phases shaded."""
    import matplotlib.pyplot as plt  # headless machines fall back to Agg by themselves

    fig, ax = plt.subplots(figsize=(9, 3.6))
    if phases:
        for i, (name, a, b) in enumerate(phases):
            ax.axvspan(a, b, color="0.92" if i % 2 == 0 else "0.85", zorder=0)
            ax.text((a + b) / 2, 1.0, name, transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=8)
    for name, values in series.items():
        ax.plot(np.arange(len(values)), values, label=name, lw=1.2)
    if threshold is not None:
        ax.axhline(threshold, color="k", ls="--", lw=0.8, label=f"k = {threshold:.0f} px")
    ax.set_xlabel("frame")
    ax.set_ylabel(ylabel)
    ax.set_title(title, pad=14 if phases else 6)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    atomic.savefig(fig, path, dpi=110)
    plt.close(fig)
    return Path(path)
