"""DRASiW memories: dense counter arrays and the pure functions that read and write them.

A discriminator is ``N`` RAMs of ``2**n`` counters, held as one array ``M [N, 2**n]`` (or
``[P, N, 2**n]`` for ``P`` independent discriminators). Every function is pure: training and
forgetting return a new array. Addresses come from :mod:`jwnn.mapping`.
"""
from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jwnn.mapping import Mapping, Window, check_tuple_size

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


class ResponseMap(NamedTuple):
    counts: jax.Array  # [2R+1, 2R+1] RAMs answering at each window position
    fraction: jax.Array  # [2R+1, 2R+1] counts / N in [0, 1]


def window_addresses(region_bits, index, weights):
    """``[P, N]`` addresses at every window position: ONE gather over the index tensor ``[P, N, n]``."""
    flat = jnp.concatenate([region_bits.reshape(-1), jnp.zeros((1,), region_bits.dtype)])
    bits = flat.at[index].get(mode="clip")  # [P, N, n] (indices are in range by construction)
    return jnp.einsum("pjk,k->pj", bits.astype(jnp.int32), weights)  # [P, N]


def pack_region(region_bits, window: Window):
    """Pack the region so one uint32 holds the ``2R+1`` horizontal positions of a retina cell.

    ``packed[y, x, b] = sum_dx bits[y, x + dx * s, b] << dx`` for the retina's ``w`` columns;
    returns the flattened words plus one trailing zero word (the ``pad0`` cell).
    """
    r, s = window.radius, window.stride
    bits = region_bits.reshape(window.region_shape[:2] + (-1,))  # [Hr, Wr, B]
    w = window.retina_shape[1]
    acc = jnp.zeros((bits.shape[0], w, bits.shape[2]), jnp.uint32)
    for dx in range(2 * r + 1):  # static unroll over the 2R+1 columns: one fused elementwise op
        acc = acc | (bits[:, dx * s : dx * s + w].astype(jnp.uint32) << dx)
    return jnp.concatenate([acc.reshape(-1), jnp.zeros((1,), jnp.uint32)])


def _packed_counts(counters, region_bits, window: Window, weights, threshold, counters_batched: bool):
    """``[B, 2R+1, 2R+1]`` response counts of a batch of regions ``[B, ...]`` (explicit batch).

    Everything is flat gathers with the batch folded into the indices, which XLA runs much faster
    than gathers with batching dimensions. ``counters``: ``[B, N, 2**n]`` when ``counters_batched``
    else one shared ``[N, 2**n]``.
    """
    b = region_bits.shape[0]
    packed = jax.vmap(lambda x: pack_region(x, window))(region_bits)  # [B, L] elementwise, no gathers
    length = packed.shape[1]
    idx = jnp.asarray(window.words)[None] + (jnp.arange(b, dtype=jnp.int32) * length)[:, None, None, None]
    words = packed.reshape(-1).at[idx].get(mode="clip")  # [B, n, N, dy]
    dxs = jnp.arange(window.side, dtype=jnp.uint32)
    addr = None
    for k in range(words.shape[1]):  # static unroll over the n bits of a tuple
        place = int(weights[k]).bit_length() - 1
        term = ((words[:, k, :, :, None] >> dxs) & 1).astype(jnp.int32) << place  # [B, N, dy, dx]
        addr = term if addr is None else addr | term
    num, locs = counters.shape[-2], counters.shape[-1]
    offs = (jnp.arange(num, dtype=jnp.int32) * locs)[None, :, None, None]
    if counters_batched:
        offs = offs + (jnp.arange(b, dtype=jnp.int32) * num * locs)[:, None, None, None]
    vals = counters.reshape(-1).at[addr + offs].get(mode="clip")  # [B, N, dy, dx]
    return (vals > threshold).sum(1, dtype=jnp.int32)  # [B, dy, dx]


def packed_counts(counters, region_bits, window: Window, weights, threshold=0):
    """``[2R+1, 2R+1]`` counts with the packed kernel.

    Under ``jax.vmap`` the batch runs as a compiled loop over its items (``lax.map``): each item's
    working set (packed words, addresses, one memory) then stays in cache, which on a CPU is
    several times faster than one wide batched gather over all memories at once.
    """
    weights = tuple(int(v) for v in np.asarray(weights))

    @jax.custom_batching.custom_vmap
    def counts(c, bits):
        return _packed_counts(c, bits[None], window, weights, threshold, False)[0]

    @counts.def_vmap
    def _batched(axis_size, in_batched, c, bits):
        c_batched, bits_batched = in_batched
        if not bits_batched:
            bits = jnp.broadcast_to(bits, (axis_size,) + bits.shape)
        if not c_batched:
            return jax.lax.map(lambda x: _packed_counts(c, x[None], window, weights, threshold, False)[0], bits), True
        one = lambda cx: _packed_counts(cx[0], cx[1][None], window, weights, threshold, False)[0]
        return jax.lax.map(one, (c, bits)), True

    return counts(counters, region_bits)


