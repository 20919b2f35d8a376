"""Binarisation filters (jwnn.encode): separation on generated images, numpy references with
hypothesis property tests, jit / vmap, state behaviour, and errors for bad settings and inputs."""
from __future__ import annotations

import functools

import cv2
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jwnn.encode import ALIASES, FILTERS, Filter, Geometry, make_filter
from jwnn.encode.base import focus_box, grey, grey_uint8, retina_box
from jwnn.encode.codes import gray_decode
from jwnn.encode.graycolour import gray_colour_bits, planes_for
from jwnn.encode.gregor import gregor_bits, hsv_bins, kept_bins, rgb_to_hsv
from jwnn.encode.kalman import KalmanState, kalman_step, masked_median
from jwnn.encode.kirsch import kirsch_kernels, kirsch_response
from jwnn.encode.otsu import OtsuState, between_class_variance, grey_histogram, otsu_threshold

GEOM = Geometry(retina=(40, 40), margin=10)  # region 60 x 60
HR, WR = GEOM.region_shape
SMALL = Geometry(retina=(8, 10), margin=3)  # region 14 x 16, for property tests
PROP = settings(max_examples=15, deadline=None)


# ----------------------------------------------------------------------------------------------
# generated images


def textured(seed: int, shape=(HR, WR), lo=(20, 90, 40), hi=(70, 160, 120), block=4):
    """A blocky random texture (float32 RGB) with per-channel ranges [lo, hi] plus fine noise."""
    rng = np.random.default_rng(seed)
    h, w = shape
    coarse = rng.uniform(lo, hi, size=(h // block + 1, w // block + 1, 3))
    img = np.repeat(np.repeat(coarse, block, 0), block, 1)[:h, :w]
    img = img + rng.uniform(-5, 5, size=img.shape)
    return np.clip(img, 0, 255).astype(np.float32)


def disc_mask(shape=(HR, WR), radius=14.0, centre=None):
    h, w = shape
    cy, cx = centre if centre is not None else ((h - 1) / 2, (w - 1) / 2)
    yy, xx = np.mgrid[:h, :w]
    return (yy - cy) ** 2 + (xx - cx) ** 2 <= radius**2


def disc_image(seed: int, colour=(210, 70, 50), noise=8.0, **kw):
    """A noisy disc of ``colour`` on the textured background; returns (image, object mask)."""
    rng = np.random.default_rng(seed + 1000)
    img = textured(seed, **kw)
    m = disc_mask()
    img[m] = np.clip(np.asarray(colour, np.float32) + rng.uniform(-noise, noise, size=(m.sum(), 3)), 0, 255)
    return img.astype(np.float32), m


def separation(bits, mask):
    b = np.asarray(bits)[..., 0].astype(bool)
    return b[mask].mean(), b[~mask].mean()


_JITTED: dict = {}  # (id(filter), geom, kind) -> (filter, jitted fn): compile once per filter in this file


def _cached(f: Filter, geom, kind, make):
    key = (id(f), geom, kind)
    if key not in _JITTED:
        _JITTED[key] = (f, make())
    return _JITTED[key][1]


def jit_apply(f: Filter, geom=GEOM):
    return _cached(f, geom, "apply", lambda: jax.jit(lambda s, r: f.apply(s, r, geom)))


def jit_init(f: Filter, geom=GEOM):
    return _cached(f, geom, "init", lambda: jax.jit(lambda r: f.init(r, geom)))


@functools.lru_cache(maxsize=None)
def cached_filter(name: str, **params) -> Filter:
    """One Filter object per (name, settings), so its jitted functions are shared between tests."""
    return make_filter(name, **params)


def run_filter(f: Filter, region, geom=GEOM):
    """init + apply on one region, both jit-compiled (eager op-by-op dispatch is slow in tests)."""
    s = jit_init(f, geom)(region)
    return jit_apply(f, geom)(s, jnp.asarray(region))


# ----------------------------------------------------------------------------------------------
# interface and registry


def test_registry_names_and_make_filter():
    assert set(FILTERS) == {"gregor", "otsu", "kalman", "kirsch", "graycolour", "grabcut", "multi"}
    for name in FILTERS:
        f = make_filter(name)
        assert isinstance(f, Filter) and f.name == name
        assert f.jittable == (name != "grabcut")
    assert make_filter("graycolour", levels=8).bits_per_cell == 9
    assert make_filter(ALIASES["graycode"]).name == "graycolour" == make_filter("graycode").name
    with pytest.raises(ValueError, match="valid names are: gregor, otsu"):
        make_filter("gergor")
    with pytest.raises(TypeError, match="gregor"):
        make_filter("gregor", gamma=1)


def test_geometry_and_boxes():
    assert GEOM.region_shape == (60, 60)
    assert hash(GEOM) == hash(Geometry((40, 40), 10))
    assert retina_box(GEOM) == (10, 50, 10, 50)
    assert focus_box(GEOM, 0.5) == (20, 40, 20, 40)
    assert focus_box(GEOM, 1.0) == retina_box(GEOM)
    assert focus_box(Geometry((9, 7), 2), 0.01) == (6, 7, 5, 6)  # at least one cell, centred


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_jit_and_vmap(name):
    """jit of one region == jit(vmap) over a batch of regions and fstates (geom static, in_axes
    None); everything traced under strict dtype promotion."""
    f = cached_filter(name)
    regions = np.stack([disc_image(s)[0] for s in range(2)])  # [2, Hr, Wr, 3]
    with jax.numpy_dtype_promotion("strict"):
        init, apply = jit_init(f), jit_apply(f)
        singles = [apply(init(r), r) for r in regions]
        states = jax.jit(jax.vmap(lambda r: f.init(r, GEOM)))(regions)  # batched fstates
        vapply = jax.jit(jax.vmap(f.apply, in_axes=(0, 0, None)), static_argnums=2)
        vbits, vstate = vapply(states, regions, GEOM)
    for i, (bits, st_) in enumerate(singles):
        assert bits.shape == (HR, WR, f.bits_per_cell) and bits.dtype == jnp.uint8
        assert set(np.unique(np.asarray(bits))) <= {0, 1}
        np.testing.assert_array_equal(vbits[i], bits)
        for a, b in zip(jax.tree.leaves(vstate), jax.tree.leaves(st_)):
            np.testing.assert_allclose(a[i], b, rtol=1e-6)


def test_eager_equals_jit():
    f = make_filter("graycolour", levels=4)
    region, _ = disc_image(1)
    s = f.init(region, GEOM)
    bits, s2 = f.apply(s, region, GEOM)
    np.testing.assert_array_equal(bits, jit_apply(f)(s, region)[0])
    assert s2 == ()


# ----------------------------------------------------------------------------------------------
# errors


@pytest.mark.parametrize(
    "name, params, exc, match",
    [
        ("gregor", {"alpha": 0.0}, ValueError, "alpha"),
        ("gregor", {"alpha": 50}, ValueError, "not a percentage"),
        ("gregor", {"alpha": -0.1}, ValueError, "alpha"),
        ("gregor", {"beta": 0.0}, ValueError, "beta"),
        ("gregor", {"beta": 1.2}, ValueError, "beta"),
        ("gregor", {"alpha": "big"}, TypeError, "alpha"),
        ("gregor", {"bins": (16, 4)}, TypeError, "bins"),
        ("gregor", {"bins": (0, 4, 4)}, ValueError, "bins"),
        ("otsu", {"focus": 0}, ValueError, "focus"),
        ("kalman", {"tolerance": -1.0}, ValueError, "tolerance"),
        ("kalman", {"measurement_noise": 0.0}, ValueError, "measurement_noise"),
        ("kalman", {"focus": 2.0}, ValueError, "focus"),
        ("kirsch", {"threshold": 0.0}, ValueError, "threshold"),
        ("graycolour", {"levels": 1}, ValueError, "levels must be >= 2"),
        ("graycolour", {"levels": 0}, ValueError, "levels must be >= 2"),
        ("graycolour", {"levels": 2.5}, TypeError, "levels"),
        ("grabcut", {"iterations": 0}, ValueError, "iterations"),
    ],
)
def test_bad_settings(name, params, exc, match):
    with pytest.raises(exc, match=match):
        make_filter(name, **params)


@pytest.mark.parametrize("name", sorted(FILTERS))
def test_bad_regions(name):
    f = make_filter(name)
    good, _ = disc_image(0)
    s = None  # the checks run before the state is touched
    with pytest.raises(ValueError, match=r"RGB array \[Hr, Wr, 3\]"):
        f.apply(s, good[..., 0], GEOM)  # rank 2
    with pytest.raises(ValueError, match="jax.vmap"):
        f.apply(s, good[None], GEOM)  # a batch without vmap
    with pytest.raises(ValueError, match="does not match the geometry"):
        f.apply(s, good[:-2], GEOM)
    with pytest.raises(ValueError, match="does not match the geometry"):
        f.init(good, Geometry((40, 40), 9))
    with pytest.raises(TypeError, match="static"):
        f.apply(s, good, Geometry((40, 40), jnp.int32(10)))
    with pytest.raises(TypeError, match="dtype"):
        f.apply(s, good.astype(bool), GEOM)


def test_grabcut_needs_margin():
    f = make_filter("grabcut")
    g0 = Geometry((20, 20), 0)
    with pytest.raises(ValueError, match="margin"):
        f.init(np.zeros((20, 20, 3), np.float32), g0)


# ----------------------------------------------------------------------------------------------
# Gregor: HSV, histogram, kept bins


def hsv_np(rgb):
    """Numpy float64 reference of OpenCV's 8-bit RGB->HSV formulas, unrounded."""
    rgb = np.asarray(rgb, np.float64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    v = rgb.max(-1)
    d = v - rgb.min(-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = np.where(v > 0, 255.0 * d / v, 0.0)
        h = np.select([d == 0, v == r, v == g], [0.0, 60 * (g - b) / d, 120 + 60 * (b - r) / d], 240 + 60 * (r - g) / d)
    h = np.where(h < 0, h + 360, h) / 2
    return np.stack([h, s, v], -1)


def gregor_np(region, geom, alpha, beta, bins):
    """Plain numpy reference of the Gregor filter: loops over bins, no vectorised tricks."""
    hsv = hsv_np(region)
    bh, bs, bv = bins
    q = lambda x, n, top: np.clip(np.floor(x / top * n), 0, n - 1).astype(int)  # noqa: E731
    idx = (q(hsv[..., 0], bh, 180.0) * bs + q(hsv[..., 1], bs, 256.0)) * bv + q(hsv[..., 2], bv, 256.0)
    y0, y1, x0, x1 = focus_box(geom, alpha)
    counts = np.zeros(bh * bs * bv, int)
    for k in idx[y0:y1, x0:x1].ravel():
        counts[k] += 1
    keep = np.zeros_like(counts, bool)
    covered = 0
    for k in sorted(range(len(counts)), key=lambda k: (-counts[k], k)):
        if covered >= np.float32(beta) * np.float32(counts.sum()):
            break
        keep[k] = True
        covered += counts[k]
    return keep[idx].astype(np.uint8)[..., None]


rgb_images = hnp.arrays(np.uint8, (SMALL.region_shape[0], SMALL.region_shape[1], 3))


@PROP
@given(hnp.arrays(np.float32, (6, 7, 3), elements=st.integers(0, 255 * 256).map(lambda k: k / 256)))
def test_hsv_of_float_regions_matches_numpy(region):
    """Fractional values as resampling makes them (not subnormals: XLA on CPU flushes those to 0)."""
    ours = np.asarray(jax.jit(rgb_to_hsv)(region))
    ref = hsv_np(region)
    dh = np.abs(ours[..., 0] - ref[..., 0])
    assert np.all(np.minimum(dh, 180 - dh) < 2e-3)
    np.testing.assert_allclose(ours[..., 1:], ref[..., 1:], atol=2e-3, rtol=1e-5)


@PROP
@given(rgb_images)
def test_hsv_matches_numpy_and_cv2(img):
    ours = np.asarray(jax.jit(rgb_to_hsv)(img.astype(np.float32)))
    ref = hsv_np(img)
    dh = np.abs(ours[..., 0] - ref[..., 0])
    assert np.all(np.minimum(dh, 180 - dh) < 2e-3)
    np.testing.assert_allclose(ours[..., 1:], ref[..., 1:], atol=2e-3)
    assert np.all((ours[..., 0] >= 0) & (ours[..., 0] < 180))
    cv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV).astype(int)
    rounded = np.rint(ours).astype(int)
    rounded[..., 0] %= 180
    dh = np.abs(rounded[..., 0] - cv[..., 0])
    assert np.all(np.minimum(dh, 180 - dh) <= 1)
    assert np.all(np.abs(rounded[..., 1:] - cv[..., 1:]) <= 1)


_kept = jax.jit(kept_bins)


@PROP
@given(
    hnp.arrays(np.int32, 32, elements=st.integers(0, 30)),
    st.floats(0.01, 1.0),
)
def test_kept_bins_matches_numpy(counts, beta):
    ours = np.asarray(_kept(counts, np.float32(beta)))
    total = np.float32(counts.sum())
    keep = np.zeros(len(counts), bool)
    covered = 0
    for k in sorted(range(len(counts)), key=lambda k: (-counts[k], k)):
        if not (np.float32(covered) < np.float32(beta) * total):
            break
        keep[k] = True
        covered += counts[k]
    np.testing.assert_array_equal(ours, keep)
    if counts.sum() > 0:  # the kept bins cover at least beta; dropping the smallest kept one would not
        assert counts[keep].sum() >= np.float32(beta) * total
        assert keep[counts == 0].sum() == 0


_gregor_small = jax.jit(lambda r, a, b: gregor_bits(r, SMALL, a, b, (16, 4, 4)), static_argnums=(1, 2))


@PROP
@given(rgb_images, st.sampled_from([(0.25, 0.3), (0.5, 0.8), (1.0, 1.0)]))
def test_gregor_matches_numpy(img, alpha_beta):
    alpha, beta = alpha_beta
    ours = np.asarray(_gregor_small(img.astype(np.float32), alpha, beta))
    np.testing.assert_array_equal(ours, gregor_np(img, SMALL, alpha, beta, (16, 4, 4)))


def test_hsv_bins_layout():
    hsv = jnp.asarray([[0.0, 0.0, 0.0], [179.9, 255.0, 255.0], [90.0, 100.0, 200.0]])
    np.testing.assert_array_equal(hsv_bins(hsv, (16, 4, 4)), [0, 255, (8 * 4 + 1) * 4 + 3])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gregor_separates_disc(seed):
    region, m = disc_image(seed)
    bits, state = run_filter(cached_filter("gregor"), region)
    fg, bg = separation(bits, m)
    assert state == ()
    assert fg >= 0.95 and bg <= 0.05, (fg, bg)


def test_gregor_recomputes_every_frame():
    """Stateless: a new focus colour on a later frame selects the new colour."""
    f = cached_filter("gregor")
    first, m = disc_image(0, colour=(210, 70, 50))
    later, _ = disc_image(0, colour=(60, 60, 220))
    s = f.init(first, GEOM)
    fg, bg = separation(jit_apply(f)(s, later)[0], m)
    assert fg >= 0.95 and bg <= 0.05


# ----------------------------------------------------------------------------------------------
# Otsu


def otsu_np(g):
    """Numpy float64 reference: ([256] between-class variance, threshold) for int grey levels."""
    hist = np.bincount(np.ravel(g), minlength=256).astype(np.float64)
    p = hist / hist.sum()
    sig = np.zeros(256)
    for t in range(256):
        w0 = p[: t + 1].sum()
        if 0 < w0 < 1:
            m0 = (p[: t + 1] * np.arange(t + 1)).sum() / w0
            m1 = (p[t + 1 :] * np.arange(t + 1, 256)).sum() / (1 - w0)
            sig[t] = w0 * (1 - w0) * (m0 - m1) ** 2
    return sig, int(np.argmax(sig))


grey_images = hnp.arrays(np.uint8, (12, 12), elements=st.integers(0, 255))


@PROP
@given(grey_images)
def test_otsu_threshold_matches_numpy_and_cv2(g):
    hist = jax.jit(grey_histogram)(g.astype(np.int32))
    np.testing.assert_array_equal(hist, np.bincount(g.ravel(), minlength=256))
    t = int(jax.jit(otsu_threshold)(hist))
    sig_ref, t_ref = otsu_np(g)
    np.testing.assert_allclose(np.asarray(between_class_variance(hist)), sig_ref, rtol=1e-4, atol=1e-3)
    # the JAX threshold attains the float64 maximum (ties / float32 rounding may pick another argmax)
    assert sig_ref[t] >= sig_ref[t_ref] * (1 - 1e-5) - 1e-9
    runner_up = np.max(np.delete(sig_ref, t_ref)) if sig_ref.max() > 0 else 0.0
    if sig_ref[t_ref] - runner_up > 1e-4 * max(sig_ref[t_ref], 1.0):
        assert t == t_ref
        t_cv, _ = cv2.threshold(g, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
        assert int(t_cv) == t


@pytest.mark.slow
@PROP
@given(rgb_images)
def test_grey_matches_cv2(img):
    ours = np.asarray(grey_uint8(img.astype(np.float32)))
    cv = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY).astype(int)
    assert np.all(np.abs(ours - cv) <= 1)
    np.testing.assert_allclose(grey(img.astype(np.float32)), img @ np.array([0.299, 0.587, 0.114]), atol=1e-3)


@pytest.mark.slow
@PROP
@given(hnp.arrays(np.uint8, st.tuples(st.integers(1, 3), st.integers(1, 12), st.integers(1, 12), st.just(3))))
def test_grey_is_numpys_float32_bit_for_bit_in_every_compilation(imgs):
    """grey's products are rounded apart: the same bits alone, compiled, vmapped and fused into a
    comparison (XLA contracted the weighted sum into fused multiply-adds in some compilations)."""
    from reference import ref_grey32

    x = imgs.astype(np.float32)
    ref = ref_grey32(x)
    assert np.array_equal(np.asarray(grey(x)), ref)
    assert np.array_equal(np.asarray(jax.jit(grey)(x)), ref)
    assert np.array_equal(np.asarray(jax.jit(jax.vmap(grey))(x)), ref)
    ties = jax.jit(lambda v: grey(v) > grey(jnp.roll(v, 1, 1)) + 0.5)(x)
    assert np.array_equal(np.asarray(ties), ref > np.roll(ref, 1, 1) + np.float32(0.5))


def bright_disc(seed, fg=(205, 200, 190), dark=False):
    region = textured(seed, lo=(50, 50, 50), hi=(110, 110, 110))
    if dark:
        region = textured(seed, lo=(140, 140, 140), hi=(220, 220, 220))
        fg = (30, 35, 40)
    rng = np.random.default_rng(seed)
    m = disc_mask()
    region[m] = np.asarray(fg, np.float32) + rng.uniform(-10, 10, size=(m.sum(), 3))
    return region.astype(np.float32), m


@pytest.mark.parametrize("dark", [False, True])
def test_otsu_separates_and_picks_polarity(dark):
    region, m = bright_disc(4, dark=dark)
    f = cached_filter("otsu")
    s = jit_init(f)(region)
    assert isinstance(s, OtsuState) and bool(s.invert) == dark
    bits, s2 = jit_apply(f)(s, region)
    fg, bg = separation(bits, m)
    assert fg >= 0.95 and bg <= 0.05, (fg, bg)


def test_otsu_polarity_stays_fixed():
    """The polarity of frame 0 is kept, even when the object later turns darker than its surroundings."""
    f = cached_filter("otsu")
    first, m = bright_disc(1)
    inverted = (255.0 - first).astype(np.float32)
    frames = jnp.stack([first, inverted, first])
    s0 = jit_init(f)(first)

    def body(s, r):
        bits, s = f.apply(s, r, GEOM)
        return s, (bits, s.invert)

    s_end, (bits, flags) = jax.jit(lambda s, fr: jax.lax.scan(body, s, fr))(s0, frames)
    assert not bool(s0.invert) and not np.any(flags) and not bool(s_end.invert)
    fg, bg = separation(bits[1], m)  # polarity kept: the (now dark) object reads 0
    assert fg <= 0.05 and bg >= 0.95


# ----------------------------------------------------------------------------------------------
# Kalman


@PROP
@given(
    hnp.arrays(np.float32, (30, 3), elements=st.floats(-1e6, 1e6, width=32)),
    hnp.arrays(bool, 30),
)
def test_masked_median_matches_numpy(values, mask):
    med, n = jax.jit(masked_median)(values, mask)
    assert int(n) == mask.sum()
    ref = np.median(values[mask], axis=0) if mask.any() else np.zeros(3)
    np.testing.assert_allclose(med, ref, rtol=1e-6, atol=1e-6)


def kalman_step_np(mean, var, region, box, tol, q, r):
    """Numpy reference of one Kalman colour step."""
    var_p = var + q
    bits = np.all(np.abs(region - mean) <= tol, axis=-1).astype(np.uint8)
    y0, y1, x0, x1 = box
    sel = bits[y0:y1, x0:x1].astype(bool)
    if not sel.any():
        return bits, mean, var_p
    z = np.median(region[y0:y1, x0:x1][sel], axis=0)
    k = var_p / (var_p + r)
    return bits, mean + k * (z - mean), (1 - k) * var_p


_kstep = jax.jit(lambda s, reg, tol: kalman_step(s, reg, retina_box(SMALL), tol, 4.0, 64.0))


@PROP
@given(
    hnp.arrays(np.uint8, (SMALL.region_shape[0], SMALL.region_shape[1], 3)),
    hnp.arrays(np.float32, 3, elements=st.floats(0, 255, width=32)),
    st.floats(1.0, 64.0),
    st.floats(5.0, 120.0),
)
def test_kalman_step_matches_numpy(img, mean, var, tol):
    region = img.astype(np.float32)
    s = KalmanState(jnp.asarray(mean), jnp.full(3, var, jnp.float32))
    bits, s2 = _kstep(s, region, np.float32(tol))
    rb, rm, rv = kalman_step_np(mean.astype(np.float64), var, region, retina_box(SMALL), np.float32(tol), 4.0, 64.0)
    np.testing.assert_array_equal(bits, rb)
    np.testing.assert_allclose(s2.mean, rm, rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(s2.var, rv, rtol=1e-5)


def test_kalman_separates_disc():
    region, m = disc_image(5)
    f = cached_filter("kalman")
    s = jit_init(f)(region)
    np.testing.assert_allclose(s.mean, [210, 70, 50], atol=3)
    bits, _ = jit_apply(f)(s, region)
    fg, bg = separation(bits, m)
    assert fg >= 0.95 and bg <= 0.05, (fg, bg)


def test_kalman_follows_drifting_colour():
    """The object's colour drifts by 2 levels a frame for 40 frames (80 levels, twice the
    tolerance): the tracked reference follows it, a fixed reference would lose the object."""
    n = 40
    colours = np.array([[130 + 2 * t, 70, 50 + t] for t in range(n)], np.float32)
    frames = np.stack([disc_image(t % 3, colour=c, noise=6.0)[0] for t, c in enumerate(colours)])
    _, m = disc_image(0)
    f = make_filter("kalman", tolerance=40.0, process_noise=4.0, measurement_noise=16.0)
    s0 = jit_init(f)(frames[0])

    def body(s, r):
        bits, s = f.apply(s, r, GEOM)
        return s, (bits, s.mean, s.var)

    s_end, (bits, means, variances) = jax.jit(lambda s, fr: jax.lax.scan(body, s, fr))(s0, jnp.asarray(frames))
    assert not np.allclose(means[0], means[-1])  # the state evolves
    np.testing.assert_allclose(means[-1], colours[-1], atol=12)
    assert np.all(np.abs(np.asarray(means) - colours).max(-1) < 15)
    assert float(variances[-1][0]) < float(s0.var[0])  # posterior variance settles below the prior
    fg, bg = separation(bits[-1], m)
    assert fg >= 0.95 and bg <= 0.05, (fg, bg)
    fixed = np.all(np.abs(frames[-1] - np.asarray(s0.mean)) <= 40.0, axis=-1)
    assert fixed[m].mean() < 0.5  # without tracking the object would be lost


def test_kalman_no_measurement_keeps_prediction():
    f = cached_filter("kalman")
    region, _ = disc_image(0)
    s = KalmanState(jnp.asarray([0.0, 255.0, 255.0]), jnp.full(3, 10.0))
    bits, s2 = jit_apply(f)(s, region)
    assert int(bits.sum()) == 0
    np.testing.assert_array_equal(s2.mean, s.mean)
    np.testing.assert_allclose(s2.var, 14.0)  # prior 10 + process noise 4, no update


# ----------------------------------------------------------------------------------------------
# Kirsch


def kirsch_np(g):
    """Numpy reference: eight explicit 3x3 compass kernels, replicated border, max / 15."""
    north = np.array([[5, 5, 5], [-3, 0, -3], [-3, -3, -3]], float)
    kernels, k = [], north
    ring = [(0, 0), (0, 1), (0, 2), (1, 2), (2, 2), (2, 1), (2, 0), (1, 0)]
    for shift in range(8):
        k = np.zeros((3, 3))
        for j, (y, x) in enumerate(ring):
            k[y, x] = north[ring[(j - shift) % 8]]
        kernels.append(k)
    p = np.pad(np.asarray(g, float), 1, mode="edge")
    h, w = np.shape(g)
    out = np.full((h, w), -np.inf)
    for k in kernels:
        resp = np.zeros((h, w))
        for y in range(3):
            for x in range(3):
                resp += k[y, x] * p[y : y + h, x : x + w]
        out = np.maximum(out, resp)
    return out / 15.0, np.stack(kernels)


def test_kirsch_kernels():
    ours = np.asarray(kirsch_kernels())
    _, ref = kirsch_np(np.zeros((3, 3)))
    assert {tuple(k.ravel()) for k in ours} == {tuple(k.ravel()) for k in ref}
    np.testing.assert_array_equal(ours[0], [[5, 5, 5], [-3, 0, -3], [-3, -3, -3]])
    assert np.all(ours.sum(axis=(1, 2)) == 0)


@PROP
@given(hnp.arrays(np.float32, (9, 11), elements=st.floats(0, 255, width=32)))
def test_kirsch_response_matches_numpy_and_cv2(g):
    ours = np.asarray(jax.jit(kirsch_response)(g))
    ref, kernels = kirsch_np(g)
    np.testing.assert_allclose(ours, ref, atol=2e-3, rtol=1e-5)
    cv = np.max([cv2.filter2D(g, cv2.CV_32F, k.astype(np.float32), borderType=cv2.BORDER_REPLICATE) for k in kernels], 0)
    np.testing.assert_allclose(ours, cv / 15.0, atol=2e-3, rtol=1e-5)


def test_kirsch_step_edge_response():
    g = np.zeros((6, 8), np.float32)
    g[:, 4:] = 90.0  # vertical step of contrast 90
    r = np.asarray(kirsch_response(g))
    np.testing.assert_allclose(r[:, 3], 90.0, atol=1e-4)  # darker side: c
    np.testing.assert_allclose(r[:, 4], 54.0, atol=1e-4)  # brighter side: 9c / 15
    np.testing.assert_allclose(r[:, [0, 1, 6, 7]], 0.0, atol=1e-4)


def test_kirsch_finds_edges_of_a_square():
    rng = np.random.default_rng(7)
    region = 60.0 + rng.uniform(-6, 6, size=(HR, WR, 3))
    inside = np.zeros((HR, WR), bool)
    inside[18:42, 15:45] = True
    region[inside] += 120.0
    region = region.astype(np.float32)
    # edge cells: a 3x3 neighbourhood holding cells of both sides
    pad = np.pad(inside, 1, mode="edge")
    nb = np.stack([pad[1 + dy : 1 + dy + HR, 1 + dx : 1 + dx + WR] for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    edge = nb.any(0) & ~nb.all(0)
    bits, _ = run_filter(cached_filter("kirsch"), region)
    fg, bg = separation(bits, edge)
    assert fg >= 0.95 and bg <= 0.05, (fg, bg)


# ----------------------------------------------------------------------------------------------
# Gray-code colour


def gray_planes_np(x, levels):
    """Numpy reference: float32 quantisation as codes.quantize, Gray code, channel-major MSB-first planes."""
    nb = int(np.ceil(np.log2(levels)))
    q = np.clip(np.floor(np.float32(x) / np.float32(255.0) * np.float32(levels)), 0, levels - 1).astype(int)
    g = q ^ (q >> 1)
    out = np.zeros(np.shape(x)[:-1] + (3 * nb,), np.uint8)
    for c in range(3):
        for k in range(nb):
            out[..., c * nb + k] = (g[..., c] >> (nb - 1 - k)) & 1
    return out


def test_gray_planes_exhaustive_levels():
    values = np.broadcast_to(np.arange(256, dtype=np.float32)[:, None], (256, 3)).copy()
    for levels in [2, 3, 5, 8, 9, 17, 33, 100, 256]:
        ours = np.asarray(jax.jit(gray_colour_bits, static_argnums=1)(values, levels))
        np.testing.assert_array_equal(ours, gray_planes_np(values, levels), err_msg=f"levels={levels}")
        assert ours.shape[-1] == 3 * planes_for(levels) == make_filter("graycolour", levels=levels).bits_per_cell


@PROP
@given(
    hnp.arrays(np.float32, (5, 7, 3), elements=st.floats(0, 255, width=32)),
    st.sampled_from([3, 8, 33]),
)
def test_gray_planes_match_numpy(x, levels):
    np.testing.assert_array_equal(gray_colour_bits(x, levels), gray_planes_np(x, levels))


def test_gray_planes_adjacent_levels_differ_in_one_bit():
    levels = 8
    centres = (np.arange(levels) + 0.5) * 255.0 / levels
    b = np.asarray(gray_colour_bits(np.repeat(centres[:, None], 3, 1).astype(np.float32), levels))
    assert b.shape == (levels, 9)
    assert np.all(np.abs(np.diff(b[:, :3].astype(int), axis=0)).sum(1) == 1)
    np.testing.assert_array_equal(b[1, :3], [0, 0, 1])  # level 1 -> gray 001, MSB first
    np.testing.assert_array_equal(b[2, :3], [0, 1, 1])  # level 2 -> gray 011


def test_graycolour_encodes_disc_colour():
    levels = 8
    region, m = disc_image(6, colour=(207, 80, 48), noise=6.0)  # level centres 6, 2, 1 of 8
    bits, _ = run_filter(cached_filter("graycolour", levels=levels), region)
    nb = planes_for(levels)
    b = np.asarray(bits).reshape(HR, WR, 3, nb)
    weights = 2 ** np.arange(nb - 1, -1, -1)
    decoded = np.asarray(gray_decode(jnp.asarray((b * weights).sum(-1)), nb))  # [Hr, Wr, 3] levels
    target = np.array([6, 2, 1])
    is_target = np.all(decoded == target, axis=-1)
    assert is_target[m].mean() >= 0.95 and is_target[~m].mean() <= 0.05


# ----------------------------------------------------------------------------------------------
# GrabCut (host)


def test_grabcut_separates_disc_and_is_reproducible():
    region, m = disc_image(2, colour=(220, 60, 60))
    f = cached_filter("grabcut", iterations=3)
    bits, state = run_filter(f, region)
    fg, bg = separation(bits, m)
    assert state == () and not f.jittable
    assert fg >= 0.95 and bg <= 0.05, (fg, bg)
    y0, y1, x0, x1 = retina_box(GEOM)
    outside = np.ones((HR, WR), bool)
    outside[y0:y1, x0:x1] = False
    assert not np.asarray(bits)[..., 0][outside].any()
    np.testing.assert_array_equal(f.apply((), region, GEOM)[0], bits)


def test_grabcut_flat_region_falls_back_to_rectangle():
    bits, _ = run_filter(cached_filter("grabcut", iterations=3), np.full((HR, WR, 3), 128.0, np.float32))
    y0, y1, x0, x1 = retina_box(GEOM)
    expect = np.zeros((HR, WR, 1), np.uint8)
    expect[y0:y1, x0:x1] = 1
    np.testing.assert_array_equal(bits, expect)
