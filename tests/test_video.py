"""track.mp4: H.264 (plays in browsers and notebooks) when imageio-ffmpeg is there, else OpenCV's mp4v
with a note; written atomically."""
import sys

import cv2
import numpy as np
import pytest

from jwnn import viz
from jwnn.errors import JwnnWarning


def _frames(n=12, h=21, w=33):
    yy, xx = np.mgrid[0:h, 0:w]
    base = np.stack([xx * 255 // w, yy * 255 // h, np.full_like(xx, 128)], axis=-1).astype(np.uint8)
    return [np.roll(base, i, axis=1) for i in range(n)]  # smooth pictures, a moving edge


def _decode(path):
    cap = cv2.VideoCapture(str(path))
    fourcc = int(cap.get(cv2.CAP_PROP_FOURCC)).to_bytes(4, "little").decode("latin-1").lower()
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(f)
    cap.release()
    return fourcc, frames


def test_video_is_h264_and_decodes(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    src = _frames()
    path = viz.write_video(tmp_path / "track.mp4", iter(src), fps=10)
    fourcc, frames = _decode(path)
    assert path.name == "track.mp4" and fourcc in ("h264", "avc1")
    assert len(frames) == len(src) and frames[0].shape == (22, 34, 3)  # odd sides padded to even
    data = path.read_bytes()
    assert b"avc1" in data and data.index(b"moov") < data.index(b"mdat")  # faststart: plays while loading
    rgb = cv2.cvtColor(frames[5], cv2.COLOR_BGR2RGB)[:21, :33].astype(int)
    assert np.abs(rgb - src[5]).mean() < 12  # lossy, but the same picture
    assert [p.name for p in tmp_path.iterdir()] == ["track.mp4"]


def test_without_imageio_ffmpeg_falls_back_to_mp4v_with_a_note(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    with pytest.warns(JwnnWarning, match="browsers .* do not play; pip install imageio-ffmpeg"):
        path = viz.write_video(tmp_path / "track.mp4", iter(_frames()), fps=10)
    fourcc, frames = _decode(path)
    assert fourcc in ("fmp4", "mp4v") and len(frames) == 12


@pytest.mark.parametrize("encoder", ["ffmpeg", "opencv"])
def test_a_failed_video_leaves_nothing_half_written(tmp_path, monkeypatch, encoder):
    if encoder == "opencv":
        monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)
    else:
        pytest.importorskip("imageio_ffmpeg")
    (tmp_path / "track.mp4").write_bytes(b"old")

    def frames():
        yield from _frames(3)
        raise RuntimeError("the tracker broke")

    with pytest.raises(RuntimeError), __import__("warnings").catch_warnings():
        __import__("warnings").simplefilter("ignore", JwnnWarning)
        viz.write_video(tmp_path / "track.mp4", frames(), fps=10)
    assert [p.name for p in tmp_path.iterdir()] == ["track.mp4"] and (tmp_path / "track.mp4").read_bytes() == b"old"
