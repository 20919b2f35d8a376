"""Clip, loaders and their error messages; the real clips in ../shared/clips (first/last frame only)."""
import json
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest

from jwnn.clips import (
    Clip,
    ClipError,
    list_clips,
    load_clip,
    load_frames,
    load_otb,
    load_video,
    read_boxes,
    save_clip,
)
from jwnn.errors import FrameError, NeedsBoxError


def _write_frames(folder: Path, n=5, size=(32, 24), ext=".png", start=1):
    folder.mkdir(parents=True, exist_ok=True)
    W, H = size
    for i in range(n):
        img = np.zeros((H, W, 3), np.uint8)
        img[:, :, 2] = 10 * i  # BGR red channel = 10 i
        img[2:6, 3:9, 0] = 200  # BGR blue patch
        cv2.imwrite(str(folder / f"{start + i:04d}{ext}"), img)


def _otb(tmp_path, n=5, rows=None, delim=","):
    d = tmp_path / "seq"
    _write_frames(d / "img", n)
    if rows is None:
        rows = [delim.join(str(v) for v in (2 + i, 3, 10, 8)) for i in range(n)]
    (d / "groundtruth_rect.txt").write_text("\n".join(rows) + "\n")
    return d


# ----------------------------------------------------------------------------- Clip itself
def test_clip_from_array():
    frames = np.zeros((4, 20, 30, 3), np.uint8)
    boxes = np.array([[1, 2, 5, 6]] * 4, float)
    boxes[3] = np.nan
    c = Clip("a", frames, boxes, fps=25, phases=[("p", 0, 2), ("q", 2, 4)])
    assert len(c) == 4 and c.frame_shape == (20, 30) and c.fps == 25.0
    assert c.valid.tolist() == [True, True, True, False]
    assert c.first_box.tolist() == [1, 2, 5, 6]
    assert c.load_all().shape == (4, 20, 30, 3)
    assert sum(1 for _ in c) == 4
    sub = c.phase("q")
    assert len(sub) == 2 and sub.phases == [("q", 0, 2)] and sub.valid.tolist() == [True, False]
    assert "4 frames 30x20" in repr(c)


def test_clip_errors():
    ok = np.zeros((3, 20, 30, 3), np.uint8)
    box = np.array([[1, 2, 5, 6]] * 3, float)
    with pytest.raises(ClipError, match="no frames"):
        Clip("a", np.zeros((0, 20, 30, 3), np.uint8), np.zeros((0, 4)))
    with pytest.raises(ClipError, match="2 boxes for 3 frames"):
        Clip("a", ok, box[:2])
    bad = box.copy()
    bad[0, 2] = 0
    with pytest.raises(ClipError, match="first box .* invalid or empty"):
        Clip("a", ok, bad)
    out = box.copy()
    out[0, :2] = [100, 100]
    with pytest.raises(ClipError, match="outside the 30x20 frame"):
        Clip("a", ok, out)
    with pytest.raises(ClipError, match="phase 'x'"):
        Clip("a", ok, box, phases=[("x", 1, 9)])
    with pytest.raises(ClipError, match="uint8"):
        Clip("a", ok.astype(np.float32), box)


def test_changing_size_lazily_and_by_check():
    frames = [np.zeros((20, 30, 3), np.uint8)] * 3 + [np.zeros((21, 30, 3), np.uint8)]
    c = Clip("a", frames, np.array([[1, 2, 5, 6]] * 4, float))  # constructing decodes frame 0 only
    c.frame(2)
    with pytest.raises(ClipError, match="changing size: frame 3 is 30x21 but frame 0 is 30x20"):
        c.frame(3)
    with pytest.raises(ClipError, match="changing size"):
        c.check(full=True)


# ----------------------------------------------------------------------------- loaders
@pytest.mark.parametrize("delim", [",", "\t", " ", "  \t "])
def test_load_otb_delimiters(tmp_path, delim):
    c = load_otb(_otb(tmp_path, delim=delim))
    assert len(c) == 5 and c.name == "seq" and c.frame_shape == (24, 32)
    assert c.boxes[:, 0].tolist() == [2, 3, 4, 5, 6] and c.valid.all() and c.fps == 30.0
    f = c.frame(3)
    assert f.dtype == np.uint8 and f[0, 0].tolist() == [30, 0, 0]  # converted to RGB
    assert f[3, 4].tolist() == [30, 0, 200]


