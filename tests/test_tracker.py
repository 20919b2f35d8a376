"""The DRASiW tracker: a step equals one assembled from the numpy references; exact following of a
moving blob; one compilation per clip; borders; bad input."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jwnn.encode.base import Geometry
from jwnn.mapping import make_mapping
from jwnn.track import TrackerConfig, build, start, summarize, track
from jwnn.track.sampling import FrameOf, sample_pixels
from jwnn.track.tracker import sample_region
from helpers import SMALL, blob_clip
from reference import ref_centre_of_mass, ref_forget, ref_mental_image, ref_response_map

def test_follows_a_moving_blob_exactly():
    clip = blob_clip(T=25)
    res = track(clip, TrackerConfig.paper(**SMALL), progress=False)
    assert np.array_equal(res.boxes, clip.boxes)  # CE = 0 on every frame
    m = summarize(res, clip)
    assert m["ce"] == 0 and m["sr"] == 1 and m["precision20"] == 1


@pytest.mark.slow
def test_step_compiles_once_over_a_clip():
    clip = blob_clip(T=15, seed=3)
    cfg = TrackerConfig.paper(**SMALL, seed=11)
    trk, state = start(cfg, clip.frame(0), clip.first_box)
    for i in range(1, len(clip)):
        state, _ = trk.step(state, clip.frame(i))
    assert trk.step._cache_size() == 1


def test_box_never_leaves_the_frame_and_borders_work():
    # the blob runs into the top-left corner and stays there: the window reaches past the border
    moves = np.tile([[-3, -3]], (14, 1))
    clip = blob_clip(T=15, moves=moves, seed=2)
    res = track(clip, TrackerConfig.paper(**SMALL), progress=False)
    b = res.boxes
    assert (b[:, 0] >= 0).all() and (b[:, 1] >= 0).all()
    assert (b[:, 0] + b[:, 2] <= 80).all() and (b[:, 1] + b[:, 3] <= 64).all()
    assert np.array_equal(b[-1], clip.boxes[-1])


def test_sample_region_matches_numpy():
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, size=(30, 40, 3)).astype(np.uint8)
    pos = np.array([5.0, -3.0])  # partly outside on the left
    region, inside = sample_region(jnp.asarray(frame), jnp.asarray(pos, jnp.float32), jnp.array([1.0, 1.0]),
                                   jnp.array([30.0, 40.0]), (12, 14), 2, 2)
    ref = np.zeros((12, 14, 3))
    ins = np.zeros((12, 14), bool)
    for u in range(12):
        for v in range(14):
            y, x = int(5 + u - 2), int(-3 + v - 2)
            ins[u, v] = 0 <= y < 30 and 0 <= x < 40
            ref[u, v] = frame[min(max(y, 0), 29), min(max(x, 0), 39)]
    assert np.allclose(np.asarray(region), ref)
    assert np.array_equal(np.asarray(inside), ins)


def test_the_offset_is_rounded_before_it_is_added_in_every_compilation():
    """``pos + offset * cell`` within float32 rounding of a pixel edge (davis_parkour's frame 19 with
    the paper preset): the reference rounds the product, then the sum (row 81); a fused multiply-add
    rounds once (80.99999..., row 80), which XLA's CPU backend did in a single compiled call with a
    traced cell size and not in a scan body. Both read row 81."""
    frame = jnp.asarray(np.arange(120, dtype=np.uint8)[:, None, None].repeat(4, 1).repeat(3, 2))  # row y holds y
    pos, cell = np.float32(63.59999465942383), np.float32(168.0) / np.float32(70.0)
    want = np.floor(pos + np.float32(np.float32(7.25) * cell))  # region row 17, first read: offset 7.25 cells

    def read(p, c):  # read 34 = cell 17's first, margin 10, two reads a cell side
        pix, _ = sample_pixels(frame, jnp.stack([p, 0.0]), jnp.stack([c, 1.0]), jnp.array([120.0, 4.0]), (18, 1), 10, 2)
        return pix[34, 0, 0]

    single = jax.jit(read)(pos, cell)
    scanned = jax.jit(lambda ps: jax.lax.scan(lambda c, p: (c, read(p, jnp.float32(cell))), 0, ps)[1])(jnp.full(3, pos))
    assert want == 81 and int(single) == 81 and np.array_equal(np.asarray(scanned), [81, 81, 81])


@pytest.mark.slow
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), s=st.integers(1, 3), py=st.floats(-20, 40), px=st.floats(-20, 50),
       cy=st.floats(0.3, 4.0), cx=st.floats(0.3, 4.0))
def test_sample_region_of_uint8_frames_is_the_float_mean_bit_for_bit(seed, s, py, px, cy, cx):
    """The integer sum over a cell's s x s reads (uint8 frames) equals the float32 mean of the same reads."""
    frame = np.random.default_rng(seed).integers(0, 256, size=(37, 45, 3)).astype(np.uint8)
    args = (jnp.asarray([py, px], jnp.float32), jnp.asarray([cy, cx], jnp.float32), jnp.array([37.0, 45.0]), (9, 11), 2, s)
    read = jax.jit(lambda f, *a: sample_region(f, *a, *args[3:]))  # one program, as the tracker runs it; grid static
    region, inside = read(jnp.asarray(frame), *args[:3])
    ref, ref_in = read(jnp.asarray(frame, jnp.float32), *args[:3])  # the float path: mean of float reads
    assert region.dtype == jnp.float32 and np.array_equal(np.asarray(region), np.asarray(ref))
    assert np.array_equal(np.asarray(inside), np.asarray(ref_in))


