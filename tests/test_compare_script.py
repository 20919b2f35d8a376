"""experiments/compare.py: a rerun of a few trackers keeps the others' rows (``--keep``), with the code
version each ran, and the table is written from the merged rows."""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "experiments"))
import compare  # noqa: E402

CLIPS = ["a", "b"]


def rows(auc: float, fps: float) -> dict:
    clip = lambda x: {"auc": x, "precision20": x, "sr": x, "te": 10.0, "fps": fps, "frames": 5}
    return {"a": clip(auc), "b": clip(auc + 0.1), "_overall": {"auc": auc + 0.05, "precision20": auc, "sr": auc,
                                                               "te": 10.0, "fps": fps, "clips": 2}}


def earlier() -> dict:
    old = {"drasiw": rows(0.4, 300.0), "CSRT": rows(0.5, 3.0)}
    return {"clips": CLIPS, "frames_per_clip": 0, "machine": "old box",
            "overall": {t: r["_overall"] for t, r in old.items()},
            "per_clip": {t: {c: v for c, v in r.items() if c != "_overall"} for t, r in old.items()},
            "runs": {"drasiw": {"code_version": "old"}, "CSRT": {"code_version": "csrt-code"}}}


def test_the_rerun_trackers_replace_theirs_and_the_others_are_kept():
    rep, runs = compare.kept({"drasiw": rows(0.45, 260.0)}, {"drasiw": {"code_version": "new"}}, earlier())
    assert sorted(rep) == ["CSRT", "drasiw"]
    assert rep["drasiw"]["_overall"]["auc"] == 0.5 and rep["drasiw"]["a"]["auc"] == 0.45  # the rerun's
    assert rep["CSRT"]["_overall"]["auc"] == 0.55 and rep["CSRT"]["b"]["auc"] == 0.6  # the earlier run's
    assert runs == {"drasiw": {"code_version": "new"}, "CSRT": {"code_version": "csrt-code", "machine": "old box"}}


def test_the_merged_table_shows_every_tracker_with_its_code():
    rep, runs = compare.kept({"drasiw": rows(0.45, 260.0)}, {"drasiw": {"code_version": "new"}}, earlier())
    summary = {"title": "t", "code_version": "new", "machine": "m", "threads": 1, "frames_per_clip": 0,
               "clips": CLIPS, "complete": True, "missing_clips": {}, "same_frames": {}, "skipped": {}, "runs": runs}
    md = compare.markdown(summary, rep)
    assert "CSRT csrt-code, drasiw new)" in md and "old box (CSRT); m (drasiw)" in md  # where each ran
    assert "| drasiw | 0.450 | 0.500 | 0.450 |" in md and "| CSRT | 0.500 | 0.550 | 0.500 |" in md
    assert md.index("| CSRT |") < md.index("| drasiw |")  # ordered by AUC


def test_keep_needs_the_results_folder(monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["compare.py", "--keep"])
    try:
        compare.main()
    except SystemExit as e:
        assert "--results" in str(e)
    else:
        raise AssertionError("--keep without --results ran")


def test_keep_refuses_an_earlier_table_of_other_clips(tmp_path, monkeypatch):
    import json

    import cv2
    import numpy as np

    clip = tmp_path / "clips" / "one"
    (clip / "img").mkdir(parents=True)
    for i in range(3):
        cv2.imwrite(str(clip / "img" / f"{i + 1:04d}.png"), np.full((40, 50, 3), 60 * i, np.uint8))
    np.savetxt(clip / "groundtruth_rect.txt", [[5, 5, 10, 10]] * 3, delimiter=",")
    res = tmp_path / "results"
    res.mkdir()
    (res / "compare.json").write_text(json.dumps(earlier()))
    monkeypatch.setattr(sys, "argv", ["compare.py", "--keep", "--results", str(res), "--clips", str(tmp_path / "clips"),
                                      "--out", str(tmp_path / "out"), "--trackers", "KCF", "--threads", "0"])
    try:
        compare.main()
    except SystemExit as e:
        assert "other clips or frames" in str(e) and "2 clips" in str(e) and "1 clips" in str(e)
    else:
        raise AssertionError("--keep merged a table of other clips")
    assert not (tmp_path / "out" / "runs.json").exists()  # refused before any tracker ran