def test_nan_and_empty_rows_are_invalid_and_bad_rows_are_errors(tmp_path):
    rows = ["2,3,10,8", "NaN,NaN,NaN,NaN", "", "4,3,inf,8", "4,3,-1,8", "5,3,10,8"]
    c = load_otb(_otb(tmp_path, n=6, rows=rows))
    assert c.valid.tolist() == [True, False, False, False, False, True]
    assert np.isnan(c.boxes[1]).all() and np.isnan(c.boxes[2]).all()
    for k, (row, what) in enumerate([("oops", r"line 2: 'oops' is not a number"),
                                     ("4,3,10", r"line 2: 3 numbers; a row is 4"),
                                     ("hello world", r"line 2: 'hello' is not a number")]):
        d = _otb(tmp_path / f"bad{k}", n=3, rows=["2,3,10,8", row, "5,3,10,8"])
        with pytest.raises(ClipError, match=rf"groundtruth_rect\.txt, {what}"):
            load_otb(d)


def test_polygon_rows_become_hulls(tmp_path):
    f = tmp_path / "gt.txt"
    f.write_text("1,2,11,2,11,22,1,22\n")
    assert read_boxes(f).tolist() == [[1, 2, 10, 20]]


def test_gt_count_mismatch_warns_and_cuts(tmp_path):
    rows = [f"{2 + i},3,10,8" for i in range(7)]
    with pytest.warns(UserWarning, match=r"7 ground-truth rows for 5 frames \(2 more ground-truth"):
        c = load_otb(_otb(tmp_path, n=5, rows=rows))
    assert len(c) == 5 and len(c.boxes) == 5
    rows = [f"{2 + i},3,10,8" for i in range(3)]
    d = tmp_path / "b"
    _write_frames(d / "img", 5)
    (d / "groundtruth_rect.txt").write_text("\n".join(rows))
    with pytest.warns(UserWarning, match=r"3 ground-truth rows for 5 frames \(2 more frames\)"):
        c = load_otb(d)
    assert len(c) == 3 and len(c.frames) == 3


def test_fps_file_and_masks(tmp_path):
    d = _otb(tmp_path)
    (d / "fps.txt").write_text("12.5\n")
    (d / "masks").mkdir()
    for i in range(5):
        m = np.zeros((24, 32), np.uint8)
        m[3:11, 2 + i : 12 + i] = 255
        cv2.imwrite(str(d / "masks" / f"{1 + i:04d}.png"), m)
    c = load_clip(d)
    assert c.fps == 12.5
    assert c.mask(2).dtype == bool and c.mask(2).sum() == 80
    c.check(full=True)


def test_unreadable_frame_names_the_file(tmp_path):
    d = _otb(tmp_path)
    (d / "img" / "0003.png").write_bytes(b"not an image")
    c = load_otb(d)
    with pytest.raises(ClipError, match=r"unreadable frame: .*0003\.png"):
        c.check(full=True)
    c.check(full=False)  # first and last are fine


def test_missing_and_empty(tmp_path):
    with pytest.raises(ClipError, match="does not exist"):
        load_clip(tmp_path / "nope")
    (tmp_path / "empty" / "img").mkdir(parents=True)
    (tmp_path / "empty" / "groundtruth_rect.txt").write_text("1,1,2,2\n")
    with pytest.raises(ClipError, match="no frames"):
        load_clip(tmp_path / "empty")
    d = tmp_path / "nogt"
    _write_frames(d, 3)
    with pytest.raises(NeedsBoxError, match="no ground truth .* and no first box"):
        load_clip(d)


def test_first_box_outside_frame(tmp_path):
    d = _otb(tmp_path, rows=["100,100,10,10"] * 5)
    with pytest.raises(ClipError, match="outside the 32x24 frame"):
        load_otb(d)


def test_load_frames_with_box(tmp_path):
    d = tmp_path / "plain"
    _write_frames(d, 4, ext=".jpg")
    c = load_clip(d, box=(1, 2, 5, 6))
    assert len(c) == 4 and c.valid.tolist() == [True, False, False, False]
    assert load_frames(d, "1 2 5 6".split()).first_box.tolist() == [1, 2, 5, 6]
    with pytest.raises(ClipError, match="w > 0"):
        load_frames(d, (1, 2, 0, 6))


def test_plain_list_of_paths(tmp_path):
    d = tmp_path / "l"
    _write_frames(d, 3)
    c = Clip("l", sorted(str(p) for p in d.iterdir()), np.array([[1, 1, 4, 4]] * 3, float))
    assert c.frame(2)[0, 0].tolist() == [20, 0, 0]


def test_natural_sort(tmp_path):
    d = tmp_path / "nat"
    d.mkdir()
    for i in (1, 2, 10):
        img = np.full((8, 8, 3), i, np.uint8)
        cv2.imwrite(str(d / f"{i}.png"), img)
    c = load_frames(d, (0, 0, 2, 2))
    assert [int(c.frame(i)[0, 0, 0]) for i in range(3)] == [1, 2, 10]


