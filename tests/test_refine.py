"""GrabCut refinement of the tracker's masks (jwnn.track.mask.grabcut_refine, mask_refine="grabcut")."""
from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from jwnn.track.mask import REFINES, RefinedMasks, grabcut_refine, refine_masks


def iou(a, b):
    return (a & b).sum() / max((a | b).sum(), 1)


@pytest.fixture(scope="module")
def scene():
    """A red ellipse on a textured grey background, and a coarse square mask = its box."""
    rng = np.random.default_rng(0)
    H, W = 120, 160
    bg = cv2.GaussianBlur(rng.integers(0, 256, (H, W, 3)).astype(np.uint8), (5, 5), 0)
    frame = (bg * 0.5 + 40).astype(np.uint8)
    ell = np.zeros((H, W), np.uint8)
    cv2.ellipse(ell, (80, 60), (30, 18), 20, 0, 360, 1, -1)
    ell = ell > 0
    frame[ell] = np.clip(np.array([220, 40, 40]) + rng.integers(-20, 20, (ell.sum(), 3)), 0, 255)
    x0, y0, x1, y1 = 48, 36, 113, 85
    square = np.zeros((H, W), bool)
    square[y0:y1, x0:x1] = True
    return frame, ell, square, (x0, y0, x1 - x0, y1 - y0)


def test_refined_square_fits_the_ellipse_better(scene):
    frame, ell, square, box = scene
    out = grabcut_refine(frame, square, box)
    assert out.dtype == bool and out.shape == square.shape
    assert iou(out, ell) > iou(square, ell) + 0.2
    assert iou(out, ell) > 0.8
    assert not out[:, :30].any()  # nothing far outside the box
    assert np.array_equal(out, grabcut_refine(frame, square, box))  # seeded: reproducible
    # float frames in [0, 255] and 0/1 masks are taken too, and so is full-resolution GrabCut
    assert iou(grabcut_refine(frame.astype(np.float32), square.astype(np.uint8), box, max_side=0), ell) > 0.8


def test_empty_and_degenerate_masks_come_back_unchanged(scene):
    frame, _, square, box = scene
    empty = np.zeros_like(square)
    out = grabcut_refine(frame, empty, box)
    assert out.dtype == bool and not out.any() and out is not empty
    for bad_box in [(0, 0, 0, 0), (np.nan, 0, 10, 10), (500, 500, 10, 10)]:
        assert np.array_equal(grabcut_refine(frame, square, bad_box), square)
    # a mask covering the whole crop leaves GrabCut no background: the input comes back
    full = np.ones_like(square)
    H, W = square.shape
    assert np.array_equal(grabcut_refine(frame, full, (0, 0, W, H)), full)


def test_shape_and_dtype_errors_are_clear(scene):
    frame, _, square, box = scene
    with pytest.raises(ValueError, match=r"frame must be an RGB image \[H, W, 3\]"):
        grabcut_refine(frame[..., 0], square, box)
    with pytest.raises(ValueError, match="mask must be"):
        grabcut_refine(frame, square[:-1], box)
    with pytest.raises(TypeError, match="mask must be bool"):
        grabcut_refine(frame, square.astype(object), box)
    with pytest.raises(TypeError, match="frame must be uint8 or float"):
        grabcut_refine(frame.astype(complex), square, box)
    with pytest.raises(ValueError, match="box is 4 numbers"):
        grabcut_refine(frame, square, (1, 2, 3))
    with pytest.raises(ValueError, match="iterations"):
        grabcut_refine(frame, square, box, iterations=0)


def test_refine_masks_lazy_source(scene):
    frame, ell, square, box = scene
    masks = np.stack([square, square])
    clip = type("C", (), {"frame": staticmethod(lambda i: frame)})()
    assert refine_masks(masks, clip, [box, box], "none") is masks
    ref = refine_masks(masks, clip, [box, box])
    assert isinstance(ref, RefinedMasks) and len(ref) == 2
    assert np.array_equal(ref[0], square)  # frame 0 is the given mask
    assert iou(ref[1], ell) > 0.8
    assert "grabcut" in REFINES
    with pytest.raises(ValueError, match="mask_refine must be one of"):
        refine_masks(masks, clip, [box, box], "snake")
    with pytest.raises(ValueError, match="boxes"):
        RefinedMasks(masks, clip.frame, [box])


@pytest.mark.slow
def test_cli_track_mask_refine_grabcut_writes_refined_masks_and_their_j_f(tmp_path, capsys):
    import json

    from jwnn import cli, metrics
    from jwnn.clips import load_clip, make_dough_clip, save_clip

    clip = make_dough_clip(seed=1, n_frames=24, size=(160, 120), dough_size=40)
    d = save_clip(clip, tmp_path / "clip", ext=".jpg")
    out = tmp_path / "out"
    args = ["track", str(d), "--out", str(out), "--quiet", "--no-video", "--mask-refine", "grabcut",
            "--set", "radius=3", "max_cells=16", "n=4"]
    assert cli.main(args) == 0
    assert "refined by grabcut" in capsys.readouterr().out
    seg = json.loads((out / "metrics.json").read_text())["segmentation"]
    assert seg["mask_refine"] == "grabcut" and 0 <= seg["j_mean"] <= 1 and "f_mean" in seg
    assert 0 <= seg["unrefined"]["j_mean"] <= 1 and "f_mean" in seg["unrefined"]
    pngs = sorted(p.name for p in (out / "masks").iterdir())
    written = [cv2.imread(str(out / "masks" / n), cv2.IMREAD_GRAYSCALE) > 127 for n in pngs]
    assert metrics.summarize_masks(written, load_clip(d).masks)["j_mean"] == pytest.approx(seg["j_mean"])
    with pytest.raises(SystemExit) as e:  # argparse: a one-line error, exit 2
        cli.main(["track", str(d), "--mask-refine", "snake"])
    assert e.value.code == 2
