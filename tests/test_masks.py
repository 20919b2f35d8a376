"""DAVIS J and F, box masks and the tracker's cell masks against the plain references."""
import math

import jax
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from jwnn import metrics as M
from jwnn.track import mask as MK
import reference as ref


def blobs(max_side=20):
    """Random masks with structure: a few filled rectangles, XOR-ed, plus random specks."""

    @st.composite
    def strat(draw):
        H = draw(st.integers(1, max_side))
        W = draw(st.integers(1, max_side))
        m = np.zeros((H, W), bool)
        for _ in range(draw(st.integers(0, 3))):
            i0, i1 = sorted(draw(st.tuples(st.integers(0, H), st.integers(0, H))))
            j0, j1 = sorted(draw(st.tuples(st.integers(0, W), st.integers(0, W))))
            m[i0:i1, j0:j1] ^= True
        noise = draw(arrays(bool, (H, W), elements=st.booleans()))
        if draw(st.booleans()):
            m ^= noise & draw(arrays(bool, (H, W), elements=st.booleans()))
        return m

    return strat()


def shift(a, dy, dx):
    """``a`` moved by (dy, dx) pixels, zeros coming in."""
    H, W = a.shape
    b = np.zeros_like(a)
    if abs(dy) < H and abs(dx) < W:
        b[max(dy, 0):H + min(dy, 0), max(dx, 0):W + min(dx, 0)] = a[max(-dy, 0):H - max(dy, 0), max(-dx, 0):W - max(dx, 0)]
    return b


@st.composite
def mask_pairs(draw):
    a = draw(blobs())
    b = draw(arrays(bool, a.shape, elements=st.booleans()))
    mode = draw(st.sampled_from(["noise", "shift", "same"]))
    if mode == "shift":
        b = shift(a, draw(st.integers(-3, 3)), draw(st.integers(-3, 3)))
    elif mode == "same":
        b = a.copy()
    return a, b


# ----------------------------------------------------------------------------- J and F vs the reference
@settings(max_examples=150, deadline=None)
@given(mask_pairs(), st.sampled_from([M.BOUND_TH, 0.05, 1, 2, 3]))
def test_j_and_f_equal_the_reference(pair, bound_th):
    a, b = pair
    assert M.jaccard(a, b) == pytest.approx(ref.ref_jaccard(a, b), abs=1e-12)
    got = M.boundary_prf(a, b, bound_th)
    assert got == pytest.approx(ref.ref_f_measure(a, b, bound_th), abs=1e-12)
    assert M.f_measure(a, b, bound_th) == got[0]


@settings(max_examples=100, deadline=None)
@given(blobs())
def test_boundary_map_equals_the_reference(m):
    b = M.boundary_map(m)
    assert sorted(zip(*np.nonzero(b))) == ref.ref_boundary(m)


@pytest.mark.parametrize("r", [0, 1, 2, 3, 5, 8, 13])
def test_disk_is_the_integer_disk(r):
    d = M.disk(r)
    assert d.shape == (2 * r + 1, 2 * r + 1)
    for i in range(2 * r + 1):
        for j in range(2 * r + 1):
            assert d[i, j] == ((i - r) ** 2 + (j - r) ** 2 <= r * r)


def test_bound_pixels():
    assert M.bound_pixels((480, 854)) == 8  # ceil(0.008 * 979.6)
    assert M.bound_pixels((240, 360)) == math.ceil(0.008 * math.hypot(240, 360))
    assert M.bound_pixels((10, 10), 3) == 3
    with pytest.raises(ValueError):
        M.bound_pixels((10, 10), 0)


# ----------------------------------------------------------------------------- hand-made cases
def square(H=40, W=40, y=10, x=10, s=12):
    m = np.zeros((H, W), bool)
    m[y:y + s, x:x + s] = True
    return m


