"""What a user of the command line gets: ``jwnn track CLIP`` and ``jwnn demo`` timed as they run,
against the same tracker's compiled step timed alone on the same frames (one call a frame, the
state carried on, frames already decoded), and the compilation with JAX's persistent cache cold
and warm.

    python experiments/bench_cli.py [--clip ../shared/clips/davis_camel] [--compile-clip ../shared/clips/otb_Dog]
                                    [--baseline-repo /tmp/jwnn-0868b06]

- ``track`` / ``demo``: the figures ``jwnn`` wrote in metrics.json (``fps``: "in the tracker",
  ``end_to_end_fps``: decoding included, ``compile_seconds``), each command run in a fresh process
  with a fresh cache folder (``--no-video``, ``--no-masks``: the files are not what is timed);
  ``step_alone_fps``: the compiled step of the same build (every output, as ``jwnn track`` asks)
  called once a frame on the same frames in this process; ``tracker_over_step``: the CLI's fps over it.
- ``compile``: ``jwnn track --compile-clip`` twice with one cache folder: ``cold_s`` and ``warm_s``
  (its compile_seconds each time).
- ``--baseline-repo``: a checkout of another commit (e.g. ``git worktree add /tmp/jwnn-0868b06
  0868b06``); the same commands run from it (``PYTHONPATH``), and ``*_over_baseline`` ratios.

Prints one JSON line. On a shared CPU the figures move from run to run; the ratios are measured
back to back.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO / "experiments"))

CLIPS = REPO.parent / "shared" / "clips"


def run_cli(args: list[str], out: Path, cache: Path, repo: Path = REPO) -> dict:
    """``python -m jwnn ARGS --out OUT`` from ``repo`` with its own cache folder; its metrics.json."""
    env = dict(os.environ, JWNN_CACHE_DIR=str(cache), PYTHONPATH=str(repo))
    cmd = [sys.executable, "-m", "jwnn", *args, "--out", str(out), "--no-video", "--no-masks", "--quiet"]
    done = subprocess.run(cmd, env=env, cwd=str(repo), capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{done.stderr[-2000:]}")
    rep = json.loads((out / "metrics.json").read_text())
    return {k: rep.get(k) for k in ("frames", "fps", "end_to_end_fps", "compile_seconds")}


def step_alone_fps(clip, config=None) -> float:
    """The compiled step (every output) called once a frame over ``clip``, frames in memory."""
    import jax

    from jwnn import timing
    from jwnn.track import TrackerConfig, start

    frames = [jax.device_put(clip.frame(i)) for i in range(len(clip))]
    trk, state = start(config or TrackerConfig(), clip.frame(0), clip.first_box)
    jax.block_until_ready(trk.step(state, frames[1]))  # compiled
    total = 0.0
    for f in frames[1:]:
        t0 = timing.now()
        state, out = trk.step(state, f)
        jax.block_until_ready(out)
        total += timing.now() - t0
    return timing.fps(len(frames) - 1, total)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clip", type=Path, default=CLIPS / "davis_camel")
    ap.add_argument("--compile-clip", type=Path, default=CLIPS / "otb_Dog")
    ap.add_argument("--baseline-repo", type=Path, default=None)
    args = ap.parse_args()
    from _timing import load_state

    from jwnn.clips import load_clip, make_dough_clip

    before = load_state()
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fresh = lambda tag: (tmp / f"out-{tag}", tmp / f"cache-{tag}")
        jobs = {"track": ["track", str(args.clip)], "demo": ["demo"]}
        for name, cli in jobs.items():
            out[name] = run_cli(cli, *fresh(name))
            if args.baseline_repo:
                base = run_cli(cli, *fresh(name + "-base"), repo=args.baseline_repo)
                out[name]["baseline"] = base
                for k in ("fps", "end_to_end_fps"):
                    out[name][f"{k}_over_baseline"] = out[name][k] / base[k]
        out["track"]["step_alone_fps"] = step_alone_fps(load_clip(args.clip))
        out["demo"]["step_alone_fps"] = step_alone_fps(make_dough_clip(seed=0, n_frames=300))
        for name in jobs:
            out[name]["tracker_over_step"] = out[name]["fps"] / out[name]["step_alone_fps"]
        if args.compile_clip.exists():
            o, c = fresh("compile")
            cold = run_cli(["track", str(args.compile_clip)], o, c)
            warm = run_cli(["track", str(args.compile_clip)], o, c)
            out["compile"] = {"clip": args.compile_clip.name, "frames": cold["frames"],
                              "cold_s": cold["compile_seconds"], "warm_s": warm["compile_seconds"]}
    out.update(before, load_after=load_state()["load"])
    rnd = lambda d: {k: (rnd(v) if isinstance(v, dict) else round(v, 3) if isinstance(v, float) else v)
                     for k, v in d.items()}
    print(json.dumps(rnd(out)))


if __name__ == "__main__":
    main()
