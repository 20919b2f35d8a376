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


def ref_response_map(M, region, cells, retina_shape, radius, stride, msb=True, per_position=False):
    """Loop over every window position: cut the retina out of the region, address, count."""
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
            out[i, j] = ref_response(mem, ref_addresses(retina, cl, msb))
    return out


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


# ---------------------------------------------------------------- the default tracker's levers


def ref_address_map(region, cells, retina_shape, radius, stride, msb=True) -> np.ndarray:
    """``[N, side, side]``: cut the retina out of the region at every window position, address it."""
    h, w = retina_shape[:2]
    side = 2 * radius + 1
    out = np.zeros((len(cells), side, side), np.int64)
    for i in range(side):
        for j in range(side):
            retina = region[i * stride:i * stride + h, j * stride:j * stride + w].reshape(-1)
            out[:, i, j] = ref_addresses(retina, cells, msb)
    return out


def ref_table_map(table, addr) -> np.ndarray:
    num, side = addr.shape[0], addr.shape[1]
    out = np.zeros((side, side), np.float64)
    for i in range(side):
        for j in range(side):
            out[i, j] = sum(table[r, addr[r, i, j]] for r in range(num))
    return out


def ref_frequencies(addr, locations: int) -> np.ndarray:
    """Mean one-hot of K windows' addresses ``addr [K, N]``."""
    k, num = addr.shape
    out = np.zeros((num, locations))
    for w in range(k):
        for r in range(num):
            out[r, addr[w, r]] += 1.0 / k
    return out


def ref_score_table(obj, sur, vote, eps, clip, floor=0.01) -> np.ndarray:
    out = np.zeros(obj.shape)
    for r in range(obj.shape[0]):
        for a in range(obj.shape[1]):
            if vote == "ratio":
                out[r, a] = min(max(np.log((obj[r, a] + eps) / (sur[r, a] + eps)), -clip), clip)
            else:
                out[r, a] = float(obj[r, a] > floor) - float(sur[r, a] > floor)
    return out


def ref_grey(rgb) -> float:
    return 0.299 * rgb[0] + 0.587 * rgb[1] + 0.114 * rgb[2]


def ref_census(region, planes: int, threshold: float) -> np.ndarray:
    nbrs = [(0, 1), (1, 0), (1, 1), (1, -1), (0, -1), (-1, 0), (-1, -1), (-1, 1)][:planes]
    hr, wr = region.shape[:2]
    out = np.zeros((hr, wr, planes), np.uint8)
    for y in range(hr):
        for x in range(wr):
            g = ref_grey(region[y, x])
            for k, (dy, dx) in enumerate(nbrs):
                yy, xx = min(max(y + dy, 0), hr - 1), min(max(x + dx, 0), wr - 1)
                out[y, x, k] = g > ref_grey(region[yy, xx]) + threshold
    return out


def ref_gradient(region, orientations: int, threshold: float) -> np.ndarray:
    hr, wr = region.shape[:2]
    g = np.array([[ref_grey(region[y, x]) for x in range(wr)] for y in range(hr)])
    at = lambda y, x: g[min(max(y, 0), hr - 1), min(max(x, 0), wr - 1)]
    out = np.zeros((hr, wr, orientations), np.uint8)
    for y in range(hr):
        for x in range(wr):
            gy, gx = 0.5 * (at(y + 1, x) - at(y - 1, x)), 0.5 * (at(y, x + 1) - at(y, x - 1))
            if np.hypot(gx, gy) > threshold:
                theta = np.arctan2(gy, gx) % np.pi
                out[y, x, min(int(theta / np.pi * orientations), orientations - 1)] = 1
    return out
