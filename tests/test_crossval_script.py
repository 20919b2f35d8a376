"""experiments/crossval.py: each fold's pick is the best candidate on the other folds, and the
headline scores every clip by the pick made without its fold (no clip is scored by a setting tuned on it)."""
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import crossval  # noqa: E402

from jwnn.track import TrackerConfig  # noqa: E402

FOLDS = (("davis_a", "otb_a"), ("davis_b", "otb_b"))


def test_each_fold_is_scored_by_the_pick_of_the_other():
    results = {"default": {"davis_a": {"auc": 0.5}, "otb_a": {"auc": 0.5}, "davis_b": {"auc": 0.5}, "otb_b": {"auc": 0.5}},
               # fits fold 0 only: picked on fold 0 for fold 1, where it is bad
               "fit": {"davis_a": {"auc": 0.9}, "otb_a": {"auc": 0.9}, "davis_b": {"auc": 0.1}, "otb_b": {"auc": 0.2}}}
    out = crossval.fold_picks(results, FOLDS)
    assert [p["pick"] for p in out["folds"]] == ["default", "fit"]  # fold 0 held out: tuned on fold 1
    assert out["folds"][1]["held_out"] == pytest.approx(0.15) and out["folds"][1]["tuned"] == pytest.approx(0.9)
    assert out["held_out"]["all"] == pytest.approx((0.5 + 0.5 + 0.1 + 0.2) / 4)
    assert out["held_out"]["davis"] == pytest.approx(0.3) and out["default"]["all"] == pytest.approx(0.5)
    assert "| 1 | fit | 0.900 | 0.150 | 0.500 |" in crossval.markdown(results, out)


def test_a_tie_keeps_the_default_and_a_failed_clip_is_left_out():
    same = {c: {"auc": 0.4} for f in FOLDS for c in f}
    out = crossval.fold_picks({"other": dict(same), "default": dict(same | {"otb_b": {"error": "x"}})}, FOLDS)
    assert [p["pick"] for p in out["folds"]] == ["default", "default"]
    assert out["clips"] == 3 and out["held_out"]["others"] == pytest.approx(0.4)  # otb_b failed: not scored


def test_the_candidates_are_one_change_each_from_the_default():
    d = TrackerConfig()
    cands = crossval.candidates(d)
    assert cands["default"] == d and cands["velocity=0.5"].search.velocity == 0.5
    flat = d.flat()
    for name, c in cands.items():
        changed = [k for k, v in c.flat().items() if v != flat[k]]
        assert len(changed) == (0 if name == "default" else 1), (name, changed)
