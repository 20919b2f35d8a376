"""Object masks from the DRASiW tracker's per-step outputs.

A cell of the retina at the chosen window is object when its binarised bit is on (``retina > 0``;
for multi-bit filters the bits are summed over planes, so any plane on) and the max-normalised
mental image there is above a threshold (the learned shape says the object is usually there); a
3x3 step then cleans it (:func:`cell_mask`, pure and jittable, so it can sit inside the compiled
step and batch with vmap). The cell mask becomes a frame mask on the host (:func:`upsample`): cell
``(u, v)`` covers ``[x + v * cw, x + (v + 1) * cw) x [y + u * ch, y + (u + 1) * ch)`` of the box
``(x, y, w, h)`` with ``cw = w / retina_w`` and ``ch = h / retina_h`` (the tracker's own sampling
geometry), and a frame pixel takes the cell under its centre (``nearest``) or the bilinear
interpolation of the cell values at its centre, > 0.5 (``bilinear``). Pixels outside the box are
never object, so a full cell mask upsamples to :func:`jwnn.metrics.box_mask` of the box.

:func:`result_masks` turns a whole :func:`jwnn.track.track` result (``outputs.retina``,
``outputs.mental``, ``outputs.box`` over frames) into a lazy per-frame mask source.

:func:`grabcut_refine` (``mask_refine="grabcut"``, on the host) refines a frame mask with OpenCV's
GrabCut seeded by it, on a crop around the box; :class:`RefinedMasks` does it lazily per frame.
"""
from __future__ import annotations

from typing import Any, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from jwnn.metrics import box_pixel_range

__all__ = ["DEFAULT_THRESHOLD", "CLEANS", "MODES", "threshold_of", "majority3x3", "pack_bits", "unpack_bits",
           "open_close_words", "open_close",
           "cell_mask", "cell_mask_of", "cell_mask_np", "cell_masks", "upsample", "CellMasks", "for_clip", "result_masks",
           "REFINES", "grabcut_refine", "RefinedMasks", "refine_masks"]

DEFAULT_THRESHOLD = 0.0  # normalised MI above this (with the retina bit on) is object; the best of
# 0 / 0.1 / 0.25 / 0.5 / 0.75 on the DAVIS clips and the dough clip (experiments/segmentation.py)
CLEANS = ("none", "majority", "open_close")
MODES = ("nearest", "bilinear")


def threshold_of(config: Any) -> float:
    """The mask threshold of a tracker config (``config.mask.threshold`` when it has one)."""
    return float(getattr(getattr(config, "mask", None), "threshold", DEFAULT_THRESHOLD))


def _neighbours(m, fill: bool):
    """The 9 shifted copies ``[9, h, w]`` of ``m [h, w]`` over its 3x3 neighbourhood (outside = fill)."""
    h, w = m.shape
    p = jnp.pad(m, 1, constant_values=fill)
    return jnp.stack([p[dy : dy + h, dx : dx + w] for dy in range(3) for dx in range(3)])


def majority3x3(m) -> jax.Array:
    """A cell is on when at least 5 of the 9 cells of its 3x3 neighbourhood are (outside counts off)."""
    return _neighbours(jnp.asarray(m, bool), False).sum(axis=0) >= 5


def _packed_window(w, k: int, op, fill: bool):
    """The ``k x k`` (odd ``k``) erosion (``op`` and, ``fill`` True) or dilation (or, False) of a mask
    packed in words ``uint32 [h, q]`` (bit ``j`` of word ``i`` is column ``32 i + j``): the rows'
    neighbours are shifts with the carry from the next word, the columns' plain row slices."""
    f = jnp.uint32(0xFFFFFFFF if fill else 0)
    r, h = k // 2, w.shape[0]
    pw = jnp.pad(w, ((0, 0), (1, 1)), constant_values=f)
    prev, cur, nxt = pw[:, :-2], pw[:, 1:-1], pw[:, 2:]
    out = cur
    for s in range(1, r + 1):
        out = op(op(out, (cur << s) | (prev >> (32 - s))), (cur >> s) | (nxt << (32 - s)))  # columns -s, +s
    p = jnp.pad(out, ((r, r), (0, 0)), constant_values=f)
    out = p[r : r + h]
    for s in range(1, r + 1):
        out = op(op(out, p[r - s : r - s + h]), p[r + s : r + s + h])
    return out


