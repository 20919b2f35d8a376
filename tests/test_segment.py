"""The pixel-colour segmenter (jwnn.track.segment) against numpy references, and in the tracker."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from jwnn import metrics as M
from jwnn.clips import make_dough_clip
from jwnn.track import TrackerConfig, mask as MK, segment as SG, track
from jwnn.track.sampling import sample_pixels, sample_reads
import reference as ref

K = SG.n_bins()
K_HSV = SG.DEFAULT.bins[0] * SG.DEFAULT.bins[1] * SG.DEFAULT.bins[2]
_grid = jax.jit(SG.grid_sample, static_argnums=(4, 5))


@st.composite
def grid_cases(draw):
    H, W = draw(st.sampled_from([(7, 9), (12, 5)]))
    frame = draw(arrays(np.uint8, (H, W, 3)))
    pos = (draw(st.floats(-6, H)), draw(st.floats(-6, W)))
    size = (draw(st.floats(0.5, 2 * H)), draw(st.floats(0.5, 2 * W)))
    hw = (draw(st.integers(1, H)), draw(st.integers(1, W)))  # a padded frame: the real part is smaller
    return frame, pos, size, hw


@settings(max_examples=60, deadline=None)
@given(grid_cases(), st.sampled_from([1, 4, 6]), st.sampled_from([1, 2]))
def test_grid_sample_equals_the_reference(case, cells, samples):
    frame, pos, size, hw = case
    got, inside = _grid(jnp.asarray(frame), jnp.asarray(pos, jnp.float32), jnp.asarray(size, jnp.float32),
                        jnp.asarray(hw, jnp.float32), cells, samples)
    want, want_in = ref.ref_grid_sample(frame, np.float32(pos), np.float32(size), hw, cells, samples)
    np.testing.assert_allclose(np.asarray(got), want, atol=1e-4)
    assert np.array_equal(np.asarray(inside), want_in)


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(grid_cases(), st.sampled_from([1, 2]), st.integers(0, 2**31 - 1))
def test_reading_some_cells_reads_the_full_grids_pixels(case, samples, seed):
    """``sample_pixels`` with ``rows`` / ``cols`` gives exactly those cells of the full read (the
    segmenter's ring reads only the cells outside the box this way)."""
    frame, pos, size, hw = case
    rng = np.random.default_rng(seed)
    cells = 6
    rows, cols = (np.sort(rng.choice(cells, int(rng.integers(1, cells + 1)), replace=False)) for _ in range(2))
    args = (jnp.asarray(frame), jnp.asarray(pos, jnp.float32), jnp.asarray(size, jnp.float32) / cells,
            jnp.asarray(hw, jnp.float32), (cells, cells), 0, samples)
    arrays, static = args[:4], args[4:]  # compiled as one program each (as the segmenter runs them), not op by op
    full, inside = (np.asarray(a) for a in jax.jit(lambda *a: sample_pixels(*a, *static))(*arrays))
    part, part_in = (np.asarray(a) for a in jax.jit(lambda *a: sample_pixels(*a, *static, rows, cols))(*arrays))
    ys = (rows[:, None] * samples + np.arange(samples)).reshape(-1)
    xs = (cols[:, None] * samples + np.arange(samples)).reshape(-1)
    assert np.array_equal(part, full[ys][:, xs]) and np.array_equal(part_in, inside[rows][:, cols])
    reads, reads_in = jax.jit(lambda *a: sample_reads(*a, *static, rows, cols))(*arrays)  # one array a sub-cell read: the strided pixels
    assert len(reads) == samples**2 and np.array_equal(np.asarray(reads_in), part_in)
    for k, r in enumerate(reads):
        assert np.array_equal(np.asarray(r), part[k // samples::samples, k % samples::samples])


@settings(max_examples=40, deadline=None)
@given(arrays(np.uint8, (40, 3)))
def test_colour_bins_equal_colorsys_and_the_rgb_cube(rgb):
    got = np.asarray(SG.colour_bins(jnp.asarray(rgb, jnp.float32)))
    assert got.shape == (len(rgb), 2)
    q = SG.DEFAULT.rgb_levels
    step = 256 // 2**SG.DEFAULT.lut_bits
    for c, (g_hsv, g_rgb) in zip(rgb, got):
        want, edge = ref.ref_hsv_bin(c // step * step + step / 2, SG.DEFAULT.bins)  # the quantised colour's centre
        if edge > 1e-4:  # on a bin edge float32 and float64 may round apart
            assert g_hsv == want, (c, g_hsv, want)
        r, g, b = (int(v) * q // 256 for v in c)
        assert g_rgb == K_HSV + (r * q + g) * q + b


@settings(max_examples=40, deadline=None)
@given(arrays(np.uint8, (40, 4, 3)), st.sampled_from([1, 4]))
def test_integer_colours_give_the_float_means_bins(pix, reads):
    """The integer path (the sums of ``reads`` uint8 reads, shifted) equals the bins of the float mean."""
    sums = pix[:, :reads].astype(np.int32).sum(1)
    want = np.asarray(SG.colour_bins(jnp.asarray(sums / reads, jnp.float32)))
    got = SG.colour_bins(jnp.asarray(sums if reads > 1 else pix[:, 0]), reads)
    assert np.array_equal(np.asarray(got), want)


def test_integer_colours_need_powers_of_two():
    with pytest.raises(ValueError, match="power-of-two"):
        SG.colour_bins(jnp.zeros((2, 3), jnp.int32), 3)


_open_close = jax.jit(MK.open_close)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from([(3, 31), (5, 32), (4, 33), (7, 64), (6, 70), (128, 128)]), st.integers(0, 2**31 - 1),
       st.floats(0.05, 0.95))
def test_open_close_packs_words_like_the_reference(shape, seed, p):
    """The packed 3x3 opening and closing across word edges (a mask wider than 32 cells)."""
    m = np.random.default_rng(seed).random(shape) < p
    assert np.array_equal(np.asarray(_open_close(jnp.asarray(m))), ref.ref_open_close(m))


@settings(max_examples=40, deadline=None)
@given(arrays(np.int32, (5, 6, 2), elements=st.integers(0, K - 1)), arrays(bool, (5, 6)))
def test_densities_equal_the_reference(idx, weight):
    got = np.asarray(SG.densities(jnp.asarray(idx), jnp.asarray(weight), K))
    np.testing.assert_allclose(got, ref.ref_density(idx, weight, K), atol=1e-6)


@settings(max_examples=20, deadline=None)
@given(arrays(np.int32, (4, 5, 2), elements=st.integers(0, K - 1)), arrays(bool, (4, 5)),
       arrays(np.int32, (3, 3, 2), elements=st.integers(0, K - 1)), arrays(bool, (3, 3)))
def test_densities_of_counts_each_part_as_densities(i1, w1, i2, w2):
    got = np.asarray(SG.densities_of([(jnp.asarray(i1), jnp.asarray(w1)), (jnp.asarray(i2), jnp.asarray(w2))], K))
    assert got.shape == (2, K)
    np.testing.assert_allclose(got[0], ref.ref_density(i1, w1, K), atol=1e-6)
    np.testing.assert_allclose(got[1], ref.ref_density(i2, w2, K), atol=1e-6)
    # a part given as blocks counts them into one row: the blocks joined
    blocks = SG.densities_of([[(jnp.asarray(i1), jnp.asarray(w1)), (jnp.asarray(i2), jnp.asarray(w2))]], K)
    joined = ref.ref_density(np.concatenate([i1.reshape(-1, 2), i2.reshape(-1, 2)]),
                             np.concatenate([w1.ravel(), w2.ravel()]), K)
    np.testing.assert_allclose(np.asarray(blocks)[0], joined, atol=1e-6)


def _model(rng, k=K, sparse=0.7):
    a = rng.random(k) * (rng.random(k) > sparse)
    b = rng.random(k) * (rng.random(k) > sparse)
    return SG.SegModel(jnp.asarray(a / a.sum(), jnp.float32), jnp.asarray(b / b.sum(), jnp.float32))


@pytest.mark.slow
@settings(max_examples=12, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([0.3, 0.6]), st.booleans(), st.booleans())
def test_segment_and_update_equal_the_reference(seed, threshold, learn, as_float):
    """uint8 frames (keys from integer sums) and float frames (from float means) alike."""
    rng = np.random.default_rng(seed)
    cells = 8
    frame = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    frame[8:20, 10:26] = rng.integers(0, 256, 3)  # a flat-coloured object
    model = _model(rng)
    pos, size, hw = jnp.array([6.0, 8.0]), jnp.array([16.0, 20.0]), jnp.array([30.0, 40.0])
    given_frame = jnp.asarray(frame, jnp.float32 if as_float else jnp.uint8)
    mask, idx, inside = SG.segment(model, given_frame, pos, size, hw, cells, threshold)
    region, want_in = ref.ref_grid_sample(frame, np.asarray(pos), np.asarray(size), (30, 40), cells, SG.DEFAULT.samples)
    want_idx = np.asarray(SG.colour_bins(jnp.asarray(region, jnp.float32)))  # bins: test_colour_bins_equal_colorsys
    assert np.array_equal(np.asarray(idx), want_idx) and np.array_equal(np.asarray(inside), want_in)
    want = ref.ref_segment(np.asarray(model.obj, np.float64), np.asarray(model.rest, np.float64), want_idx, want_in,
                           threshold)
    assert np.array_equal(np.asarray(mask), want)

    new = SG.update(model, given_frame, pos, size, hw, cells, mask, idx, inside, jnp.asarray(learn))
    grown = np.asarray(size) * SG.DEFAULT.ring
    rc = min(cells, SG.DEFAULT.ring_cells)
    ring, ring_in = ref.ref_grid_sample(frame, np.asarray(pos) - (grown - np.asarray(size)) / 2, grown, (30, 40),
                                        rc, SG.DEFAULT.ring_samples)
    u = (np.arange(rc) + 0.5) / rc * SG.DEFAULT.ring - (SG.DEFAULT.ring - 1) / 2
    out = (u < 0) | (u >= 1)
    ring_on = ring_in & (out[:, None] | out[None, :])
    ring_idx = np.asarray(SG.colour_bins(jnp.asarray(ring, jnp.float32)))
    obj_w = want if want.sum() >= SG.DEFAULT.min_share * cells * cells else want_in
    rate = SG.DEFAULT.rate if learn else 0.0
    st = SG.DEFAULT.update_stride
    want_obj = (1 - rate) * np.asarray(model.obj) + rate * ref.ref_density(want_idx[::st, ::st], obj_w[::st, ::st], K)
    want_rest = (1 - rate) * np.asarray(model.rest) + rate * ref.ref_density(ring_idx, ring_on, K)
    np.testing.assert_allclose(np.asarray(new.obj), want_obj, atol=1e-6)
    np.testing.assert_allclose(np.asarray(new.rest), want_rest, atol=1e-6)


@pytest.mark.slow
def test_init_is_the_box_against_its_ring():
    frame = np.zeros((40, 40, 3), np.uint8)
    frame[...] = (0, 0, 255)  # blue surroundings
    frame[10:30, 10:30] = (255, 0, 0)  # a red box
    model = SG.init(jnp.asarray(frame), jnp.array([10.0, 10.0]), jnp.array([20.0, 20.0]), jnp.array([40.0, 40.0]), 8)
    red, blue = (np.asarray(SG.colour_bins(jnp.asarray(c, jnp.float32))) for c in ((255, 0, 0), (0, 0, 255)))
    assert np.asarray(model.obj)[red] == pytest.approx([0.5, 0.5])  # each of the two histograms sums to 1/2
    assert np.asarray(model.rest)[blue] == pytest.approx([0.5, 0.5])
    mask, _, _ = SG.segment(model, jnp.asarray(frame), jnp.array([10.0, 10.0]), jnp.array([20.0, 20.0]),
                            jnp.array([40.0, 40.0]), 8, 0.6)
    assert np.asarray(mask).all()


@pytest.mark.slow
def test_an_empty_mask_learns_the_box_and_nothing_seen_keeps_the_model():
    rng = np.random.default_rng(3)
    model = _model(rng)
    frame = jnp.asarray(rng.integers(0, 256, (20, 20, 3), dtype=np.uint8))
    pos, size, hw = jnp.array([2.0, 2.0]), jnp.array([10.0, 10.0]), jnp.array([20.0, 20.0])
    empty = jnp.zeros((8, 8), bool)
    _, idx, inside = SG.segment(model, frame, pos, size, hw, 8, 0.6)
    new = SG.update(model, frame, pos, size, hw, 8, empty, idx, inside, jnp.asarray(True))
    st = SG.DEFAULT.update_stride
    want = (1 - SG.DEFAULT.rate) * np.asarray(model.obj) + SG.DEFAULT.rate * ref.ref_density(np.asarray(idx)[::st, ::st],
                                                                               np.asarray(inside)[::st, ::st], K)
    np.testing.assert_allclose(np.asarray(new.obj), want, atol=1e-6)
    off = jnp.array([100.0, 100.0])  # a box wholly off the (real) frame: no cell inside, nothing learned
    _, idx, inside = SG.segment(model, frame, off, size, hw, 8, 0.6)
    new = SG.update(model, frame, off, size, hw, 8, empty, idx, inside, jnp.asarray(True))
    np.testing.assert_array_equal(np.asarray(new.obj), np.asarray(model.obj))
    np.testing.assert_array_equal(np.asarray(new.rest), np.asarray(model.rest))


@pytest.fixture(scope="module")
def dough():
    return make_dough_clip(n_frames=60)


@pytest.mark.slow
def test_the_default_segments_the_dough(dough):
    res = track(dough, progress=False, outputs=("mask",))
    cells = TrackerConfig().mask_cells
    assert res.outputs.mask.shape == (len(dough), cells, cells)
    masks = MK.for_clip(res.outputs.mask, res.outputs.box, dough)
    j = np.array([M.jaccard(masks[i], dough.mask(i)) for i in range(1, len(dough))])
    box_j = np.array([M.jaccard(M.box_mask(res.boxes[i], dough.frame_shape), dough.mask(i))
                      for i in range(1, len(dough))])
    assert j.mean() > 0.85 and j.mean() > box_j.mean() + 0.05  # finer than the box itself


@pytest.mark.slow
def test_mask_cells_zero_and_the_paper_give_retina_cell_masks(dough):
    short = dough.subclip(0, 4)
    cells = track(short, TrackerConfig(mask_cells=0), progress=False, outputs=("mask",))
    assert cells.outputs.mask.shape[1:] == tuple(cells.retina)
    paper = track(short, TrackerConfig.paper(), progress=False, outputs=("mask",))
    assert paper.outputs.mask.shape[1:] == tuple(paper.retina)


@pytest.mark.slow
def test_a_rectangular_grid_segments_like_the_reference():
    """A wide box's grid (rows != columns) through segment and grid_sample."""
    rng = np.random.default_rng(3)
    frame = rng.integers(0, 256, (30, 40, 3), dtype=np.uint8)
    pos, size, hw = jnp.array([6.0, 8.0]), jnp.array([10.0, 24.0]), jnp.array([30.0, 40.0])
    model = _model(rng)
    mask, idx, inside = SG.segment(model, jnp.asarray(frame), pos, size, hw, (5, 12), 0.6)
    region, want_in = ref.ref_grid_sample(frame, np.asarray(pos), np.asarray(size), (30, 40), (5, 12), SG.DEFAULT.samples)
    want_idx = np.asarray(SG.colour_bins(jnp.asarray(region, jnp.float32)))
    assert mask.shape == (5, 12) and SG.grid_of((5, 12)) == (5, 12) and SG.grid_of(6) == (6, 6)
    assert np.array_equal(np.asarray(idx), want_idx)
    want = ref.ref_segment(np.asarray(model.obj, np.float64), np.asarray(model.rest, np.float64), want_idx, want_in, 0.6)
    assert np.array_equal(np.asarray(mask), want)


@pytest.mark.parametrize("bad", [-1, 513, 2.5, True])
def test_mask_cells_errors(bad):
    with pytest.raises(ValueError, match="mask_cells"):
        TrackerConfig(mask_cells=bad)
    with pytest.raises(ValueError, match="mask_posterior"):
        TrackerConfig(mask_posterior=1.5)


def test_the_hsv_bin_of_every_colour_key_is_that_of_its_colour_centre():
    """bins_of_key's HSV table (made by one compiled call) against hsv_bins op by op, every key."""
    from jwnn.encode.gregor import hsv_bins, rgb_to_hsv

    q = 2**SG.DEFAULT.lut_bits
    c = (np.arange(q, dtype=np.float32) + 0.5) * (256.0 / q)
    rgb = np.stack(np.meshgrid(c, c, c, indexing="ij"), -1).reshape(-1, 3)
    with jax.disable_jit():
        want = np.asarray(hsv_bins(rgb_to_hsv(jnp.asarray(rgb)), tuple(SG.DEFAULT.bins)))
    got = np.asarray(SG.bins_of_key(jnp.arange(q**3, dtype=jnp.int32)))[:, 0]
    assert np.array_equal(got, want)
