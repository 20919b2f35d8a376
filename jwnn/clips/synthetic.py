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

import cv2
import numpy as np

from jwnn.clips.clip import Clip
from jwnn.errors import ClipError

__all__ = ["PHASE_NAMES", "DEFAULT_PHASES", "DoughFrames", "DoughMasks", "make_dough_clip"]

PHASE_NAMES = ("translation", "dynamic_background", "manipulation", "extension", "seasoning")
DEFAULT_PHASES: tuple[tuple[str, int], ...] = (
    ("translation", 90),
    ("dynamic_background", 50),
    ("manipulation", 60),
    ("extension", 50),
    ("seasoning", 50),
)

_K = np.arange(2, 6)  # harmonics of the dough outline
_DOUGH_RGB = np.array([236.0, 214.0, 172.0], np.float32)
_RIM_RGB = np.array([200.0, 160.0, 100.0], np.float32)
_SKIN_RGB = np.array([214.0, 160.0, 128.0], np.float32)
_TOMATO_RGB = np.array([196.0, 40.0, 32.0], np.float32)
_BASIL_RGB = np.array([46.0, 120.0, 40.0], np.float32)
_N_NOISE = 8  # frames of sensor noise, picked per frame index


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


def _smooth_noise(rng, h, w, cell) -> np.ndarray:
    """``[h, w]`` float32 smooth noise, zero mean, unit std, correlation length ~ ``cell`` px."""
    gh, gw = max(2, h // cell + 2), max(2, w // cell + 2)
    g = rng.standard_normal((gh, gw)).astype(np.float32)
    n = cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
    return (n - n.mean()) / (n.std() + 1e-6)


def _sin2(u):
    return np.sin(np.pi * u) ** 2


def _smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def _wood(rng, h, w) -> np.ndarray:
    """``[h, w, 3]`` float32 wooden board: planks, wavy grain, flour dust. Values 0..255."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    plank_h = max(8, h // 6)
    plank = (y // plank_h).astype(int)
    n_planks = int(plank.max()) + 1
    tone = rng.uniform(-0.12, 0.12, n_planks).astype(np.float32)[plank]
    shift = rng.uniform(0, 200, n_planks).astype(np.float32)[plank]
    warp = _smooth_noise(rng, h, w, 40) * 6.0
    period = rng.uniform(5.0, 8.0)
    grain = np.sin(2 * np.pi * (y + warp + 0.02 * (x + shift)) / period)
    figure = _smooth_noise(rng, h, w, 24)
    t = 0.5 + tone + 0.12 * grain + 0.12 * figure + 0.05 * _smooth_noise(rng, h, w, 3)
    t = np.where((y % plank_h) < 2, t - 0.35, t)  # gaps between planks
    dark = np.array([110.0, 66.0, 36.0], np.float32)
    light = np.array([196.0, 140.0, 88.0], np.float32)
    img = dark + np.clip(t, 0, 1)[..., None] * (light - dark)
    dust = np.clip((_smooth_noise(rng, h, w, 30) - 1.4) * 0.8, 0.0, 0.55)  # pale flour patches
    img = img + dust[..., None] * (np.array([232.0, 212.0, 178.0], np.float32) - img)
    return img.astype(np.float32)


def _checks(rng, h, w) -> np.ndarray:
    """``[h, w, 3]`` float32 blue-and-white checked cloth with soft folds."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    c = max(6, int(rng.integers(10, 16)))
    chk = ((x // c + y // c) % 2).astype(np.float32)
    stripe = (((x // c) % 2) * ((y // c) % 2)).astype(np.float32)
    blue = np.array([40.0, 70.0, 160.0], np.float32)
    white = np.array([232.0, 234.0, 240.0], np.float32)
    img = white + (0.55 * chk + 0.45 * stripe)[..., None] * (blue - white)
    fold = 1.0 + 0.08 * _smooth_noise(rng, h, w, 50)
    return img * fold[..., None]


def _patch(cx, cy, rx, ry, H, W):
    """Integer bounds ``(y0, y1, x0, x1)`` of the box around (cx, cy) +- (rx, ry), clipped."""
    x0, x1 = int(np.floor(cx - rx)) - 1, int(np.ceil(cx + rx)) + 2
    y0, y1 = int(np.floor(cy - ry)) - 1, int(np.ceil(cy + ry)) + 2
    return max(y0, 0), min(y1, H), max(x0, 0), min(x1, W)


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


# ----------------------------------------------------------------------------- the plan
class _Plan:
    """Per-frame parameters of the whole clip, all drawn from one seed."""

    def __init__(self, seed, size, lengths, dough_size, growth, max_speed, n_toppings):
        rng = np.random.default_rng(seed)
        W, H = size
        self.W, self.H = W, H
        T = sum(n for _, n in lengths)
        self.T = T
        self.R0 = dough_size / 2.0
        R0 = self.R0
        # dough state per frame
        self.cx = np.zeros(T)
        self.cy = np.zeros(T)
        self.scale = np.ones(T)
        t = np.arange(T, dtype=np.float64)
        self.rot = rng.uniform(0, 2 * np.pi) + rng.choice([-1, 1]) * 0.004 * t
        amp0 = rng.uniform(0.03, 0.07, _K.size) / np.sqrt(_K - 1)
        amp1 = rng.uniform(0.05, 0.12, _K.size) / np.sqrt(_K - 1)
        self.phi = rng.uniform(0, 2 * np.pi, _K.size)
        wob_f = rng.uniform(0.02, 0.06, _K.size)
        wob_p = rng.uniform(0, 2 * np.pi, _K.size)
        wobble = 0.012 * np.sin(wob_f[None] * t[:, None] * 2 * np.pi + wob_p[None])  # [T, K]
        self.amp = np.tile(amp0, (T, 1)) + wobble  # [T, K]
        asp0 = rng.uniform(1.0, 1.12)
        asp1 = asp0 * rng.uniform(1.15, 1.3)
        self.aspect = np.full(T, asp0)
        self.bg_off = np.zeros((T, 2))
        self.cloth = np.zeros((T, 3))  # cx, cy, visible
        self.hands = np.zeros((T, 2, 4))  # [T, hand, (px, py, angle, visible)]
        self.phase_id = np.zeros(T, int)

        x, y = W / 2 + rng.uniform(-10, 10), H / 2 + rng.uniform(-8, 8)
        s, amp, asp, off = 1.0, amp0.copy(), asp0, np.zeros(2)
        pan = np.array([1.0, 0.5]) * rng.choice([-1, 1], 2)
        room_x = max(0.0, (W - 2 * R0 * growth) / 2 - 12)
        room_y = max(0.0, (H - 2 * R0 * growth) / 2 - 12)
        tops = []
        start = 0
        for pid, (name, n) in enumerate(lengths):
            sl = slice(start, start + n)
            u = np.arange(n) / n  # local time in [0, 1)
            self.phase_id[sl] = PHASE_NAMES.index(name)
            px, py = np.full(n, x), np.full(n, y)
            ps = np.full(n, s)
            if name == "translation":
                n1, n2 = n // 3, n // 3
                n3 = n - n1 - n2
                ah = min(0.5 * dough_size, max_speed * n1 / np.pi * 0.95, room_x)
                av = min(0.35 * dough_size, max_speed * n2 / np.pi * 0.95, room_y)
                rho = min(0.3 * dough_size, max_speed * n3 / (2 * np.pi) * 0.95, room_x, room_y)
                sh, sv = rng.choice([-1, 1], 2)
                u1, u2, u3 = np.arange(n1) / n1, np.arange(n2) / n2, np.arange(n3) / n3
                px[:n1] = x + sh * ah * _sin2(u1)
                py[n1 : n1 + n2] = y + sv * av * _sin2(u2)
                px[n1 + n2 :] = x + sh * rho * (np.cos(2 * np.pi * u3) - 1)
                py[n1 + n2 :] = y + sv * rho * np.sin(2 * np.pi * u3)
            elif name == "dynamic_background":
                px = x + 3.0 * np.sin(2 * np.pi * u)
                py = y + 1.5 * np.sin(4 * np.pi * u)
                offs = off[None] + pan[None] * np.arange(1, n + 1)[:, None]
                self.bg_off[sl] = offs
                off = offs[-1].copy()
                side = rng.choice([-1, 1])
                cw = 0.55 * W
                far = x + side * (W / 2 + cw + 20 + abs(x - W / 2))
                near = x + side * 0.1 * cw
                self.cloth[sl, 0] = far + (near - far) * _sin2(u)
                self.cloth[sl, 1] = y + rng.uniform(-0.1, 0.1) * H
                self.cloth[sl, 2] = 1.0
            elif name == "manipulation":
                px = x + 2.0 * np.sin(2 * np.pi * 1.5 * u)
                py = y + 2.0 * np.sin(2 * np.pi * 1.0 * u + 1.0)
                n_pass = max(1, n // 20)
                bounds = np.linspace(0, n, n_pass + 1).astype(int)
                for a, b in zip(bounds[:-1], bounds[1:]):
                    m = b - a
                    ang = rng.uniform(0, 2 * np.pi)  # the hand comes from direction ang
                    reach = rng.uniform(0.4, 0.85)  # share of the radius the fingers cover
                    tip = 61.0 * R0 / 35.0  # palm centre to finger tips (see DoughFrames._hand)
                    far_d = R0 * s + 4.0 * R0 + tip
                    near_d = R0 * s * (1.0 - reach) + tip  # palm distance at the deepest point
                    d = far_d + (near_d - far_d) * _sin2(np.arange(m) / m)
                    idx = np.arange(start + a, start + b)
                    self.hands[idx, 0, 0] = px[a:b] + d * np.cos(ang)
                    self.hands[idx, 0, 1] = py[a:b] + d * np.sin(ang)
                    self.hands[idx, 0, 2] = ang + np.pi  # fingers point at the dough
                    self.hands[idx, 0, 3] = 1.0
            elif name == "extension":
                g = _smoothstep(u * 1.15)
                ps = s + (growth * s - s) * g
                self.amp[sl] = amp[None] + (amp1 - amp)[None] * g[:, None] + self.amp[sl] - amp0
                self.aspect[sl] = asp + (asp1 - asp) * g
                px = x + 1.5 * np.sin(2 * np.pi * u)
                py = y + 0.0 * u
                ang = rng.uniform(0, np.pi)
                for hnd, a in enumerate((ang, ang + np.pi)):
                    d = 0.8 * R0 * ps + 61.0 * R0 / 35.0  # finger tips over the rim
                    self.hands[sl, hnd, 0] = px + d * np.cos(a)
                    self.hands[sl, hnd, 1] = py + d * np.sin(a)
                    self.hands[sl, hnd, 2] = a + np.pi
                    self.hands[sl, hnd, 3] = 1.0
                amp = amp1.copy()
                asp = asp1
            elif name == "seasoning":
                times = np.linspace(0.05, 0.8, n_toppings) * n
                for k in range(n_toppings):
                    tomato = bool(rng.random() < 0.6)
                    tops.append(
                        (
                            np.sqrt(rng.uniform(0.0, 0.55)),  # radius fraction of the outline
                            rng.uniform(0, 2 * np.pi),  # angle in the dough frame
                            1.0 if tomato else 0.0,
                            rng.uniform(0.8, 1.2),  # size factor
                            start + int(times[k]),  # first frame it is on the dough
                            rng.uniform(0, np.pi),  # basil leaf tilt
                        )
                    )
            if name != "extension":
                self.amp[sl] = amp[None] + self.amp[sl] - amp0
                self.aspect[sl] = asp
            if name != "dynamic_background":
                self.bg_off[sl] = off[None]
            self.cx[sl], self.cy[sl], self.scale[sl] = px, py, ps
            x, y, s = float(px[-1]), float(py[-1]), float(ps[-1])
            start += n
        self.toppings = np.array(tops, np.float64).reshape(-1, 6)
        pad = int(np.ceil(np.abs(self.bg_off).max())) + 2
        self.pad = pad
        self.background = _wood(rng, H + 2 * pad, W + 2 * pad)  # [H + 2 pad, W + 2 pad, 3]
        self.cloth_tex = _checks(rng, int(0.8 * H) + 2, int(0.55 * W) * 2 + 2)
        # object-frame texture of the dough, sampled in units of the outline radius
        tex_n = 128
        self.dough_tex = (
            4.0 * _smooth_noise(rng, tex_n, tex_n, 16)
            + 2.0 * _smooth_noise(rng, tex_n, tex_n, 4)
            - 10.0 * np.clip(_smooth_noise(rng, tex_n, tex_n, 6) - 1.8, 0, None)  # small pits
        ).astype(np.float32)
        self.noise_bank = rng.normal(0.0, 1.0, (_N_NOISE, H, W, 3)).astype(np.float32)
        self.noise_pick = rng.integers(0, _N_NOISE, T)

    # ------------------------------------------------------------------ dough geometry
    def outline_max(self, i) -> float:
        return self.R0 * self.scale[i] * self.aspect[i] * (1 + np.abs(self.amp[i]).sum()) + 2

    def dough(self, i, margin=0.0):
        """On the patch around the dough: bounds, signed distance to the outline (px, > 0 inside),
        distance relative to the outline radius, and the direction (cos, sin) in the dough frame."""
        rmax = self.outline_max(i) + margin
        y0, y1, x0, x1 = _patch(self.cx[i], self.cy[i], rmax, rmax, self.H, self.W)
        dx = (np.arange(x0, x1, dtype=np.float32) + np.float32(0.5 - self.cx[i]))[None, :]
        dy = (np.arange(y0, y1, dtype=np.float32) + np.float32(0.5 - self.cy[i]))[:, None]
        d = np.sqrt(dx * dx + dy * dy)  # [h, w]
        z = (dx + 1j * dy).astype(np.complex64) / np.maximum(d, 1e-6)
        z = z * np.complex64(np.exp(-1j * self.rot[i]))  # unit direction in the dough frame
        c1, s1 = z.real, z.imag
        a = np.float32(self.aspect[i])
        ell = 1.0 / np.sqrt((c1 / a) ** 2 + (s1 * a) ** 2)
        pert = np.ones_like(d)
        zk = z
        for k in range(1, int(_K[-1]) + 1):  # z^k = e^{i k theta}
            if k >= _K[0]:
                j = k - int(_K[0])
                pert += np.float32(self.amp[i, j]) * (zk * np.complex64(np.exp(1j * self.phi[j]))).real
            zk = zk * z
        r = np.float32(self.R0 * self.scale[i]) * ell * pert  # outline radius per pixel direction
        return (y0, x0), r - d, d / np.maximum(r, 1e-6), (c1, s1)

    def mask_patch(self, i):
        (y0, x0), sd, _, _ = self.dough(i)
        return (y0, x0), sd >= 0

    def box(self, i) -> np.ndarray:
        (y0, x0), m = self.mask_patch(i)
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        if rows.size == 0:
            return np.full(4, np.nan)
        return np.array(
            [x0 + cols[0], y0 + rows[0], cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1], float
        )


# ----------------------------------------------------------------------------- sources
class DoughFrames:
    """Lazy frame source of a generated dough clip: ``frames[i] -> uint8 [H, W, 3]`` RGB."""

    def __init__(self, plan: _Plan, noise: float):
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
        y0, y1, x0, x1 = _patch(cx, cy, a, b, p.H, p.W)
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
            y0, y1, x0, x1 = _patch(cx, cy, ra, ra, p.H, p.W)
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
            y0, y1, x0, x1 = _patch(cx, cy, a, a, p.H, p.W)
            if y1 <= y0 or x1 <= x0:
                continue
            Y, X = _grid(y0, y1, x0, x1)
            alpha = _ellipse_alpha(X, Y, cx, cy, a, b, t)
            along = (X - px) * c + (Y - py) * s
            shade = (0.92 + 0.08 * np.tanh(along / palm_a))[..., None]
            _blend(frame, y0, x0, alpha, (_SKIN_RGB * shade).astype(np.float32))


class DoughMasks:
    """Lazy mask source of a generated dough clip: ``masks[i] -> bool [H, W]`` (the whole dough)."""

    def __init__(self, plan: _Plan):
        self.plan = plan

    def __len__(self) -> int:
        return self.plan.T

    def __getitem__(self, i: int) -> np.ndarray:
        p = self.plan
        i = int(i) % p.T
        out = np.zeros((p.H, p.W), bool)
        (y0, x0), m = p.mask_patch(i)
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
    plan = _Plan(int(seed), (W, H), lengths, float(dough_size), float(growth), float(max_speed),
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
