"""DRASiW memories: dense counter arrays and the pure functions that read and write them.

A discriminator is ``N`` RAMs of ``2**n`` counters, held as one array ``M [N, 2**n]`` (or
``[P, N, 2**n]`` for ``P`` independent discriminators). Every function is pure: training and
forgetting return a new array. Addresses come from :mod:`jwnn.mapping`; the response-map kernels
(every window position at once) are in :mod:`jwnn.packed` and re-exported here.
"""
from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jwnn.mapping import Mapping, check_tuple_size
from jwnn.packed import (BITSET_MAX_N, LANES, ResponseMap, address_map, bit_table, memories_counts, pack_region,
                         packed_counts, regions_counts, response_map, table_map, table_values, window_addresses)

__all__ = ["COUNTER_DTYPES", "Bleached", "addresses", "batch_addresses", "bleach", "best_position", "forget",
           "init_counters", "response", "train", "train_batch",
           # the response-map kernels (jwnn.packed), importable from here too
           "BITSET_MAX_N", "LANES", "ResponseMap", "address_map", "bit_table", "memories_counts", "pack_region",
           "packed_counts", "regions_counts", "response_map", "table_map", "table_values", "window_addresses"]

COUNTER_DTYPES = (jnp.uint8, jnp.uint16, jnp.int32)


def _dtype_max(dtype) -> int:
    return int(jnp.iinfo(dtype).max)


def init_counters(mapping: Mapping, dtype=jnp.int32, discriminators: int | None = None) -> jax.Array:
    """Zero counters ``[N, 2**n]`` (or ``[D, N, 2**n]`` with ``discriminators=D``)."""
    dtype = jnp.dtype(dtype)
    if dtype not in [jnp.dtype(d) for d in COUNTER_DTYPES]:
        raise TypeError(f"counter dtype must be one of uint8, uint16, int32; got {dtype}")
    n = check_tuple_size(mapping.n)
    shape = (mapping.num_rams, 2**n)
    if discriminators is not None:
        shape = (int(discriminators),) + shape
    return jnp.zeros(shape, dtype)


def _check_counters(counters) -> None:
    if not hasattr(counters, "dtype") or not jnp.issubdtype(counters.dtype, jnp.integer):
        raise TypeError(f"counters must be an integer array; got {getattr(counters, 'dtype', type(counters))}")
    if counters.ndim < 2:
        raise ValueError(f"counters must be [N, 2**n] (or batched); got shape {counters.shape}")


def addresses(bits, mapping: Mapping) -> jax.Array:
    """``[N]`` RAM addresses of one binary retina (any shape with ``mapping.size`` cells)."""
    bits = jnp.asarray(bits)
    if bits.size != mapping.size:
        raise ValueError(f"retina has {bits.size} cells; the mapping expects {mapping.size} {mapping.shape}")
    if not (jnp.issubdtype(bits.dtype, jnp.integer) or bits.dtype == jnp.bool_):
        raise TypeError(f"bits must be integer or bool 0/1 values; got dtype {bits.dtype}")
    flat = jnp.concatenate([bits.reshape(-1).astype(jnp.int32), jnp.zeros((1,), jnp.int32)])
    return (flat[mapping.cells] * jnp.asarray(mapping.weights)).sum(-1)  # [N]


def batch_addresses(bits, mapping: Mapping) -> jax.Array:
    """``[B, N]`` addresses of a batch of retinas ``[B, ...]``."""
    bits = jnp.asarray(bits)
    return jax.vmap(lambda b: addresses(b, mapping))(bits.reshape(bits.shape[0], -1))


def _saturate(values, cap, dtype):
    limit = _dtype_max(dtype) if cap is None else min(int(cap), _dtype_max(dtype))
    return jnp.minimum(values, limit)


@partial(jax.jit, static_argnames=("cap",))
def train(counters, addr, cap: int | None = None):
    """DRASiW training: ``M[j, a_j] += 1`` (saturating at ``cap`` or the dtype's maximum)."""
    _check_counters(counters)
    j = jnp.arange(counters.shape[-2])
    cur = counters[..., j, addr].astype(jnp.int32)
    new = _saturate(cur + 1, cap, counters.dtype).astype(counters.dtype)
    return counters.at[..., j, addr].set(new)


