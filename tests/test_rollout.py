"""The compiled rollout (jwnn.track.rollout): chunks of frames give the host loop's outputs bit for
bit (paper and default), for clips in memory or read from files, with one executable per frame size
whatever the clip's length; the segmenter as a stream of its own gives the step's masks; a frame
that cannot be read ends the track before it; the timing adds up. Batches: tests/test_batch.py."""
import jax
import numpy as np
import pytest

from jwnn import timing
from jwnn.clips import load_clip, make_dough_clip
from jwnn.clips.clip import Clip
from jwnn.track import TrackerConfig, start, track, track_batch
from jwnn.track.batch import rollout_batch
from jwnn.track.rollout import CHUNK, compiled, rollout, tracker_chunk
from jwnn.track.tracker import EVAL_OUTPUTS
from helpers import DEFAULT_SMALL, GOLDEN, PAPER_SMALL, blob_clip, digest, same_outputs



@pytest.mark.slow
@pytest.mark.parametrize("cfg", [PAPER_SMALL, TrackerConfig.paper(), TrackerConfig()],
                         ids=["paper-small", "paper", "default"])  # (DEFAULT_SMALL: tests/test_batch.py)
def test_rollout_gives_the_host_loops_outputs_bit_for_bit(cfg):
    clip = blob_clip(T=10, seed=5)
    host = track(clip, cfg, progress=False, path="host")
    scan = track(clip, cfg, progress=False, path="rollout")
    assert host.path == "host" and scan.path == "rollout"
    same_outputs(host.outputs, scan.outputs)
    auto = track(clip, cfg, progress=False, keep_images=False)
    assert auto.path == "rollout" and np.array_equal(auto.boxes, host.boxes)
    assert auto.outputs.mental is None and auto.outputs.retina is None  # not computed: None, no [T, 0]


@pytest.mark.slow
def test_a_clip_read_from_files_takes_the_rollout_with_the_same_outputs(tmp_path):
    """A lazy clip (frames decoded from files, a chunk ahead on a reader thread) and the same clip in
    memory give the same outputs; chunks of 4 frames (the last one short) as one of 32."""
    from jwnn.clips import save_clip

    clip = blob_clip(T=11, seed=4)
    lazy = load_clip(save_clip(clip, tmp_path / "blob"))
    assert not isinstance(lazy.frames, np.ndarray)
    memory = track(clip, TrackerConfig(), progress=False)
    files = track(lazy, TrackerConfig(), progress=False)
    assert files.path == "rollout" and files.timing.decode_seconds >= 0
    same_outputs(memory.outputs, files.outputs)
    small = rollout(TrackerConfig(), clip.frames, clip.first_box, chunk=4)
    same_outputs(memory.outputs, small.outputs)


@pytest.mark.slow
def test_clips_of_one_frame_size_share_one_compiled_chunk():
    """The chunk's executable is keyed by tracker, chunk length and frame size: clips of 7 and 40
    frames (two chunks, the second short) run the one program."""
    cfg = PAPER_SMALL
    short, long = blob_clip(T=7, seed=1), blob_clip(T=40, seed=1)
    a = rollout(cfg, short.frames, short.first_box, streams=False)
    before = [k for k in compiled() if k[0] == "track"]
    b = rollout(cfg, long.frames, long.first_box, streams=False)
    after = [k for k in compiled() if k[0] == "track"]
    assert after == before and (("track", CHUNK, (CHUNK, 64, 80, 3)) in after)
    assert a.timing.frames == 7 and b.timing.frames == 40 and b.outputs.box.shape == (40, 4)
    assert np.array_equal(b.outputs.box, track(long, cfg, progress=False, path="host").boxes)


@pytest.mark.slow
def test_the_compiled_chunk_never_copies_a_frame_out_of_its_buffer():
    """The default's step hands its frame to lax.cond branches (the lost-target search, the segmenter's
    update); a conditional's operand is a buffer, so a loop over ``frames[t]`` copied the whole frame
    every step. The chunk reads frame t in place (FrameOf): no instruction of the compiled chunk
    outside a fusion makes an array of one frame's shape."""
    clip = blob_clip(T=6, seed=1)
    trk, state = start(TrackerConfig(), clip.frame(0), clip.first_box)
    exe, _ = tracker_chunk(trk, state, CHUNK, clip.frames.shape[1:])
    frame_shape = "u8[" + ",".join(map(str, clip.frames.shape[1:])) + "]"
    made, fused = [], False
    for ln in exe.as_text().splitlines():
        if ln.endswith("{") and not ln.startswith(" "):  # a computation; a fused one's values are not buffers
            fused = ln.lstrip("%").startswith(("fused_computation", "wrapped_"))
        elif not fused and "=" in ln:
            value = ln.split("=", 1)[1].strip()
            if value.startswith(frame_shape) and not any(op in value for op in ("parameter(", "bitcast(")):
                made.append(ln.strip()[:160])
    assert made == [], made


