"""The DRASiW core (mapping, ram, mental) against DESIGN.md's golden vectors and numpy references."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jwnn import mental, ram
from jwnn.mapping import make_mapping, make_window, region_shape_for, window_index
from reference import (ref_addresses, ref_back_project, ref_bit_table, ref_bleach, ref_centre_of_mass,
                       ref_forget, ref_mapping_cells, ref_memories_counts, ref_mental_image, ref_pack_region,
                       ref_regions_counts, ref_response, ref_response_map, ref_support_image, ref_train)

FAST = settings(max_examples=25, deadline=None)


def cells_as_ref(m):
    return [[c if c < m.size else -1 for c in row] for row in m.cells.tolist()]


# -- golden vectors (DESIGN.md, Definitions) ------------------------------------------------
def test_golden_addresses_msb_and_lsb():
    x = np.array([1, 0, 0, 1, 0, 1, 0, 1, 0])
    assert ram.addresses(x, make_mapping((9,), 3, seed=None)).tolist() == [4, 5, 2]
    assert ram.addresses(x, make_mapping((9,), 3, seed=None, bit_order="lsb")).tolist() == [1, 5, 2]


def test_golden_mental_image():
    m = make_mapping((9,), 3, seed=None)
    M = ram.init_counters(m)
    for p in ([1, 1, 1, 1, 1, 0, 0, 0, 0], [1, 1, 1, 1, 0, 0, 0, 0, 0]):
        M = ram.train(M, ram.addresses(np.array(p), m))
    assert mental.mental_image(M, m).tolist() == [2, 2, 2, 2, 1, 0, 0, 0, 0]
    assert mental.normalise(mental.mental_image(M, m)).tolist() == [1, 1, 1, 1, 0.5, 0, 0, 0, 0]


# -- mapping ----------------------------------------------------------------------------------
@FAST
@given(size=st.integers(1, 60), n=st.integers(1, 12), seed=st.integers(0, 2**16),
       completion=st.sampled_from(["wrap", "pad0"]))
def test_mapping_matches_reference(size, n, seed, completion):
    if size < n:
        with pytest.raises(ValueError, match="smaller than the tuple size"):
            make_mapping((size,), n, seed, completion)
        return
    m = make_mapping((size,), n, seed, completion)
    assert cells_as_ref(m) == ref_mapping_cells(size, n, seed, completion)
    assert m.num_rams == -(-size // n)


def test_mapping_is_seeded():
    a, b, c = (make_mapping((10, 10), 4, s).cells for s in (3, 3, 4))
    assert (a == b).all() and not (a == c).all()
    assert sorted(make_mapping((10, 10), 4, 3).cells.reshape(-1).tolist()) == list(range(100))


@pytest.mark.parametrize("kwargs, err, msg", [
    (dict(shape=(5, 5), n=0), ValueError, "tuple size"),
    (dict(shape=(5, 5), n=17), ValueError, "tuple size"),
    (dict(shape=(2, 2), n=5), ValueError, "smaller than the tuple size"),
    (dict(shape=(5, 5), n=2.5), TypeError, "must be an int"),
    (dict(shape=(5, 0), n=2), ValueError, "positive sizes"),
    (dict(shape=(5, 5), n=2, completion="zero"), ValueError, "completion"),
    (dict(shape=(5, 5), n=2, bit_order="big"), ValueError, "bit_order"),
])
def test_mapping_bad_arguments(kwargs, err, msg):
    with pytest.raises(err, match=msg):
        make_mapping(**kwargs)


def test_window_bad_arguments():
    m = make_mapping((6, 6), 3)
    with pytest.raises(ValueError, match="radius"):
        window_index(m, -1)
    with pytest.raises(ValueError, match="stride"):
        window_index(m, 2, 0)
    with pytest.raises(ValueError, match="2-D retina"):
        window_index(make_mapping((36,), 3), 2)


# -- addresses, training, forgetting, response --------------------------------------------------
@pytest.mark.slow
@FAST
@given(data=st.data(), size=st.sampled_from([1, 7, 24, 80]), n=st.sampled_from([1, 3, 8, 12]), msb=st.booleans(),
       completion=st.sampled_from(["wrap", "pad0"]))
def test_addresses_match_reference(data, size, n, msb, completion):
    if size < n:
        return
    m = make_mapping((size,), n, data.draw(st.integers(0, 999)), completion, "msb" if msb else "lsb")
    x = np.array(data.draw(st.lists(st.integers(0, 1), min_size=size, max_size=size)), np.uint8)
    assert ram.addresses(x, m).tolist() == ref_addresses(x, cells_as_ref(m), msb)


@FAST
@given(data=st.data(), n=st.integers(1, 8), steps=st.integers(1, 6), cap=st.integers(1, 5))
def test_train_and_forget_match_reference(data, n, steps, cap):
    m = make_mapping((24,), n, 7)
    M = ram.init_counters(m)
    Mf = np.zeros((m.num_rams, 2**n), np.int64)
    mem = {}
    for _ in range(steps):
        x = np.array(data.draw(st.lists(st.integers(0, 1), min_size=24, max_size=24)), np.uint8)
        addr = ram.addresses(x, m)
        M = ram.train(M, addr)
        mem = ref_train(mem, addr.tolist())
        Mf = ref_forget(Mf, addr.tolist(), cap)
    dense = np.zeros_like(Mf)
    for (j, a), v in mem.items():
        dense[j, a] = v
    assert np.array_equal(np.asarray(M), dense)
    # forget, replayed from zero with the same patterns
    assert Mf.max() <= cap and Mf.min() >= 0


@FAST
@given(data=st.data(), cap=st.integers(1, 4), dtype=st.sampled_from(["uint8", "uint16", "int32"]))
def test_forget_matches_reference(data, cap, dtype):
    M = np.array(data.draw(st.lists(st.integers(0, cap), min_size=3 * 8, max_size=3 * 8))).reshape(3, 8)
    addr = data.draw(st.lists(st.integers(0, 7), min_size=3, max_size=3))
    out = ram.forget(jnp.asarray(M, dtype), jnp.asarray(addr), cap=cap)
    assert out.dtype == jnp.dtype(dtype)
    assert np.array_equal(np.asarray(out), ref_forget(M, addr, cap))


def test_train_saturates_at_cap_and_dtype():
    m = make_mapping((4,), 2, None)
    M = ram.init_counters(m, jnp.uint8)
    a = ram.addresses(np.array([1, 1, 0, 1]), m)
    for _ in range(300):
        M = ram.train(M, a)
    assert int(M.max()) == 255
    M2 = ram.init_counters(m)
    for _ in range(5):
        M2 = ram.train(M2, a, cap=3)
    assert int(M2.max()) == 3


def test_counter_dtype_errors():
    m = make_mapping((8,), 2)
    with pytest.raises(TypeError, match="counter dtype"):
        ram.init_counters(m, jnp.float32)
    with pytest.raises(TypeError, match="integer"):
        ram.train(jnp.zeros((4, 4), jnp.float32), jnp.zeros(4, jnp.int32))
    with pytest.raises(ValueError, match="cells"):
        ram.addresses(np.zeros(7, np.uint8), m)
    with pytest.raises(TypeError, match="integer or bool"):
        ram.addresses(np.zeros(8, np.float32), m)


@FAST
@given(data=st.data(), n=st.integers(1, 6), b=st.integers(0, 2))
def test_response_matches_reference(data, n, b):
    m = make_mapping((18,), n, 1)
    M = np.array(data.draw(st.lists(st.integers(0, 3), min_size=m.num_rams * 2**n, max_size=m.num_rams * 2**n)))
    M = M.reshape(m.num_rams, 2**n)
    x = np.array(data.draw(st.lists(st.integers(0, 1), min_size=18, max_size=18)), np.uint8)
    addr = ram.addresses(x, m)
    assert int(ram.response(jnp.asarray(M), addr, b)) == ref_response(M, addr.tolist(), b)


# -- the response map ----------------------------------------------------------------------
# A few fixed shape buckets, so that examples reuse the compiled kernels (each new shape compiles
# every op again): (h, w, bits per cell, n, R, stride), covering R = 0, strides 2 and 3, several bits
# a cell, n = 1, the bitset kernel's limit n = 8 and the gather kernel past it (n = 10, 12).
WINDOW_BUCKETS = ((2, 3, 1, 1, 0, 1), (4, 5, 1, 3, 1, 1), (5, 4, 2, 6, 2, 2), (6, 6, 3, 8, 3, 1),
                  (7, 5, 1, 10, 2, 1), (9, 8, 2, 12, 1, 3), (3, 9, 1, 5, 3, 3))
window_cases = st.sampled_from(WINDOW_BUCKETS)


@pytest.mark.slow
@settings(max_examples=8, deadline=None)
@given(case=window_cases, seed=st.integers(0, 99), completion=st.sampled_from(["wrap", "pad0"]),
       msb=st.booleans(), method=st.sampled_from(["packed", "gather"]),
       dtype=st.sampled_from(["uint8", "uint16", "int32"]), b=st.integers(0, 2))
def test_response_map_matches_reference(case, seed, completion, msb, method, dtype, b):
    h, w, bpc, n, radius, stride = case
    shape = (h, w) if bpc == 1 else (h, w, bpc)
    if h * w * bpc < n:
        return
    m = make_mapping(shape, n, seed, completion, "msb" if msb else "lsb")
    win = make_window(m, radius, stride)
    rng = np.random.default_rng(seed)
    region = rng.integers(0, 2, win.region_shape).astype(np.uint8)
    M = rng.integers(0, 4, (m.num_rams, 2**n)).astype(dtype)
    # compiled as one program (as the tracker runs it), not op by op: one compilation an example
    out = jax.jit(lambda M, x: ram.response_map(M, x, win, m.weights, threshold=b, method=method))(
        jnp.asarray(M), jnp.asarray(region))
    ref = ref_response_map(M, region, cells_as_ref(m), shape, radius, stride, msb, b=b)
    assert np.array_equal(np.asarray(out.counts), ref)
    assert np.allclose(np.asarray(out.fraction), ref / m.num_rams)


@pytest.mark.slow
@settings(max_examples=6, deadline=None)
@given(case=window_cases, seed=st.integers(0, 99), completion=st.sampled_from(["wrap", "pad0"]),
       msb=st.booleans(), k=st.integers(1, 3), r=st.integers(1, 3),
       dtype=st.sampled_from(["uint8", "uint16", "int32"]), b=st.integers(0, 2))
def test_memories_and_regions_counts_match_reference(case, seed, completion, msb, k, r, dtype, b):
    """K memories on one region, R regions on one memory and on K memories: the bitset kernel
    (n <= 8) and the gather kernel (n > 8) against the per-position loop."""
    h, w, bpc, n, radius, stride = case
    shape = (h, w) if bpc == 1 else (h, w, bpc)
    if h * w * bpc < n:
        return
    m = make_mapping(shape, n, seed, completion, "msb" if msb else "lsb")
    win = make_window(m, radius, stride)
    rng = np.random.default_rng(seed)
    regions = rng.integers(0, 2, (r,) + win.region_shape).astype(np.uint8)
    Ms = rng.integers(0, 4, (k, m.num_rams, 2**n)).astype(dtype)
    cells = cells_as_ref(m)
    args = (cells, shape, radius, stride, msb, b)
    memories = jax.jit(lambda M, x: ram.memories_counts(M, x, win, m.weights, b))  # one program, not op by op
    regions_of = jax.jit(lambda M, x: ram.regions_counts(M, x, win, m.weights, b))
    mem = memories(jnp.asarray(Ms), jnp.asarray(regions[0]))
    assert np.array_equal(np.asarray(mem), ref_memories_counts(Ms, regions[0], *args))
    one = regions_of(jnp.asarray(Ms[0]), jnp.asarray(regions))
    assert np.array_equal(np.asarray(one), ref_regions_counts(Ms[0], regions, *args))
    pairs = regions_of(jnp.asarray(Ms), jnp.asarray(regions))
    assert np.array_equal(np.asarray(pairs), ref_regions_counts(Ms, regions, *args))


@pytest.mark.slow
@settings(max_examples=10, deadline=None)
@given(data=st.data(), num=st.sampled_from([1, 31, 33, 70]), n=st.sampled_from([1, 5, 6, 8]), b=st.integers(0, 2),
       dtype=st.sampled_from(["uint8", "uint16", "int32"]))
def test_bit_table_matches_reference(data, num, n, b, dtype):
    seed = data.draw(st.integers(0, 2**16))
    M = np.random.default_rng(seed).integers(0, 4, (num, 2**n)).astype(dtype)
    assert np.array_equal(np.asarray(ram.bit_table(jnp.asarray(M), b)), ref_bit_table(M, b))


@pytest.mark.slow
@pytest.mark.parametrize("n", [8, 10])
def test_batched_kernels_under_vmap_equal_item_by_item(n):
    """vmap over memories, regions or both (the batch runs as a loop of the one-item kernel)."""
    m = make_mapping((9, 8), n, 2)
    win = make_window(m, 3)
    rng = np.random.default_rng(n)
    Mb = jnp.asarray(rng.integers(0, 3, (4, m.num_rams, 2**n)).astype(np.uint8))
    xb = jnp.asarray(rng.integers(0, 2, (4,) + win.region_shape).astype(np.uint8))
    rm = lambda M, x: ram.response_map(M, x, win, m.weights).counts
    each = np.stack([np.asarray(rm(Mb[i], xb[i])) for i in range(4)])
    assert np.array_equal(np.asarray(jax.vmap(rm)(Mb, xb)), each)
    assert np.array_equal(np.asarray(jax.vmap(rm, (None, 0))(Mb[0], xb)), np.stack([rm(Mb[0], x) for x in xb]))
    assert np.array_equal(np.asarray(jax.vmap(rm, (0, None))(Mb, xb[0])), np.stack([rm(M, xb[0]) for M in Mb]))
    mc = lambda M, x: ram.memories_counts(M, x, win, m.weights)
    pairs = jnp.stack([Mb[:2], Mb[2:]])  # [2 items, K = 2, N, L]
    want = np.stack([np.asarray(mc(pairs[i], xb[i])) for i in range(2)])
    assert np.array_equal(np.asarray(jax.vmap(mc)(pairs, xb[:2])), want)


@pytest.mark.slow
@settings(max_examples=8, deadline=None)
@given(case=window_cases, radius=st.sampled_from([0, 1, 7, 15]), seed=st.integers(0, 99), regions=st.integers(1, 3))
def test_pack_region_matches_reference(case, radius, seed, regions):
    """The packed words of one region and of a stack of regions, every radius the packed kernels take."""
    h, w, bpc, n, _, stride = case
    shape = (h, w) if bpc == 1 else (h, w, bpc)
    if h * w * bpc < n:
        return
    win = make_window(make_mapping(shape, n, seed), radius, stride)
    stack = np.random.default_rng(seed).integers(0, 2, (regions,) + win.region_shape).astype(np.uint8)
    want = [ref_pack_region(r, win.retina_shape, radius, stride) for r in stack]
    pack = jax.jit(lambda x: ram.pack_region(x, win))  # one program a shape, not op by op
    assert np.array_equal(np.asarray(pack(jnp.asarray(stack[0]))), want[0])
    assert np.array_equal(np.asarray(pack(jnp.asarray(stack))), np.stack(want))


@pytest.mark.slow
@pytest.mark.parametrize("radius,n", [(12, 8), (15, 5), (13, 10)])
def test_packed_kernels_at_large_radius_equal_the_gather(radius, n):
    """2R+1 > 24 positions (the limit of the float packing there was before): both kernels."""
    m = make_mapping((5, 6), n, 1, "pad0")
    win = make_window(m, radius, 1)
    rng = np.random.default_rng(radius)
    region = jnp.asarray(rng.integers(0, 2, win.region_shape).astype(np.uint8))
    M = jnp.asarray(rng.integers(0, 3, (m.num_rams, 2**n)).astype(np.uint8))
    packed = ram.response_map(M, region, win, m.weights, method="packed").counts
    plain = ram.response_map(M, region, win, m.weights, method="gather").counts
    assert np.array_equal(np.asarray(packed), np.asarray(plain))


def test_packed_entry_point_errors():
    m = make_mapping((6, 6), 3)
    win = make_window(m, 2)
    M = ram.init_counters(m)
    with pytest.raises(ValueError, match="K, N"):
        ram.memories_counts(M, jnp.zeros(win.region_shape, jnp.uint8), win, m.weights)
    with pytest.raises(ValueError, match="regions have shape"):
        ram.regions_counts(M, jnp.zeros(win.region_shape, jnp.uint8), win, m.weights)
    other = ram.init_counters(make_mapping((6, 6), 4))
    with pytest.raises(ValueError, match="RAMs"):
        ram.regions_counts(other[:, :8], jnp.zeros((2,) + win.region_shape, jnp.uint8), win, m.weights)


def test_response_map_edges_of_zero_padded_region():
    """A pattern trained at the centre is found when it sits at the very edge of the window."""
    h = w = 6
    m = make_mapping((h, w), 4, 0)
    win = make_window(m, 3)
    pattern = (np.arange(h * w).reshape(h, w) % 3 == 0).astype(np.uint8)
    M = ram.train(ram.init_counters(m), ram.addresses(pattern, m))
    for dy, dx in [(-3, -3), (3, 3), (-3, 2), (0, 3)]:
        region = np.zeros(win.region_shape, np.uint8)  # zero padding around
        region[3 + dy:3 + dy + h, 3 + dx:3 + dx + w] = pattern
        counts = ram.response_map(M, jnp.asarray(region), win, m.weights).counts
        assert int(counts[3 + dy, 3 + dx]) == m.num_rams
        assert tuple(int(v) for v in ram.best_position(counts)) == (dy, dx)


def test_best_position_ties_first_in_row_major_order():
    counts = jnp.zeros((5, 5), jnp.int32).at[1, 3].set(7).at[3, 0].set(7).at[1, 4].set(7)
    assert tuple(int(v) for v in ram.best_position(counts)) == (1 - 2, 3 - 2)


@pytest.mark.slow
def test_independent_discriminators_equal_shared_with_the_same_mapping():
    m = make_mapping((8, 9), 5, 3)
    win = make_window(m, 2)
    rng = np.random.default_rng(0)
    M = jnp.asarray(rng.integers(0, 3, (m.num_rams, 32)), jnp.int32)
    region = jnp.asarray(rng.integers(0, 2, win.region_shape), jnp.uint8)
    shared = ram.response_map(M, region, win, m.weights)
    indep = ram.response_map(jnp.broadcast_to(M, (25,) + M.shape), region, win, m.weights)
    assert np.array_equal(np.asarray(shared.counts), np.asarray(indep.counts))


def test_response_map_compiles_once():
    m = make_mapping((20, 20), 8, 0)
    win = make_window(m, 10)
    traces = []

    @jax.jit
    def f(M, region):
        traces.append(1)
        return ram.response_map(M, region, win, m.weights).counts

    rng = np.random.default_rng(1)
    for _ in range(5):
        M = jnp.asarray(rng.integers(0, 3, (m.num_rams, 256)), jnp.int32)
        f(M, jnp.asarray(rng.integers(0, 2, win.region_shape), jnp.uint8)).block_until_ready()
    assert len(traces) == 1
    assert f._cache_size() == 1


def test_response_map_shape_error():
    m = make_mapping((6, 6), 3)
    win = make_window(m, 2)
    with pytest.raises(ValueError, match="region bits have shape"):
        ram.response_map(ram.init_counters(m), jnp.zeros((9, 9), jnp.uint8), win, m.weights)


def test_region_shape():
    assert region_shape_for((70, 70), 10, 1) == (90, 90)
    assert region_shape_for((7, 5, 3), 2, 3) == (19, 17, 3)


# -- bleaching ---------------------------------------------------------------------------
@pytest.mark.slow
@settings(max_examples=30, deadline=None)
@given(data=st.data(), c=st.integers(1, 5), num=st.integers(1, 12), top=st.integers(0, 6))
def test_bleach_matches_linear_loop(data, c, num, top):
    v = np.array(data.draw(st.lists(st.integers(0, top), min_size=c * num, max_size=c * num))).reshape(c, num)
    out = ram.bleach(jnp.asarray(v))
    r, b, conf = ref_bleach(v)
    assert out.responses.tolist() == r.tolist()
    assert int(out.level) == b
    assert float(out.confidence) == pytest.approx(conf, abs=1e-6)


def test_bleach_separates_tied_classes():
    v = jnp.array([[3, 3, 1, 0], [1, 1, 1, 0]])  # both answer 3 of 4 at b = 0
    out = ram.bleach(v)
    assert out.responses.tolist() == [2, 0] and int(out.level) == 1


# -- mental image ---------------------------------------------------------------------------
@pytest.mark.slow
@FAST
@given(shape=st.sampled_from([(5, 4), (3, 3, 2), (7,)]), n=st.integers(1, 6), seed=st.integers(0, 99),
       completion=st.sampled_from(["wrap", "pad0"]), data=st.data())
def test_back_project_and_support_match_reference(shape, n, seed, completion, data):
    m = make_mapping(shape, n, seed, completion)
    size = int(np.prod(shape))
    vals = np.array(data.draw(st.lists(st.floats(-4, 4, width=32), min_size=m.num_rams * n, max_size=m.num_rams * n)),
                    np.float32)
    got = np.asarray(mental.back_project(jnp.asarray(vals), m))
    assert got.shape == (size,)
    assert np.allclose(got, ref_back_project(vals, cells_as_ref(m), size), atol=1e-5)
    votes = vals[:m.num_rams]
    sup = np.asarray(mental.support_image(jnp.asarray(votes), m))
    want = ref_support_image(votes, cells_as_ref(m), shape)
    assert sup.shape == want.shape and np.allclose(sup, want, atol=1e-5)


@FAST
@given(data=st.data(), n=st.integers(1, 7), completion=st.sampled_from(["wrap", "pad0"]), msb=st.booleans())
def test_mental_image_matches_reference(data, n, completion, msb):
    m = make_mapping((5, 4), n, data.draw(st.integers(0, 99)), completion, "msb" if msb else "lsb")
    M = np.array(data.draw(st.lists(st.integers(0, 4), min_size=m.num_rams * 2**n, max_size=m.num_rams * 2**n)))
    M = M.reshape(m.num_rams, 2**n)
    mi = mental.mental_image(jnp.asarray(M, jnp.int32), m)
    assert mi.shape == (5, 4)
    assert np.allclose(np.asarray(mi).reshape(-1), ref_mental_image(M, cells_as_ref(m), 20, msb))


@FAST
# no subnormal weights (or products of them): XLA's CPU backend flushes them to zero, numpy does not
@given(img=st.lists(st.one_of(st.just(0.0), st.floats(1e-30, 10)), min_size=12, max_size=12))
def test_centre_of_mass_matches_reference(img):
    a = np.array(img, np.float32).reshape(3, 4)
    cy, cx = ref_centre_of_mass(a)
    out = mental.centre_of_mass(jnp.asarray(a))
    assert np.allclose(np.asarray(out), [cy, cx], atol=1e-4)


def test_mental_image_of_a_trained_square_is_centred():
    m = make_mapping((20, 20), 4, 0)
    img = np.zeros((20, 20), np.uint8)
    img[6:14, 4:12] = 1
    M = ram.train(ram.init_counters(m), ram.addresses(img, m))
    mi = mental.mental_image(M, m)
    assert np.array_equal(np.asarray(mi) > 0, img > 0)
    assert np.allclose(np.asarray(mental.centre_of_mass(mi)), [10.0, 8.0])


def test_robust_centre_ignores_far_outliers():
    img = np.zeros((40, 40), np.float32)
    img[10:20, 10:20] = 1.0
    img[36:40, 36:40] = 3.0  # a small, heavy blob far away
    plain = np.asarray(mental.centre_of_mass(jnp.asarray(img)))
    robust = np.asarray(mental.robust_centre(jnp.asarray(img)))
    assert np.linalg.norm(robust - 15.0) < 1.0 < np.linalg.norm(plain - 15.0)


def test_best_position_ties_centre_prefers_no_move():
    flat = jnp.full((5, 5), 3, jnp.int32)
    assert tuple(int(v) for v in ram.best_position(flat, "centre")) == (0, 0)
    assert tuple(int(v) for v in ram.best_position(flat)) == (-2, -2)
    counts = flat.at[0, 4].set(4)  # a strict maximum still wins wherever it is
    assert tuple(int(v) for v in ram.best_position(counts, "centre")) == (-2, 2)
    with pytest.raises(ValueError, match="ties"):
        ram.best_position(flat, "random")


def test_independent_mappings_match_reference():
    from jwnn.mapping import make_independent_window

    shape, n, R = (6, 5), 3, 1
    seeds = list(range(9))
    win = make_independent_window(shape, n, seeds, R)
    maps = [make_mapping(shape, n, s) for s in seeds]
    rng = np.random.default_rng(4)
    M = rng.integers(0, 3, (9, maps[0].num_rams, 8)).astype(np.int32)
    region = rng.integers(0, 2, win.region_shape).astype(np.uint8)
    out = ram.response_map(jnp.asarray(M), jnp.asarray(region), win, maps[0].weights)
    ref = ref_response_map(M, region, [cells_as_ref(m) for m in maps], shape, R, 1, per_position=True)
    assert np.array_equal(np.asarray(out.counts), ref)
    same = make_independent_window(shape, n, [7] * 9, R)
    assert np.array_equal(same.index, make_window(make_mapping(shape, n, 7), R).index)