def response_map(counters, region_bits, window: Window, weights, threshold=0, method: str = "auto") -> ResponseMap:
    """The response of every window position, as one compiled gather/sum.

    ``counters``: ``[N, 2**n]`` (one memory shared by all positions) or ``[P, N, 2**n]``
    (independent discriminators, ``window.index`` then holds each position's own mapping);
    ``region_bits``: the binarised search region, shape ``window.region_shape``; ``window``:
    :func:`jwnn.mapping.make_window`; ``weights``: the mapping's place values ``[n]`` (host ints).
    ``method``: ``"packed"`` (fast, shared memory, R <= 15), ``"gather"`` (the plain index tensor)
    or ``"auto"``.
    """
    if tuple(region_bits.shape) != tuple(window.region_shape):
        raise ValueError(f"region bits have shape {tuple(region_bits.shape)}; the window expects {window.region_shape}")
    weights = np.asarray(weights)
    side = window.side
    num = window.index.shape[1]
    shared = counters.ndim == 2
    if method == "auto":
        method = "packed" if shared and window.words is not None else "gather"
    if method == "packed":
        if not shared or window.words is None:
            raise ValueError("the packed kernel needs shared counters [N, 2**n] and R <= 15")
        counts = packed_counts(counters, region_bits, window, weights, threshold)  # [dy, dx]
    elif method == "gather":
        addr = window_addresses(region_bits, jnp.asarray(window.index), jnp.asarray(weights))  # [P, N]
        j = jnp.arange(num)
        if shared:
            vals = counters[j[None, :], addr]  # [P, N]
        else:
            vals = counters[jnp.arange(addr.shape[0])[:, None], j[None, :], addr]  # [P, N]
        counts = (vals > threshold).sum(-1, dtype=jnp.int32).reshape(side, side)
    else:
        raise ValueError(f"method must be 'auto', 'packed' or 'gather'; got {method!r}")
    return ResponseMap(counts, counts.astype(jnp.float32) / num)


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


# ----------------------------------------------------------------------------------------------
# real-valued memories: the address of every RAM at every window position, and table lookups


def address_map(region_bits, window: Window, weights) -> jax.Array:
    """``[N, 2R+1, 2R+1]`` address of every RAM at every window position (the packed kernel's addresses).

    ``addr[j, dy, dx]`` is the address tuple ``j`` reads when the retina sits at displacement
    ``(dy - R, dx - R)`` steps; it equals ``window_addresses(region_bits, window.index, weights)``
    reshaped. With these, any number of memories (or score tables) are read with one flat gather
    each, and the windows a tracker trains on (the best one, a ring of surroundings, distractor
    peaks) are slices of the same array: no second address computation.
    """
    if tuple(region_bits.shape) != tuple(window.region_shape):
        raise ValueError(f"region bits have shape {tuple(region_bits.shape)}; the window expects {window.region_shape}")
    if window.words is None:
        raise ValueError("address_map needs a shared-mapping window with R <= 15 (window.words)")
    packed = pack_region(region_bits, window)  # [L] words, one per (cell, bit) plus the zero word
    words = packed[jnp.asarray(window.words)]  # [n, N, dy] packed words of every tuple bit
    dxs = jnp.arange(window.side, dtype=jnp.uint32)
    addr = None
    for k, w in enumerate(np.asarray(weights)):  # static unroll over the n bits of a tuple
        place = int(w).bit_length() - 1
        term = ((words[k, :, :, None] >> dxs) & 1).astype(jnp.int32) << place  # [N, dy, dx]
        addr = term if addr is None else addr | term
    return addr


def table_map(table, addr) -> jax.Array:
    """``[2R+1, 2R+1]`` sum over RAMs of ``table[j, addr[j, dy, dx]]``: one flat gather.

    ``table [N, 2**n]`` holds any per-address value (a score, a log ratio of two memories, the
    0/1 of ``counters > b``, which makes this the plain response map).
    """
    return table_values(table, addr).sum(0)


def table_values(table, addr) -> jax.Array:
    """``table[j, addr[j, ...]]`` for addresses ``addr [N, ...]`` (the values a window reads)."""
    num, locs = table.shape
    offs = (jnp.arange(num, dtype=jnp.int32) * locs).reshape((num,) + (1,) * (addr.ndim - 1))
    return table.reshape(-1)[addr + offs]
