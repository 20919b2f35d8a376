"""Batched DRASiW evaluation: sharded over 4 fake CPU devices equals one clip at a time and one device;
two processes with jax.distributed split and gather a run; sweeps; a bad clip in a batch."""
import json
import os
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from jwnn.clips import make_dough_clip, save_clip
from jwnn.evaluate import batch, runner, sweep
from jwnn.settings import parse_grid
from jwnn.track import TrackerConfig

SMALL = TrackerConfig.paper(radius=3, max_cells=16, n=4)
REPO = Path(__file__).resolve().parents[1]


def env(**extra):
    e = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    e.update(JAX_PLATFORMS="cpu", PYTHONPATH=str(REPO) + os.pathsep + e.get("PYTHONPATH", ""), **extra)
    return e


SHARDED = textwrap.dedent(r"""
    import json, sys
    import jax, numpy as np
    sys.path.insert(0, sys.argv[2])
    from test_evaluate_batch import SMALL, bad_clip, small_clips
    from jwnn.evaluate import batch, runner
    from jwnn.evaluate.adapters import DrasiwAdapter

    assert jax.device_count() == 4, jax.devices()
    clips = small_clips() + [bad_clip()]
    fails = {}
    on_fail = lambda g, ci, e: fails.__setitem__(clips[ci].name, str(e))
    four = batch.run_batch(clips, SMALL, progress=False, on_fail=on_fail)
    one = batch.run_batch([clips[0], clips[2]], SMALL, devices=jax.devices()[:1], progress=False)  # one grid
    out = {"fails": fails, "four_done": sorted(k[1] for k in four), "lanes": sorted({r.group.lanes for r in four.values()}),
           "retinas": sorted({str(r.group.retina) for r in four.values()})}
    for c in clips[:-1]:
        if c.name not in ("dough_seed0", "a_short"):  # one grid alone is enough (compilation time)
            continue
        single = runner.track_clip(DrasiwAdapter(SMALL), c)
        f, o = four[("drasiw", c.name)], one.get(("drasiw", c.name), four[("drasiw", c.name)])
        out[c.name] = {"four_vs_one": float(np.abs(f.boxes - o.boxes).max() + np.abs(f.mi_centres - o.mi_centres).max()),
                       "four_vs_single": float(np.abs(f.boxes - single.boxes).max()
                                               + np.abs(f.mi_centres - single.mi_centres).max()),
                       "frames": len(f.boxes), "len": len(c)}
    print("RESULT" + json.dumps(out))
""")


def small_clips():
    """Four short clips: two box sizes (two retina grids), three lengths, two frame sizes (a_short
    has smaller frames, so it is padded in its batch)."""
    from jwnn.clips import Clip

    a = make_dough_clip(seed=0, n_frames=24, size=(160, 120), dough_size=40)
    b = make_dough_clip(seed=1, n_frames=24, size=(160, 120), dough_size=26)
    small = np.stack([a.frame(i)[:88, :108] for i in range(3, 17)])
    return [a, b, Clip("a_short", small, a.boxes[3:17]), b.subclip(0, 20, name="b_short")]


class _BadFrames:
    def __init__(self, clip, bad):
        self.clip, self.bad = clip, bad

    def __len__(self):
        return len(self.clip)

    def __getitem__(self, i):
        if i == self.bad:
            raise OSError(f"frame {i} is corrupt")
        return self.clip.frame(i)


def bad_clip():
    from jwnn.clips import Clip

    a = make_dough_clip(seed=0, n_frames=24, size=(160, 120), dough_size=40)
    return Clip("bad", _BadFrames(a, 7), a.boxes)


@pytest.mark.slow
def test_sharded_batch_equals_one_device_and_one_clip_at_a_time():
    p = subprocess.run([sys.executable, "-c", SHARDED, "x", str(REPO / "tests")], capture_output=True,
                       text=True, timeout=240, cwd=REPO,
                       env=env(XLA_FLAGS="--xla_force_host_platform_device_count=4"))
    assert p.returncode == 0, p.stderr[-3000:]
    res = json.loads(p.stdout.split("RESULT", 1)[1])
    assert list(res["fails"]) == ["bad"] and "frame 7" in res["fails"]["bad"]
    assert "bad" not in res["four_done"] and len(res["four_done"]) == 4
    assert len(res["retinas"]) == 2  # exact grids: two groups
    assert all(l % 4 == 0 for l in res["lanes"])  # lanes padded to the device count
    for name in ("dough_seed0", "a_short"):
        r = res[name]
        assert r["frames"] == r["len"]
        assert r["four_vs_one"] == 0.0, (name, r)
        assert r["four_vs_single"] == 0.0, (name, r)


