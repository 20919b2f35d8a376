"""The default tracker's kernels against plain numpy references (hypothesis): the address map and
table lookups of the two-class score, the two memories, the multi filter's codes, the probes'
resampling of a scaled box, and the tile lattice of the scan."""
from fractions import Fraction

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from jwnn import ram
from jwnn.encode import make_filter
from jwnn.encode.base import Geometry
from jwnn.encode.gregor import hsv_bins, rgb_to_hsv
from jwnn.encode.multi import census_bits, colour_model, gradient_bits, likelihood_bits, opponent
from jwnn.mapping import make_mapping, make_window
from jwnn.track import TrackerConfig, memory
from jwnn.track.parts import Search
from jwnn.track.tracker import colour_extent, probes_for, sample_region
from reference import (ref_colour_extent, ref_address_map, ref_census, ref_fixed_table_map, ref_frequencies,
                       ref_gradient, ref_score_table, ref_table_map)

SETTINGS = dict(max_examples=5, deadline=None)  # every new shape compiles: few examples, shapes from a few buckets (plus the pinned @examples)


@pytest.mark.slow
@settings(**SETTINGS)
@given(h=st.sampled_from([2, 4, 6]), w=st.sampled_from([3, 5]), b=st.sampled_from([1, 3]),
       n=st.sampled_from([1, 6, 8, 10]), radius=st.sampled_from([0, 2, 8, 15]), stride=st.sampled_from([1, 3]),
       seed=st.integers(0, 10_000))
@example(h=4, w=5, b=3, n=8, radius=15, stride=1, seed=3)  # bytes full, 31 positions: 8 words of 4
@example(h=4, w=5, b=3, n=6, radius=8, stride=1, seed=4)  # the default tracker's n and R
@example(h=4, w=5, b=3, n=10, radius=2, stride=2, seed=5)  # n > 8: int32 addresses, bit by bit
def test_address_map_matches_numpy(h, w, b, n, radius, stride, seed):
    shape = (h, w, b) if b > 1 else (h, w)
    n = min(n, h * w * b)
    mapping = make_mapping(shape, n, seed)
    window = make_window(mapping, radius, stride)
    rng = np.random.default_rng(seed)
    region = rng.integers(0, 2, size=window.region_shape).astype(np.uint8)
    addr = np.asarray(jax.jit(lambda r: ram.address_map(r, window, mapping.weights))(jnp.asarray(region)))  # one program
    cells = [[c if c < mapping.size else -1 for c in row] for row in mapping.cells.tolist()]
    assert np.array_equal(addr, ref_address_map(region, cells, shape, radius, stride))
    # and it is the plain gather over the index tensor, reshaped
    plain = jax.jit(ram.window_addresses)(jnp.asarray(region), jnp.asarray(window.index), jnp.asarray(mapping.weights))
    side = 2 * radius + 1
    assert np.array_equal(addr, np.asarray(plain).T.reshape(-1, side, side))
    if n > 8:  # the byte addresses hold n <= 8 bits
        with pytest.raises(ValueError, match="n <= 8"):
            ram.address_map(jnp.asarray(region), window, mapping.weights, method="bytes")
    else:  # four to a word (the default for n <= 8) and bit by bit agree
        bits = jax.jit(lambda r: ram.address_map(r, window, mapping.weights, method="bits"))(jnp.asarray(region))
        assert addr.dtype == np.uint8 and np.array_equal(addr, np.asarray(bits))


@pytest.mark.slow
@settings(**SETTINGS)
@given(num=st.sampled_from([1, 5, 12]), n=st.sampled_from([1, 3, 6]), side=st.sampled_from([1, 5]),
       seed=st.integers(0, 10_000))
def test_table_map_matches_numpy(num, n, side, seed):
    rng = np.random.default_rng(seed)
    table = rng.normal(size=(num, 2**n)).astype(np.float32)
    addr = rng.integers(0, 2**n, size=(num, side, side)).astype(np.int32)
    got = np.asarray(ram.table_map(jnp.asarray(table), jnp.asarray(addr)))
    assert np.allclose(got, ref_table_map(table, addr), atol=1e-4)
    # a 0/1 table of counters > b is the plain response count
    counters = rng.integers(0, 4, size=(num, 2**n)).astype(np.uint8)
    hits = np.asarray(ram.table_map(jnp.asarray(counters > 1).astype(jnp.int32), jnp.asarray(addr)))
    assert np.array_equal(hits, ref_table_map((counters > 1).astype(int), addr))


