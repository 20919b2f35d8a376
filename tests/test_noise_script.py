"""experiments/noise.py: the shifted starts stay inside the frame and leave the truth alone, and the
spread over the starts is the sample std of the means over the clips that worked at every start."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import noise  # noqa: E402

from jwnn.clips.clip import Clip  # noqa: E402


def clip() -> Clip:
    frames = np.zeros((3, 40, 60, 3), np.uint8)
    boxes = np.array([[0.5, 30.0, 10.0, 10.0], [2.0, 2.0, 10.0, 10.0], [3.0, 3.0, 10.0, 10.0]])
    return Clip("c", frames, boxes, np.ones(3, bool))


def test_starts_are_the_given_box_and_one_shift_each_way():
    assert noise.starts(2.0) == [(0.0, 0.0), (-2.0, 0.0), (2.0, 0.0), (0.0, -2.0), (0.0, 2.0)]


@pytest.mark.parametrize("dx, dy, want", [(1.0, 0.0, (1.5, 30.0)), (-1.0, 0.0, (0.0, 30.0)),  # clamped at the left
                                          (0.0, 1.0, (0.5, 30.0)),  # 31 + 10 > 40: clamped at the bottom
                                          (0.0, -1.0, (0.5, 29.0))])
def test_shifted_moves_only_the_first_box_and_keeps_it_inside_the_frame(dx, dy, want):
    c = clip()
    s = noise.shifted(c, dx, dy)
    assert tuple(s.boxes[0, :2]) == want and tuple(s.boxes[0, 2:]) == (10.0, 10.0)
    assert np.array_equal(s.boxes[1:], c.boxes[1:]) and c.boxes[0, 0] == 0.5  # the truth after frame 0, the original
    assert s.frames is c.frames


def test_spread_is_over_the_clips_every_start_scored():
    m = lambda a: {"precision20": a, "auc": a, "sr": a}
    runs = {"+0,+0": {"a": m(0.2), "b": m(0.4), "c": m(0.9)},
            "-1,+0": {"a": m(0.4), "b": m(0.6), "c": {"error": "ValueError: boom"}}}
    sp = noise.spread(runs)
    assert sp["clips"] == ["a", "b"]  # c failed at one start: out of every mean
    assert sp["per_start"]["+0,+0"]["auc"] == pytest.approx(0.3)
    assert sp["per_start"]["-1,+0"]["auc"] == pytest.approx(0.5)
    assert sp["auc"]["mean"] == pytest.approx(0.4) and sp["auc"]["std"] == pytest.approx(np.std([0.3, 0.5], ddof=1))
    assert sp["auc"]["min"] == pytest.approx(0.3) and sp["auc"]["max"] == pytest.approx(0.5)
    assert sp["clip_auc_range"] == pytest.approx({"a": 0.2, "b": 0.2})
