"""Plain numpy / Python references for every numeric kernel of jwnn (loops and dicts, no tricks).

The JAX kernels are tested against these; keep them obviously correct rather than fast.
"""
from __future__ import annotations

import numpy as np


def ref_mapping_cells(size: int, n: int, seed, completion: str) -> list[list[int]]:
    perm = list(range(size)) if seed is None else list(np.random.default_rng(seed).permutation(size))
    tuples = []
    for start in range(0, size, n):
        t = perm[start:start + n]
        while len(t) < n:
            t.append(perm[len(t) - (size - start)] if completion == "wrap" else -1)  # -1: constant 0
        tuples.append(t)
    return tuples


def ref_address(bits_flat, cells_row, msb: bool = True) -> int:
    n = len(cells_row)
    a = 0
    for k, c in enumerate(cells_row):
        bit = 0 if c < 0 or c >= len(bits_flat) else int(bits_flat[c])
        a += bit * (2 ** (n - 1 - k) if msb else 2**k)
    return a


def ref_addresses(bits_flat, cells, msb=True) -> list[int]:
    return [ref_address(bits_flat, row, msb) for row in cells]


def ref_train(mem: dict, addrs) -> dict:
    mem = dict(mem)
    for j, a in enumerate(addrs):
        mem[(j, a)] = mem.get((j, a), 0) + 1
    return mem


def ref_forget(M: np.ndarray, addrs, cap: int) -> np.ndarray:
    out = M.astype(np.int64).copy()
    for j in range(M.shape[0]):
        for a in range(M.shape[1]):
            out[j, a] = min(M[j, a] + 1, cap) if a == addrs[j] else max(int(M[j, a]) - 1, 0)
    return out


def ref_response(M: np.ndarray, addrs, b: int = 0) -> int:
    return sum(1 for j, a in enumerate(addrs) if M[j, a] > b)


def ref_response_map(M, region, cells, retina_shape, radius, stride, msb=True, per_position=False, b=0):
    """Loop over every window position: cut the retina out of the region, address, count (> b)."""
    h, w = retina_shape[:2]
    side = 2 * radius + 1
    out = np.zeros((side, side), np.int64)
    for i in range(side):
        for j in range(side):
            y0, x0 = i * stride, j * stride
            retina = region[y0:y0 + h, x0:x0 + w].reshape(-1)
            p = i * side + j
            mem = M[p] if per_position else M
            cl = cells[p] if per_position else cells
            out[i, j] = ref_response(mem, ref_addresses(retina, cl, msb), b)
    return out


def ref_memories_counts(Ms, region, cells, retina_shape, radius, stride, msb=True, b=0):
    """K memories ``[K, N, L]`` on one region: ``[K, 2R+1, 2R+1]``, each memory's own map."""
    return np.stack([ref_response_map(M, region, cells, retina_shape, radius, stride, msb, b=b) for M in Ms])


def ref_regions_counts(M, regions, cells, retina_shape, radius, stride, msb=True, b=0):
    """R regions against one memory ``[N, L]`` -> ``[R, 2R+1, 2R+1]``, or against each of K memories
    ``[K, N, L]`` -> ``[R, K, 2R+1, 2R+1]``."""
    if M.ndim == 2:
        return np.stack([ref_response_map(M, x, cells, retina_shape, radius, stride, msb, b=b) for x in regions])
    return np.stack([ref_memories_counts(M, x, cells, retina_shape, radius, stride, msb, b) for x in regions])


def ref_bit_table(M, b=0, lanes=32):
    """The bitset of ``M [N, L] > b`` as ``[H, G, lanes]`` uint32 words (bit i of [h, g, l] is
    ``M[g * lanes + l, 32 h + i] > b``; RAMs past N are zero)."""
    num, locs = M.shape
    words = max(locs // 32, 1)
    groups = -(-num // lanes)
    out = np.zeros((words, groups, lanes), np.uint64)
    for j in range(num):
        for a in range(locs):
            if M[j, a] > b:
                out[a // 32, j // lanes, j % lanes] += 1 << (a % 32)
    return out.astype(np.uint32)


def ref_bleach(values: np.ndarray):
    """Linear bleaching loop over levels b = 0, 1, ... on values [C, N]."""
    b = 0
    while True:
        r = (values > b).sum(1)
        srt = np.sort(r)[::-1]
        r1, r2 = srt[0], (srt[1] if len(srt) > 1 else 0)
        if r1 == 0:
            if b > 0:
                b -= 1
                r = (values > b).sum(1)
            break
        if r1 > r2:
            break
        b += 1
    srt = np.sort(r)[::-1]
    r1, r2 = srt[0], (srt[1] if len(srt) > 1 else 0)
    conf = 0.0 if r1 == 0 else 1 - r2 / r1
    return r, b, conf


def ref_mental_image(M: np.ndarray, cells, size: int, msb=True) -> np.ndarray:
    mi = np.zeros(size, np.float64)
    n = len(cells[0])
    for j, row in enumerate(cells):
        for a in range(M.shape[1]):
            if M[j, a] == 0:
                continue
            for k, c in enumerate(row):
                place = 2 ** (n - 1 - k) if msb else 2**k
                if c >= 0 and (a // place) % 2 == 1:
                    mi[c] += M[j, a]
    return mi


def ref_centre_of_mass(img: np.ndarray):
    h, w = img.shape
    tot = img.sum()
    if tot <= 0:
        return h / 2, w / 2
    cy = sum((y + 0.5) * img[y, x] for y in range(h) for x in range(w)) / tot
    cx = sum((x + 0.5) * img[y, x] for y in range(h) for x in range(w)) / tot
    return cy, cx


def ref_gray(v: int) -> int:
    return v ^ (v >> 1)
