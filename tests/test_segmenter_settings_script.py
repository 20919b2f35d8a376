"""experiments/segmenter_settings.py: a variant sets jwnn.track.segment's constants for its run only,
bad variants are refused by name, and a variant that changes the segmenter changes the masks and
nothing else (the boxes)."""
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import segmenter_settings as ss  # noqa: E402

from jwnn.clips import make_dough_clip  # noqa: E402
from jwnn.track import TrackerConfig, segment, track  # noqa: E402


def test_parse_variant_types_each_value_as_its_constant():
    assert ss.parse_variant("") == {}
    got = ss.parse_variant("RING_SAMPLES=1, RATE=0.2")
    assert got == {"RING_SAMPLES": 1, "RATE": 0.2} and isinstance(got["RING_SAMPLES"], int)
    for bad in ("RING_SAMPLE=1", "RING_SAMPLES", "BINS=3"):
        with pytest.raises(ValueError, match="NAME=VALUE"):
            ss.parse_variant(bad)


def test_settings_hold_inside_and_are_put_back_after_an_error():
    before = segment.RING_SAMPLES
    with pytest.raises(RuntimeError):
        with ss.settings({"RING_SAMPLES": before + 1}):
            assert segment.RING_SAMPLES == before + 1
            raise RuntimeError
    assert segment.RING_SAMPLES == before


@pytest.mark.slow
def test_a_variant_moves_the_masks_not_the_boxes():
    clip = make_dough_clip(seed=0, n_frames=24, size=(160, 120), dough_size=40)
    cfg = TrackerConfig(mask_cells=32)
    base = track(clip, cfg, progress=False, outputs=("mask",))
    with ss.settings({"RING_SAMPLES": 1, "UPDATE_STRIDE": 1}):
        other = track(clip, cfg, progress=False, outputs=("mask",))
    again = track(clip, cfg, progress=False, outputs=("mask",))
    assert np.array_equal(other.outputs.box, base.outputs.box)
    assert not np.array_equal(other.outputs.mask, base.outputs.mask)
    assert np.array_equal(again.outputs.mask, base.outputs.mask)  # the defaults back, rebuilt


@pytest.mark.slow
def test_run_scores_and_times_each_variant():
    dough = make_dough_clip(seed=0, n_frames=24, size=(160, 120), dough_size=40)
    out = ss.run([], ["", "UPDATE_STRIDE=4"], dough, rounds=1, config=TrackerConfig(mask_cells=32))  # dough alone
    assert [r["variant"] for r in out["rows"]] == ["defaults", "UPDATE_STRIDE=4"]
    first = out["rows"][0]
    assert first["learning_ratio"] == 1.0 and first["not_learning_ratio"] == 1.0 and first["learning_us"] > 0
    assert np.isnan(first["j_mean"]) and 0.0 <= first["dough_j"] <= 1.0  # no DAVIS clips given
    assert "| UPDATE_STRIDE=4 |" in ss.markdown(out)


def test_main_refuses_a_bad_variant_before_tracking():
    with pytest.raises(SystemExit, match="--variants: RING_SAMPLES takes an int; got 'x'"):
        ss.main(["--variants", "RING_SAMPLES=x", "--clips", "/nonexistent"])  # before the clips are looked for
