"""Bad input through the command line: one line ``jwnn <subcommand>: ...`` on stderr, no traceback,
the right exit code, and nothing tracked before a fault is lost.

Most cases run ``jwnn.cli.main`` in this process with ``capfd`` (the real file descriptors 1 and 2,
so decoder messages printed by C libraries would show); a few run ``python -m jwnn`` in a
subprocess to check the real exit status end to end.
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from jwnn import cli
from jwnn.clips import make_dough_clip

REPO = Path(__file__).resolve().parents[1]
T = 24  # frames of the test clip (the fewest the dough phases allow is 23)
SET = ["--set", "radius=3", "max_cells=16", "n=4", "cap=4", "init_repeats=2"]


def write_otb(folder: Path, seed: int = 1, gt: bool = True) -> Path:
    """A small dough clip as an OTB folder of JPEGs (96 x 64, T frames)."""
    clip = make_dough_clip(seed=seed, size=(96, 64), n_frames=T, dough_size=20)
    (folder / "img").mkdir(parents=True)
    for i in range(T):
        cv2.imwrite(str(folder / "img" / f"{i + 1:04d}.jpg"), cv2.cvtColor(clip.frame(i), cv2.COLOR_RGB2BGR))
    if gt:
        np.savetxt(folder / "groundtruth_rect.txt", clip.boxes, delimiter=",", fmt="%.3f")
    return folder


@pytest.fixture(scope="module")
def otb_master(tmp_path_factory) -> Path:
    return write_otb(tmp_path_factory.mktemp("master") / "dough")


@pytest.fixture
def otb(otb_master, tmp_path) -> Path:
    return Path(shutil.copytree(otb_master, tmp_path / "dough"))


def run_cli(capfd, *argv):
    rc = cli.main([str(a) for a in argv])
    out, err = capfd.readouterr()
    return rc, out, err


def one_line(err: str, command: str, *words) -> str:
    """The one stderr line of a failed command (asserting there is exactly one and no traceback)."""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"jwnn {command}: "), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


def cut(path: Path, n: int) -> None:
    path.write_bytes(path.read_bytes()[:n])


# ----------------------------------------------------------------------------- frames that fail mid-clip
@pytest.mark.slow
@pytest.mark.parametrize("damage", ["empty", "truncated"])
def test_bad_frame_mid_clip_keeps_what_was_tracked(otb, tmp_path, capfd, damage):
    frame = otb / "img" / "0012.jpg"  # frame index 11
    cut(frame, 0 if damage == "empty" else 2000 if frame.stat().st_size > 2000 else frame.stat().st_size // 2)
    out = tmp_path / "out"
    rc, stdout, err = run_cli(capfd, "track", otb, "--out", out, "--no-video", *SET)
    assert rc == 2
    line = one_line(err, "track", "frame 11", "0012.jpg", "--skip-bad-frames")
    assert ("0 bytes" if damage == "empty" else "truncated JPEG") in line
    assert "Premature end" not in err  # the decoder never sees a cut file
    rep = json.loads((out / "metrics.json").read_text())
    assert rep["frames"] == 11 and rep["failure"]["frame"] == 11 and rep["failure"]["clip_frames"] == T
    assert rep["overall"]["frames"] == 11
    assert np.loadtxt(out / "boxes.txt", delimiter=",").shape == (11, 4)
    assert "tracked dough: 11 frames" in stdout


def test_follow_keeps_what_was_followed(otb, tmp_path, capfd):
    cut(otb / "img" / "0015.jpg", 900)
    out = tmp_path / "out"
    rc, stdout, err = run_cli(capfd, "follow", otb, "--out", out, "--camera", "0.6", *SET)
    assert rc == 2
    one_line(err, "follow", "frame 14", "0015.jpg", "truncated JPEG", "wrote the 14 frames")
    rep = json.loads((out / "metrics.json").read_text())
    assert rep["frames"] == 14 and rep["failure"]["frame"] == 14 and rep["metrics"]["frames"] == 14
    assert np.loadtxt(out / "camera.txt", delimiter=",").shape == (14, 4)
    assert "followed dough: 14 frames" in stdout


@pytest.mark.slow
def test_skip_bad_frames_skips_and_counts(otb, tmp_path, capfd):
    cut(otb / "img" / "0012.jpg", 500)
    (otb / "img" / "0020.jpg").write_bytes(b"")
    out = tmp_path / "out"
    rc, stdout, err = run_cli(capfd, "track", otb, "--out", out, "--no-video", "--skip-bad-frames", *SET)
    assert rc == 0 and err == ""
    rep = json.loads((out / "metrics.json").read_text())
    assert [s["frame"] for s in rep["skipped_frames"]] == [11, 19] and "failure" not in rep
    assert rep["frames"] == T and np.loadtxt(out / "boxes.txt", delimiter=",").shape == (T, 4)
    assert "skipped 2 bad frames: 11, 19" in stdout


# ----------------------------------------------------------------------------- generated clip lengths
@pytest.mark.parametrize("argv", [["demo", "--frames", "0"], ["demo", "--frames", "1"],
                                  ["follow", "default", "--frames", "3"]])
def test_too_few_generated_frames(capfd, tmp_path, argv):
    rc, _, err = run_cli(capfd, *argv, "--out", tmp_path / "o")
    assert rc == 2
    one_line(err, argv[0], f"--frames {argv[-1]}", "at least 23")


# ----------------------------------------------------------------------------- folders and ground truth
def test_empty_folder_and_frames_without_truth(tmp_path, capfd):
    (tmp_path / "empty").mkdir()
    rc, _, err = run_cli(capfd, "track", tmp_path / "empty")
    assert rc == 2
    one_line(err, "track", "no frames")
    frames = write_otb(tmp_path / "frames", gt=False)
    for command in ("track", "follow"):
        rc, _, err = run_cli(capfd, command, frames, "--out", tmp_path / "o")
        assert rc == 2
        one_line(err, command, f"{T} frames but no ground truth", "--box x,y,w,h")
    rc, stdout, err = run_cli(capfd, "eval", "--clips", frames, "--trackers", "drasiw", "--out", tmp_path / "e",
                              *SET)
    assert rc == 2
    one_line(err, "eval", "no (tracker, clip) pair succeeded")
    rep = json.loads((tmp_path / "e" / "report.json").read_text())
    error = rep["drasiw"]["frames"]["error"]
    assert "no ground truth" in error and "--box" not in error and "ground-truth file" in error
    assert stdout.rstrip().splitlines()[-1].startswith("  drasiw / frames: NeedsBoxError")


@pytest.mark.slow
def test_ground_truth_rows(otb, tmp_path, capfd):
    gt = otb / "groundtruth_rect.txt"
    rows = gt.read_text().splitlines()
    gt.write_text("\n".join(rows[:2] + ["hello world"] + rows[3:]) + "\n")
    rc, _, err = run_cli(capfd, "track", otb, "--no-video", "--out", tmp_path / "o", *SET)
    assert rc == 2
    one_line(err, "track", "groundtruth_rect.txt, line 3", "'hello' is not a number")
    gt.write_text("\n".join(rows[:3] + ["NaN,NaN,NaN,NaN", "nan nan nan nan"] + rows[5:20]) + "\n")
    rc, _, err = run_cli(capfd, "track", otb, "--no-video", "--out", tmp_path / "o", *SET)
    assert rc == 0
    line = one_line(err, "track", "warning: clip 'dough': 20 ground-truth rows for 24 frames (4 more frames)")
    assert "UserWarning" not in err and "warnings.warn" not in err and line
    rep = json.loads((tmp_path / "o" / "metrics.json").read_text())
    assert rep["frames"] == 20 and rep["frames_without_truth"] == 2 and rep["overall"]["frames"] == 18


# ----------------------------------------------------------------------------- settings and messages
def test_bad_settings_name_the_subcommand(otb, capfd, tmp_path):
    rc, _, err = run_cli(capfd, "track", otb, "--set", "radius")
    assert rc == 2
    one_line(err, "track", "--set: a setting is key=value")
    rc, _, err = run_cli(capfd, "demo", "--set", "bogus=1")
    assert rc == 2
    one_line(err, "demo", "bad tracker setting", "bogus")
    rc, _, err = run_cli(capfd, "follow", "default", "--frames", "30", "--camera", "2", "--out", tmp_path / "f")
    assert rc == 2
    assert "follow: follow" not in one_line(err, "follow", "camera")
    rc, _, err = run_cli(capfd, "follow", "default", "--box", "1,2,3,4")
    assert rc == 2
    one_line(err, "follow", "--box is not used")
    with pytest.raises(SystemExit) as e:
        cli.main(["track", str(otb), "--box", "1,2"])
    assert e.value.code == 2
    one_line(capfd.readouterr().err, "track", "argument --box", "4 numbers")


@pytest.mark.parametrize("argv,words", [
    (["demo", "--seed", "-5"], ["--seed must be >= 0"]),
    (["follow", "default", "--seed", "-1"], ["--seed must be >= 0"]),
    (["track", "{clip}", "--filter", "bogus"], ["unknown filter 'bogus'"]),
    (["track", "{clip}", "--set", "n=99"], ["tuple size n"]),
    (["track", "{clip}", "--box", "500,500,5,5"], ["outside the 96x64 frame"]),
    (["track", "{video}", "--box", "1,1,5,5"], ["cannot open video"]),
    (["follow", "{clip}", "--eps", "-1"], ["eps must be a finite number >= 0"]),
    (["eval", "--clips", "{clip}", "--out", "{tmp}/e", "--grid", "0x0"], ["--grid HxW needs at least 1x1"]),
    (["eval", "--clips", "{clip}", "--out", "{tmp}/e", "--sweep", "n=4,99"], ["tuple size n"]),
    (["eval", "--clips", "{clip}", "--out", "{tmp}/e", "--set", "{{bad json"], ["Expecting property name"]),
    (["eval", "--clips", "{clip}", "--out", "{tmp}/e", "--set", "n=4,6"], ["--set n=4,6", "one value", "--sweep"]),
    (["eval", "--clips", "{clip}", "--out", "{tmp}/e", "--sweep", "bogus=1,2"], ["--sweep bogus", "unknown", "known:"]),
    (["track", "{clip}", "--set", "scales=0.95,1"], ["tuple is written in brackets: scales=[0.95,1]"]),
    (["demo", "--set", "filter_params.x=1"], ["filter 'multi' has no setting 'x'", "alpha"]),
    (["eval", "--clips", "{clip}"], ["--clips and --out are required"]),
])
def test_bad_arguments_are_one_line(otb, tmp_path, capfd, argv, words):
    video = tmp_path / "not_a_video.mp4"
    video.write_text("hello")
    argv = [a.format(clip=otb, video=video, tmp=tmp_path) for a in argv]
    rc, stdout, err = run_cli(capfd, *argv, *(["--no-video"] if argv[0] == "track" else []))
    assert rc == 2 and "tracked" not in stdout
    one_line(err, argv[0], *words)


def test_paths_that_cannot_be_used(tmp_path, capfd):
    (tmp_path / "file").write_text("")
    rc, stdout, err = run_cli(capfd, "demo", "--frames", "30", "--out", tmp_path / "file" / "out", *SET)
    assert rc == 2 and "tracked" not in stdout  # fails before tracking
    one_line(err, "demo", "cannot use", "Not a directory")
    rc, _, err = run_cli(capfd, "eval", "--clips", tmp_path, "--out", tmp_path / "e", "--set", tmp_path / "no.json")
    assert rc == 2
    one_line(err, "eval", "no.json", "No such file")
    rc, _, err = run_cli(capfd, "eval", "--clips", tmp_path / "nowhere", "--out", tmp_path / "e")
    assert rc == 2
    one_line(err, "eval", "--clips", "does not exist")


def test_rerun_removes_stale_outputs(otb, tmp_path, capfd):
    out = tmp_path / "out"
    assert run_cli(capfd, "track", otb, "--out", out, *SET)[0] == 0
    assert {"track.mp4", "te.png", "boxes.txt", "metrics.json"} <= {p.name for p in out.iterdir()}
    rc, _, err = run_cli(capfd, "track", otb, "--out", out, "--no-video", *SET)
    assert rc == 0 and err == ""  # not a terminal: no progress bars, no cursor codes
    assert sorted(p.name for p in out.iterdir()) == ["boxes.txt", "masks", "metrics.json", "te.png"]


# ----------------------------------------------------------------------------- eval
@pytest.mark.slow
def test_eval_failures_exit_codes_and_resume_settings(otb_master, tmp_path, capfd, monkeypatch):
    from jwnn.evaluate import registry

    clips = tmp_path / "clips"
    shutil.copytree(otb_master, clips / "good")
    shutil.copytree(otb_master, clips / "broken")
    (clips / "broken" / "img" / "0001.jpg").write_bytes(b"")
    out = tmp_path / "out"
    monkeypatch.setitem(registry._REGISTRY, "absent", registry.TrackerSpec(
        "absent", lambda **kw: None, lambda: "it is not installed here", "other"))
    rc, _, err = run_cli(capfd, "eval", "--clips", clips, "--trackers", "absent", "--out", out)
    assert rc == 2
    one_line(err, "eval", "no tracker asked for can run here", "absent: it is not installed here")
    rc, stdout, err = run_cli(capfd, "eval", "--clips", clips / "broken", "--trackers", "drasiw", "--out", out, *SET)
    assert rc == 2
    one_line(err, "eval", "no (tracker, clip) pair succeeded (1 failed")
    assert stdout.rstrip().splitlines()[-2:] == ["failed: 1 of 1 (tracker, clip) pairs",
                                                 stdout.rstrip().splitlines()[-1]]
    assert "drasiw / broken: FrameError: clip 'broken', frame 0: unreadable frame:" in stdout and "0 bytes" in stdout
    assert list((out / "plots").iterdir()) == [] and "No artists" not in err
    rc, stdout, err = run_cli(capfd, "eval", "--clips", clips, "--trackers", "drasiw,absent", "--out", out, *SET)
    assert rc == 0 and err.strip() == "jwnn eval: skipping absent: it is not installed here"
    assert "drasiw / good: ok" in stdout
    assert stdout.rstrip().splitlines()[-3:-1] == ["failed: 1 of 2 (tracker, clip) pairs; 1 trackers not run",
                                                   "  absent: not run: it is not installed here"]
    assert stdout.rstrip().splitlines()[-1].startswith("  drasiw / broken: FrameError")
    assert {p.name for p in (out / "plots").iterdir()} == {"precision.png", "success.png", "error_good.png"}
    rec = json.loads((out / "results" / "drasiw" / "good.json").read_text())
    rc, _, err = run_cli(capfd, "eval", "--clips", clips / "good", "--trackers", "drasiw", "--out", out,
                         *SET, "cap=6")
    assert rc == 2
    one_line(err, "eval", "made with other settings (drasiw/good)", "--force")
    assert json.loads((out / "results" / "drasiw" / "good.json").read_text()) == rec  # untouched
    rc, _, err = run_cli(capfd, "eval", "--clips", clips / "good", "--trackers", "drasiw", "--out", out,
                         *SET, "cap=6", "--force")
    assert rc == 0
    redone = json.loads((out / "results" / "drasiw" / "good.json").read_text())
    assert redone["settings"]["cap"] == 6 and redone["settings_hash"] != rec["settings_hash"]


# ----------------------------------------------------------------------------- real processes
def _env():
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


@pytest.mark.parametrize("argv,code,words", [
    (["demo", "--frames", "1"], 2, ["jwnn demo: --frames 1"]),
    (["follow", "default", "--frames", "3"], 2, ["jwnn follow: --frames 3"]),
    (["track", "{clip}", "--box", "1,2,3"], 2, ["jwnn track: argument --box"]),
])
def test_real_process_exit_status(tmp_path, argv, code, words):
    argv = [a.replace("{clip}", str(tmp_path)) for a in argv] + ["--out", str(tmp_path / "o")]
    p = subprocess.run([sys.executable, "-m", "jwnn", *argv], capture_output=True, text=True, env=_env(),
                       cwd=tmp_path, timeout=300)
    assert p.returncode == code, p.stderr
    assert "Traceback" not in p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and all(w in lines[0] for w in words), p.stderr