def test_square_shifted_by_one_pixel():
    a, b = square(), square(x=11)
    assert M.jaccard(a, b) == pytest.approx(11 * 12 / (13 * 12))
    # tolerance ceil(0.008 * 56.6) = 1 px: every boundary pixel has a partner one pixel away
    assert M.boundary_prf(a, b) == (1.0, 1.0, 1.0)
    # with a tolerance of 0.5 px -> 1 px still (ceil); an explicit sub-pixel radius does not exist,
    # so check a 3-pixel shift misses the vertical sides but keeps the horizontal ones within 1 px
    c = square(x=13)
    f, p, r = M.boundary_prf(a, c)
    assert 0 < p < 1 and 0 < r < 1 and f == pytest.approx(2 * p * r / (p + r))
    assert (f, p, r) == pytest.approx(ref.ref_f_measure(a, c))


def test_thin_ring():
    ring = square(s=14) & ~square(y=11, x=11, s=12)  # one pixel wide
    assert ring.sum() == 14 * 14 - 12 * 12
    filled = square(s=14)
    assert M.jaccard(ring, filled) == pytest.approx(ring.sum() / filled.sum())
    assert M.boundary_prf(ring, ring) == (1.0, 1.0, 1.0)
    # the ring's outer and inner boundaries are within 1 px of the filled square's outline, so its
    # recall is 1; its inner boundary pixels that are > 1 px from the outline lower the precision
    f, p, r = M.boundary_prf(ring, filled)
    assert r == 1.0 and (f, p, r) == pytest.approx(ref.ref_f_measure(ring, filled))


def test_empty_masks():
    e = np.zeros((30, 30), bool)
    assert M.jaccard(e, e) == 1.0
    assert M.boundary_prf(e, e) == (1.0, 1.0, 1.0)


def test_one_empty_one_not():
    e, s = np.zeros((30, 30), bool), square(30, 30)
    assert M.jaccard(e, s) == 0.0 and M.jaccard(s, e) == 0.0
    assert M.boundary_prf(e, s) == (0.0, 1.0, 0.0)  # nothing predicted: P = 1, R = 0
    assert M.boundary_prf(s, e) == (0.0, 0.0, 1.0)  # nothing there: P = 0, R = 1


def test_full_frame_mask_has_no_boundary():
    full = np.ones((20, 30), bool)
    assert not M.boundary_map(full).any()
    assert M.boundary_prf(full, full) == (1.0, 1.0, 1.0)


def test_mask_errors_name_the_shapes():
    with pytest.raises(ValueError, match="30x20.*31x20"):
        M.jaccard(np.zeros((20, 30)), np.zeros((20, 31)))
    with pytest.raises(ValueError, match=r"\[H, W\]"):
        M.f_measure(np.zeros((2, 20, 30)), np.zeros((2, 20, 30)))


# ----------------------------------------------------------------------------- mean, recall, decay
@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=1, max_size=300))
def test_decay_equals_the_reference(values):
    assert M.seg_decay(values) == pytest.approx(ref.ref_decay(values), abs=1e-12)


def test_decay_bins_like_davis():
    # DAVIS: ids = round(linspace(1, n, 5) + 1e-10) - 1; bin i = X[ids[i] : ids[i+1] + 1]
    assert M.decay_bins(10) == [(0, 3), (2, 6), (5, 8), (7, 10)]  # edges 1, 3.25, 5.5, 7.75, 10
    assert M.decay_bins(1) == [(0, 1)] * 4
    assert M.seg_decay([1.0] * 5 + [0.0] * 5) == 1.0


def test_stats():
    v = [0.2, 0.6, 0.5, 0.9, np.nan]
    assert M.seg_mean(v) == pytest.approx(0.55)
    assert M.seg_recall(v) == pytest.approx(2 / 5)  # > 0.5 strictly; NaN counts below
    assert math.isnan(M.seg_mean([])) and math.isnan(M.seg_decay([]))


