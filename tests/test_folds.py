"""experiments/folds.py: four fixed folds that partition the shared clips, each with DAVIS and other clips."""
import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import folds  # noqa: E402


def test_the_folds_partition_the_clips_and_mix_the_kinds():
    every = [c for f in folds.FOLDS for c in f]
    assert len(every) == len(set(every)) == 31
    for k, f in enumerate(folds.FOLDS):
        kinds = {c.split("_")[0] for c in f}
        assert "davis" in kinds and kinds - {"davis"}, k
        assert set(folds.held_out(k)) | set(folds.training(k)) == set(every)
        assert not set(folds.held_out(k)) & set(folds.training(k))


def test_the_folds_are_the_shared_clips(shared_clips):
    names = [s["name"] for s in json.loads((shared_clips / "manifest.json").read_text())["sequences"]]
    folds.check(names)
    with pytest.raises(ValueError, match="in no fold \\['new_clip'\\]"):
        folds.check(names + ["new_clip"])
