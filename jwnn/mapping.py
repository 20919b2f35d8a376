"""n-tuple mappings and the window index tensors built from them.

A mapping is a seeded permutation of the ``S`` retina cells cut into ``N = ceil(S / n)`` tuples of
``n`` cells. When ``n`` does not divide ``S`` the completion policy is explicit:

- ``"wrap"``: the last tuple is completed with the first cells of the permutation again;
- ``"pad0"``: the missing slots read a constant 0 (index ``S``, one past the retina).

Everything here is plain numpy, computed once on the host; the index tensors are constants for the
jit-compiled kernels in :mod:`jwnn.ram`.
"""
from __future__ import annotations

from functools import lru_cache
from typing import NamedTuple

import numpy as np

MAX_TUPLE = 16  # counters are [N, 2**n]; 2**16 locations a RAM is the largest we allow
COMPLETIONS = ("wrap", "pad0")
BIT_ORDERS = ("msb", "lsb")


class Mapping(NamedTuple):
    """An n-tuple mapping. ``cells[j, k]`` is the retina cell read by bit ``k`` of tuple ``j``.

    ``cells`` holds ``size`` (one past the last cell) for ``pad0`` slots. ``weights[k]`` is the
    place value of bit ``k`` in the address (``2**(n-1-k)`` MSB-first, ``2**k`` LSB-first).
    """

    cells: np.ndarray  # [N, n] int32 flat retina cell indices (``size`` = constant 0)
    weights: np.ndarray  # [n] int32 place values
    shape: tuple  # retina shape (h, w) or (h, w, B); cells index its row-major flattening
    n: int
    seed: int
    completion: str
    bit_order: str

    @property
    def size(self) -> int:
        """Number of retina cells S."""
        return int(np.prod(self.shape))

    @property
    def num_rams(self) -> int:
        """Number of RAMs (tuples) N."""
        return int(self.cells.shape[0])

    @property
    def key(self) -> tuple:
        """A hashable description: equal keys give identical mappings."""
        return (tuple(self.shape), self.n, self.seed, self.completion, self.bit_order)


def _check_shape(shape) -> tuple:
    try:
        shape = tuple(int(s) for s in shape)
    except TypeError:
        raise TypeError(f"retina shape must be a tuple of ints like (h, w); got {shape!r}") from None
    if len(shape) not in (1, 2, 3) or any(s < 1 for s in shape):
        raise ValueError(f"retina shape must be 1 to 3 positive sizes (h, w[, bits]); got {shape}")
    return shape


def check_tuple_size(n: int) -> int:
    if not isinstance(n, (int, np.integer)) or isinstance(n, bool):
        raise TypeError(f"tuple size n must be an int; got {type(n).__name__}")
    if n < 1 or n > MAX_TUPLE:
        raise ValueError(f"tuple size n must be in 1..{MAX_TUPLE}; got {n}")
    return int(n)


def place_values(n: int, bit_order: str = "msb") -> np.ndarray:
    """``[n]`` place value of each tuple bit: ``2**(n-1-k)`` (MSB-first) or ``2**k`` (LSB-first)."""
    if bit_order not in BIT_ORDERS:
        raise ValueError(f"bit_order must be one of {BIT_ORDERS}; got {bit_order!r}")
    k = np.arange(n)
    return (2 ** (n - 1 - k) if bit_order == "msb" else 2**k).astype(np.int32)