def test_otb_box_override(tmp_path):
    c = load_clip(_otb(tmp_path), box=(1, 1, 4, 4))
    assert c.first_box.tolist() == [1, 1, 4, 4] and c.boxes[1, 0] == 3


def test_video(tmp_path):
    path = tmp_path / "v.avi"
    W, H, n = 48, 32, 6
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (W, H))
    if not wr.isOpened():
        pytest.skip("no MJPG writer in this OpenCV build")
    for i in range(n):
        img = np.full((H, W, 3), 40 * i, np.uint8)
        wr.write(img)
    wr.release()
    c = load_video(path, box=(2, 2, 10, 10))
    assert len(c) == n and c.fps == pytest.approx(15.0) and c.frame_shape == (H, W)
    assert abs(int(c.frame(3)[5, 5, 0]) - 120) < 8
    assert abs(int(c.frame(1)[5, 5, 0]) - 40) < 8  # going back reopens
    gt = np.tile([2.0, 2, 10, 10], (n + 2, 1))
    with pytest.warns(UserWarning, match="2 more ground-truth rows"):
        c2 = load_video(path, gt=gt)
    assert len(c2) == n and len(c2.load_all()) == n
    (tmp_path / "v.txt").write_text("\n".join(["2,2,10,10"] * n))
    assert load_clip(path).valid.all()
    with pytest.raises(NeedsBoxError, match="no ground truth .* and no first box"):
        load_video(path)


# ----------------------------------------------------------------------------- real clips
def test_real_clips(shared_clips):
    roots = list_clips(shared_clips)
    listed = sorted(s["name"] for s in json.loads((shared_clips / "manifest.json").read_text())["sequences"])
    assert sorted(p.name for p in roots) == listed  # every clip of the manifest (31 on 2026-12-22), nothing else
    for root in roots:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # every real clip has exactly one GT row per frame
            c = load_clip(root)
        n_files = len([p for p in (root / "img").iterdir() if p.is_file()])
        assert len(c) == n_files == len(c.boxes), root.name
        assert c.valid.all(), root.name
        c.check(full=False)  # decodes first and last frame only
        if root.name.startswith("davis_"):
            assert c.masks is not None and c.mask(0).shape == c.frame_shape


# ----------------------------------------------------------------------------- property: parsing
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_num = st.floats(-1e4, 1e4, allow_nan=False, allow_infinity=False, width=32)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.tuples(_num, _num, _num, _num), min_size=1, max_size=12),
    st.lists(st.sampled_from([",", "\t", " ", ", ", " \t", ";"]), min_size=1, max_size=3),
)
def test_read_boxes_roundtrip(tmp_path_factory, rows, delims):
    f = tmp_path_factory.mktemp("gt") / "g.txt"
    lines = [delims[i % len(delims)].join(repr(float(v)) for v in r) for i, r in enumerate(rows)]
    f.write_text("\n".join(lines) + "\n\n")
    np.testing.assert_array_equal(read_boxes(f), np.array(rows, dtype=np.float64))


# ----------------------------------------------------------------------------- property: bad ground truth
_token = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "NaN", "inf", "-inf", "1e400", "-1e400", "0", "-3", "1e308", "hello", "x", "--", "1,2"]),
)
_line = st.tuples(st.lists(_token, min_size=0, max_size=9), st.sampled_from([",", "\t", " ", ";", ", "]))


def _meaning(fields):
    """The documented meaning of one line: None (no truth), a [4] row, or 'error'."""
    fields = [f for g in fields for f in g.replace(";", ",").replace(" ", ",").replace("\t", ",").split(",") if f]
    if not fields:
        return None
    try:
        vals = [float(f) for f in fields]
    except ValueError:
        return "error"
    if len(vals) == 4:
        return vals
    if len(vals) == 8:
        xs, ys = np.array(vals[0::2]), np.array(vals[1::2])
        with np.errstate(invalid="ignore"):
            return [xs.min(), ys.min(), xs.max() - xs.min(), ys.max() - ys.min()]
    return "error"


