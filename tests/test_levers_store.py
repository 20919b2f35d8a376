"""experiments/_levers.py (the ablation's and the cross-validation's runs) keeps its records in the
harness's result store: one record per (config, clip) with the settings hash, resumed by the
harness's rule; a clip that cannot be read fails every config and the others go on."""
import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from jwnn.clips import make_dough_clip
from jwnn.evaluate import runner
from jwnn.track import TrackerConfig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import _levers  # noqa: E402

T = 24  # the fewest frames the dough phases allow is 23
SMALL = TrackerConfig.paper(radius=3, n=4, cap=4, init_repeats=2)


def write_otb(folder: Path) -> Path:
    clip = make_dough_clip(seed=2, size=(96, 64), n_frames=T, dough_size=20)
    (folder / "img").mkdir(parents=True)
    for i in range(T):
        cv2.imwrite(str(folder / "img" / f"{i + 1:04d}.png"), cv2.cvtColor(clip.frame(i), cv2.COLOR_RGB2BGR))
    np.savetxt(folder / "groundtruth_rect.txt", clip.boxes, delimiter=",", fmt="%.3f")
    return folder


@pytest.fixture(scope="module")
def clips_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("clips")
    write_otb(root / "good")
    (root / "broken" / "img").mkdir(parents=True)  # ground truth, and a frame that is not an image
    (root / "broken" / "img" / "0001.png").write_bytes(b"not a png")
    (root / "broken" / "groundtruth_rect.txt").write_text("1,1,10,10\n")
    return root


@pytest.mark.slow
def test_records_go_to_the_result_store_and_resume(clips_dir, tmp_path, monkeypatch):
    configs = {"small": SMALL, "small cap 2": SMALL.replace(cap=2)}
    store = tmp_path / "store"
    first = _levers.run_configs(configs, clips_dir, cache=store, dough=False, progress=False)
    for name, cfg in configs.items():
        good = first[name]["good"]
        assert good["status"] == "ok" and set(_levers.KEYS) <= set(good) and 0 <= good["auc"] <= 1
        assert good["settings_hash"] == runner.settings_hash(_levers.store_name(cfg), cfg, cfg.seed)
        assert good["sr_radius"] == 10 and good["code_version"].startswith("jwnn ")
        assert good["timing"]["frames_stepped"] == T - 1 and good["fps"] == pytest.approx(good["timing"]["fps"])
        assert runner.is_complete(store, _levers.store_name(cfg), "good", T, good["settings_hash"])
        assert len(runner.read_boxes_file(runner.result_paths(store, _levers.store_name(cfg), "good")[0])) == T
        broken = first[name]["broken"]
        assert broken["status"] == "failed" and "broken" in broken["error"], broken["error"]
    assert _levers.store_name(configs["small"]) != _levers.store_name(configs["small cap 2"])

    calls = []
    real_track = _levers.track
    monkeypatch.setattr(_levers, "track", lambda *a, **k: calls.append(a[0].name) or real_track(*a, **k))
    again = _levers.run_configs(configs, clips_dir, cache=store, dough=False, progress=False)
    assert calls == []  # the good clip read back; the broken one fails again before any tracking
    for name in configs:
        assert json.dumps(again[name]["good"], sort_keys=True) == json.dumps(first[name]["good"], sort_keys=True)
        assert again[name]["broken"]["status"] == "failed"
