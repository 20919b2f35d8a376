"""A value XLA computes once: a fusion barrier that XLA's CPU backend keeps.

XLA fuses the arithmetic that makes a gather's (or scatter's) indices into the gather's loop, so it
runs again for every element read, in scalar code. Where that arithmetic is more than a few integer
ops it costs more than the reads themselves. Measured on this package's steps, standalone: the
nearest-pixel reads of the paper's 90 x 90 region, read twice a cell side, 0.13 -> 0.06 ms; the
Gregor filter (a pixel's HSV bin, then its table lookup) 0.21 -> 0.07 ms; and, most, the two-class
address maps that every score table of the default reads: its step on a DAVIS clip 3.8-4.2 -> 2.5-2.7
ms.

``jax.lax.optimization_barrier`` does not help: the CPU pipeline removes it before fusion. A
conditional's result is a buffer, so :func:`materialize` passes the value through a ``lax.cond``
whose two branches return it unchanged; the predicate only has to be unknown at compile time (a known
one is folded and the cond inlined). Under ``vmap`` a cond with a batched operand becomes a select,
which XLA fuses again, so :func:`materialize` has its own batching rule: one cond over the whole
batched array (measured: 16 of the default's address maps under ``vmap``, 8.9 ms with the select
against 3.1 ms before the packing used it, and the cond brings them back). :func:`rounded` puts a
float through the same barrier, so that what is added to it is its rounded value in every
compilation (a multiply and an add are otherwise contracted into one fused multiply-add in some).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["ENABLED", "materialize", "rounded"]

ENABLED = True  # False: materialize is the identity, read when a step is traced (experiments/bench_speed.py
# measures what it saves, in one process); part of the key of jwnn.track.tracker.build and of the
# compiled rollout chunks, so a step built under one setting is never reused under the other


def materialize(x):
    """``x`` (an integer or bool array) itself, computed into its own buffer before the ops that read it
    (see the module doc). Both branches of the cond are the identity (the second an exclusive or with
    0: identical branches would be merged and the cond dropped), so the predicate, a value of ``x``
    unknown at compile time, does not change the result."""
    x = jnp.asarray(x)
    if not (jnp.issubdtype(x.dtype, jnp.integer) or x.dtype == jnp.bool_):
        raise TypeError(f"materialize takes integer or bool arrays; got {x.dtype}")
    if not ENABLED or x.size == 0:
        return x
    return _barrier(x)


def rounded(x):
    """``x`` (float32) computed into its own buffer (:func:`materialize` of its bits), so
    that an addition after it adds the rounded value, as numpy does.

    XLA's CPU backend lets LLVM contract a multiply and an add into one fused multiply-add (one
    rounding instead of two), and whether it does depends on how the code around them is fused: the
    same read ``pos + offset * cell`` then fell on the other side of a pixel edge in a ``lax.scan``
    than in a single compiled step (the paper preset on davis_parkour, frame 19: one region row
    81 against 80), and the two paths' boxes parted. With the product made first, every compilation
    floors the same coordinate, the reference's. (With ``ENABLED = False``, a switch for measuring
    the barriers, there is none here either.)"""
    x = jnp.asarray(x, jnp.float32)
    return jax.lax.bitcast_convert_type(materialize(jax.lax.bitcast_convert_type(x, jnp.int32)), jnp.float32)


@jax.custom_batching.custom_vmap
def _barrier(x):
    flag = x.reshape(-1)[0] > 0
    return jax.lax.cond(flag, lambda v: v, lambda v: jax.lax.bitwise_xor(v, jnp.zeros_like(v)), x)


@_barrier.def_vmap
def _barrier_batched(axis_size, in_batched, x):
    """Under ``vmap``: the same barrier over the whole batch (a cond, not a per-lane select)."""
    return _barrier(x), in_batched[0]
