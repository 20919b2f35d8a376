"""The response-map kernels: every window position of a search region read from DRASiW memories.

The whole ``(2R+1) x (2R+1)`` map is one compiled computation over the n-tuple index tensors of
:class:`jwnn.mapping.Window`: the plain gather (:func:`window_addresses`), the packed kernels
(bitset and gather, below) and, for real-valued memories, the address map and table lookups.
:mod:`jwnn.ram` re-exports every public name here.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jwnn.fusion import materialize
from jwnn.mapping import Window


class ResponseMap(NamedTuple):
    counts: jax.Array  # [2R+1, 2R+1] RAMs answering at each window position
    fraction: jax.Array  # [2R+1, 2R+1] counts / N in [0, 1]


def window_addresses(region_bits, index, weights):
    """``[P, N]`` addresses at every window position: ONE gather over the index tensor ``[P, N, n]``."""
    flat = jnp.concatenate([region_bits.reshape(-1), jnp.zeros((1,), region_bits.dtype)])
    bits = flat.at[index].get(mode="clip")  # [P, N, n] (indices are in range by construction)
    return jnp.einsum("pjk,k->pj", bits.astype(jnp.int32), weights)  # [P, N]


# -- the packed kernels -------------------------------------------------------------------------
#
# The region is packed so one uint32 word holds the 2R+1 horizontal window positions of a cell
# (``pack_region``); ``window.words`` then says which word every tuple bit reads at each vertical
# displacement. Two kernels read the packed words:
#
# - the *bitset* kernel (n <= 8, the tracker's case): the memory is first thresholded into a bitset,
#   ``2**n / 32`` uint32 words per RAM (``bit_table``). A RAM's answer at one position is then bit
#   ``a & 31`` of word ``a >> 5``: the word is chosen by a select tree on the address's top bits and
#   the bit by a variable shift, so the whole map is elementwise vector code reduced in one fused
#   loop, with no per-position gather from the counters. RAMs are grouped ``LANES`` at a time
#   (``[G, ..., LANES]``) so the innermost loop runs over 32 RAMs, the vector axis.
# - the *gather* kernel (any n <= 16): addresses ``[.., N, dy, dx]`` from the packed words, then one
#   flat gather from the counters.
#
# Both take K memories and R regions at once: ``[B, K, N, 2**n]`` counters and ``[B, R, ...]`` regions
# give ``[B, R, K, 2R+1, 2R+1]`` counts (B: a vmapped batch, paired item by item). The packed words
# and addresses are computed once per region and looked up in every memory.

LANES = 32  # RAMs per vector group in the bitset kernel
BITSET_MAX_N = 8  # the select tree picks one of 2**(n-5) words: at most 8 (n <= 8)


def _take(flat, idx):
    """``flat[idx]`` for a 1-D array and in-range indices of any shape (one XLA gather).

    Constant indices are best passed as uint32: XLA's CPU gather clamps every index into range,
    and an unsigned index needs no clamp at 0 (measured: 6 % off the 441-position map)."""
    dn = jax.lax.GatherDimensionNumbers(offset_dims=(), collapsed_slice_dims=(0,), start_index_map=(0,))
    return jax.lax.gather(flat, idx[..., None], dn, (1,), mode=jax.lax.GatherScatterMode.PROMISE_IN_BOUNDS)


def pack_region(region_bits, window: Window):
    """Pack regions so one uint32 holds the ``2R+1`` horizontal positions of a retina cell.

    ``packed[y, x, b] = sum_dx bits[y, x + dx * s, b] << dx`` for the retina's ``w`` columns, plus one
    zero row at the bottom (the word ``window.words`` uses for ``pad0`` slots). ``region_bits``:
    ``window.region_shape`` or ``[M, *window.region_shape]``; returns ``[(Hr + 1) * w * B]`` or
    ``[M, (Hr + 1) * w * B]`` words.

    ``2R+1`` shifted ORs of column slices, computed into their own buffer (:func:`jwnn.fusion.materialize`):
    fused into the gather that reads the words, they would run again for every word read. (The
    packing was a float32 matrix product before, which XLA also kept apart; in the step the product
    cost more: measured on the 441-position map at 70 x 70, 0.05-0.1 ms of about 0.35-0.45.)
    """
    hr, wr = window.region_shape[:2]
    single = region_bits.ndim == len(window.region_shape)
    planes = int(np.prod(window.region_shape[2:], dtype=int))
    w, s = window.retina_shape[1], window.stride
    bits = region_bits.reshape((-1, hr, wr, planes)).astype(jnp.uint32)  # [M, Hr, Wr, B]
    bits = jnp.pad(bits, ((0, 0), (0, 1), (0, 0), (0, 0)))  # [M, Hr+1, Wr, B]: the zero row
    packed = None
    for dx in range(window.side):
        part = bits[:, :, dx * s: dx * s + w, :] << dx  # [M, Hr+1, w, B]
        packed = part if packed is None else packed | part
    packed = materialize(packed.reshape(bits.shape[0], -1))  # [M, (Hr+1)*w*B]
    return packed[0] if single else packed


def _lane_words(window: Window) -> np.ndarray:
    """``window.words [n, N, dy]`` -> ``[n, G, dy, LANES]``, RAMs padded to ``G * LANES`` with the zero word."""
    words = np.asarray(window.words)
    n, num, side = words.shape
    groups = -(-num // LANES)
    zero = window.region_shape[0] * window.retina_shape[1] * int(np.prod(window.region_shape[2:], dtype=int))
    out = np.full((n, groups * LANES, side), zero, np.int32)
    out[:, :num] = words
    return np.ascontiguousarray(out.reshape(n, groups, LANES, side).transpose(0, 1, 3, 2))


def bit_table(counters, threshold=0):
    """Thresholded bitset of counters ``[..., N, 2**n]`` -> ``[..., H, G, LANES]`` uint32, ``H = max(2**n / 32, 1)``.

    Bit ``i`` of word ``[h, g, l]`` is ``counters[g * LANES + l, 32 * h + i] > threshold``; RAMs past
    ``N`` (padding to ``G * LANES``) are all zero.
    """
    *lead, num, locs = counters.shape
    batch = int(np.prod(lead, dtype=int))
    hit = (counters > threshold).reshape(batch, num, locs)  # [M, N, L]
    if locs >= 32:
        # 4 hit bytes per uint32, then a multiply gathers the bytes' low bits into a nibble
        quads = jax.lax.bitcast_convert_type(hit.astype(jnp.uint8).reshape(batch, num, locs // 4, 4), jnp.uint32)
        nib = ((quads * jnp.uint32(0x00204081)) >> 21) & 15  # [M, N, L/4] bits 0..3 = bytes 0..3
        shifts = 4 * jnp.arange(8, dtype=jnp.uint32)
        table = (nib.reshape(batch, num, locs // 32, 8) << shifts).sum(-1, dtype=jnp.uint32)  # [M, N, H]
    else:
        table = (hit.astype(jnp.uint32) << jnp.arange(locs, dtype=jnp.uint32)).sum(-1, dtype=jnp.uint32)[..., None]
    words_per = table.shape[-1]
    groups = -(-num // LANES)
    # transpose to [M, H, G, LANES] with one gather (XLA then keeps the table as its own buffer
    # instead of recomputing it inside the kernel for every position)
    perm = np.full((batch, words_per, groups * LANES), batch * num * words_per, np.int32)
    m, h, j = np.meshgrid(np.arange(batch), np.arange(words_per), np.arange(num), indexing="ij")
    perm[:, :, :num] = (m * num + j) * words_per + h
    flat = jnp.concatenate([table.reshape(-1), jnp.zeros((1,), jnp.uint32)])
    return _take(flat, jnp.asarray(perm.reshape(batch, words_per, groups, LANES).astype(np.uint32))).reshape(
        (*lead, words_per, groups, LANES))


def _bitset_counts(tables, words, places):
    """``tables [B, K, H, G, LANES]`` and lane words ``[B, R, n, G, dy, LANES]`` -> ``[B, R, K, dy, dx]`` counts."""
    side = words.shape[-2]
    dxs = jnp.arange(side, dtype=jnp.uint32)[:, None]  # [dx, 1]

    def bit(k):  # [B, R, 1, G, dy, dx, LANES] bit k of every tuple at every position
        return (words[:, :, None, k, :, :, None, :] >> dxs) & 1

    low = None  # [B, R, 1, G, dy, dx, LANES] address bits below 5: the bit within a word
    for k, p in enumerate(places):
        if p < 5:
            t = bit(k) << p
            low = t if low is None else low | t
    if low is None:
        low = jnp.zeros((), jnp.uint32)
    cands = [tables[:, None, :, h, :, None, None, :] for h in range(tables.shape[2])]  # [B, 1, K, G, 1, 1, LANES]
    for k in sorted((k for k, p in enumerate(places) if p >= 5), key=lambda k: places[k]):
        sel = bit(k) != 0  # lowest word-index bit first: pairs (2i, 2i+1) differ in it
        cands = [jnp.where(sel, cands[2 * i + 1], cands[2 * i]) for i in range(len(cands) // 2)]
    hit = (cands[0] >> low) & 1  # [B, R, K, G, dy, dx, LANES]
    return hit.astype(jnp.int32).sum((3, 6))  # [B, R, K, dy, dx]


def _gather_counts(counters, words, places, threshold):
    """``counters [Bc, K, N, L]`` and words ``[B, R, n, N, dy]`` -> ``[B, R, K, dy, dx]`` counts."""
    side = words.shape[-1]
    bc, k, num, locs = counters.shape
    dxs = jnp.arange(side, dtype=jnp.uint32)
    addr = None
    for i, p in enumerate(places):  # static unroll over the n bits of a tuple
        term = ((words[:, :, i, :, :, None] >> dxs) & 1).astype(jnp.int32) << p  # [B, R, N, dy, dx]
        addr = term if addr is None else addr | term
    mem = (jnp.arange(bc, dtype=jnp.int32)[:, None, None] * k + jnp.arange(k, dtype=jnp.int32)) * num  # [Bc, 1, K]
    offs = (mem[..., None] + jnp.arange(num, dtype=jnp.int32)) * locs  # [Bc, 1, K, N]
    vals = _take(counters.reshape(-1), addr[:, :, None] + offs[..., None, None])  # [B, R, K, N, dy, dx]
    return (vals > threshold).sum(3, dtype=jnp.int32)


def _counts(counters, regions, window: Window, places: tuple, threshold):
    """``counters [Bc, K, N, 2**n]`` x ``regions [Br, R, *region_shape]`` -> ``[B, R, K, dy, dx]`` counts.

    ``Bc`` and ``Br`` are equal or 1 (broadcast). Everything is flat gathers with the batch folded
    into the indices, which XLA runs much faster than gathers with batching dimensions.
    """
    br, r = regions.shape[:2]
    packed = pack_region(regions.reshape((br * r,) + tuple(window.region_shape)), window)  # [Br*R, Lp]
    length = packed.shape[1]
    n = len(places)
    fast = n <= BITSET_MAX_N
    base = _lane_words(window) if fast else np.asarray(window.words)  # [n, G, dy, LANES] | [n, N, dy]
    item = (np.arange(br * r, dtype=np.int32) * length).reshape((br, r) + (1,) * base.ndim)
    words = _take(packed.reshape(-1), jnp.asarray((base + item).astype(np.uint32)))  # [Br, R, n, ...] (constant)
    if fast:
        return _bitset_counts(bit_table(counters, threshold), words, places)
    return _gather_counts(counters, words, places, threshold)


def _places(weights) -> tuple:
    return tuple(int(v).bit_length() - 1 for v in np.asarray(weights))


def _check_packed(window: Window, num: int) -> None:
    if window.words is None:
        raise ValueError("the packed kernels need a shared-mapping window with R <= 15 (window.words)")
    if num != window.words.shape[1]:
        raise ValueError(f"counters have {num} RAMs; the window's mapping has {window.words.shape[1]}")


def _batched_counts(window: Window, places: tuple, threshold):
    """``f(counters [K, N, L], regions [R, ...]) -> [R, K, dy, dx]``.

    Under ``jax.vmap`` the batch runs as a compiled loop over its items (``lax.map``): each item's
    working set (packed words, one bitset or memory) then stays in cache, which on a CPU is several
    times faster than one kernel over the whole batch at once (measured: 32 items, 8 vs 46 ms).
    """

    def one(c, x):
        return _counts(c[None], x[None], window, places, threshold)[0]

    @jax.custom_batching.custom_vmap
    def counts(c, x):
        return one(c, x)

    @counts.def_vmap
    def _rule(axis_size, in_batched, c, x):
        c_batched, x_batched = in_batched
        if c_batched and x_batched:
            return jax.lax.map(lambda cx: one(*cx), (c, x)), True
        if c_batched:
            return jax.lax.map(lambda ci: one(ci, x), c), True
        return jax.lax.map(lambda xi: one(c, xi), x), True

    return counts


def packed_counts(counters, region_bits, window: Window, weights, threshold=0):
    """``[2R+1, 2R+1]`` counts of one memory ``[N, 2**n]`` on one region, with the packed kernel."""
    _check_packed(window, counters.shape[-2])
    f = _batched_counts(window, _places(weights), threshold)
    return f(counters[None], region_bits[None])[0, 0]


def memories_counts(counters, region_bits, window: Window, weights, threshold=0):
    """``[K, 2R+1, 2R+1]`` counts of K memories ``[K, N, 2**n]`` on ONE region (same mapping).

    One compiled kernel: the packed words (and, for n > 8, the addresses) are computed once and
    looked up in all K memories (e.g. an object memory and a surroundings memory).
    """
    if counters.ndim != 3:
        raise ValueError(f"memories_counts takes counters [K, N, 2**n]; got shape {counters.shape}")
    if tuple(region_bits.shape) != tuple(window.region_shape):
        raise ValueError(f"region bits have shape {tuple(region_bits.shape)}; the window expects {window.region_shape}")
    _check_packed(window, counters.shape[-2])
    return _batched_counts(window, _places(weights), threshold)(counters, region_bits[None])[0]


def regions_counts(counters, regions, window: Window, weights, threshold=0):
    """Counts of R regions ``[R, *region_shape]`` (e.g. scales) against one memory ``[N, 2**n]``
    (-> ``[R, 2R+1, 2R+1]``) or against each of K memories ``[K, N, 2**n]`` (-> ``[R, K, 2R+1, 2R+1]``).

    One compiled kernel for every (region, memory) pair.
    """
    if tuple(regions.shape[1:]) != tuple(window.region_shape):
        raise ValueError(f"regions have shape {tuple(regions.shape)}; expected [R, *{window.region_shape}]")
    if counters.ndim not in (2, 3):
        raise ValueError(f"counters must be [N, 2**n] or [K, N, 2**n]; got shape {counters.shape}")
    _check_packed(window, counters.shape[-2])
    f = _batched_counts(window, _places(weights), threshold)
    if counters.ndim == 2:
        return f(counters[None], regions)[:, 0]
    return f(counters, regions)


def response_map(counters, region_bits, window: Window, weights, threshold=0, method: str = "auto") -> ResponseMap:
    """The response of every window position, as one compiled gather/sum.

    ``counters``: ``[N, 2**n]`` (one memory shared by all positions) or ``[P, N, 2**n]``
    (independent discriminators, ``window.index`` then holds each position's own mapping);
    ``region_bits``: the binarised search region, shape ``window.region_shape``; ``window``:
    :func:`jwnn.mapping.make_window`; ``weights``: the mapping's place values ``[n]`` (host ints).
    ``method``: ``"packed"`` (fast, shared memory, R <= 15: the bitset kernel for n <= 8, the packed
    gather for larger n; see :func:`memories_counts` / :func:`regions_counts` for several maps in
    one kernel), ``"gather"`` (the plain index tensor, the reference) or ``"auto"``.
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



# ----------------------------------------------------------------------------------------------
# real-valued memories: the address of every RAM at every window position, and table lookups


def address_map(region_bits, window: Window, weights, method: str = "auto") -> jax.Array:
    """``[N, 2R+1, 2R+1]`` address of every RAM at every window position (the packed kernel's addresses).

    ``addr[j, dy, dx]`` is the address tuple ``j`` reads when the retina sits at displacement
    ``(dy - R, dx - R)`` steps; it equals ``window_addresses(region_bits, window.index, weights)``
    reshaped. With these, any number of memories (or score tables) are read with one flat gather
    each, and the windows a tracker trains on (the best one, a ring of surroundings, distractor
    peaks) are slices of the same array: no second address computation.

    ``method``: ``"bytes"`` (n <= 8: uint8 addresses, four positions built in one uint32,
    :func:`_byte_addresses`), ``"bits"`` (int32, bit by bit: the reference, and n > 8) or
    ``"auto"`` (bytes where they fit).
    """
    if tuple(region_bits.shape) != tuple(window.region_shape):
        raise ValueError(f"region bits have shape {tuple(region_bits.shape)}; the window expects {window.region_shape}")
    if window.words is None:
        raise ValueError("address_map needs a shared-mapping window with R <= 15 (window.words)")
    packed = pack_region(region_bits, window)  # [L] words, one per (cell, bit) plus the zero word
    words = _take(packed, jnp.asarray(window.words.astype(np.uint32)))  # [n, N, dy] packed words of every tuple bit
    places = [int(w).bit_length() - 1 for w in np.asarray(weights)]  # where each tuple bit goes in the address
    if method == "auto":
        method = "bytes" if len(places) <= 8 else "bits"
    if method == "bytes":
        if len(places) > 8:
            raise ValueError(f"byte addresses need n <= 8; got n = {len(places)}")
        return _byte_addresses(words, places, window.side)
    if method != "bits":
        raise ValueError(f"method must be 'auto', 'bytes' or 'bits'; got {method!r}")
    dxs = jnp.arange(window.side, dtype=jnp.uint32)
    addr = None
    for k, place in enumerate(places):  # static unroll over the n bits of a tuple
        term = ((words[k, :, :, None] >> dxs) & 1).astype(jnp.int32) << place  # [N, dy, dx]
        addr = term if addr is None else addr | term
    return materialize(addr)  # once, vectorised: each gather that reads it would recompute it per element


_SPREAD = 0x00204081  # (nibble * _SPREAD) & _BYTE_LOWS puts bit i of a nibble at bit 8 i: the four shifted
_BYTE_LOWS = 0x01010101  # copies (by 0, 7, 14, 21) do not overlap, so the product has no carries


def _byte_addresses(words, places, side: int):
    """``[N, side, side]`` uint8 addresses (n <= 8) from the packed words ``[n, N, dy]`` of
    :func:`address_map`, four window positions at a time (SWAR): the nibble of positions
    ``4g .. 4g + 3`` of each tuple bit is spread to the four bytes of one uint32, at the bit's place
    in the address, so a word holds four whole addresses: 6 ops a tuple bit for four addresses
    against 4 for each one bit by bit, and a quarter of the bytes written (measured: the default
    tracker's 289-position map 1.15-1.25x faster, ``bench_core.py``'s ``two_class_map_speedup``)."""
    groups = -(-side // 4)
    shifts = jnp.arange(groups, dtype=jnp.uint32) * 4
    acc = None
    for k, place in enumerate(places):  # static unroll over the n bits of a tuple
        nibble = (words[k, :, :, None] >> shifts) & 0xF  # [N, dy, groups]
        term = ((nibble * jnp.uint32(_SPREAD)) & jnp.uint32(_BYTE_LOWS)) << place
        acc = term if acc is None else acc | term
    acc = materialize(acc)  # [N, dy, groups]: four addresses a word, little-endian (position 4g in the low byte)
    num, dys = acc.shape[:2]
    return jax.lax.bitcast_convert_type(acc, jnp.uint8).reshape(num, dys, 4 * groups)[:, :, :side]


def table_map(table, addr) -> jax.Array:
    """``[2R+1, 2R+1]`` sum over RAMs of ``table[j, addr[j, dy, dx]]``: one flat gather.

    ``table [N, 2**n]`` holds any per-address value (a score, a log ratio of two memories, the
    0/1 of ``counters > b``, which makes this the plain response map). An integer table's sum is
    exact, so every compilation gives the same map; a float table's is rounded in the order XLA
    reduces the RAM axis, which depends on the shapes around it (under ``vmap`` it changes with the
    batch). The two-class tracker reads its scores in fixed point for that reason
    (:func:`jwnn.track.memory.fixed_scores`).
    """
    return table_values(table, addr).sum(0)


def table_values(table, addr) -> jax.Array:
    """``table[j, addr[j, ...]]`` for addresses ``addr [N, ...]`` (the values a window reads).

    The addresses must be in ``[0, 2**n)`` (as :func:`address_map` makes them): they are read
    unchecked (one flat gather with uint32 indices, no clamp per read)."""
    num, locs = table.shape
    offs = (jnp.arange(num, dtype=jnp.uint32) * locs).reshape((num,) + (1,) * (addr.ndim - 1))
    return _take(table.reshape(-1), addr.astype(jnp.uint32) + offs)  # addresses are in range by construction
