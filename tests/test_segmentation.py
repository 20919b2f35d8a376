"""J and F in the harness: box-only trackers scored with their box filled, DRASiW with its mask, on
every path (runner, batch, track result), in report.json / report.md and in ``jwnn track``."""
import json

import cv2
import numpy as np
import pytest

import reference as ref
from jwnn import metrics
from jwnn.clips import make_dough_clip, save_clip
from jwnn.evaluate import adapters, batch, report, runner
from jwnn.evaluate.adapters import ReplayTracker
from jwnn.track import TrackerConfig, track
from jwnn.track.tracker import mask_shape
from jwnn.track import mask as track_mask

SMALL = TrackerConfig(radius=3, max_cells=16, n=4)


@pytest.fixture(scope="module")
def clip():
    return make_dough_clip(seed=0, n_frames=24, size=(160, 120), dough_size=40)


def shifted_boxes(clip):
    b = clip.boxes.copy()
    b[1:, 0] += np.arange(1, len(b)) * 0.7  # drifts right, fractional
    b[1:, 3] -= 2.5
    return b


def test_box_tracker_j_is_the_box_iou_with_the_mask_by_hand(clip, tmp_path):
    boxes = shifted_boxes(clip)
    rec = runner.evaluate_clip(tmp_path, "boxes", ReplayTracker(boxes), clip)
    m = rec["metrics"]
    assert m["mask_source"] == "box" and m["mask_frames"] == len(clip) - 1
    k = 9
    gt = clip.mask(k)
    filled = ref.ref_box_mask(boxes[k], *gt.shape)  # pixel centres inside the box, by loops
    by_hand = np.logical_and(filled, gt).sum() / np.logical_or(filled, gt).sum()
    assert rec["per_frame"]["j"][k] == pytest.approx(by_hand, abs=1e-12)
    assert rec["per_frame"]["j"][0] is None  # frame 0 is given, not scored
    assert m["j_mean"] == pytest.approx(np.mean(rec["per_frame"]["j"][1:]))
    assert rec["per_frame"]["f"][k] == pytest.approx(ref.ref_f_measure(filled, gt)[0], abs=1e-12)
    rep = report.write_report(tmp_path, plots=False)
    row = json.loads((tmp_path / "report.json").read_text())["boxes"][clip.name]
    assert row["j_mean"] == pytest.approx(m["j_mean"]) and row["mask_source"] == "box"
    assert rep["boxes"]["_overall"]["mask_clips"] == 1
    md = (tmp_path / "report.md").read_text()
    assert "## Segmentation" in md and "box filled as the mask" in md and "## J mean" in md


def test_gt_boxes_as_masks_are_capped_below_1(clip, tmp_path):
    rec = runner.evaluate_clip(tmp_path, "gt", ReplayTracker(clip.boxes), clip)
    j = rec["metrics"]["j_mean"]
    want = np.mean([metrics.jaccard(metrics.box_mask(clip.boxes[i], clip.frame_shape), clip.mask(i))
                    for i in range(1, len(clip))])
    assert j == pytest.approx(want) and 0.5 < j < 1  # an ellipse-like dough fills ~pi/4 of its box


@pytest.mark.slow
def test_drasiw_mask_on_every_path(clip, tmp_path):
    res = track(clip, SMALL, progress=False)
    want = metrics.summarize_masks(track_mask.result_masks(res, clip), clip.masks, per_frame=True)
    rec = runner.evaluate_clip(tmp_path, "drasiw", adapters.DrasiwAdapter(SMALL), clip)
    assert rec["metrics"]["mask_source"] == "tracker"
    np.testing.assert_allclose(np.array(rec["per_frame"]["j"][1:], float), want["j"][1:], atol=1e-12)
    np.testing.assert_allclose(np.array(rec["per_frame"]["f"][1:], float), want["f"][1:], atol=1e-12)
    (r,) = batch.run_batch([clip], SMALL, progress=False).values()
    assert r.cells.shape == (len(clip), *mask_shape(SMALL, res.retina))
    np.testing.assert_array_equal(r.cells[1:], res.outputs.mask[1:])  # the step's own mask on every path
    _, brec = batch.record_for(r.group, clip, r)
    assert brec["metrics"]["mask_source"] == "tracker"
    assert brec["metrics"]["j_mean"] == pytest.approx(want["j_mean"])
    assert brec["metrics"]["f_mean"] == pytest.approx(want["f_mean"])
    assert want["j_mean"] > 0.2  # the mask finds the dough (tiny retina, 24 frames)