@pytest.mark.slow
@pytest.mark.parametrize("T", [3, 6, 13, "davis_dog"])
def test_the_segmenter_as_a_stream_of_its_own_gives_the_steps_masks_bit_for_bit(T, request):
    """``streams=True``: the box tracker's chunks, the segmenter a chunk behind it on a second
    thread (chunks of 2 frames: 6 frames step 5, the last chunk short; 13 step 12, all full; 3
    frames, one chunk): every output and the last state, the segmenter's model included, are those
    of the segmenter inside the step, bit for bit."""
    if isinstance(T, str):
        lazy = load_clip(request.getfixturevalue("shared_clips") / T)
        clip = Clip(lazy.name, lazy.load_all()[:30], lazy.boxes[:30], lazy.valid[:30])
    else:
        clip = blob_clip(T=T, seed=3)
    chunk = 2 if not isinstance(T, str) else 8
    for outputs in (EVAL_OUTPUTS,) if isinstance(T, str) else (EVAL_OUTPUTS, None):  # every output: the blobs
        inside = rollout(TrackerConfig(), clip.frames, clip.first_box, outputs, chunk=chunk, streams=False)
        beside = rollout(TrackerConfig(), clip.frames, clip.first_box, outputs, chunk=chunk, streams=True)
        assert beside.outputs.mask.shape == (len(clip), 128, 128) and beside.timing.frames == len(clip)
        same_outputs(inside.outputs, beside.outputs)
        for a, b in zip(jax.tree.leaves(inside.state), jax.tree.leaves(beside.state)):
            assert np.array_equal(a, b)


def test_a_frame_that_cannot_be_read_ends_the_track_before_it(tmp_path):
    from jwnn.clips import save_clip

    clip = blob_clip(T=12, seed=2)
    folder = save_clip(clip, tmp_path / "blob")
    lazy = load_clip(folder)
    paths = list(lazy.frames.paths)
    paths[7].write_bytes(b"")  # frame 7: an empty file
    res = track(lazy, PAPER_SMALL, progress=False)
    assert res.frames == 7 and res.failure["frame"] == 7 and "0 bytes" in res.failure["error"]
    assert np.array_equal(res.boxes, track(clip, PAPER_SMALL, progress=False).boxes[:7])
    early = rollout(PAPER_SMALL, lazy, lazy.first_box, chunk=4)  # the bad frame inside the second chunk
    assert early.failure["frame"] == 7 and early.outputs.box.shape == (7, 4)


@pytest.mark.slow
def test_rollout_and_host_read_the_same_pixels_on_a_real_clip(shared_clips):
    """davis_parkour, the paper preset: at frame 19 one region row's coordinate is within float32
    rounding of a pixel edge, and a fused multiply-add in one compilation but not the other used to
    read row 80 in the host step and 81 in the scan (jwnn.fusion.rounded); the boxes then
    parted by 300 px."""
    clip = load_clip(shared_clips / "davis_parkour").subclip(0, 24)
    host = track(clip, TrackerConfig.paper(), progress=False, keep_images=False, path="host")
    scan = track(clip, TrackerConfig.paper(), progress=False, keep_images=False, path="rollout")
    assert np.array_equal(host.boxes, scan.boxes)


@pytest.mark.slow
def test_rollout_reproduces_the_paper_golden_on_the_dough_clip():
    res = track(make_dough_clip(seed=0, n_frames=80), TrackerConfig.paper(), progress=False, keep_images=False)
    assert res.path == "rollout" and digest(res.boxes) == GOLDEN["dough"]


def test_batch_and_rollout_refuse_what_they_cannot_take():
    clips = [blob_clip(T=8, seed=0), blob_clip(T=6, seed=1)]
    with pytest.raises(ValueError, match="one frame size and length"):
        track_batch(clips, PAPER_SMALL)
    with pytest.raises(ValueError, match="jittable filter"):
        track(clips[0], TrackerConfig.paper(filter="grabcut"), path="rollout")
    with pytest.raises(ValueError, match="one retina grid"):
        rollout_batch(PAPER_SMALL, np.zeros((2, 3, 64, 80, 3), np.uint8), [[10, 10, 12, 12], [10, 10, 12, 30]])
    with pytest.raises(ValueError, match=r"uint8 RGB frames \[T, H, W, 3\]; got float32"):
        rollout(PAPER_SMALL, np.zeros((3, 64, 80, 3), np.float32), [10, 10, 12, 12])
    with pytest.raises(ValueError, match="path must be"):
        track(clips[0], PAPER_SMALL, path="fast")


class FakeClock:
    """Each reading advances the time by ``tick`` seconds."""

    def __init__(self, tick=0.5):
        self.t, self.tick = 0.0, tick

    def __call__(self):
        self.t += self.tick
        return self.t


def test_the_host_loop_times_steps_apart_from_compile_and_decode(monkeypatch):
    clip = blob_clip(T=6, seed=2)
    track(clip, PAPER_SMALL, progress=False, path="host")  # compiled before the fake clock
    monkeypatch.setattr(timing, "_clock", FakeClock(0.5))
    res = track(clip, PAPER_SMALL, progress=False, path="host")
    # each frame read takes one tick, each step one tick: 5 stepped frames over 5 * 0.5 s
    assert res.step_seconds == pytest.approx(2.5) and res.timing.decode_seconds == pytest.approx(2.5)
    assert res.fps == pytest.approx(5 / 2.5)
    assert res.compile_seconds == pytest.approx(1.0)  # the set-up: frame 0 read, then built and initialised
    assert res.end_to_end_fps == pytest.approx(5 / 5.0)


def test_the_rollouts_timing_adds_up_to_its_wall_time():
    clip = blob_clip(T=40, seed=2)
    track(clip, PAPER_SMALL, progress=False)  # compiled
    t0 = timing.now()
    res = track(clip, PAPER_SMALL, progress=False)
    wall = timing.now() - t0
    t = res.timing
    assert t.path == "rollout" and t.frames == 40 and t.stepped == 39
    assert t.step_seconds > 0 and t.decode_seconds >= 0 and t.compile_seconds >= 0
    assert t.step_seconds + t.decode_seconds + t.compile_seconds <= wall
    assert res.fps == pytest.approx(39 / t.step_seconds)