def pack_bits(m) -> jax.Array:
    """``bool [h, w]`` -> ``uint32 [h, ceil(w / 32)]``: bit ``j`` of word ``i`` is column ``32 i + j``
    (the columns past ``w`` are 0)."""
    m = jnp.asarray(m, bool)
    h, w = m.shape
    q = -(-w // 32)
    bits = jnp.pad(m, ((0, 0), (0, 32 * q - w))).reshape(h, q, 32).astype(jnp.uint32)
    return (bits << jnp.arange(32, dtype=jnp.uint32)).sum(-1, dtype=jnp.uint32)


def unpack_bits(words, w: int) -> jax.Array:
    """The inverse of :func:`pack_bits`: ``uint32 [h, q]`` -> ``bool [h, w]``."""
    h, q = words.shape
    return ((words[..., None] >> jnp.arange(32, dtype=jnp.uint32)) & 1).astype(bool).reshape(h, 32 * q)[:, :w]


def open_close_words(words, w: int) -> jax.Array:
    """:func:`open_close` of a mask of width ``w`` packed by :func:`pack_bits`, packed."""
    q = words.shape[1]
    if w == 32 * q:  # every bit is a cell: nothing to mask
        cells = outside_on = lambda x: x
    else:  # [q] the bits that are cells (the rest: outside), a constant: XLA computed it on every call
        valid = jnp.asarray(np.packbits(np.arange(32 * q) < w, bitorder="little").view("<u4").astype(np.uint32))
        cells, outside_on = (lambda x: x & valid), (lambda x: x | ~valid)
    erode = lambda x: _packed_window(outside_on(x), 3, jnp.bitwise_and, True)  # outside is on for an erosion
    dilate5 = lambda x: _packed_window(cells(x), 5, jnp.bitwise_or, False)  # and off for a dilation
    return cells(erode(dilate5(erode(words))))


def open_close(m) -> jax.Array:
    """3x3 opening (drops specks) then closing (fills pin holes); the retina border neither erodes
    nor dilates.

    The two dilations in the middle are one 5x5 dilation, and the mask is packed 32 cells to a
    word (:func:`open_close_words`), so the four 3x3 steps are three word-wide ones (about 1.4x the
    separable bool version on a 128 x 128 mask on XLA's CPU backend, whose element loops cost about
    the same for a bit as for a float)."""
    m = jnp.asarray(m, bool)
    return unpack_bits(open_close_words(pack_bits(m), m.shape[1]), m.shape[1])


def cell_mask(retina, mental, threshold: float = DEFAULT_THRESHOLD, clean: str = "majority") -> jax.Array:
    """Object mask in retina cells ``bool [h, w]``: ``retina > 0`` and ``mental > threshold``, cleaned.

    Args:
      retina: ``[h, w]`` the binarised retina at the chosen window, bits summed over planes.
      mental: ``[h, w]`` the max-normalised mental image (in [0, 1]).
      threshold: traced, so a sweep over it shares one compilation.
      clean: ``"majority"`` (3x3 majority vote), ``"open_close"`` (3x3 opening then closing) or
        ``"none"``; static.
    """
    r, mi = jnp.asarray(retina), jnp.asarray(mental)
    if r.ndim != 2 or r.shape != mi.shape:
        raise ValueError(f"retina {r.shape} and mental {mi.shape} must be the same [h, w]")
    if clean not in CLEANS:
        raise ValueError(f"clean must be one of {CLEANS}; got {clean!r}")
    return cell_mask_of((r > 0) & (mi > threshold), clean)


def cell_mask_of(on, clean: str = "majority") -> jax.Array:
    """Clean a raw cell mask ``bool [h, w]`` (``clean`` as in :func:`cell_mask`); the tracker's step
    makes ``on`` from its own rule (retina and mental image, or the two-class support)."""
    if clean not in CLEANS:
        raise ValueError(f"clean must be one of {CLEANS}; got {clean!r}")
    if clean == "majority":
        return majority3x3(on)
    if clean == "open_close":
        return open_close(on)
    return jnp.asarray(on, bool)


_cell_mask = jax.jit(cell_mask, static_argnums=3)
_cell_masks = jax.jit(jax.vmap(cell_mask, in_axes=(0, 0, None, None)), static_argnums=3)


def cell_mask_np(retina, mental, threshold: float = DEFAULT_THRESHOLD, clean: str = "majority") -> np.ndarray:
    """:func:`cell_mask` compiled, on host arrays, as numpy ``bool [h, w]`` (one frame on the host)."""
    return np.asarray(_cell_mask(np.asarray(retina, np.float32), np.asarray(mental, np.float32),
                                 jnp.float32(threshold), clean))


def cell_masks(retina, mental, threshold: float = DEFAULT_THRESHOLD, clean: str = "majority") -> np.ndarray:
    """:func:`cell_mask` over frames: ``retina, mental [T, h, w] -> bool [T, h, w]`` (numpy)."""
    r, mi = np.asarray(retina, np.float32), np.asarray(mental, np.float32)
    if r.ndim != 3 or r.shape != mi.shape:
        raise ValueError(f"retina {r.shape} and mental {mi.shape} must be the same [T, h, w]")
    if r.shape[0] == 0:
        return np.zeros(r.shape, bool)
    return np.asarray(_cell_masks(r, mi, jnp.float32(threshold), clean))


def _axis(lo: int, hi: int, start: float, cell: float, n: int, mode: str):
    """Cell coordinates of the pixel centres ``lo .. hi-1`` on one axis (cells ``0 .. n-1``)."""
    c = (np.arange(lo, hi) + 0.5 - start) / cell  # position in cells
    if mode == "nearest":
        return np.clip(np.floor(c).astype(np.int64), 0, n - 1)
    f = c - 0.5  # relative to cell centres
    i0 = np.floor(f).astype(np.int64)
    t = f - i0
    return np.clip(i0, 0, n - 1), np.clip(i0 + 1, 0, n - 1), t


def upsample(cells: Any, box: Any, frame_shape: Sequence[int], mode: str = "nearest") -> np.ndarray:
    """A cell mask (or cell values in [0, 1]) ``[h, w]`` over ``box (x, y, w, h)`` as a frame mask
    ``bool [H, W]`` (``frame_shape = (H, W, ...)``); see the module doc for the geometry."""
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}; got {mode!r}")
    a = np.asarray(cells, np.float32)
    if a.ndim != 2 or a.size == 0:
        raise ValueError(f"cells must be a non-empty [h, w] mask; got shape {a.shape}")
    H, W = int(frame_shape[0]), int(frame_shape[1])
    out = np.zeros((H, W), bool)
    b = np.asarray(box, np.float64).reshape(-1)
    if b.shape != (4,):
        raise ValueError(f"box is 4 numbers (x, y, w, h); got shape {np.shape(box)}")
    if not (np.all(np.isfinite(b)) and b[2] > 0 and b[3] > 0):
        return out
    h, w = a.shape
    (i0, i1), (j0, j1) = box_pixel_range(b, (H, W))
    if i1 <= i0 or j1 <= j0:
        return out
    rows = _axis(i0, i1, b[1], b[3] / h, h, mode)
    cols = _axis(j0, j1, b[0], b[2] / w, w, mode)
    if mode == "nearest":  # two 1-D gathers (rows of the small array first) beat one 2-D gather
        out[i0:i1, j0:j1] = (a > 0.5).take(rows, axis=0).take(cols, axis=1)
        return out
    (r0, r1, tr), (c0, c1, tc) = rows, cols
    a, tr, tc = a.astype(np.float64), tr[:, None], tc[None, :]  # float64: the 0.5 cut as exact as can be
    by_row = a.take(r0, axis=0) * (1 - tr) + a.take(r1, axis=0) * tr  # [rows, w]
    vals = by_row.take(c0, axis=1) * (1 - tc) + by_row.take(c1, axis=1) * tc
    out[i0:i1, j0:j1] = vals > 0.5
    return out


