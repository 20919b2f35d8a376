"""The default tracker end to end, and the papers' tracker kept bit for bit as the ``paper`` preset:
golden boxes of the previous code, a textured target that grows 2x and shrinks back, a target hidden
behind nothing for 10 frames and shown again elsewhere, compile once, vmap, masks."""
import numpy as np
import pytest

from jwnn import metrics
from jwnn.clips import load_clip, make_dough_clip
from jwnn.track import TrackerConfig, TwoClass, start, track
from helpers import GOLDEN, digest, fast_blob_clip, grow_clip, occlusion_clip


@pytest.mark.slow
def test_paper_preset_reproduces_the_papers_tracker_on_the_dough_clip():
    res = track(make_dough_clip(seed=0, n_frames=80), TrackerConfig.paper(), progress=False, keep_images=False)
    assert digest(res.boxes) == GOLDEN["dough"]


@pytest.mark.slow
def test_paper_preset_reproduces_the_papers_tracker_on_a_real_clip(shared_clips):
    clip = load_clip(shared_clips / "otb_Crossing")
    res = track(clip, TrackerConfig.paper(), progress=False, keep_images=False)
    assert digest(res.boxes) == GOLDEN["otb_Crossing"]


def test_presets_are_what_they_say():
    paper, default = TrackerConfig.paper(), TrackerConfig()
    assert paper.preset == "paper" and default.preset == "default"
    assert (paper.memory.KIND, paper.encoder.name, paper.retina.n, paper.search.radius, paper.retina.max_cells,
            paper.search.scales, paper.recovery) == ("single", "gregor", 8, 10, 70, (1.0,), None)
    assert isinstance(default.memory, TwoClass) and default.encoder.name == "multi" and len(default.search.scales) > 1
    assert (paper.filter, paper.n, paper.recover, default.flat()["memory"]) == ("gregor", 8, False, "two_class")  # flat
    assert TrackerConfig.from_dict(default.to_dict()) == default
    assert TrackerConfig.from_dict(paper.to_dict()) == paper
    assert TrackerConfig.paper(n=6).preset is None






@pytest.mark.slow
def test_default_tracks_a_target_that_grows_2x_and_shrinks_back():
    clip = grow_clip()
    res = track(clip, TrackerConfig(), progress=False, keep_images=False)
    iou = metrics.iou(res.boxes, clip.boxes)
    assert iou.min() >= 0.7, np.round(iou, 2)
    assert res.boxes[:, 2].max() > 1.6 * clip.boxes[0, 2]  # the box did grow with it
    assert res.outputs.scale.shape == (len(clip), 2)


@pytest.mark.slow
def test_default_reacquires_a_target_shown_again_elsewhere():
    clip = occlusion_clip()
    res = track(clip, TrackerConfig(), progress=False, keep_images=False)
    iou = metrics.iou(res.boxes, clip.boxes)
    assert np.all(iou[:15] > 0.7)
    assert not res.outputs.learned[16:25].any()  # nothing learned while the target is gone
    back = np.nonzero(iou[25:] > 0.5)[0]
    assert back.size and back[0] <= 5, np.round(iou[25:], 2)  # found again within 5 frames
    assert np.all(iou[25 + back[0]:] > 0.5)  # and kept


@pytest.mark.slow
def test_default_holds_a_small_fast_target():
    """An 8 x 8 pixel target moving 6 px a frame (three quarters of its side) over a blocky background."""
    clip = fast_blob_clip()
    res = track(clip, TrackerConfig(), progress=False, keep_images=False)  # the outputs (and program) of the tests above
    iou = metrics.iou(res.boxes, clip.boxes)
    assert np.linalg.norm(np.diff(clip.boxes[:, :2], axis=0), axis=1).min() >= 5.6  # it does move that fast
    assert iou.min() >= 0.5, np.round(iou, 2)


@pytest.mark.slow
def test_default_compiles_once_over_a_clip():
    clip = grow_clip(T=8)
    cfg = TrackerConfig()
    trk, state = start(cfg, clip.frame(0), clip.first_box)
    before = trk.step._cache_size()  # the built tracker is shared with other tests' clips (other frame sizes)
    for i in range(1, len(clip)):
        state, out = trk.step(state, clip.frame(i))
    assert trk.step._cache_size() <= before + 1  # (the default vmapped: tests/test_batch.py, 16 lanes)


@pytest.mark.slow
def test_default_mask_is_the_target_support():
    clip = grow_clip(T=6)
    res = track(clip, TrackerConfig(), progress=False, keep_images=False)
    assert res.outputs.mask.dtype == bool and res.outputs.mask.shape[0] == len(clip)
    assert res.outputs.mask[1:].mean() > 0.3  # the target fills most of its box


@pytest.mark.slow
def test_default_batched_over_clips_equals_one_clip_at_a_time():
    """The harness's batched path (vmapped step, the scan's lax.cond turned into a select, frames
    edge-padded to a common size) gives the boxes of track() clip by clip."""
    from jwnn.evaluate import batch

    clips = [grow_clip(T=12), occlusion_clip(T=30)]  # one retina grid, two frame sizes
    cfg = TrackerConfig()
    out = batch.run_batch(clips, cfg, progress=False)
    for clip in clips:
        single = track(clip, cfg, progress=False, keep_images=False)
        np.testing.assert_allclose(out[("drasiw", clip.name)].boxes, single.boxes, atol=1e-3)
