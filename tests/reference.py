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


def ref_pack_region(region, retina_shape, radius: int, stride: int) -> np.ndarray:
    """``[(Hr + 1) * w * B]`` words: word ``(y, x, b)`` has bit ``dx`` = ``region[y, x + dx * stride, b]``
    for ``dx < 2R+1``; the last row (``y = Hr``) is zero."""
    region = region.reshape(region.shape[:2] + (-1,))
    hr, _, planes = region.shape
    w = retina_shape[1]
    out = np.zeros((hr + 1, w, planes), np.uint64)
    for y in range(hr):
        for x in range(w):
            for b in range(planes):
                for dx in range(2 * radius + 1):
                    out[y, x, b] += int(region[y, x + dx * stride, b]) << dx
    return out.reshape(-1).astype(np.uint32)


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


def ref_back_project(values: np.ndarray, cells, size: int) -> np.ndarray:
    """For every retina cell the sum of ``values [N * n]`` (flat ``j * n + k``) over the slots reading it."""
    out = np.zeros(size, np.float64)
    n = len(cells[0])
    for j, row in enumerate(cells):
        for k, c in enumerate(row):
            if c >= 0:
                out[c] += values[j * n + k]
    return out


def ref_support_image(votes: np.ndarray, cells, shape) -> np.ndarray:
    """``[h, w]`` mean vote of the slots reading each cell (bit planes together), 0 where none does."""
    size = int(np.prod(shape))
    n = len(cells[0])
    total = ref_back_project(np.repeat(np.asarray(votes, np.float64), n), cells, size).reshape(shape)
    count = ref_back_project(np.ones(len(cells) * n), cells, size).reshape(shape)
    if len(shape) == 3:
        total, count = total.sum(-1), count.sum(-1)
    return np.where(count > 0, total / np.maximum(count, 1), 0.0)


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


def ref_grey32(rgb) -> np.ndarray:
    """Grey in float32 as numpy computes it: each product rounded, then ``(R w0 + G w1) + B w2``."""
    rgb = np.asarray(rgb, np.float32)
    w = [np.float32(v) for v in (0.299, 0.587, 0.114)]
    return (rgb[..., 0] * w[0] + rgb[..., 1] * w[1]) + rgb[..., 2] * w[2]


def ref_fixed_table_map(table, addr, scale) -> np.ndarray:
    """The score map of ``table`` in fixed point: ``round(table * scale)`` summed as integers."""
    fixed = np.round(np.asarray(table, np.float32) * np.float32(scale)).astype(np.int64)
    return ref_table_map(fixed, addr).astype(np.int64)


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


# ----------------------------------------------------------------------------- masks (DAVIS J and F)
def ref_jaccard(a, b) -> float:
    inter = union = 0
    for x, y in zip(np.asarray(a, bool).reshape(-1).tolist(), np.asarray(b, bool).reshape(-1).tolist()):
        inter += x and y
        union += x or y
    return 1.0 if union == 0 else inter / union


def ref_boundary(m) -> list[tuple[int, int]]:
    """Boundary pixels (i, j) as DAVIS defines them: the pixel differs from its east, south or
    south-east neighbour; last row: east only; last column: south only; bottom-right: never."""
    m = np.asarray(m, bool)
    H, W = m.shape
    out = []
    for i in range(H):
        for j in range(W):
            if i == H - 1 and j == W - 1:
                continue
            if j == W - 1:
                nbrs = [(i + 1, j)]
            elif i == H - 1:
                nbrs = [(i, j + 1)]
            else:
                nbrs = [(i, j + 1), (i + 1, j), (i + 1, j + 1)]
            if any(m[a, b] != m[i, j] for a, b in nbrs):
                out.append((i, j))
    return out


def ref_f_measure(pred, gt, bound_th: float = 0.008) -> tuple[float, float, float]:
    """(F, precision, recall): a boundary pixel is matched when the other mask has a boundary pixel
    at Euclidean distance <= r = ceil(bound_th * diagonal)."""
    import math

    H, W = np.asarray(gt).shape
    r = bound_th if bound_th >= 1 else math.ceil(bound_th * math.sqrt(H * H + W * W))
    bp, bg = ref_boundary(pred), ref_boundary(gt)

    def matched(src, dst):  # every pair's distance, in blocks of source pixels (brute force, no morphology)
        if not dst:
            return 0
        s, d = np.array(src), np.array(dst)
        return int(sum(np.any(((s[a:a + 256, None, :] - d[None]) ** 2).sum(-1) <= r * r, axis=1).sum()
                       for a in range(0, len(s), 256)))

    if not bp and not bg:
        p = rc = 1.0
    elif not bp:
        p, rc = 1.0, 0.0
    elif not bg:
        p, rc = 0.0, 1.0
    else:
        p, rc = matched(bp, bg) / len(bp), matched(bg, bp) / len(bg)
    f = 0.0 if p + rc == 0 else 2 * p * rc / (p + rc)
    return f, p, rc