@pytest.mark.slow
@settings(**SETTINGS)
@given(k=st.sampled_from([1, 4, 9]), num=st.sampled_from([1, 10]), n=st.sampled_from([1, 5]), rate=st.floats(0.01, 1.0),
       vote=st.sampled_from(["ratio", "hit"]), seed=st.integers(0, 10_000))
def test_two_class_memory_matches_numpy(k, num, n, rate, vote, seed):
    rng = np.random.default_rng(seed)
    locs = 2**n
    obj0 = rng.integers(0, locs, size=(1, num))
    sur0 = rng.integers(0, locs, size=(k, num))
    mem = memory.init(jnp.asarray(obj0), jnp.asarray(sur0), locs)
    assert np.allclose(mem.obj, ref_frequencies(obj0, locs)) and np.allclose(mem.sur, ref_frequencies(sur0, locs))
    assert np.allclose(np.asarray(mem.sur).sum(1), 1.0, atol=1e-5)  # each RAM's row is a distribution
    obj1, sur1 = rng.integers(0, locs, size=(1, num)), rng.integers(0, locs, size=(k, num))
    new = memory.update(mem, jnp.asarray(obj1), jnp.asarray(sur1), rate, rate / 2)
    ref_obj = (1 - rate) * ref_frequencies(obj0, locs) + rate * ref_frequencies(obj1, locs)
    ref_sur = (1 - rate / 2) * ref_frequencies(sur0, locs) + rate / 2 * ref_frequencies(sur1, locs)
    assert np.allclose(new.obj, ref_obj, atol=1e-6) and np.allclose(new.sur, ref_sur, atol=1e-6)
    table = memory.score_table(new, vote, eps=0.01, clip=3.0)  # (the same float32 inputs: no ties at the floor)
    assert np.allclose(table, ref_score_table(np.asarray(new.obj), np.asarray(new.sur), vote, 0.01, 3.0), atol=1e-5)


@pytest.mark.slow
@settings(**SETTINGS)
@given(num=st.sampled_from([1, 12]), n=st.sampled_from([1, 4]), side=st.sampled_from([1, 4]), clip=st.floats(0.5, 6.0),
       lanes=st.sampled_from([1, 2, 5]), seed=st.integers(0, 10_000))
def test_fixed_point_score_map_matches_numpy_in_every_batch(num, n, side, clip, lanes, seed):
    """The two-class scores in fixed point: the map is numpy's integer sum, bit for bit, alone and
    under vmap of any width (a float32 sum was reduced in an order that changed with the batch)."""
    rng = np.random.default_rng(seed)
    table = rng.uniform(-clip, clip, size=(lanes, num, 2**n)).astype(np.float32)
    addr = rng.integers(0, 2**n, size=(lanes, num, side, side))
    scale = memory.score_scale(num, clip)
    assert scale == 2.0**memory.SCORE_FRACTION_BITS  # these sizes never come near int32's bound
    fixed = memory.fixed_scores(table, scale)
    assert fixed.dtype == jnp.int32
    assert np.array_equal(fixed, np.round(table * np.float32(scale)).astype(np.int32))
    ref = np.stack([ref_fixed_table_map(table[b], addr[b], scale) for b in range(lanes)])
    assert np.array_equal(ram.table_map(fixed[0], jnp.asarray(addr[0])), ref[0])
    batched = jax.jit(jax.vmap(ram.table_map))(fixed, jnp.asarray(addr))
    assert np.array_equal(batched, ref)


@settings(**SETTINGS)
@given(obj=st.floats(0.0, 1.0), sur=st.floats(0.0, 1.0), eps=st.floats(1e-6, 1.0), clip=st.floats(0.1, 100.0),
       vote=st.sampled_from(["ratio", "hit"]))
def test_score_bound_bounds_every_score(obj, sur, eps, clip, vote):
    mem = memory.Counters(jnp.full((1, 2), obj, jnp.float32), jnp.full((1, 2), sur, jnp.float32))
    score = float(memory.score_table(mem, vote, eps=eps, clip=clip)[0, 0])
    assert abs(score) <= memory.score_bound(vote, eps, clip) * (1 + 1e-6)