@pytest.mark.slow
def test_common_grid_batch_writes_files_resumes_and_masks(tmp_path):
    clips = small_clips()
    grid = (12, 12)
    # 2 lanes for 4 clips: the shorter clips start in lanes freed by the longer ones
    recs = batch.evaluate_batch(tmp_path, clips, SMALL, grid=grid, lanes=2, progress=False)["drasiw"]
    assert all(recs[c.name]["status"] == "ok" for c in clips)
    assert {recs[c.name]["batch"]["lanes"] for c in clips} == {2}
    for c in clips:
        assert runner.is_complete(tmp_path, "drasiw", c.name, len(c))
        b = recs[c.name]["batch"]
        assert b["retina"] == [12, 12] and b["grid"] == "12x12"
        assert b["cell"] == pytest.approx([c.first_box[3] / 12, c.first_box[2] / 12])
    # the shorter clip (masked at the end, started in a reused lane) equals it tracked alone on that grid
    trk = batch.build(SMALL, grid)
    c = clips[2]
    state = trk.init(c.frame(0), c.first_box)
    boxes = [c.first_box]
    for i in range(1, len(c)):
        state, o = trk.step(state, c.frame(i))
        boxes.append(np.asarray(o.box))
    got = runner.read_boxes_file(runner.result_paths(tmp_path, "drasiw", c.name)[0])
    np.testing.assert_allclose(got, np.array(boxes), atol=1e-3)
    # resume: removed clips are redone, the others are read back
    for c in clips[1:3]:
        runner.result_paths(tmp_path, "drasiw", c.name)[1].unlink()
    seen = []
    orig = batch.run_groups

    def spy(cl, groups, **kw):
        seen.extend(cl[i].name for g in groups for i in g.clips)
        return orig(cl, groups, **kw)

    batch.run_groups = spy
    try:
        again = batch.evaluate_batch(tmp_path, clips, SMALL, grid=grid, lanes=2, progress=False)["drasiw"]
    finally:
        batch.run_groups = orig
    assert seen == [clips[1].name, clips[2].name]
    drop = lambda m: {k: v for k, v in m.items() if k != "fps"}  # timing differs, the track does not
    assert drop(again[clips[1].name]["metrics"]) == pytest.approx(drop(recs[clips[1].name]["metrics"]), nan_ok=True)


@pytest.mark.slow
def test_sweep_in_one_run_and_best(tmp_path):
    clips = small_clips()[:2]
    grid = parse_grid(["policy=forget,frozen"])
    assert grid == {"policy": ["forget", "frozen"]}
    res = sweep.run_sweep(tmp_path, clips, SMALL, grid, grid_mode=(12, 12), progress=False)
    names = ["drasiw@policy=forget", "drasiw@policy=frozen"]
    assert sorted(res["settings"]) == names
    assert res["overall"] in names and set(res["per_clip"]) == {c.name for c in clips}
    for c in clips:
        best = res["per_clip"][c.name]
        vals = [json.loads(runner.result_paths(tmp_path, n, c.name)[1].read_text())["metrics"]["auc"] for n in names]
        assert best["auc"] == pytest.approx(max(vals))
    assert (tmp_path / "sweep.md").read_text().startswith("# Sweep (auc)")
    with pytest.raises(ValueError, match="unknown setting 'bogus'"):
        parse_grid(["bogus=1,2"])
    with pytest.raises(ValueError, match="whole number"):
        parse_grid(["n=a,b"])


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_split_and_gather(tmp_path):
    clips = small_clips()[:3]
    root = tmp_path / "clips"
    for c in clips:
        save_clip(c, root / c.name)
    out = tmp_path / "out"
    port = free_port()
    cfg = json.dumps(SMALL.to_dict())
    procs = [subprocess.Popen(
        [sys.executable, "-m", "jwnn.cli", "eval", "--clips", str(root), "--trackers", "drasiw",
         "--out", str(out), "--set", cfg, "--grid", "12x12", "--quiet", "--no-plots",
         "--coordinator", f"127.0.0.1:{port}", "--num-processes", "2", "--process-id", str(i)],
        cwd=REPO, env=env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for i in range(2)]
    outs = [p.communicate(timeout=240) for p in procs]
    for p, (o, e) in zip(procs, outs):
        assert p.returncode == 0, e[-3000:]
    assert "report:" in outs[0][0] and "report:" not in outs[1][0]  # process 0 gathers
    rep = json.loads((out / "report.json").read_text())
    names = sorted(p.name for p in root.iterdir())
    assert sorted(k for k in rep["drasiw"] if k != "_overall") == names
    procs_of = {n: json.loads(runner.result_paths(out, "drasiw", n)[1].read_text())["batch"] for n in names}
    assert [procs_of[n]["process"] for n in names] == [0, 1, 0]  # split by process index
    assert all(b["processes"] == 2 for b in procs_of.values())
    # the same numbers as one process doing it all
    from jwnn.clips import load_otb

    local = batch.run_batch([load_otb(root / n) for n in names], SMALL, grid=(12, 12), progress=False)
    for n in names:
        got = runner.read_boxes_file(runner.result_paths(out, "drasiw", n)[0])
        np.testing.assert_allclose(got, local[("drasiw", n)].boxes, atol=1e-3)


@settings(max_examples=30, deadline=None)
@given(h=st.integers(1, 9), w=st.integers(1, 9), dh=st.integers(0, 4), dw=st.integers(0, 4), seed=st.integers(0, 99))
def test_edge_padding_matches_numpy_pad(h, w, dh, dw, seed):
    f = np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8)
    dst = np.zeros((h + dh, w + dw, 3), np.uint8)
    batch.pad_into(dst, f)
    np.testing.assert_array_equal(dst, np.pad(f, ((0, dh), (0, dw), (0, 0)), mode="edge"))


def test_lane_count():
    assert batch.lane_count([326, 50, 50, 50], 1) == 2  # ceil(476 / 326)
    assert batch.lane_count([40] * 16, 1) == 16
    assert batch.lane_count([40] * 3, 4) == 4  # a multiple of the device count
    assert batch.lane_count([40] * 16, 1, lanes=5) == 5
    assert batch.lane_count([40] * 2, 1, lanes=5) == 2  # never more lanes than clips (one device)
