"""Fault injection: ``jwnn eval`` killed with SIGKILL at random points, then resumed, ends with the same
results as a run that was never interrupted, and no output file is ever half written."""
import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jwnn import atomic
from test_cli_errors import CONFIG, T, write_otb

REPO = Path(__file__).resolve().parents[1]
N_CLIPS = 3
SEEDS = (0, 1, 2)
KILLS = 1  # per seed, then one run to the end


def _env(cache: Path) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(cache),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _argv(clips: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "jwnn.cli", "eval", "--clips", str(clips), "--trackers", "drasiw",
            "--no-batch", "--no-plots", "--out", str(out), *CONFIG]


def _done(out: Path) -> int:
    d = out / "results" / "drasiw"
    return len([p for p in d.glob("*.json") if not atomic.is_temporary(p)]) if d.is_dir() else 0


def _check_whole(out: Path) -> None:
    """Every output file is complete: JSON parses, boxes files have one 4-number row per frame, the
    Markdown report ends its last line, PNGs end with their IEND chunk."""
    for p in out.rglob("*"):
        if not p.is_file() or atomic.is_temporary(p):
            continue
        data = p.read_bytes()
        if p.suffix == ".json":
            json.loads(data)
        elif p.suffix == ".txt":
            rows = np.loadtxt(p, delimiter=",", ndmin=2)
            assert rows.shape == (T, 4), p
        elif p.suffix == ".md":
            assert data.endswith(b"\n"), p
        elif p.suffix == ".png":
            assert data.endswith(b"IEND\xaeB`\x82"), p


def _results(out: Path) -> dict:
    """What must be identical: the report without timings, every boxes file, every record's metrics."""
    def drop_fps(x):
        if isinstance(x, dict):
            return {k: drop_fps(v) for k, v in x.items() if k != "fps"}
        return x

    md = []  # report.md without its timings: no fps section, no fps column in the overall table
    for section in (out / "report.md").read_text().split("\n## "):
        if not section.startswith("fps"):
            md += ["|".join(c for i, c in enumerate(l.split("|")) if i != 6) if section.startswith("Overall") else l
                   for l in section.splitlines()]
    res = {"report": drop_fps(json.loads((out / "report.json").read_text())), "md": md}
    for p in sorted((out / "results" / "drasiw").iterdir()):
        if p.suffix == ".txt":
            res[p.name] = p.read_text()
        elif p.suffix == ".json":
            rec = json.loads(p.read_text())
            res[p.name] = (rec["status"], drop_fps(rec["metrics"]), rec["per_frame"], rec["settings_hash"])
    return res


def test_eval_killed_at_random_points_resumes_to_the_same_results(tmp_path):
    clips = tmp_path / "clips"
    for k in range(N_CLIPS):
        write_otb(clips / f"c{k}", seed=k)
    env = _env(tmp_path / "jax-cache")
    ref = tmp_path / "ref"
    p = subprocess.run(_argv(clips, ref), env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    expected = _results(ref)
    assert len([k for k in expected if k.endswith(".txt")]) == N_CLIPS
    for seed in SEEDS:
        rng = random.Random(seed)
        out = tmp_path / f"killed{seed}"
        for _ in range(KILLS):
            wait_for, delay = rng.randint(0, N_CLIPS), rng.uniform(0.0, 0.4)
            proc = subprocess.Popen(_argv(clips, out), env=env, cwd=tmp_path, stdout=subprocess.DEVNULL,
                                    stderr=subprocess.DEVNULL)
            t0 = time.monotonic()
            while proc.poll() is None and _done(out) < wait_for and time.monotonic() - t0 < 300:
                time.sleep(0.01)
            time.sleep(delay)
            proc.kill()  # SIGKILL: no cleanup of any kind
            proc.wait()
            if out.exists():
                _check_whole(out)
        p = subprocess.run(_argv(clips, out), env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr
        _check_whole(out)
        assert not [q for q in out.rglob(".*") if q.is_file()], "temporary files left after the resumed run"
        assert _results(out) == expected, f"seed {seed}"


@pytest.mark.parametrize("fail_at", ["write", "replace"])
def test_atomic_write_leaves_the_old_file_or_the_new(tmp_path, monkeypatch, fail_at):
    target = tmp_path / "a.json"
    atomic.write_text(target, "old")

    def boom(*a, **k):
        raise OSError("disk full")

    if fail_at == "replace":
        monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError):
        with atomic.replacing(target) as tmp:
            tmp.write_text("new, half")
            if fail_at == "write":
                boom()
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["a.json"]
    stale = tmp_path / ".a.999.tmp.json"
    stale.write_text("{")
    assert atomic.is_temporary(stale) and not atomic.is_temporary(target)
    assert atomic.remove_stale(tmp_path) == 1 and [p.name for p in tmp_path.iterdir()] == ["a.json"]