@settings(**SETTINGS)
@given(num=st.integers(1, 10**7), clip=st.floats(0.0, 100.0))
def test_score_scale_keeps_the_fixed_point_sum_inside_int32(num, clip):
    scale = memory.score_scale(num, clip)
    bits = np.log2(scale)
    assert bits == int(bits) and 0 <= bits <= memory.SCORE_FRACTION_BITS
    assert num * max(clip, 1.0) * scale < 2**31 or bits == 0
    if bits < memory.SCORE_FRACTION_BITS:  # the largest scale that fits
        assert num * max(clip, 1.0) * scale * 2 >= 2**31


def test_score_table_rejects_unknown_vote():
    mem = memory.init(jnp.zeros((1, 3), jnp.int32), jnp.zeros((2, 3), jnp.int32), 4)
    with pytest.raises(ValueError, match="vote"):
        memory.score_table(mem, "maybe")


def _region(seed, hr, wr):
    # continuous values: no grey level sits exactly on a threshold or an orientation bin edge
    return np.random.default_rng(seed).uniform(0, 255, size=(hr, wr, 3)).astype(np.float32)


@pytest.mark.slow
@settings(**SETTINGS)
@given(hr=st.sampled_from([1, 4, 7]), wr=st.sampled_from([1, 6]), planes=st.sampled_from([1, 4, 8]), thr=st.floats(0, 40),
       seed=st.integers(0, 10_000))
def test_census_bits_match_numpy(hr, wr, planes, thr, seed):
    region = _region(seed, hr, wr)
    got = np.asarray(census_bits(jnp.asarray(region), planes, thr))
    assert np.array_equal(got, ref_census(region.astype(np.float64), planes, thr))


@pytest.mark.slow
@settings(**SETTINGS)
@given(hr=st.sampled_from([1, 4, 7]), wr=st.sampled_from([1, 6]), k=st.sampled_from([2, 5, 8]), thr=st.floats(0, 40),
       seed=st.integers(0, 10_000))
def test_gradient_bits_match_numpy(hr, wr, k, thr, seed):
    region = _region(seed, hr, wr)
    got = np.asarray(jax.jit(lambda r: gradient_bits(r, k, thr))(jnp.asarray(region)))  # one program, not op by op
    assert np.array_equal(got, ref_gradient(region.astype(np.float64), k, thr))
    assert (got.sum(-1) <= 1).all()  # one-hot or empty


@pytest.mark.slow
@settings(**SETTINGS)
@given(h=st.sampled_from([2, 4, 6]), w=st.sampled_from([3, 4]), m=st.sampled_from([0, 1, 3]), levels=st.sampled_from([1, 4, 5]),
       alpha=st.floats(0.2, 1.0), seed=st.integers(0, 10_000))
@example(h=4, w=4, m=0, levels=4, alpha=0.5, seed=0)  # a posterior of exactly 3/5 at the threshold 3/5
def test_likelihood_bits_match_numpy(h, w, m, levels, alpha, seed):
    geom = Geometry((h, w), m)
    region = _region(seed, h + 2 * m, w + 2 * m)
    bins = (8, 2, 2)
    # jitted as the tracker runs it: one compilation an example instead of one for each operation
    model, idx = jax.jit(lambda r: colour_model(r, geom, alpha, bins))(jnp.asarray(region))
    got = np.asarray(jax.jit(likelihood_bits, static_argnums=2)(model, idx, levels))
    # numpy: focus box of the Gregor filter, histograms as densities, posterior, thermometer
    fh, fw = min(h, max(1, round(alpha * h))), min(w, max(1, round(alpha * w)))
    y0, x0 = m + (h - fh) // 2, m + (w - fw) // 2
    b = np.asarray(hsv_bins(rgb_to_hsv(jnp.asarray(region)), bins))
    focus = np.zeros(32)
    every = np.zeros(32)
    for y in range(b.shape[0]):
        for x in range(b.shape[1]):
            every[b[y, x]] += 1
            if y0 <= y < y0 + fh and x0 <= x < x0 + fw:
                focus[b[y, x]] += 1
    # the posterior in exact fractions: where it equals a threshold exactly (h = w = 4, alpha = 0.5:
    # 3/5 against 3/5), float rounding decides the bit in either implementation (float64 numpy
    # made it 0.6000000000000001), so those ties are not compared; every other cell's posterior is
    # at least 1e-5 from a threshold (the counts are small), far beyond float32's rounding
    pf = [Fraction(int(f), fh * fw) for f in focus]
    pr = [Fraction(int(e - f), max(b.size - fh * fw, 1)) for e, f in zip(every, focus)]
    ties = 0
    for y in range(b.shape[0]):
        for x in range(b.shape[1]):
            k = b[y, x]
            post = pf[k] / (pf[k] + pr[k]) if pf[k] + pr[k] > 0 else Fraction(0)
            for t in range(levels):
                threshold = Fraction(t + 1, levels + 1)
                if post == threshold:
                    ties += 1
                    continue
                assert got[y, x, t] == (post > threshold)
    assert ties < b.size * levels  # something was compared


