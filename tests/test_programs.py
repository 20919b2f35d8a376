"""jwnn.programs: traced programs stored beside the compilation cache (jax.export) and read back by a
later call instead of traced again; the same outputs bit for bit; a stale, corrupt or unexportable
program is compiled the usual way."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jwnn import cache, programs
from jwnn.track.rollout import rollout
from helpers import DEFAULT_SMALL, blob_clip, same_outputs


@pytest.fixture
def store(tmp_path):
    """The compilation cache (and so the program store) in a folder of this test's own."""
    before = jax.config.jax_compilation_cache_dir
    cache.enable(tmp_path / "xla")
    yield tmp_path / "xla" / "programs"
    jax.config.update("jax_compilation_cache_dir", before)


def fn(state, x, n):
    """A pytree in, a pytree out, a loop of a traced length."""
    a, b = state
    return {"sum": jax.lax.fori_loop(0, n, lambda i, c: c + x * a, b), "max": jnp.max(x)}, (a + 1, b)


def args():
    return ((jnp.float32(0.5), jnp.zeros(3, jnp.float32)), jnp.arange(3, dtype=jnp.float32), jnp.int32(4))


def test_a_program_is_stored_then_read_back_instead_of_traced(store, monkeypatch):
    want = jax.jit(fn)(*args())
    got = programs.compile(fn, args(), ("fn", 1))(*args())
    assert jax.tree.structure(got) == jax.tree.structure(want)
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want)))
    assert len(list(store.glob("*.program"))) == 1

    def no_trace(*a):
        raise AssertionError("traced again")
    monkeypatch.setattr(programs, "_export", no_trace)  # a second process: read back, not traced
    again = programs.compile(fn, args(), ("fn", 1))(*args())
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(again), jax.tree.leaves(want)))


def test_another_key_shape_or_source_is_another_program(store, monkeypatch):
    programs.compile(fn, args(), ("fn", 1))
    programs.compile(fn, args(), ("fn", 2))
    s, x, n = args()
    programs.compile(fn, ((s[0], jnp.zeros(5, jnp.float32)), jnp.arange(5, dtype=jnp.float32), n), ("fn", 1))
    monkeypatch.setattr(programs, "source_digest", lambda: "edited")
    programs.compile(fn, args(), ("fn", 1))
    assert len(list(store.glob("*.program"))) == 4


def test_a_corrupt_file_is_compiled_again(store):
    programs.compile(fn, args(), ("fn", 1))
    (path,) = store.glob("*.program")
    path.write_bytes(b"not a program")
    out, _ = programs.compile(fn, args(), ("fn", 1))(*args())
    assert np.array_equal(out["sum"], jax.jit(fn)(*args())[0]["sum"])
    assert path.stat().st_size > 100  # written again


def test_with_the_cache_off_nothing_is_stored(tmp_path):
    before = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", None)
    try:
        assert programs.folder() is None
        out, _ = programs.compile(fn, args(), ("fn", 1))(*args())
        assert np.array_equal(out["sum"], jax.jit(fn)(*args())[0]["sum"])
    finally:
        jax.config.update("jax_compilation_cache_dir", before)


def test_a_host_callback_is_compiled_the_usual_way(store):
    def host(x):
        return jax.pure_callback(lambda v: np.asarray(v) * 2, jax.ShapeDtypeStruct(x.shape, x.dtype), x)
    x = jnp.arange(4, dtype=jnp.float32)
    assert np.array_equal(programs.compile(host, (x,), ("host",))(x), x * 2)


@pytest.mark.slow
def test_the_rollout_from_stored_programs_equals_the_rollout_traced(store):
    """The tracker's init, frame-0 output and chunks read back from the store give every output
    and the last state of the traced programs, bit for bit."""
    from jwnn.track import rollout as rollout_module

    clip = blob_clip(T=7, seed=5)
    rollout_module._EXECUTABLES.clear()  # another test in this process may have compiled them already
    rollout_module._SETUPS.clear()
    first = rollout(DEFAULT_SMALL, clip.frames, clip.first_box, chunk=4, streams=False)
    assert len(list(store.glob("*.program"))) >= 3  # init, output, chunk
    rollout_module._EXECUTABLES.clear()
    rollout_module._SETUPS.clear()
    again = rollout(DEFAULT_SMALL, clip.frames, clip.first_box, chunk=4, streams=False)
    same_outputs(first.outputs, again.outputs)
    assert all(np.array_equal(a, b) for a, b in zip(jax.tree.leaves(first.state), jax.tree.leaves(again.state)))