def ref_decay(values) -> float:
    """Mean of DAVIS's first quarter bin minus its last: edges round(1 + k (n-1)/4) - 1, halves up,
    bins [edge_k, edge_{k+1}] inclusive."""
    import math

    n = len(values)
    edges = [math.floor(1 + k * (n - 1) / 4 + 0.5) - 1 for k in range(5)]
    first = [values[t] for t in range(edges[0], edges[1] + 1)]
    last = [values[t] for t in range(edges[3], edges[4] + 1)]
    return sum(first) / len(first) - sum(last) / len(last)


def ref_box_mask(box, H: int, W: int) -> np.ndarray:
    x, y, w, h = (float(v) for v in box)
    out = np.zeros((H, W), bool)
    for i in range(H):
        for j in range(W):
            out[i, j] = x <= j + 0.5 < x + w and y <= i + 0.5 < y + h
    return out


def ref_cell_mask(retina, mental, threshold: float, clean: str) -> np.ndarray:
    h, w = retina.shape
    on = [[retina[u, v] > 0 and mental[u, v] > threshold for v in range(w)] for u in range(h)]

    def at(a, u, v, outside):
        return a[u][v] if 0 <= u < h and 0 <= v < w else outside

    def nbhd(a, u, v, outside):
        return [at(a, u + du, v + dv, outside) for du in (-1, 0, 1) for dv in (-1, 0, 1)]

    def op(a, f, outside):
        return [[f(nbhd(a, u, v, outside)) for v in range(w)] for u in range(h)]

    if clean == "majority":
        on = op(on, lambda n: sum(n) >= 5, False)
    elif clean == "open_close":
        for f, outside in ((all, True), (any, False), (any, False), (all, True)):
            on = op(on, f, outside)
    return np.array(on, bool).reshape(h, w)


def ref_upsample(cells, box, H: int, W: int, mode: str) -> np.ndarray:
    """Per pixel: inside the box by its centre, then the cell under the centre (nearest) or the
    bilinear mix of the four nearest cell centres (clamped at the edges) > 0.5."""
    import math

    a = np.asarray(cells, float)
    h, w = a.shape
    x, y, bw, bh = (float(v) for v in box)
    cw, ch = bw / w, bh / h
    out = np.zeros((H, W), bool)
    clamp = lambda k, n: min(max(k, 0), n - 1)
    for i in range(H):
        for j in range(W):
            px, py = j + 0.5, i + 0.5
            if not (x <= px < x + bw and y <= py < y + bh):
                continue
            cx, cy = (px - x) / cw, (py - y) / ch
            if mode == "nearest":
                out[i, j] = a[clamp(math.floor(cy), h), clamp(math.floor(cx), w)] > 0.5
            else:
                fx, fy = cx - 0.5, cy - 0.5
                v0, u0 = math.floor(fx), math.floor(fy)
                tx, ty = fx - v0, fy - u0
                val = 0.0
                for du, wu in ((0, 1 - ty), (1, ty)):
                    for dv, wv in ((0, 1 - tx), (1, tx)):
                        val += wu * wv * a[clamp(u0 + du, h), clamp(v0 + dv, w)]
                out[i, j] = val > 0.5
    return out


def ref_colour_extent(on, start, shape, margin: int, floor: float, pad: float):
    """Loop reference of tracker.colour_extent: (rows, cols) spanned + pad, and the on-share
    inside the window minus the share in the band of ``margin`` cells around it (clamped)."""
    on = np.asarray(on, bool)
    hr, wr = on.shape
    h, w = shape
    ph, pw = min(h + 2 * margin, hr), min(w + 2 * margin, wr)
    y0 = min(max(start[0] - margin, 0), hr - ph)
    x0 = min(max(start[1] - margin, 0), wr - pw)
    rows = [sum(on[y0 + i, x0 + j] for j in range(pw)) for i in range(ph)]
    cols = [sum(on[y0 + i, x0 + j] for i in range(ph)) for j in range(pw)]

    def span(profile):
        top = max(max(profile), 1)
        kept = [i for i, v in enumerate(profile) if v >= floor * top]
        return float(kept[-1] - kept[0] + 1 + pad) if kept else 0.0

    n_in = on_in = n_out = on_out = 0
    for i in range(ph):
        for j in range(pw):
            y, x = y0 + i, x0 + j
            inside = start[0] <= y < start[0] + h and start[1] <= x < start[1] + w
            if inside:
                n_in += 1
                on_in += on[y, x]
            else:
                n_out += 1
                on_out += on[y, x]
    contrast = on_in / max(n_in, 1) - on_out / max(n_out, 1)
    return np.array([span(rows), span(cols)], np.float32), contrast


# ---------------------------------------------------------------- the weightless head on CNN features (hiob-wnn)


def ref_thermometer_thresholds(feats, levels: int) -> np.ndarray:
    """``[C, L]``: per channel, numpy's quantiles at (l + 1) / (L + 1) of its values."""
    x = np.asarray(feats, np.float64).reshape(-1, feats.shape[-1])
    return np.array([[np.quantile(x[:, c], (l + 1) / (levels + 1)) for l in range(levels)]
                     for c in range(x.shape[1])])