def test_summarize_masks_skips_frame_0():
    gt = np.stack([square(), square(), square(x=12)])
    pred = np.stack([np.zeros((40, 40), bool), square(), square()])
    s = M.summarize_masks(pred, gt, per_frame=True)
    assert s["mask_frames"] == 2
    assert math.isnan(s["j"][0]) and s["j"][1] == 1.0
    assert s["j_mean"] == pytest.approx((1 + 10 / 14) / 2)
    assert s["j_recall"] == 1.0
    assert set(M.SEG_KEYS) <= set(s)
    with pytest.raises(ValueError, match="frame 1"):
        M.summarize_masks(np.zeros((3, 40, 41)), gt)
    with pytest.raises(ValueError, match="2 predicted masks for 3"):
        M.summarize_masks(pred[:2], gt)


# ----------------------------------------------------------------------------- boxes as masks
@settings(max_examples=150, deadline=None)
@given(st.floats(-5, 25), st.floats(-5, 25), st.floats(0, 30), st.floats(0, 30))
def test_box_mask_equals_the_reference(x, y, w, h):
    assert np.array_equal(M.box_mask((x, y, w, h), (17, 23)), ref.ref_box_mask((x, y, w, h), 17, 23))


@settings(max_examples=100, deadline=None)
@given(blobs())
def test_gt_box_mask_box_round_trip(m):
    b = M.mask_box(m)
    if not m.any():
        assert np.all(np.isnan(b)) and not M.box_mask(b, m.shape).any()
        return
    filled = M.box_mask(b, m.shape)
    assert np.array_equal(M.mask_box(filled), b)
    assert filled[m].all()  # the box covers the mask
    assert np.array_equal(filled, ref.ref_box_mask(b, *m.shape))


def test_box_mask_of_integer_box_is_its_pixels():
    m = M.box_mask((3, 2, 4, 5), (10, 10))
    assert m.sum() == 20 and m[2:7, 3:7].all()
    assert not M.box_mask((np.nan, 0, 4, 4), (10, 10)).any()
    assert not M.box_mask((0, 0, 0, 4), (10, 10)).any()
    assert M.box_mask((-3, -3, 5, 5), (10, 10)).sum() == 4  # cut to the frame


def test_box_as_mask_j_is_pixel_iou():
    gt = square(y=5, x=5, s=10)
    j = M.jaccard(M.box_mask((8, 5, 10, 10), gt.shape), gt)
    assert j == pytest.approx(7 * 10 / (13 * 10))


# ----------------------------------------------------------------------------- real DAVIS masks
@pytest.mark.slow
def test_real_davis_masks_match_the_reference(shared_clips):
    from jwnn.clips import load_clip

    done = 0
    for name, frames in (("davis_blackswan", (10,)), ("davis_dog", (30,))):
        path = shared_clips / name
        if not path.is_dir():
            continue
        clip = load_clip(path)
        for i in frames:
            gt = clip.mask(i)
            for (dy, dx) in ((3, 3), (0, 12)):
                shifted = shift(gt, dy, dx)
                j = M.jaccard(shifted, gt)
                assert j == pytest.approx(ref.ref_jaccard(shifted, gt), abs=1e-12) and 0 < j < 1
                got = M.boundary_prf(shifted, gt)
                assert got == pytest.approx(ref.ref_f_measure(shifted, gt), abs=1e-12)
                # a (3, 3) shift (4.2 px) is inside the 8 px tolerance everywhere; 12 px is not
                assert got[0] == 1.0 if dx == 3 else 0 < got[0] < 1
            assert M.jaccard(gt, gt) == 1.0 and M.f_measure(gt, gt) == 1.0
            done += 1
    if not done:
        pytest.skip("no DAVIS clips in ../shared/clips")


# ----------------------------------------------------------------------------- cell masks
@st.composite
def retina_mental(draw):
    h, w = draw(st.sampled_from([(1, 1), (1, 6), (2, 2), (5, 4), (9, 11)]))  # few shapes: few compilations
    r = draw(arrays(np.float32, (h, w), elements=st.sampled_from([0.0, 1.0, 2.0])))
    mi = draw(arrays(np.float32, (h, w), elements=st.floats(0, 1, width=32, allow_subnormal=False)))  # XLA:CPU flushes subnormals
    return r, mi


_jit_cell_mask = jax.jit(MK.cell_mask, static_argnames="clean")


