"""Traced programs kept on disk (``jax.export``), beside the compilation cache.

JAX's persistent compilation cache (:mod:`jwnn.cache`) saves XLA's work, but a new process still
traces and lowers a program before the executable is read back, and for the tracker's chunk that
is most of a warm start. :func:`compile` keeps the lowered program itself (serialized StableHLO)
in ``<cache folder>/programs``; a later process reads it back and only lowers a small call of it.

A program is stored under a digest of everything its trace reads: the caller's ``key`` (for a
tracker, :meth:`~jwnn.track.tracker.DRASiWTracker.key`: its config, retina grid, outputs), the
arguments' shapes, dtypes and tree, :data:`jwnn.fusion.ENABLED`, the versions of jax, jaxlib and numpy, JAX's x64 switch and
a digest of jwnn's own source, so an edited or upgraded install never reads a stale program.
Nothing is stored while the compilation cache is off; a program that cannot be exported (a host
callback) or a file that cannot be read is compiled the usual way. Deleting the folder is safe.
"""
from __future__ import annotations

import hashlib
import pickle
from functools import lru_cache
from pathlib import Path
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jwnn import atomic, cache

__all__ = ["Program", "compile", "folder", "signature", "source_digest"]

FORMAT = 1  # bump when what a stored file holds changes


@lru_cache(maxsize=1)
def source_digest() -> str:
    """sha256 of every ``.py`` file of the jwnn package (path and bytes, in sorted order)."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def folder() -> Path | None:
    """Where programs are stored: ``programs`` in the compilation cache's folder (None when it is off)."""
    d = cache.enabled_dir()
    return None if d is None else d / "programs"


def _spec(x):
    return jax.ShapeDtypeStruct(np.shape(x), jax.dtypes.canonicalize_dtype(x.dtype))


def signature(args) -> tuple:
    """``(tree, specs)`` of ``args``: what a compiled program is specialised to (hashable; nothing is
    copied from the device)."""
    leaves, tree = jax.tree.flatten(args)
    return tree, tuple(_spec(x) for x in leaves)


def _digest(key, in_tree, specs) -> str:
    import jaxlib

    from jwnn import fusion

    what = (FORMAT, key, fusion.ENABLED, str(in_tree), [(s.shape, str(s.dtype)) for s in specs], jax.__version__,
            getattr(jaxlib, "__version__", ""), np.__version__, bool(jax.config.jax_enable_x64), source_digest())
    return hashlib.sha256(repr(what).encode()).hexdigest()[:32]


def _export(fn, in_tree, specs):
    """``(serialized program, out tree)`` of ``fn`` over flat arguments of ``specs``."""
    out_tree = []

    def flat(*leaves):
        leaves_out, tree = jax.tree.flatten(fn(*jax.tree.unflatten(in_tree, leaves)))
        out_tree.append(tree)
        return leaves_out

    exported = jax.export.export(jax.jit(flat))(*specs)
    return exported.serialize(), out_tree[0]


def _load(path: Path):
    try:
        stored = pickle.loads(path.read_bytes())
        return jax.export.deserialize(bytearray(stored["program"])), stored["out_tree"]
    except Exception:  # unreadable, truncated or from another layout: compile it again
        return None


def compile(fn: Callable, args: tuple, key) -> Callable:
    """``fn`` compiled for ``args`` (a tuple of pytrees of arrays or ``jax.ShapeDtypeStruct``):
    ``exe(*args) -> fn(*args)``. ``key``: what identifies ``fn``'s trace apart from the arguments'
    shapes (hashable, with a stable ``repr``); a program stored under it is read back instead of
    traced (module doc)."""
    store = folder()
    if store is None:
        return jax.jit(fn).lower(*args).compile()
    in_tree, specs = signature(args)
    path = store / f"{_digest(key, in_tree, specs)}.program"
    loaded = _load(path) if path.is_file() else None
    if loaded is None:
        try:
            program, out_tree = _export(fn, in_tree, specs)
        except Exception:  # not exportable (e.g. a host callback): the usual compilation
            return jax.jit(fn).lower(*args).compile()
        try:
            with atomic.replacing(path) as tmp:
                tmp.write_bytes(pickle.dumps({"program": program, "out_tree": out_tree}))
        except OSError:
            pass  # a read-only cache: this process still uses the program
        loaded = jax.export.deserialize(bytearray(program)), out_tree
    exported, out_tree = loaded
    return Program(jax.jit(exported.call).lower(*specs).compile(), out_tree)


class Program:
    """A stored program, compiled: called with the pytrees it was compiled for, it returns its
    output's pytree (its executable takes and gives the flat arrays)."""

    def __init__(self, executable, out_tree):
        self.executable, self.out_tree = executable, out_tree

    def __call__(self, *args):
        flat = self.executable(*[jnp.asarray(x) for x in jax.tree.leaves(args)])
        return jax.tree.unflatten(self.out_tree, flat)

    def as_text(self) -> str:
        """The compiled module's text (as ``jax.stages.Compiled.as_text``)."""
        return self.executable.as_text()
