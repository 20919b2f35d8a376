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
from test_cli_errors import SET, T, write_otb

REPO = Path(__file__).resolve().parents[1]
N_CLIPS = 3
# Four runs into one folder, each killed a random delay (seeded) after it has written NEW_RESULTS more
# results: during start-up or compilation, after the first clip, after the second, while writing the
# report; then one run to the end.
SEEDS = (0, 1, 2, 3)
NEW_RESULTS = (0, 1, 1, 1)


def _env(cache: Path) -> dict:
    env = dict(os.environ, JAX_PLATFORMS="cpu", JAX_COMPILATION_CACHE_DIR=str(cache),
               JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS="0", JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES="0")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _argv(clips: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "jwnn.cli", "eval", "--clips", str(clips), "--trackers", "drasiw",
            "--no-batch", "--no-plots", "--out", str(out), *SET]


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


def _drop_fps(x):
    if isinstance(x, dict):
        return {k: _drop_fps(v) for k, v in x.items() if k != "fps"}
    return x


def _records(out: Path) -> dict:
    """Every complete result: the boxes file and the record's status, metrics (no timings), per-frame
    errors and settings hash, by file name."""
    res = {}
    d = out / "results" / "drasiw"
    for p in sorted(d.iterdir()) if d.is_dir() else []:
        if atomic.is_temporary(p):
            continue
        if p.suffix == ".txt":
            res[p.name] = p.read_text()
        elif p.suffix == ".json":
            rec = json.loads(p.read_text())
            res[p.name] = (rec["status"], _drop_fps(rec["metrics"]), rec["per_frame"], rec["settings_hash"])
    return res


def _report(out: Path) -> dict:
    """report.json without timings, and report.md without its fps section and fps column."""
    md = []
    for section in (out / "report.md").read_text().split("\n## "):
        if not section.startswith("fps"):
            md += ["|".join(c for i, c in enumerate(l.split("|")) if i != 6) if section.startswith("Overall") else l
                   for l in section.splitlines()]
    return {"report": _drop_fps(json.loads((out / "report.json").read_text())), "md": md}


@pytest.mark.slow
def test_eval_killed_at_random_points_resumes_to_the_same_results(tmp_path):
    clips = tmp_path / "clips"
    for k in range(N_CLIPS):
        write_otb(clips / f"c{k}", seed=k)
    env = _env(tmp_path / "jax-cache")
    ref = tmp_path / "ref"
    p = subprocess.run(_argv(clips, ref), env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    expected = _records(ref)
    assert len([k for k in expected if k.endswith(".txt")]) == N_CLIPS
    out = tmp_path / "killed"
    for seed, new in zip(SEEDS, NEW_RESULTS):  # each run resumes the last one's state
        wait_for, delay = min(_done(out) + new, N_CLIPS), random.Random(seed).uniform(0.0, 0.1)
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
            got = _records(out)
            assert got == {k: expected[k] for k in got}, f"seed {seed}: a result differs from the uninterrupted run"
    p = subprocess.run(_argv(clips, out), env=env, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    _check_whole(out)
    assert not [q for q in out.rglob(".*") if q.is_file()], "temporary files left after the resumed run"
    assert _records(out) == expected and _report(out) == _report(ref)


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
