"""NanoTrack (v2), a small Siamese CNN tracker, through OpenCV's ``cv2.TrackerNano``.

``cv2.TrackerNano`` is in the plain ``opencv-python-headless`` wheel (OpenCV >= 4.7); it loads two
ONNX networks, the backbone and the neck + head, that jwnn does not ship (Apache-2.0, from
HonglinChu/SiamTrackers; see ``MODELS`` and ``SOURCE``). They are looked up in, by priority:

1. the ``backbone`` / ``neckhead`` paths given as settings (``registry.make("nano", config={...})``),
2. the folder ``model_dir`` given as a setting,
3. the folder ``$JWNN_NANOTRACK_DIR``,
4. ``../shared/models/nanotrack`` beside the repository checkout (:func:`default_dir`),

and each file's size and sha256 are checked before OpenCV reads it (:func:`missing` says exactly
what is absent or different; ``jwnn eval --list`` prints it).
"""
from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Mapping

ENV_DIR = "JWNN_NANOTRACK_DIR"
SOURCE = ("https://github.com/HonglinChu/SiamTrackers, commit 248663fde6bf7c40190cf10ee396d5662919ecd3, "
          "NanoTrack/models/nanotrackv2/ (Apache-2.0)")


@dataclass(frozen=True)
class ModelFile:
    """One ONNX file ``cv2.TrackerNano_Params`` loads: its file name, size in bytes and sha256."""

    filename: str
    size: int
    sha256: str


#: ``cv2.TrackerNano_Params`` field -> the file it loads.
MODELS: dict[str, ModelFile] = {
    "backbone": ModelFile("nanotrack_backbone_sim.onnx", 1056849,
                          "530bdd0cd00f19afab79a863e71ba71e3312395a5dc9151af675082bdaaa2fc4"),
    "neckhead": ModelFile("nanotrack_head_sim.onnx", 726198,
                          "0d8c0637be849f092cc7236cae02e55c8b9455ebe37ba50601d6115db4247cd9"),
}
SETTINGS = ("model_dir", "backbone", "neckhead")


def default_dir() -> Path:
    """``$JWNN_NANOTRACK_DIR`` when set, else ``../shared/models/nanotrack`` beside the checkout."""
    env = os.environ.get(ENV_DIR)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "shared" / "models" / "nanotrack"


def model_paths(settings: Mapping | None = None) -> dict[str, Path]:
    """``{"backbone": path, "neckhead": path}`` from the settings (see the module docstring)."""
    settings = dict(settings or {})
    unknown = sorted(set(settings) - set(SETTINGS))
    if unknown:
        raise ValueError(f"unknown NanoTrack setting(s) {unknown}; expected {list(SETTINGS)}")
    folder = Path(settings["model_dir"]) if settings.get("model_dir") else default_dir()
    return {role: Path(settings[role]) if settings.get(role) else folder / m.filename
            for role, m in MODELS.items()}


@lru_cache(maxsize=16)
def _sha256(path: str, size: int, mtime_ns: int) -> str:  # cached per file version
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def file_problem(path: Path, model: ModelFile) -> str | None:
    """None when ``path`` is ``model`` (size and sha256 match), else what is wrong with it."""
    if not path.is_file():
        return f"{path} does not exist"
    st = path.stat()
    if st.st_size != model.size:
        return f"{path} has {st.st_size} bytes, expected {model.size} ({model.filename})"
    digest = _sha256(str(path), st.st_size, st.st_mtime_ns)
    if digest != model.sha256:
        return f"{path} has sha256 {digest}, expected {model.sha256} ({model.filename})"
    return None


def cv2_missing() -> str | None:
    """None when this cv2 has ``TrackerNano``, else why not."""
    import cv2

    if hasattr(cv2, "TrackerNano_create") and hasattr(cv2, "TrackerNano_Params"):
        return None
    return f"cv2 {cv2.__version__} has no TrackerNano (needs OpenCV >= 4.7: pip install -U opencv-python-headless)"


def missing(settings: Mapping | None = None) -> str | None:
    """None when NanoTrack can run with these settings, else exactly what is missing and where."""
    why = cv2_missing()
    if why:
        return why
    paths = model_paths(settings)
    problems = [p for role, path in paths.items() if (p := file_problem(path, MODELS[role]))]
    if not problems:
        return None
    return ("the NanoTrack ONNX models are missing or differ: " + "; ".join(problems)
            + f". Put {' and '.join(m.filename for m in MODELS.values())} in {default_dir()} "
            f"(or set ${ENV_DIR} to their folder); they are in {SOURCE}")


def create(settings: Mapping | None = None):
    """A fresh ``cv2.TrackerNano`` on the checked model files (RuntimeError saying what is missing)."""
    import cv2

    why = missing(settings)
    if why:
        raise RuntimeError(f"NanoTrack: {why}")
    params = cv2.TrackerNano_Params()
    for role, path in model_paths(settings).items():
        setattr(params, role, str(path))
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)  # OpenCV 5's DNN warns about targets
    try:
        return cv2.TrackerNano_create(params)
    finally:
        cv2.utils.logging.setLogLevel(level)


def describe_settings(settings: Mapping | None = None) -> dict:
    """The model files used (path and sha256), for the results' ``settings``."""
    return {role: {"path": str(path), "sha256": MODELS[role].sha256} for role, path in model_paths(settings).items()}