class CellMasks:
    """Lazy frame masks from cell masks ``[T, h, w]`` and boxes ``[T, 4]``: ``[i] -> bool [H, W]``.

    ``first`` (optional ``bool [H, W]``) replaces frame 0 (the tracker has no retina window there:
    pass the given mask, or the first box filled).
    """

    def __init__(self, cells: Any, boxes: Any, frame_shape: Sequence[int], mode: str = "nearest",
                 first: Any = None):
        self.cells = np.asarray(cells, bool)
        self.boxes = np.asarray(boxes, np.float64)
        if self.cells.ndim != 3 or self.boxes.shape != (len(self.cells), 4):
            raise ValueError(f"cell masks [T, h, w] and boxes [T, 4] must match; got {self.cells.shape} "
                             f"and {self.boxes.shape}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}; got {mode!r}")
        self.shape = (int(frame_shape[0]), int(frame_shape[1]))
        self.mode = mode
        self.first = None if first is None else np.asarray(first, bool)
        if self.first is not None and self.first.shape != self.shape:
            raise ValueError(f"first mask is {self.first.shape}; frames are {self.shape}")

    def __len__(self) -> int:
        return len(self.cells)

    def __getitem__(self, i: int) -> np.ndarray:
        i = range(len(self))[i]
        if i == 0 and self.first is not None:
            return self.first.copy()
        return upsample(self.cells[i], self.boxes[i], self.shape, self.mode)


