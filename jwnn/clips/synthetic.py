"""The built-in default clip: a seeded, deformable "dough" blob over a wooden board, in the five
sub-tasks of the pizza-making paper, with exact per-frame boxes and masks.

Phases (in the default order, any subset / order / length is a setting):

- ``translation``: horizontal, vertical, then circular motion of the dough (at most ``max_speed``
  px per frame).
- ``dynamic_background``: the dough sways in place while a large checked cloth sweeps in behind it
  and back out, and the board pans slowly.
- ``manipulation``: hand-like skin-coloured occluders (palm, forearm, four finger ellipses) reach
  over the dough from random sides and retreat; the dough jitters a little.
- ``extension``: the dough grows smoothly to ``growth`` times its size and changes shape, with two
  hands holding its rim and moving out with it.
- ``seasoning``: red (tomato) and green (basil) toppings appear on the dough one by one and stay.

The dough is a radial-Fourier-perturbed ellipse (pale, smooth, slightly textured, with a soft
shadow); its mask is the dough itself, including the parts under hands and toppings, and its box
is the tight box of the mask (``w = xmax - xmin + 1``, 0-based pixels, like the DAVIS clips).
Everything random is drawn up front from ``seed``; frames are rendered on access (vectorised numpy
over small patches), so the same seed gives byte-identical frames in any access order.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from jwnn.clips.clip import Clip
from jwnn.clips.dough_plan import PHASE_NAMES, DoughPlan, patch_bounds
from jwnn.errors import ClipError

__all__ = ["PHASE_NAMES", "DEFAULT_PHASES", "DoughFrames", "DoughMasks", "make_dough_clip"]

DEFAULT_PHASES: tuple[tuple[str, int], ...] = (
    ("translation", 90),
    ("dynamic_background", 50),
    ("manipulation", 60),
    ("extension", 50),
    ("seasoning", 50),
)

_DOUGH_RGB = np.array([236.0, 214.0, 172.0], np.float32)
_RIM_RGB = np.array([200.0, 160.0, 100.0], np.float32)
_SKIN_RGB = np.array([214.0, 160.0, 128.0], np.float32)
_TOMATO_RGB = np.array([196.0, 40.0, 32.0], np.float32)
_BASIL_RGB = np.array([46.0, 120.0, 40.0], np.float32)


# ----------------------------------------------------------------------------- helpers
def _phase_lengths(phases, n_frames) -> list[tuple[str, int]]:
    phases = [(str(n), float(w)) for n, w in phases]
    if not phases:
        raise ClipError("phases is empty; give at least one (name, length) pair")
    for n, w in phases:
        if n not in PHASE_NAMES:
            raise ClipError(f"unknown phase {n!r}; known phases: {', '.join(PHASE_NAMES)}")
        if not w > 0:
            raise ClipError(f"phase {n!r} needs a positive length; got {w}")
    total = sum(w for _, w in phases)
    n_frames = int(round(total)) if n_frames is None else int(n_frames)

    def split(n):
        cum = np.round(np.cumsum([w for _, w in phases]) / total * n).astype(int)
        return np.diff(np.concatenate([[0], cum]))

    lengths = split(n_frames)
    if n_frames < len(phases) * 4 or np.any(lengths < 4):
        upper = int(np.ceil(5 * total / min(w for _, w in phases))) + len(phases)  # every share >= 4.5
        least = next((n for n in range(len(phases) * 4, upper) if np.all(split(n) >= 4)), upper)
        raise ClipError(f"n_frames={n_frames} is too short for {len(phases)} phases of >= 4 frames each "
                        f"(these phases need at least {least})")
    return [(n, int(k)) for (n, _), k in zip(phases, lengths)]


def _grid(y0, y1, x0, x1):
    """Broadcastable pixel coordinates of a patch: ``Y [h, 1]``, ``X [1, w]`` (float32)."""
    return (np.arange(y0, y1, dtype=np.float32)[:, None], np.arange(x0, x1, dtype=np.float32)[None, :])


def _ellipse_alpha(X, Y, cx, cy, a, b, ang) -> np.ndarray:
    """Soft (1 px) coverage of an ellipse (semi-axes a along ``ang``, b across) on grids X, Y."""
    c, s = np.float32(np.cos(ang)), np.float32(np.sin(ang))
    X, Y = X - np.float32(cx), Y - np.float32(cy)
    u = X * c + Y * s
    v = Y * c - X * s
    q = np.sqrt((u / np.float32(a)) ** 2 + (v / np.float32(b)) ** 2)
    return np.clip((1.0 - q) * np.float32(min(a, b)) + np.float32(0.5), 0.0, 1.0)


def _blend(frame, y0, x0, alpha, colour) -> None:
    """In place: ``frame[patch] = (1 - alpha) frame + alpha colour`` (frame float32 [H, W, 3])."""
    h, w = alpha.shape
    if h == 0 or w == 0:
        return
    region = frame[y0 : y0 + h, x0 : x0 + w]
    region += alpha[..., None] * (colour - region)


# ----------------------------------------------------------------------------- sources
class DoughFrames:
    """Lazy frame source of a generated dough clip: ``frames[i] -> uint8 [H, W, 3]`` RGB."""

    def __init__(self, plan: DoughPlan, noise: float):
        self.plan = plan
        self.noise = float(noise)
        # sensor noise bank, pre-scaled, with the +0.5 of rounding folded in: [K, H, W, 3]
        self._noise = (np.float32(self.noise) * plan.noise_bank + np.float32(0.5)).astype(np.float32)

    def __len__(self) -> int:
        return self.plan.T

    def __getitem__(self, i: int) -> np.ndarray:
        p = self.plan
        if not -p.T <= i < p.T:
            raise IndexError(f"dough clip has {p.T} frames; asked for frame {i}")
        i = int(i) % p.T
        H, W = p.H, p.W
        ox, oy = (p.pad + np.round(p.bg_off[i])).astype(int)
        frame = p.background[oy : oy + H, ox : ox + W].copy()  # [H, W, 3] float32
        if p.cloth[i, 2] > 0:
            self._cloth(frame, i)
        self._dough(frame, i)
        self._toppings(frame, i)
        for h in range(p.hands.shape[1]):
            if p.hands[i, h, 3] > 0:
                self._hand(frame, *p.hands[i, h, :3])
        frame += self._noise[p.noise_pick[i]]
        np.clip(frame, 0, 255, out=frame)
        return frame.astype(np.uint8)

    def _cloth(self, frame, i):
        p = self.plan
        cx, cy = p.cloth[i, 0], p.cloth[i, 1]
        a, b = 0.55 * p.W, 0.4 * p.H
        y0, y1, x0, x1 = patch_bounds(cx, cy, a, b, p.H, p.W)
        if y1 <= y0 or x1 <= x0:
            return
        Y, X = _grid(y0, y1, x0, x1)
        alpha = _ellipse_alpha(X, Y, cx, cy, a, b, 0.15)
        th, tw = p.cloth_tex.shape[:2]
        ty = np.clip((Y - (cy - b)).astype(int), 0, th - 1)
        tx = np.clip((X - (cx - a)).astype(int), 0, tw - 1)
        _blend(frame, y0, x0, alpha, p.cloth_tex[ty, tx])

    def _dough(self, frame, i):
        p = self.plan
        (y0, x0), sd, rel, (cth, sth) = p.dough(i, margin=8.0)
        h, w = sd.shape
        if h == 0 or w == 0:
            return
        k = 5  # soft shadow, offset down-right
        keep = np.ones_like(sd)
        keep[k:, k:] -= np.clip((sd[:-k, :-k] + 4.0) / 10.0, 0.0, 1.0) * 0.35
        alpha = np.clip(sd + 0.5, 0.0, 1.0)
        tn = p.dough_tex.shape[0]
        rr = np.clip(rel, 0, 1.5)
        ty = (((rr * sth) / 3.0 + 0.5) * (tn - 1)).astype(np.intp)
        tx = (((rr * cth) / 3.0 + 0.5) * (tn - 1)).astype(np.intp)
        tex = p.dough_tex[ty, tx]  # lightness offset in the dough's own frame
        dome = 0.86 + 0.14 * np.sqrt(np.clip(1.0 - rel * rel, 0.0, 1.0))
        rim = np.clip(1.0 - sd / 4.0, 0.0, 1.0) * 0.12  # slightly golden rim
        # colour = (DOUGH + tex) * dome * (1 - rim) + RIM * rim, blended with alpha over the
        # shadowed board: region = region * keep * (1 - alpha) + alpha * colour
        g = alpha * dome * (1.0 - rim)
        region = frame[y0 : y0 + h, x0 : x0 + w]
        region *= (keep * (1.0 - alpha))[..., None]
        region += g[..., None] * _DOUGH_RGB + (g * tex)[..., None] + (alpha * rim)[..., None] * _RIM_RGB

    def _toppings(self, frame, i):
        p = self.plan
        if p.toppings.size == 0:
            return
        on = p.toppings[p.toppings[:, 4] <= i]
        if on.size == 0:
            return
        R = p.R0 * p.scale[i]
        unit = p.R0 / 35.0  # topping sizes follow the dough size
        for rho, ang, tomato, size, _, tilt in on:
            a = ang + p.rot[i]
            cx = p.cx[i] + rho * R * np.cos(a)
            cy = p.cy[i] + rho * R * np.sin(a)
            if tomato:
                ra, rb, col, tl = 5.5 * size * unit, 5.5 * size * unit, _TOMATO_RGB, 0.0
            else:
                ra, rb, col, tl = 7.5 * size * unit, 3.6 * size * unit, _BASIL_RGB, tilt + p.rot[i]
            y0, y1, x0, x1 = patch_bounds(cx, cy, ra, ra, p.H, p.W)
            if y1 <= y0 or x1 <= x0:
                continue
            Y, X = _grid(y0, y1, x0, x1)
            alpha = _ellipse_alpha(X, Y, cx, cy, ra, rb, tl)
            _blend(frame, y0, x0, alpha, col)

    def _hand(self, frame, px, py, ang):
        p = self.plan
        u = 1.3 * p.R0 / 35.0  # hand sizes follow the dough size
        c, s = np.cos(ang), np.sin(ang)
        palm_a, palm_b = 20.0 * u, 17.0 * u
        f_len, f_w = 17.0 * u, 5.5 * u
        arm_len = 120.0 * u
        parts = [
            (px - c * (palm_a + arm_len * 0.9), py - s * (palm_a + arm_len * 0.9), arm_len, 16.0 * u, ang),
            (px, py, palm_a, palm_b, ang),
        ]
        for k, off in enumerate((-1.5, -0.5, 0.5, 1.5)):
            fan = 0.05 * off
            lx = palm_a * 0.7 + f_len * (0.95 - 0.08 * abs(off))
            ly = off * f_w * 1.8
            fx = px + c * lx - s * ly
            fy = py + s * lx + c * ly
            parts.append((fx, fy, f_len, f_w, ang + fan))
        thumb_ang = ang - 0.9
        parts.append((px + np.cos(thumb_ang) * palm_a, py + np.sin(thumb_ang) * palm_a, 12.0 * u, 5.5 * u, thumb_ang))
        for cx, cy, a, b, t in parts:  # each part on its own patch (same colour: order free)
            y0, y1, x0, x1 = patch_bounds(cx, cy, a, a, p.H, p.W)
            if y1 <= y0 or x1 <= x0:
                continue
            Y, X = _grid(y0, y1, x0, x1)
            alpha = _ellipse_alpha(X, Y, cx, cy, a, b, t)
            along = (X - px) * c + (Y - py) * s
            shade = (0.92 + 0.08 * np.tanh(along / palm_a))[..., None]
            _blend(frame, y0, x0, alpha, (_SKIN_RGB * shade).astype(np.float32))


class DoughMasks:
    """Lazy mask source of a generated dough clip: ``masks[i] -> bool [H, W]`` (the whole dough)."""

    def __init__(self, plan: DoughPlan):
        self.plan = plan

    def __len__(self) -> int:
        return self.plan.T

    def __getitem__(self, i: int) -> np.ndarray:
        p = self.plan
        i = int(i) % p.T
        out = np.zeros((p.H, p.W), bool)
        (y0, x0), m = p.maskpatch_bounds(i)
        out[y0 : y0 + m.shape[0], x0 : x0 + m.shape[1]] = m
        return out


# ----------------------------------------------------------------------------- public
def make_dough_clip(
    seed: int = 0,
    size: tuple[int, int] = (640, 360),
    n_frames: int | None = 300,
    phases: Sequence[tuple[str, float]] = DEFAULT_PHASES,
    *,
    dough_size: float = 70.0,
    growth: float = 1.7,
    max_speed: float = 4.0,
    n_toppings: int = 10,
    noise: float = 3.0,
    fps: float = 30.0,
    name: str | None = None,
) -> Clip:
    """Generate the default clip: a deformable dough blob in the phases of the pizza paper.

    Args:
      seed: every random choice (shape, motions, textures, hands, toppings, noise) comes from it.
      size: ``(W, H)`` of the frames in pixels.
      n_frames: total frames; the phase lengths are rescaled to sum to it (None: their own sum).
      phases: ``(name, length)`` pairs, names from :data:`PHASE_NAMES`, any order or subset.
      dough_size: diameter of the dough at the start (px); hands and toppings scale with it.
      growth: size factor the dough reaches in the extension phase.
      max_speed: bound on the dough centre's motion per frame in px (the tracker's R = 10 covers it).
      n_toppings: toppings placed during the seasoning phase.
      noise: std of the per-pixel sensor noise (0 for none).
      fps: frame rate stored in the clip.

    Returns a :class:`Clip` with lazy frames and masks, exact boxes and the phases as
    ``[(name, start, stop)]``.
    """
    W, H = (int(v) for v in size)
    if W < 32 or H < 32:
        raise ClipError(f"size must be at least 32 x 32 (W, H); got {size}")
    if not 4 <= dough_size <= min(W, H) / max(growth, 1.0) - 8:
        raise ClipError(
            f"dough_size={dough_size} does not fit a {W}x{H} frame with growth {growth} "
            f"(needs 4 <= dough_size <= {min(W, H) / max(growth, 1.0) - 8:.0f})"
        )
    if not growth >= 1.0:
        raise ClipError(f"growth must be >= 1; got {growth}")
    if not max_speed > 0:
        raise ClipError(f"max_speed must be > 0; got {max_speed}")
    lengths = _phase_lengths(phases, n_frames)
    plan = DoughPlan(int(seed), (W, H), lengths, float(dough_size), float(growth), float(max_speed),
                 int(n_toppings))
    boxes = np.stack([plan.box(i) for i in range(plan.T)])  # [T, 4]
    spans, start, seen = [], 0, {}
    for n, k in lengths:
        seen[n] = seen.get(n, 0) + 1
        spans.append((n if seen[n] == 1 else f"{n}_{seen[n]}", start, start + k))
        start += k
    return Clip(
        name=name or f"dough_seed{seed}",
        frames=DoughFrames(plan, noise),
        boxes=boxes,
        fps=fps,
        masks=DoughMasks(plan),
        phases=spans,
    )