@pytest.mark.slow
@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 10_000), t=st.integers(0, 3), s=st.integers(1, 3), py=st.floats(-20, 40),
       px=st.floats(-20, 50), cy=st.floats(0.3, 4.0), cx=st.floats(0.3, 4.0))
def test_frame_of_a_clip_reads_the_pixels_of_that_frame(seed, t, s, py, px, cy, cx):
    """The rollout's in-place frame (FrameOf: frame t of the clip, never sliced out) reads exactly
    the pixels of frames[t], in the clamped border rows and columns too."""
    frames = np.random.default_rng(seed).integers(0, 256, size=(4, 37, 45, 3)).astype(np.uint8)
    args = (jnp.asarray([py, px], jnp.float32), jnp.asarray([cy, cx], jnp.float32), jnp.array([37.0, 45.0]),
            (9, 11), 2, s)
    read = jax.jit(lambda f, k, *a: sample_pixels(FrameOf(f, k), *a, *args[3:]))  # the grid, margin, reads static
    pix, inside = read(jnp.asarray(frames), jnp.int32(t), *args[:3])
    ref, ref_in = sample_pixels(jnp.asarray(frames[t]), *args)
    assert pix.dtype == jnp.uint8 and np.array_equal(np.asarray(pix), np.asarray(ref))
    assert np.array_equal(np.asarray(inside), np.asarray(ref_in))


@pytest.mark.slow
@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 1000), policy=st.sampled_from(["forget", "accumulate", "reset", "frozen"]))
def test_step_equals_numpy_reference_step(seed, policy):
    """One step = filter bits -> reference response map -> first argmax -> move -> policy -> MI centre."""
    clip = blob_clip(T=3, seed=seed)
    cfg = TrackerConfig.paper(**{**SMALL, "policy": policy})  # one compilation per policy
    trk, state = start(cfg, clip.frame(0), clip.first_box)
    state1, _ = trk.step(state, clip.frame(1))
    new, out = trk.step(state1, clip.frame(2))

    h, w = trk.retina
    R = cfg.radius
    geom = Geometry((h, w), R)
    filt = cfg.make_filter()
    cell = np.asarray(state1.size) / np.array([h, w])
    region, inside = sample_region(jnp.asarray(clip.frame(2)), state1.pos, jnp.asarray(cell, jnp.float32),
                                   state1.frame_hw, geom.region_shape, R, cfg.samples)
    bits, _ = filt.apply(state1.fstate, region, geom)
    bits = (np.asarray(bits)[..., 0] * np.asarray(inside)).astype(np.uint8)
    m = make_mapping((h, w), cfg.n, cfg.seed, cfg.completion)
    cells = [[c if c < m.size else -1 for c in row] for row in m.cells.tolist()]
    M = np.asarray(state1.counters).astype(np.int64)
    counts = ref_response_map(M, bits, cells, (h, w), R, 1)
    flat = int(np.argmax(counts))  # numpy argmax: first in row-major order
    dy, dx = flat // (2 * R + 1) - R, flat % (2 * R + 1) - R
    assert tuple(np.asarray(out.shift)) == (dy, dx)
    assert np.array_equal(np.round(np.asarray(out.response_map) * m.num_rams), counts)
    pos = np.clip(np.asarray(state1.pos) + np.array([dy, dx]) * cell, 0, np.asarray(state1.frame_hw) - np.asarray(state1.size))
    assert np.allclose(np.asarray(new.pos), pos)
    win = bits[dy + R:dy + R + h, dx + R:dx + R + w].reshape(-1)
    addr = [sum(int(win[c]) << (cfg.n - 1 - k) if c >= 0 else 0 for k, c in enumerate(row)) for row in cells]
    strength = min(cfg.init_repeats, cfg.cap)
    if policy == "forget":
        M2 = ref_forget(M, addr, cfg.cap)
    elif policy == "accumulate":
        M2 = M.copy()
        for j, a in enumerate(addr):
            M2[j, a] = min(M2[j, a] + 1, cfg.cap)
    elif policy == "reset":
        M2 = np.zeros_like(M)
        for j, a in enumerate(addr):
            M2[j, a] = strength
    else:
        M2 = M
    assert np.array_equal(np.asarray(new.counters), M2)
    mi = ref_mental_image(M2, cells, h * w).reshape(h, w)
    cy, cx = ref_centre_of_mass(mi)
    expect = [pos[1] + cx * cell[1], pos[0] + cy * cell[0]]
    assert np.allclose(np.asarray(out.mi_centre), expect, atol=1e-3)


