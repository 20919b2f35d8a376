"""The simulated follower: it keeps a moving target in a camera window that a fixed camera loses;
failures are counted when the target leaves; camera sizes; metrics; the ``jwnn follow`` command."""
import argparse
import json

import numpy as np
import pytest

from jwnn.clips.clip import Clip
from jwnn.errors import ClipError
from jwnn.track import TrackerConfig
from jwnn.track.follow import camera_size, count_exits, follow

SMALL = TrackerConfig.paper(radius=3, max_cells=16, n=4, cap=4, init_repeats=2, filter="otsu")


def walker_clip(T=30, H=80, W=200, size=12, step=(0, 3), x0=40, seed=0):
    """A bright textured square walking ``step = (dy, dx)`` px per frame over a dark noisy floor."""
    rng = np.random.default_rng(seed)
    tex = rng.integers(180, 255, size=(size, size, 3))
    frames, boxes = [], []
    y, x = H // 2 - size // 2, x0
    for t in range(T):
        f = rng.integers(0, 60, size=(H, W, 3)).astype(np.uint8)
        f[y:y + size, x:x + size] = tex
        frames.append(f)
        boxes.append([x, y, size, size])
        y = int(np.clip(y + step[0], 0, H - size))
        x = int(np.clip(x + step[1], 0, W - size))
    return Clip("walker", np.stack(frames), np.array(boxes, float))


def test_follower_keeps_the_target_a_fixed_camera_loses():
    clip = walker_clip()
    fixed = follow(clip, SMALL, camera=0.4, eps=0.0, progress=False)
    moving = follow(clip, SMALL, camera=0.4, eps=0.5, progress=False)
    # the fixed camera never moves and the walker leaves its window once, for good
    assert np.all(fixed.camera == fixed.camera[0])
    assert fixed.metrics["failures"] == 1 and fixed.metrics["frames_out"] > 5
    # the follower keeps it: no failure, small pointing error, the camera moved right
    assert moving.metrics["failures"] == 0 and moving.metrics["frames_out"] == 0
    assert moving.inside.all()
    assert moving.camera[-1, 0] > moving.camera[0, 0] + 30
    assert moving.metrics["pointing_error"] < 10
    # the tracker (in camera coordinates) never lost the square: its frame-coordinate boxes are exact
    np.testing.assert_array_equal(moving.boxes, clip.boxes)
    assert moving.metrics["tracking"]["sr"] == 1.0 and moving.metrics["tracking"]["ce"] == 0.0
    assert moving.metrics["window_exits"] == 0
    assert not moving.at_border.any() and not fixed.at_border.any()  # the window never had to leave the frame
    assert moving.camera_size == (80, 32) and moving.eps == 0.5


def test_pointing_error_and_offsets_are_what_they_say():
    clip = walker_clip(T=12, step=(1, 2), x0=80)
    r = follow(clip, SMALL, camera=0.4, eps=1.0, progress=False)  # same shapes as above: no new compile
    cam_c = r.camera[:, :2] + r.camera[:, 2:] / 2
    box_c = r.boxes[:, :2] + r.boxes[:, 2:] / 2
    np.testing.assert_allclose(r.pointing_error, np.linalg.norm(box_c - cam_c, axis=1))
    truth_c = clip.boxes[:, :2] + clip.boxes[:, 2:] / 2
    np.testing.assert_allclose(r.target_offset, np.linalg.norm(truth_c - cam_c, axis=1))
    assert r.pointing_error[0] == pytest.approx(0.0, abs=0.5)  # the camera starts centred on the box
    assert r.velocity.shape == (12, 2) and r.response.shape == (12,)
    assert 0 < r.metrics["quality"] <= 1
    # the camera window is integer, fixed in size and inside the frame
    assert np.all(r.camera[:, 2:] == [80, 32])
    assert np.all(r.camera[:, :2] >= 0) and np.all(r.camera[:, 0] + 80 <= 200) and np.all(r.camera[:, 1] + 32 <= 80)


def test_window_stops_at_the_frame_border():
    clip = walker_clip(T=20, x0=120)  # walks into the right edge of the frame
    r = follow(clip, SMALL, camera=0.4, eps=1.0, progress=False)
    assert r.at_border.any() and r.metrics["frames_at_border"] == int(r.at_border.sum())
    assert r.camera[:, 0].max() == 200 - 80  # clamped, still inside the frame
    assert r.metrics["failures"] == 0  # the target is still in view at the border