@partial(jax.jit, static_argnames=("cap",))
def forget(counters, addr, cap: int):
    """Bleaching in training (BEWiS rule): addressed ``-> min(M+1, cap)``, every other ``-> max(M-1, 0)``."""
    _check_counters(counters)
    m = counters.astype(jnp.int32)
    hit = jax.nn.one_hot(addr, counters.shape[-1], dtype=jnp.bool_)  # [N, 2**n]
    new = jnp.where(hit, jnp.minimum(m + 1, cap), jnp.maximum(m - 1, 0))
    return _saturate(new, None, counters.dtype).astype(counters.dtype)


def train_batch(counters, addr, labels):
    """Train ``C`` class discriminators ``[C, N, 2**n]`` on a batch: ``addr [B, N]``, ``labels [B]``."""
    _check_counters(counters)
    j = jnp.broadcast_to(jnp.arange(addr.shape[1]), addr.shape)  # [B, N]
    c = jnp.broadcast_to(labels[:, None], addr.shape)  # [B, N]
    counts = jnp.zeros(counters.shape, jnp.int32).at[c, j, addr].add(1)
    new = _saturate(counters.astype(jnp.int32) + counts, None, counters.dtype)
    return new.astype(counters.dtype)


def response(counters, addr, threshold: int = 0):
    """``r(x; b) = sum_j [M[j, a_j] > b]`` for one pattern (``[C, N, 2**n]`` counters give ``[C]``)."""
    j = jnp.arange(counters.shape[-2])
    return (counters[..., j, addr] > threshold).sum(-1, dtype=jnp.int32)


def best_position(counts, ties: str = "first"):
    """Argmax of a ``[2R+1, 2R+1]`` map -> ``(dy, dx)`` displacement in steps.

    ``ties="first"`` (DESIGN.md): the first maximum in row-major order. ``ties="centre"``: among
    equal maxima the one nearest the centre (no move), then row-major; a flat map then keeps the
    box still instead of jumping to the top-left corner.
    """
    side = counts.shape[-1]
    radius = side // 2
    key = counts.reshape(-1).astype(jnp.float32)
    if ties == "centre":
        d = jnp.arange(side, dtype=jnp.float32) - radius
        dist2 = (d[:, None] ** 2 + d[None, :] ** 2).reshape(-1)
        key = key - dist2 / (2.0 * radius * radius + 1.0)  # < 1: only breaks ties between integers
    elif ties != "first":
        raise ValueError(f"ties must be 'first' or 'centre'; got {ties!r}")
    flat = jnp.argmax(key)  # argmax returns the first maximum: row-major ties
    return flat // side - radius, flat % side - radius


class Bleached(NamedTuple):
    responses: jax.Array  # [C] responses at the chosen level
    level: jax.Array  # () the bleaching threshold b used
    confidence: jax.Array  # () 1 - r2 / r1


@jax.jit
def bleach(values) -> Bleached:
    """Bleaching at classification time, without a Python loop over levels.

    ``values [C, N]`` are the addressed counter values of each class. Starting at ``b = 0``, ``b``
    is raised until one class leads uniquely; if all responses reach 0 it goes back one level.
    Responses at every candidate level come from the sorted values and a search (the response is
    constant between two distinct counter values), so the result equals the linear loop.
    """
    c, num = values.shape
    v = values.astype(jnp.int32)
    srt = jnp.sort(v, axis=1)  # [C, N]
    cand = jnp.concatenate([jnp.zeros((1,), jnp.int32), jnp.sort(v.reshape(-1))])  # [K] ascending
    # r[c, k] = #{j : v[c, j] > cand[k]}
    r = num - jax.vmap(lambda row: jnp.searchsorted(row, cand, side="right"))(srt)  # [C, K]
    top2 = jax.lax.top_k(r.T, 2)[0] if c > 1 else jnp.stack([r[0], jnp.zeros_like(r[0])], 1)
    r1, r2 = top2[:, 0], top2[:, 1]  # [K]
    unique = r1 > r2
    dead = r1 == 0
    stop = unique | dead
    k = jnp.argmax(stop)  # first stopping candidate (K-th is always dead: nothing exceeds the max)
    back = dead[k] & (k > 0)
    k_used = jnp.where(back, k - 1, k)
    level = jnp.where(back, cand[k] - 1, cand[k])
    resp = r[:, k_used]
    a, b = r1[k_used], r2[k_used]
    conf = jnp.where(a > 0, 1.0 - b / jnp.maximum(a, 1), 0.0)
    return Bleached(resp, level, conf)