def make_mapping(
    shape,
    n: int,
    seed: int | None = 0,
    completion: str = "wrap",
    bit_order: str = "msb",
) -> Mapping:
    """A seeded n-tuple mapping over a retina of ``shape`` cells.

    ``seed=None`` gives the identity mapping (cells read in row-major order), which the golden
    vectors of DESIGN.md use.
    """
    shape = _check_shape(shape)
    n = check_tuple_size(n)
    if completion not in COMPLETIONS:
        raise ValueError(f"completion must be one of {COMPLETIONS}; got {completion!r}")
    weights = place_values(n, bit_order)
    size = int(np.prod(shape))
    if size < n:
        raise ValueError(f"retina of {size} cells is smaller than the tuple size n={n}")
    if seed is None:
        perm = np.arange(size)
    else:
        perm = np.random.default_rng(int(seed)).permutation(size)
    num = -(-size // n)
    missing = num * n - size
    if missing:
        fill = perm[:missing] if completion == "wrap" else np.full(missing, size)
        perm = np.concatenate([perm, fill])
    cells = perm.reshape(num, n).astype(np.int32)
    return Mapping(cells, weights, shape, n, -1 if seed is None else int(seed), completion, bit_order)


def window_offsets(region_shape, retina_shape, radius: int, stride: int = 1) -> np.ndarray:
    """``[P]`` flat offsets, in the flattened region, of the retina's top-left cell at each of the
    ``P = (2R+1)^2`` window positions, in row-major order of the displacement (dy, dx)."""
    rh, rw = region_shape[:2]
    bits = int(np.prod(region_shape[2:], dtype=int))
    span = np.arange(2 * radius + 1) * stride  # [2R+1]
    oy, ox = np.meshgrid(span, span, indexing="ij")
    return ((oy * rw + ox) * bits).reshape(-1).astype(np.int64)


def region_shape_for(retina_shape, radius: int, stride: int = 1) -> tuple:
    """Shape of the search region: the retina plus ``R * stride`` cells of margin on every side."""
    m = radius * stride
    return (retina_shape[0] + 2 * m, retina_shape[1] + 2 * m, *retina_shape[2:])


class Window(NamedTuple):
    """Everything the response-map kernel needs about the prediction window (host constants).

    ``index`` is the canonical ``[P, N, n]`` index tensor (see :func:`window_index`). ``words`` is the
    same information factorised for the fast kernel: the region is packed so that one uint32 word
    holds the ``2R+1`` horizontal window positions of a cell, and ``words[k, j, dy]`` is the packed
    word that bit ``k`` of tuple ``j`` reads at vertical displacement ``dy`` (``-1`` -> a zero word).
    """

    index: np.ndarray  # [P, N, n] int32 into the flattened region (+ one trailing zero cell)
    words: np.ndarray | None  # [n, N, 2R+1] int32 into the packed region (+ one zero word), R <= 15
    radius: int
    stride: int
    region_shape: tuple  # (Hr, Wr[, B]) cells of the search region
    retina_shape: tuple

    @property
    def side(self) -> int:
        return 2 * self.radius + 1


MAX_PACKED_RADIUS = 15  # 2R+1 horizontal positions must fit in one uint32 word


def make_window(mapping: Mapping, radius: int, stride: int = 1) -> Window:
    """Build (once, cached) the :class:`Window` of a mapping for radius ``R`` and stride ``s``."""
    return _make_window_cached(mapping.key, radius, stride)


@lru_cache(maxsize=64)
def _make_window_cached(key: tuple, radius: int, stride: int) -> Window:
    index = _window_index_cached(key, radius, stride)
    shape = key[0]  # 2-D or 3-D, checked by window_index
    region = region_shape_for(shape, radius, stride)
    words = None
    if radius <= MAX_PACKED_RADIUS:
        mapping = make_mapping(shape, key[1], None if key[2] < 0 else key[2], key[3], key[4])
        h, w, b = tuple(shape) + (1,) * (3 - len(shape))
        hr = h + 2 * radius * stride
        cells = mapping.cells  # [N, n]
        pad = cells >= mapping.size
        c = np.where(pad, 0, cells)
        y, rem = np.divmod(c, w * b)
        x, bit = np.divmod(rem, b)
        dy = np.arange(2 * radius + 1) * stride  # [2R+1]
        flat = ((y[..., None] + dy) * w + x[..., None]) * b + bit[..., None]  # [N, n, 2R+1]
        flat[pad] = hr * w * b  # the appended zero word
        words = np.ascontiguousarray(np.transpose(flat, (1, 0, 2))).astype(np.int32)
        words.setflags(write=False)
    return Window(index, words, int(radius), int(stride), region, tuple(shape))


def window_index(mapping: Mapping, radius: int, stride: int = 1) -> np.ndarray:
    """The index tensor ``[P, N, n]`` into the flattened search region (plus one trailing 0 cell).

    Entry ``[p, j, k]`` is the region cell that bit ``k`` of tuple ``j`` reads when the retina sits
    at window position ``p``. The region has shape :func:`region_shape_for`; index
    ``prod(region_shape)`` reads the constant 0 appended to it (the ``pad0`` slots).
    """
    return _window_index_cached(mapping.key, radius, stride)


@lru_cache(maxsize=64)
def _window_index_cached(key: tuple, radius: int, stride: int) -> np.ndarray:
    shape, n, seed, completion, bit_order = key
    if len(shape) < 2:
        raise ValueError(f"a prediction window needs a 2-D retina (h, w[, bits]); got shape {shape}")
    if not isinstance(radius, (int, np.integer)) or radius < 0:
        raise ValueError(f"window radius R must be an int >= 0; got {radius!r}")
    if not isinstance(stride, (int, np.integer)) or stride < 1:
        raise ValueError(f"window stride must be an int >= 1; got {stride!r}")
    mapping = make_mapping(shape, n, None if seed < 0 else seed, completion, bit_order)
    region = region_shape_for(shape, radius, stride)
    region_size = int(np.prod(region))
    # where each retina cell (row-major over shape) lies in the region when the window is at p = 0
    grid = np.indices(shape).reshape(len(shape), -1)  # [ndim, S]
    flat0 = np.ravel_multi_index(tuple(grid), region)  # [S]
    flat0 = np.append(flat0, -1)  # the pad0 cell
    base = flat0[mapping.cells]  # [N, n]
    offsets = window_offsets(region, shape, radius, stride)  # [P]
    index = base[None] + offsets[:, None, None]  # [P, N, n]
    index[:, base < 0] = region_size  # pad0 slots read the appended zero
    dtype = np.int32 if region_size < 2**31 else np.int64
    index = index.astype(dtype)
    index.setflags(write=False)
    return index


def make_independent_window(shape, n: int, seeds, radius: int, stride: int = 1, completion: str = "wrap",
                            bit_order: str = "msb") -> Window:
    """A window whose ``P`` positions each have their OWN mapping (seed ``seeds[p]``).

    For 441 independent discriminators (counters ``[P, N, 2**n]``); ``words`` is None, so the
    response map uses the plain gather. With every seed equal it equals :func:`make_window`.
    """
    shape = _check_shape(shape)
    if len(shape) < 2:
        raise ValueError(f"a prediction window needs a 2-D retina (h, w[, bits]); got shape {shape}")
    side = 2 * radius + 1
    seeds = list(seeds)
    if len(seeds) != side * side:
        raise ValueError(f"need one seed per window position ({side * side}); got {len(seeds)}")
    region = region_shape_for(shape, radius, stride)
    region_size = int(np.prod(region))
    grid = np.indices(shape).reshape(len(shape), -1)
    flat0 = np.append(np.ravel_multi_index(tuple(grid), region), -1)
    offsets = window_offsets(region, shape, radius, stride)
    rows = []
    for p, seed in enumerate(seeds):
        base = flat0[make_mapping(shape, n, seed, completion, bit_order).cells]  # [N, n]
        rows.append(np.where(base < 0, region_size, base + offsets[p]))
    index = np.stack(rows).astype(np.int32)
    index.setflags(write=False)
    return Window(index, None, int(radius), int(stride), region, tuple(shape))
