"""The two-class memory of the default tracker: the object and its surroundings on one mapping.

Two counter arrays ``[N, 2**n]`` over the same n-tuple mapping: ``obj`` learns the windows the
tracker chooses, ``sur`` the windows around them (a ring at a fixed distance and the strongest
distractor peaks of the response map). Counters are real-valued and forget exponentially: a
training step is ``M <- (1 - rate) M + rate * mean_k onehot(a_k)``, so each RAM's row stays a
frequency distribution over its ``2**n`` addresses (it sums to 1 once trained) and a pattern not
seen for ``1 / rate`` frames fades, the soft form of the papers' bleaching in training.

A window scores ``sum_j T[j, a_j]`` with the score table ``T`` (random ferns read the same way):

- ``vote="ratio"``: ``T = clip(log((obj + eps) / (sur + eps)), -c, c)``, the naive-Bayes log
  likelihood ratio of object against surroundings: RAMs whose address is typical of the object and
  rare around it vote strongly, RAMs that read background inside the box (seen just as often in
  the ring) vote about 0, so only the target's part of the retina counts;
- ``vote="hit"``: ``T = [obj > f] - [sur > f]`` with ``f = floor`` (seen / not seen in each memory,
  the papers' ``counter > 0`` rule applied to both memories), the ablation of counting by value.

Every function is pure; one table lookup serves both memories (the table is built once a frame).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

VOTES = ("ratio", "hit")


class Counters(NamedTuple):
    """The two-class memory's counters (the settings of that memory are :class:`jwnn.track.TwoClass`)."""

    obj: jax.Array  # [N, 2**n] float32 address frequencies of the object windows
    sur: jax.Array  # [N, 2**n] float32 address frequencies of the surroundings windows


def frequencies(addr, locations: int) -> jax.Array:
    """``[N, locations]`` mean one-hot of the addresses ``addr [K, N]`` of ``K`` windows."""
    hot = addr[..., None] == jnp.arange(locations, dtype=addr.dtype)  # [K, N, L]: a compare, no scatter
    return hot.sum(0, dtype=jnp.int32).astype(jnp.float32) / addr.shape[0]  # (a float mean of it is 100x slower on XLA:CPU)


def init(obj_addr, sur_addr, locations: int) -> Counters:
    """A memory trained once: ``obj_addr [K0, N]`` object windows, ``sur_addr [K1, N]`` surroundings."""
    return Counters(frequencies(obj_addr, locations), frequencies(sur_addr, locations))


def learn(memory, addr, rate) -> jax.Array:
    """One forgetting training step of one memory ``[N, L]`` on windows ``addr [K, N]``."""
    return (1.0 - rate) * memory + rate * frequencies(addr, memory.shape[-1])


def update(mem: Counters, obj_addr, sur_addr, rate: float, surround_rate: float) -> Counters:
    """Train the object memory on ``obj_addr [K0, N]`` and the surroundings on ``sur_addr [K1, N]``."""
    return Counters(learn(mem.obj, obj_addr, rate), learn(mem.sur, sur_addr, surround_rate))


def score_table(mem: Counters, vote: str = "ratio", eps: float = 0.01, clip: float = 4.0,
                floor: float = 0.01) -> jax.Array:
    """``[N, 2**n]`` float32 score of every address of every RAM (see the module docstring)."""
    if vote == "ratio":
        return jnp.clip(jnp.log((mem.obj + eps) / (mem.sur + eps)), -clip, clip)
    if vote == "hit":
        return (mem.obj > floor).astype(jnp.float32) - (mem.sur > floor).astype(jnp.float32)
    raise ValueError(f"vote must be one of {VOTES}; got {vote!r}")


SCORE_FRACTION_BITS = 16


def score_bound(vote: str = "ratio", eps: float = 0.01, clip: float = 4.0) -> float:
    """The largest ``|score|`` of :func:`score_table`: 1 for ``hit``; for ``ratio`` the clip, or the
    log ratio of a frequency of 1 against 0, ``log((1 + eps) / eps)``, when that is smaller."""
    return 1.0 if vote == "hit" else min(float(clip), math.log((1.0 + eps) / eps))


def score_scale(num: int, bound: float) -> float:
    """The fixed-point scale of :func:`fixed_scores` for ``num`` RAMs of scores at most ``bound``
    (:func:`score_bound`): ``2**16`` (a step of 1.5e-5), or the largest power of two below it for
    which the sum of ``num`` scores cannot overflow int32."""
    bound = num * max(float(bound), 1.0)
    bits = SCORE_FRACTION_BITS
    while bits > 0 and bound * 2.0 ** bits >= 2.0 ** 31:
        bits -= 1
    return 2.0 ** bits


def fixed_scores(table, scale: float) -> jax.Array:
    """``table`` in fixed point: ``round(table * scale)`` as int32.

    A window's score is the sum of its RAMs' scores. Summed as integers it is exact, in any order,
    so every compilation of the step gives the same score map: the single clip's step, its
    ``lax.scan`` and the ``vmap`` over 2, 4 or 16 clips. In float32 XLA reduced the RAM axis in an
    order that changes with the batch: the default's map on davis_blackswan's frame 1 differed in
    141 of its 289 positions (up to 3.6e-7) under a ``vmap`` of 4 clips, and the boxes parted. The
    integer sum is also the faster one on this CPU (a float reduce is not vectorised, as that would
    reorder it)."""
    return jnp.round(jnp.asarray(table, jnp.float32) * jnp.float32(scale)).astype(jnp.int32)


def from_fixed(values, scale: float) -> jax.Array:
    """Fixed-point ``values`` (sums of :func:`fixed_scores`) back to float32 scores."""
    return values.astype(jnp.float32) * jnp.float32(1.0 / scale)


__all__ = ["Counters", "VOTES", "SCORE_FRACTION_BITS", "frequencies", "init", "learn", "update", "score_table",
           "score_bound", "score_scale", "fixed_scores", "from_fixed"]
