"""jwnn inside the GOT-10k toolkit: the wrapper's boxes are jwnn's, and got10k's own metrics and
curves on jwnn's boxes are jwnn's report (skipped when got10k is not installed)."""
import json

import numpy as np
import pytest

pytest.importorskip("six", reason='got10k needs six: pip install -e ".[got10k]"')
pytest.importorskip("got10k", reason='the GOT-10k toolkit is not installed: pip install -e ".[got10k]"')

from got10k.utils.metrics import center_error, rect_iou  # noqa: E402

from jwnn import metrics  # noqa: E402
from jwnn.clips import load_clip  # noqa: E402
from jwnn.evaluate import registry, report, runner  # noqa: E402
from jwnn.integrations import got10k as g  # noqa: E402

CLIPS = ("otb_Crossing", "davis_camel", "vot_bag")
FRAMES = 60
TOL = 1e-9


@pytest.fixture(scope="module")
def peer():
    """NanoTrack when its models are here, else MIL (both in the plain cv2 wheel); integer boxes."""
    for name in ("nano", "MIL"):
        if registry.get(name).missing() is None:
            return name
    pytest.skip("neither nano nor MIL can run here")


@pytest.fixture(scope="module")
def clips(shared_clips):
    return [load_clip(shared_clips / n).subclip(0, FRAMES) for n in CLIPS]


@pytest.mark.slow
def test_wrapper_track_gives_jwnn_tracks_boxes(shared_clips, tmp_path):
    """got10k's own Tracker.track loop (PIL frames) around 'drasiw-paper' == the `jwnn track --preset paper` command."""
    from jwnn import cli

    path = shared_clips / "otb_Crossing"
    # the paper preset: the wrapper is what is tested, and it compiles in a second
    assert cli.main(["track", str(path), "--preset", "paper", "--no-video", "--quiet", "--out", str(tmp_path)]) == 0
    cli_boxes = np.loadtxt(tmp_path / "boxes.txt", delimiter=",")  # written with 2 decimals
    clip = load_clip(path)
    boxes, times = g.JwnnTracker("drasiw-paper").track(g.image_files(clip), clip.first_box)
    assert boxes.shape == cli_boxes.shape == (len(clip), 4) and times.shape == (len(clip),)
    np.testing.assert_array_equal(np.round(boxes, 2), cli_boxes)


@pytest.mark.slow
def test_wrapper_in_a_got10k_experiment_gives_the_harness_boxes(peer, clips, tmp_path):
    runner.run([peer], clips, tmp_path / "jwnn", progress=False)
    exp = g.ExperimentClips(clips, result_dir=tmp_path / "g10k", report_dir=tmp_path / "g10k-reports")
    tracker = g.JwnnTracker(peer)
    exp.run(tracker)
    for clip in clips:
        theirs = np.loadtxt(tmp_path / "g10k" / peer / f"{clip.name}.txt", delimiter=",")
        ours = runner.read_boxes_file(runner.result_paths(tmp_path / "jwnn", peer, clip.name)[0])
        np.testing.assert_array_equal(theirs, ours)
    assert tracker.jwnn is not None and tracker.is_deterministic


