"""experiments/segmenter_settings.py: a variant is the config with some of the segmenter's settings
changed, bad variants are refused by name, and a variant that changes the segmenter changes the masks
and nothing else (the boxes)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import segmenter_settings as ss  # noqa: E402

from jwnn.clips import make_dough_clip  # noqa: E402
from jwnn.track import TrackerConfig, track  # noqa: E402


def test_parse_variant_types_each_value_as_its_setting():
    assert ss.parse_variant("") == {}
    got = ss.parse_variant("mask_ring_samples=1, mask_rate=0.2")
    assert got == {"mask_ring_samples": 1, "mask_rate": 0.2} and isinstance(got["mask_ring_samples"], int)
    for bad in ("mask_ring_sample=1", "mask_ring_samples", "mask_bins=3", "n=4"):
        with pytest.raises(ValueError, match="NAME=VALUE"):
            ss.parse_variant(bad)


def test_a_variant_is_a_config():
    cfg = ss.variant(TrackerConfig(), {"mask_ring_samples": 1})
    assert cfg.mask.ring_samples == 1 and cfg != TrackerConfig() and cfg.to_dict()["mask_ring_samples"] == 1
    assert ss.variant(TrackerConfig(), {}) == TrackerConfig()


@pytest.mark.slow
def test_a_variant_moves_the_masks_not_the_boxes():
    clip = make_dough_clip(seed=0, n_frames=24, size=(160, 120), dough_size=40)
    cfg = TrackerConfig(mask_cells=32)
    base = track(clip, cfg, progress=False, outputs=("mask",))
    other = track(clip, ss.variant(cfg, {"mask_ring_samples": 1, "mask_update_stride": 1}), progress=False,
                  outputs=("mask",))
    again = track(clip, cfg, progress=False, outputs=("mask",))
    assert np.array_equal(other.outputs.box, base.outputs.box)
    assert not np.array_equal(other.outputs.mask, base.outputs.mask)
    assert np.array_equal(again.outputs.mask, base.outputs.mask)  # the defaults' own build


@pytest.mark.slow
def test_run_scores_and_times_each_variant():
    dough = make_dough_clip(seed=0, n_frames=24, size=(160, 120), dough_size=40)
    variant = "mask_ring_samples=1, mask_update_stride=1"  # the test above's: its compiled step is reused
    out = ss.run([], ["", variant], dough, rounds=1, config=TrackerConfig(mask_cells=32))  # dough alone
    assert [r["variant"] for r in out["rows"]] == ["defaults", variant]
    first = out["rows"][0]
    assert first["learning_ratio"] == 1.0 and first["not_learning_ratio"] == 1.0 and first["learning_us"] > 0
    assert np.isnan(first["j_mean"]) and 0.0 <= first["dough_j"] <= 1.0  # no DAVIS clips given
    assert out["defaults"]["mask_update_stride"] == 2
    assert f"| {variant} |" in ss.markdown(out)


def test_main_refuses_a_bad_variant_before_tracking():
    with pytest.raises(SystemExit, match="--variants: .*mask_ring_samples takes a whole number; got 'x'"):
        ss.main(["--variants", "mask_ring_samples=x", "--clips", "/nonexistent"])  # before the clips are looked for
