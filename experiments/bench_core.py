"""Speed of the DRASiW core: the 441-position response map, forget + mental image, vmap over 32, and
the multi-map kernels (K = 2 memories on one region; R = 3 regions x K = 2 memories) beside the same
maps computed by separate calls, and the default tracker's map (address map + score table gather),
its addresses built four to a uint32 against bit by bit (``two_class_map_*``: the fastest of 5 rounds).

Prints one JSON line. Compare across commits on the same machine; the numpy figure is a plain
vectorised numpy implementation of the same response map, run in the same process.
``response_map_rounds_ms``: the fastest, median and slowest of 10 rounds' medians of the n = 8 map
(how much of ``response_map_ms`` is the shared machine's state at the time).

    python experiments/bench_core.py [--reps 200]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys

sys.path.insert(0, os.path.dirname(__file__))

import jax
import jax.numpy as jnp
import numpy as np

from _timing import load_state, median_ms, round_medians_ms
from jwnn import mental, ram
from jwnn.mapping import make_mapping, make_window

RETINA, RADIUS = (70, 70), 10


def numpy_response_map(M, region, index, weights):
    """The same response map in plain vectorised numpy (fancy indexing), for the ratio."""
    flat = np.append(region.reshape(-1), 0)
    addr = (flat[index].astype(np.int64) * weights).sum(-1)  # [P, N]
    vals = M[np.arange(M.shape[0])[None, :], addr]  # [P, N]
    return (vals > 0).sum(-1)


def setup(n, seed=0):
    m = make_mapping(RETINA, n, seed)
    win = make_window(m, RADIUS)
    rng = np.random.default_rng(seed)
    region = rng.integers(0, 2, win.region_shape).astype(np.uint8)
    M = rng.integers(0, 4, (m.num_rams, 2**n)).astype(np.uint8)  # the tracker's counter dtype
    return m, win, region, M


def two_class_map(reps: int) -> dict:
    """The default tracker's map (TrackerConfig(): a 16 x 16 retina of the ``multi`` filter's bits,
    n = 6, R = 8, one fixed-point score table): the address map, then one table gather. Timed with
    the addresses built four to a word (``method="bytes"``, the tracker's) and bit by bit (``"bits"``)."""
    from jwnn.track import TrackerConfig
    cfg = TrackerConfig()
    shape = (cfg.max_cells, cfg.max_cells, cfg.make_filter().bits_per_cell)
    m = make_mapping(shape, cfg.n, cfg.seed, cfg.completion)
    win = make_window(m, cfg.radius, cfg.stride)
    rng = np.random.default_rng(2)
    bits = jnp.asarray(rng.integers(0, 2, win.region_shape).astype(np.uint8))
    table = jnp.asarray(rng.integers(-2**20, 2**20, (m.num_rams, 2**cfg.n)).astype(np.int32))
    fs = {method: jax.jit(lambda t, b, method=method: ram.table_map(t, ram.address_map(b, win, m.weights, method)))
          for method in ("bytes", "bits")}
    assert np.array_equal(np.asarray(fs["bytes"](table, bits)), np.asarray(fs["bits"](table, bits)))
    got = {method: sorted(round_medians_ms(f, table, bits, rounds=5, reps=max(10, reps // 4)))
           for method, f in fs.items()}
    return {"two_class_map_shape": [*shape, cfg.n, cfg.radius], "two_class_map_ms": got["bytes"][0],
            "two_class_map_bits_ms": got["bits"][0], "two_class_map_speedup": got["bits"][0] / got["bytes"][0]}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=200)
    args = ap.parse_args()
    out = {"device": jax.devices()[0].platform, "cpu_count": os.cpu_count(), "machine": platform.machine(), **load_state(),
           "retina": list(RETINA), "radius": RADIUS, "positions": (2 * RADIUS + 1) ** 2}
    for n in (4, 8, 12):
        m, win, region, M = setup(n)
        f = jax.jit(lambda M, b, win=win, w=m.weights: ram.response_map(M, b, win, w).counts)
        Mj, bj = jnp.asarray(M), jnp.asarray(region)
        key = "response_map_ms" if n == 8 else f"response_map_n{n}_ms"
        out[key] = median_ms(f, Mj, bj, reps=args.reps)
        if n == 8:  # the machine's state: the medians of 10 rounds, fastest to slowest
            rounds = sorted(round_medians_ms(f, Mj, bj, rounds=10, reps=max(10, args.reps // 4)))
            out["response_map_rounds_ms"] = [round(v, 4) for v in (rounds[0], float(np.median(rounds)), rounds[-1])]
        ref = numpy_response_map(M, region, win.index, m.weights)
        assert np.array_equal(np.asarray(f(Mj, bj)).reshape(-1), ref), "JAX and numpy response maps differ"
        if n == 8:
            out["numpy_response_map_ms"] = median_ms(numpy_response_map, M, region, win.index, m.weights,
                                                     reps=max(10, args.reps // 10), warmup=1)
            addr = ram.addresses(region[:70, :70], m)
            fm = jax.jit(lambda M, a, m=m: mental.centre_of_mass(mental.mental_image(ram.forget(M, a, cap=8), m)))
            out["forget_mental_ms"] = median_ms(fm, Mj, addr, reps=args.reps)
            # 32 independent memories and regions at once
            rng = np.random.default_rng(1)
            Mb = jnp.asarray(rng.integers(0, 4, (32,) + M.shape).astype(np.uint8))
            bb = jnp.asarray(rng.integers(0, 2, (32,) + win.region_shape).astype(np.uint8))
            fv = jax.jit(jax.vmap(lambda M, b, win=win, w=m.weights: ram.response_map(M, b, win, w).counts))
            vms = median_ms(fv, Mb, bb, reps=max(20, args.reps // 4))
            out["vmap32_ms"] = vms
            # several maps a frame: 2 memories (object, surroundings) x 3 regions (scales)
            M2, R3 = Mb[:2], bb[:3]
            w = m.weights
            one = lambda M, b: ram.response_map(M, b, win, w).counts
            both = jax.jit(lambda Ms, b: ram.memories_counts(Ms, b, win, w))
            two = jax.jit(lambda Ms, b: jnp.stack([one(Ms[k], b) for k in range(2)]))
            grid = jax.jit(lambda Ms, R: ram.regions_counts(Ms, R, win, w))
            six = jax.jit(lambda Ms, R: jnp.stack([jnp.stack([one(Ms[k], R[r]) for k in range(2)]) for r in range(3)]))
            assert np.array_equal(np.asarray(both(M2, bb[0])), np.asarray(two(M2, bb[0])))
            assert np.array_equal(np.asarray(grid(M2, R3)), np.asarray(six(M2, R3)))
            out["memories2_ms"] = median_ms(both, M2, bb[0], reps=args.reps)
            out["two_maps_ms"] = median_ms(two, M2, bb[0], reps=args.reps)
            out["regions3_memories2_ms"] = median_ms(grid, M2, R3, reps=max(20, args.reps // 2))
            out["six_maps_ms"] = median_ms(six, M2, R3, reps=max(20, args.reps // 2))
    out.update(two_class_map(args.reps))
    out["speedup"] = out["numpy_response_map_ms"] / out["response_map_ms"]
    out["single_fps"] = 1e3 / out["response_map_ms"]
    out["vmap32_fps"] = 32 * 1e3 / out["vmap32_ms"]
    out["vmap_ratio"] = out["vmap32_fps"] / out["single_fps"]
    out["load_after"] = load_state()["load"]
    print(json.dumps({k: (round(v, 4) if isinstance(v, float) else v) for k, v in out.items()}))


if __name__ == "__main__":
    main()