def test_got10k_metrics_and_curves_on_jwnn_results_equal_jwnn_report(peer, clips, tmp_path):
    out = tmp_path / "jwnn"
    runner.run([peer], clips, out, progress=False)
    rep = report.write_report(out, plots=False)[peer]
    records = report.collect(out)[peer]
    # got10k's OTB experiment reads the harness's own result files
    exp = g.ExperimentClips(clips, result_dir=out / "results", report_dir=tmp_path / "g10k-reports")
    perf = exp.report([peer])[peer]
    pcs, scs = [], []
    for clip in clips:
        boxes = runner.read_boxes_file(runner.result_paths(out, peer, clip.name)[0])
        pf = records[clip.name]["per_frame"]
        iou, ce = (np.array(pf[k], dtype=np.float64) for k in ("iou", "ce"))
        np.testing.assert_allclose(rect_iou(boxes.copy(), clip.boxes.copy()), iou, rtol=0, atol=TOL)
        np.testing.assert_allclose(center_error(boxes, clip.boxes), ce, rtol=0, atol=TOL)
        seq = perf["seq_wise"][clip.name]
        _, pc = metrics.precision_curve(ce, clip.valid)
        _, sc = metrics.success_curve(iou, clip.valid)
        np.testing.assert_allclose(seq["precision_curve"], pc, rtol=0, atol=TOL)
        np.testing.assert_allclose(seq["success_curve"], sc, rtol=0, atol=TOL)
        assert abs(seq["success_score"] - rep[clip.name]["auc"]) <= TOL
        assert abs(seq["precision_score"] - rep[clip.name]["precision20"]) <= TOL
        pcs.append(pc)
        scs.append(sc)
    overall = perf["overall"]
    assert abs(overall["success_score"] - rep["_overall"]["auc"]) <= TOL
    assert abs(overall["precision_score"] - rep["_overall"]["precision20"]) <= TOL
    cv = report.curves({peer: records})[peer]
    np.testing.assert_allclose(overall["precision_curve"], cv["precision"], rtol=0, atol=TOL)
    np.testing.assert_allclose(overall["success_curve"], cv["success"], rtol=0, atol=TOL)
    np.testing.assert_allclose(overall["success_curve"], np.mean(scs, axis=0), rtol=0, atol=TOL)
    # got10k's "success_rate" is the success curve at IoU > 0.5, not jwnn's SR
    assert overall["success_rate"] == overall["success_curve"][10]
    saved = json.loads((tmp_path / "g10k-reports" / peer / "performance.json").read_text())
    assert saved[peer]["overall"]["success_score"] == overall["success_score"]


def test_frames_without_truth_the_one_convention_that_differs():
    """ExperimentOTB keeps frames whose truth is NaN (a miss in both curves); jwnn skips them."""
    rng = np.random.default_rng(0)
    T = 40
    anno = np.column_stack([rng.uniform(0, 100, (T, 2)), rng.uniform(10, 40, (T, 2))])
    boxes = anno + rng.normal(0, 6, (T, 4))
    boxes[0] = anno[0]
    anno[[5, 17, 30]] = np.nan
    valid = metrics.valid_boxes(anno)
    _, pc = metrics.precision_curve(metrics.centre_error(boxes, anno), valid)
    _, sc = metrics.success_curve(metrics.iou(boxes, anno), valid)
    jwnn_way = g.ExperimentClips([], skip_invalid=True)
    sc_g, pc_g = jwnn_way._calc_curves(*jwnn_way._calc_metrics(boxes.copy(), anno.copy()))
    np.testing.assert_allclose(sc_g, sc, rtol=0, atol=TOL)
    np.testing.assert_allclose(pc_g, pc, rtol=0, atol=TOL)
    otb_way = g.ExperimentClips([], skip_invalid=False)  # ExperimentOTB's own metrics
    sc_o, pc_o = otb_way._calc_curves(*otb_way._calc_metrics(boxes.copy(), anno.copy()))
    share = valid.sum() / T  # 37 / 40: the NaN frames count as misses
    np.testing.assert_allclose(sc_o, sc * share, rtol=0, atol=TOL)
    np.testing.assert_allclose(pc_o, pc * share, rtol=0, atol=TOL)


def test_wrapper_errors_and_frames():
    with pytest.raises(ValueError, match="unknown tracker"):
        g.JwnnTracker("nope")
    with pytest.raises(RuntimeError, match="update\\(\\) before init\\(\\)"):
        g.JwnnTracker("drasiw").update(np.zeros((8, 8, 3), np.uint8))
    from PIL import Image

    grey = Image.fromarray(np.full((4, 5), 7, np.uint8))
    assert g.as_frame(grey).shape == (4, 5, 3) and g.as_frame(grey).dtype == np.uint8
    from jwnn.clips import Clip

    in_memory = Clip(name="mem", frames=np.zeros((2, 16, 16, 3), np.uint8), boxes=np.array([[2, 2, 5, 5]] * 2, float))
    with pytest.raises(ValueError, match="not read from image files"):
        g.image_files(in_memory)