@pytest.mark.slow
def test_multi_filter_composes_codes_in_order():
    geom = Geometry((4, 5), 2)
    region = jnp.asarray(_region(3, 8, 9))
    filt = make_filter("multi", codes="opponent+census+gradient", levels=4, census=3, orientations=4)
    assert filt.bits_per_cell == 6 + 3 + 4
    bits, _ = filt.apply(filt.init(region, geom), region, geom)
    assert bits.shape == (8, 9, 13) and bits.dtype == jnp.uint8
    from jwnn.encode.graycolour import gray_colour_bits

    assert np.array_equal(bits[..., :6], gray_colour_bits(jnp.clip(opponent(region), 0, 255), 4))
    assert np.array_equal(bits[..., 6:9], census_bits(region, 3, 4.0))
    assert np.array_equal(bits[..., 9:], gradient_bits(region, 4, 8.0))


def test_likelihood_model_is_filter_state_and_moves_at_its_rate():
    geom = Geometry((4, 4), 2)
    a, b = jnp.asarray(_region(1, 8, 8)), jnp.asarray(_region(2, 8, 8))
    filt = make_filter("multi", codes=("likelihood",), likelihood_rate=0.25)
    s0 = filt.init(a, geom)
    bits, s1 = filt.apply(s0, b, geom)
    now, idx = colour_model(b, geom, 0.5, (16, 4, 4))
    assert np.array_equal(bits, likelihood_bits(s0, idx, 3))  # read from the model so far
    assert np.allclose(s1.focus, 0.75 * s0.focus + 0.25 * now.focus)


@pytest.mark.parametrize("codes, msg", [("colour+sobel", "unknown code"), ("", "at least one"),
                                         ("census+census", "twice")])
def test_multi_filter_errors(codes, msg):
    with pytest.raises(ValueError, match=msg):
        make_filter("multi", codes=codes)


def ref_sample(frame, pos, cell, hw, shape, margin, s):
    """Loop reference of sample_region: mean of s x s nearest-pixel reads per cell, inside-mask."""
    out = np.zeros(shape + (3,))
    ins = np.zeros(shape, bool)
    H, W = frame.shape[:2]
    for u in range(shape[0]):
        for v in range(shape[1]):
            acc = np.zeros(3)
            for a in range(s):
                for c in range(s):
                    y = int(np.floor(pos[0] + (u - margin + (a + 0.5) / s) * cell[0]))
                    x = int(np.floor(pos[1] + (v - margin + (c + 0.5) / s) * cell[1]))
                    acc += frame[min(max(y, 0), H - 1), min(max(x, 0), W - 1)]
            out[u, v] = acc / (s * s)
            cy, cx = pos[0] + (u - margin + 0.5) * cell[0], pos[1] + (v - margin + 0.5) * cell[1]
            ins[u, v] = 0 <= cy < hw[0] and 0 <= cx < hw[1]
    return out, ins


