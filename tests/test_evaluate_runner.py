"""The evaluation harness, one clip at a time: adapters agree on metrics, result files, resume,
failures, registry, report and the command line."""
import json

import cv2
import numpy as np
import pytest

from jwnn import metrics
from jwnn.clips import Clip, make_dough_clip
from jwnn.evaluate import adapters, batch, registry, report, runner
from jwnn.errors import ResumeError
from jwnn.evaluate.adapters import OpenCVAdapter, ReplayTracker
from jwnn.track import TrackerConfig

SMALL = TrackerConfig.paper(radius=3, max_cells=16, n=4)


@pytest.fixture(scope="module")
def clip():
    return make_dough_clip(seed=0, n_frames=24, size=(160, 120), dough_size=40)


def noisy_boxes(clip, seed=0, scale=6.0):
    rng = np.random.default_rng(seed)
    b = clip.boxes.copy()
    b[1:, :2] += rng.normal(0, scale, size=(len(b) - 1, 2)) * np.linspace(0, 3, len(b) - 1)[:, None]
    return b


class FakeCV:
    """Stands in for a cv2 tracker: checks it is handed BGR frames, answers the given boxes."""

    def __init__(self, clip, boxes):
        self.clip, self.boxes, self.i = clip, boxes, 0

    def init(self, frame, rect):
        assert np.array_equal(frame, cv2.cvtColor(self.clip.frame(0), cv2.COLOR_RGB2BGR))
        assert rect == tuple(int(round(v)) for v in self.clip.first_box)

    def update(self, frame):
        self.i += 1
        assert np.array_equal(frame, cv2.cvtColor(self.clip.frame(self.i), cv2.COLOR_RGB2BGR))
        if self.i == 5:
            return False, (0, 0, 0, 0)  # lost: the adapter keeps the previous box
        return True, tuple(self.boxes[self.i])


def test_every_path_scores_the_same_boxes_alike(clip, tmp_path):
    boxes = noisy_boxes(clip)
    boxes[5] = boxes[4]  # what the OpenCV adapter reports when the fake says "lost" on frame 5
    mis = boxes[:, :2] + boxes[:, 2:] / 2 + 1.5
    direct = metrics.summarize(boxes, clip.boxes, clip.valid, radius=runner.SR_RADIUS)
    replay = runner.evaluate_clip(tmp_path, "replay", ReplayTracker(boxes), clip)
    fake = OpenCVAdapter("MIL", name="fakecv", factory=lambda: FakeCV(clip, boxes))
    cvrec = runner.evaluate_clip(tmp_path, "fakecv", fake, clip)
    assert fake.lost == 1
    g = batch.Group("b", SMALL, (8, 8), [0])
    _, brec = batch.record_for(g, clip, batch.BatchClipResult(boxes, mis, 0.1, g))
    with_mi = metrics.summarize(boxes, clip.boxes, clip.valid, radius=runner.SR_RADIUS, mi_centres=mis)
    for key in ("sr", "precision20", "auc", "ce", "te", "te_until_failure", "frames"):
        assert replay["metrics"][key] == pytest.approx(direct[key]), key
        assert cvrec["metrics"][key] == pytest.approx(direct[key]), key
        assert runner._clean(brec)["metrics"][key] == pytest.approx(with_mi[key]), key
    # TE: from the MI centre when there is one, else the centre error
    assert replay["metrics"]["te"] == pytest.approx(direct["ce"])
    assert brec["metrics"]["te"] == pytest.approx(np.mean(metrics.point_error(mis, clip.boxes)))
    # the files hold the boxes, one line per frame
    got = runner.read_boxes_file(runner.result_paths(tmp_path, "replay", clip.name)[0])
    np.testing.assert_allclose(got, boxes, atol=1e-4)
    assert runner.is_complete(tmp_path, "replay", clip.name, len(clip))


@pytest.mark.slow
def test_drasiw_adapter_matches_track(clip, tmp_path):
    from jwnn.track import track

    ref = track(clip, SMALL, progress=False)
    a = adapters.DrasiwAdapter(SMALL)
    run = runner.track_clip(a, clip)
    np.testing.assert_array_equal(run.boxes, ref.boxes)
    np.testing.assert_array_equal(run.mi_centres, ref.outputs.mi_centre)
    assert run.update_seconds[1:].max() < 1.0  # compiled in init, not in the first update
    rec = runner.evaluate_clip(tmp_path, "drasiw", adapters.DrasiwAdapter(SMALL), clip)
    assert rec["settings"]["radius"] == 3 and rec["metrics"]["fps"] > 0


def test_opencv_mil_runs_on_rgb_frames(clip):
    if adapters.opencv_missing("MIL"):
        pytest.skip(adapters.opencv_missing("MIL"))
    run = runner.track_clip(registry.make("MIL"), clip.subclip(0, 8))
    assert run.boxes.shape == (8, 4) and np.all(np.isfinite(run.boxes))


