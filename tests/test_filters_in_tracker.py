"""Every binarisation filter inside the tracker: a short clip runs end to end with it (GrabCut too,
on the host through pure_callback inside the compiled step), follows a moving textured square,
compiles once, and the filter's settings reach it."""
import numpy as np
import pytest

from jwnn.clips.clip import Clip
from jwnn.encode import FILTERS
from jwnn.track import TrackerConfig, start, summarize, track

SMALL = dict(radius=3, max_cells=16, n=4, cap=4, init_repeats=2)
T = 10


def square_clip(H=48, W=64, size=12, seed=0):
    """A warm, bright, textured square walking by known steps over a dark, cool, noisy floor.

    Colour (Gregor, Kalman, Gray code), brightness (Otsu), edges (Kirsch) and a GrabCut
    segmentation all separate it.
    """
    rng = np.random.default_rng(seed)
    moves = rng.integers(-2, 3, size=(T - 1, 2))
    y, x = H // 2 - size // 2, W // 2 - size // 2
    tex = np.stack([rng.integers(215, 245, (size, size)), rng.integers(150, 175, (size, size)),
                    rng.integers(60, 80, (size, size))], axis=-1)
    frames, boxes = [], []
    for t in range(T):
        if t:
            y = int(np.clip(y + moves[t - 1][0], 0, H - size))
            x = int(np.clip(x + moves[t - 1][1], 0, W - size))
        f = np.stack([rng.integers(10, 40, (H, W)), rng.integers(20, 50, (H, W)),
                      rng.integers(60, 90, (H, W))], axis=-1).astype(np.uint8)
        f[y:y + size, x:x + size] = tex
        frames.append(f)
        boxes.append([x, y, size, size])
    return Clip("square", np.stack(frames), np.array(boxes, float))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(FILTERS))
def test_tracker_runs_and_follows_with_every_filter(name):
    clip = square_clip()
    cfg = TrackerConfig.paper(**SMALL, filter=name)
    trk, _ = start(cfg, clip.frame(0), clip.first_box)
    before = trk.step._cache_size()  # the built tracker is cached: other tests' clips (other frame sizes) may share it
    res = track(clip, cfg, progress=False)
    o = res.outputs
    assert o.box.shape == (T, 4) and np.all(np.isfinite(o.box)) and np.all(np.isfinite(o.mi_centre))
    assert np.all(o.box[:, :2] >= 0) and np.all(o.box[:, 0] + o.box[:, 2] <= 64) and np.all(o.box[:, 1] + o.box[:, 3] <= 48)
    m = summarize(res, clip)
    assert m["sr"] == 1.0, m
    assert m["ce"] <= 3.0, m  # follows the square (within a few px; GrabCut ~2 px)
    assert m["te"] <= 4.0, m
    assert np.all(o.retina[1:].sum(axis=(1, 2)) > 0)  # the chosen window is never blank
    # the step is compiled once for the whole clip; GrabCut says it is not jittable (host code)
    assert trk.jittable == (name != "grabcut")
    assert trk.step._cache_size() <= before + 1


@pytest.mark.slow
def test_filter_settings_reach_the_tracker():
    clip = square_clip(seed=1)
    # Kirsch with a threshold above any contrast in the clip sees nothing but the padding: no edges
    trk, state = start(TrackerConfig.paper(**SMALL, filter="kirsch", filter_params=(("threshold", 500.0),)),
                       clip.frame(0), clip.first_box)
    _, out = trk.step(state, clip.frame(1))
    assert float(np.asarray(out.retina).sum()) == 0.0
    # Gray code: the retina has 3 * ceil(log2 levels) bits per cell (retina output sums the planes)
    trk4, s4 = start(TrackerConfig.paper(**SMALL, filter="graycolour", filter_params={"levels": 4}), clip.frame(0),
                     clip.first_box)
    _, out4 = trk4.step(s4, clip.frame(1))
    assert float(np.asarray(out4.retina).max()) <= 6
    assert trk4.config.make_filter().bits_per_cell == 6


def test_kalman_reference_colour_is_tracker_state():
    clip = square_clip(seed=2)
    trk, state = start(TrackerConfig.paper(**SMALL, filter="kalman"), clip.frame(0), clip.first_box)
    mean0 = np.asarray(state.fstate.mean)
    np.testing.assert_allclose(mean0, [230, 162, 70], atol=8)  # the square's median colour
    for i in range(1, T):
        state, _ = trk.step(state, clip.frame(i))
    assert np.all(np.asarray(state.fstate.var) > 0)
    np.testing.assert_allclose(np.asarray(state.fstate.mean), mean0, atol=8)  # stays on the square