def for_clip(cells: Any, boxes: Any, clip, mode: str = "nearest") -> CellMasks:
    """:class:`CellMasks` of a track on ``clip``: frame 0 is the clip's given mask when it has masks,
    else its first box filled (the tracker starts from it)."""
    from jwnn.metrics import box_mask

    first = clip.mask(0) if clip.masks is not None else box_mask(clip.first_box, clip.frame_shape)
    return CellMasks(cells, boxes, clip.frame_shape, mode, first)


def result_masks(result, clip, threshold: float | None = None, clean: str = "majority",
                 mode: str = "nearest") -> CellMasks:
    """The object masks of a :func:`jwnn.track.track` result on ``clip`` (tracked with
    ``keep_images=True``) as a lazy source ``[i] -> bool [H, W]`` (:func:`for_clip`); ``threshold``
    defaults to :func:`threshold_of` its config."""
    o = result.outputs
    if threshold is None and clean == "majority" and getattr(o, "mask", None) is not None and np.ndim(o.mask) == 3:
        return for_clip(np.asarray(o.mask, bool), o.box, clip, mode)  # the step's own masks
    retina, mental = np.asarray(o.retina), np.asarray(o.mental)
    if retina.ndim != 3:
        raise ValueError("the result has no retina images (tracked with keep_images=False?)")
    thr = threshold_of(result.config) if threshold is None else threshold
    return for_clip(cell_masks(retina, mental, thr, clean), o.box, clip, mode)


REFINES = ("none", "grabcut")  # mask_refine: host-side refinement of the frame masks


def _refine_inputs(frame: Any, mask: Any, box: Any):
    f = np.asarray(frame)
    if f.ndim != 3 or f.shape[2] != 3 or f.size == 0:
        raise ValueError(f"grabcut_refine: frame must be an RGB image [H, W, 3]; got shape {f.shape}")
    if not (np.issubdtype(f.dtype, np.integer) or np.issubdtype(f.dtype, np.floating)):
        raise TypeError(f"grabcut_refine: frame must be uint8 or float in [0, 255]; got dtype {f.dtype}")
    m = np.asarray(mask)
    if m.shape != f.shape[:2]:
        raise ValueError(f"grabcut_refine: mask must be [H, W] = {f.shape[:2]} like the frame; got shape {m.shape}")
    if m.dtype != bool:
        if not (np.issubdtype(m.dtype, np.integer) or np.issubdtype(m.dtype, np.floating)):
            raise TypeError(f"grabcut_refine: mask must be bool (or 0/1 numbers); got dtype {m.dtype}")
        m = m > 0
    b = np.asarray(box, np.float64).reshape(-1)
    if b.shape != (4,):
        raise ValueError(f"grabcut_refine: box is 4 numbers (x, y, w, h); got shape {np.shape(box)}")
    return f, m, b


