"""Feature selection on the first frame (FCNT's "SelCNN", as HIOB uses it).

Per VGG layer, a 3x3 convolution ``C -> 1`` with dropout on its input is regressed to the target
mask (mean squared error, optax Adam, lr 1e-6, 50 steps, weights from a truncated normal of std
1e-7). The significance of channel ``k`` is FCNT's second-order estimate of how much the loss
grows when the channel is set to zero,

    S_k = sum_{x, y} ( -g_k(x, y) f_k(x, y) + 1/2 h_k(x, y) f_k(x, y)^2 ),

with ``g`` the gradient and ``h`` the diagonal of the Hessian of ``L = 1/2 sum (y - t)^2`` with
respect to the features ``f`` (exact for the linear regression: ``h`` is the transposed
convolution of ones with the squared kernel). The ``k`` most significant channels are kept.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax


class SelParams(NamedTuple):
    w: jnp.ndarray  # [3, 3, C, 1]
    b: jnp.ndarray  # [1]


def _conv(x, w):
    """``[B, M, M, C]`` * ``[kh, kw, C, O]`` -> ``[B, M, M, O]``, 'SAME' padding."""
    return jax.lax.conv_general_dilated(
        x, w, (1, 1), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"))


def init_selector(key, channels: int, std: float = 1e-7) -> SelParams:
    w = jax.random.truncated_normal(key, -2.0, 2.0, (3, 3, channels, 1), jnp.float32) * std
    return SelParams(w, jnp.zeros((1,), jnp.float32))


def train_selector(key, feats, target, *, steps: int = 50, lr: float = 1e-6, keep: float = 0.7,
                   init_std: float = 1e-7) -> SelParams:
    """Regress ``feats`` ``[M, M, C]`` to ``target`` ``[M, M]`` for ``steps`` Adam steps (one lax.scan)."""
    if not 0.0 < keep <= 1.0:
        raise ValueError(f"dropout keep probability must be in (0, 1]; got {keep}")
    k_init, k_drop = jax.random.split(key)
    params = init_selector(k_init, feats.shape[-1], init_std)
    opt = optax.adam(lr)

    def loss(p, k):
        drop = jax.random.bernoulli(k, keep, feats.shape).astype(feats.dtype) / keep
        y = _conv((feats * drop)[None], p.w)[0, :, :, 0] + p.b[0]
        return jnp.mean((y - target) ** 2)

    def step(carry, k):
        p, s = carry
        g = jax.grad(loss)(p, k)
        upd, s = opt.update(g, s, p)
        return (optax.apply_updates(p, upd), s), None

    (params, _), _ = jax.lax.scan(step, (params, opt.init(params)), jax.random.split(k_drop, steps))
    return params


def significance(p: SelParams, feats, target):
    """FCNT's per-channel significance ``[C]`` of ``feats`` ``[M, M, C]`` (module docstring)."""
    f = feats[None]
    resid = (_conv(f, p.w) + p.b)[..., 0] - target[None]  # [1, M, M]
    _, vjp = jax.vjp(lambda x: _conv(x, p.w), f)
    g = vjp(resid[..., None])[0]  # [1, M, M, C] dL/df
    _, vjp2 = jax.vjp(lambda x: _conv(x, p.w * p.w), f)
    h = vjp2(jnp.ones_like(resid)[..., None])[0]  # [1, M, M, C] diag d2L/df2
    return jnp.sum(-g * f + 0.5 * h * f * f, axis=(0, 1, 2))


def select_channels(key, feats, target, k: int, **train_kw):
    """Indices ``[k]`` of the ``k`` most significant channels, most significant first."""
    c = feats.shape[-1]
    if not 0 < k <= c:
        raise ValueError(f"cannot keep {k} of {c} channels")
    p = train_selector(key, feats, target, **train_kw)
    return jax.lax.top_k(significance(p, feats, target), k)[1]