def test_confidence_and_outputs_shapes():
    clip = blob_clip(T=4)
    res = track(clip, TrackerConfig.paper(**SMALL), progress=False)
    o = res.outputs
    h, w = res.retina
    assert o.box.shape == (4, 4) and o.mental.shape == (4, h, w) and o.response_map.shape == (4, 7, 7)
    assert ((o.confidence >= 0) & (o.confidence <= 1)).all()
    assert ((o.response >= 0) & (o.response <= 1)).all()
    assert res.fps > 0 and res.compile_seconds > 0


def test_large_boxes_are_downsampled():
    cfg = TrackerConfig.paper(max_cells=40)
    assert cfg.retina_for((200, 100)) == (20, 40)
    assert cfg.retina_for((30, 20)) == (20, 30)


@pytest.mark.parametrize("kwargs, msg", [
    (dict(n=0), "tuple size"), (dict(radius=-1), "radius"), (dict(policy="sometimes"), "policy"),
    (dict(filter="sobel"), "sobel"), (dict(cap=0), "cap"), (dict(radius=2.5), "must be an int"),
])
def test_config_errors(kwargs, msg):
    with pytest.raises((ValueError, TypeError), match=msg):
        TrackerConfig(**kwargs)


def test_bad_first_box_and_frame():
    clip = blob_clip(T=2)
    cfg = TrackerConfig.paper(**SMALL)
    with pytest.raises(ValueError, match="outside"):
        start(cfg, clip.frame(0), (500, 10, 10, 10))
    with pytest.raises(ValueError, match="w > 0"):
        start(cfg, clip.frame(0), (5, 5, 0, 10))
    with pytest.raises(ValueError, match="uint8"):
        start(cfg, clip.frame(0).astype(np.float32), (5, 5, 10, 10))


@pytest.mark.slow
def test_batched_step_equals_single_steps():
    """vmap over two clips with one retina grid gives each clip's own result."""
    a, b = blob_clip(T=4, seed=1), blob_clip(T=4, seed=2)
    cfg = TrackerConfig.paper(**SMALL)
    trk = build(cfg, (12, 12))
    frames = np.stack([a.load_all(), b.load_all()])  # [2, T, H, W, 3]
    boxes = np.stack([a.boxes[0], b.boxes[0]])
    states = jax.vmap(trk.init)(frames[:, 0], boxes)
    vstep = jax.vmap(trk.step)
    for t in range(1, 4):
        states, out = vstep(states, frames[:, t])
    for i, clip in enumerate((a, b)):
        s = trk.init(clip.frame(0), clip.boxes[0])
        for t in range(1, 4):
            s, o = trk.step(s, clip.frame(t))
        assert np.allclose(np.asarray(o.box), np.asarray(out.box[i]))
