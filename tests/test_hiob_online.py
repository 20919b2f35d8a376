"""Online CNN, its training, and the feature selection: against numpy references / plain autodiff."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from jwnn.baselines.hiob.online import (lax_conv, conv_same, gaussian_target,
                                        init_ocnn, make_trainer, mse)
from jwnn.baselines.hiob.selection import SelParams, select_channels, significance

KEY = jax.random.key(0, impl="rbg")


def _loss(conv, x, w, t):
    return jnp.sum((conv(x, w) - t) ** 2)


_g_fast = jax.jit(jax.grad(lambda x, w, t: _loss(conv_same, x, w, t), argnums=(0, 1)))
_g_ref = jax.jit(jax.grad(lambda x, w, t: _loss(lax_conv, x, w, t), argnums=(0, 1)))


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_conv_same_gradient_matches_autodiff(seed):
    k = 3
    rng = np.random.default_rng(seed)
    x = jnp.asarray(rng.standard_normal((2, 7, 7, 3)), jnp.float32)
    w = jnp.asarray(rng.standard_normal((k, k, 3, 4)), jnp.float32)
    t = jnp.asarray(rng.standard_normal((2, 7, 7, 4)), jnp.float32)
    np.testing.assert_allclose(np.asarray(conv_same(x, w)), np.asarray(lax_conv(x, w)), atol=1e-4)
    for a, b in zip(_g_fast(x, w, t), _g_ref(x, w, t)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-3)


def np_gaussian(m, box, sigma):
    x, y, w, h = box
    out = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            cx, cy = j + 0.5, i + 0.5
            if x <= cx < x + w and y <= cy < y + h:
                out[i, j] = np.exp(-0.5 * ((cx - x - w / 2) / (sigma * w)) ** 2
                                   - 0.5 * ((cy - y - h / 2) / (sigma * h)) ** 2)
    return out


@settings(max_examples=10, deadline=None)
@given(x=st.floats(-3, 10), y=st.floats(-3, 10), w=st.floats(0.5, 8), h=st.floats(0.5, 8),
       sigma=st.sampled_from([0.6, 0.8]))
@example(x=0.0, y=0.0, w=1.0, h=0.5000000000000001, sigma=0.6)  # a box edge that float32 rounds onto a cell centre
def test_gaussian_target_matches_numpy(x, y, w, h, sigma):
    box = np.float32([x, y, w, h])  # the reference sees the box the float32 kernel sees
    got = np.asarray(gaussian_target(12, jnp.asarray(box), sigma))
    np.testing.assert_allclose(got, np_gaussian(12, tuple(box.astype(np.float64)), sigma), atol=2e-5)


M, C = 8, 6
P0 = init_ocnn(KEY, C, hidden=4, init_std=0.1)
TR = make_trainer(lr=1e-2, max_steps=15, min_loss=1e-9, update_steps=2)
FIT_UPDATE = jax.jit(TR.fit_update)


def _data(seed, n):
    rng = np.random.default_rng(seed)
    xs = jnp.asarray(rng.standard_normal((n, M, M, C)), jnp.float32)
    ts = jnp.asarray(rng.random((n, M, M)), jnp.float32)
    return xs, ts


def test_padded_fifo_equals_the_valid_samples_alone():
    """Empty slots (whatever they hold) change nothing: same result as the valid ones alone."""
    xs, ts = _data(1, 5)
    valid = jnp.array([True, False, True, False, False])
    junk = xs.at[1].set(1e3).at[3].set(-7.0)
    p1, _, l1 = FIT_UPDATE(P0, TR.init(P0), junk, ts, valid)
    # the same two samples in other slots, zeros elsewhere (same shapes: no recompilation)
    order = jnp.array([2, 0, 1, 3, 4])
    xs2 = jnp.zeros_like(xs).at[:2].set(xs[jnp.array([2, 0])])
    ts2 = jnp.zeros_like(ts).at[:2].set(ts[jnp.array([2, 0])])
    p2, _, l2 = FIT_UPDATE(P0, TR.init(P0), xs2, ts2, valid[order] | jnp.array([True, True, False, False, False]))
    for a, b in zip(jax.tree_util.tree_leaves(p1), jax.tree_util.tree_leaves(p2)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)
    assert abs(float(l1) - float(l2)) < 1e-5


def test_fit_update_equals_two_plain_adam_steps():
    import optax

    xs, ts = _data(2, 5)
    valid = jnp.array([True, True, True, False, False])
    p, _, _ = FIT_UPDATE(P0, TR.init(P0), xs, ts, valid)
    opt = optax.adam(1e-2)

    @jax.jit
    def reference(q):
        s = opt.init(q)
        batch = lambda q: jnp.mean(jnp.stack([mse(q, xs[i], ts[i]) for i in range(3)]))
        for _ in range(2):
            u, s = opt.update(jax.grad(batch)(q), s, q)
            q = optax.apply_updates(q, u)
        return q

    q = reference(P0)
    for a, b in zip(jax.tree_util.tree_leaves(p), jax.tree_util.tree_leaves(q)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-4, atol=1e-6)


def test_fit_initial_stops_at_min_loss_or_max_steps():
    xs, ts = _data(3, 1)
    first = float(jax.jit(mse)(P0, xs[0], ts[0]))
    tr = make_trainer(lr=1e-2, max_steps=15, min_loss=first * 0.999, update_steps=2)
    fit = jax.jit(tr.fit_initial)
    _, _, steps, loss = fit(P0, tr.init(P0), xs[0], ts[0])
    assert 1 <= int(steps) < 15 and float(loss) <= first * 0.999
    # an unreachable target: all 15 steps, loss going down
    far = ts[0] * 100.0
    _, _, steps, loss = fit(P0, tr.init(P0), xs[0], far)
    assert int(steps) == 15 and float(loss) < float(jax.jit(mse)(P0, xs[0], far))


def np_significance(w, b, f, t):
    """FCNT significance for a 3x3 'SAME' linear regression, plain loops over the taps."""
    m, _, c = f.shape
    fp = np.pad(f, ((1, 1), (1, 1), (0, 0)))
    y = np.zeros((m, m)) + b
    for i in range(3):
        for j in range(3):
            y += fp[i:i + m, j:j + m] @ w[i, j, :, 0]
    r = y - t
    g = np.zeros_like(f)
    h = np.zeros_like(f)
    for p in range(m):
        for q in range(m):
            for i in range(3):
                for j in range(3):
                    a, bb = p + i - 1, q + j - 1  # input cell feeding output (p, q) through tap (i, j)
                    if 0 <= a < m and 0 <= bb < m:
                        g[a, bb] += r[p, q] * w[i, j, :, 0]
                        h[a, bb] += w[i, j, :, 0] ** 2
    return (-g * f + 0.5 * h * f * f).sum(axis=(0, 1))


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_significance_matches_numpy(seed):
    rng = np.random.default_rng(seed)
    f = rng.random((5, 5, 4))
    t = rng.random((5, 5))
    w = rng.standard_normal((3, 3, 4, 1)) * 0.3
    b = np.array([0.1])
    got = np.asarray(jax.jit(significance)(SelParams(jnp.asarray(w, jnp.float32), jnp.asarray(b, jnp.float32)),
                                           jnp.asarray(f, jnp.float32), jnp.asarray(t, jnp.float32)))
    np.testing.assert_allclose(got, np_significance(w, b[0], f, t), rtol=1e-4, atol=1e-5)


def test_selection_keeps_the_informative_channels():
    """Channels that carry the target score above pure noise channels."""
    rng = np.random.default_rng(0)
    t = np.asarray(gaussian_target(10, jnp.array([3.0, 3.0, 4.0, 4.0]), 0.6))
    noise = rng.random((10, 10, 6)) * 0.2
    f = np.concatenate([noise, np.stack([t * 5, t * 3], -1)], -1).astype(np.float32)  # channels 6, 7
    idx = np.asarray(jax.jit(select_channels, static_argnames=("k", "steps", "lr"))(
        KEY, jnp.asarray(f), jnp.asarray(t, jnp.float32), k=2, steps=20, lr=1e-3))
    assert set(idx.tolist()) == {6, 7}
    with pytest.raises(ValueError, match="cannot keep"):
        select_channels(KEY, jnp.asarray(f), jnp.asarray(t), k=9)
