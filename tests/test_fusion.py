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


def test_materialize_takes_integers_only():
    with pytest.raises(TypeError, match="integer or bool"):
        materialize(jnp.ones(3))
