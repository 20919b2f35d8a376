"""The VGG16 forward (tiny random weights, same code path) against a plain numpy reference."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jwnn.baselines.hiob.tracker import all_features
from jwnn.baselines.hiob.vgg import (VGG_MEAN_BGR, feature_size, preprocess, random_vgg_params,
                                     vgg_features)

WIDTHS = (3, 4, 4, 5, 5)


def np_conv3x3_relu(x, w, b):
    """x [H, W, Cin], w [3, 3, Cin, Cout] (HWIO) -> [H, W, Cout]; zero padding 1, correlation."""
    h, wd, _ = x.shape
    xp = np.pad(x, ((1, 1), (1, 1), (0, 0)))
    out = np.zeros((h, wd, w.shape[-1]))
    for i in range(3):
        for j in range(3):
            out += xp[i:i + h, j:j + wd] @ w[i, j]
    return np.maximum(out + b, 0.0)


def np_pool(x):
    """2x2 max-pool, stride 2, 'SAME': odd sides padded with -inf at the end."""
    h, w, c = x.shape
    xp = np.full((h + h % 2, w + w % 2, c), -np.inf)
    xp[:h, :w] = x
    return xp.reshape(xp.shape[0] // 2, 2, xp.shape[1] // 2, 2, c).max(axis=(1, 3))


def np_resize_bilinear(x, m):
    """Half-pixel-centre bilinear resize [n, n, C] -> [m, m, C] (jax.image.resize's convention)."""
    n = x.shape[0]
    src = (np.arange(m) + 0.5) * n / m - 0.5
    src = np.clip(src, 0, n - 1)
    i0 = np.floor(src).astype(int)
    i1 = np.minimum(i0 + 1, n - 1)
    f = src - i0
    rows = x[i0] * (1 - f)[:, None, None] + x[i1] * f[:, None, None]
    return rows[:, i0] * (1 - f)[None, :, None] + rows[:, i1] * f[None, :, None]


def np_vgg(params, rgb):
    x = rgb[..., ::-1].astype(np.float64) - np.array(VGG_MEAN_BGR)
    conv4 = None
    for bi, block in enumerate(params.blocks):
        for w, b in block:
            x = np_conv3x3_relu(x, np.asarray(w, np.float64), np.asarray(b, np.float64))
        if bi == 3:
            conv4 = x
        if bi < 4:
            x = np_pool(x)
    return conv4, np_resize_bilinear(x, conv4.shape[0])


PARAMS = random_vgg_params(3, WIDTHS)


def check_against_numpy(params, rgb):
    c4, c5 = all_features(params, rgb)  # the tracker's jit of vgg_features
    r4, r5 = np_vgg(params, rgb)
    assert c4.shape == r4.shape and c5.shape == r5.shape
    scale = max(1.0, np.abs(r4).max(), np.abs(r5).max())
    np.testing.assert_allclose(np.asarray(c4), r4, atol=2e-4 * scale, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(c5), r5, atol=2e-4 * scale, rtol=1e-4)


@settings(max_examples=3, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_forward_matches_numpy(seed):
    rgb = np.random.default_rng(seed).integers(0, 256, (36, 36, 3), dtype=np.uint8)
    m = feature_size(36)  # 36 -> 18 -> 9 -> 5 (odd: 'SAME' pooling), conv5_3 3 -> resized to 5
    assert m == 5
    check_against_numpy(PARAMS, rgb)


def test_preprocess_is_bgr_minus_mean():
    rgb = np.array([[[10, 20, 30]]], np.uint8)
    got = np.asarray(preprocess(rgb))[0, 0]
    np.testing.assert_allclose(got, [30 - 103.939, 20 - 116.779, 10 - 123.68], rtol=1e-6)


def test_feature_size():
    assert feature_size(368) == 46 and feature_size(200) == 25 and feature_size(64) == 8


def test_needs_five_blocks():
    bad = random_vgg_params(0, (2, 2, 2, 2), (2, 2, 3, 3))
    with pytest.raises(ValueError, match="5 blocks"):
        vgg_features(bad, np.zeros((1, 16, 16, 3), np.uint8))
