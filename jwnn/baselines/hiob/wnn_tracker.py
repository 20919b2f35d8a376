"""``HiobWnnTracker``: HIOB's pipeline with its online CNN replaced by a weightless head (:mod:`.wnn`).

Per frame (after the first): ROI around the last box -> SROI ``s x s`` -> backbone layers
(:mod:`.backbones`: VGG16 conv4_3 + conv5_3, VGG16 cut at conv3_3, or NanoTrack's backbone) -> the
selected channels ``[m, m, K]`` -> thermometer bits -> the address of every RAM at every cell ->
the object / surroundings log-ratio response -> mask ``[m, m]`` -> HIOB's candidates (summed-area
table, lost rule) -> new box and confidence -> HIOB's update rule -> (maybe) one counting step of
both memories on this frame's addresses (they are already computed: learning costs one compare).

On the first frame: FCNT's feature selection per layer (as HIOB; the only gradient steps, a
regression on the first frame), the thermometer thresholds, and the memories trained on the first
frame (rate 1). No SGD after that. Every random choice comes from the master ``seed``.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Optional, Union

import jax
import jax.numpy as jnp
import numpy as np

from jwnn.interface import check_frame
from jwnn.track import memory

from . import backbones, wnn
from .roi import crop_resize, frame_to_grid, roi_square
from .strategies import UpdateRule
from .tracker import PRNG_IMPL, HiobTracker, select_jit, target_jit
from .vgg import VggParams


@dataclass(frozen=True)
class WnnConfig:
    """Settings. ROI, selection and candidates as :class:`~.tracker.HiobConfig`; the head's own:
    ``levels`` (thermometer levels per channel), ``patch`` (retina side in cells), ``n`` (tuple
    size), ``margin`` (cells between the box and the surroundings), ``rate`` / ``surround_rate``
    (forgetting rates of an update), ``mask_scale`` (response per RAM that maps to mask 1)."""

    backbone: str = "vgg16"
    s: int = 200
    roi_scale: float = 2.0
    n_features: int = 64  # channels kept per layer (all when the layer has fewer)
    sel_steps: int = 50
    sel_lr: float = 1e-6
    sel_keep: float = 0.7
    sel_init_std: float = 1e-7
    sigma_init: float = 0.6
    levels: int = 2
    patch: int = 1
    n: int = 8
    margin: float = 1.0
    rate: float = 0.05
    surround_rate: float = 0.05
    eps: float = 0.01
    clip: float = 4.0
    mask_scale: float = 1.0
    n_candidates: int = 1000
    jitter: float = 10.0
    lower: float = 0.2
    min_conf: float = 0.1
    lost_factor: int = 2
    lost_spread: float = 5.0

    def __post_init__(self):
        backbones.check_backbone(self.backbone)
        for f in ("s", "n_features", "sel_steps", "levels", "patch", "n", "n_candidates", "lost_factor"):
            v = getattr(self, f)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"WnnConfig.{f} must be a positive integer; got {v!r}")
        if self.patch % 2 == 0:
            raise ValueError(f"WnnConfig.patch must be odd; got {self.patch}")
        for f in ("rate", "surround_rate"):
            if not 0.0 < getattr(self, f) <= 1.0:
                raise ValueError(f"WnnConfig.{f} must be in (0, 1]; got {getattr(self, f)}")
        if self.mask_scale <= 0:
            raise ValueError(f"WnnConfig.mask_scale must be > 0; got {self.mask_scale}")

    @property
    def m(self) -> int:
        return backbones.grid_side(self.backbone, self.s)


STAGES = ("init", "roi", "backbone", "head", "candidates", "learn")


@jax.jit
def _take_all(layers, idxs):
    """The selected channels of every layer, concatenated: ``[m, m, sum k]``."""
    return jnp.concatenate([jnp.take(jnp.asarray(x), i, axis=-1) for x, i in zip(layers, idxs)], -1)


@lru_cache(maxsize=16)
def head_functions(m: int, bits: int, patch: int, n: int, seed: int):
    """``(head, first, step, learn)``: the static head and its jit-compiled functions for one grid."""
    head = wnn.make_head(m, bits, patch=patch, n=n, seed=seed)
    locs = 2 ** n

    def addresses(x, thr):
        return wnn.cell_addresses(head, wnn.thermometer(x, thr))

    def first(x, thr, box_grid, margin):
        addr = addresses(x, thr)
        zero = jnp.zeros((addr.shape[0], locs), jnp.float32)
        return wnn.learn(memory.Counters(zero, zero), addr, box_grid, margin=margin, rate=1.0,
                         surround_rate=1.0, locations=locs)

    def step(mem, x, thr, eps, clip, scale):
        addr = addresses(x, thr)
        resp = wnn.response(mem, addr, eps=eps, clip=clip)
        return addr, wnn.response_mask(resp, scale)

    def learn(mem, addr, box_grid, margin, rate, surround_rate):
        return wnn.learn(mem, addr, box_grid, margin=margin, rate=rate, surround_rate=surround_rate,
                         locations=locs)

    return head, jax.jit(first), jax.jit(step), jax.jit(learn)


class HiobWnnTracker(HiobTracker):
    """HIOB with a weightless head: ``init(frame, box)`` then ``update(frame) -> box``.

    ``vgg``: ``"imagenet"``, ``"tiny"`` (a random narrow VGG, tests) or :class:`VggParams` (unused
    by the ``nano`` backbone); ``strategy``: HIOB's update rule (a preset of strategies.py or an
    :class:`UpdateRule`). Other keywords are :class:`WnnConfig` fields. After each frame: ``conf``,
    ``updated``; ``history``, ``timings`` (seconds per stage, STAGES) and ``frames`` as HiobTracker.
    """

    stages = STAGES
    config_type = WnnConfig
    label = "hiob-wnn"

    def __init__(self, name: str = "hiob-wnn", *, strategy: Union[str, UpdateRule] = "hgc", seed: int = 0,
                 vgg: Union[str, VggParams] = "imagenet", config: Optional[WnnConfig] = None, **settings):
        super().__init__(name, strategy=strategy, seed=seed, vgg=vgg, config=config, **settings)

    def _vgg_params(self) -> Optional[VggParams]:
        return super()._vgg_params() if backbones.uses_vgg(self.config.backbone) else None

    def _features(self, frame, box):
        cfg = self.config
        roi = roi_square(box, frame.shape, cfg.roi_scale)
        return roi, backbones.features(cfg.backbone, self._vgg, crop_resize(frame, roi, cfg.s))

    def init(self, frame: np.ndarray, box) -> None:
        frame, box, t0 = self._begin_init(frame, box)
        cfg = self.config
        self._vgg = self._vgg_params()
        key = jax.random.key(self.seed, impl=PRNG_IMPL)
        k_sel, self._k_pursue = jax.random.split(key)
        roi, layers = self._features(frame, box)
        m = layers[0].shape[0]
        if m != cfg.m:
            raise ValueError(f"backbone {cfg.backbone} gave a {m}x{m} grid at s={cfg.s}; expected {cfg.m}")
        box_grid = jnp.asarray(frame_to_grid(box, roi, m), jnp.float32)
        target = target_jit(m, box_grid, cfg.sigma_init)
        sel = dict(steps=cfg.sel_steps, lr=cfg.sel_lr, keep=cfg.sel_keep, init_std=cfg.sel_init_std)
        keys = jax.random.split(k_sel, len(layers))
        self._idx = tuple(select_jit(k, jnp.asarray(x), target, k=min(cfg.n_features, x.shape[-1]), **sel)
                          for k, x in zip(keys, layers))
        x = _take_all(tuple(jnp.asarray(l) for l in layers), self._idx)
        self._thr = wnn.thresholds(x, cfg.levels)
        seed = int(jax.random.randint(jax.random.fold_in(key, 7), (), 0, 2**31 - 1))
        _, first, self._step, self._learn = head_functions(m, x.shape[-1] * cfg.levels, cfg.patch, cfg.n, seed)
        self._mem = jax.block_until_ready(first(x, self._thr, box_grid, cfg.margin))
        self._end_init(box, t0)

    def response_mask(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The head's mask ``[m, m]`` on ``frame`` around the current box, and the ROI used."""
        roi, layers = self._features(check_frame(frame), self._box)
        x = _take_all(tuple(jnp.asarray(l) for l in layers), self._idx)
        cfg = self.config
        return np.asarray(self._step(self._mem, x, self._thr, cfg.eps, cfg.clip, cfg.mask_scale)[1]), roi

    def update(self, frame: np.ndarray) -> np.ndarray:
        frame, t0 = self._begin_update(frame)
        cfg = self.config
        roi = roi_square(self._box, frame.shape, cfg.roi_scale)
        sroi = crop_resize(frame, roi, cfg.s)
        t0 = self._tick("roi", t0)
        layers = jax.block_until_ready(backbones.features(cfg.backbone, self._vgg, sroi))
        t0 = self._tick("backbone", t0)
        x = _take_all(tuple(jnp.asarray(l) for l in layers), self._idx)
        addr, mask = self._step(self._mem, x, self._thr, cfg.eps, cfg.clip, cfg.mask_scale)
        mask = jax.block_until_ready(mask)
        t0 = self._tick("head", t0)
        m = mask.shape[0]
        res, box, conf = self._pursue(mask, roi)
        t0 = self._tick("candidates", t0)
        updated = self.rule.fires(conf, self._t - self._last_update)
        if updated:
            box_grid = jnp.asarray(frame_to_grid(box, roi, m), jnp.float32)
            self._mem = jax.block_until_ready(self._learn(self._mem, addr, box_grid, cfg.margin, cfg.rate,
                                                          cfg.surround_rate))
            self._last_update = self._t
            self._tick("learn", t0)
        return self._end_update(box, conf, updated, res)


