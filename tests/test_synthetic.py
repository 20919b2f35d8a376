"""The generated dough clip: determinism, exact boxes and masks, phases, motion bounds, looks."""
import cv2
import numpy as np
import pytest

from jwnn.clips import Clip, make_dough_clip
from jwnn.clips.synthetic import DEFAULT_PHASES, PHASE_NAMES
from jwnn.metrics import centre

SMALL = dict(size=(200, 150), n_frames=60, dough_size=36.0)


@pytest.fixture(scope="module")
def small():
    return make_dough_clip(seed=3, **SMALL)


@pytest.fixture(scope="module")
def default():
    return make_dough_clip()  # frames are lazy: building it only computes the plan and boxes


def test_default_clip_layout(default):
    c = default
    assert isinstance(c, Clip) and len(c) == 300 and c.frame_shape == (360, 640)
    assert [p[0] for p in c.phases] == list(PHASE_NAMES)
    assert c.phases[0][1] == 0 and c.phases[-1][2] == 300
    assert all(a[2] == b[1] for a, b in zip(c.phases, c.phases[1:]))
    assert c.valid.all() and c.boxes.dtype == np.float64
    w0, h0 = c.first_box[2:]
    assert 55 <= w0 <= 85 and 55 <= h0 <= 85  # ~70 x 70 at the start
    f = c.frame(0)
    assert f.dtype == np.uint8 and f.shape == (360, 640, 3)


def test_deterministic_and_order_free():
    a = make_dough_clip(seed=5, **SMALL)
    b = make_dough_clip(seed=5, **SMALL)
    fa = a.load_all()
    order = np.random.default_rng(0).permutation(len(b))
    fb = np.stack([b.frame(int(i)) for i in order])[np.argsort(order)]
    assert fa.tobytes() == fb.tobytes()
    assert np.array_equal(a.boxes, b.boxes)
    c = make_dough_clip(seed=6, **SMALL)
    assert not np.array_equal(fa[0], c.frame(0))


def test_boxes_are_tight_boxes_of_masks(small):
    for i in range(0, len(small), 7):
        m = small.mask(i)
        ys, xs = np.nonzero(m)
        box = [xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1]
        assert small.boxes[i].tolist() == box


def test_motion_within_window(default):
    step = np.linalg.norm(np.diff(centre(default.boxes), axis=0), axis=1)
    assert step.max() <= 6.0  # well within the tracker's R = 10
    for name, a, b in default.phases:
        if name == "translation":  # it really moves
            path = centre(default.boxes[a:b])
            assert np.ptp(path[:, 0]) > 30 and np.ptp(path[:, 1]) > 20


def test_extension_grows_and_changes_shape(default):
    ph = {n: (a, b) for n, a, b in default.phases}
    a, b = ph["extension"]
    area0 = default.mask(a).sum()
    area1 = default.mask(b - 1).sum()
    assert 1.5**2 <= area1 / area0 <= 2.2**2
    w0, h0 = default.boxes[a, 2:]
    w1, h1 = default.boxes[b - 1, 2:]
    assert abs(np.log((w1 / h1) / (w0 / h0))) > 0.1  # aspect changes, not just a zoom


def test_mask_covers_occluded_dough(default):
    """Hands pass over the dough in manipulation; the mask (the dough itself) stays whole."""
    ph = {n: (a, b) for n, a, b in default.phases}
    a, b = ph["manipulation"]
    areas = np.array([default.mask(i).sum() for i in range(a, b, 3)])
    assert areas.max() / areas.min() < 1.15
    skin = 0
    for i in range(a, b, 3):
        f = default.frame(i).astype(int)
        m = default.mask(i)
        # skin is redder and darker than dough: R - B large, G low
        sk = (f[..., 0] - f[..., 2] > 60) & (f[..., 1] < 185) & (f[..., 0] > 170)
        skin += int((sk & m).sum())
    assert skin > 500  # some frames do have fingers over the dough


def test_toppings_appear_and_stay(default):
    ph = {n: (a, b) for n, a, b in default.phases}
    a, b = ph["seasoning"]

    def red(i):
        f = default.frame(i).astype(int)
        return int(((f[..., 0] > 150) & (f[..., 1] < 90) & default.mask(i)).sum())

    counts = [red(i) for i in (a, a + (b - a) // 2, b - 1)]
    assert counts[0] < counts[1] <= counts[2] + 20 and counts[2] > 100


def test_dough_separable_from_board(default):
    f = default.frame(0).astype(float)
    m = default.mask(0)
    hsv = cv2.cvtColor(default.frame(0), cv2.COLOR_RGB2HSV).astype(float)
    # pale and less saturated than the wood, and the wood is not flat
    assert hsv[..., 2][m].mean() - hsv[..., 2][~m].mean() > 40
    assert hsv[..., 1][m].mean() < hsv[..., 1][~m].mean() - 40
    assert f[~m].std(axis=0).min() > 12


def test_dynamic_background_changes(default):
    ph = {n: (a, b) for n, a, b in default.phases}
    a, b = ph["dynamic_background"]
    f0, f1 = default.frame(a).astype(int), default.frame((a + b) // 2).astype(int)
    m = default.mask(a) | default.mask((a + b) // 2)
    changed = np.abs(f0 - f1).max(axis=2)[~m] > 40
    assert changed.mean() > 0.2


def test_settings():
    c = make_dough_clip(seed=1, size=(160, 120), n_frames=40, phases=(("seasoning", 1), ("translation", 3)),
                        dough_size=30.0, noise=0.0)
    assert len(c) == 40 and [(n, a, b) for n, a, b in c.phases] == [("seasoning", 0, 10), ("translation", 10, 40)]
    assert c.frame_shape == (120, 160)
    assert sum(n for _, n in DEFAULT_PHASES) == 300
    twice = make_dough_clip(n_frames=40, phases=(("translation", 1), ("translation", 1)), size=(160, 120),
                            dough_size=30.0)
    assert [p[0] for p in twice.phases] == ["translation", "translation_2"]
    with pytest.raises(ValueError, match="unknown phase 'tossing'"):
        make_dough_clip(phases=(("tossing", 10),))
    with pytest.raises(ValueError, match="dough_size"):
        make_dough_clip(size=(64, 64), dough_size=70)
    with pytest.raises(ValueError, match="too short"):
        make_dough_clip(n_frames=8)
