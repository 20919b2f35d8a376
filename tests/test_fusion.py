"""jwnn.fusion.materialize: the same values, in their own buffer (a conditional XLA keeps)."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from jwnn.fusion import materialize


@settings(max_examples=30, deadline=None)
@given(st.sampled_from([np.int32, np.uint8, np.int16, np.uint32, np.bool_]).flatmap(
    lambda dt: arrays(dt, st.tuples(st.integers(0, 4), st.integers(1, 5)))))
def test_materialize_returns_its_input(x):
    got = jax.jit(materialize)(jnp.asarray(x))
    assert got.dtype == jnp.asarray(x).dtype and np.array_equal(np.asarray(got), x)


def test_materialize_keeps_a_conditional_and_batches():
    f = jax.jit(lambda x: jnp.take(jnp.arange(10) * 3, materialize(x * 2 % 10)))
    hlo = f.lower(jnp.arange(6, dtype=jnp.int32)).compile().as_text()
    assert "conditional" in hlo  # the cond survives compilation: the indices are a buffer
    x = jnp.arange(12, dtype=jnp.int32).reshape(3, 4)
    assert np.array_equal(np.asarray(jax.vmap(f)(x)), (np.asarray(x) * 2 % 10) * 3)
    batched = jax.jit(jax.vmap(jax.vmap(f))).lower(x.reshape(3, 2, 2)).compile().as_text()
    assert "conditional" in batched  # under vmap (twice) too: one cond over the batch, not a select
    want = (np.asarray(x) * 2 % 10 * 3).reshape(3, 2, 2)
    assert np.array_equal(np.asarray(jax.vmap(jax.vmap(f))(x.reshape(3, 2, 2))), want)


def test_materialize_takes_integers_only():
    with pytest.raises(TypeError, match="integer or bool"):
        materialize(jnp.ones(3))


@pytest.mark.slow
def test_the_switch_makes_it_the_identity_and_a_step_the_same(monkeypatch):
    """``fusion.ENABLED = False`` (what bench_speed compares against): no conditional, the same step;
    the switch is part of the build's key, so each setting has its own build."""
    from jwnn import fusion
    from jwnn.clips import make_dough_clip
    from jwnn.track import TrackerConfig, build

    clip = make_dough_clip(seed=0, n_frames=30)
    cfg = TrackerConfig.paper().replace(radius=3)
    outs, builds = {}, {}
    for on in (True, False):
        monkeypatch.setattr(fusion, "ENABLED", on)
        f = jax.jit(lambda x: jnp.take(jnp.arange(10), materialize(x % 10)))
        assert ("conditional" in f.lower(jnp.arange(4)).compile().as_text()) == on
        trk = build(cfg, (16, 16))
        state = trk.init(clip.frame(0), clip.first_box)
        for i in range(1, 6):
            state, out = trk.step(state, clip.frame(i))
        outs[on] = jax.tree.leaves(out)
        builds[on] = trk
    assert builds[True].step is not builds[False].step
    assert all(np.array_equal(np.asarray(a), np.asarray(b)) for a, b in zip(outs[True], outs[False]))