@settings(max_examples=150, deadline=None)
@given(st.lists(_line, min_size=0, max_size=8), st.integers(0, 2))
def test_read_boxes_accepts_with_the_documented_meaning_or_raises_clip_error(tmp_path_factory, lines, blank_tail):
    f = tmp_path_factory.mktemp("gt") / "g.txt"
    texts = [sep.join(tokens) for tokens, sep in lines]
    f.write_text("\n".join(texts) + "\n" * blank_tail)
    kept = list(texts)
    while kept and not kept[-1].strip():
        kept.pop()
    meanings = [_meaning([t]) for t in kept]
    try:
        boxes = read_boxes(f)
    except ClipError as e:
        bad = next(i for i, m in enumerate(meanings) if isinstance(m, str))
        assert f"line {bad + 1}:" in str(e) and str(f) in str(e)
        return
    assert not any(isinstance(m, str) for m in meanings)
    assert boxes.shape == (len(kept), 4) and boxes.dtype == np.float64
    for row, m in zip(boxes, meanings):
        np.testing.assert_array_equal(row, np.full(4, np.nan) if m is None else np.array(m, np.float64))


@pytest.fixture(scope="module")
def frames_folder(tmp_path_factory):
    d = tmp_path_factory.mktemp("frames")
    _write_frames(d, n=3)
    return d


_coord = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -1.0, 1e300, 5.0, 31.0]))


@settings(max_examples=80, deadline=None)
@given(st.tuples(_coord, _coord, _coord, _coord))
def test_first_box_is_a_clip_or_a_clip_error(frames_folder, box):
    from jwnn.cli.common import parse_box

    try:
        clip = load_frames(frames_folder, box)
    except ClipError:
        ok = False
    else:
        ok = True
        assert clip.valid[0] and np.array_equal(clip.first_box, np.array(box, np.float64))
    x, y, w, h = box
    with np.errstate(over="ignore"):
        inside = bool(np.all(np.isfinite(box)) and w > 0 and h > 0 and x < 32 and y < 24 and x + w > 0 and y + h > 0)
    assert ok == inside  # accepted exactly when finite, not empty and overlapping the 32 x 24 frame
    assert parse_box(",".join(repr(v) for v in box)) == tuple(float(v) for v in box) or np.isnan(box).any()


# ----------------------------------------------------------------------------- damaged frames
def test_cut_frames_are_detected_and_can_be_skipped(tmp_path):
    d = _otb(tmp_path, n=6)
    files = sorted((d / "img").iterdir())
    data = files[2].read_bytes()
    files[2].write_bytes(data[: len(data) // 2])  # a PNG cut short
    files[4].write_bytes(b"")
    c = load_otb(d)
    with pytest.raises(FrameError, match=r"frame 2: unreadable frame: .*0003\.png \(truncated PNG") as e:
        c.frame(2)
    assert e.value.frame == 2
    with pytest.raises(FrameError, match="0 bytes"):
        c.frame(4)
    with pytest.raises(FrameError, match="frame 2"):
        c.check()  # the first bad frame
    c.skip_bad_frames = True
    assert np.array_equal(c.frame(2), c.frame(1)) and np.array_equal(c.frame(4), c.frame(3))
    assert list(c.skipped_frames) == [2, 4] and "truncated PNG" in c.skipped_frames[2]
    assert c.subclip(0, 5).skip_bad_frames
    jpg = tmp_path / "f.jpg"
    cv2.imwrite(str(jpg), np.zeros((8, 8, 3), np.uint8))
    whole = jpg.read_bytes()
    from jwnn.clips.clip import image_damage

    assert image_damage(whole) is None and image_damage(whole + b"\0\0") is None
    assert "truncated JPEG" in image_damage(whole[:-2])


def test_save_clip_writes_what_load_clip_reads_back(tmp_path):
    from jwnn.clips import make_dough_clip

    clip = make_dough_clip(seed=2, n_frames=24, size=(96, 64), dough_size=24)
    valid = clip.valid.copy()
    valid[5] = False  # a frame without truth comes back without truth
    clip = Clip(clip.name, clip.frames, clip.boxes, valid, 25.0, clip.masks)
    back = load_clip(save_clip(clip, tmp_path / "c"))
    assert len(back) == len(clip) and back.fps == 25.0 and back.name == "c"
    assert all(np.array_equal(back.frame(i), clip.frame(i)) for i in range(len(clip)))  # png: bit for bit
    assert all(np.array_equal(back.mask(i), clip.mask(i)) for i in range(len(clip)))
    assert np.array_equal(back.valid, valid)
    np.testing.assert_allclose(back.boxes[valid], clip.boxes[valid], atol=1e-4)
    with pytest.raises(ClipError, match="not an empty folder"):
        save_clip(clip, tmp_path / "c")  # nothing a user made is overwritten
    again = load_clip(save_clip(clip, tmp_path / "c", ext="jpg", overwrite=True))
    assert len(again) == len(clip) and again.frames.paths[0].suffix == ".jpg"  # no png frame left behind
    with pytest.raises(ValueError, match="frame extension"):
        save_clip(clip, tmp_path / "d", ext=".txt")
