"""Candidate scoring with a summed-area table equals a plain numpy loop; the lost rule."""
import jax
import jax.numpy as jnp
import numpy as np
from hypothesis import example, given, settings, strategies as st

from jwnn.baselines.hiob.candidates import pursue, score_boxes, summed_area_table
from jwnn.baselines.hiob.roi import crop_resize, frame_to_grid, grid_to_frame, roi_square


def np_score(mask, boxes, lower=0.2):
    """Per box: exact overlap of the box with every cell, a plain loop."""
    m = np.clip(mask, 0, 1)
    m = np.where(m < lower, 0.0, m)
    rows, cols = m.shape
    total = m.sum()
    out = []
    for x, y, w, h in boxes:
        x0, x1 = np.clip([x, x + w], 0, cols)
        y0, y1 = np.clip([y, y + h], 0, rows)
        area = (x1 - x0) * (y1 - y0)
        if area <= 1e-6:
            out.append(-1.0)
            continue
        inner = 0.0
        for i in range(rows):
            oy = max(0.0, min(y1, i + 1) - max(y0, i))
            for j in range(cols):
                ox = max(0.0, min(x1, j + 1) - max(x0, j))
                inner += m[i, j] * oy * ox
        rest = max(rows * cols - area, 1e-6)
        out.append(float(np.clip(inner / area - (total - inner) / rest, 0, 1)))
    return np.array(out)


_score = jax.jit(score_boxes)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), integer=st.booleans())
@example(seed=1571, integer=False)
def test_sat_score_matches_loop(seed, integer):
    rng = np.random.default_rng(seed)
    mask = rng.uniform(-0.3, 1.3, (9, 9)).astype(np.float32)
    xy = rng.uniform(-3, 10, (16, 2))
    wh = rng.uniform(0.5, 8, (16, 2))
    boxes = np.concatenate([xy, wh], 1)
    if integer:
        boxes = np.round(boxes)
        boxes[:, 2:] = np.maximum(boxes[:, 2:], 1)
    boxes[0] = [20, 20, 2, 2]  # fully outside -> -1
    boxes = boxes.astype(np.float32).astype(np.float64)  # the reference sees the same float32 boxes
    got = np.asarray(_score(jnp.asarray(mask), jnp.asarray(boxes, jnp.float32)))
    # float32 SAT differences, divided by the box's area: small boxes amplify them (seed 1571: 3.2e-4 at 0.51)
    np.testing.assert_allclose(got, np_score(mask, boxes), atol=3e-4, rtol=2e-3)
    assert got[0] == -1.0


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_summed_area_table(seed):
    a = np.random.default_rng(seed).random((5, 7)).astype(np.float32)
    s = np.asarray(summed_area_table(jnp.asarray(a)))
    for i in range(6):
        for j in range(8):
            assert abs(s[i, j] - a[:i, :j].sum()) < 1e-5


ROI = np.array([0, 0, 40], np.float32)  # a 40 px ROI, 10x10 mask: 4 px per cell
KW = dict(n=200, sigma=3.0)
_pursue = jax.jit(pursue, static_argnames=("n", "sigma"))


def test_pursue_finds_the_blob():
    mask = np.zeros((10, 10), np.float32)
    mask[5:7, 2:4] = 1.0  # cells x 2..3, y 5..6 -> pixels x 8..16, y 20..28
    prev = jnp.array([10.0, 16.0, 8.0, 8.0])
    r = _pursue(jax.random.key(0, impl="rbg"), jnp.asarray(mask), prev, jnp.asarray(ROI), **KW)
    box = np.asarray(r.box)
    assert abs(box[0] - 8) < 1.5 and abs(box[1] - 20) < 1.5
    assert float(r.conf) > 0.5 and not bool(r.lost) and not bool(r.kept)


def test_pursue_lost_keeps_previous_box():
    prev = jnp.array([10.0, 16.0, 8.0, 8.0])
    r = _pursue(jax.random.key(1, impl="rbg"), jnp.zeros((10, 10)), prev, jnp.asarray(ROI), **KW)
    assert bool(r.lost) and bool(r.kept) and float(r.conf) == 0.0
    np.testing.assert_array_equal(np.asarray(r.box), np.asarray(prev))


def test_pursue_lost_wide_search_recovers():
    """Nothing near the last box: the second, 5x wider draw finds the far blob."""
    mask = np.zeros((10, 10), np.float32)
    mask[0:2, 7:9] = 1.0  # pixels x 28..36, y 0..8
    prev = jnp.array([2.0, 30.0, 8.0, 8.0])
    r = _pursue(jax.random.key(2, impl="rbg"), jnp.asarray(mask), prev, jnp.asarray(ROI), **KW)
    assert bool(r.lost) and not bool(r.kept) and float(r.conf) > 0.1


def test_roi_square_inside_frame_and_round_trip():
    roi = roi_square((5, 5, 30, 40), (100, 200), 2.0)
    assert roi[2] == 100 and roi[0] >= 0 and roi[1] == 0  # side capped by the frame, shifted in
    roi = roi_square((150, 60, 10, 10), (100, 200), 2.0)
    assert roi[2] == round(2 * np.hypot(10, 10)) and roi[0] + roi[2] <= 200 and roi[1] + roi[2] <= 100
    box = np.array([152.5, 61.0, 7.0, 9.0])
    np.testing.assert_allclose(grid_to_frame(frame_to_grid(box, roi, 46), roi, 46), box)
    frame = np.zeros((100, 200, 3), np.uint8)
    assert crop_resize(frame, roi, 64).shape == (64, 64, 3)