# name -> keywords. Learning is one counting step, so every frame updates (HIOB's "full" rule) at a
# forgetting rate of 0.05; settings picked on the first 80 frames of 6 of the shared clips (Crossing,
# bag, Freeman1, dog, MotorRolling, parkour) with the nano backbone, a light tuning: see
# experiments/results/compare.md. s: the SROI side giving each backbone its grid (25, 25, 16 cells).
WNN_PRESETS: dict[str, dict] = {
    "hiob-wnn": dict(backbone="vgg16", s=200, strategy="full"),
    "hiob-wnn-conv3": dict(backbone="conv3", s=100, strategy="full"),
    "hiob-wnn-nano": dict(backbone="nano", s=256, strategy="full"),
}


def make_hiob_wnn(name: str = "hiob-wnn", seed: int = 0, **overrides) -> HiobWnnTracker:
    """A HiobWnnTracker for a preset name of ``WNN_PRESETS``; ``overrides`` replace its keywords."""
    if name not in WNN_PRESETS:
        raise ValueError(f"unknown hiob-wnn preset {name!r}; expected one of {sorted(WNN_PRESETS)}")
    return HiobWnnTracker(name=name, seed=seed, **{**WNN_PRESETS[name], **overrides})


def wnn_missing(name: str) -> str | None:
    """None when preset ``name`` can run here, else why (VGG16 weights or NanoTrack's ONNX file)."""
    if backbones.uses_vgg(WNN_PRESETS[name]["backbone"]):
        from .weights import INSTALL_HINT, weights_available

        return None if weights_available() else "the VGG16 weights are not installed. " + " ".join(INSTALL_HINT.split())
    return backbones.nano_missing()
