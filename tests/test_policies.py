"""The four training policies in a short tracker run: what the memory does after every step.

- frozen: the memory never changes after init;
- reset: a fresh imprint of the best window at every step (strength at its addresses, 0 elsewhere);
- accumulate: +1 at the best window's addresses, capped; never decreases;
- forget: exactly ram.forget (and the numpy reference of the BEWiS rule).
"""
from functools import lru_cache

import numpy as np
import pytest

from jwnn import ram
from jwnn.clips.clip import Clip
from jwnn.mapping import make_mapping
from jwnn.track import TrackerConfig, start
from reference import ref_forget

SMALL = dict(radius=3, max_cells=16, n=4, cap=4, init_repeats=2, filter="otsu")


def flicker_clip(T=10, H=60, W=72, size=14, seed=0):
    """A bright square with dark speckles that change every frame, walking over a dark noisy floor.

    The speckles make the bits of the best window change from frame to frame, so every policy has
    something to do.
    """
    rng = np.random.default_rng(seed)
    y, x = H // 2 - size // 2, W // 2 - size // 2
    frames, boxes = [], []
    for _ in range(T):
        f = rng.integers(0, 50, size=(H, W, 3)).astype(np.uint8)
        tex = rng.integers(190, 255, size=(size, size, 3))
        tex[rng.random((size, size)) < 0.25] = 20  # speckles
        f[y:y + size, x:x + size] = tex
        frames.append(f)
        boxes.append([x, y, size, size])
        y = int(np.clip(y + rng.integers(-2, 3), 0, H - size))
        x = int(np.clip(x + rng.integers(-2, 3), 0, W - size))
    return Clip("flicker", np.stack(frames), np.array(boxes, float))


@lru_cache(maxsize=None)  # one run per (policy, clip seed), shared by the tests (compilation is the cost)
def run(policy, seed=0):
    """Per step: (memory before, best-window addresses, memory after) and the initial memory."""
    clip = flicker_clip(seed=seed)
    cfg = TrackerConfig.paper(**SMALL, policy=policy)
    trk, state = start(cfg, clip.frame(0), clip.first_box)
    mapping = make_mapping(trk.retina, cfg.n, cfg.seed, cfg.completion)
    init = np.asarray(state.counters)
    steps = []
    for i in range(1, len(clip)):
        before = state.counters
        state, out = trk.step(state, clip.frame(i))
        win = np.asarray(out.retina).astype(np.uint8)  # [h, w] bits of the chosen (best) window
        addr = np.asarray(ram.addresses(win, mapping))
        steps.append((np.asarray(before), addr, np.asarray(state.counters)))
    return cfg, init, steps


def strength(cfg):
    return min(cfg.init_repeats, cfg.cap)


def imprint_ref(shape, addr, value):
    m = np.zeros(shape, np.int64)
    m[np.arange(shape[0]), addr] = value
    return m


@pytest.mark.parametrize("policy", ["forget", "reset", "accumulate", "frozen"])
def test_init_is_an_imprint_of_the_first_box(policy):
    cfg, m, steps = run(policy)
    # every RAM holds `strength` at exactly one address and 0 elsewhere
    assert m.shape == (steps[0][1].shape[0], 2 ** cfg.n)
    assert np.all((m == strength(cfg)).sum(axis=1) == 1) and np.all((m == 0).sum(axis=1) == m.shape[1] - 1)
    np.testing.assert_array_equal(steps[0][0], m)  # the first step starts from it


def test_frozen_memory_never_changes():
    cfg, init, steps = run("frozen")
    for before, _, after in steps:
        np.testing.assert_array_equal(after, init)
        np.testing.assert_array_equal(before, init)


def test_reset_is_a_fresh_imprint_of_the_best_window():
    cfg, init, steps = run("reset")
    changed = 0
    for before, addr, after in steps:
        np.testing.assert_array_equal(after.astype(np.int64), imprint_ref(after.shape, addr, strength(cfg)))
        changed += int(np.any(after != before))
    assert changed > 0  # the speckles changed the best window, so the imprint moved


def test_accumulate_never_decreases_and_adds_one_capped():
    cfg, init, steps = run("accumulate")
    for before, addr, after in steps:
        b, a = before.astype(np.int64), after.astype(np.int64)
        assert np.all(a >= b) and np.all(a <= cfg.cap)
        want = b.copy()
        rows = np.arange(b.shape[0])
        want[rows, addr] = np.minimum(b[rows, addr] + 1, cfg.cap)
        np.testing.assert_array_equal(a, want)
        np.testing.assert_array_equal(after, np.asarray(ram.train(before, addr, cap=cfg.cap)))
    final = steps[-1][2]
    assert final.max() == cfg.cap  # the stable part of the square reached the cap


def test_forget_matches_ram_forget_and_the_numpy_reference():
    cfg, init, steps = run("forget")
    decreased = 0
    for before, addr, after in steps:
        np.testing.assert_array_equal(after, np.asarray(ram.forget(before, addr, cap=cfg.cap)))
        np.testing.assert_array_equal(after.astype(np.int64), ref_forget(before, addr, cfg.cap))
        decreased += int(np.any(after.astype(np.int64) < before.astype(np.int64)))
    assert decreased > 0  # forgetting happened


def test_policies_differ_on_the_same_clip():
    finals = {p: run(p)[2][-1][2].astype(np.int64) for p in ("forget", "reset", "accumulate", "frozen")}
    names = list(finals)
    for i in range(len(names)):
        for j in range(i + 1, len(names)):
            assert not np.array_equal(finals[names[i]], finals[names[j]]), (names[i], names[j])
