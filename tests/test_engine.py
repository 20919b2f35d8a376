"""The driver (jwnn.track.engine): the whole clip as one lax.scan gives the host loop's boxes bit for
bit (paper and default), a vmapped batch gives each clip's boxes alone, and every fps follows the one
timing rule (jwnn.timing) on a fake timer."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jwnn import metrics, timing
from jwnn.clips import make_dough_clip
from jwnn.clips.clip import Clip
from jwnn.track import TrackerConfig, engine, track, track_batch
from test_default_tracker import GOLDEN, _digest
from test_tracker import SMALL, blob_clip

PAPER = TrackerConfig.paper(**SMALL)
DEFAULT = TrackerConfig(radius=3, max_cells=10)


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT, TrackerConfig.paper(), TrackerConfig()],
                         ids=["paper-small", "default-small", "paper", "default"])
def test_scan_gives_the_host_loops_boxes_bit_for_bit(cfg):
    clip = blob_clip(T=10, seed=5)
    host = track(clip, cfg, progress=False, path="host")
    scan = track(clip, cfg, progress=False, path="scan")
    assert host.path == "host" and scan.path == "scan"
    assert np.array_equal(host.boxes, scan.boxes)
    for f, a, b in zip(host.outputs._fields, host.outputs, scan.outputs):
        if f == "support":  # a float sum over RAMs the scan's fusion may order otherwise (last bit)
            assert np.allclose(a, b, rtol=1e-6, atol=1e-6)
        else:  # the response maps, the memory's image, the mask: bit for bit
            assert np.array_equal(a, b), f
    auto = track(clip, cfg, progress=False, keep_images=False)
    assert auto.path == "scan" and np.array_equal(auto.boxes, host.boxes) and auto.outputs.mental.shape == (10, 0)


def test_the_compiled_scan_never_copies_a_frame_out_of_the_clip():
    """The default's step hands its frame to lax.cond branches (the lost-target scan, the segmenter's
    update); a conditional's operand is a buffer, so a scan over ``frames[t]`` copied the whole frame
    every step (1.2 MB at 480 x 854). The scan reads frame t in place (FrameOf): no instruction of the
    compiled scan makes an array of one frame's shape."""
    clip = blob_clip(T=6, seed=1)
    frames = jnp.asarray(clip.frames[1:])
    trk, state = engine.start(TrackerConfig(), clip.frame(0), clip.first_box)
    exe, _ = engine._compiled_scan(trk, state, frames, False)
    frame_shape = "u8[" + ",".join(map(str, frames.shape[1:])) + "]"
    made, fused = [], False
    for ln in exe.as_text().splitlines():
        if ln.endswith("{") and not ln.startswith(" "):  # a computation; a fused one's values are not buffers
            fused = ln.lstrip("%").startswith(("fused_computation", "wrapped_"))
        elif not fused and "=" in ln:
            value = ln.split("=", 1)[1].strip()
            if value.startswith(frame_shape) and not any(op in value for op in ("parameter(", "bitcast(")):
                made.append(ln.strip()[:160])
    assert made == [], made
    assert np.array_equal(track(clip, TrackerConfig(), progress=False, keep_images=False, path="scan").boxes,
                          track(clip, TrackerConfig(), progress=False, keep_images=False, path="host").boxes)


@pytest.mark.parametrize("T", [3, 6, 13, "davis_dog"])
def test_the_segmenter_as_a_stream_of_its_own_gives_the_steps_masks_bit_for_bit(T, request):
    """``scan_clip(streams=True)``: the box tracker's scan in SEG_CHUNKS chunks (the last chunk ends
    early: 6 frames step 5 in chunks of 2; 13 step 12 in chunks of 3, all full; 3 frames are too
    few to cut and take the one scan), the segmenter a chunk behind it on a second thread: every
    output, the masks and the last state, the segmenter's model included, are the scan's with the
    segmenter inside the step, bit for bit."""
    from jwnn.clips import load_clip
    from jwnn.track.tracker import EVAL_OUTPUTS
    if isinstance(T, str):
        lazy = load_clip(request.getfixturevalue("shared_clips") / T)
        clip = Clip(lazy.name, lazy.load_all()[:30], lazy.boxes[:30], lazy.valid[:30])
    else:
        clip = blob_clip(T=T, seed=3)
    for outputs in (EVAL_OUTPUTS, None):
        inside = engine.scan_clip(TrackerConfig(), clip.frames, clip.first_box, outputs, streams=False)
        beside = engine.scan_clip(TrackerConfig(), clip.frames, clip.first_box, outputs, streams=True)
        assert beside.outputs.mask.shape == (len(clip), 128, 128) and beside.timing.frames == len(clip)
        for f, a, b in zip(inside.outputs._fields, inside.outputs, beside.outputs):
            assert np.array_equal(a, b), f
        for a, b in zip(jax.tree.leaves(inside.state), jax.tree.leaves(beside.state)):
            assert np.array_equal(a, b)


