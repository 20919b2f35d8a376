"""VGG16's convolutional part up to conv5_3, in JAX (the HIOB "pCNN").

Input convention of the ImageNet weights: BGR, 0-255, minus the mean [103.939, 116.779, 123.68];
3x3 convolutions with padding 1 and ReLU, 2x2 max-pool (stride 2, 'SAME' padding as in HIOB's
TensorFlow graph, so odd sizes round up) after each of the first four blocks. The tracker uses
conv4_3 (stride 8) and conv5_3 (stride 16, resized bilinearly to conv4_3's size with half-pixel
centres, jax.image.resize's convention; HIOB's TF1 resize aligned the corners differently).

Parameters are a pytree: one tuple per block of ``(w, b)`` per conv layer in forward order, kernels
HWIO ``[3, 3, in, out]`` and biases ``[out]`` (the nesting carries the block structure, so it is
static under jit).
The same code path runs the real weights and the tiny random networks of the tests.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .weights import VGG16_LAYERS, load_vgg16_weights

VGG_MEAN_BGR = (103.939, 116.779, 123.68)
VGG16_BLOCKS = (2, 2, 3, 3, 3)


class VggParams(NamedTuple):
    blocks: tuple  # (((w [3, 3, Cin, Cout], b [Cout]), ...) per block) in forward order


def params_from_arrays(arrays: dict[str, np.ndarray], blocks=VGG16_BLOCKS,
                       layers=VGG16_LAYERS) -> VggParams:
    """Build VggParams from ``{"<layer>/w": OIHW, "<layer>/b": [O]}`` (as weights.py gives)."""
    if sum(blocks) != len(layers):
        raise ValueError(f"blocks {blocks} need {sum(blocks)} layers; got {len(layers)} names")
    convs = []
    for l in layers:
        w = np.asarray(arrays[f"{l}/w"], np.float32)
        b = np.asarray(arrays[f"{l}/b"], np.float32)
        convs.append((jnp.asarray(w.transpose(2, 3, 1, 0)), jnp.asarray(b)))  # OIHW -> HWIO
    return _group(convs, blocks)


def _group(convs, blocks) -> VggParams:
    out, i = [], 0
    for n in blocks:
        out.append(tuple(convs[i:i + n]))
        i += n
    return VggParams(tuple(out))


def load_vgg16() -> VggParams:
    """The ImageNet VGG16 conv layers (raises WeightsMissingError with the pip command)."""
    return params_from_arrays(load_vgg16_weights())


def random_vgg_params(seed: int, widths=(8, 16, 16, 32, 32), blocks=VGG16_BLOCKS) -> VggParams:
    """A random (He-initialised, numpy generator of ``seed``) network of the VGG shape with other
    widths; for tests and demos."""
    if len(widths) != len(blocks):
        raise ValueError(f"one width per block: {len(blocks)} blocks, got {len(widths)} widths")
    rng = np.random.default_rng(seed)
    convs = []
    cin = 3
    for width, n in zip(widths, blocks):
        for _ in range(n):
            std = np.sqrt(2.0 / (9 * cin))
            w = (rng.standard_normal((3, 3, cin, width)) * std).astype(np.float32)
            convs.append((jnp.asarray(w), jnp.full((width,), 0.01, jnp.float32)))
            cin = width
    return _group(convs, blocks)


def preprocess(rgb) -> jnp.ndarray:
    """RGB 0-255 ``[..., 3]`` -> BGR minus the ImageNet mean, float32."""
    x = jnp.asarray(rgb, jnp.float32)[..., ::-1]
    return x - jnp.asarray(VGG_MEAN_BGR, jnp.float32)


def conv3x3_relu(x, w, b):
    """``[B, H, W, Cin]`` -> ``[B, H, W, Cout]``: 3x3 conv, padding 1, bias, ReLU."""
    y = jax.lax.conv_general_dilated(
        x, w, window_strides=(1, 1), padding=((1, 1), (1, 1)),
        dimension_numbers=("NHWC", "HWIO", "NHWC"))
    return jax.nn.relu(y + b)


def max_pool2(x):
    """2x2 max-pool, stride 2, 'SAME' padding: ``[B, H, W, C]`` -> ``[B, ceil(H/2), ceil(W/2), C]``."""
    return jax.lax.reduce_window(x, -jnp.inf, jax.lax.max, (1, 2, 2, 1), (1, 2, 2, 1), "SAME")


def vgg_conv4_conv5(params: VggParams, x):
    """Preprocessed ``[B, s, s, 3]`` -> (conv4_3 ``[B, m, m, C4]``, conv5_3 ``[B, m5, m5, C5]``)."""
    if len(params.blocks) != 5:
        raise ValueError(f"the VGG forward needs 5 blocks; got {len(params.blocks)}")
    conv4 = None
    for bi, block in enumerate(params.blocks):
        for w, b in block:
            x = conv3x3_relu(x, w, b)
        if bi == 3:
            conv4 = x
        if bi < 4:
            x = max_pool2(x)
    return conv4, x


def feature_size(s: int, pools: int = 3) -> int:
    """Side of conv4_3 (and of the mask) for an ``s x s`` input: three 'SAME' pools (``pools=2``:
    conv3_3's side)."""
    m = s
    for _ in range(pools):
        m = -(-m // 2)
    return m


def vgg_conv3(params: VggParams, rgb):
    """RGB 0-255 ``[B, s, s, 3]`` -> conv3_3 ``[B, s/4, s/4, C3]`` (stride 4): VGG16 cut after its
    third block (the first three blocks of ``params``; the rest is not run)."""
    if len(params.blocks) < 3:
        raise ValueError(f"conv3_3 needs the first 3 VGG blocks; got {len(params.blocks)}")
    x = preprocess(rgb)
    for bi, block in enumerate(params.blocks[:3]):
        for w, b in block:
            x = conv3x3_relu(x, w, b)
        if bi < 2:
            x = max_pool2(x)
    return x


def vgg_features(params: VggParams, rgb):
    """RGB 0-255 ``[B, s, s, 3]`` -> (conv4_3, conv5_3 resized to conv4_3's size), both ``[B, m, m, C]``."""
    c4, c5 = vgg_conv4_conv5(params, preprocess(rgb))
    bsz, m, _, _ = c4.shape
    c5 = jax.image.resize(c5, (bsz, m, m, c5.shape[-1]), method="bilinear")
    return c4, c5