def ref_thermometer(feats, thr) -> np.ndarray:
    """Bit c * L + l of every cell is feats[..., c] > thr[c, l]."""
    f = np.asarray(feats)
    c_n, levels = thr.shape
    out = np.zeros(f.shape[:-1] + (c_n * levels,), bool)
    for idx in np.ndindex(*f.shape[:-1]):
        for c in range(c_n):
            for l in range(levels):
                out[idx + (c * levels + l,)] = f[idx + (c,)] > thr[c, l]
    return out


def ref_cell_addresses(bits, cells, patch: int, msb=True) -> np.ndarray:
    """``[N, m, m]``: the retina of patch x patch cells centred on every cell (zeros beyond the grid)."""
    m = bits.shape[0]
    p = patch // 2
    padded = np.zeros((m + 2 * p, m + 2 * p, bits.shape[2]), np.int64)
    padded[p:p + m, p:p + m] = bits
    out = np.zeros((len(cells), m, m), np.int64)
    for i in range(m):
        for j in range(m):
            out[:, i, j] = ref_addresses(padded[i:i + patch, j:j + patch].reshape(-1), cells, msb)
    return out


def ref_masked_frequencies(addr, cells, locations: int) -> np.ndarray:
    """ref_frequencies of the cells where ``cells`` is True (zeros when none); ``addr [N, m, m]``."""
    kept = np.asarray(addr).reshape(addr.shape[0], -1).T[np.asarray(cells).reshape(-1)]
    return ref_frequencies(kept, locations) if len(kept) else np.zeros((addr.shape[0], locations))


def ref_grid_sample(frame, pos, size, frame_hw, cells, samples: int):
    """Loop reference of jwnn.track.segment.grid_sample (``cells``: an int, a square grid, or rows and columns)."""
    H, W = frame.shape[:2]
    gh, gw = (cells, cells) if isinstance(cells, int) else cells
    out = np.zeros((gh, gw, 3), np.float64)
    inside = np.zeros((gh, gw), bool)
    ch, cw = size[0] / gh, size[1] / gw
    for u in range(gh):
        for v in range(gw):
            acc = np.zeros(3)
            for a in range(samples):
                for b in range(samples):
                    y = int(np.clip(np.floor(pos[0] + (u + (a + 0.5) / samples) * ch), 0, H - 1))
                    x = int(np.clip(np.floor(pos[1] + (v + (b + 0.5) / samples) * cw), 0, W - 1))
                    acc += frame[y, x]
            out[u, v] = acc / samples**2
            cy, cx = pos[0] + (u + 0.5) * ch, pos[1] + (v + 0.5) * cw
            inside[u, v] = 0 <= cy < frame_hw[0] and 0 <= cx < frame_hw[1]
    return out, inside


def ref_hsv_bin(rgb, bins) -> tuple[int, float]:
    """Joint HSV bin of one RGB colour (OpenCV ranges: H in [0, 180), S and V in [0, 256)) by
    colorsys, and the distance of its H, S, V to the nearest bin edge (in bins)."""
    import colorsys

    h, s, v = colorsys.rgb_to_hsv(*(float(c) / 255.0 for c in rgb))
    vals = (h * 180.0, s * 255.0, v * 255.0)
    ranges = (180.0, 256.0, 256.0)
    idx, edge = [], np.inf
    for x, r, n in zip(vals, ranges, bins):
        f = x / r * n
        idx.append(int(min(max(np.floor(f), 0), n - 1)))
        edge = min(edge, abs(f - round(f)))
    return (idx[0] * bins[1] + idx[1]) * bins[2] + idx[2], edge


def ref_open_close(on) -> np.ndarray:
    """3x3 opening then closing of a bool mask (jwnn.track.mask.open_close)."""
    on = np.asarray(on, bool)
    return ref_cell_mask(on.astype(np.float32), np.ones(on.shape, np.float32), 0.0, "open_close")


def ref_segment(obj, rest, bins_idx, inside, threshold: float) -> np.ndarray:
    """The segmenter's mask from the bins ``[h, w, C]`` of the grid's cells (jwnn.track.segment.segment):
    naive Bayes over the C histograms."""
    h, w, _ = bins_idx.shape
    post = np.zeros((h, w))
    for u in range(h):
        for v in range(w):
            po = np.prod([obj[i] for i in bins_idx[u, v]])
            pr = np.prod([rest[i] for i in bins_idx[u, v]])
            post[u, v] = po / (po + pr) if po + pr > 0 else 0.0
    return ref_open_close((post > threshold) & inside)


def ref_density(idx, weight, k: int) -> np.ndarray:
    """Densities of the bins ``idx [..., C]`` counted with ``weight [...]`` (every code of a cell)."""
    idx = np.asarray(idx)
    w = np.broadcast_to(np.asarray(weight, np.float64)[..., None], idx.shape)
    c = np.bincount(idx.ravel(), weights=w.ravel(), minlength=k)
    return c / max(c.sum(), 1.0)