@settings(max_examples=100, deadline=None)
@given(retina_mental(), st.sampled_from([0.0, 0.25, 0.5, 0.9]), st.sampled_from(MK.CLEANS))
def test_cell_mask_equals_the_reference(rm, thr, clean):
    r, mi = rm
    got = np.asarray(_jit_cell_mask(r, mi, thr, clean))
    assert np.array_equal(got, ref.ref_cell_mask(r, mi, thr, clean))


def test_cell_mask_is_jittable_and_vmaps():
    rng = np.random.default_rng(0)
    r = (rng.random((3, 9, 7)) > 0.4).astype(np.float32)
    mi = rng.random((3, 9, 7)).astype(np.float32)
    got = np.stack([np.asarray(_jit_cell_mask(r[k], mi[k], 0.3)) for k in range(3)])
    assert np.array_equal(got, MK.cell_masks(r, mi, 0.3))
    assert np.array_equal(got[1], ref.ref_cell_mask(r[1], mi[1], 0.3, "majority"))
    with pytest.raises(ValueError, match="clean"):
        MK.cell_mask(r[0], mi[0], 0.3, "erode")
    with pytest.raises(ValueError, match="same"):
        MK.cell_mask(r[0], mi[0, :4], 0.3)


@st.composite
def upsample_cases(draw):
    h, w = draw(st.integers(1, 6)), draw(st.integers(1, 6))
    cells = draw(arrays(bool, (h, w), elements=st.booleans()))
    box = (draw(st.floats(-4, 20)), draw(st.floats(-4, 14)), draw(st.floats(0.5, 24)), draw(st.floats(0.5, 18)))
    return cells, box


@settings(max_examples=150, deadline=None)
@given(upsample_cases(), st.sampled_from(MK.MODES))
def test_upsample_equals_the_reference(case, mode):
    cells, box = case
    got = MK.upsample(cells, box, (15, 21), mode)
    assert np.array_equal(got, ref.ref_upsample(cells, box, 15, 21, mode))


@settings(max_examples=50, deadline=None)
@given(st.integers(1, 8), st.integers(1, 8), st.floats(-3, 10), st.floats(-3, 10), st.floats(1, 20), st.floats(1, 20))
def test_full_cell_mask_upsamples_to_the_box(h, w, x, y, bw, bh):
    for mode in MK.MODES:
        got = MK.upsample(np.ones((h, w), bool), (x, y, bw, bh), (16, 18), mode)
        assert np.array_equal(got, M.box_mask((x, y, bw, bh), (16, 18)))


def test_cell_masks_source_and_first_frame():
    cells = np.zeros((3, 4, 4), bool)
    cells[1:, 1:3, 1:3] = True
    boxes = np.array([[0, 0, 8, 8], [2, 2, 8, 8], [np.nan] * 4], float)
    first = np.ones((12, 12), bool)
    src = MK.CellMasks(cells, boxes, (12, 12), first=first)
    assert len(src) == 3 and src[0].all()
    assert src[1].sum() == 16 and src[1][4:8, 4:8].all()
    assert not src[2].any()  # a lost box: no mask
    with pytest.raises(ValueError, match="match"):
        MK.CellMasks(cells, boxes[:2], (12, 12))


def test_davis_boxes_are_the_tight_boxes_of_their_masks(shared_clips):
    """The DAVIS clips' boxes were derived from the masks (tight box of mask > 127, 0-based,
    w = xmax - xmin + 1): mask -> box gives them back and box -> mask -> box is exact."""
    from jwnn.clips import list_clips, load_clip

    paths = [p for p in list_clips(shared_clips) if (p / "masks").is_dir()]
    if not paths:
        pytest.skip("no DAVIS clips in ../shared/clips")
    for path in paths:
        clip = load_clip(path)
        for i in (0, len(clip) // 2, len(clip) - 1):
            b = M.mask_box(clip.mask(i))
            np.testing.assert_array_equal(b, clip.boxes[i], err_msg=f"{clip.name} frame {i}")
            np.testing.assert_array_equal(M.mask_box(M.box_mask(b, clip.frame_shape)), b)