def test_scan_and_host_read_the_same_pixels_on_a_real_clip(shared_clips):
    """davis_parkour, the paper preset: at frame 19 one region row's coordinate is within float32
    rounding of a pixel edge, and a fused multiply-add in one compilation but not the other used to
    read row 80 in the host step and 81 in the scan (jwnn.fusion.rounded); the boxes then
    parted by 300 px."""
    from jwnn.clips import load_clip
    lazy = load_clip(shared_clips / "davis_parkour")
    clip = Clip(lazy.name, lazy.load_all()[:24], lazy.boxes[:24], lazy.valid[:24])
    host = track(clip, TrackerConfig.paper(), progress=False, keep_images=False, path="host")
    scan = track(clip, TrackerConfig.paper(), progress=False, keep_images=False, path="scan")
    assert np.array_equal(host.boxes, scan.boxes)


def test_scan_reproduces_the_paper_golden_on_the_dough_clip():
    lazy = make_dough_clip(seed=0, n_frames=80)
    clip = Clip(lazy.name, lazy.load_all(), lazy.boxes, lazy.valid)
    res = track(clip, TrackerConfig.paper(), progress=False, keep_images=False)
    assert res.path == "scan" and _digest(res.boxes) == GOLDEN["dough"]


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT], ids=["paper", "default"])
def test_concurrent_batch_equals_each_clip_alone_bit_for_bit(cfg):
    clips = [blob_clip(T=8, seed=s) for s in range(3)]
    alone = [track(c, cfg, progress=False, keep_images=False) for c in clips]
    batch = track_batch(clips, cfg, threads=2)  # each clip its own scan, two at a time
    for a, b in zip(alone, batch):
        for f, x, y in zip(a.outputs._fields, a.outputs, b.outputs):
            assert np.array_equal(x, y), f
    assert batch[0].path == "scan" and np.isfinite(batch[0].fps)


@pytest.mark.parametrize("cfg", [PAPER, DEFAULT], ids=["paper", "default"])
def test_vmapped_batch_equals_each_clip_alone(cfg):
    clips = [blob_clip(T=8, seed=s) for s in range(3)]
    alone = [track(c, cfg, progress=False, keep_images=False) for c in clips]
    batch = track_batch(clips, cfg, lanes=3)
    for a, b in zip(alone, batch):
        if cfg is PAPER:  # integer counts: bit for bit
            assert np.array_equal(a.boxes, b.boxes)
            assert np.array_equal(a.outputs.mi_centre, b.outputs.mi_centre)
        else:  # float scores, a lost clip in the batch: another program may sum them in another order
            assert np.allclose(a.boxes, b.boxes, atol=1e-4)
            assert np.allclose(a.outputs.mi_centre, b.outputs.mi_centre, atol=1e-4)
        assert np.array_equal(a.outputs.mask, b.outputs.mask)


def test_batch_and_scan_refuse_what_they_cannot_take():
    clips = [blob_clip(T=8, seed=0), blob_clip(T=6, seed=1)]
    with pytest.raises(ValueError, match="one frame size and length"):
        track_batch(clips, PAPER)
    lazy = make_dough_clip(seed=0, n_frames=30)
    with pytest.raises(ValueError, match="in-memory uint8 frames"):
        track(lazy, PAPER, path="scan")
    with pytest.raises(ValueError, match="one retina grid"):
        engine.scan_clips(PAPER, np.zeros((2, 3, 64, 80, 3), np.uint8), [[10, 10, 12, 12], [10, 10, 12, 30]])


class FakeClock:
    """Each reading advances the time by ``tick`` seconds."""

    def __init__(self, tick=0.5):
        self.t, self.tick = 0.0, tick

    def __call__(self):
        self.t += self.tick
        return self.t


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


def test_host_driver_times_steps_apart_from_compile_and_decode(monkeypatch):
    clip = blob_clip(T=6, seed=2)
    track(clip, PAPER, progress=False, path="host")  # compiled before the fake clock
    clock = FakeClock(0.5)
    monkeypatch.setattr(timing, "_clock", clock)
    res = track(clip, PAPER, progress=False, path="host")
    # each frame read takes one tick, each step one tick: 5 stepped frames over 5 * 0.5 s
    assert res.step_seconds[0] == 0.0 and np.allclose(res.step_seconds[1:], 0.5)
    assert np.allclose(res.decode_seconds, 0.5)
    assert res.fps == pytest.approx(5 / 2.5) and res.compile_seconds == pytest.approx(0.5)
    assert res.end_to_end_fps == pytest.approx(5 / 5.0)
    scan = track(clip, PAPER, progress=False, path="scan")  # the scan: one tick over the 5 steps
    assert scan.fps == pytest.approx(5 / 0.5) and scan.timing.path == "scan"


