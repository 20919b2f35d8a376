"""The peers: NanoTrack's models and availability, OpenCV trackers repeat whatever ran before, and
the contrib install is said the same way everywhere."""
import hashlib
import json
import re
from pathlib import Path

import numpy as np
import pytest

from jwnn.baselines import nanotrack
from jwnn.clips import load_clip
from jwnn.evaluate import adapters, registry, runner

ROOT = Path(__file__).resolve().parents[1]


def _nano_ready():
    return nanotrack.missing() is None


# ----------------------------------------------------------------------------- NanoTrack
def test_nano_default_dir_and_env(monkeypatch, tmp_path):
    monkeypatch.delenv(nanotrack.ENV_DIR, raising=False)
    assert nanotrack.default_dir() == ROOT.parent / "shared" / "models" / "nanotrack"
    monkeypatch.setenv(nanotrack.ENV_DIR, str(tmp_path))
    assert nanotrack.default_dir() == tmp_path
    paths = nanotrack.model_paths()
    assert paths == {r: tmp_path / m.filename for r, m in nanotrack.MODELS.items()}
    mine = tmp_path / "b.onnx"
    assert nanotrack.model_paths({"model_dir": "/x", "backbone": str(mine)}) == {
        "backbone": mine, "neckhead": Path("/x") / nanotrack.MODELS["neckhead"].filename}
    with pytest.raises(ValueError, match="unknown NanoTrack setting"):
        nanotrack.model_paths({"modeldir": "/x"})


def test_nano_missing_says_exactly_what(monkeypatch, tmp_path):
    if nanotrack.cv2_missing():
        pytest.skip(nanotrack.cv2_missing())
    monkeypatch.setenv(nanotrack.ENV_DIR, str(tmp_path))
    why = registry.availability()["nano"]
    for m in nanotrack.MODELS.values():
        assert f"{tmp_path / m.filename} does not exist" in why
    assert nanotrack.ENV_DIR in why and "SiamTrackers" in why
    bb, nh = (tmp_path / m.filename for m in nanotrack.MODELS.values())
    bb.write_bytes(b"x" * 10)  # wrong size
    nh.write_bytes(b"y" * nanotrack.MODELS["neckhead"].size)  # right size, wrong content
    why = nanotrack.missing()
    assert f"{bb} has 10 bytes, expected {nanotrack.MODELS['backbone'].size}" in why
    assert f"{nh} has sha256 {hashlib.sha256(nh.read_bytes()).hexdigest()}, expected" in why
    with pytest.raises(RuntimeError, match="nano is not available: the NanoTrack ONNX models"):
        registry.make("nano")
    with pytest.raises(RuntimeError, match="NanoTrack ONNX models"):
        nanotrack.create()
    other = tmp_path / "other"  # settings point elsewhere: checked there
    assert str(other / nanotrack.MODELS["backbone"].filename) in registry.get("nano").missing({"model_dir": other})


def test_nano_checksums_are_those_of_the_shared_readme():
    readme = ROOT.parent / "shared" / "models" / "nanotrack" / "README.md"
    if not readme.is_file():
        pytest.skip("../shared/models/nanotrack is not beside the checkout")
    text = readme.read_text()
    for role, m in nanotrack.MODELS.items():
        row = next(l for l in text.splitlines() if m.filename in l)
        assert f"params.{role}" in row and str(m.size) in row and m.sha256 in row


def test_nano_through_the_harness(shared_clips, tmp_path):
    if not _nano_ready():
        pytest.skip(nanotrack.missing())
    clip = load_clip(shared_clips / "otb_Crossing").subclip(0, 30)
    res = runner.run(["nano"], [clip], tmp_path, progress=False)
    rec = res["nano"][clip.name]
    assert rec["status"] == "ok", rec
    assert rec["metrics"]["precision20"] > 0.9 and rec["metrics"]["fps"] > 0
    saved = json.loads((tmp_path / "results" / "nano" / f"{clip.name}.json").read_text())
    assert saved["settings"]["backbone"]["sha256"] == nanotrack.MODELS["backbone"].sha256
    assert "nano         opencv  available" in registry.describe()


# ----------------------------------------------------------------------------- determinism
@pytest.mark.slow
@pytest.mark.parametrize("kind", ["MIL", "KCF", "CSRT", "MOSSE", "MedianFlow", "nano"])
def test_clip_boxes_do_not_depend_on_what_ran_before(kind, shared_clips):
    """MIL draws its Haar features with libc rand(): reseeded at every init (adapters.seed_opencv)."""
    why = registry.availability()[kind]
    if why:
        pytest.skip(why)
    a = load_clip(shared_clips / "otb_Skiing").subclip(0, 40)
    b = load_clip(shared_clips / "otb_Crossing").subclip(0, 20)

    def boxes(clip):
        return runner.track_clip(registry.make(kind), clip).boxes

    a_first, b_second = boxes(a), boxes(b)
    b_first, a_second = boxes(b), boxes(a)
    np.testing.assert_array_equal(a_first, a_second)
    np.testing.assert_array_equal(b_first, b_second)


def test_seed_opencv_resets_libc_rand():
    import ctypes

    assert adapters._libc_srand() is not None
    rand = ctypes.CDLL(None).rand
    adapters.seed_opencv(3)
    first = [rand() for _ in range(3)]
    adapters.seed_opencv(3)
    assert [rand() for _ in range(3)] == first


# ----------------------------------------------------------------------------- the contrib install
def _words(text: str) -> str:
    return " ".join(text.split())


def test_contrib_install_is_said_the_same_way_everywhere(monkeypatch):
    said = _words(adapters.CONTRIB_INSTALL)
    readme = _words((ROOT / "README.md").read_text())
    assert said in readme
    pyproject = (ROOT / "pyproject.toml").read_text()
    comment = _words(" ".join(l.lstrip("# ") for l in pyproject.splitlines() if l.startswith("#")))
    assert said in comment
    assert re.search(r'^peers = \["opencv-contrib-python-headless', pyproject, re.M)
    monkeypatch.setattr(adapters, "opencv_factory", lambda kind: None)  # as without the contrib build
    listing = _words(registry.describe())
    assert "KCF opencv missing: OpenCV tracker KCF is not in this cv2 build; see the contrib build below" in listing
    assert said in listing and listing.count(said) == 1
    assert said in _words(adapters.opencv_missing("CSRT"))
    versions = {adapters.PLAIN_WHEEL: "5.1.0.95", adapters.CONTRIB_WHEEL: "5.0.0.93"}
    monkeypatch.setattr(adapters, "_wheel_version", versions.get)  # both installed, contrib overwritten
    assert ("restore them: pip install --force-reinstall --no-deps opencv-contrib-python-headless==5.1.0.95"
            in adapters.opencv_missing("KCF"))


def test_contrib_wheel_installed_means_contrib_trackers():
    if adapters._wheel_version(adapters.CONTRIB_WHEEL) is None:
        pytest.skip("opencv-contrib-python-headless is not installed")
    for kind in ("KCF", "CSRT", "MOSSE", "MedianFlow"):
        assert adapters.opencv_missing(kind) is None, adapters.opencv_missing(kind)
