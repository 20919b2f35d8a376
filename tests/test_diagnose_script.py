"""experiments/diagnose.py: the failure frame and the rule that names its cause, on made-up tracks
whose cause is known (no tracker runs here)."""
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import diagnose  # noqa: E402

from jwnn.clips.clip import Clip  # noqa: E402
from jwnn.track import TrackerConfig  # noqa: E402

T, SIDE = 30, 17  # frames; the default's response map side (radius 8)


def run(boxes, truth, confidence=None, rmap=None, learned=None):
    """diagnose() of a made-up track: boxes [T, 4] against truth [T, 4] (16 x 16 retina cells)."""
    conf = np.ones(T) if confidence is None else confidence
    rmap = np.ones((T, SIDE, SIDE)) if rmap is None else rmap
    out = SimpleNamespace(box=np.asarray(boxes, float), confidence=conf, response_map=rmap,
                          learned=np.ones(T, bool) if learned is None else learned)
    clip = Clip("c", np.zeros((T, 400, 600, 3), np.uint8), np.asarray(truth, float), np.ones(T, bool))
    return diagnose.diagnose(SimpleNamespace(outputs=out, retina=(16, 16)), clip, TrackerConfig())


def still(x=100.0, y=100.0, s=32.0):
    return np.tile([x, y, s, s], (T, 1))


def test_failure_frame_needs_three_of_five_bad_frames():
    iou = np.array([1, 1, 0.05, 0.5, 0.5, 0.5, 0.05, 0.05, 0.5, 0.05, 0.0])
    assert diagnose.failure_frame(iou, np.ones(11, bool)) == 6
    assert diagnose.failure_frame(np.ones(11), np.ones(11, bool)) is None
    # invalid frames never count as bad
    assert diagnose.failure_frame(np.zeros(6), np.array([1, 0, 0, 0, 0, 0], bool)) is None


def test_a_clip_that_holds_has_no_cause():
    r = run(still(), still())
    assert r["failure"] is None and r["cause"] is None and r["auc"] > 0.9 and r["outside_search"] == 0.0


def test_a_jump_past_the_search_radius_is_reach():
    truth = still()
    truth[10:, 0] += 80.0  # 80 px in one frame; the reach is 8 cells of 2 px = 16 px
    r = run(still(), truth)
    assert r["failure"] == 10 and r["cause"] == "reach"
    assert r["outside_search"] == 0.0 and r["outside_search_truth"] == pytest.approx(1 / (T - 1))


def test_a_box_that_grows_on_the_target_is_scale():
    boxes = still()
    boxes[12:] = [60.0, 60.0, 112.0, 112.0]  # the same centre, 12x the area
    r = run(boxes, still())
    assert r["failure"] == 12 and r["cause"] == "scale" and r["size_ratio"] == pytest.approx(12.25)


def test_a_box_that_slides_off_a_cell_a_frame_is_drift():
    boxes = still()
    boxes[:, 0] += 2.0 * np.arange(T)  # 2 px a frame: IoU decays over ~15 frames, never a jump
    r = run(boxes, still())
    assert r["cause"] == "drift" and r["iou_before"] < 0.35 and not r["jumped"]


def test_a_confident_jump_to_a_window_the_memory_prefers_is_a_distractor():
    boxes, rmap = still(), np.ones((T, SIDE, SIDE))
    boxes[15:, 0] += 30.0  # off the target; the truth stays inside the search around frame 14's box
    rmap[15] = 0.0
    rmap[15, 0, 0], rmap[15, 8, 8] = 1.0, 0.5  # the window on the truth halfway from the lowest score to the best
    r = run(boxes, still(), rmap=rmap)
    assert r["failure"] == 15 and r["cause"] == "distractor" and r["truth_window_ratio"] == pytest.approx(0.5)
    # the same jump with a flat map: the code cannot tell them apart
    assert run(boxes, still())["cause"] == "separation"


def test_the_loss_test_is_scored_against_the_frames_off_the_target():
    boxes, conf = still(), np.ones(T)
    boxes[20:, 0] += 60.0
    conf[18:] = 0.1  # lost from 18: two false alarms, then right
    r = run(boxes, still(), confidence=conf)
    assert (r["loss_tp"], r["loss_fp"], r["loss_fn"]) == (10, 2, 0)
    lt = diagnose.loss_test({"c": r})
    assert lt["precision"] == pytest.approx(10 / 12) and lt["recall"] == 1.0


def test_a_memory_that_stopped_learning_is_frozen_whatever_else_happened():
    truth = still()
    truth[10:, 0] += 80.0
    learned = np.zeros(T, bool)
    learned[:2] = True  # frames 0 and 1 only
    r = run(still(), truth, learned=learned)
    assert r["cause"] == "frozen" and r["learned_share"] == pytest.approx(1 / (T - 1))
