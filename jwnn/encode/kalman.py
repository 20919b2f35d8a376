"""Kalman colour filter: pixels near a reference colour that a Kalman filter tracks over frames.

Model: the object's reference colour ``c`` (RGB) is constant up to a random walk, observed with
noise; channels are independent, so the covariance is diagonal and kept as per-channel variances::

    predict:  c^- = c,              P^- = P + process_noise
    bits:     1 where |region - c^-| <= tolerance in every RGB channel
    measure:  z = per-channel median of the pixels marked 1 inside the retina
    update:   K = P^- / (P^- + measurement_noise),  c = c^- + K (z - c^-),  P = (1 - K) P^-

When no retina pixel is marked 1 there is no measurement and the posterior is the prediction
(``c = c^-``, ``P = P^-``). On frame 0 (``init``) ``c`` is the per-channel median of the focus area
(the box with the retina's centre and ``focus`` times its side) and ``P = initial_variance``
(``measurement_noise`` when not given). Variances are in (grey levels)^2.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from jwnn.encode.base import Filter, check_fraction, check_positive, focus_box, prepare, retina_box


class KalmanState(NamedTuple):
    mean: jax.Array  # [3] float32 reference colour (RGB, 0..255), the posterior of the last frame
    var: jax.Array  # [3] float32 per-channel posterior variance (diagonal covariance)


def _order_key(x):
    """float32 -> uint32 whose unsigned order is the float order (sign-flip trick; no NaNs)."""
    u = lax.bitcast_convert_type(jnp.asarray(x, jnp.float32), jnp.uint32)
    return jnp.where((u >> 31) == 1, ~u, u | jnp.uint32(0x80000000))


def _from_order_key(k):
    """Inverse of :func:`_order_key`."""
    u = jnp.where((k >> 31) == 0, ~k, k & jnp.uint32(0x7FFFFFFF))
    return lax.bitcast_convert_type(u, jnp.float32)


def masked_median(values, mask):
    """Per-channel median of the rows of ``values`` ``[P, C]`` where ``mask`` ``[P]`` is True.

    Returns ``([C] float32 median, [] int32 count)``; the median is 0 when the count is 0. For an
    even count it is the mean of the two middle values (as ``numpy.median``). Exact, without a sort:
    the two middle order statistics are found by a 32-step bisection over the order-preserving
    integer keys of the float32 values (10x faster than ``jnp.sort`` on CPU for a 70 x 70 retina).
    """
    values = jnp.asarray(values, jnp.float32)
    mask = jnp.asarray(mask, bool)
    n = jnp.sum(mask).astype(jnp.int32)
    keys = _order_key(values)  # [P, C]
    need = jnp.stack([jnp.maximum((n - 1) // 2, 0), jnp.maximum(n // 2, 0)]) + 1  # [2] ranks (1-based)
    c = values.shape[1]

    def bisect(_, lohi):  # invariant: the wanted key lies in [lo, hi]
        lo, hi = lohi  # [2, C] uint32
        mid = lo + (hi - lo) // 2
        below = jnp.sum((keys[None] <= mid[:, None]) & mask[None, :, None], axis=1)  # [2, C]
        ok = below >= need[:, None]
        return jnp.where(ok, lo, mid + 1), jnp.where(ok, mid, hi)

    lo0 = jnp.zeros((2, c), jnp.uint32)
    hi0 = jnp.full((2, c), 0xFFFFFFFF, jnp.uint32)
    lo, _ = lax.fori_loop(0, 32, bisect, (lo0, hi0))
    med = 0.5 * (_from_order_key(lo[0]) + _from_order_key(lo[1]))  # [C]
    return jnp.where(n > 0, med, 0.0), n


def colour_bits(region, colour, tolerance: float):
    """``[Hr, Wr, 3]`` region, ``[3]`` colour -> ``[Hr, Wr]`` uint8: within ``tolerance`` in every channel."""
    return jnp.all(jnp.abs(region - colour) <= tolerance, axis=-1).astype(jnp.uint8)


def kalman_step(state: KalmanState, region, box, tolerance: float, q: float, r: float):
    """One predict / binarise / measure / update step; returns ``([Hr, Wr] bits, state')``."""
    mean_p = state.mean
    var_p = state.var + jnp.float32(q)  # [3] predicted variance
    bits = colour_bits(region, mean_p, tolerance)  # [Hr, Wr]
    y0, y1, x0, x1 = box
    inner = region[y0:y1, x0:x1].reshape(-1, 3)  # [h*w, 3] retina pixels
    z, n = masked_median(inner, bits[y0:y1, x0:x1].reshape(-1) > 0)
    gain = var_p / (var_p + jnp.float32(r))
    have = n > 0
    mean = jnp.where(have, mean_p + gain * (z - mean_p), mean_p)
    var = jnp.where(have, (1.0 - gain) * var_p, var_p)
    return bits, KalmanState(mean=mean.astype(jnp.float32), var=var.astype(jnp.float32))


def kalman(
    tolerance: float = 40.0,
    process_noise: float = 4.0,
    measurement_noise: float = 64.0,
    initial_variance: float | None = None,
    focus: float = 0.5,
) -> Filter:
    """The Kalman colour filter (see the module docstring).

    tolerance:         half-width of the colour box around the predicted colour, per RGB channel (0..255).
    process_noise:     per-frame variance of the colour random walk (grey levels^2).
    measurement_noise: variance of the median-colour measurement (grey levels^2).
    initial_variance:  variance of the frame-0 reference (default ``measurement_noise``).
    focus:             side of the frame-0 focus area as a fraction (0, 1] of the retina side.
    ``fstate`` is a :class:`KalmanState`; ``bits_per_cell == 1``.
    """
    tolerance = check_positive("tolerance", tolerance, "kalman", allow_zero=True)
    q = check_positive("process_noise", process_noise, "kalman", allow_zero=True)
    r = check_positive("measurement_noise", measurement_noise, "kalman")
    p0 = r if initial_variance is None else check_positive("initial_variance", initial_variance, "kalman")
    focus = check_fraction("focus", focus, "kalman")

    def init(region, geom):
        region, geom = prepare(region, geom, "kalman")
        y0, y1, x0, x1 = focus_box(geom, focus)
        focus_px = region[y0:y1, x0:x1].reshape(-1, 3)  # [fh*fw, 3]
        ref, _ = masked_median(focus_px, jnp.ones(focus_px.shape[0], bool))  # [3]
        return KalmanState(mean=ref.astype(jnp.float32), var=jnp.full((3,), p0, jnp.float32))

    def apply(fstate, region, geom):
        region, geom = prepare(region, geom, "kalman")
        bits, state = kalman_step(fstate, region, retina_box(geom), tolerance, q, r)
        return bits[..., None], state

    return Filter(name="kalman", init=init, apply=apply, bits_per_cell=1, jittable=True)
