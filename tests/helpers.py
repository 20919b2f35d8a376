"""What several test modules share: small configs, the generated clips, the golden digests.

Kept in one module (imported as ``from helpers import ...``) instead of copies in each test file or
one test module importing another.
"""
import hashlib

import numpy as np

from jwnn.clips.clip import Clip
from jwnn.track import TrackerConfig

#: A small papers'-tracker geometry (7 x 7 windows, 4-tuples, Otsu's filter): quick to compile.
SMALL = dict(radius=3, max_cells=16, n=4, cap=4, init_repeats=2, filter="otsu")
PAPER_SMALL = TrackerConfig.paper(**SMALL)
#: The default's levers on a small grid.
DEFAULT_SMALL = TrackerConfig(radius=3, max_cells=10)

# sha256 of the float32 boxes of the papers' tracker before the levers existed (commit cfe742f):
# TrackerConfig() of that code on otb_Crossing and on make_dough_clip(seed=0, n_frames=80)
GOLDEN = {
    "otb_Crossing": "fd1e2f29fb5d7899a96f25291764444c5889b5e37ab0946783119e6b200bb5bf",
    "dough": "635cb87319491dd3df67a1ad195c2f36003842f0754622ec5a7a5c4f045cdc8d",
}


def digest(boxes) -> str:
    """sha256 of boxes as float32 (the goldens' form)."""
    return hashlib.sha256(np.ascontiguousarray(boxes, np.float32).tobytes()).hexdigest()


def same_outputs(a, b):
    """Every field of two StepOutputs equal bit for bit (None where neither computed it)."""
    for f, x, y in zip(a._fields, a, b):
        assert (x is None) == (y is None), f
        if x is not None:
            assert np.array_equal(x, y), f


def blob_clip(T=12, H=64, W=80, size=12, moves=None, seed=0):
    """A bright textured square on a dark noisy background moving by known integer steps."""
    rng = np.random.default_rng(seed)
    moves = moves if moves is not None else rng.integers(-3, 4, size=(T - 1, 2))
    pos = np.array([H // 2 - size // 2, W // 2 - size // 2])
    frames, boxes = [], []
    tex = rng.integers(180, 255, size=(size, size, 3))
    for t in range(T):
        if t:
            pos = np.clip(pos + moves[t - 1], 0, [H - size, W - size])
        f = rng.integers(0, 60, size=(H, W, 3)).astype(np.uint8)
        f[pos[0]:pos[0] + size, pos[1]:pos[1] + size] = tex
        frames.append(f)
        boxes.append([pos[1], pos[0], size, size])
    return Clip("blob", np.stack(frames), np.array(boxes, float))


# The synthetic clips of the default's tests share one frame size (160 x 240) and a square first
# box, so their compiled rollouts and steps are shared between tests (in a process, and between the
# workers through the persistent compilation cache).


def background(rng, H, W):
    """Blocks of 8 x 8 dull colours with a little noise."""
    bg = np.kron(rng.integers(20, 90, size=(H // 8 + 1, W // 8 + 1, 3)), np.ones((8, 8, 1)))[:H, :W]
    return np.clip(bg + rng.integers(-10, 10, size=(H, W, 3)), 0, 255)


def texture(size):
    """A smooth warm colour texture of ``size x size`` pixels."""
    yy, xx = np.mgrid[0:size, 0:size] / size
    return np.stack([200 + 40 * np.sin(6 * xx), 120 + 60 * np.cos(5 * yy), 60 + 50 * np.sin(4 * (xx + yy))], -1)


def grow_clip(T=60, H=160, W=240, s0=24, seed=0):
    """A textured square whose side grows to 2x and shrinks back while it drifts."""
    rng = np.random.default_rng(seed)
    bg = background(rng, H, W)
    frames, boxes = [], []
    for t in range(T):
        s = int(round(s0 * (1 + np.sin(np.pi * t / (T - 1)))))
        cy, cx = H / 2 + 10 * np.sin(t / 9), W / 2 + 15 * np.cos(t / 11)
        y0, x0 = int(round(cy - s / 2)), int(round(cx - s / 2))
        im = bg.copy()
        im[y0:y0 + s, x0:x0 + s] = texture(s)
        frames.append(np.clip(im + rng.normal(0, 3, im.shape), 0, 255).astype(np.uint8))
        boxes.append([x0, y0, s, s])
    return Clip("grow", np.stack(frames), np.array(boxes, float))


def fast_blob_clip(T=30, H=160, W=240, s=8, speed=6, seed=3):
    """A small textured square (``s`` px) moving ``speed`` px a frame over blocks of dull colours:
    right, down-left, then left (it stays inside the frame)."""
    rng = np.random.default_rng(seed)
    bg = background(rng, H, W)
    d = int(round(speed / np.sqrt(2)))
    moves = [(0, speed)] * 12 + [(d, -d)] * 6 + [(0, -speed)] * (T - 19)
    y, x = H // 3, 20
    frames, boxes = [], []
    tex = texture(s)
    for t in range(T):
        if t:
            y, x = y + moves[t - 1][0], x + moves[t - 1][1]
        im = bg.copy()
        im[y:y + s, x:x + s] = tex
        frames.append(np.clip(im + rng.normal(0, 3, im.shape), 0, 255).astype(np.uint8))
        boxes.append([x, y, s, s])
    return Clip("fast_blob", np.stack(frames), np.array(boxes, float))


def occlusion_clip(T=50, H=160, W=240, s=24, hide=(15, 25), seed=0):
    """A textured square moving right; gone for frames 15..24; then back far away, moving left."""
    rng = np.random.default_rng(seed)
    bg = background(rng, H, W)
    frames, boxes = [], []
    for t in range(T):
        y0, x0 = (40, 30 + t) if t < hide[0] else (110, 170 - (t - hide[0]))
        im = bg.copy()
        visible = not hide[0] <= t < hide[1]
        if visible:
            im[y0:y0 + s, x0:x0 + s] = texture(s)
        frames.append(np.clip(im + rng.normal(0, 3, im.shape), 0, 255).astype(np.uint8))
        boxes.append([x0, y0, s, s] if visible else [np.nan] * 4)
    return Clip("occlusion", np.stack(frames), np.array(boxes, float))