@pytest.mark.slow
@settings(max_examples=15, deadline=None)
@given(fy=st.floats(0.8, 1.25), fx=st.floats(0.8, 1.25), seed=st.integers(0, 10_000))
def test_probe_resampling_of_a_scaled_box_matches_numpy(fy, fx, seed):
    """A probe of factor (fy, fx) samples the box scaled about its centre on the same retina grid."""
    rng = np.random.default_rng(seed)
    frame = rng.integers(0, 255, size=(50, 60, 3)).astype(np.uint8)
    pos, size, grid, margin = np.array([12.3, 17.8]), np.array([20.0, 26.0]), np.array([5, 6]), 2
    size_p = size * np.array([fy, fx], np.float32)
    pos_p = pos + (size - size_p) / 2  # what the step does for a probe
    cell = (size_p / grid).astype(np.float32)
    shape = (int(grid[0]) + 2 * margin, int(grid[1]) + 2 * margin)
    region, inside = sample_region(jnp.asarray(frame), jnp.asarray(pos_p, jnp.float32), jnp.asarray(cell),
                                   jnp.array([50.0, 60.0]), shape, margin, 2)
    ref, ins = ref_sample(frame, pos_p.astype(np.float32), cell, (50, 60), shape, margin, 2)
    assert np.mean(np.abs(np.asarray(region) - ref) < 1e-3) > 0.97  # float32 floor() at pixel edges
    assert np.array_equal(np.asarray(inside), ins)
    # the probe keeps the box centre
    assert np.allclose(pos_p + size_p / 2, pos + size / 2)


def test_probes_of_a_config():
    cfg = TrackerConfig(scales=(0.95, 1.0, 1.05), aspect=0.1, coarse=3)
    probes = probes_for(cfg)
    assert probes[0].factor == (1.0, 1.0) and probes[0].weight == 1.0  # the plain probe first: it wins ties
    assert [p.factor for p in probes[1:3]] == [(0.95, 0.95), (1.05, 1.05)]
    assert probes[3].factor == pytest.approx((1.1, 1 / 1.1)) and probes[4].factor == pytest.approx((1 / 1.1, 1.1))
    assert probes[-1].stride == 3 and probes[-1].weight == pytest.approx(1 / cfg.coarse_margin)
    assert len(probes_for(TrackerConfig.paper())) == 1


@pytest.mark.parametrize("kwargs, msg", [
    (dict(memory="three"), "memory"), (dict(vote="loud"), "vote"), (dict(scales=()), "scales"),
    (dict(scales=(1.0, 1.0)), "twice"), (dict(scales=(0.1, 1.0)), "scales"), (dict(rate=1.5), "rate"),
    (dict(coarse=1), "coarse"), (dict(aspect=1.0), "aspect"), (dict(recover="yes"), "recover"),
    (dict(scan_tiles=0), "scan_tiles"), (dict(eps=0.0), "eps"),
])
def test_lever_config_errors(kwargs, msg):
    with pytest.raises((ValueError, TypeError), match=msg):
        TrackerConfig(**kwargs)


@pytest.mark.slow
@settings(**SETTINGS)
@given(h=st.sampled_from([2, 4, 6]), w=st.sampled_from([3, 6]), margin=st.sampled_from([1, 3]), extra=st.sampled_from([0, 3]),
       dy=st.integers(-3, 3), dx=st.integers(-3, 3), p=st.floats(0.0, 1.0), seed=st.integers(0, 10_000))
def test_colour_extent_matches_numpy(h, w, margin, extra, dy, dx, p, seed):
    hr, wr = h + 2 * extra, w + 2 * extra  # a search region of R = extra around the window
    on = np.random.default_rng(seed).random((hr, wr)) < p
    start = (int(np.clip(extra + dy, 0, hr - h)), int(np.clip(extra + dx, 0, wr - w)))
    fit = Search()  # the default fit_floor and fit_pad
    extent, contrast = jax.jit(lambda o, s: colour_extent(o, s, (h, w), margin, fit.fit_floor, fit.fit_pad))(
        jnp.asarray(on), jnp.asarray(start))  # one program, as the tracker runs it
    ref_e, ref_c = ref_colour_extent(on, start, (h, w), margin, fit.fit_floor, fit.fit_pad)
    assert np.allclose(np.asarray(extent), ref_e) and np.isclose(float(contrast), ref_c, atol=1e-6)


