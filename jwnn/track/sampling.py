"""Resampling the frame to cells: the one read of frame pixels that the tracker's retina and the
segmenter's grid share, from a frame ``[H, W, 3]`` or from frame ``t`` of a clip in memory
(:class:`FrameOf`)."""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jwnn.fusion import materialize, rounded

__all__ = ["FrameOf", "sample_pixels", "sample_reads", "sample_region"]


class FrameOf(NamedTuple):
    """Frame ``t`` of the frames ``[T, H, W, 3]``, read in place: what the compiled
    rollout (:mod:`jwnn.track.rollout`) gives the step instead of ``frames[t]``. The step hands its frame to
    ``lax.cond`` branches (the lost-target scan, the segmenter's update), and a conditional's operands
    are buffers: a sliced frame was copied whole every frame (1.2 MB at 480 x 854; 0.09 ms in a
    lax.scan of a cond alone), the clip itself is not. In the default's rollout on real DAVIS clips that
    gained about 2 % (the copy had also brought the frame into the cache for the reads after it).
    The reads are :func:`sample_pixels`'s, the same pixels as from ``frames[t]``."""

    frames: jax.Array  # [T, H, W, 3]
    t: jax.Array  # int32 scalar

    @property
    def shape(self) -> tuple:
        """One frame's shape ``(H, W, 3)``."""
        return self.frames.shape[1:]

    @property
    def dtype(self):
        return self.frames.dtype

    def rows(self, iy):
        """The whole rows ``iy`` (in ``0..H-1``) of frame ``t``: ``[len(iy), W, 3]``."""
        T, H = self.frames.shape[:2]
        flat = self.frames.reshape(T * H, *self.frames.shape[2:])  # a bitcast, not a copy
        return jnp.take(flat, self.t * H + iy, axis=0, mode="clip")


def sample_pixels(frame, pos, cell, frame_hw, region_cells, margin, samples, rows=None, cols=None):
    """The nearest-pixel reads of :func:`sample_region` from ``frame`` (``[H, W, 3]`` or a
    :class:`FrameOf`), in the frame's dtype: ``[Hr * s, Wr * s, 3]``
    (``s = samples`` reads per cell side, at the sub-cell centres, clamped to the frame) and the
    ``[Hr, Wr]`` inside-mask of the cells. ``rows`` / ``cols`` (static cell indices, default all):
    only those cells' reads, ``[len(rows) * s, len(cols) * s, 3]``, the same pixels as the full
    region's."""
    iy, ix, inside = _read_indices(frame, pos, cell, frame_hw, region_cells, margin, samples, rows, cols)
    return _read(frame, iy, ix), inside


def sample_reads(frame, pos, cell, frame_hw, region_cells, margin, samples, rows=None, cols=None):
    """:func:`sample_pixels` as ``s * s`` arrays ``[Hr, Wr, 3]``, one a sub-cell read (row-major over
    the sub-cells), and the inside-mask: each read its own gather, so that what is made of them (a
    sum) is one element loop over the cells, not a slice of one region of all the reads."""
    s = samples
    iy, ix, inside = _read_indices(frame, pos, cell, frame_hw, region_cells, margin, samples, rows, cols)
    return [_read(frame, iy[i::s], ix[j::s]) for i in range(s) for j in range(s)], inside


def _read(frame, iy, ix):
    """The pixels at rows ``iy`` and columns ``ix`` of ``frame``: ``[len(iy), len(ix), 3]``."""
    lines = frame.rows(iy) if isinstance(frame, FrameOf) else jnp.take(frame, iy, axis=0, mode="clip")
    return jnp.take(lines, ix, axis=1, mode="clip")


def _read_indices(frame, pos, cell, frame_hw, region_cells, margin, samples, rows=None, cols=None):
    """The rows ``[Hr * s]`` and columns ``[Wr * s]`` of :func:`sample_pixels`'s reads, and its inside-mask."""
    hr, wr = region_cells
    s = samples
    sub = np.append((np.arange(s, dtype=np.float32) + 0.5) / s, np.float32(0.5))  # [s + 1]: the reads, the centre

    def offsets(n, c, which):  # [n, s + 1] offsets from the region's start, in pixels
        u = np.arange(n, dtype=np.float32) if which is None else np.asarray(which, np.float32)
        return jnp.asarray((u[:, None] - margin) + sub[None, :], jnp.float32) * c

    oy, ox = offsets(hr, cell[0], rows), offsets(wr, cell[1], cols)
    both = rounded(jnp.concatenate([oy.reshape(-1), ox.reshape(-1)]))
    oy, ox = both[: oy.size].reshape(oy.shape), both[oy.size:].reshape(ox.shape)

    def axis(start, off, limit, size):
        coord = start + off[:, :s]  # [n, s]
        idx = materialize(jnp.clip(jnp.floor(coord), 0, size - 1).astype(jnp.int32).reshape(-1))  # not per read
        centre = start + off[:, s]  # [n]
        return idx, (centre >= 0) & (centre < limit)

    iy, in_y = axis(pos[0], oy, frame_hw[0], frame.shape[0])
    ix, in_x = axis(pos[1], ox, frame_hw[1], frame.shape[1])
    return iy, ix, in_y[:, None] & in_x[None, :]


def sample_region(frame, pos, cell, frame_hw, region_cells, margin, samples, rows=None, cols=None):
    """Resample the search region around ``pos`` to cells: ``[Hr, Wr, 3]`` float32 and ``[Hr, Wr]`` inside-mask.

    Cell ``(u, v)`` covers frame pixels ``pos + ((u, v) - margin) * cell`` to one cell further; its
    value is the mean of ``samples x samples`` nearest-pixel reads (:func:`sample_pixels`). Cells
    whose centre is outside the real frame are marked outside (their bits are forced to 0: padding).
    ``rows`` / ``cols``: only those cells (static indices), as in :func:`sample_pixels`.
    """
    s = samples
    pix, inside = sample_pixels(frame, pos, cell, frame_hw, region_cells, margin, samples, rows, cols)
    hr, wr = inside.shape
    pix = pix.reshape(hr, s, wr, s, 3)
    if jnp.issubdtype(pix.dtype, jnp.integer):  # the integer sum is exact, so this is the float mean bit
        # for bit, and XLA's CPU float reduce here was 15 % of the paper step
        region = pix.astype(jnp.int32).sum(axis=(1, 3)).astype(jnp.float32) / (s * s)
    else:
        region = pix.astype(jnp.float32).mean(axis=(1, 3))
    return region, inside
