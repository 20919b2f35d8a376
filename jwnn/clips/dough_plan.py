"""The dough clip's plan: every per-frame parameter of the whole clip (dough centre, scale, outline,
background pan, cloth, hands, toppings) and its textures, all drawn up front from one seed, in one
fixed order (so the same seed gives byte-identical frames). :mod:`jwnn.clips.synthetic` renders it.
"""
from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np

__all__ = ["HARMONICS", "NOISE_FRAMES", "PHASE_NAMES", "DoughPlan", "checks", "patch_bounds", "sin2",
           "smooth_noise", "smoothstep", "wood"]

PHASE_NAMES = ("translation", "dynamic_background", "manipulation", "extension", "seasoning")
HARMONICS = np.arange(2, 6)  # harmonics of the dough outline
NOISE_FRAMES = 8  # frames of sensor noise, picked per frame index


def smooth_noise(rng, h, w, cell) -> np.ndarray:
    """``[h, w]`` float32 smooth noise, zero mean, unit std, correlation length ~ ``cell`` px."""
    gh, gw = max(2, h // cell + 2), max(2, w // cell + 2)
    g = rng.standard_normal((gh, gw)).astype(np.float32)
    n = cv2.resize(g, (w, h), interpolation=cv2.INTER_CUBIC)
    return (n - n.mean()) / (n.std() + 1e-6)


def sin2(u):
    return np.sin(np.pi * u) ** 2


def smoothstep(u):
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


def wood(rng, h, w) -> np.ndarray:
    """``[h, w, 3]`` float32 wooden board: planks, wavy grain, flour dust. Values 0..255."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    plank_h = max(8, h // 6)
    plank = (y // plank_h).astype(int)
    n_planks = int(plank.max()) + 1
    tone = rng.uniform(-0.12, 0.12, n_planks).astype(np.float32)[plank]
    shift = rng.uniform(0, 200, n_planks).astype(np.float32)[plank]
    warp = smooth_noise(rng, h, w, 40) * 6.0
    period = rng.uniform(5.0, 8.0)
    grain = np.sin(2 * np.pi * (y + warp + 0.02 * (x + shift)) / period)
    figure = smooth_noise(rng, h, w, 24)
    t = 0.5 + tone + 0.12 * grain + 0.12 * figure + 0.05 * smooth_noise(rng, h, w, 3)
    t = np.where((y % plank_h) < 2, t - 0.35, t)  # gaps between planks
    dark = np.array([110.0, 66.0, 36.0], np.float32)
    light = np.array([196.0, 140.0, 88.0], np.float32)
    img = dark + np.clip(t, 0, 1)[..., None] * (light - dark)
    dust = np.clip((smooth_noise(rng, h, w, 30) - 1.4) * 0.8, 0.0, 0.55)  # pale flour patches
    img = img + dust[..., None] * (np.array([232.0, 212.0, 178.0], np.float32) - img)
    return img.astype(np.float32)


def checks(rng, h, w) -> np.ndarray:
    """``[h, w, 3]`` float32 blue-and-white checked cloth with soft folds."""
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    c = max(6, int(rng.integers(10, 16)))
    chk = ((x // c + y // c) % 2).astype(np.float32)
    stripe = (((x // c) % 2) * ((y // c) % 2)).astype(np.float32)
    blue = np.array([40.0, 70.0, 160.0], np.float32)
    white = np.array([232.0, 234.0, 240.0], np.float32)
    img = white + (0.55 * chk + 0.45 * stripe)[..., None] * (blue - white)
    fold = 1.0 + 0.08 * smooth_noise(rng, h, w, 50)
    return img * fold[..., None]


def patch_bounds(cx, cy, rx, ry, H, W):
    """Integer bounds ``(y0, y1, x0, x1)`` of the box around (cx, cy) +- (rx, ry), clipped."""
    x0, x1 = int(np.floor(cx - rx)) - 1, int(np.ceil(cx + rx)) + 2
    y0, y1 = int(np.floor(cy - ry)) - 1, int(np.ceil(cy + ry)) + 2
    return max(y0, 0), min(y1, H), max(x0, 0), min(x1, W)


class DoughPlan:
    """Per-frame parameters of the whole clip, all drawn from one seed (``lengths``: the phases as
    ``(name, frames)``; ``size``: ``(W, H)``)."""

    def __init__(self, seed, size, lengths, dough_size, growth, max_speed, n_toppings):
        rng = np.random.default_rng(seed)
        W, H = size
        self.W, self.H = W, H
        T = sum(n for _, n in lengths)
        self.T = T
        self.R0 = dough_size / 2.0
        K = HARMONICS
        # dough state per frame
        self.cx = np.zeros(T)
        self.cy = np.zeros(T)
        self.scale = np.ones(T)
        t = np.arange(T, dtype=np.float64)
        self.rot = rng.uniform(0, 2 * np.pi) + rng.choice([-1, 1]) * 0.004 * t
        amp0 = rng.uniform(0.03, 0.07, K.size) / np.sqrt(K - 1)
        amp1 = rng.uniform(0.05, 0.12, K.size) / np.sqrt(K - 1)
        self.phi = rng.uniform(0, 2 * np.pi, K.size)
        wob_f = rng.uniform(0.02, 0.06, K.size)
        wob_p = rng.uniform(0, 2 * np.pi, K.size)
        wobble = 0.012 * np.sin(wob_f[None] * t[:, None] * 2 * np.pi + wob_p[None])  # [T, K]
        self.amp = np.tile(amp0, (T, 1)) + wobble  # [T, K]
        asp0 = rng.uniform(1.0, 1.12)
        asp1 = asp0 * rng.uniform(1.15, 1.3)
        self.aspect = np.full(T, asp0)
        self.bg_off = np.zeros((T, 2))
        self.cloth = np.zeros((T, 3))  # cx, cy, visible
        self.hands = np.zeros((T, 2, 4))  # [T, hand, (px, py, angle, visible)]
        self.phase_id = np.zeros(T, int)
        # what carries from one phase to the next (the dough's last centre, scale, outline, pan)
        c = SimpleNamespace(x=W / 2 + rng.uniform(-10, 10), y=H / 2 + rng.uniform(-8, 8), s=1.0,
                            amp=amp0.copy(), amp0=amp0, amp1=amp1, asp=asp0, asp1=asp1, off=np.zeros(2),
                            pan=np.array([1.0, 0.5]) * rng.choice([-1, 1], 2), tops=[],
                            dough_size=dough_size, growth=growth, max_speed=max_speed, n_toppings=n_toppings)
        c.room_x = max(0.0, (W - 2 * self.R0 * growth) / 2 - 12)
        c.room_y = max(0.0, (H - 2 * self.R0 * growth) / 2 - 12)
        start = 0
        for name, n in lengths:
            self._phase(rng, c, name, start, n)
            start += n
        self.toppings = np.array(c.tops, np.float64).reshape(-1, 6)
        self._textures(rng)

    def _phase(self, rng, c, name: str, start: int, n: int) -> None:
        """Frames ``start .. start + n - 1`` of phase ``name``, from the carried state ``c``."""
        sl = slice(start, start + n)
        u = np.arange(n) / n  # local time in [0, 1)
        self.phase_id[sl] = PHASE_NAMES.index(name)
        px, py, ps = np.full(n, c.x), np.full(n, c.y), np.full(n, c.s)
        if name == "translation":
            px, py = self._translation(rng, c, n, px, py)
        elif name == "dynamic_background":
            px, py = self._dynamic_background(rng, c, sl, n, u)
        elif name == "manipulation":
            px, py = self._manipulation(rng, c, start, n, u)
        elif name == "extension":
            px, py, ps = self._extension(rng, c, sl, u)
        elif name == "seasoning":
            self._seasoning(rng, c, start, n)
        if name != "extension":
            self.amp[sl] = c.amp[None] + self.amp[sl] - c.amp0
            self.aspect[sl] = c.asp
        if name != "dynamic_background":
            self.bg_off[sl] = c.off[None]
        self.cx[sl], self.cy[sl], self.scale[sl] = px, py, ps
        c.x, c.y, c.s = float(px[-1]), float(py[-1]), float(ps[-1])

    def _translation(self, rng, c, n, px, py):
        """Horizontal, vertical, then circular motion (at most ``max_speed`` px a frame)."""
        n1, n2 = n // 3, n // 3
        n3 = n - n1 - n2
        ah = min(0.5 * c.dough_size, c.max_speed * n1 / np.pi * 0.95, c.room_x)
        av = min(0.35 * c.dough_size, c.max_speed * n2 / np.pi * 0.95, c.room_y)
        rho = min(0.3 * c.dough_size, c.max_speed * n3 / (2 * np.pi) * 0.95, c.room_x, c.room_y)
        sh, sv = rng.choice([-1, 1], 2)
        u1, u2, u3 = np.arange(n1) / n1, np.arange(n2) / n2, np.arange(n3) / n3
        px[:n1] = c.x + sh * ah * sin2(u1)
        py[n1 : n1 + n2] = c.y + sv * av * sin2(u2)
        px[n1 + n2 :] = c.x + sh * rho * (np.cos(2 * np.pi * u3) - 1)
        py[n1 + n2 :] = c.y + sv * rho * np.sin(2 * np.pi * u3)
        return px, py

    def _dynamic_background(self, rng, c, sl, n, u):
        """The dough sways while the board pans and a checked cloth sweeps in behind it and out."""
        x, y, W, H = c.x, c.y, self.W, self.H
        px = x + 3.0 * np.sin(2 * np.pi * u)
        py = y + 1.5 * np.sin(4 * np.pi * u)
        offs = c.off[None] + c.pan[None] * np.arange(1, n + 1)[:, None]
        self.bg_off[sl] = offs
        c.off = offs[-1].copy()
        side = rng.choice([-1, 1])
        cw = 0.55 * W
        far = x + side * (W / 2 + cw + 20 + abs(x - W / 2))
        near = x + side * 0.1 * cw
        self.cloth[sl, 0] = far + (near - far) * sin2(u)
        self.cloth[sl, 1] = y + rng.uniform(-0.1, 0.1) * H
        self.cloth[sl, 2] = 1.0
        return px, py

    def _manipulation(self, rng, c, start, n, u):
        """A hand reaches over the dough from a random side and retreats, once every 20 frames."""
        R0, s = self.R0, c.s
        px = c.x + 2.0 * np.sin(2 * np.pi * 1.5 * u)
        py = c.y + 2.0 * np.sin(2 * np.pi * 1.0 * u + 1.0)
        n_pass = max(1, n // 20)
        bounds = np.linspace(0, n, n_pass + 1).astype(int)
        for a, b in zip(bounds[:-1], bounds[1:]):
            m = b - a
            ang = rng.uniform(0, 2 * np.pi)  # the hand comes from direction ang
            reach = rng.uniform(0.4, 0.85)  # share of the radius the fingers cover
            tip = 61.0 * R0 / 35.0  # palm centre to finger tips (see DoughFrames._hand)
            far_d = R0 * s + 4.0 * R0 + tip
            near_d = R0 * s * (1.0 - reach) + tip  # palm distance at the deepest point
            d = far_d + (near_d - far_d) * sin2(np.arange(m) / m)
            idx = np.arange(start + a, start + b)
            self.hands[idx, 0, 0] = px[a:b] + d * np.cos(ang)
            self.hands[idx, 0, 1] = py[a:b] + d * np.sin(ang)
            self.hands[idx, 0, 2] = ang + np.pi  # fingers point at the dough
            self.hands[idx, 0, 3] = 1.0
        return px, py

    def _extension(self, rng, c, sl, u):
        """The dough grows to ``growth`` times its size and changes shape, two hands on its rim."""
        g = smoothstep(u * 1.15)
        ps = c.s + (c.growth * c.s - c.s) * g
        self.amp[sl] = c.amp[None] + (c.amp1 - c.amp)[None] * g[:, None] + self.amp[sl] - c.amp0
        self.aspect[sl] = c.asp + (c.asp1 - c.asp) * g
        px = c.x + 1.5 * np.sin(2 * np.pi * u)
        py = c.y + 0.0 * u
        ang = rng.uniform(0, np.pi)
        for hnd, a in enumerate((ang, ang + np.pi)):
            R0 = self.R0
            d = 0.8 * R0 * ps + 61.0 * R0 / 35.0  # finger tips over the rim
            self.hands[sl, hnd, 0] = px + d * np.cos(a)
            self.hands[sl, hnd, 1] = py + d * np.sin(a)
            self.hands[sl, hnd, 2] = a + np.pi
            self.hands[sl, hnd, 3] = 1.0
        c.amp = c.amp1.copy()
        c.asp = c.asp1
        return px, py, ps

    def _seasoning(self, rng, c, start, n):
        """Toppings appear on the dough one by one: ``(radius fraction, angle, tomato?, size, first
        frame, basil tilt)`` each."""
        times = np.linspace(0.05, 0.8, c.n_toppings) * n
        for k in range(c.n_toppings):
            tomato = bool(rng.random() < 0.6)
            c.tops.append((np.sqrt(rng.uniform(0.0, 0.55)), rng.uniform(0, 2 * np.pi), 1.0 if tomato else 0.0,
                           rng.uniform(0.8, 1.2), start + int(times[k]), rng.uniform(0, np.pi)))

    def _textures(self, rng) -> None:
        """The board, the cloth, the dough's texture and the sensor noise (drawn after the phases)."""
        H, W = self.H, self.W
        pad = int(np.ceil(np.abs(self.bg_off).max())) + 2
        self.pad = pad
        self.background = wood(rng, H + 2 * pad, W + 2 * pad)  # [H + 2 pad, W + 2 pad, 3]
        self.cloth_tex = checks(rng, int(0.8 * H) + 2, int(0.55 * W) * 2 + 2)
        # object-frame texture of the dough, sampled in units of the outline radius
        tex_n = 128
        self.dough_tex = (
            4.0 * smooth_noise(rng, tex_n, tex_n, 16)
            + 2.0 * smooth_noise(rng, tex_n, tex_n, 4)
            - 10.0 * np.clip(smooth_noise(rng, tex_n, tex_n, 6) - 1.8, 0, None)  # small pits
        ).astype(np.float32)
        self.noise_bank = rng.normal(0.0, 1.0, (NOISE_FRAMES, H, W, 3)).astype(np.float32)
        self.noise_pick = rng.integers(0, NOISE_FRAMES, self.T)

    # ------------------------------------------------------------------ dough geometry
    def outline_max(self, i) -> float:
        return self.R0 * self.scale[i] * self.aspect[i] * (1 + np.abs(self.amp[i]).sum()) + 2

    def dough(self, i, margin=0.0):
        """On the patch around the dough: bounds, signed distance to the outline (px, > 0 inside),
        distance relative to the outline radius, and the direction (cos, sin) in the dough frame."""
        rmax = self.outline_max(i) + margin
        y0, y1, x0, x1 = patch_bounds(self.cx[i], self.cy[i], rmax, rmax, self.H, self.W)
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
        for k in range(1, int(HARMONICS[-1]) + 1):  # z^k = e^{i k theta}
            if k >= HARMONICS[0]:
                j = k - int(HARMONICS[0])
                pert += np.float32(self.amp[i, j]) * (zk * np.complex64(np.exp(1j * self.phi[j]))).real
            zk = zk * z
        r = np.float32(self.R0 * self.scale[i]) * ell * pert  # outline radius per pixel direction
        return (y0, x0), r - d, d / np.maximum(r, 1e-6), (c1, s1)

    def maskpatch_bounds(self, i):
        (y0, x0), sd, _, _ = self.dough(i)
        return (y0, x0), sd >= 0

    def box(self, i) -> np.ndarray:
        (y0, x0), m = self.maskpatch_bounds(i)
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        if rows.size == 0:
            return np.full(4, np.nan)
        return np.array(
            [x0 + cols[0], y0 + rows[0], cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1], float
        )