def test_registry_names_availability_and_errors():
    names = registry.names()
    for n in ("drasiw", "MIL", "KCF", "CSRT", "MOSSE", "MedianFlow"):
        assert n in names
    av = registry.availability()
    assert av["drasiw"] is None
    for n in ("KCF", "CSRT"):
        if av[n] is not None:
            assert "opencv-contrib-python-headless" in av[n]
            with pytest.raises(RuntimeError, match="not available"):
                registry.make(n)
    assert registry.get("mil").name == "MIL"
    with pytest.raises(ValueError, match="unknown tracker 'nope'"):
        registry.get("nope")
    try:
        from jwnn.baselines import hiob
    except Exception:  # noqa: BLE001
        assert registry.HIOB_IMPORT_ERROR
    else:
        for p in hiob.PRESETS:
            assert p in names
            assert (av[p] is None) == hiob.weights_available()
            if av[p] is not None:
                assert "pip install" in av[p]


class Counting:
    """Factory of replay trackers that counts clips and can interrupt the run at one of them."""

    def __init__(self, boxes_by_clip, stop_at=None):
        self.boxes, self.stop_at, self.seen = boxes_by_clip, stop_at, []
        self._names = iter(boxes_by_clip)

    def __call__(self):
        name = next(self._names)
        if name == self.stop_at:
            raise KeyboardInterrupt
        self.seen.append(name)
        return ReplayTracker(self.boxes[name])


def test_resume_after_interruption(tmp_path):
    clips = [make_dough_clip(seed=s, n_frames=20, size=(96, 80), dough_size=24,
                             phases=(("translation", 1), ("extension", 1))) for s in range(3)]
    boxes = {c.name: c.boxes for c in clips}
    first = Counting(boxes, stop_at=clips[1].name)
    with pytest.raises(KeyboardInterrupt):
        runner.run([("rep", first)], clips, tmp_path, progress=False)
    assert first.seen == [clips[0].name]
    assert runner.is_complete(tmp_path, "rep", clips[0].name)
    assert not runner.result_paths(tmp_path, "rep", clips[1].name)[1].exists()
    # a half-written clip (boxes but no record, or too few rows) is not complete
    runner.write_boxes(runner.result_paths(tmp_path, "rep", clips[2].name)[0], boxes[clips[2].name][:5])
    assert not runner.is_complete(tmp_path, "rep", clips[2].name, len(clips[2]))
    again = Counting({c.name: boxes[c.name] for c in clips[1:]})
    res = runner.run([("rep", again)], clips, tmp_path, progress=False)
    assert again.seen == [clips[1].name, clips[2].name]  # clip 0 was skipped
    assert all(res["rep"][c.name]["status"] == "ok" for c in clips)
    assert all(res["rep"][c.name]["metrics"]["precision20"] == 1.0 for c in clips)


def test_resume_refuses_results_made_with_other_settings(tmp_path):
    clips = [make_dough_clip(seed=s, n_frames=20, size=(96, 80), dough_size=24,
                             phases=(("translation", 1), ("extension", 1))) for s in range(2)]
    boxes = {c.name: c.boxes for c in clips}
    a, b = {"k": 1}, {"k": 2}
    assert runner.settings_hash("rep", a) == runner.settings_hash("rep", dict(a))
    assert len({runner.settings_hash("rep", a), runner.settings_hash("rep", b), runner.settings_hash("x", a),
                runner.settings_hash("rep", a, seed=1), runner.settings_hash("rep", a, grid="median")}) == 5
    runner.run([("rep", Counting(boxes), a)], clips[:1], tmp_path, progress=False)
    rec = runner.read_record(tmp_path, "rep", clips[0].name)
    assert rec["settings_hash"] == runner.settings_hash("rep", a)
    again = Counting({clips[1].name: boxes[clips[1].name]})
    runner.run([("rep", again, a)], clips, tmp_path, progress=False)  # same settings: resumes
    assert again.seen == [clips[1].name]
    with pytest.raises(ResumeError, match=rf"other settings \(rep/{clips[0].name}, rep/{clips[1].name}\).*--force"):
        runner.run([("rep", Counting(boxes), b)], clips, tmp_path, progress=False)
    assert runner.read_record(tmp_path, "rep", clips[0].name) == rec  # nothing was touched
    forced = Counting(boxes)
    runner.run([("rep", forced, b)], clips, tmp_path, progress=False, force=True)
    assert forced.seen == [c.name for c in clips]
    assert runner.read_record(tmp_path, "rep", clips[0].name)["settings_hash"] == runner.settings_hash("rep", b)


