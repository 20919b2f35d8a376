"""The feature extractors a head on CNN features can read: ``[s, s, 3]`` SROI -> layers ``[m, m, C]``.

- ``"vgg16"``: HIOB's, VGG16 conv4_3 and conv5_3 (resized to conv4_3's grid), stride 8;
- ``"conv3"``: VGG16 cut at conv3_3 (its first three blocks, about 60 % of the conv FLOPs at the
  same ``s``), stride 4, one layer of 256 channels;
- ``"nano"``: NanoTrack's backbone (its ONNX file, :mod:`jwnn.baselines.nanotrack`, run by
  ``cv2.dnn`` on the host; BGR 0-255 as ``cv2.TrackerNano`` feeds it), stride 16, 48 channels.

``grid_side(name, s)`` is the side ``m`` of the layers (the grid the ROI's ``s`` pixels map onto:
frame point ``u`` -> ``(u - x0) * m / side``, :func:`jwnn.baselines.hiob.roi.frame_to_grid`).
"""
from __future__ import annotations

from functools import lru_cache

import jax
import numpy as np

from .vgg import VggParams, feature_size, vgg_conv3, vgg_features

BACKBONES = ("vgg16", "conv3", "nano")
NANO_STRIDE = 16


def check_backbone(name: str) -> str:
    if name not in BACKBONES:
        raise ValueError(f"unknown backbone {name!r}; expected one of {BACKBONES}")
    return name


def grid_side(name: str, s: int) -> int:
    """Side of the feature grid of backbone ``name`` for an ``s x s`` SROI."""
    check_backbone(name)
    if name == "vgg16":
        return feature_size(s, 3)
    if name == "conv3":
        return feature_size(s, 2)
    return -(-s // NANO_STRIDE)


def uses_vgg(name: str) -> bool:
    return check_backbone(name) in ("vgg16", "conv3")


@jax.jit
def _vgg16(params: VggParams, sroi):
    c4, c5 = vgg_features(params, sroi[None])
    return c4[0], c5[0]


@jax.jit
def _conv3(params: VggParams, sroi):
    return (vgg_conv3(params, sroi[None])[0],)


@lru_cache(maxsize=1)
def _nano_net(path: str):
    import cv2

    return cv2.dnn.readNetFromONNX(path)


def nano_missing() -> str | None:
    """None when NanoTrack's backbone ONNX file is found (with its sha256), else the reason."""
    from jwnn.baselines import nanotrack

    path = nanotrack.model_paths()["backbone"]
    return nanotrack.file_problem(path, nanotrack.MODELS["backbone"])


def _nano(sroi) -> tuple:
    from jwnn.baselines import nanotrack

    why = nano_missing()
    if why:
        raise FileNotFoundError(f"NanoTrack's backbone is not available: {why}")
    net = _nano_net(str(nanotrack.model_paths()["backbone"]))
    x = np.ascontiguousarray(np.asarray(sroi, np.float32)[..., ::-1].transpose(2, 0, 1)[None])  # RGB -> BGR, NCHW
    net.setInput(x)
    y = net.forward()  # [1, 48, m, m]
    return (np.ascontiguousarray(y[0].transpose(1, 2, 0)),)


def features(name: str, vgg: VggParams | None, sroi) -> tuple:
    """The layers ``([m, m, C], ...)`` of backbone ``name`` on an RGB uint8 SROI ``[s, s, 3]``."""
    check_backbone(name)
    if name == "vgg16":
        return _vgg16(vgg, sroi)
    if name == "conv3":
        return _conv3(vgg, sroi)
    return _nano(sroi)


__all__ = ["BACKBONES", "grid_side", "uses_vgg", "features", "nano_missing", "check_backbone"]
