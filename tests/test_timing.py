"""The one timing rule (jwnn.timing): fps over frames stepped after the first, compile and decode apart."""
import numpy as np

from jwnn import metrics, timing


def test_the_timing_rule():
    assert timing.fps(9, 3.0) == 3.0
    assert np.isnan(timing.fps(0, 1.0)) and np.isnan(timing.fps(5, 0.0))
    assert timing.per_frame_fps([100.0, 1.0, 1.0, 2.0]) == 3 / 4.0  # frame 0 (init) is ignored
    t = timing.Timing(frames=11, step_seconds=2.0, compile_seconds=9.0, decode_seconds=3.0, clips=2)
    assert t.stepped == 20 and t.fps == 10.0 and t.end_to_end_fps == 4.0
    rec = t.record()
    assert rec["fps"] == 10.0 and rec["compile_seconds"] == 9.0 and rec["frames_stepped"] == 20
    assert timing.code_version().startswith("jwnn ")
    gt = np.tile([10.0, 10.0, 5.0, 5.0], (5, 1))
    assert metrics.summarize(gt, gt, seconds=[7.0, 1, 1, 1, 1])["fps"] == 1.0
    assert metrics.summarize(gt, gt, seconds=2.0)["fps"] == 2.0
