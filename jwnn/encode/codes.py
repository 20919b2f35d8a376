"""Integer-to-bits codes: Gray code and thermometer code (pure JAX, jit/vmap friendly).

Bit order is pinned: the returned bit axis is MSB-first (bit 0 of the last axis is the most
significant bit), matching the MSB-first default of the n-tuple addresses (DESIGN.md).
"""
from __future__ import annotations

import jax.numpy as jnp


def gray_code(v):
    """Binary-reflected Gray code ``g = v xor (v >> 1)`` of non-negative integers."""
    v = jnp.asarray(v)
    if not jnp.issubdtype(v.dtype, jnp.integer):
        raise TypeError(f"gray_code takes integers; got dtype {v.dtype}")
    return jnp.bitwise_xor(v, jnp.right_shift(v, 1))


def gray_decode(g, n_bits: int):
    """Inverse of :func:`gray_code` for values of at most ``n_bits`` bits."""
    g = jnp.asarray(g)
    v = g
    shift = 1
    while shift < n_bits:
        v = jnp.bitwise_xor(v, jnp.right_shift(v, shift))
        shift *= 2
    return v


def to_bits(v, n_bits: int):
    """``[...]`` integers -> ``[..., n_bits]`` uint8 bits, MSB first."""
    if n_bits < 1:
        raise ValueError(f"n_bits must be >= 1; got {n_bits}")
    v = jnp.asarray(v)
    shifts = jnp.arange(n_bits - 1, -1, -1, dtype=v.dtype)  # [n_bits] MSB first
    return jnp.right_shift(v[..., None], shifts).astype(jnp.uint8) & 1


def gray_bits(v, n_bits: int):
    """Gray-code integers and unpack them MSB-first into ``[..., n_bits]`` bits."""
    return to_bits(gray_code(v), n_bits)


def quantize(x, levels: int, lo=0.0, hi=255.0):
    """Uniformly quantise values in [lo, hi] to integer levels ``0 .. levels-1``."""
    if levels < 2:
        raise ValueError(f"levels must be >= 2; got {levels}")
    x = jnp.asarray(x, dtype=jnp.float32)
    q = jnp.floor((x - lo) / (hi - lo) * levels)
    return jnp.clip(q, 0, levels - 1).astype(jnp.int32)


def thermometer(x, levels: int, lo=0.0, hi=1.0):
    """Thermometer code: ``[...]`` values -> ``[..., levels]`` uint8 where bit t is ``x > thr_t``.

    The thresholds split [lo, hi] into ``levels + 1`` equal intervals, so a value at ``lo`` is all
    zeros and a value at ``hi`` is all ones.
    """
    if levels < 1:
        raise ValueError(f"levels must be >= 1; got {levels}")
    x = jnp.asarray(x, dtype=jnp.float32)
    thr = lo + (hi - lo) * jnp.arange(1, levels + 1, dtype=jnp.float32) / (levels + 1)  # [levels]
    return (x[..., None] > thr).astype(jnp.uint8)
