"""The online CNN (HIOB's "oCNN" / consolidator) and its optax training.

selected features ``[M, M, C]`` -> conv 9x9x32 (bias 0.1) -> concatenated ReLU (64 maps) ->
conv 5x5x1 (linear) -> prediction mask ``[M, M]``. Trained with MSE to a Gaussian inside the
target box and optax Adam (one optimiser state per sequence):

* frame 1: up to ``max_steps`` (20) steps, stopping once the loss is <= ``min_loss`` (5e-4); one
  ``lax.while_loop``;
* updates: ``update_steps`` (2) steps on a fixed-size padded batch (the initial sample plus a FIFO
  of the last updated samples) with a validity mask; per-sample gradients in a ``lax.scan`` whose
  ``lax.cond`` skips empty slots, so a half-empty FIFO costs half.
"""
from __future__ import annotations

from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp
import optax


class OcnnParams(NamedTuple):
    w1: jnp.ndarray  # [9, 9, C, 32]
    b1: jnp.ndarray  # [32]
    w2: jnp.ndarray  # [5, 5, 64, 1]
    b2: jnp.ndarray  # [1]


def lax_conv(x, w):
    """SAME NHWC convolution through XLA: the reference the custom-VJP ``conv_same`` is tested against."""
    return jax.lax.conv_general_dilated(
        x, w, (1, 1), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"))


@jax.custom_vjp
def conv_same(x, w):
    """``[B, H, W, Cin]`` * ``[kh, kw, Cin, Cout]`` (odd kh, kw) -> ``[B, H, W, Cout]``, 'SAME'.

    Same values as ``lax.conv_general_dilated``; its gradient is written out because XLA:CPU
    computes the kernel gradient of a large convolution with a slow generic loop (17 s per step
    for the 9x9x768x32 layer at 46x46): here both gradients are forward convolutions (the fast
    path), the kernel gradient with channels and batch swapped, the input gradient with the
    flipped kernel.
    """
    return lax_conv(x, w)


def _conv_fwd(x, w):
    return lax_conv(x, w), (x, w)


def _conv_bwd(res, g):
    x, w = res
    kh, kw, cin, cout = w.shape
    if kh % 2 == 0 or kw % 2 == 0:
        raise ValueError(f"conv_same needs odd kernel sides; got {kh}x{kw}")
    dx = lax_conv(g, jnp.flip(w, (0, 1)).transpose(0, 1, 3, 2))  # [B, H, W, Cin]
    xp = jnp.pad(x, ((0, 0), (kh // 2, kh // 2), (kw // 2, kw // 2), (0, 0)))
    # dw[i, j, c, o] = sum_{b, p} xp[b, p + (i, j), c] g[b, p, o]: a 'VALID' forward convolution
    # with the channels as batch, the batch as the contracted feature and g as an H x W kernel.
    dw = jax.lax.conv_general_dilated(
        xp.transpose(3, 1, 2, 0), g.transpose(1, 2, 0, 3), (1, 1), "VALID",
        dimension_numbers=("NHWC", "HWIO", "NHWC"))  # [Cin, kh, kw, Cout]
    return dx, dw.transpose(1, 2, 0, 3)


conv_same.defvjp(_conv_fwd, _conv_bwd)
_conv = conv_same


def init_ocnn(key, channels: int, *, hidden: int = 32, k1: int = 9, k2: int = 5,
              init_std: float = 1e-7, bias1: float = 0.1) -> OcnnParams:
    """Weights from a truncated normal of std ``init_std``; first bias ``bias1``, second 0."""
    ka, kb = jax.random.split(key)
    tn = jax.random.truncated_normal
    return OcnnParams(
        tn(ka, -2.0, 2.0, (k1, k1, channels, hidden), jnp.float32) * init_std,
        jnp.full((hidden,), bias1, jnp.float32),
        tn(kb, -2.0, 2.0, (k2, k2, 2 * hidden, 1), jnp.float32) * init_std,
        jnp.zeros((1,), jnp.float32),
    )


def ocnn_forward(p: OcnnParams, x):
    """``[B, M, M, C]`` -> ``[B, M, M]``."""
    h = _conv(x, p.w1) + p.b1
    h = jnp.concatenate([jax.nn.relu(h), jax.nn.relu(-h)], axis=-1)  # concatenated ReLU
    return (_conv(h, p.w2) + p.b2)[..., 0]


def gaussian_target(m: int, box, sigma: float):
    """``[m, m]``: a Gaussian centred in ``box`` (x, y, w, h in cell units) with std ``sigma`` times
    the box's width / height, zero at cells whose centre lies outside the box; peak 1."""
    box = jnp.asarray(box, jnp.float32)
    c = jnp.arange(m, dtype=jnp.float32) + 0.5
    x, y, w, h = box[0], box[1], jnp.maximum(box[2], 1e-3), jnp.maximum(box[3], 1e-3)
    gx = jnp.exp(-0.5 * ((c - (x + w / 2)) / (sigma * w)) ** 2) * ((c >= x) & (c < x + w))
    gy = jnp.exp(-0.5 * ((c - (y + h / 2)) / (sigma * h)) ** 2) * ((c >= y) & (c < y + h))
    return gy[:, None] * gx[None, :]


def mse(p: OcnnParams, x, t):
    """Mean squared error of one sample ``x`` ``[M, M, C]`` against ``t`` ``[M, M]``."""
    return jnp.mean((ocnn_forward(p, x[None])[0] - t) ** 2)


class OnlineTrainer(NamedTuple):
    """optax-style pure functions; jit them (the tracker does, once per shape)."""

    init: Callable  # (params) -> opt_state
    fit_initial: Callable  # (params, opt_state, x [M,M,C], t [M,M]) -> (params, opt_state, steps, loss)
    fit_update: Callable  # (params, opt_state, X [K,M,M,C], T [K,M,M], valid [K]) -> (params, opt_state, loss)


def make_trainer(lr: float = 1e-5, max_steps: int = 20, min_loss: float = 5e-4,
                 update_steps: int = 2) -> OnlineTrainer:
    opt = optax.adam(lr)
    vg = jax.value_and_grad(mse)

    def init(params):
        return opt.init(params)

    def fit_initial(params, opt_state, x, t):
        def cond(c):
            _, _, step, _, done = c
            return (step < max_steps) & ~done

        def body(c):
            p, s, step, _, _ = c
            loss, g = vg(p, x, t)
            done = loss <= min_loss
            upd, s2 = opt.update(g, s, p)
            p2 = optax.apply_updates(p, upd)
            keep = lambda a, b: jnp.where(done, a, b)
            p = jax.tree_util.tree_map(keep, p, p2)
            s = jax.tree_util.tree_map(keep, s, s2)
            return p, s, step + jnp.where(done, 0, 1), loss, done

        c0 = (params, opt_state, jnp.int32(0), jnp.float32(jnp.inf), jnp.bool_(False))
        p, s, steps, loss, _ = jax.lax.while_loop(cond, body, c0)
        return p, s, steps, loss

    def batch_grad(p, xs, ts, valid):
        zeros = jax.tree_util.tree_map(jnp.zeros_like, p)

        def one(acc, item):
            x, t, ok = item
            loss, g = jax.lax.cond(ok, lambda: vg(p, x, t), lambda: (jnp.float32(0.0), zeros))
            gsum, lsum = acc
            return (jax.tree_util.tree_map(jnp.add, gsum, g), lsum + loss), None

        (gsum, lsum), _ = jax.lax.scan(one, (zeros, jnp.float32(0.0)), (xs, ts, valid))
        n = jnp.maximum(jnp.sum(valid), 1).astype(jnp.float32)
        return lsum / n, jax.tree_util.tree_map(lambda a: a / n, gsum)

    def fit_update(params, opt_state, xs, ts, valid):
        def step(c, _):
            p, s = c
            loss, g = batch_grad(p, xs, ts, valid)
            upd, s = opt.update(g, s, p)
            return (optax.apply_updates(p, upd), s), loss

        (p, s), losses = jax.lax.scan(step, (params, opt_state), None, length=update_steps)
        return p, s, losses[-1]

    return OnlineTrainer(init, fit_initial, fit_update)