@pytest.mark.slow
def test_a_box_only_clip_does_not_pay_for_the_mask(clip):
    from jwnn.clips import Clip

    bare = Clip("bare", clip.frames, clip.boxes, fps=clip.fps)
    tracker = adapters.DrasiwAdapter(SMALL)
    boxes_only = runner.track_clip(tracker, bare)
    assert "mask" not in tracker.outputs and tracker.mask_cells is None and boxes_only.masks is None
    with_masks = runner.track_clip(tracker, clip)  # the same adapter on a clip with masks: the mask is back
    assert "mask" in tracker.outputs and with_masks.masks is not None
    np.testing.assert_array_equal(boxes_only.boxes, with_masks.boxes)  # the mask never moves the box
    fixed = adapters.DrasiwAdapter(SMALL, outputs=("mi_centre", "mask"))  # outputs given by hand are kept
    assert runner.track_clip(fixed, bare).masks is not None


def test_clip_without_masks_has_no_segmentation(clip, tmp_path):
    from jwnn.clips import Clip

    bare = Clip("bare", clip.frames, clip.boxes, fps=clip.fps)
    m = runner.clip_metrics(clip.boxes, bare)
    assert "j_mean" not in m and "j" not in m["per_frame"]


def test_mask_shape_mismatch_is_a_clear_error(clip):
    wrong = metrics.BoxMasks(clip.boxes, (clip.frame_shape[0] + 1, clip.frame_shape[1]))
    with pytest.raises(ValueError, match="frame 1.*161x121|frame 1.*160x121"):
        runner.clip_metrics(clip.boxes, clip, masks=wrong)


@pytest.mark.slow
def test_cli_track_writes_masks_and_j_f(tmp_path):
    from jwnn import cli

    clip = make_dough_clip(seed=1, n_frames=24, size=(160, 120), dough_size=40)
    d = save_clip(clip, tmp_path / "clip", ext=".jpg")
    out = tmp_path / "out"
    args = ["track", str(d), "--out", str(out), "--quiet", "--set", "radius=3", "max_cells=16", "n=4"]
    assert cli.main(args) == 0
    rep = json.loads((out / "metrics.json").read_text())
    seg = rep["segmentation"]
    assert seg["mask_source"] == "tracker" and 0 <= seg["j_mean"] <= 1 and "f_mean" in seg
    pngs = sorted(p.name for p in (out / "masks").iterdir())
    assert pngs == [f"{i:05d}.png" for i in range(len(clip))]  # DAVIS layout, the frames' stems
    m0 = cv2.imread(str(out / "masks" / "00000.png"), cv2.IMREAD_GRAYSCALE)
    assert set(np.unique(m0)) <= {0, 255} and np.array_equal(m0 > 127, cv2.imread(
        str(d / "masks" / "00000.png"), cv2.IMREAD_GRAYSCALE) > 127)  # frame 0: the given mask
    # the written masks score what metrics.json says
    from jwnn.clips import load_clip

    written = [cv2.imread(str(out / "masks" / n), cv2.IMREAD_GRAYSCALE) > 127 for n in pngs]
    again = metrics.summarize_masks(written, load_clip(d).masks)
    assert again["j_mean"] == pytest.approx(seg["j_mean"])
    assert (out / "track.mp4").exists() or (out / "track.avi").exists()