def grabcut_refine(frame: Any, mask: Any, box: Any, iterations: int = 2, margin: float = 0.25,
                   dilate: float = 0.05, core: float = 0.15, max_side: int = 240, seed: int = 0) -> np.ndarray:
    """Refine a frame mask with ``cv2.grabCut`` seeded by it (host code); ``bool [H, W]``.

    On a crop of the box grown by ``margin`` of its size on each side (cut to the frame), the GrabCut
    labels start as: the mask's pixels probable foreground, its core (the mask eroded by ``core`` of
    the box's smaller side) sure foreground, the rest of the box grown by ``dilate`` of its size
    probable background, and everything outside that sure background. GrabCut then runs
    ``iterations`` rounds (``GC_INIT_WITH_MASK``, OpenCV's RNG seeded with ``seed``) on the crop, shrunk
    first so that its longer side is at most ``max_side`` pixels (the labels come back with nearest
    upsampling; 0 keeps full resolution). The refined pixels are the foreground and probable foreground
    inside the crop; pixels outside the crop keep the input mask.

    Robust: an empty mask, a box without area in the frame, a crop without background, a GrabCut
    error or an empty result all give the input mask back (as a bool copy).

    Args:
      frame: ``[H, W, 3]`` RGB, uint8 or float in [0, 255].
      mask: ``[H, W]`` bool (or 0/1 numbers), the mask to refine (e.g. the tracker's upsampled mask).
      box: ``(x, y, w, h)`` the tracker's box on this frame.
    """
    import cv2

    f, m, b = _refine_inputs(frame, mask, box)
    if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) or iterations < 1:
        raise ValueError(f"grabcut_refine: iterations must be an int >= 1; got {iterations!r}")
    out = m.copy()
    H, W = m.shape
    if not m.any() or not (np.all(np.isfinite(b)) and b[2] > 0 and b[3] > 0):
        return out
    x, y, w, h = b
    (i0, i1), (j0, j1) = box_pixel_range((x - margin * w, y - margin * h, w * (1 + 2 * margin), h * (1 + 2 * margin)),
                                         (H, W))
    if i1 - i0 < 2 or j1 - j0 < 2:
        return out
    crop_m = m[i0:i1, j0:j1]
    if not crop_m.any():
        return out
    labels = np.full(crop_m.shape, cv2.GC_BGD, np.uint8)
    (bi0, bi1), (bj0, bj1) = box_pixel_range((x - dilate * w - j0, y - dilate * h - i0, w * (1 + 2 * dilate),
                                              h * (1 + 2 * dilate)), crop_m.shape)
    labels[bi0:bi1, bj0:bj1] = cv2.GC_PR_BGD
    labels[crop_m] = cv2.GC_PR_FGD
    r = int(round(core * min(w, h)))
    if r >= 1:
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
        inner = cv2.erode(crop_m.astype(np.uint8), kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0) > 0
        labels[inner] = cv2.GC_FGD
    if not np.isin(labels, (cv2.GC_BGD, cv2.GC_PR_BGD)).any():
        return out  # no background to learn from
    img = np.ascontiguousarray(f[i0:i1, j0:j1, ::-1])  # RGB -> BGR
    img = np.clip(np.rint(img), 0, 255).astype(np.uint8) if img.dtype != np.uint8 else img
    ch, cw = labels.shape
    scale = 1.0 if not max_side or max(ch, cw) <= max_side else max_side / max(ch, cw)
    if scale < 1.0:
        size = (max(2, int(round(cw * scale))), max(2, int(round(ch * scale))))
        img = cv2.resize(img, size, interpolation=cv2.INTER_AREA)
        small = cv2.resize(labels, size, interpolation=cv2.INTER_NEAREST)
    else:
        small = labels.copy()
    bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(int(seed))
    try:
        cv2.grabCut(img, small, None, bgd, fgd, int(iterations), cv2.GC_INIT_WITH_MASK)
    except cv2.error:
        return out
    fg = (small == cv2.GC_FGD) | (small == cv2.GC_PR_FGD)
    if scale < 1.0:
        fg = cv2.resize(fg.astype(np.uint8), (cw, ch), interpolation=cv2.INTER_NEAREST) > 0
    if not fg.any():
        return out
    out[i0:i1, j0:j1] = fg
    return out


class RefinedMasks:
    """Lazy GrabCut-refined masks: ``[i] -> grabcut_refine(frames(i), masks[i], boxes[i])``; frame 0
    (the given mask) is kept as it is."""

    def __init__(self, masks, frames, boxes: Any, refine_first: bool = False, **kwargs):
        self.masks, self.frames = masks, frames
        self.boxes = np.asarray(boxes, np.float64)
        if self.boxes.shape != (len(masks), 4):
            raise ValueError(f"boxes [T, 4] must match the {len(masks)} masks; got {self.boxes.shape}")
        self.refine_first, self.kwargs = refine_first, kwargs
        self.shape = getattr(masks, "shape", None)

    def __len__(self) -> int:
        return len(self.masks)

    def __getitem__(self, i: int) -> np.ndarray:
        i = range(len(self))[i]
        m = np.asarray(self.masks[i], bool)
        if i == 0 and not self.refine_first:
            return m.copy()
        return grabcut_refine(self.frames(i), m, self.boxes[i], **self.kwargs)


def refine_masks(masks, clip, boxes: Any, refine: str = "grabcut", **kwargs):
    """The masks of a track on ``clip`` refined by ``refine`` (:data:`REFINES`; ``"none"`` gives
    ``masks`` back); lazy, one GrabCut per frame read (cache them if read twice)."""
    if refine not in REFINES:
        raise ValueError(f"mask_refine must be one of {REFINES}; got {refine!r}")
    if refine == "none":
        return masks
    return RefinedMasks(masks, clip.frame, boxes, **kwargs)
