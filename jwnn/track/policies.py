"""Training policies of the DRASiW tracker: how the memory changes after each frame.

Each policy is a pure function ``(counters, addr, cap, strength) -> counters'``; ``addr [N]`` are
the addresses of the retina at the chosen (best) window.
"""
from __future__ import annotations

import jax.numpy as jnp

from jwnn import ram


def imprint(counters, addr, value: int):
    """Counters that hold ``value`` at the addressed locations and 0 elsewhere (a fresh memory)."""
    hot = (jnp.arange(counters.shape[-1]) == addr[:, None])  # [N, 2**n]
    return jnp.where(hot, value, 0).astype(counters.dtype)


def forget(counters, addr, cap, strength):
    """DRASiW with forgetting (BEWiS rule): addressed +1 up to cap, every other location -1."""
    return ram.forget(counters, addr, cap=cap)


def accumulate(counters, addr, cap, strength):
    """DRASiW without forgetting: addressed +1 up to cap."""
    return ram.train(counters, addr, cap=cap)


def reset(counters, addr, cap, strength):
    """The follower paper: clear the memory and retrain on the best window."""
    return imprint(counters, addr, strength)


def frozen(counters, addr, cap, strength):
    """Train on the first frame only: the memory never changes afterwards."""
    return counters


POLICIES = {"forget": forget, "accumulate": accumulate, "reset": reset, "frozen": frozen}