def test_padded_clips_of_other_sizes_batch_on_one_grid_as_alone():
    from jwnn.evaluate.batch import pad_into

    a, b = blob_clip(T=6, seed=0), blob_clip(T=6, H=56, W=70, seed=1)
    frames = np.zeros((2, 6, 64, 80, 3), np.uint8)
    for k, c in enumerate((a, b)):
        for t in range(6):
            pad_into(frames[k, t], c.frames[t])
    hw = np.array([a.frame_shape, b.frame_shape], np.float32)
    boxes = np.stack([a.first_box, b.first_box])
    both = engine.scan_clips(PAPER, frames, boxes, grid=(10, 10), frame_hw=hw)
    for k, c in enumerate((a, b)):
        alone = engine.scan_clip(PAPER, c.frames, c.first_box, grid=(10, 10))
        assert np.array_equal(both.outputs.box[k], alone.outputs.box)
    assert both.timing.clips == 2 and both.timing.stepped == 10


def test_batch_in_chunks_of_lanes_equals_all_at_once():
    clips = [blob_clip(T=6, seed=s) for s in range(3)]
    frames = np.stack([c.frames for c in clips])
    boxes = np.stack([c.first_box for c in clips])
    whole = engine.scan_clips(PAPER, frames, boxes, lanes=3)
    chunks = engine.scan_clips(PAPER, frames, boxes, lanes=2)  # 2 + 1 (filled up with a copy)
    threaded = engine.scan_clips(PAPER, frames, boxes, threads=2)  # the default: concurrent scans
    assert np.array_equal(whole.outputs.box, chunks.outputs.box) and chunks.timing.clips == 3
    assert np.array_equal(whole.outputs.box, threaded.outputs.box) and threaded.timing.clips == 3
    assert chunks.timing.stepped == 15 and threaded.timing.stepped == 15
    assert jax.tree.leaves(threaded.state)[0].shape[0] == 3  # each clip's last state, clip axis first


def test_default_vmapped_lanes_equal_each_clip_alone_on_real_clips(shared_clips):
    """The default preset on four DAVIS clips, vmapped 2 and 4 at a time: each clip's boxes are
    the clip's alone, bit for bit. They parted before grey's products were rounded apart (a census
    tie at davis_dance-twirl's frame 0 came out otherwise under vmap) and before the score maps
    were summed in fixed point (4 lanes reduced the float sum over the RAMs in another order:
    davis_blackswan, frame 1)."""
    from jwnn.clips import load_clip
    from jwnn.evaluate.batch import common_retina, pad_into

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
    alone = engine.scan_clips(cfg, frames, boxes, grid=grid, frame_hw=hw, threads=1)
    for lanes in (2, 4):
        vmapped = engine.scan_clips(cfg, frames, boxes, grid=grid, frame_hw=hw, lanes=lanes)
        parted = [n for k, n in enumerate(names) if not np.array_equal(alone.outputs.box[k], vmapped.outputs.box[k])]
        assert not parted, (lanes, parted)


def test_default_step_vmapped_16_wide_with_every_output_equals_the_clip_alone(shared_clips):
    """The lane scheduler's step (every output, ``vmap`` over 16 lanes: ``jwnn.evaluate.batch`` on
    one device) gives the clip's own positions, bit for bit. Before the scale probes' sizes were
    rounded apart (``size * factor``, then ``size - size_p``), the single clip's step contracted
    the product and the difference into one fused multiply-add and the 16-wide step did not:
    davis_horsejump-high parted at frame 1 by one ulp, and on the sharded batch 4 devices against 1
    differed by 3e-5 px."""
    from jwnn.clips import load_clip
    from jwnn.track.tracker import build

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


def test_batched_step_scans_only_when_a_clip_is_lost_and_equals_vmap():
    from test_default_tracker import occlusion_clip

    lost = occlusion_clip()  # the target hides for 10 frames: the tracker is lost, then scans
    other = Clip("shifted", np.roll(lost.load_all(), 7, axis=2), lost.boxes + np.float32([7, 0, 0, 0]), lost.valid)
    cfg = TrackerConfig()
    alone = [track(c, cfg, progress=False, keep_images=False) for c in (lost, other)]
    assert alone[0].outputs.learned.size and not alone[0].outputs.learned[16:25].any()  # it did get lost
    batch = track_batch([lost, other], cfg, lanes=2)  # vmapped: batch_step
    for a, b in zip(alone, batch):
        assert np.allclose(a.boxes, b.boxes, atol=1e-3)  # float scores: vmap may sum in another order
