"""Batches of clips (jwnn.track.batch): concurrent rollouts, vmapped lanes, groups of lanes and
padded clips of other sizes give each clip's outputs alone; the batched step searches tiles only
when a clip is lost."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jwnn.clips import load_clip
from jwnn.clips.clip import Clip
from jwnn.track import TrackerConfig, build, track, track_batch
from jwnn.track.batch import rollout_batch
from jwnn.track.rollout import rollout
from helpers import DEFAULT_SMALL, PAPER_SMALL, blob_clip, occlusion_clip, same_outputs

@pytest.mark.slow
@pytest.mark.parametrize("cfg", [PAPER_SMALL], ids=["paper"])  # each clip its own rollout: the default's is test_rollout's
def test_concurrent_batch_equals_each_clip_alone_bit_for_bit(cfg):
    clips = [blob_clip(T=8, seed=s) for s in range(3)]
    alone = [track(c, cfg, progress=False, keep_images=False) for c in clips]
    batch = track_batch(clips, cfg, threads=2)  # each clip its own rollout, two at a time
    for a, b in zip(alone, batch):
        same_outputs(a.outputs, b.outputs)
    assert batch[0].path == "rollout" and np.isfinite(batch[0].fps)


@pytest.mark.slow
@pytest.mark.parametrize("cfg", [PAPER_SMALL, DEFAULT_SMALL], ids=["paper", "default"])
def test_vmapped_batch_equals_each_clip_alone(cfg):
    clips = [blob_clip(T=8, seed=s) for s in range(3)]
    alone = [track(c, cfg, progress=False, keep_images=False) for c in clips]
    batch = track_batch(clips, cfg, lanes=3)
    for a, b in zip(alone, batch):
        if cfg is PAPER_SMALL:  # integer counts: bit for bit
            assert np.array_equal(a.boxes, b.boxes)
            assert np.array_equal(a.outputs.mi_centre, b.outputs.mi_centre)
        else:  # float scores, a lost clip in the batch: another program may sum them in another order
            assert np.allclose(a.boxes, b.boxes, atol=1e-4)
            assert np.allclose(a.outputs.mi_centre, b.outputs.mi_centre, atol=1e-4)
        assert np.array_equal(a.outputs.mask, b.outputs.mask)


@pytest.mark.slow
def test_padded_clips_of_other_sizes_batch_on_one_grid_as_alone():
    from jwnn.evaluate.lanes import pad_into

    a, b = blob_clip(T=6, seed=0), blob_clip(T=6, H=56, W=70, seed=1)
    frames = np.zeros((2, 6, 64, 80, 3), np.uint8)
    for k, c in enumerate((a, b)):
        for t in range(6):
            pad_into(frames[k, t], c.frames[t])
    hw = np.array([a.frame_shape, b.frame_shape], np.float32)
    boxes = np.stack([a.first_box, b.first_box])
    both = rollout_batch(PAPER_SMALL, frames, boxes, grid=(10, 10), frame_hw=hw)
    for k, c in enumerate((a, b)):
        alone = rollout(PAPER_SMALL, c.frames, c.first_box, grid=(10, 10))
        assert np.array_equal(both.outputs.box[k], alone.outputs.box)
    assert both.timing.clips == 2 and both.timing.stepped == 10


@pytest.mark.slow
def test_batch_in_groups_of_lanes_equals_all_at_once():
    clips = [blob_clip(T=6, seed=s) for s in range(3)]
    frames = np.stack([c.frames for c in clips])
    boxes = np.stack([c.first_box for c in clips])
    whole = rollout_batch(PAPER_SMALL, frames, boxes, lanes=3)
    groups = rollout_batch(PAPER_SMALL, frames, boxes, lanes=2)  # 2 + 1 (filled up with a copy)
    threaded = rollout_batch(PAPER_SMALL, frames, boxes, threads=2)  # the default: concurrent rollouts
    assert np.array_equal(whole.outputs.box, groups.outputs.box) and groups.timing.clips == 3
    assert np.array_equal(whole.outputs.box, threaded.outputs.box) and threaded.timing.clips == 3
    assert groups.timing.stepped == 15 and threaded.timing.stepped == 15
    assert jax.tree.leaves(threaded.state)[0].shape[0] == 3  # each clip's last state, clip axis first


@pytest.mark.slow
def test_default_vmapped_lanes_equal_each_clip_alone_on_real_clips(shared_clips):
    """The default preset on four DAVIS clips, vmapped 4 at a time: each clip's boxes are
    the clip's alone, bit for bit. They parted before grey's products were rounded apart (a census
    tie at davis_dance-twirl's frame 0 came out otherwise under vmap) and before the score maps
    were summed in fixed point (4 lanes reduced the float sum over the RAMs in another order:
    davis_blackswan, frame 1)."""
    from jwnn.evaluate.batch import common_retina
    from jwnn.evaluate.lanes import pad_into

    names = ("davis_blackswan", "davis_dance-twirl", "davis_dog", "davis_parkour")
    lazy = [load_clip(shared_clips / n) for n in names]
    T = 8
    H, W = max(c.frame_shape[0] for c in lazy), max(c.frame_shape[1] for c in lazy)
    frames = np.zeros((len(lazy), T, H, W, 3), np.uint8)
    for k, c in enumerate(lazy):
        for t in range(T):
            pad_into(frames[k, t], c.frame(t))
    boxes = np.stack([c.first_box for c in lazy])
    hw = np.array([c.frame_shape for c in lazy], np.float32)
    cfg = TrackerConfig()
    grid = common_retina(cfg, lazy, "median")
    alone = rollout_batch(cfg, frames, boxes, grid=grid, frame_hw=hw, threads=1)
    for lanes in (4,):  # (2 lanes parted on the census tie too; one vmapped width keeps the test)
        vmapped = rollout_batch(cfg, frames, boxes, grid=grid, frame_hw=hw, lanes=lanes)
        parted = [n for k, n in enumerate(names) if not np.array_equal(alone.outputs.box[k], vmapped.outputs.box[k])]
        assert not parted, (lanes, parted)


@pytest.mark.slow
def test_default_step_vmapped_16_wide_with_every_output_equals_the_clip_alone(shared_clips):
    """The lane scheduler's step (every output, ``vmap`` over 16 lanes: ``jwnn.evaluate.lanes`` on
    one device) gives the clip's own positions, bit for bit. Before the scale probes' sizes were
    rounded apart (``size * factor``, then ``size - size_p``), the single clip's step contracted
    the product and the difference into one fused multiply-add and the 16-wide step did not:
    davis_horsejump-high parted at frame 1 by one ulp, and on the sharded batch 4 devices against 1
    differed by 3e-5 px."""
    clip = load_clip(shared_clips / "davis_horsejump-high")
    cfg = TrackerConfig()
    box = np.asarray(clip.first_box, np.float32)
    trk = build(cfg, cfg.retina_for(box[2:]))
    B, frames = 16, [clip.frame(t) for t in range(3)]
    lanes = lambda a: jnp.broadcast_to(jnp.asarray(a), (B,) + np.shape(a))
    hw = np.asarray(clip.frame_shape, np.float32)
    states = jax.vmap(trk.init)(lanes(frames[0]), lanes(box), lanes(hw))
    state = trk.init(frames[0], box, hw)
    vstep = jax.jit(jax.vmap(trk.step))
    for t in (1, 2):
        states, _ = vstep(states, lanes(frames[t]))
        state, _ = trk.step(state, frames[t])
        assert all(np.array_equal(np.asarray(p), np.asarray(state.pos)) for p in states.pos), t


@pytest.mark.slow
def test_batched_step_searches_tiles_only_when_a_clip_is_lost_and_equals_vmap():
    lost = occlusion_clip()  # the target hides for 10 frames: the tracker is lost, then searches tiles
    other = Clip("shifted", np.roll(lost.load_all(), 7, axis=2), lost.boxes + np.float32([7, 0, 0, 0]), lost.valid)
    cfg = TrackerConfig()
    alone = [track(c, cfg, progress=False, keep_images=False) for c in (lost, other)]
    assert alone[0].outputs.learned.size and not alone[0].outputs.learned[16:25].any()  # it did get lost
    batch = track_batch([lost, other], cfg, lanes=2)  # vmapped: batch_step
    for a, b in zip(alone, batch):
        assert np.allclose(a.boxes, b.boxes, atol=1e-3)  # float scores: vmap may sum in another order