class BadFrames:
    """A frame source whose frame ``bad`` raises like an unreadable file."""

    def __init__(self, frames, bad):
        self.frames, self.bad = frames, bad

    def __len__(self):
        return len(self.frames)

    def __getitem__(self, i):
        if i == self.bad:
            raise OSError(f"frame {i} is corrupt")
        return self.frames[i]


def test_bad_clips_are_recorded_and_the_rest_complete(clip, tmp_path):
    broken = tmp_path / "clips" / "broken"
    (broken / "img").mkdir(parents=True)
    (broken / "img" / "0001.jpg").write_bytes(b"not a jpeg")
    (broken / "groundtruth_rect.txt").write_text("1,1,10,10\n")
    frames = np.stack([clip.frame(i) for i in range(len(clip))])
    midway = Clip("midway", BadFrames(frames, 7), clip.boxes)
    res = runner.run([("rep", lambda: ReplayTracker(clip.boxes))], [broken, midway, clip], tmp_path / "out",
                     progress=False)
    assert res["rep"]["broken"]["status"] == "failed" and "FrameError" in res["rep"]["broken"]["error"]
    assert res["rep"]["midway"]["status"] == "failed" and "frame 7" in res["rep"]["midway"]["error"]
    assert res["rep"]["midway"]["frame"] == 7
    assert res["rep"][clip.name]["status"] == "ok"
    rep = report.write_report(tmp_path / "out", per_clip_plots=False)
    assert "error" in rep["rep"]["broken"] and rep["rep"]["_overall"]["failed"] == 2
    assert "## Failures" in (tmp_path / "out" / "report.md").read_text()


def test_report_files_and_structure(clip, tmp_path):
    runner.evaluate_clip(tmp_path, "good", ReplayTracker(clip.boxes), clip)
    runner.evaluate_clip(tmp_path, "noisy", ReplayTracker(noisy_boxes(clip, scale=10)), clip)
    rep = report.write_report(tmp_path)
    data = json.loads((tmp_path / "report.json").read_text())
    assert set(data) == {"good", "noisy"}
    row = data["good"][clip.name]
    assert set(report.KEYS) <= set(row)
    assert row["precision20"] == 1.0 and row["auc"] == pytest.approx(20 / 21) and row["sr"] == 1.0
    assert data["noisy"]["_overall"]["clips"] == 1
    assert rep["noisy"]["_overall"]["auc"] < rep["good"]["_overall"]["auc"]
    md = (tmp_path / "report.md").read_text()
    assert "| good |" in md and "## AUC" in md
    for f in ("precision.png", "success.png", f"error_{clip.name}.png"):
        assert (tmp_path / "plots" / f).stat().st_size > 1000
    cv = report.curves(report.collect(tmp_path))
    assert cv["good"]["precision"][20] == 1.0 and cv["good"]["success"].mean() == pytest.approx(20 / 21)


def write_otb(folder, clip):
    (folder / "img").mkdir(parents=True)
    for i in range(len(clip)):
        cv2.imwrite(str(folder / "img" / f"{i + 1:04d}.png"), cv2.cvtColor(clip.frame(i), cv2.COLOR_RGB2BGR))
    np.savetxt(folder / "groundtruth_rect.txt", clip.boxes, delimiter=",", fmt="%.3f")


def test_cli_eval_skips_missing_and_writes_report(clip, tmp_path, capsys):
    from jwnn import cli

    write_otb(tmp_path / "clips" / "a", clip.subclip(0, 10))
    out = tmp_path / "out"
    assert cli.main(["eval", "--clips", str(tmp_path / "clips"), "--trackers", "nope", "--out", str(out)]) == 2
    missing = [n for n, why in registry.availability().items() if why][:1]
    names = ",".join(["MIL"] + missing)
    if adapters.opencv_missing("MIL"):
        pytest.skip("no MIL here")
    rc = cli.main(["eval", "--clips", str(tmp_path / "clips"), "--trackers", names, "--out", str(out),
                        "--quiet", "--no-plots"])
    assert rc == 0
    err = capsys.readouterr().err
    for n in missing:
        assert f"skipping {n}" in err
    data = json.loads((out / "report.json").read_text())
    assert list(data) == ["MIL"] and data["MIL"]["a"]["fps"] > 0
    assert cli.main(["eval", "--list"]) == 0


def test_cli_config_parsing():
    from jwnn import settings
    from jwnn.cli.evaluate import retina_grid

    assert settings.config(['{"n": 6, "radius": 4}']).n == 6
    c = settings.config(["n=6", "filter=otsu", "filter_params.focus=0.4"])
    assert c.n == 6 and c.filter == "otsu" and dict(c.filter_params) == {"focus": 0.4}
    with pytest.raises(ValueError, match="unknown setting 'bogus'"):
        settings.config(["bogus=1"])
    assert retina_grid("40x30") == (40, 30) and retina_grid("exact") == "exact"
    with pytest.raises(ValueError, match="--grid"):
        retina_grid("big")
