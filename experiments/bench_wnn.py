"""Speed of the weightless head on CNN features per backbone, stage by stage, against HIOB's online CNN.

    python experiments/bench_wnn.py [--clip ../shared/clips/otb_Crossing] [--frames 60] [--threads 1]
                                    [--trackers hiob-wnn,hiob-wnn-conv3,hiob-wnn-nano,hiob-hgc@s=200]

Runs each tracker over the first frames of one clip and prints one JSON line per tracker: fps inside
``update`` (compilation excluded: the first two updates are not timed), milliseconds per frame of
each stage (the tracker's ``timings``), and the load average while it ran (the machine is shared:
every fps here is a lower bound).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "experiments"))
sys.path.insert(0, str(REPO))

from compare import code_version, machine, parse_tracker, single_thread_env  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clip", default=str(REPO.parent / "shared" / "clips" / "otb_Crossing"))
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--trackers", default="hiob-wnn-nano,hiob-wnn-conv3,hiob-wnn,hiob-hgc@s=200")
    args = ap.parse_args()
    if args.threads:
        single_thread_env(args.threads)
    import cv2

    if args.threads:
        cv2.setNumThreads(args.threads)
    from jwnn.clips import load_clip
    from jwnn.evaluate import registry

    clip = load_clip(args.clip)
    frames = [clip.frame(i) for i in range(min(args.frames, len(clip)))]
    warm = 2
    for spec in args.trackers.split(","):
        base, name, settings = parse_tracker(spec)
        why = registry.get(base).missing(settings or None)
        if why:
            print(json.dumps({"tracker": name, "skipped": why}))
            continue
        tr = registry.make(base, config=settings or None)
        load0 = os.getloadavg()[0]
        tr.init(frames[0], clip.first_box)
        for f in frames[1:1 + warm]:
            tr.update(f)
        stages0 = dict(tr.timings)
        t0 = time.perf_counter()
        for f in frames[1 + warm:]:
            tr.update(f)
        dt = time.perf_counter() - t0
        n = len(frames) - 1 - warm
        ms = {k: round(1e3 * (tr.timings[k] - stages0.get(k, 0.0)) / n, 2) for k in tr.timings if k != "init"}
        print(json.dumps({"tracker": name, "clip": clip.name, "frames": n, "fps": round(n / dt, 2),
                          "ms_per_frame": ms, "loadavg": [round(load0, 2), round(os.getloadavg()[0], 2)],
                          "threads": args.threads, "code_version": code_version(), "machine": machine()}),
              flush=True)


if __name__ == "__main__":
    main()