def test_colour_extent_of_a_blob_larger_than_the_window():
    on = np.zeros((20, 20), bool)
    on[4:16, 6:14] = True  # 12 x 8 cells of object around a 6 x 6 window at (7, 7)
    floor, pad = Search().fit_floor, Search().fit_pad
    extent, contrast = colour_extent(jnp.asarray(on), jnp.asarray((7, 7)), (6, 6), 4, floor, pad)
    assert np.allclose(np.asarray(extent), [12 + pad, 8 + pad]) and float(contrast) > 0.5
    on[:, :] = False
    extent, contrast = colour_extent(jnp.asarray(on), jnp.asarray((7, 7)), (6, 6), 4, floor, pad)
    assert np.allclose(np.asarray(extent), 0) and float(contrast) == 0.0


@pytest.mark.slow
def test_box_fit_is_off_without_the_likelihood_code():
    from helpers import blob_clip
    from jwnn.track import track

    clip = blob_clip(T=6, seed=1)
    colour = dict(filter="graycolour", filter_params=(("levels", 4),), radius=3, max_cells=10)
    on = track(clip, TrackerConfig(box_fit=0.3, **colour), progress=False, keep_images=False)
    off = track(clip, TrackerConfig(box_fit=0.0, **colour), progress=False, keep_images=False)
    assert np.array_equal(on.boxes, off.boxes)


PROMINENCE = TrackerConfig(radius=3, max_cells=10, confidence="prominence")


def ref_prominence(best, floor, reference):
    """numpy: the two-class confidence as prominence (best and floor as fractions of the RAMs, the
    reference as the state holds it): the first step judges against its own best."""
    ref = reference if reference != 0 else best
    span = ref - floor
    return (best - floor) / span if span > 1e-6 else 1.0


@pytest.mark.slow
@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_prominence_confidence_matches_numpy_and_gates_learning(seed):
    """``confidence="prominence"``: each step's confidence is (best - map mean) / (reference - map
    mean), the memory learns where it reaches ``lost_threshold``, the reference moves as before."""
    from helpers import blob_clip
    from jwnn.track import build
    from jwnn.track.plan import make_plan

    clip = blob_clip(T=6, seed=seed)
    retina = PROMINENCE.retina_for(clip.first_box[2:])
    trk, num = build(PROMINENCE, retina), make_plan(PROMINENCE, retina, frozenset()).num
    state = trk.init(clip.frame(0), clip.first_box)
    for t in range(1, len(clip)):
        before = float(state.reference) / num  # the state holds sums over the RAMs, the maps their means
        state, out = trk.step(state, clip.frame(t))
        rmap = np.asarray(out.response_map, np.float64)
        best, floor = float(rmap.max()), float(rmap.mean())
        want = ref_prominence(best, floor, before)
        assert np.isclose(float(out.confidence), want, rtol=1e-4, atol=1e-5), (t, float(out.confidence), want)
        assert bool(out.learned) == (want >= PROMINENCE.recovery.lost_threshold)
        judged = before if before != 0 else best
        moved = 0.9 * judged + 0.1 * best if bool(out.learned) else judged
        assert np.isclose(float(state.reference) / num, moved, rtol=1e-4, atol=1e-6), t


def test_confidence_is_checked_and_kept_out_of_old_dicts():
    assert TrackerConfig(confidence="prominence").memory.confidence == "prominence"
    assert "confidence" not in TrackerConfig().to_dict()  # the default's dict (and settings hash) as before
    assert TrackerConfig.from_dict(TrackerConfig(confidence="prominence").to_dict()).memory.confidence == "prominence"
    with pytest.raises(ValueError, match="confidence"):
        TrackerConfig(confidence="peak")


@pytest.mark.slow
def test_a_coarse_probe_with_the_box_fit_reads_its_own_region():
    """coarse with box_fit (the default's): the coarse probe's region is wider than the others',
    so the colour extent is taken in each probe's own region (it raised a shape error before)."""
    from helpers import blob_clip
    from jwnn.track import track

    clip = blob_clip(T=5, seed=2)
    cfg = TrackerConfig(radius=3, max_cells=10, coarse=3)
    assert cfg.search.box_fit > 0
    res = track(clip, cfg, progress=False, outputs=())
    host = track(clip, cfg, progress=False, outputs=(), path="host")
    assert np.array_equal(res.boxes, host.boxes) and np.isfinite(res.boxes).all()