def test_failures_count_each_exit():
    valid = np.ones(8, bool)
    assert count_exits(np.array([1, 1, 0, 0, 1, 0, 1, 1], bool), valid) == 2
    assert count_exits(np.array([0, 0, 1, 1, 1, 1, 1, 1], bool), valid) == 1  # starting outside counts once
    assert count_exits(np.ones(8, bool), valid) == 0
    # invalid frames (no truth) are skipped, they neither leave nor return
    assert count_exits(np.array([1, 0, 1, 0, 1, 1, 1, 1], bool), np.array([1, 0, 1, 0, 1, 1, 1, 1], bool)) == 0


def test_target_faster_than_the_servo_fails_and_counts():
    # a walker that jumps 3 px per frame with a tiny gain: the window lags until the target leaves it
    clip = walker_clip(T=30, step=(0, 3))
    r = follow(clip, SMALL, camera=0.4, eps=0.02, progress=False)
    assert r.metrics["failures"] >= 1
    assert r.metrics["frames_out"] == int(np.sum(~r.inside))


def test_camera_size():
    assert camera_size((100, 200), (0, 0, 10, 10), 0.6) == (120, 60)
    assert camera_size((100, 200), (0, 0, 10, 10), (50, 40)) == (50, 40)
    # grown to hold the box plus the search margin, never beyond the frame
    assert camera_size((100, 200), (0, 0, 90, 20), 0.3, margin=5) == (100, 30)
    assert camera_size((100, 200), (0, 0, 190, 95), 0.3, margin=10) == (200, 100)
    for bad, err in ((0.0, ValueError), (1.5, ValueError), ("big", TypeError), ((0, 10), ValueError)):
        with pytest.raises(err, match="camera"):
            camera_size((100, 200), (0, 0, 10, 10), bad)


def test_bad_gain():
    clip = walker_clip(T=4)
    with pytest.raises(ValueError, match="eps"):
        follow(clip, SMALL, eps=-1.0, progress=False)
    with pytest.raises(TypeError, match="eps"):
        follow(clip, SMALL, eps="fast", progress=False)


def _write_otb(folder, clip):
    import cv2

    (folder / "img").mkdir(parents=True)
    for i in range(len(clip)):
        cv2.imwrite(str(folder / "img" / f"{i + 1:04d}.png"), cv2.cvtColor(clip.frame(i), cv2.COLOR_RGB2BGR))
    np.savetxt(folder / "groundtruth_rect.txt", clip.boxes, fmt="%d", delimiter=",")


def _parser():
    from jwnn.cli import follow as follow_command

    p = argparse.ArgumentParser(prog="jwnn")
    sub = p.add_subparsers(dest="command", required=True)
    follow_command.add_parser(sub)
    return p


def test_follow_command_on_a_clip_folder(tmp_path, capsys):
    _write_otb(tmp_path / "walker", walker_clip(T=15))
    args = _parser().parse_args(["follow", str(tmp_path / "walker"), "--out", str(tmp_path / "out"), "--quiet",
                                 "--camera", "0.4", "--filter", "otsu",
                                 "--set", "radius=3", "max_cells=16", "n=4", "cap=4", "init_repeats=2"])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "pointing_error" in out and "failures" in out and "follower" in out
    rep = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert rep["metrics"]["failures"] == 0 and rep["camera"] == [80, 32]
    assert (tmp_path / "out" / "pointing_error.png").stat().st_size > 0
    assert np.loadtxt(tmp_path / "out" / "camera.txt", delimiter=",").shape == (15, 4)


def test_follow_command_default_clip_and_errors(tmp_path, capsys):
    args = _parser().parse_args(["follow", "default", "--frames", "40", "--out", str(tmp_path / "d"), "--quiet", "--eps", "1",
                                 "--set", "radius=3", "max_cells=16", "n=4", "cap=4", "init_repeats=2"])
    assert args.func(args) == 0
    rep = json.loads((tmp_path / "d" / "metrics.json").read_text())
    assert rep["clip"].startswith("dough") and rep["frames"] == 40 and rep["eps"] == 1.0
    bad = _parser().parse_args(["follow", str(tmp_path / "nowhere"), "--quiet"])
    with pytest.raises(ClipError, match="does not exist"):
        bad.func(bad)
    with pytest.raises(SystemExit):
        _parser().parse_args(["follow", "default", "--camera", "1,2,3"])


def test_registered_in_the_jwnn_command_line():
    from jwnn import cli

    parser = cli.build_parser()
    args = parser.parse_args(["follow", "default", "--eps", "0.25"])
    assert args.eps == 0.25 and args.clip == "default"
